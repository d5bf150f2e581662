//! The SDK's error type.
//!
//! Errors fall into three kinds ([`Error::kind`]):
//!
//! | kind | variants |
//! |---|---|
//! | [`ErrorKind::Device`]: the device answered an error code | [`Error::InvalidParam`], [`Error::InvalidCommand`], [`Error::Busy`], [`Error::Failure`], [`Error::UnknownCode`] |
//! | [`ErrorKind::Usage`]: the caller asked for something impossible; nothing was sent | [`Error::Invalid`], [`Error::Usage`] |
//! | [`ErrorKind::Transport`]: the link failed | every other variant |
//!
//! `Display` says what happened in one line; [`Error::hint`] says what to
//! try next, for front ends that show it (the `rover` command prints it on
//! a line of its own, and maps the kinds to its exit codes).

use std::io;
use std::time::Duration;

use roverhat_protocol::CommandId;

use crate::ble::BleError;

/// The three kinds of [`Error`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The device answered with an error code.
    Device,
    /// The caller asked for something the SDK or the board cannot do;
    /// nothing was sent.
    Usage,
    /// The link failed: no response, port missing or busy, permission
    /// denied, connection refused, link lost.
    Transport,
}

/// What went wrong talking to a RoverHat.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The device answered `INV_PARAM`: a parameter was out of range and nothing changed (D6).
    #[error("{command}: the device rejected a parameter (INV_PARAM) and changed nothing")]
    InvalidParam {
        /// The command that was rejected.
        command: CommandId,
    },
    /// The device answered `INV_CMD`: it does not know the command id (D5).
    #[error("{command}: the device does not know this command (INV_CMD)")]
    InvalidCommand {
        /// The command that was rejected.
        command: CommandId,
    },
    /// The device kept answering `BUSY` (it is waiting for a reset, D10)
    /// for longer than the client waits.
    #[error("{command}: the device stayed busy for {waited:?} (BUSY: a reset is pending)")]
    Busy {
        /// The command that was refused.
        command: CommandId,
        /// How long the client waited out the busy answers.
        waited: Duration,
    },
    /// The device answered `FAILURE`: a valid command could not be carried out (D11).
    #[error("{command}: the device could not carry out the command (FAILURE)")]
    Failure {
        /// The command that failed.
        command: CommandId,
    },
    /// The device answered a response code this SDK does not know.
    #[error("{command}: the device answered unknown response code 0x{code:04X}")]
    UnknownCode {
        /// The command answered.
        command: CommandId,
        /// The code as received.
        code: u16,
    },
    /// No matching response arrived within the timeout, after every attempt.
    #[error("no response to {command} on {link} ({attempts} attempt(s), {timeout:?} each)")]
    NoResponse {
        /// The command sent.
        command: CommandId,
        /// The link, as the transport describes itself.
        link: String,
        /// How many times the command was sent.
        attempts: u32,
        /// The timeout of each attempt.
        timeout: Duration,
    },
    /// The operating system refused access to the port.
    #[error("permission denied opening {port}")]
    PermissionDenied {
        /// The port.
        port: String,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// The port does not exist.
    #[error("{port} not found")]
    PortNotFound {
        /// The port.
        port: String,
    },
    /// Another program holds the port.
    #[error("{port} is in use by another program{}", holder.as_ref().map(|h| format!(": {h}")).unwrap_or_default())]
    PortBusy {
        /// The port.
        port: String,
        /// The program that holds it ("pid 1234 (screen)"), when known.
        holder: Option<String>,
    },
    /// A TCP connection could not be made.
    #[error("cannot connect to {addr}: {source}")]
    Connect {
        /// The address given.
        addr: String,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// The byte stream ended: the port was unplugged or the peer closed the connection.
    #[error("the link {link} went away ({source})")]
    Disconnected {
        /// The link.
        link: String,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// Another input/output error on the link.
    #[error("I/O error on {link}: {source}")]
    Io {
        /// The link.
        link: String,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// The BLE link dropped. The board stops every motor when that happens (D21).
    #[error("the BLE link was lost; the board stopped its motors (D21)")]
    LinkLost,
    /// Another BLE error.
    #[error(transparent)]
    Ble(BleError),
    /// No telemetry arrived within the stream's wait.
    #[error("no telemetry for {waited:?}")]
    NoTelemetry {
        /// How long the stream waited.
        waited: Duration,
    },
    /// A value given to the SDK is out of range (nothing was sent).
    #[error("invalid argument: {0}; nothing was sent")]
    Invalid(#[from] roverhat_protocol::Error),
    /// The caller used the SDK in a way it cannot serve (nothing was sent).
    #[error("{0}")]
    Usage(String),
}

impl From<BleError> for Error {
    fn from(e: BleError) -> Self {
        match e {
            BleError::LinkLost => Error::LinkLost,
            other => Error::Ble(other),
        }
    }
}

impl Error {
    /// Which of the three kinds this error is.
    #[must_use]
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::InvalidParam { .. }
            | Error::InvalidCommand { .. }
            | Error::Busy { .. }
            | Error::Failure { .. }
            | Error::UnknownCode { .. } => ErrorKind::Device,
            Error::Invalid(_) | Error::Usage(_) => ErrorKind::Usage,
            _ => ErrorKind::Transport,
        }
    }

    /// `true` when the device answered with an error code.
    #[must_use]
    pub fn is_device_error(&self) -> bool {
        self.kind() == ErrorKind::Device
    }

    /// `true` when the link failed (no answer, port missing, link lost, ...).
    #[must_use]
    pub fn is_transport_error(&self) -> bool {
        self.kind() == ErrorKind::Transport
    }

    /// What to try next, when there is something to say.
    #[must_use]
    pub fn hint(&self) -> Option<&'static str> {
        Some(match self {
            Error::InvalidParam { .. } => "check the values against the command's ranges",
            Error::InvalidCommand { .. } => "check the command id, or the firmware version",
            Error::Busy { .. } => {
                "wait a second for the reset to finish and try again, or power-cycle the board"
            }
            Error::Failure { .. } => "try again, and power-cycle the board if it keeps failing",
            Error::UnknownCode { .. } => "the firmware may be newer than this SDK: update the SDK",
            Error::NoResponse { .. } => {
                "check that this is the RoverHat's port, the baud rate is 115200, no other \
                 program holds the port, the board is powered, and over BLE that it booted in \
                 the Peripheral role (hold SW1 at power-on)"
            }
            Error::PermissionDenied { .. } => {
                "add your user to the `dialout` group (`sudo usermod -aG dialout $USER`, then \
                 log out and in again), or run with access to the port"
            }
            Error::PortNotFound { .. } => {
                "check the cable and the path (`rover ports` lists serial ports; on a Raspberry \
                 Pi the HAT's UART is /dev/serial0 once enabled in raspi-config)"
            }
            Error::PortBusy { .. } => {
                "close it (screen, minicom, a serial console on the UART, ModemManager) and try \
                 again"
            }
            Error::Connect { .. } => "is the simulator running (`rover sim --tcp ADDR`)?",
            Error::Disconnected { .. } => {
                "the adapter was unplugged or the simulator stopped; reconnect and open the \
                 link again"
            }
            Error::Io { .. } => "check the connection and try again",
            Error::LinkLost => {
                "move closer, check the board is powered, then reconnect (and re-enable \
                 telemetry)"
            }
            Error::NoTelemetry { .. } => {
                "check that telemetry is enabled, and over BLE that the board is in the \
                 Peripheral role and connected"
            }
            Error::Ble(_) | Error::Invalid(_) | Error::Usage(_) => return None,
        })
    }

    /// Maps an I/O error of the link named `link` to the SDK's variants.
    #[must_use]
    pub fn from_io(link: &str, source: io::Error) -> Error {
        use io::ErrorKind as K;
        let link = link.to_owned();
        match source.kind() {
            K::PermissionDenied => Error::PermissionDenied { port: link, source },
            K::NotFound => Error::PortNotFound { port: link },
            K::BrokenPipe
            | K::UnexpectedEof
            | K::ConnectionReset
            | K::ConnectionAborted
            | K::NotConnected => Error::Disconnected { link, source },
            _ => Error::Io { link, source },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_group_the_variants() {
        let c = CommandId::Nop;
        let device = [
            Error::InvalidParam { command: c },
            Error::InvalidCommand { command: c },
            Error::Busy {
                command: c,
                waited: Duration::ZERO,
            },
            Error::Failure { command: c },
            Error::UnknownCode {
                command: c,
                code: 7,
            },
        ];
        for e in &device {
            assert_eq!(e.kind(), ErrorKind::Device, "{e}");
            assert!(e.is_device_error());
        }
        assert_eq!(Error::Usage("x".into()).kind(), ErrorKind::Usage);
        assert_eq!(
            Error::Invalid(roverhat_protocol::Error::Preamble).kind(),
            ErrorKind::Usage
        );
        let transport = [
            Error::NoResponse {
                command: c,
                link: "l".into(),
                attempts: 3,
                timeout: Duration::from_millis(50),
            },
            Error::LinkLost,
            Error::PortNotFound { port: "p".into() },
            Error::from_io("p", io::Error::from(io::ErrorKind::PermissionDenied)),
            Error::from_io("p", io::Error::from(io::ErrorKind::BrokenPipe)),
            Error::NoTelemetry {
                waited: Duration::ZERO,
            },
        ];
        for e in &transport {
            assert_eq!(e.kind(), ErrorKind::Transport, "{e}");
            assert!(e.is_transport_error());
        }
    }

    #[test]
    fn messages_say_what_to_try() {
        let e = Error::from_io(
            "/dev/ttyAMA0",
            io::Error::from(io::ErrorKind::PermissionDenied),
        );
        assert!(matches!(e, Error::PermissionDenied { .. }));
        assert!(e.hint().unwrap_or("").contains("dialout"), "{e}");
        assert!(
            !e.to_string().contains("dialout"),
            "Display stays short: {e}"
        );
        let e = Error::NoResponse {
            command: CommandId::Nop,
            link: "tcp 127.0.0.1:1".into(),
            attempts: 3,
            timeout: Duration::from_millis(50),
        };
        let s = e.hint().unwrap_or("");
        for hint in ["115200", "port", "Peripheral"] {
            assert!(s.contains(hint), "{s}");
        }
        assert!(Error::from(BleError::LinkLost)
            .hint()
            .unwrap_or("")
            .contains("reconnect"));
        assert!(matches!(Error::from(BleError::LinkLost), Error::LinkLost));
    }
}

//! How a [`Rover`](super::Rover) waits and retries: [`Config`], and which
//! commands are safe to send twice ([`safe_to_repeat`], decision P1).

use super::*;

/// Timing and retry settings of a [`Rover`].
///
/// ```
/// use roverhat::Config;
/// use std::time::Duration;
///
/// let config = Config::default()
///     .timeout(Duration::from_millis(100))
///     .attempts(5);
/// assert_eq!(config.attempts, 5);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Config {
    /// How long one attempt waits for its response (default 50 ms), over
    /// links with a fixed timeout, and over every link once `adaptive` is
    /// off.
    pub timeout: Duration,
    /// Over links that ask for it (TCP), time attempts from the measured
    /// round trip instead of `timeout` (default `true`; the `timeout`
    /// setter turns it off, so an explicit timeout always holds).
    pub adaptive: bool,
    /// Attempts for commands that are safe to repeat (default 3; others
    /// get one).
    pub attempts: u32,
    /// The longest the client waits out `BUSY` answers (default 1.2 s).
    pub busy_wait: Duration,
    /// Pause between attempts while `BUSY` with no known reset time
    /// (default 25 ms).
    pub busy_poll: Duration,
    /// After a reset is due, how long the device may take to answer again
    /// (default 500 ms).
    pub boot_grace: Duration,
    /// Delay from a successful Set Peripheral State or Set Motor CSA Gains
    /// to the reset (500 ms, D10).
    pub settings_reset_delay: Duration,
    /// Delay from a successful System Reset to the reset (1 s, D10).
    pub system_reset_delay: Duration,
    /// Turn telemetry back on after a reset if it was on (default `true`).
    pub restore_telemetry: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            timeout: Duration::from_millis(50),
            adaptive: true,
            attempts: 3,
            busy_wait: Duration::from_millis(1200),
            busy_poll: Duration::from_millis(25),
            boot_grace: Duration::from_millis(500),
            settings_reset_delay: Duration::from_millis(500),
            system_reset_delay: Duration::from_millis(1000),
            restore_telemetry: true,
        }
    }
}

macro_rules! setter {
    ($(#[$doc:meta])* $name:ident: $ty:ty) => {
        $(#[$doc])*
        #[must_use]
        pub fn $name(mut self, value: $ty) -> Self {
            self.$name = value;
            self
        }
    };
}

impl Config {
    /// Sets [`Config::timeout`] and turns [`Config::adaptive`] off: the
    /// timeout given holds over every link.
    #[must_use]
    pub fn timeout(mut self, value: Duration) -> Self {
        self.timeout = value;
        self.adaptive = false;
        self
    }
    setter!(
        /// Sets [`Config::adaptive`].
        adaptive: bool
    );
    setter!(
        /// Sets [`Config::attempts`] (0 counts as 1).
        attempts: u32
    );
    setter!(
        /// Sets [`Config::busy_wait`].
        busy_wait: Duration
    );
    setter!(
        /// Sets [`Config::busy_poll`].
        busy_poll: Duration
    );
    setter!(
        /// Sets [`Config::boot_grace`].
        boot_grace: Duration
    );
    setter!(
        /// Sets [`Config::settings_reset_delay`].
        settings_reset_delay: Duration
    );
    setter!(
        /// Sets [`Config::system_reset_delay`].
        system_reset_delay: Duration
    );
    setter!(
        /// Sets [`Config::restore_telemetry`].
        restore_telemetry: bool
    );
}

/// Whether a command may be sent again after its response went missing:
/// running it twice must be the same as running it once. See the module
/// docs for the reasoning.
///
/// ```
/// use roverhat::{safe_to_repeat, CommandId};
/// assert!(safe_to_repeat(CommandId::Nop));
/// assert!(safe_to_repeat(CommandId::SetAll));
/// assert!(!safe_to_repeat(CommandId::SystemReset));
/// assert!(!safe_to_repeat(CommandId::Unknown(0x42)));
/// ```
#[must_use]
pub fn safe_to_repeat(id: CommandId) -> bool {
    match id {
        CommandId::SetMotor1
        | CommandId::SetMotor2
        | CommandId::SetMotors12
        | CommandId::KillAll
        | CommandId::SetMotor3
        | CommandId::SetMotor4
        | CommandId::SetMotors34
        | CommandId::SetAll
        | CommandId::SetAllFinite
        | CommandId::Nop
        | CommandId::SetDeadZones
        | CommandId::ControlTelemetry => true,
        // Each schedules a power-on reset when it succeeds (D10).
        CommandId::SetPeripheralState | CommandId::SystemReset | CommandId::SetCsaGains => false,
        // What an unknown command does is unknown.
        CommandId::Unknown(_) => false,
    }
}

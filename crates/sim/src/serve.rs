//! The serve loop: the twin's UART on a pseudo-terminal and/or TCP, paced
//! against the wall clock (`rover sim`).
//!
//! [`run`] builds a [`Server`] from [`SimArgs`], prints where hosts connect
//! on standard output, one `key: value` line each,
//!
//! ```text
//! pty: /dev/pts/5
//! pty-link: /tmp/rover
//! tcp: 127.0.0.1:40123
//! nvm: /home/me/.local/share/roverhat/sim-nvm.bin (shared default: ...)
//! ```
//!
//! The last line names the settings file (`--nvm`): the default one is
//! shared by every twin started without `--nvm`, as one board keeps its
//! settings from one power-on to the next, and the line says so.
//!
//! and serves until the [`Shutdown`] flag is set (SIGINT or SIGTERM), then
//! writes the trace's `stop` event and removes the pty symlink.
//!
//! # Links
//!
//! - Without `--tcp`: the pseudo-terminal only (`--pty-link PATH` adds a
//!   symlink to it).
//! - `--tcp ADDR` alone: TCP instead of the pseudo-terminal. The line
//!   printed is the address actually bound, so `--tcp 127.0.0.1:0` lets the
//!   system pick a free port. Several clients may be connected at once;
//!   they take turns at the UART, one command in flight at a time, each
//!   answer going to the client that sent the command
//!   ([`link::tcp`](crate::link::tcp)). Clients that connect and leave are
//!   logged on standard error and traced (`client`).
//! - `--tcp ADDR --pty-link PATH`: both. They feed one UART: bytes from
//!   either reach the firmware, and each response goes back on the link its
//!   command came from.
//!
//! Each link is wrapped in the standard stack of [`link::uart_stack`]:
//! `--fault` injection on the wire, `--baud` pacing nearest the device. A
//! host that goes away (closes the terminal, drops its TCP connection)
//! never ends the server; the next one is served.
//!
//! # Virtual time
//!
//! - `--speed real` or `--speed N`: virtual time follows the wall clock, N
//!   times as fast ([`Pacer`]). Host bytes are taken at the virtual time
//!   their arrival maps to. When the loop wakes up late (the process was
//!   not scheduled for a while), it first catches up deadline by deadline
//!   on the wire: each byte that came due meanwhile lands at its own time,
//!   and only then does the twin move on to the present. So a frame that
//!   crossed the wire back to back is never cut in two by the inter-byte
//!   timeout (D4) just because the twin itself ran late; a real board
//!   receives it whole.
//! - `--speed max`: virtual time is not tied to the wall clock; it moves
//!   only by jumping to the next thing that happens, and host bytes are
//!   taken at the current virtual time. So that a host can still talk to
//!   the twin interactively, and so that a host that waits for each answer
//!   sees the same run every time:
//!   1. bytes on the wire (`--baud`) are always jumped to at once;
//!   2. the firmware's and the BLE stack's own deadlines are jumped to
//!      only while the host is quiet: no byte from the host and no byte to
//!      it for [`MAX_SPEED_HOLD`] of real time;
//!   3. while the host stays quiet, virtual time runs at most
//!      [`MAX_IDLE_RUN_US`] (60 s) past its last activity, then waits for
//!      it. A twin with a repeating deadline does not burn through virtual
//!      time on its own, and motor timeouts up to a minute still finish.
//!
//!   A scripted host that wants the twin to move on (for example past a
//!   0x0014 timeout) stays quiet a little longer than [`MAX_SPEED_HOLD`].
//!
//! # The game controller (`--gamepad`)
//!
//! The flag switches the twin's virtual game controller on (Central role
//! only): it connects, pairs and encrypts as a real one would, and starts
//! with centred sticks. When standard input is a terminal, keys move the
//! sticks (tank drive, D20): `w`/`s` left stick Y up/down, `i`/`k` right
//! stick Y, `space` centres both, `c` switches the controller off and on.
//! Ctrl-C still stops the server. Without a terminal the controller just
//! sits connected with centred sticks.

use std::io::{self, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::cli::SimArgs;
use crate::clock::{Pacer, Speed};
use crate::link::pty::PtyLink;
use crate::link::tcp::TcpLink;
use crate::link::{self, ByteLink, UartLink};
use crate::signal::Shutdown;
use crate::trace::TraceEvent;
use crate::twin::{Twin, TwinConfig, TwinError};

/// At `--speed max`, how long the host must be quiet before the twin's own
/// deadlines are jumped to.
pub const MAX_SPEED_HOLD: Duration = Duration::from_millis(20);

/// At `--speed max`, how far virtual time runs past the host's last
/// activity while the host is quiet, µs.
pub const MAX_IDLE_RUN_US: u64 = 60_000_000;

/// After a paced link's last byte, how long the loop keeps polling without
/// sleeping for the host's next command. A host that waits for each answer
/// (the SDK, pyserial) writes its next frame within tens of microseconds;
/// waking from a sleep for it would add a scheduler wake-up to every round
/// trip, which the wire of a real UART does not have.
pub const PACED_TURNAROUND: Duration = Duration::from_millis(2);

/// The longest one [`Server::step`] waits, so the loop sees a shutdown
/// request promptly.
pub const MAX_WAIT: Duration = Duration::from_millis(20);

/// Why the server could not start or had to stop.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServeError {
    /// The twin could not be built (plant options, NVM or trace file).
    #[error(transparent)]
    Twin(#[from] TwinError),
    /// No pseudo-terminal could be opened (or the symlink made).
    #[error("cannot open a pseudo-terminal: {0}")]
    Pty(#[source] io::Error),
    /// The TCP address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Tcp {
        /// The address asked for.
        addr: SocketAddr,
        /// What the system said.
        #[source]
        source: io::Error,
    },
    /// A link failed while serving.
    #[error("UART link {link}: {source}")]
    Link {
        /// Which link.
        link: String,
        /// What the system said.
        #[source]
        source: io::Error,
    },
    /// `--gamepad` with `--peripheral`: the controller is the Central
    /// role's.
    #[error(
        "--gamepad drives the Central role's game controller; it cannot be combined with --peripheral"
    )]
    GamepadNeedsCentral,
    /// `--hci`: the BLE host stack could not start or stopped.
    #[error("{0}")]
    Hci(String),
    /// The terminal for `--gamepad` keys could not be set up.
    #[error("cannot read keys from the terminal: {0}")]
    Terminal(#[source] io::Error),
}

/// Where hosts connect.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// A pseudo-terminal.
    Pty {
        /// The slave device hosts open.
        path: PathBuf,
        /// The symlink to it, if one was made.
        link: Option<PathBuf>,
    },
    /// A TCP listener.
    Tcp {
        /// The address bound.
        addr: SocketAddr,
    },
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::Pty { path, .. } => write!(f, "pty {}", path.display()),
            Endpoint::Tcp { addr } => write!(f, "tcp {addr}"),
        }
    }
}

struct Port {
    endpoint: Endpoint,
    link: UartLink<Box<dyn ByteLink + Send>>,
    connected: bool,
}

/// The twin with its UART links, stepped by [`Server::step`]. See the
/// [module docs](self).
pub struct Server {
    twin: Twin,
    ports: Vec<Port>,
    pacer: Pacer,
    reply_to: usize,
    buf: Vec<u8>,
    last_activity: Instant,
    last_activity_us: u64,
    /// When a paced link last had bytes on the wire.
    last_on_wire: Option<Instant>,
    keys: Option<keys::Keyboard>,
    #[cfg(feature = "hci")]
    hci: Option<hci::Bridge>,
    nvm_line: Option<String>,
    log_clients: bool,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server")
            .field("twin", &self.twin)
            .field("endpoints", &self.endpoints())
            .field("speed", &self.pacer.speed())
            .finish_non_exhaustive()
    }
}

impl Server {
    /// Opens the links and powers the twin on, per `args`.
    ///
    /// # Errors
    /// [`ServeError`] if the twin, a link or the terminal cannot be set up.
    pub fn new(args: &SimArgs) -> Result<Server, ServeError> {
        if args.gamepad && args.peripheral {
            return Err(ServeError::GamepadNeedsCentral);
        }
        let mut twin = Twin::new(TwinConfig::from_args(args)?)?;
        if args.trace.is_some() {
            twin.trace_pose_every(crate::twin::POSE_PERIOD_US);
        }
        let mut transports: Vec<(Endpoint, Box<dyn ByteLink + Send>)> = Vec::new();
        if args.tcp.is_none() || args.pty_link.is_some() {
            let pty = PtyLink::open(args.pty_link.as_deref()).map_err(ServeError::Pty)?;
            let endpoint = Endpoint::Pty {
                path: pty.slave_path().to_path_buf(),
                link: pty.symlink().map(PathBuf::from),
            };
            transports.push((endpoint, Box::new(pty)));
        }
        if let Some(addr) = args.tcp {
            let tcp = TcpLink::bind(addr)
                .map_err(|source| ServeError::Tcp { addr, source })?
                .paced_at(args.baud);
            let bound = tcp
                .local_addr()
                .map_err(|source| ServeError::Tcp { addr, source })?;
            transports.push((Endpoint::Tcp { addr: bound }, Box::new(tcp)));
        }
        let mut ports = Vec::new();
        for (i, (endpoint, transport)) in (0u64..).zip(transports) {
            let link = link::uart_stack(transport, args.baud, args.fault, args.seed ^ i).map_err(
                |source| ServeError::Link {
                    link: endpoint.to_string(),
                    source,
                },
            )?;
            let connected = link.is_connected();
            ports.push(Port {
                endpoint,
                link,
                connected,
            });
        }
        let mut server = Server {
            twin,
            ports,
            pacer: Pacer::new(args.speed, 0),
            reply_to: 0,
            buf: Vec::new(),
            last_activity: Instant::now(),
            last_activity_us: 0,
            last_on_wire: None,
            keys: None,
            #[cfg(feature = "hci")]
            hci: None,
            nvm_line: args.nvm_banner(),
            log_clients: false,
        };
        if let Some(addr) = &args.hci {
            #[cfg(feature = "hci")]
            {
                server.hci =
                    Some(hci::Bridge::start(addr, &mut server.twin).map_err(ServeError::Hci)?);
            }
            #[cfg(not(feature = "hci"))]
            return Err(ServeError::Hci(format!(
                "--hci {addr}: this build has no BLE host stack (feature `hci`)"
            )));
        }
        if args.gamepad {
            // In the Central role (checked above): cannot fail.
            let _ = server.twin.controller_connect();
            server.keys = keys::Keyboard::open().map_err(ServeError::Terminal)?;
        }
        Ok(server)
    }

    /// Where hosts connect.
    #[must_use]
    pub fn endpoints(&self) -> Vec<Endpoint> {
        self.ports.iter().map(|p| p.endpoint.clone()).collect()
    }

    /// The pseudo-terminal's slave device, if one is served.
    #[must_use]
    pub fn pty_path(&self) -> Option<PathBuf> {
        self.ports.iter().find_map(|p| match &p.endpoint {
            Endpoint::Pty { path, .. } => Some(path.clone()),
            Endpoint::Tcp { .. } => None,
        })
    }

    /// The TCP address bound, if TCP is served.
    #[must_use]
    pub fn tcp_addr(&self) -> Option<SocketAddr> {
        self.ports.iter().find_map(|p| match &p.endpoint {
            Endpoint::Tcp { addr } => Some(*addr),
            Endpoint::Pty { .. } => None,
        })
    }

    /// The lines [`run`] prints at start: `pty: PATH`, `pty-link: PATH`,
    /// `tcp: ADDR`, then `nvm: PATH` (the settings file), each ending in a
    /// newline.
    #[must_use]
    pub fn banner(&self) -> String {
        let mut s = String::new();
        for p in &self.ports {
            match &p.endpoint {
                Endpoint::Pty { path, link } => {
                    s.push_str(&format!("pty: {}\n", path.display()));
                    if let Some(l) = link {
                        s.push_str(&format!("pty-link: {}\n", l.display()));
                    }
                }
                Endpoint::Tcp { addr } => s.push_str(&format!("tcp: {addr}\n")),
            }
        }
        if let Some(line) = &self.nvm_line {
            s.push_str(line);
        }
        s
    }

    /// Logs each TCP client that connects or leaves on standard error
    /// (`rover sim` does); the trace has them either way (`client`).
    pub fn set_log_clients(&mut self, on: bool) {
        self.log_clients = on;
    }

    /// The twin.
    #[must_use]
    pub fn twin(&self) -> &Twin {
        &self.twin
    }

    /// The twin, writable (for hosts that drive the BLE side too).
    pub fn twin_mut(&mut self) -> &mut Twin {
        &mut self.twin
    }

    /// The speed of virtual time.
    #[must_use]
    pub fn speed(&self) -> Speed {
        self.pacer.speed()
    }

    /// One round: advances virtual time as the speed says, moves host bytes
    /// in and device bytes out, then waits (at most [`MAX_WAIT`]) for the
    /// next thing to do.
    ///
    /// # Errors
    /// [`ServeError::Link`] if a link fails (a host going away is not a
    /// failure).
    pub fn step(&mut self) -> Result<(), ServeError> {
        #[cfg(feature = "hci")]
        if let Some(bridge) = &self.hci {
            bridge.pump(&mut self.twin);
            if let Some(why) = bridge.failure() {
                return Err(ServeError::Hci(why));
            }
        }
        match self.pacer.speed() {
            Speed::Factor(_) => self.step_paced(),
            Speed::Max => self.step_max(),
        }
    }

    /// Steps until `shutdown` is requested.
    ///
    /// # Errors
    /// As [`Server::step`].
    pub fn run_until(&mut self, shutdown: &Shutdown) -> Result<(), ServeError> {
        while !shutdown.requested() {
            self.step()?;
            if self.keys.as_ref().is_some_and(keys::Keyboard::quit) {
                shutdown.request();
            }
        }
        Ok(())
    }

    /// Ends the trace with a `stop` event (`reason`, e.g. `signal`).
    pub fn finish(&mut self, reason: &str) {
        drop(self.twin.finish_trace(reason));
    }
}

/// Serves the twin per `args` until `shutdown` is requested: prints the
/// endpoints ([`Server::banner`]) on standard output, a summary on standard
/// error, steps the server, and on the way out writes the trace's `stop`
/// event and removes the pty symlink.
///
/// # Errors
/// [`ServeError`] if the server cannot start or a link fails.
pub fn run(args: &SimArgs, shutdown: &Shutdown) -> Result<(), ServeError> {
    let mut server = Server::new(args)?;
    server.set_log_clients(true);
    let mut out = io::stdout().lock();
    let _ = out.write_all(server.banner().as_bytes());
    let _ = out.flush();
    drop(out);
    let view = server.twin().view();
    eprintln!(
        "roverhat twin: {:?} role, speed {}, seed {}, baud {}, faults {}{}",
        view.role,
        server.speed(),
        args.seed,
        args.baud
            .map_or_else(|| "unpaced".to_owned(), |b| b.to_string()),
        args.fault
            .map_or_else(|| "none".to_owned(), |f| f.to_string()),
        args.trace
            .as_ref()
            .map_or_else(String::new, |p| format!(", trace {}", p.display())),
    );
    if server.keys.is_some() {
        eprintln!("{}", keys::HELP);
    }
    let result = server.run_until(shutdown);
    if let Some(e) = server.twin().trace_error() {
        eprintln!("roverhat twin: the trace stopped early: {e}");
    }
    server.finish(if result.is_ok() { "signal" } else { "error" });
    result
}

#[cfg(feature = "hci")]
pub mod hci;
mod keys;
mod pacing;

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::{File, OpenOptions};
    use std::io::Read;
    use std::os::unix::fs::OpenOptionsExt;

    use clap::Parser;
    use roverhat_protocol::command::Command;
    use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
    use roverhat_protocol::{CommandId, ResponseCode};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        sim: SimArgs,
    }

    fn server(list: &[&str]) -> Server {
        let argv = ["sim"].iter().chain(list).copied();
        Server::new(&Cli::try_parse_from(argv).unwrap().sim).unwrap()
    }

    fn open_host(server: &Server) -> File {
        OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NOCTTY | nix::libc::O_NONBLOCK)
            .open(server.pty_path().unwrap())
            .unwrap()
    }

    /// Steps the server until `host` has read `want` bytes or `limit` of
    /// real time has passed.
    fn step_until_read(
        server: &mut Server,
        host: &mut File,
        want: usize,
        limit: Duration,
    ) -> Vec<u8> {
        let deadline = Instant::now() + limit;
        let mut got = Vec::new();
        let mut buf = [0u8; 64];
        while got.len() < want && Instant::now() < deadline {
            server.step().unwrap();
            match host.read(&mut buf) {
                Ok(n) => got.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
                Err(e) => panic!("{e}"),
            }
        }
        got
    }

    /// Steps until the host's bytes are on the paced wire to the device.
    fn step_until_on_wire(server: &mut Server) {
        let limit = Instant::now() + Duration::from_secs(2);
        while server.link_deadline().is_none() && Instant::now() < limit {
            server.step().unwrap();
        }
        assert!(server.link_deadline().is_some(), "the frame never arrived");
    }

    /// The serve loop stalls (the process is not scheduled) for longer than
    /// the inter-byte timeout while a paced frame is half delivered to the
    /// firmware. Its bytes crossed the wire back to back, so the frame is
    /// still whole (D4 is about gaps on the wire, not in the twin) and is
    /// answered.
    #[test]
    fn a_stall_mid_frame_does_not_cut_the_frame() {
        let mut server = server(&["--baud", "115200", "--nvm", ":memory:"]);
        let mut host = open_host(&server);
        let nop = CommandFrame::from(Command::Nop).to_bytes();
        let mut stalled_mid_frame = 0;
        // A loaded machine may itself stall the loop in the first
        // millisecond, landing the whole frame; such a round does not count.
        for _ in 0..10 {
            host.write_all(&nop).unwrap();
            step_until_on_wire(&mut server);
            // 1 ms more: about the first 11 of the 27 bytes (86.8 us each)
            // are in the firmware.
            let on_wire = Instant::now();
            while on_wire.elapsed() < Duration::from_millis(1) {
                server.step().unwrap();
            }
            if server.link_deadline().is_some() {
                stalled_mid_frame += 1;
                // The stall: past the 10 ms of D4.
                std::thread::sleep(Duration::from_millis(15));
            }
            let raw = step_until_read(&mut server, &mut host, 39, Duration::from_secs(2));
            assert_eq!(raw.len(), 39, "no answer: {raw:02X?}");
            let answer = ResponseFrame::parse(&raw).unwrap();
            assert_eq!(answer.command_id, CommandId::from(0x0016));
            assert_eq!(answer.code, ResponseCode::Success);
            if stalled_mid_frame == 3 {
                return;
            }
        }
        panic!("only {stalled_mid_frame} of 10 rounds stalled mid-frame");
    }

    /// Catching up lands the bytes at their own times: the answer leaves at
    /// the virtual time the last byte of the command arrived, so it is due
    /// at once after a stall, not a wire time after the twin woke up.
    #[test]
    fn catching_up_answers_at_the_frame_time() {
        let mut server = server(&["--baud", "115200", "--nvm", ":memory:"]);
        let mut host = open_host(&server);
        let nop = CommandFrame::from(Command::Nop).to_bytes();
        host.write_all(&nop).unwrap();
        step_until_on_wire(&mut server);
        let taken = server.twin().now();
        // Asleep for the whole round trip (27 + 39 bytes, 5.73 ms) and more.
        std::thread::sleep(Duration::from_millis(20));
        server.step().unwrap();
        let mut raw = vec![0u8; 64];
        let n = host.read(&mut raw).unwrap_or(0);
        assert_eq!(n, 39, "the whole answer is due after one step");
        assert!(ResponseFrame::parse(&raw[..n]).is_ok());
        assert!(server.twin().now() >= taken + 5_730);
    }
}

//! Terminal dashboard and teleop for the RoverHatGen2.
//!
//! This crate decides what the terminal shows and how key presses and stick
//! movements become drive commands. It knows nothing of serial ports, TCP or
//! BLE: the caller (the `rover` binary) feeds it sensor samples and link
//! statistics, and carries out the [`Action`]s it returns. That keeps all of
//! it testable without a terminal or a board.
//!
//! - [`event`]: backend-independent input ([`Event`], [`Key`]).
//! - [`model`]: what the dashboard displays ([`Sample`], [`LinkHealth`],
//!   [`DeviceInfo`]) and the rolling 30-second history behind its charts.
//! - [`teleop`]: the driving state machine ([`Teleop`]): keyboard tank and
//!   arcade driving with key-hold expiry, game-controller stick mapping with
//!   the dead-zone rule of D20, and the dead-man refresh schedule (0x0014
//!   commands with short timeouts, D8 and D21).
//! - [`app`]: the [`App`], which turns events into actions and renders as a
//!   ratatui widget (`impl Widget for &App`), in a full dashboard or a
//!   compact teleop view.
//! - [`arena`]: the twin's arena, pose and track (a simulated board).
//! - [`outage`]: what the app does while the link is down and the caller
//!   reconnects (the dead-man rules hold; nothing drives on the return).
//! - [`terminal`]: raw mode and alternate screen with guaranteed restore
//!   ([`TerminalGuard`], [`terminal::install_panic_hook`]) and the crossterm
//!   event conversion.
//! - `gamepad` (cargo feature `gamepad`): reads a real controller through
//!   gilrs into [`teleop::Sticks`].
//!
//! # The caller's loop
//!
//! Time is a [`Duration`](std::time::Duration) since a start point of the
//! caller's choosing (a monotonic clock). The crate never reads a clock.
//!
//! ```
//! use std::time::Duration;
//! use roverhat_protocol::command::Command;
//! use roverhat_tui::{Action, App, Event, Key, KeyCode, Teleop};
//!
//! let mut app = App::new().with_teleop(Teleop::default());
//! let ms = Duration::from_millis;
//!
//! // A key press drives at once; every tick refreshes the drive command.
//! let actions = app.handle_event(ms(0), Event::Key(Key::new(KeyCode::Up)));
//! assert!(matches!(actions[..], [Action::Send(Command::SetAllFinite(_))]));
//! let actions = app.handle_event(ms(100), Event::Tick);
//! assert!(matches!(actions[..], [Action::Send(Command::SetAllFinite(_))]));
//!
//! // Leaving always stops the motors first.
//! let actions = app.handle_event(ms(150), Event::Key(Key::char('q')));
//! assert_eq!(actions, vec![Action::Send(Command::KillAll), Action::Quit]);
//! ```
//!
//! A real loop waits for input until [`App::next_wakeup`] (at most about
//! 100 ms, so charts scroll), hands each input to [`App::handle_event`],
//! then [`Event::Tick`], carries out the actions in order, and draws.
//!
//! # Leaving safely
//!
//! Whatever ends the program (q, Esc, Ctrl-C, SIGTERM, a panic, a lost
//! terminal), the caller sends Kill All Motors before it goes:
//! [`App::shutdown`] and [`Teleop::shutdown`] return that command. Should
//! even that fail, every drive command this crate emits expires on the
//! device by itself within the motor timeout (250 ms by default).
//!
//! Decision ids such as "D20" refer to `docs/decisions.md`, the project's record
//! of what the vendor's guide leaves open.

pub mod app;
pub mod arena;
pub mod event;
#[cfg(feature = "gamepad")]
pub mod gamepad;
pub mod model;
pub mod outage;
pub mod teleop;
pub mod terminal;
mod ui;

pub use app::{Action, App, View};
pub use event::{Event, Key, KeyCode, KeyKind, Modifiers};
pub use model::{DeviceInfo, LinkHealth, Rgb, Role, Sample};
pub use teleop::{DriveMode, Speed, Sticks, Teleop, TeleopConfig};
pub use terminal::TerminalGuard;

/// The ratatui version this crate renders with, for callers that draw
/// other widgets next to the dashboard.
pub use ratatui;

//! What goes into the core and what comes out of it.
//!
//! Inputs ([`Input`]) are facts the outside world reports: bytes received on
//! the UART, events of the BLE stack, the level of SW1. Outputs ([`Output`])
//! are what the board must do or may log: send bytes, notify, start the
//! radio, drive the motors, light the LEDs.
//!
//! # The BLE model
//!
//! The core does not run a BLE stack; it tells one what to do
//! ([`BleAction`]) and hears back what happened ([`BleEvent`]). The state it
//! keeps is a [`BleState`], shown on the LEDs per the guide's tables (D19):
//!
//! ```text
//! Central role                              Peripheral role
//!
//!  Idle --StartScanning--> (stack)            Idle --StartAdvertising--> (stack)
//!   ^  <--RadioStopped--   |                   ^  <--RadioStopped--    |
//!   |                 ScanStarted              |              AdvertisingStarted
//!   |                      v                   |                       v
//!   |                  Scanning                |                  Advertising
//!   |                      | Connected         |                       | Connected
//!   |                      v                   |                       v
//!   +--Disconnected---  Paired                 +----Disconnected---  Paired
//!   |                 |        \ EncryptionUp
//!   |       BondStored|         \  (known bond)
//!   |                 v          v
//!   +--Disconnected- BondSaved -> Encrypted
//!                      EncryptionUp
//! ```
//!
//! - At every power-on reset the core emits [`BleAction::StartScanning`]
//!   (Central, with the stored bond so the stack can reconnect to that
//!   controller) or [`BleAction::StartAdvertising`] (Peripheral). The state
//!   stays [`BleState::Idle`] until the stack confirms with
//!   [`BleEvent::ScanStarted`] / [`BleEvent::AdvertisingStarted`].
//! - [`BleEvent::RadioStopped`] (scan or advertising ended without a link)
//!   returns to `Idle`; the core asks again after
//!   [`RADIO_RETRY_MS`](crate::RADIO_RETRY_MS).
//! - [`BleEvent::Connected`] gives `Paired`. In the Central role
//!   [`BleEvent::BondStored`] stores the bond in NVM and gives `BondSaved`
//!   (RGB4 cyan); [`BleEvent::EncryptionUp`] then gives `Encrypted` (RGB4
//!   blue). Reconnecting to an already bonded controller goes from `Paired`
//!   straight to `Encrypted`. If the bond cannot be written to NVM the state
//!   stays `Paired` (counted in `nvm_failures`). The Peripheral role has no
//!   bond states on its LEDs: there `EncryptionUp` is ignored.
//! - Peripheral role (D25): Mailbox and Command writes act only once the
//!   link is encrypted with the key of a bonded host
//!   ([`BleEvent::HostEncrypted`] naming a host the core holds a bond with);
//!   before that they are refused and counted (`ble_refused`), and the
//!   stack answers them with the ATT error "insufficient authentication"
//!   ([`Device::host_access`](crate::Device::host_access)). Telemetry is
//!   notified only to such a host. A [`BleEvent::BondStored`] is kept only
//!   inside the pairing window, the first
//!   [`PAIRING_WINDOW_MS`](crate::PAIRING_WINDOW_MS) after a power-on reset
//!   ([`Device::pairing_open`](crate::Device::pairing_open)); later ones
//!   are refused (`bonds_refused`). Up to four host bonds are kept, the
//!   least recently used replaced first.
//! - [`BleEvent::Disconnected`] stops every motor (D21), disables telemetry in
//!   the Peripheral role (guide), returns to `Idle` and starts the radio
//!   again at once.
//! - [`BleEvent::MailboxWrite`] and [`BleEvent::CommandWrite`] are the GATT
//!   writes of D22 (Peripheral role, connected); [`BleEvent::Controller`] is a
//!   game-controller report (Central role, connected). Events that do not fit
//!   the role or the state are ignored and counted
//!   ([`Counters::ble_ignored`](crate::Counters)).
//! - A power-on reset with a link up first emits [`BleAction::Disconnect`];
//!   a `Disconnected` that the stack reports for it afterwards is ignored.

use crate::settings::{AddressKind, Bond};
use crate::time::Instant;
use roverhat_protocol::ble::{CommandResponse, Telemetry};
use roverhat_protocol::command::Throttle;
use roverhat_protocol::frame::RESPONSE_FRAME_LEN;

/// Something the outside world reports to the core.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input<'a> {
    /// Bytes received on the UART, in order; any split is fine.
    Uart(&'a [u8]),
    /// An event of the BLE stack.
    Ble(BleEvent<'a>),
    /// The level of push button SW1 changed. Only its level at a power-on
    /// reset matters: held selects the Peripheral role (D19, D12).
    Sw1(ButtonState),
}

/// The level of a push button.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ButtonState {
    /// Not pressed.
    #[default]
    Released,
    /// Held down.
    Pressed,
}

/// An event of the BLE stack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BleEvent<'a> {
    /// Scanning began (Central role, answer to [`BleAction::StartScanning`]).
    ScanStarted,
    /// Advertising began (Peripheral role, answer to
    /// [`BleAction::StartAdvertising`]).
    AdvertisingStarted,
    /// Scanning or advertising ended without a link (timeout or error).
    RadioStopped,
    /// A link is up: a host connected (Peripheral) or the game controller
    /// was connected (Central).
    Connected,
    /// The link went down.
    Disconnected,
    /// Bonding finished; the core stores the bond in NVM (D18). Central
    /// role: the controller's bond. Peripheral role: a host's bond, kept
    /// only inside the pairing window (D25).
    BondStored(Bond),
    /// Peripheral role: the link is now encrypted with the key of the host
    /// whose identity address this is. It may write Mailbox and Command if
    /// the core holds a bond with it (D25).
    HostEncrypted(PeerAddress),
    /// Central role: the link is now encrypted.
    EncryptionUp,
    /// Peripheral role: the host wrote the Mailbox characteristic (1..=20
    /// bytes, D22).
    MailboxWrite(&'a [u8]),
    /// Peripheral role: the host wrote the Command characteristic (2 bytes:
    /// the command id, D22); the command runs with the current mailbox.
    CommandWrite(&'a [u8]),
    /// Central role: a report from the game controller.
    Controller(StickReport),
}

/// The identity address of a BLE peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PeerAddress {
    /// The type of the address.
    pub kind: AddressKind,
    /// The address, least significant byte first as on the air.
    pub addr: [u8; 6],
}

/// Whether the connected host may write Mailbox and Command (D25).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HostAccess {
    /// The link is encrypted with the key of a bonded host.
    Granted,
    /// No host, or one not yet (or never) encrypted with a bonded key: a
    /// write is refused with the ATT error "insufficient authentication".
    InsufficientAuthentication,
}

/// The four stick axes of a game-controller report, raw int16.
///
/// Positive Y is "stick pushed forward"; the BLE glue maps the controller's
/// own convention to that.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct StickReport {
    /// Left stick X.
    pub lx: i16,
    /// Left stick Y (drives motors 1 and 3, D20).
    pub ly: i16,
    /// Right stick X.
    pub rx: i16,
    /// Right stick Y (drives motors 2 and 4, D20).
    pub ry: i16,
}

/// Something the board must do, or may log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    /// Send these bytes on the UART: one 39-byte response frame.
    Uart([u8; RESPONSE_FRAME_LEN]),
    /// Send a BLE notification to the connected host (Peripheral role).
    BleNotify(Notification),
    /// Tell the BLE stack to do something.
    Ble(BleAction),
    /// The applied throttles of motors 1..=4 changed; drive them so.
    Motors([Throttle; 4]),
    /// The colours of RGB1..=RGB4 changed; light them so.
    Leds(Leds),
    /// A settings record was written to NVM (for traces).
    NvmWrite(NvmWrite),
    /// A power-on reset happened now (D12). Everything volatile restarted;
    /// the radio, too, is to be reset.
    Reset(ResetCause),
}

/// A notification of the GATT profile (D22).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Notification {
    /// On the Command Response characteristic (4 bytes).
    CommandResponse(CommandResponse),
    /// On the Unsolicited Data characteristic (20 bytes, D15).
    Telemetry(Telemetry),
}

impl Notification {
    /// The bytes on the air: 4 for a command response, 20 for telemetry.
    #[must_use]
    pub fn to_bytes(&self) -> ([u8; 20], usize) {
        match self {
            Notification::CommandResponse(r) => {
                let mut out = [0u8; 20];
                let b = r.to_bytes();
                if let Some(dst) = out.get_mut(..b.len()) {
                    dst.copy_from_slice(&b);
                }
                (out, b.len())
            }
            Notification::Telemetry(t) => (t.to_bytes(), 20),
        }
    }
}

/// An instruction to the BLE stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BleAction {
    /// Central role: scan for a game controller and connect to it. With a
    /// bond, look for that controller and reuse its key.
    StartScanning {
        /// The stored bond, if any.
        bond: Option<Bond>,
    },
    /// Peripheral role: advertise the RoverHat Control service (D22).
    StartAdvertising,
    /// Drop the current link (sent before a power-on reset).
    Disconnect,
}

/// Why a power-on reset happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ResetCause {
    /// Power was applied (the device was created).
    PowerOn,
    /// An external reset ([`Device::reset`](crate::Device::reset)).
    External,
    /// 1 s after System Reset (0x0015, D10).
    SystemReset,
    /// 500 ms after Set Peripheral State or Set Motor CSA Gains (D10).
    SettingsChanged,
}

/// How an NVM write ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WriteOutcome {
    /// Written and read back intact.
    Verified,
    /// A call failed or the read-back differed (the command answers
    /// `FAILURE`, D11).
    Failed,
}

/// A settings record written to NVM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NvmWrite {
    /// The slot written (0 or 1).
    pub slot: u8,
    /// The record's sequence number.
    pub sequence: u32,
    /// How it ended.
    pub outcome: WriteOutcome,
}

pub use roverhat_protocol::ble::Role;

/// The BLE state the LEDs show (D19).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum BleState {
    /// Radio not searching, no link.
    #[default]
    Idle,
    /// Central role: scanning for a controller.
    Scanning,
    /// Peripheral role: advertising.
    Advertising,
    /// A link is up.
    Paired,
    /// Central role: a new bond was stored; link not yet encrypted.
    BondSaved,
    /// Central role: the link is encrypted.
    Encrypted,
}

impl BleState {
    /// `true` while a link is up.
    #[must_use]
    pub fn is_connected(self) -> bool {
        matches!(
            self,
            BleState::Paired | BleState::BondSaved | BleState::Encrypted
        )
    }
}

/// The colour of one RGB LED.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Color {
    /// Dark.
    #[default]
    Off,
    /// Blue only.
    Blue,
    /// Green only.
    Green,
    /// Blue and green together ("BLUE GREEN" of the guide, D19).
    Cyan,
}

impl Color {
    /// Which of the red, green and blue dies are lit.
    #[must_use]
    pub fn rgb(self) -> [bool; 3] {
        match self {
            Color::Off => [false, false, false],
            Color::Blue => [false, false, true],
            Color::Green => [false, true, false],
            Color::Cyan => [false, true, true],
        }
    }
}

/// The four status LEDs RGB1..=RGB4 (D1..D4 on the silk screen).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Leds(pub [Color; 4]);

impl Leds {
    /// The LEDs for `state` in `role`, per the guide's tables (D19).
    ///
    /// ```
    /// use roverhat_firmware::{BleState, Color, Leds, Role};
    /// use Color::{Blue, Cyan, Off};
    /// assert_eq!(Leds::show(Role::Central, BleState::BondSaved).0, [Blue, Blue, Blue, Cyan]);
    /// assert_eq!(Leds::show(Role::Central, BleState::Scanning).0, [Blue, Blue, Off, Off]);
    /// ```
    #[must_use]
    pub fn show(role: Role, state: BleState) -> Leds {
        use Color::{Blue, Cyan, Green, Off};
        let c = match role {
            Role::Central => Blue,
            Role::Peripheral => Green,
        };
        Leds(match state {
            BleState::Idle => [c, Off, Off, Off],
            BleState::Scanning | BleState::Advertising => [c, c, Off, Off],
            BleState::Paired => [c, c, c, Off],
            BleState::BondSaved => [c, c, c, Cyan],
            BleState::Encrypted => match role {
                Role::Central => [c, c, c, c],
                // Not reached: the Peripheral role has no encrypted state.
                Role::Peripheral => [c, c, c, Off],
            },
        })
    }
}

/// When a deadline of the core falls, for diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Deadlines {
    /// Motor 1..=4 finite timeouts (D8).
    pub motors: [Option<Instant>; 4],
    /// The pending power-on reset (D10).
    pub reset: Option<Instant>,
    /// The UART inter-byte timeout (D4).
    pub inter_byte: Option<Instant>,
    /// The next telemetry notification (D15).
    pub telemetry: Option<Instant>,
    /// The next radio restart after [`BleEvent::RadioStopped`].
    pub radio_retry: Option<Instant>,
}

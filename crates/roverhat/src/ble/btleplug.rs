//! The real radio: a [`BleLink`] over `btleplug` (cargo feature `ble`).
//!
//! The adapter is thin on purpose: scan for the board by name, address or
//! advertised service; connect; discover the RoverHat Control service;
//! subscribe to Command Response and Unsolicited Data; write Mailbox and
//! Command. Everything else (matching responses, retries, telemetry
//! pairing) is the client's, and is tested against a fake link.
//!
//! `btleplug` is asynchronous. The adapter owns a small current-thread
//! tokio runtime and blocks on it for each call, so the SDK stays blocking.
//! Background work of the Bluetooth stack runs while a call is blocked;
//! between calls, notifications wait in the stack's queues.
//!
//! On Linux this needs BlueZ at run time and `libdbus-1-dev` and
//! `pkg-config` to build.
//!
//! # Pairing with a board that enforces D25
//!
//! The board takes Mailbox and Command writes only from a bonded host over
//! an encrypted link (LE Secure Connections, "Just Works"), and it makes
//! new bonds only in the first 60 s after each power-on or reset (D25).
//! `btleplug` has no pairing call of its own: pairing is the operating
//! system's, and the link is encrypted by the system's Bluetooth stack
//! from the bond it keeps. So:
//!
//! - Pair once, inside the pairing window, with the system's tools: on
//!   Linux `bluetoothctl` (`scan on`, `pair ADDR`, `trust ADDR`); on
//!   Windows and macOS the Bluetooth settings, or the prompt the system
//!   shows when the first write is refused for want of authentication.
//! - After that, [`BtleplugLink`] connects as usual and the system encrypts
//!   the link from its bond before the first write goes out (BlueZ raises
//!   the security level when the board answers "insufficient
//!   authentication" and retries the write).
//! - A write that still fails with that error surfaces as a backend error
//!   of the write ([`BleError::Backend`]); the board changed nothing. Pair
//!   again (reset the board to open a window) and retry.
//!
//! The board keeps four host bonds, replacing the least recently used one;
//! a host it forgot must remove its old bond and pair again in a window.
//!
//! ```no_run
//! use roverhat::ble::btleplug::BtleplugLink;
//! use roverhat::{Rover, Switch};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), roverhat::Error> {
//! let link = BtleplugLink::builder()
//!     .name("RoverHat")
//!     .scan_timeout(Duration::from_secs(10))
//!     .connect()?;
//! let mut rover = Rover::over_ble(link);
//! for reading in rover.telemetry(Duration::from_secs(1))?.take(5) {
//!     println!("{:?}", reading?.accel_mps2());
//! }
//! # Ok(())
//! # }
//! ```

use std::pin::Pin;
use std::time::{Duration, Instant};

use btleplug::api::{
    Central as _, CentralEvent, Characteristic as GattCharacteristic, Manager as _,
    Peripheral as _, ScanFilter, ValueNotification, WriteType,
};
use btleplug::platform::{Manager, Peripheral, PeripheralId};
use futures_util::stream::{Stream, StreamExt};
use roverhat_protocol::command::Mailbox;
use tokio::runtime::Runtime;
use uuid::Uuid;

use super::{format_uuid, BleError, BleLink, Characteristic, GattUuids, LinkState, Notification};

fn backend(e: impl std::fmt::Display) -> BleError {
    BleError::Backend(e.to_string())
}

/// One device heard by [`scan`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Seen {
    /// Its address.
    pub address: String,
    /// Its advertised local name.
    pub name: Option<String>,
    /// Signal strength in dBm.
    pub rssi: Option<i16>,
    /// Whether it advertises the RoverHat Control service (D22), as a
    /// board in the Peripheral role does.
    pub roverhat: bool,
}

/// Listens for `duration` on the first adapter and returns what it heard,
/// RoverHats first, then by signal strength.
///
/// # Errors
/// [`BleError::NoAdapter`] or a backend error.
pub fn scan(duration: Duration) -> Result<Vec<Seen>, BleError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(backend)?;
    rt.block_on(async {
        let manager = Manager::new().await.map_err(backend)?;
        let adapter = manager
            .adapters()
            .await
            .map_err(backend)?
            .into_iter()
            .next()
            .ok_or(BleError::NoAdapter)?;
        adapter
            .start_scan(ScanFilter::default())
            .await
            .map_err(backend)?;
        tokio::time::sleep(duration).await;
        let _ = adapter.stop_scan().await;
        let mut seen = Vec::new();
        for p in adapter.peripherals().await.map_err(backend)? {
            let Ok(Some(props)) = p.properties().await else {
                continue;
            };
            seen.push(Seen {
                address: props.address.to_string(),
                name: props.local_name,
                rssi: props.rssi,
                roverhat: props
                    .services
                    .iter()
                    .any(|u| u.as_u128() == roverhat_protocol::ble::SERVICE),
            });
        }
        seen.sort_by(|a, b| b.roverhat.cmp(&a.roverhat).then(b.rssi.cmp(&a.rssi)));
        Ok(seen)
    })
}

/// How to recognise the board while scanning.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Target {
    /// The first device advertising the service UUID.
    Service,
    /// A device with this advertised local name.
    Name(String),
    /// A device with this address (`AA:BB:CC:DD:EE:FF`).
    Address(String),
}

impl std::fmt::Display for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Target::Service => f.write_str("the RoverHat Control service"),
            Target::Name(n) => write!(f, "name {n:?}"),
            Target::Address(a) => write!(f, "address {a}"),
        }
    }
}

/// Options for finding and connecting to a board; see
/// [`BtleplugLink::builder`].
#[derive(Debug, Clone)]
pub struct BtleplugBuilder {
    target: Target,
    uuids: GattUuids,
    scan_timeout: Duration,
    write_type: WriteType,
}

impl BtleplugBuilder {
    /// Connect to the device advertising this local name.
    #[must_use]
    pub fn name(mut self, name: impl Into<String>) -> Self {
        self.target = Target::Name(name.into());
        self
    }

    /// Connect to the device with this address (`AA:BB:CC:DD:EE:FF`).
    #[must_use]
    pub fn address(mut self, address: impl Into<String>) -> Self {
        self.target = Target::Address(address.into());
        self
    }

    /// Other characteristic UUIDs than those of D22.
    #[must_use]
    pub fn uuids(mut self, uuids: GattUuids) -> Self {
        self.uuids = uuids;
        self
    }

    /// How long to scan before giving up (default 10 s).
    #[must_use]
    pub fn scan_timeout(mut self, timeout: Duration) -> Self {
        self.scan_timeout = timeout;
        self
    }

    /// Write Mailbox and Command without response (faster; default is
    /// with response, which confirms each write at the ATT layer).
    #[must_use]
    pub fn write_without_response(mut self, without: bool) -> Self {
        self.write_type = if without {
            WriteType::WithoutResponse
        } else {
            WriteType::WithResponse
        };
        self
    }

    /// Scans, connects, discovers and subscribes.
    ///
    /// # Errors
    /// [`BleError::NoAdapter`], [`BleError::NotFound`],
    /// [`BleError::MissingCharacteristic`] or [`BleError::Backend`].
    pub fn connect(self) -> Result<BtleplugLink, BleError> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(backend)?;
        let p = rt.block_on(self.connect_async())?;
        Ok(BtleplugLink {
            rt,
            name: p.name,
            id: p.id,
            peripheral: p.peripheral,
            mailbox: p.mailbox,
            command: p.command,
            notifications: p.notifications,
            events: p.events,
            uuids: p.uuids,
            write_type: p.write_type,
            state: LinkState::Connected,
        })
    }

    async fn connect_async(&self) -> Result<Parts, BleError> {
        let manager = Manager::new().await.map_err(backend)?;
        let adapter = manager
            .adapters()
            .await
            .map_err(backend)?
            .into_iter()
            .next()
            .ok_or(BleError::NoAdapter)?;
        let events = adapter.events().await.map_err(backend)?;
        adapter
            .start_scan(ScanFilter::default())
            .await
            .map_err(backend)?;
        let service = Uuid::from_u128(self.uuids.service);
        let give_up = Instant::now() + self.scan_timeout;
        let peripheral = 'scan: loop {
            for p in adapter.peripherals().await.map_err(backend)? {
                let props = p.properties().await.map_err(backend)?.unwrap_or_default();
                let hit = match &self.target {
                    Target::Service => props.services.contains(&service),
                    Target::Name(n) => props.local_name.as_deref() == Some(n.as_str()),
                    Target::Address(a) => p.address().to_string().eq_ignore_ascii_case(a),
                };
                if hit {
                    break 'scan p;
                }
            }
            if Instant::now() >= give_up {
                let _ = adapter.stop_scan().await;
                return Err(BleError::NotFound {
                    target: self.target.to_string(),
                });
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        };
        let _ = adapter.stop_scan().await;
        peripheral.connect().await.map_err(backend)?;
        peripheral.discover_services().await.map_err(backend)?;
        let chars = peripheral.characteristics();
        let find = |uuid: u128| {
            chars
                .iter()
                .find(|c| c.uuid == Uuid::from_u128(uuid))
                .cloned()
                .ok_or_else(|| BleError::MissingCharacteristic {
                    uuid: format_uuid(uuid),
                })
        };
        let mailbox = find(self.uuids.mailbox)?;
        let command = find(self.uuids.command)?;
        let response = find(self.uuids.command_response)?;
        let unsolicited = find(self.uuids.unsolicited_data)?;
        peripheral.subscribe(&response).await.map_err(backend)?;
        peripheral.subscribe(&unsolicited).await.map_err(backend)?;
        let notifications = peripheral.notifications().await.map_err(backend)?;
        Ok(Parts {
            name: format!("ble {}", peripheral.address()),
            id: peripheral.id(),
            peripheral,
            mailbox,
            command,
            notifications,
            events,
            uuids: self.uuids,
            write_type: self.write_type,
        })
    }
}

type Notifications = Pin<Box<dyn Stream<Item = ValueNotification> + Send>>;
type Events = Pin<Box<dyn Stream<Item = CentralEvent> + Send>>;

struct Parts {
    name: String,
    id: PeripheralId,
    peripheral: Peripheral,
    mailbox: GattCharacteristic,
    command: GattCharacteristic,
    notifications: Notifications,
    events: Events,
    uuids: GattUuids,
    write_type: WriteType,
}

/// A connected board, through `btleplug`.
pub struct BtleplugLink {
    rt: Runtime,
    name: String,
    id: PeripheralId,
    peripheral: Peripheral,
    mailbox: GattCharacteristic,
    command: GattCharacteristic,
    notifications: Notifications,
    events: Events,
    uuids: GattUuids,
    write_type: WriteType,
    state: LinkState,
}

impl std::fmt::Debug for BtleplugLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BtleplugLink")
            .field("name", &self.name)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

impl BtleplugLink {
    /// Options for finding a board; by default the first device that
    /// advertises the RoverHat Control service of D22.
    #[must_use]
    pub fn builder() -> BtleplugBuilder {
        BtleplugBuilder {
            target: Target::Service,
            uuids: GattUuids::D22,
            scan_timeout: Duration::from_secs(10),
            write_type: WriteType::WithResponse,
        }
    }

    fn write(&mut self, which: WhichWrite, data: &[u8]) -> Result<(), BleError> {
        if self.state == LinkState::Disconnected {
            return Err(BleError::LinkLost);
        }
        let ch = match which {
            WhichWrite::Mailbox => &self.mailbox,
            WhichWrite::Command => &self.command,
        };
        let peripheral = &self.peripheral;
        let write_type = self.write_type;
        let result = self.rt.block_on(async {
            match peripheral.write(ch, data, write_type).await {
                Ok(()) => Ok(()),
                Err(e) => match peripheral.is_connected().await {
                    Ok(false) => Err(BleError::LinkLost),
                    _ => Err(backend(e)),
                },
            }
        });
        if result == Err(BleError::LinkLost) {
            self.state = LinkState::Disconnected;
        }
        result
    }
}

#[derive(Clone, Copy)]
enum WhichWrite {
    Mailbox,
    Command,
}

enum Woke {
    Note(Option<ValueNotification>),
    Central(Option<CentralEvent>),
    Timeout,
}

impl BleLink for BtleplugLink {
    fn write_mailbox(&mut self, mailbox: &Mailbox) -> Result<(), BleError> {
        self.write(WhichWrite::Mailbox, mailbox)
    }

    fn write_command(&mut self, command: [u8; 2]) -> Result<(), BleError> {
        self.write(WhichWrite::Command, &command)
    }

    fn recv(&mut self, deadline: Instant) -> Result<Option<Notification>, BleError> {
        loop {
            if self.state == LinkState::Disconnected {
                return Err(BleError::LinkLost);
            }
            let wait = deadline.saturating_duration_since(Instant::now());
            let notifications = &mut self.notifications;
            let events = &mut self.events;
            let woke = self.rt.block_on(async {
                tokio::select! {
                    biased;
                    n = notifications.next() => Woke::Note(n),
                    e = events.next() => Woke::Central(e),
                    () = tokio::time::sleep(wait) => Woke::Timeout,
                }
            });
            match woke {
                Woke::Timeout => return Ok(None),
                Woke::Note(None) | Woke::Central(None) => {
                    self.state = LinkState::Disconnected;
                    return Err(BleError::LinkLost);
                }
                Woke::Central(Some(CentralEvent::DeviceDisconnected(id))) if id == self.id => {
                    self.state = LinkState::Disconnected;
                    return Err(BleError::LinkLost);
                }
                Woke::Central(Some(_)) => {}
                Woke::Note(Some(n)) => {
                    let uuid = n.uuid.as_u128();
                    let characteristic = if uuid == self.uuids.command_response {
                        Characteristic::CommandResponse
                    } else if uuid == self.uuids.unsolicited_data {
                        Characteristic::UnsolicitedData
                    } else {
                        continue;
                    };
                    return Ok(Some(Notification {
                        characteristic,
                        value: n.value,
                    }));
                }
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    fn state(&self) -> LinkState {
        self.state
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

impl Drop for BtleplugLink {
    fn drop(&mut self) {
        if self.state == LinkState::Connected {
            let peripheral = &self.peripheral;
            let _ = self.rt.block_on(async {
                tokio::time::timeout(Duration::from_secs(1), peripheral.disconnect()).await
            });
        }
    }
}

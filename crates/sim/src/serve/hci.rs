//! `rover sim --hci HOST:PORT`: the twin's BLE role on a real BLE host
//! stack (`roverhat-ble` over trouble-host), through the HCI controller at
//! HOST:PORT (H4 over TCP; the twin is the TCP client). In the Central role
//! (the default) the twin looks for a HID-over-GATT game controller and
//! drives from it (D20); in the Peripheral role (`--peripheral`) it serves
//! the RoverHat Control service (D22, D25).
//!
//! The stack runs on a thread of its own (a single-threaded tokio runtime);
//! the twin stays in the serve loop. They meet in a [`Bridge`]:
//!
//! - the stack's events go to the serve loop, which feeds them to the
//!   firmware at its next step; the stack waits until that step has run
//!   (at most [`EVENT_WAIT`]), so an answer that depends on the event
//!   (the access to a write after the link was encrypted) sees it;
//! - after each step the serve loop publishes what the stack asks of the
//!   core (pairing window, host access, bonds) and hands over the
//!   notifications the core sent;
//! - a power-on reset of the twin (System Reset, the reset input) drops
//!   the stack's link as the board's reset would (D12), and in the Central
//!   role starts its scan over.
//!
//! The name advertised is [`NAME`]; the board's random static address is
//! [`ADDRESS`].

use std::collections::VecDeque;
use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use bt_hci_serial::SerialTransport;
use embassy_sync::blocking_mutex::raw::NoopRawMutex;
use embedded_io_adapters::tokio_1::FromTokio;
use roverhat_ble::central::{self, ControllerCore};
use roverhat_ble::peripheral::{self, Core};
use roverhat_firmware::{
    BleEvent, Bond, HostAccess, HostBonds, Notification, PeerAddress, Role, StickReport,
};
use roverhat_protocol::ble::{CommandResponse, Telemetry};
use trouble_host::prelude::ExternalController;

use crate::ble::Characteristic;
use crate::twin::Twin;

/// The advertised name.
pub const NAME: &str = "RoverHat-Twin";
/// The twin's random static address (the top two bits set, as the
/// specification asks of a static address).
pub const ADDRESS: [u8; 6] = [0x5A, 0x1F, 0x7E, 0x48, 0x52, 0xC7];
/// How long the stack waits for the serve loop to take an event.
pub const EVENT_WAIT: Duration = Duration::from_millis(500);

/// A BLE event with its bytes owned, to cross threads.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Event {
    ScanStarted,
    EncryptionUp,
    Controller(StickReport),
    AdvertisingStarted,
    Connected,
    Disconnected,
    BondStored(Bond),
    HostEncrypted(PeerAddress),
    Mailbox(Vec<u8>),
    Command(Vec<u8>),
}

#[derive(Debug)]
struct Shared {
    events: VecDeque<Event>,
    /// Events taken by the serve loop so far.
    taken: u64,
    /// Events queued so far.
    queued: u64,
    pairing_open: bool,
    access: HostAccess,
    bonds: HostBonds,
    controller_bond: Option<Bond>,
    notes: VecDeque<Notification>,
    disconnect: bool,
    linked: bool,
    /// Power-on resets of the core seen so far, and whether one since the
    /// Central role's stack last asked.
    resets: u32,
    restart: bool,
    failed: Option<String>,
}

/// The meeting point of the serve loop and the stack's thread.
#[derive(Debug, Clone)]
pub struct Bridge {
    inner: Arc<(Mutex<Shared>, Condvar)>,
}

impl Bridge {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        match self.inner.0.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        }
    }

    /// Connects to the controller at `addr` and starts the stack's thread
    /// in the Peripheral role of `twin`.
    ///
    /// # Errors
    /// A message if the twin is not in the Peripheral role, the address
    /// does not resolve or the connection is refused.
    pub fn start(addr: &str, twin: &mut Twin) -> Result<Bridge, String> {
        let role = twin.device().role();
        let target: SocketAddr = addr
            .to_socket_addrs()
            .map_err(|e| format!("--hci {addr}: {e}"))?
            .next()
            .ok_or_else(|| format!("--hci {addr}: no address"))?;
        let stream = std::net::TcpStream::connect_timeout(&target, Duration::from_secs(5))
            .map_err(|e| format!("--hci {addr}: {e}"))?;
        stream
            .set_nodelay(true)
            .and_then(|()| stream.set_nonblocking(true))
            .map_err(|e| format!("--hci {addr}: {e}"))?;
        twin.use_external_ble();
        let bridge = Bridge {
            inner: Arc::new((
                Mutex::new(Shared {
                    events: VecDeque::new(),
                    taken: 0,
                    queued: 0,
                    pairing_open: false,
                    access: HostAccess::InsufficientAuthentication,
                    bonds: HostBonds::EMPTY,
                    controller_bond: None,
                    notes: VecDeque::new(),
                    disconnect: false,
                    linked: false,
                    resets: twin.device().counters().resets,
                    restart: false,
                    failed: None,
                }),
                Condvar::new(),
            )),
        };
        bridge.publish(twin);
        let b = bridge.clone();
        std::thread::Builder::new()
            .name("roverhat-hci".into())
            .spawn(move || {
                let why = run_stack(stream, &b, role);
                b.lock().failed = Some(why);
            })
            .map_err(|e| format!("--hci: {e}"))?;
        Ok(bridge)
    }

    /// Why the stack stopped, if it did.
    #[must_use]
    pub fn failure(&self) -> Option<String> {
        self.lock().failed.clone()
    }

    /// One step of the serve loop: feeds the stack's events to the twin,
    /// then publishes the core's answers and notifications.
    pub fn pump(&self, twin: &mut Twin) {
        loop {
            let next = self.lock().events.pop_front();
            let Some(e) = next else { break };
            match &e {
                Event::ScanStarted => twin.ble_event(BleEvent::ScanStarted),
                Event::EncryptionUp => twin.ble_event(BleEvent::EncryptionUp),
                Event::Controller(r) => twin.ble_event(BleEvent::Controller(*r)),
                Event::AdvertisingStarted => twin.ble_event(BleEvent::AdvertisingStarted),
                Event::Connected => twin.ble_event(BleEvent::Connected),
                Event::Disconnected => twin.ble_event(BleEvent::Disconnected),
                Event::BondStored(b) => twin.ble_event(BleEvent::BondStored(*b)),
                Event::HostEncrypted(p) => twin.ble_event(BleEvent::HostEncrypted(*p)),
                Event::Mailbox(d) => twin.ble_event(BleEvent::MailboxWrite(d)),
                Event::Command(d) => twin.ble_event(BleEvent::CommandWrite(d)),
            }
            let mut s = self.lock();
            match e {
                Event::Connected => s.linked = true,
                Event::Disconnected => s.linked = false,
                _ => {}
            }
            s.taken += 1;
        }
        self.publish(twin);
        self.inner.1.notify_all();
    }

    fn publish(&self, twin: &mut Twin) {
        let notes = twin.take_notifications();
        let dev = twin.device();
        let mut s = self.lock();
        s.pairing_open = dev.pairing_open(dev.snapshot().now);
        s.access = dev.host_access();
        s.bonds = dev.settings().hosts;
        s.controller_bond = dev.settings().bond;
        // A reset of the board drops the link (D12).
        if s.linked && !dev.ble_state().is_connected() {
            s.disconnect = true;
            s.linked = false;
        }
        // In the Central role a reset also starts the scan over.
        let resets = dev.counters().resets;
        if resets != s.resets {
            s.resets = resets;
            s.restart = true;
        }
        for n in notes {
            let note = match n.characteristic {
                Characteristic::CommandResponse => CommandResponse::parse(&n.value)
                    .ok()
                    .map(Notification::CommandResponse),
                Characteristic::UnsolicitedData => {
                    Telemetry::parse(&n.value).ok().map(Notification::Telemetry)
                }
            };
            if let Some(note) = note {
                s.notes.push_back(note);
            }
        }
    }
}

/// The stack's side of the bridge.
struct BridgeCore {
    bridge: Bridge,
}

impl Core for BridgeCore {
    fn event(&mut self, event: BleEvent<'_>) {
        let owned = match event {
            BleEvent::ScanStarted => Event::ScanStarted,
            BleEvent::EncryptionUp => Event::EncryptionUp,
            BleEvent::Controller(r) => Event::Controller(r),
            BleEvent::AdvertisingStarted => Event::AdvertisingStarted,
            BleEvent::Connected => Event::Connected,
            BleEvent::Disconnected => Event::Disconnected,
            BleEvent::BondStored(b) => Event::BondStored(b),
            BleEvent::HostEncrypted(p) => Event::HostEncrypted(p),
            BleEvent::MailboxWrite(d) => Event::Mailbox(d.to_vec()),
            BleEvent::CommandWrite(d) => Event::Command(d.to_vec()),
            _ => return,
        };
        let mut s = self.bridge.lock();
        s.events.push_back(owned);
        s.queued += 1;
        let want = s.queued;
        // Wait for the serve loop to feed it and publish the result.
        let deadline = std::time::Instant::now() + EVENT_WAIT;
        while s.taken < want {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                break;
            }
            s = match self.bridge.inner.1.wait_timeout(s, left) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
    }
    fn pairing_open(&mut self) -> bool {
        self.bridge.lock().pairing_open
    }
    fn host_access(&mut self) -> HostAccess {
        self.bridge.lock().access
    }
    fn host_bonds(&mut self) -> HostBonds {
        self.bridge.lock().bonds
    }
    fn next_notification(&mut self) -> Option<Notification> {
        self.bridge.lock().notes.pop_front()
    }
    fn take_disconnect(&mut self) -> bool {
        std::mem::take(&mut self.bridge.lock().disconnect)
    }
}

impl ControllerCore for BridgeCore {
    fn event(&mut self, event: BleEvent<'_>) {
        Core::event(self, event);
    }
    fn controller_bond(&mut self) -> Option<Bond> {
        self.bridge.lock().controller_bond
    }
    fn take_disconnect(&mut self) -> bool {
        let mut s = self.bridge.lock();
        let asked = s.restart || s.disconnect;
        s.restart = false;
        s.disconnect = false;
        asked
    }
}

fn run_stack(stream: std::net::TcpStream, bridge: &Bridge, role: Role) -> String {
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => return format!("BLE runtime: {e}"),
    };
    rt.block_on(async {
        let stream = match tokio::net::TcpStream::from_std(stream) {
            Ok(s) => s,
            Err(e) => return format!("HCI socket: {e}"),
        };
        let (r, w) = tokio::io::split(stream);
        let transport: SerialTransport<NoopRawMutex, _, _> =
            SerialTransport::new(FromTokio::new(r), FromTokio::new(w));
        let controller: ExternalController<_, 10> = ExternalController::new(transport);
        let core = std::cell::RefCell::new(BridgeCore {
            bridge: bridge.clone(),
        });
        let ended = match role {
            Role::Peripheral => peripheral::run(controller, &core, NAME, ADDRESS)
                .await
                .map_err(|e| format!("{e:?}")),
            Role::Central => central::run(controller, &core, ADDRESS)
                .await
                .map_err(|e| format!("{e:?}")),
        };
        match ended {
            Ok(()) => "the BLE stack stopped".into(),
            Err(e) => format!("the BLE stack failed: {e}"),
        }
    })
}

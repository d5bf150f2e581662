//! The Central role over trouble-host: driving from a HID-over-GATT game
//! controller (D20).
//!
//! [`run`] scans for a device advertising the HID service (0x1812),
//! connects, pairs and bonds (LE Secure Connections), reads the report map
//! and finds the sticks in it ([`hid::StickLayout`]), then feeds every
//! input report to the core as a [`BleEvent::Controller`]. The core hears
//! the link as the guide's LED states want it: [`BleEvent::ScanStarted`],
//! [`BleEvent::Connected`], [`BleEvent::BondStored`] on a new bond,
//! [`BleEvent::EncryptionUp`], [`BleEvent::Disconnected`] (D19, D21). The
//! bond is the core's (D18): it is handed to the stack before scanning, so
//! a bonded controller re-encrypts without pairing again. When the core
//! goes through a power-on reset ([`ControllerCore::take_disconnect`]),
//! the link is dropped as the board's power-on would drop it, and
//! scanning starts over.
//!
//! # trouble-host 0.8 workaround
//!
//! `GattClient::subscribe` writes the CCCD before it listens, so the
//! controller's first notification can arrive before anyone listens and be
//! lost. Here the listener is made first ([`GattClient::listen`]) and the
//! CCCD written after it.

use core::cell::{Cell, RefCell};

use bt_hci::cmd::le::{
    LeAddDeviceToFilterAcceptList, LeClearFilterAcceptList, LeSetScanEnable, LeSetScanParams,
};
use bt_hci::controller::ControllerCmdSync;
use embassy_futures::join::join;
use embassy_futures::select::{select, select3, Either};
use embassy_time::Timer;
use roverhat_firmware::{BleEvent, Bond};
use trouble_host::prelude::*;

use crate::hid::StickLayout;
use crate::peripheral::{from_stack, to_stack};

/// HID service (Bluetooth SIG assigned number).
pub const HID_SERVICE: u16 = 0x1812;
/// Report Map characteristic.
const REPORT_MAP: u16 = 0x2A4B;
/// Report characteristic.
const REPORT: u16 = 0x2A4D;
/// The longest report map read.
pub const REPORT_MAP_MAX: usize = 512;

/// What the Central role needs of the firmware core.
pub trait ControllerCore {
    /// Feeds a BLE event.
    fn event(&mut self, event: BleEvent<'_>);
    /// The stored controller bond (D18).
    fn controller_bond(&mut self) -> Option<Bond>;
    /// `true` once when the core went through a power-on reset (D12): the
    /// link, if any, is dropped and scanning starts over. Polled every
    /// [`POLL_MS`]; a core that never resets under the stack keeps the
    /// default.
    fn take_disconnect(&mut self) -> bool {
        false
    }
}

/// How often [`ControllerCore::take_disconnect`] is polled, ms.
pub const POLL_MS: u64 = 5;

/// Returns once the core asks to start over.
async fn reset_requested<K: ControllerCore>(core: &RefCell<K>) {
    loop {
        Timer::after_millis(POLL_MS).await;
        if core.borrow_mut().take_disconnect() {
            return;
        }
    }
}

/// `true` if advertising data `ad` lists the 16-bit service `uuid`.
#[must_use]
pub fn advertises_service16(ad: &[u8], uuid: u16) -> bool {
    let want = uuid.to_le_bytes();
    let mut rest = ad;
    while let Some((&len, tail)) = rest.split_first() {
        let len = usize::from(len);
        let Some(field) = tail.get(..len) else {
            return false;
        };
        rest = tail.get(len..).unwrap_or(&[]);
        if let Some((&kind, data)) = field.split_first() {
            if (kind == 0x02 || kind == 0x03) && data.chunks_exact(2).any(|c| c == want) {
                return true;
            }
        }
        if len == 0 {
            return false;
        }
    }
    false
}

/// Remembers the first advertiser of the HID service.
#[derive(Default)]
struct Finder {
    found: Cell<Option<Address>>,
}

impl Finder {
    fn seen(&self, kind: AddrKind, addr: BdAddr, data: &[u8]) {
        if self.found.get().is_none() && advertises_service16(data, HID_SERVICE) {
            self.found.set(Some(Address { kind, addr }));
        }
    }
}

impl EventHandler for Finder {
    fn on_adv_reports(&self, mut reports: LeAdvReportsIter<'_>) {
        while let Some(Ok(r)) = reports.next() {
            self.seen(r.addr_kind, r.addr, r.data);
        }
    }

    // Controllers may report legacy advertising as extended reports.
    fn on_ext_adv_reports(&self, mut reports: LeExtAdvReportsIter<'_>) {
        while let Some(Ok(r)) = reports.next() {
            self.seen(r.addr_kind, r.addr, r.data);
        }
    }
}

/// Why [`run`] ended.
pub type RunError<E> = BleHostError<E>;

/// How input reports are subscribed to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Subscribe {
    /// Listen, then write the CCCD (the workaround; what [`run`] does).
    ListenFirst,
    /// trouble-host's own `GattClient::subscribe` (CCCD, then listen):
    /// kept to show the race the workaround avoids.
    Stack,
}

/// Serves the Central role through `controller` until the stack fails.
///
/// # Errors
/// When the controller or the host stack fails.
pub async fn run<C, K>(
    controller: C,
    core: &RefCell<K>,
    address: [u8; 6],
) -> Result<(), RunError<C::Error>>
where
    C: Controller
        + ControllerCmdSync<LeSetScanParams>
        + ControllerCmdSync<LeSetScanEnable>
        + ControllerCmdSync<LeClearFilterAcceptList>
        + ControllerCmdSync<LeAddDeviceToFilterAcceptList>,
    K: ControllerCore,
{
    run_with(controller, core, address, Subscribe::ListenFirst).await
}

/// [`run`], subscribing to input reports as `subscribe` says.
///
/// # Errors
/// When the controller or the host stack fails.
pub async fn run_with<C, K>(
    controller: C,
    core: &RefCell<K>,
    address: [u8; 6],
    subscribe: Subscribe,
) -> Result<(), RunError<C::Error>>
where
    C: Controller
        + ControllerCmdSync<LeSetScanParams>
        + ControllerCmdSync<LeSetScanEnable>
        + ControllerCmdSync<LeClearFilterAcceptList>
        + ControllerCmdSync<LeAddDeviceToFilterAcceptList>,
    K: ControllerCore,
{
    let mut resources: HostResources<DefaultPacketPool, 1, 4, 1, 2> = HostResources::new();
    let stack = trouble_host::new(controller, &mut resources)
        .set_random_address(Address::random(address))
        .set_io_capabilities(IoCapabilities::NoInputNoOutput)
        .build();
    if let Some(b) = core.borrow_mut().controller_bond() {
        let _ = stack.add_bond_information(to_stack(&b));
    }
    let finder = Finder::default();
    let mut runner = stack.runner();
    let mut central = stack.central();
    let app = async {
        loop {
            // A reset of the core asked for before this scan is spent.
            let _ = core.borrow_mut().take_disconnect();
            core.borrow_mut().event(BleEvent::ScanStarted);
            finder.found.set(None);
            let target = {
                let mut scanner = Scanner::new(&mut central);
                let _session = scanner
                    .scan(&ScanConfig {
                        active: true,
                        ..Default::default()
                    })
                    .await?;
                loop {
                    if let Some(a) = finder.found.get() {
                        break Some(a);
                    }
                    // A reset while scanning: scan again, from the start.
                    if core.borrow_mut().take_disconnect() {
                        break None;
                    }
                    Timer::after_millis(20).await;
                }
            };
            let Some(target) = target else { continue };
            let targets = [target];
            let conn = central
                .connect(&ConnectConfig {
                    connect_params: Default::default(),
                    scan_config: ScanConfig {
                        filter_accept_list: &targets,
                        ..Default::default()
                    },
                })
                .await?;
            core.borrow_mut().event(BleEvent::Connected);
            conn.set_bondable(true)?;
            conn.request_security()?;
            let mut up = false;
            let mut reset = false;
            while !up && !reset {
                let event = match select(conn.next(), reset_requested(core)).await {
                    Either::First(e) => e,
                    Either::Second(()) => {
                        reset = true;
                        continue;
                    }
                };
                match event {
                    ConnectionEvent::PairingComplete { bond, .. } => {
                        if let Some(b) = bond.as_ref().and_then(from_stack) {
                            core.borrow_mut().event(BleEvent::BondStored(b));
                        }
                        core.borrow_mut().event(BleEvent::EncryptionUp);
                        up = true;
                    }
                    // From the stored bond; a fresh pairing reports its
                    // bond with PairingComplete, which follows.
                    ConnectionEvent::Encrypted { bond: Some(_), .. } => {
                        core.borrow_mut().event(BleEvent::EncryptionUp);
                        up = true;
                    }
                    ConnectionEvent::Disconnected { .. } | ConnectionEvent::PairingFailed(_) => {
                        break;
                    }
                    ConnectionEvent::RequestConnectionParams(req) => {
                        let _ = req.accept(None, &stack).await;
                    }
                    _ => {}
                }
            }
            if up {
                let client = GattClient::<C, DefaultPacketPool, 8>::new(&stack, &conn).await?;
                let drive = async {
                    let _ = select(client.task(), drive(&client, core, subscribe)).await;
                };
                let down = async {
                    loop {
                        if let ConnectionEvent::Disconnected { .. } = conn.next().await {
                            return;
                        }
                    }
                };
                // The link ends when the controller goes away, or when the
                // core resets (D12: a power-on reset drops it).
                select3(drive, down, reset_requested(core)).await;
            }
            conn.disconnect();
            core.borrow_mut().event(BleEvent::Disconnected);
        }
        #[allow(unreachable_code)]
        Ok::<(), RunError<C::Error>>(())
    };
    let (ran, served) = join(runner.run_with_handler(&finder), app).await;
    ran?;
    served
}

async fn drive<C: Controller, K: ControllerCore>(
    client: &GattClient<'_, C, DefaultPacketPool, 8>,
    core: &RefCell<K>,
    subscribe: Subscribe,
) -> Result<(), BleHostError<C::Error>> {
    let services = client
        .services_by_uuid(&Uuid::new_short(HID_SERVICE))
        .await?;
    let Some(service) = services.first().cloned() else {
        return Ok(());
    };
    let map: Characteristic<[u8]> = client
        .characteristic_by_uuid(&service, &Uuid::new_short(REPORT_MAP))
        .await?;
    let mut buf = [0u8; REPORT_MAP_MAX];
    let len = client.read_handle_blob(map.handle, 0, &mut buf).await?;
    let Ok(layout) = StickLayout::parse(buf.get(..len).unwrap_or(&[])) else {
        return Ok(());
    };
    let report: Characteristic<[u8]> = client
        .characteristic_by_uuid(&service, &Uuid::new_short(REPORT))
        .await?;
    let mut listener = match subscribe {
        Subscribe::ListenFirst => {
            // Workaround: listen first, then write the CCCD.
            let l = client.listen(&report)?;
            if let Some(cccd) = report.cccd_handle {
                client.write_handle(cccd, &1u16.to_le_bytes()).await?;
            }
            l
        }
        Subscribe::Stack => client.subscribe(&report, false).await?,
    };
    loop {
        let n = listener.next().await;
        if let Some(sticks) = layout.sticks(n.as_ref()) {
            core.borrow_mut().event(BleEvent::Controller(sticks));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_hid_service_in_advertising_data() {
        // Flags, complete list of 16-bit UUIDs (HID, Battery), a name.
        let ad = [
            2, 0x01, 0x06, 5, 0x03, 0x12, 0x18, 0x0F, 0x18, 3, 0x09, b'X', b'b',
        ];
        assert!(advertises_service16(&ad, HID_SERVICE));
        assert!(advertises_service16(&ad, 0x180F));
        assert!(!advertises_service16(&ad, 0x1810));
        // Cut short or with a zero length: no panic, no match.
        for n in 0..ad.len() {
            let _ = advertises_service16(&ad[..n], HID_SERVICE);
        }
        assert!(!advertises_service16(&[0, 0, 0], HID_SERVICE));
    }
}

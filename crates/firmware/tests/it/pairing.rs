//! Pairing and bonding in the Peripheral role (D25): commands over BLE only
//! from a bonded host on an encrypted link, new bonds only in the pairing
//! window after each boot, four host bonds kept least recently used first,
//! persisted in the settings (D18).

use crate::common;

use common::{t, Bench, HOST};
use roverhat_firmware::hal::RamNvm;
use roverhat_firmware::settings::{self, AddressKind, Bond, Security};
use roverhat_firmware::{
    BleEvent, ButtonState, HostAccess, Output, PeerAddress, PAIRING_WINDOW_MS,
};
use roverhat_protocol::command::{Command, Switch};
use roverhat_protocol::ResponseCode;

fn host(n: u8) -> Bond {
    Bond {
        peer: [n, 0x22, 0x33, 0x44, 0x55, 0xC6],
        kind: AddressKind::Random,
        key: [n; 16],
        irk: Some([0x80 | n; 16]),
        security: Security::Encrypted,
    }
}

fn addr(b: Bond) -> PeerAddress {
    PeerAddress {
        kind: b.kind,
        addr: b.peer,
    }
}

/// Writes a command over GATT; returns the motors and whether a Command
/// Response was notified.
fn gatt_moves(b: &mut Bench, cmd: Command) -> ([i8; 4], usize) {
    let rsp = b.gatt(cmd);
    (b.motors(), rsp.len())
}

#[test]
fn d25_unencrypted_writes_are_refused_and_change_nothing() {
    let mut b = Bench::peripheral();
    b.connect_unpaired();
    assert_eq!(b.dev.host_access(), HostAccess::InsufficientAuthentication);
    assert_eq!(gatt_moves(&mut b, Command::SetMotor1(t(50))), ([0; 4], 0));
    // Mailbox and Command writes: two refusals.
    assert_eq!(b.snap().counters.ble_refused, 2);
    assert_eq!(b.snap().counters.ble_commands, 0);
    // The refused mailbox write left the mailbox as it was: once paired, a
    // bare Command write runs with the zero mailbox of the new link.
    b.pair_host(HOST);
    assert_eq!(b.dev.host_access(), HostAccess::Granted);
    let from = b.log.len();
    b.ble(BleEvent::CommandWrite(&0x0010u16.to_le_bytes()));
    let rsp = b.notifications_from(from);
    assert_eq!(rsp.len(), 1);
    assert_eq!(rsp[0].code, ResponseCode::Success);
    assert_eq!(b.motors(), [0; 4]);
    assert_eq!(
        gatt_moves(&mut b, Command::SetMotor1(t(50))),
        ([50, 0, 0, 0], 1)
    );
}

#[test]
fn d25_encrypted_but_not_bonded_is_refused() {
    // A host that paired without bonding (or with a key the board does not
    // hold) encrypts the link but may not command.
    let mut b = Bench::peripheral();
    b.connect_unpaired();
    b.ble(BleEvent::HostEncrypted(addr(host(7))));
    assert_eq!(b.dev.host_access(), HostAccess::InsufficientAuthentication);
    assert_eq!(gatt_moves(&mut b, Command::SetMotor2(t(20))), ([0; 4], 0));
    // Bonded but the link not (yet) encrypted: refused too.
    let mut b = Bench::peripheral();
    b.connect_unpaired();
    b.ble(BleEvent::BondStored(host(7)));
    assert_eq!(b.dev.host_access(), HostAccess::InsufficientAuthentication);
    assert_eq!(gatt_moves(&mut b, Command::SetMotor2(t(20))), ([0; 4], 0));
    b.ble(BleEvent::HostEncrypted(addr(host(7))));
    assert_eq!(
        gatt_moves(&mut b, Command::SetMotor2(t(20))),
        ([0, 20, 0, 0], 1)
    );
}

#[test]
fn d25_same_address_other_type_is_another_host() {
    let mut b = Bench::peripheral();
    b.connect_host();
    b.ble(BleEvent::Disconnected);
    b.connect_unpaired();
    b.ble(BleEvent::HostEncrypted(PeerAddress {
        kind: AddressKind::Public,
        addr: HOST.peer,
    }));
    assert_eq!(b.dev.host_access(), HostAccess::InsufficientAuthentication);
}

#[test]
fn d25_pairing_window_is_60_s_after_each_boot() {
    assert_eq!(PAIRING_WINDOW_MS, 60_000);
    let mut b = Bench::peripheral();
    assert!(b.dev.pairing_open(b.now));
    b.run_to_ms(59_999);
    assert!(b.dev.pairing_open(b.now));
    b.connect_unpaired();
    b.ble(BleEvent::BondStored(host(1)));
    assert_eq!(b.snap().settings.hosts.len(), 1);
    b.ble(BleEvent::Disconnected);

    b.run_to_ms(60_000);
    assert!(!b.dev.pairing_open(b.now));
    b.connect_unpaired();
    b.ble(BleEvent::BondStored(host(2)));
    b.ble(BleEvent::HostEncrypted(addr(host(2))));
    assert_eq!(b.snap().counters.bonds_refused, 1);
    assert_eq!(b.snap().settings.hosts.len(), 1);
    assert_eq!(gatt_moves(&mut b, Command::SetMotor1(t(10))), ([0; 4], 0));
    b.ble(BleEvent::Disconnected);

    // The host bonded inside the window still commands after it.
    b.connect_unpaired();
    b.ble(BleEvent::HostEncrypted(addr(host(1))));
    assert_eq!(
        gatt_moves(&mut b, Command::SetMotor1(t(10))),
        ([10, 0, 0, 0], 1)
    );

    // A reset (System Reset over BLE) opens a new window from its instant.
    assert_eq!(b.gatt(Command::SystemReset)[0].code, ResponseCode::Success);
    b.run_for_ms(1000);
    let boot = b.now;
    assert!(b.dev.pairing_open(b.now));
    assert_eq!(
        b.dev.pairing_window_end().as_millis(),
        boot.as_millis() + 60_000
    );
    b.connect_unpaired();
    b.ble(BleEvent::BondStored(host(2)));
    assert_eq!(b.snap().settings.hosts.len(), 2);
}

#[test]
fn d25_no_pairing_window_in_the_central_role() {
    let mut b = Bench::new();
    assert!(!b.dev.pairing_open(b.now));
    assert_eq!(b.dev.host_access(), HostAccess::InsufficientAuthentication);
    b.ble(BleEvent::ScanStarted);
    b.ble(BleEvent::Connected);
    b.ble(BleEvent::HostEncrypted(addr(HOST)));
    assert_eq!(b.snap().counters.ble_ignored, 1);
    // The controller bond goes to its own field, not to the host bonds.
    b.ble(BleEvent::BondStored(host(3)));
    assert_eq!(b.snap().settings.bond, Some(host(3)));
    assert!(b.snap().settings.hosts.is_empty());
}

#[test]
fn d25_four_bonds_least_recently_used_replaced() {
    let mut b = Bench::peripheral();
    for n in 1..=4 {
        b.connect_unpaired();
        b.pair_host(host(n));
        b.ble(BleEvent::Disconnected);
    }
    // Host 1 comes back: now most recently used; host 2 is the oldest.
    b.connect_unpaired();
    b.pair_host(host(1));
    b.ble(BleEvent::Disconnected);
    b.connect_unpaired();
    b.pair_host(host(5));
    b.ble(BleEvent::Disconnected);
    let keys: Vec<u8> = b.snap().settings.hosts.iter().map(|h| h.key[0]).collect();
    assert_eq!(keys, [5, 1, 4, 3]);
    // Host 2 lost its bond: encrypted (with a key the board forgot), refused.
    b.connect_unpaired();
    b.ble(BleEvent::HostEncrypted(addr(host(2))));
    assert_eq!(b.dev.host_access(), HostAccess::InsufficientAuthentication);
}

#[test]
fn d25_bonds_survive_a_power_cycle_and_keep_the_controller_bond_apart() {
    let controller = Bond::new([0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF], [9; 16]);
    // Central role first: the controller bonds.
    let mut b = Bench::new();
    b.ble(BleEvent::ScanStarted);
    b.ble(BleEvent::Connected);
    b.ble(BleEvent::BondStored(controller));
    // Then a Peripheral-role boot: two hosts bond.
    let mut b = b.power_cycle(ButtonState::Pressed);
    for n in [1, 2] {
        b.connect_unpaired();
        b.pair_host(host(n));
        b.ble(BleEvent::Disconnected);
    }
    // After the window and a power cycle, host 1 reconnects from its bond.
    b.run_to_ms(120_000);
    let mut b = b.power_cycle(ButtonState::Pressed);
    b.run_to_ms(61_000);
    assert!(!b.dev.pairing_open(b.now));
    let s = b.snap().settings;
    assert_eq!(s.bond, Some(controller));
    assert_eq!(
        s.hosts.iter().copied().collect::<Vec<_>>(),
        [host(2), host(1)]
    );
    b.connect_unpaired();
    b.ble(BleEvent::HostEncrypted(addr(host(1))));
    assert_eq!(
        gatt_moves(&mut b, Command::SetMotor4(t(-40))),
        ([0, 0, 0, -40], 1)
    );
    // Using host 1 made it the most recent, in NVM too.
    let mem = b.dev.into_board().nvm.mem;
    let mut mem2: RamNvm<{ common::NVM_LEN }> = mem;
    let stored = settings::load(&mut mem2).settings;
    assert_eq!(stored.hosts.iter().next(), Some(&host(1)));
}

#[test]
fn d25_a_known_host_reconnecting_writes_nvm_only_when_the_order_changes() {
    let mut b = Bench::peripheral();
    b.connect_host();
    b.ble(BleEvent::Disconnected);
    let writes = b.snap().counters.nvm_writes;
    b.take();
    b.connect_host();
    assert_eq!(b.snap().counters.nvm_writes, writes);
    assert!(!b.take().iter().any(|o| matches!(o, Output::NvmWrite(_))));
}

#[test]
fn d25_telemetry_notifies_only_a_bonded_encrypted_host() {
    let mut b = Bench::peripheral();
    // Enabled over the UART (physical access needs no pairing).
    assert_eq!(
        b.cmd(Command::ControlTelemetry(Switch::On)),
        ResponseCode::Success
    );
    b.connect_unpaired();
    b.run_to_ms(5000);
    assert!(b.telemetry_log().is_empty());
    b.pair_host(HOST);
    b.run_to_ms(6100);
    assert_eq!(b.telemetry_log().len(), 2);
}

#[test]
fn d25_uart_needs_no_pairing() {
    let mut b = Bench::peripheral();
    b.connect_unpaired();
    assert_eq!(b.cmd(Command::SetMotor3(t(30))), ResponseCode::Success);
    assert_eq!(b.motors(), [0, 0, 30, 0]);
}

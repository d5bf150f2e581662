//! The device's BLE side: link events from the stack, the Peripheral
//! role's bonds and access rule (D25), the Central role's game controller
//! (D20), and stopping on link loss (D21).

use super::*;

impl<B: Board> Device<B> {
    pub(super) fn ignore(&mut self) {
        bump(&mut self.counters.ble_ignored);
    }

    pub(super) fn on_ble(&mut self, event: BleEvent<'_>) {
        let central = self.role == Role::Central;
        let connected = self.ble.is_connected();
        match event {
            BleEvent::ScanStarted if central && self.ble == BleState::Idle => {
                self.timers.clear(Timer::RadioRetry);
                self.set_ble(BleState::Scanning);
            }
            BleEvent::AdvertisingStarted if !central && self.ble == BleState::Idle => {
                self.timers.clear(Timer::RadioRetry);
                self.set_ble(BleState::Advertising);
            }
            BleEvent::RadioStopped if !connected => {
                self.set_ble(BleState::Idle);
                let at = self.now + Duration::from_millis(RADIO_RETRY_MS);
                self.timers.arm(Timer::RadioRetry, at);
            }
            BleEvent::Connected if !connected => {
                self.timers.clear(Timer::RadioRetry);
                self.mailbox = [0; MAILBOX_LEN];
                self.host = None;
                self.set_ble(BleState::Paired);
                self.update_telemetry_schedule();
            }
            BleEvent::Disconnected if connected => {
                // D21: a lost link stops every motor at once, in either role.
                for i in 0..4 {
                    self.timers.clear(Timer::Motor(i));
                }
                self.set_motors([Throttle::ZERO; 4]);
                if !central {
                    self.telemetry = Switch::Off;
                }
                self.sticks = StickReport::default();
                self.host = None;
                self.set_ble(BleState::Idle);
                self.update_telemetry_schedule();
                self.start_radio();
            }
            BleEvent::BondStored(bond) if !central && connected => self.host_bonded(bond),
            BleEvent::HostEncrypted(peer) if !central && connected => {
                self.host = Some(peer);
                if let Some(bond) = self.active.hosts.find(peer.kind, peer.addr).copied() {
                    self.remember_host(bond);
                }
                self.update_telemetry_schedule();
            }
            BleEvent::BondStored(bond) if central && connected => {
                let mut new = self.stored;
                new.bond = Some(bond);
                if self.store(new).is_ok() {
                    self.active.bond = Some(bond);
                    if self.ble == BleState::Paired {
                        self.set_ble(BleState::BondSaved);
                    }
                }
            }
            BleEvent::EncryptionUp
                if central && matches!(self.ble, BleState::Paired | BleState::BondSaved) =>
            {
                self.set_ble(BleState::Encrypted);
            }
            BleEvent::MailboxWrite(_) | BleEvent::CommandWrite(_)
                if !central && connected && self.host_access() != HostAccess::Granted =>
            {
                // D25: nothing changes, not even the mailbox.
                bump(&mut self.counters.ble_refused);
            }
            BleEvent::MailboxWrite(bytes) if !central && connected => {
                match parse_mailbox_write(bytes) {
                    Ok(mb) => self.mailbox = mb,
                    Err(_) => self.ignore(),
                }
            }
            BleEvent::CommandWrite(bytes) if !central && connected => {
                match parse_command_write(bytes) {
                    Ok(id) => {
                        bump(&mut self.counters.ble_commands);
                        let mailbox = self.mailbox;
                        self.run_and_respond(Origin::Ble, id, &mailbox);
                    }
                    Err(_) => self.ignore(),
                }
            }
            BleEvent::Controller(report) if central && connected => self.drive(report),
            _ => self.ignore(),
        }
    }

    /// D25: a host finished bonding.
    pub(super) fn host_bonded(&mut self, bond: Bond) {
        if !self.pairing_open(self.now) {
            bump(&mut self.counters.bonds_refused);
            return;
        }
        self.remember_host(bond);
        self.update_telemetry_schedule();
    }

    /// Makes `bond` the most recently used host bond, in NVM too, unless it
    /// already is. The bond applies at once even if NVM refuses it (then it
    /// lasts until the next power-on reset, counted in `nvm_failures`).
    pub(super) fn remember_host(&mut self, bond: Bond) {
        if self.active.hosts.iter().next() == Some(&bond) {
            return;
        }
        self.active.hosts.touch(bond);
        let mut new = self.stored;
        new.hosts.touch(bond);
        // A failed write is counted by `store`; the link keeps the bond.
        let _ = self.store(new);
    }

    /// D20: tank drive from the sticks through the stored dead zones.
    pub(super) fn drive(&mut self, r: StickReport) {
        let dz = self.active.dead_zones;
        self.sticks = StickReport {
            lx: dead_zone(r.lx, dz.left_x),
            ly: dead_zone(r.ly, dz.left_y),
            rx: dead_zone(r.rx, dz.right_x),
            ry: dead_zone(r.ry, dz.right_y),
        };
        let left = stick_throttle(r.ly, dz.left_y);
        let right = stick_throttle(r.ry, dz.right_y);
        for i in 0..4 {
            self.timers.clear(Timer::Motor(i));
        }
        bump(&mut self.counters.stick_reports);
        self.set_motors([left, right, left, right]);
    }
}

//! The settings store through the device (D18), including a power cut at
//! every single write step.

use crate::common;

use common::{Bench, NvmFault, NVM_LEN};
use roverhat_firmware::hal::{RamNvm, NVM_WRITE_MAX};
use roverhat_firmware::settings::{self, Bond, Settings, WRITES_PER_SAVE};
use roverhat_firmware::{BleEvent, ButtonState, Output, WriteOutcome};
use roverhat_protocol::command::{Command, CsaGain, DeadZones, Peripheral, Switch};
use roverhat_protocol::ResponseCode;

fn dz(v: u16) -> DeadZones {
    DeadZones {
        left_x: v,
        left_y: v + 1,
        right_x: v + 2,
        right_y: v + 3,
    }
}

#[test]
fn d18_defaults_without_a_valid_record() {
    let b = Bench::new();
    let s = b.snap().settings;
    assert_eq!(s, Settings::DEFAULT);
    assert_eq!(s.modi, Switch::Off);
    assert_eq!(s.dead_zones, DeadZones::DEFAULT);
    assert_eq!(s.dead_zones.left_x, 20);
    assert_eq!(s.gains, [CsaGain::G2; 4]);
    assert_eq!(s.bond, None);
    assert_eq!(b.snap().nvm_slot, None);
    // Garbage in the NVM is no record either.
    let mut mem = RamNvm::<NVM_LEN>::new();
    for (i, byte) in mem.as_bytes_mut().iter_mut().enumerate() {
        *byte = (i * 7) as u8;
    }
    let b = Bench::boot(mem, ButtonState::Released);
    assert_eq!(b.snap().settings, Settings::DEFAULT);
}

#[test]
fn d18_settings_survive_a_power_cycle() {
    let mut b = Bench::new();
    assert_eq!(b.cmd(Command::SetDeadZones(dz(100))), ResponseCode::Success);
    // Dead zones apply at once.
    assert_eq!(b.snap().settings.dead_zones, dz(100));
    b.cmd(Command::SetCsaGains([CsaGain::G1; 4]));
    b.run_to_ms(500);
    b.cmd(Command::SetPeripheralState {
        peripheral: Peripheral::Modi,
        state: Switch::On,
    });
    b.run_to_ms(1000);
    let b = b.power_cycle(ButtonState::Released);
    let s = b.snap().settings;
    assert_eq!(s.dead_zones, dz(100));
    assert_eq!(s.gains, [CsaGain::G1; 4]);
    assert_eq!(s.modi, Switch::On);
    assert_eq!(b.snap().nvm_slot.map(|x| x.sequence), Some(3));
}

#[test]
fn d18_writes_are_small_and_logged() {
    let mut b = Bench::new();
    b.cmd(Command::SetDeadZones(dz(5)));
    let nvm = &b.dev.board().nvm;
    assert_eq!(nvm.writes, WRITES_PER_SAVE);
    assert!(nvm.max_chunk <= NVM_WRITE_MAX);
    let writes: Vec<_> = b
        .take()
        .into_iter()
        .filter_map(|o| match o {
            Output::NvmWrite(w) => Some(w),
            _ => None,
        })
        .collect();
    assert_eq!(writes.len(), 1);
    assert_eq!(writes[0].outcome, WriteOutcome::Verified);
    assert_eq!((writes[0].slot, writes[0].sequence), (0, 1));
}

/// Boots from `mem`, cuts power after `k` NVM write calls of one settings
/// update, boots again and returns what that boot sees.
fn update_with_power_cut(mem: RamNvm<NVM_LEN>, k: usize, update: Command) -> Settings {
    let mut b = Bench::boot(mem, ButtonState::Released);
    b.dev.board_mut().nvm.fault = NvmFault::PowerCutAfter(k);
    b.cmd(update);
    b.power_cycle(ButtonState::Released).snap().settings
}

fn prepared(old: &Settings, history: usize) -> RamNvm<NVM_LEN> {
    // `history` earlier saves so both slots hold records.
    let mut mem = RamNvm::<NVM_LEN>::new();
    let mut cur = None;
    for i in 0..history {
        let mut s = *old;
        s.dead_zones.left_x = 1000 + i as u16;
        cur = Some(settings::save(&mut mem, cur, &s).unwrap());
    }
    cur = Some(settings::save(&mut mem, cur, old).unwrap());
    let _ = cur;
    mem
}

#[test]
fn d18_power_cut_at_every_write_step_gives_old_or_new() {
    let mut old = Settings::DEFAULT;
    old.dead_zones = dz(300);
    old.gains = [CsaGain::G0_5; 4];
    old.bond = Some(Bond::new([9; 6], [3; 16]));
    // Host bonds fill most of the grown record (D25): a cut must not tear
    // them either.
    for n in 1..=4u8 {
        let mut h = common::HOST;
        h.peer[0] = n;
        old.hosts.touch(h);
    }
    let updates = [
        Command::SetDeadZones(dz(7)),
        Command::SetCsaGains([CsaGain::G0_25, CsaGain::G1, CsaGain::G2, CsaGain::G0_5]),
        Command::SetPeripheralState {
            peripheral: Peripheral::Modi,
            state: Switch::On,
        },
    ];
    for history in [0, 1, 2, 5] {
        for update in updates {
            let mut new = old;
            match update {
                Command::SetDeadZones(d) => new.dead_zones = d,
                Command::SetCsaGains(g) => new.gains = g,
                Command::SetPeripheralState { state, .. } => new.modi = state,
                other => panic!("not a settings command: {other:?}"),
            }
            let mut seen_old = 0;
            let mut seen_new = 0;
            for k in 0..=WRITES_PER_SAVE + 1 {
                let got = update_with_power_cut(prepared(&old, history), k, update);
                if got == old {
                    seen_old += 1;
                } else if got == new {
                    seen_new += 1;
                } else {
                    panic!("history {history}, {update:?}, cut after {k}: {got:?}");
                }
                // Only a complete write (all calls) gives the new settings.
                assert_eq!(got == new, k >= WRITES_PER_SAVE, "k = {k}");
            }
            assert_eq!(seen_old, WRITES_PER_SAVE);
            assert_eq!(seen_new, 2);
        }
    }
}

#[test]
fn d18_repeated_cuts_then_a_good_write() {
    // Cut every update at a different step; the store keeps working.
    let mut mem = prepared(&Settings::DEFAULT, 1);
    let mut expect = Settings::DEFAULT;
    for (round, k) in [3usize, 0, 13, 1, 7, 14, 2, 14, 12].into_iter().enumerate() {
        let mut b = Bench::boot(mem, ButtonState::Released);
        assert_eq!(b.snap().settings, expect, "round {round}");
        b.dev.board_mut().nvm.fault = NvmFault::PowerCutAfter(k);
        let d = dz(round as u16 * 10);
        b.cmd(Command::SetDeadZones(d));
        if k >= WRITES_PER_SAVE {
            expect.dead_zones = d;
        }
        mem = b.dev.into_board().nvm.mem;
    }
    let b = Bench::boot(mem, ButtonState::Released);
    assert_eq!(b.snap().settings, expect);
}

#[test]
fn d18_a_corrupted_newest_slot_falls_back_to_the_other() {
    let mut b = Bench::new();
    b.cmd(Command::SetDeadZones(dz(1)));
    b.cmd(Command::SetDeadZones(dz(2)));
    let mut mem = b.dev.into_board().nvm.mem;
    // The newest record (sequence 2) is in slot 1; damage it.
    mem.as_bytes_mut()[settings::SLOT_LEN + 10] ^= 0xFF;
    let b = Bench::boot(mem, ButtonState::Released);
    assert_eq!(b.snap().settings.dead_zones, dz(1));
}

#[test]
fn d18_bond_is_stored_and_offered_to_the_stack() {
    let bond = Bond::new([0xC0, 1, 2, 3, 4, 5], [0x5A; 16]);
    let mut b = Bench::new();
    b.ble(BleEvent::ScanStarted);
    b.ble(BleEvent::Connected);
    b.ble(BleEvent::BondStored(bond));
    assert_eq!(b.snap().settings.bond, Some(bond));
    let mut b = b.power_cycle(ButtonState::Released);
    assert_eq!(b.snap().settings.bond, Some(bond));
    assert!(b
        .take()
        .contains(&Output::Ble(roverhat_firmware::BleAction::StartScanning {
            bond: Some(bond)
        })));
}

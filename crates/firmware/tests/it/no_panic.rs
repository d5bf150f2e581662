//! Arbitrary input sequences: nothing panics, nothing hangs, and the
//! invariants of the calling rule hold.

use crate::common;

use common::{board, t};
use proptest::prelude::*;
use roverhat_firmware::hal::RamNvm;
use roverhat_firmware::{
    BleEvent, BleState, ButtonState, Device, Input, Instant, Notification, Output, Role,
    StickReport, OUTPUT_CAPACITY,
};
use roverhat_protocol::command::{Command, TimedThrottle, Timeout};
use roverhat_protocol::frame::CommandFrame;

#[derive(Debug, Clone)]
enum Op {
    Uart(Vec<u8>),
    Frame(u16, Vec<u8>),
    Scan,
    Adv,
    Stopped,
    Up,
    Down,
    Bond,
    Encrypt,
    Mailbox(Vec<u8>),
    CommandWrite(Vec<u8>),
    Sticks(i16, i16, i16, i16),
    Sw1(bool),
    Wait(u32),
    Reset,
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        prop::collection::vec(any::<u8>(), 0..80).prop_map(Op::Uart),
        (
            prop_oneof![0x0003u16..=0x0019, any::<u16>()],
            prop::collection::vec(any::<u8>(), 0..20)
        )
            .prop_map(|(id, mb)| Op::Frame(id, mb)),
        Just(Op::Scan),
        Just(Op::Adv),
        Just(Op::Stopped),
        Just(Op::Up),
        Just(Op::Down),
        Just(Op::Bond),
        Just(Op::Encrypt),
        prop::collection::vec(any::<u8>(), 0..24).prop_map(Op::Mailbox),
        prop::collection::vec(any::<u8>(), 0..4).prop_map(Op::CommandWrite),
        (any::<i16>(), any::<i16>(), any::<i16>(), any::<i16>())
            .prop_map(|(a, b, c, d)| Op::Sticks(a, b, c, d)),
        any::<bool>().prop_map(Op::Sw1),
        (0u32..3_000_000).prop_map(Op::Wait),
        Just(Op::Reset),
    ]
}

fn drain<B: roverhat_firmware::hal::Board>(dev: &mut Device<B>) -> Vec<Output> {
    let mut out = Vec::new();
    while let Some(o) = dev.poll_output() {
        out.push(o);
        assert!(out.len() <= OUTPUT_CAPACITY + 2, "poll_output does not end");
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_inputs(sw1 in any::<bool>(), ops in prop::collection::vec(op(), 1..60)) {
        let level = |b: bool| if b { ButtonState::Pressed } else { ButtonState::Released };
        let mut dev = Device::new(board(RamNvm::new()), Instant::ZERO, level(sw1));
        let mut now = Instant::ZERO;
        drain(&mut dev);
        for op in ops {
            let frame_bytes: [u8; 27];
            let mut mb = [0u8; 20];
            let input = match &op {
                Op::Uart(bytes) => Some(Input::Uart(bytes)),
                Op::Frame(id, m) => {
                    mb[..m.len()].copy_from_slice(m);
                    frame_bytes = CommandFrame::new((*id).into(), mb).to_bytes();
                    Some(Input::Uart(&frame_bytes))
                }
                Op::Scan => Some(Input::Ble(BleEvent::ScanStarted)),
                Op::Adv => Some(Input::Ble(BleEvent::AdvertisingStarted)),
                Op::Stopped => Some(Input::Ble(BleEvent::RadioStopped)),
                Op::Up => Some(Input::Ble(BleEvent::Connected)),
                Op::Down => Some(Input::Ble(BleEvent::Disconnected)),
                Op::Bond => Some(Input::Ble(BleEvent::BondStored(roverhat_firmware::Bond::new([1; 6], [2; 16])))),
                Op::Encrypt => Some(Input::Ble(BleEvent::EncryptionUp)),
                Op::Mailbox(b) => Some(Input::Ble(BleEvent::MailboxWrite(b))),
                Op::CommandWrite(b) => Some(Input::Ble(BleEvent::CommandWrite(b))),
                Op::Sticks(lx, ly, rx, ry) => Some(Input::Ble(BleEvent::Controller(StickReport {
                    lx: *lx, ly: *ly, rx: *rx, ry: *ry,
                }))),
                Op::Sw1(b) => Some(Input::Sw1(level(*b))),
                Op::Wait(us) => {
                    let target = now.saturating_add_micros(u64::from(*us));
                    while let Some(at) = dev.poll_timeout() {
                        if at > target { break; }
                        now = now.max(at);
                        dev.handle_timeout(now);
                        let outs = drain(&mut dev);
                        prop_assert!(dev.poll_timeout().is_none_or(|d| d > now));
                        for o in outs {
                            if let Output::BleNotify(Notification::Telemetry(_)) = o {
                                prop_assert_eq!(dev.role(), Role::Peripheral);
                                prop_assert!(dev.ble_state().is_connected());
                            }
                        }
                    }
                    now = target;
                    None
                }
                Op::Reset => {
                    dev.reset(now);
                    None
                }
            };
            if let Some(input) = input {
                dev.handle(now, input);
            }
            let outs = drain(&mut dev);
            for o in &outs {
                if let Output::Motors(m) = o {
                    prop_assert!(m.iter().all(|x| (-100..=100).contains(&x.get())));
                }
            }
            // Motor outputs, when any, end at the applied state.
            if let Some(Output::Motors(m)) = outs.iter().rev().find(|o| matches!(o, Output::Motors(_))) {
                prop_assert_eq!(*m, dev.motors());
            }
            // LEDs always match the state.
            prop_assert_eq!(dev.leds(), roverhat_firmware::Leds::show(dev.role(), dev.ble_state()));
            if dev.role() == Role::Peripheral {
                prop_assert!(!matches!(dev.ble_state(), BleState::Scanning | BleState::BondSaved | BleState::Encrypted));
            } else {
                prop_assert!(dev.ble_state() != BleState::Advertising);
            }
            let c = dev.counters();
            prop_assert_eq!(c.outputs_dropped, 0);
        }
    }

    /// A simple reference model of motor 1 under D8 timeouts.
    #[test]
    fn motor_timeouts_match_a_model(steps in prop::collection::vec((0i64..=100, -1i32..50, 0u32..60), 1..40)) {
        let mut dev = Device::new(board(RamNvm::new()), Instant::ZERO, ButtonState::Released);
        let mut now_ms: u64 = 0;
        let mut model: (i8, Option<u64>) = (0, None);
        for (thr, to, wait) in steps {
            let entry = match to {
                -1 => TimedThrottle::UNCHANGED,
                0 => TimedThrottle::new(t(thr), Timeout::Forever),
                ms => TimedThrottle::new(t(thr), Timeout::millis(ms as u64).unwrap()),
            };
            let cmd = Command::SetAllFinite([entry, TimedThrottle::UNCHANGED, TimedThrottle::UNCHANGED, TimedThrottle::UNCHANGED]);
            dev.handle(Instant::from_millis(now_ms), Input::Uart(&CommandFrame::from(cmd).to_bytes()));
            drain(&mut dev);
            match to {
                -1 => {}
                0 => model = (thr as i8, None),
                ms => model = (thr as i8, Some(now_ms + ms as u64)),
            }
            for _ in 0..wait {
                now_ms += 1;
                dev.handle_timeout(Instant::from_millis(now_ms));
                drain(&mut dev);
                if model.1.is_some_and(|d| d <= now_ms) {
                    model = (0, None);
                }
                prop_assert_eq!(dev.motors()[0].get(), model.0, "at {} ms", now_ms);
            }
        }
    }
}

//! What a command does to the motors: the one model of it.
//!
//! The firmware carries these effects out, and hosts that want to know what
//! the motors are doing by what they sent (the CLI's dashboard) predict
//! from them; neither writes its own copy.
//!
//! - [`motor_effect`]: per motor, what a command answered `SUCCESS` does at
//!   once (D8: a new throttle replaces a pending timeout; -1 leaves the motor
//!   exactly as it is).
//! - [`reset_after_ms`]: whether a command answered `SUCCESS` schedules a
//!   power-on reset, and how long after the answer (D10). The motors keep
//!   running until the reset itself, which stops them (D12).
//!
//! ```
//! use roverhat_protocol::command::{Command, Throttle};
//! use roverhat_protocol::effect::{motor_effect, MotorEffect};
//!
//! # fn main() -> Result<(), roverhat_protocol::Error> {
//! let cmd = Command::SetMotors12([Throttle::new(50)?, Throttle::new(-100)?]);
//! let [m1, m2, m3, m4] = motor_effect(&cmd);
//! assert_eq!(m1, MotorEffect::Set(Throttle::new(50)?));
//! assert_eq!(m2, MotorEffect::Set(Throttle::new(-100)?));
//! assert_eq!((m3, m4), (MotorEffect::Keep, MotorEffect::Keep));
//! # Ok(())
//! # }
//! ```

use crate::command::{Command, Millis, Throttle, Timeout};
use crate::ids::CommandId;

/// Delay from a successful Set Peripheral State or Set Motor CSA Gains to
/// the power-on reset, ms (D10).
pub const SETTINGS_RESET_MS: u64 = 500;

/// Delay from a successful System Reset to the power-on reset, ms (D10).
pub const SYSTEM_RESET_MS: u64 = 1000;

/// What a command does to one motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotorEffect {
    /// Nothing: throttle and pending timeout stay as they are.
    Keep,
    /// The motor runs at this throttle until something changes it; a
    /// pending timeout is dropped (D8).
    Set(Throttle),
    /// The motor runs at this throttle for this long, then stops; a pending
    /// timeout is replaced (D8).
    SetFor(Throttle, Millis),
}

impl MotorEffect {
    /// Stop now, any pending timeout dropped (Kill All Motors).
    pub const STOP: MotorEffect = MotorEffect::Set(Throttle::ZERO);

    /// The throttle the motor takes; `None` for [`MotorEffect::Keep`].
    #[must_use]
    pub fn throttle(self) -> Option<Throttle> {
        match self {
            MotorEffect::Keep => None,
            MotorEffect::Set(t) | MotorEffect::SetFor(t, _) => Some(t),
        }
    }

    /// The timeout it arms; `None` when it arms none.
    #[must_use]
    pub fn timeout(self) -> Option<Millis> {
        match self {
            MotorEffect::SetFor(_, ms) => Some(ms),
            MotorEffect::Keep | MotorEffect::Set(_) => None,
        }
    }
}

impl From<crate::command::TimedThrottle> for MotorEffect {
    /// One entry of Set All Motor Throttles (Finite), per D8.
    fn from(t: crate::command::TimedThrottle) -> MotorEffect {
        match t.timeout {
            Timeout::Unchanged => MotorEffect::Keep,
            Timeout::Forever => MotorEffect::Set(t.throttle),
            Timeout::After(ms) => MotorEffect::SetFor(t.throttle, ms),
        }
    }
}

/// What `cmd`, answered `SUCCESS`, does at once to motors 1..=4.
///
/// Commands that do not drive leave every motor as it is; the reset that
/// some of them schedule ([`reset_after_ms`]) stops the motors later, when
/// it happens (D10, D12).
#[must_use]
pub fn motor_effect(cmd: &Command) -> [MotorEffect; 4] {
    use MotorEffect::{Keep, Set};
    match *cmd {
        Command::SetMotor1(t) => [Set(t), Keep, Keep, Keep],
        Command::SetMotor2(t) => [Keep, Set(t), Keep, Keep],
        Command::SetMotor3(t) => [Keep, Keep, Set(t), Keep],
        Command::SetMotor4(t) => [Keep, Keep, Keep, Set(t)],
        Command::SetMotors12([a, b]) => [Set(a), Set(b), Keep, Keep],
        Command::SetMotors34([a, b]) => [Keep, Keep, Set(a), Set(b)],
        Command::SetAll(ts) => ts.map(Set),
        Command::SetAllFinite(entries) => entries.map(MotorEffect::from),
        Command::KillAll => [MotorEffect::STOP; 4],
        Command::SetPeripheralState { .. }
        | Command::SetCsaGains(_)
        | Command::SystemReset
        | Command::Nop
        | Command::SetDeadZones(_)
        | Command::ControlTelemetry(_) => [Keep; 4],
    }
}

/// Milliseconds from a `SUCCESS` answer to command `id` to the power-on
/// reset it schedules; `None` for commands that schedule none (D10).
#[must_use]
pub fn reset_after_ms(id: CommandId) -> Option<u64> {
    match id {
        CommandId::SystemReset => Some(SYSTEM_RESET_MS),
        CommandId::SetPeripheralState | CommandId::SetCsaGains => Some(SETTINGS_RESET_MS),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command::{CsaGain, DeadZones, Peripheral, Switch};
    use crate::frame::CommandFrame;
    use MotorEffect::{Keep, Set, SetFor};

    fn t(p: i64) -> Throttle {
        Throttle::new(p).unwrap()
    }

    fn ms(v: u64) -> Millis {
        Millis::new(v).unwrap()
    }

    /// Decodes a whole frame from the guide and gives its effect.
    fn effect_of(bytes: &[u8; 27]) -> [MotorEffect; 4] {
        let frame = CommandFrame::parse(bytes).unwrap();
        motor_effect(&Command::decode(frame.command_id, &frame.mailbox).unwrap())
    }

    #[test]
    fn the_guides_example_frames() {
        // 0x0005: motor 1 at 50 %, motor 2 at -100 %.
        let f = [
            0xEF, 0xBE, 0xAD, 0xDE, 0x05, 0x00, 0x32, 0x9C, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            0, 0, 0, 0, 0, 0xAB,
        ];
        assert_eq!(effect_of(&f), [Set(t(50)), Set(t(-100)), Keep, Keep]);
        // 0x0013: every motor at 100 %.
        let f = [
            0xEF, 0xBE, 0xAD, 0xDE, 0x13, 0x00, 0x64, 0x64, 0x64, 0x64, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            0, 0, 0, 0, 0, 0, 0, 0x13,
        ];
        assert_eq!(effect_of(&f), [Set(t(100)); 4]);
        // 0x0007: every motor stops.
        let f = [
            0xEF, 0xBE, 0xAD, 0xDE, 0x07, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            0, 0, 0, 0x07,
        ];
        assert_eq!(effect_of(&f), [MotorEffect::STOP; 4]);
        // 0x0003: motor 1 at 100 %.
        let f = [
            0xEF, 0xBE, 0xAD, 0xDE, 0x03, 0x00, 0x64, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            0, 0, 0, 0, 0x67,
        ];
        assert_eq!(effect_of(&f), [Set(t(100)), Keep, Keep, Keep]);
        // 0x0014: motor 1 unchanged, motor 2 100 % for 5 s, motor 3 50 %
        // until changed, motor 4 -25 % for 10 s (D8).
        let f = [
            0xEF, 0xBE, 0xAD, 0xDE, 0x14, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0x64, 0x88, 0x13,
            0x00, 0x00, 0x32, 0x00, 0x00, 0x00, 0x00, 0xE7, 0x10, 0x27, 0x00, 0x00, 0x09,
        ];
        assert_eq!(
            effect_of(&f),
            [
                Keep,
                SetFor(t(100), ms(5000)),
                Set(t(50)),
                SetFor(t(-25), ms(10_000))
            ]
        );
        // 0x0015: nothing at once; the reset 1 s later stops them (D10, D12).
        let f = [
            0xEF, 0xBE, 0xAD, 0xDE, 0x15, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            0, 0, 0, 0x15,
        ];
        assert_eq!(effect_of(&f), [Keep; 4]);
        assert_eq!(reset_after_ms(CommandId::SystemReset), Some(1000));
    }

    #[test]
    fn single_motor_commands_touch_only_their_motor() {
        let cases = [
            (Command::SetMotor1(t(1)), 0),
            (Command::SetMotor2(t(2)), 1),
            (Command::SetMotor3(t(3)), 2),
            (Command::SetMotor4(t(4)), 3),
        ];
        for (cmd, i) in cases {
            let e = motor_effect(&cmd);
            for (j, m) in e.iter().enumerate() {
                if j == i {
                    assert_eq!(m.throttle(), Some(t(i as i64 + 1)), "{cmd:?}");
                    assert_eq!(m.timeout(), None, "{cmd:?}: drops a timeout (D8)");
                } else {
                    assert_eq!(*m, Keep, "{cmd:?} motor {j}");
                }
            }
        }
        assert_eq!(
            motor_effect(&Command::SetMotors34([t(-3), t(-4)])),
            [Keep, Keep, Set(t(-3)), Set(t(-4))]
        );
    }

    #[test]
    fn d8_timed_entries() {
        use crate::command::TimedThrottle as TT;
        let e = motor_effect(&Command::SetAllFinite([
            TT::UNCHANGED,
            TT::new(t(0), Timeout::Forever),
            TT::new(t(-7), Timeout::After(ms(1))),
            TT::new(t(7), Timeout::After(Millis::MAX)),
        ]));
        assert_eq!(
            e,
            [
                Keep,
                Set(t(0)),
                SetFor(t(-7), ms(1)),
                SetFor(t(7), Millis::MAX)
            ]
        );
        assert_eq!(e[2].timeout(), Some(ms(1)));
        assert_eq!(e[0].throttle(), None);
    }

    #[test]
    fn commands_that_do_not_drive_keep_every_motor() {
        let cmds = [
            Command::Nop,
            Command::SystemReset,
            Command::ControlTelemetry(Switch::On),
            Command::SetDeadZones(DeadZones::DEFAULT),
            Command::SetCsaGains([CsaGain::G1; 4]),
            Command::SetPeripheralState {
                peripheral: Peripheral::Modi,
                state: Switch::On,
            },
        ];
        for cmd in cmds {
            assert_eq!(motor_effect(&cmd), [Keep; 4], "{cmd:?}");
        }
    }

    #[test]
    fn d10_reset_delays() {
        assert_eq!(reset_after_ms(CommandId::SetPeripheralState), Some(500));
        assert_eq!(reset_after_ms(CommandId::SetCsaGains), Some(500));
        assert_eq!(reset_after_ms(CommandId::SystemReset), Some(1000));
        for id in [
            CommandId::Nop,
            CommandId::KillAll,
            CommandId::SetAllFinite,
            CommandId::ControlTelemetry,
            CommandId::Unknown(0x0099),
        ] {
            assert_eq!(reset_after_ms(id), None, "{id:?}");
        }
    }
}

//! Command ids and response codes.
//!
//! Both are `u16` on the wire (little-endian). Conversion from the wire value
//! never fails: a value the crate does not know is kept in an `Unknown` arm,
//! so a host can report it and the firmware can answer `INV_CMD` with the
//! same id (D5).

macro_rules! enum_with_unknown {
    (
        $(#[$enum_attr:meta])*
        pub enum $name:ident {
            $( $(#[$variant_attr:meta])* $variant:ident = $value:expr ),+ $(,)?
        }
    ) => {
        $(#[$enum_attr])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name {
            $( $(#[$variant_attr])* $variant, )+
            /// A value this crate does not know, kept as it was on the wire.
            Unknown(u16),
        }

        impl From<u16> for $name {
            fn from(value: u16) -> Self {
                match value {
                    $( $value => $name::$variant, )+
                    other => $name::Unknown(other),
                }
            }
        }

        impl From<$name> for u16 {
            fn from(value: $name) -> u16 {
                match value {
                    $( $name::$variant => $value, )+
                    $name::Unknown(other) => other,
                }
            }
        }

        impl $name {
            /// Every known value, in wire order.
            pub const ALL: &'static [$name] = &[ $( $name::$variant, )+ ];

            /// The wire value.
            #[must_use]
            pub fn value(self) -> u16 {
                u16::from(self)
            }

            /// `true` unless this is the `Unknown` arm.
            #[must_use]
            pub fn is_known(self) -> bool {
                !matches!(self, $name::Unknown(_))
            }
        }
    };
}

enum_with_unknown! {
    /// The id of a command, bytes 4..=5 of a command frame.
    pub enum CommandId {
        /// Set Motor 1 Throttle.
        SetMotor1 = 0x0003,
        /// Set Motor 2 Throttle.
        SetMotor2 = 0x0004,
        /// Set Motor 1 and 2 Throttles.
        SetMotors12 = 0x0005,
        /// Kill All Motors.
        KillAll = 0x0007,
        /// Set Peripheral State.
        SetPeripheralState = 0x000D,
        /// Set Motor 3 Throttle.
        SetMotor3 = 0x0010,
        /// Set Motor 4 Throttle.
        SetMotor4 = 0x0011,
        /// Set Motor 3 and 4 Throttles.
        SetMotors34 = 0x0012,
        /// Set All Motor Throttles.
        SetAll = 0x0013,
        /// Set All Motor Throttles (Finite).
        SetAllFinite = 0x0014,
        /// System Reset.
        SystemReset = 0x0015,
        /// No Operation.
        Nop = 0x0016,
        /// Set Stick Dead Zones.
        SetDeadZones = 0x0017,
        /// Set Motor CSA Gains.
        SetCsaGains = 0x0018,
        /// Control Telemetry.
        ControlTelemetry = 0x0019,
    }
}

enum_with_unknown! {
    /// The outcome of a command, bytes 6..=7 of a response frame.
    pub enum ResponseCode {
        /// The command was carried out.
        Success = 0x0000,
        /// The device is waiting for a reset and cannot take the command (D10).
        Busy = 0x0001,
        /// A parameter was out of range; nothing changed (D6).
        InvParam = 0x00FD,
        /// The command id is not known (D5).
        InvCmd = 0x00FE,
        /// A valid command could not be carried out (D11).
        Failure = 0x00FF,
    }
}

impl CommandId {
    /// The command's name as the vendor's guide spells it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            CommandId::SetMotor1 => "Set Motor 1 Throttle",
            CommandId::SetMotor2 => "Set Motor 2 Throttle",
            CommandId::SetMotors12 => "Set Motor 1 and 2 Throttles",
            CommandId::KillAll => "Kill All Motors",
            CommandId::SetPeripheralState => "Set Peripheral State",
            CommandId::SetMotor3 => "Set Motor 3 Throttle",
            CommandId::SetMotor4 => "Set Motor 4 Throttle",
            CommandId::SetMotors34 => "Set Motor 3 and 4 Throttles",
            CommandId::SetAll => "Set All Motor Throttles",
            CommandId::SetAllFinite => "Set All Motor Throttles (Finite)",
            CommandId::SystemReset => "System Reset",
            CommandId::Nop => "No Operation",
            CommandId::SetDeadZones => "Set Stick Dead Zones",
            CommandId::SetCsaGains => "Set Motor CSA Gains",
            CommandId::ControlTelemetry => "Control Telemetry",
            CommandId::Unknown(_) => "Unknown",
        }
    }
}

impl ResponseCode {
    /// The code's short name (`SUCCESS`, `BUSY`, `INV_PARAM`, `INV_CMD`,
    /// `FAILURE`, or `UNKNOWN`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            ResponseCode::Success => "SUCCESS",
            ResponseCode::Busy => "BUSY",
            ResponseCode::InvParam => "INV_PARAM",
            ResponseCode::InvCmd => "INV_CMD",
            ResponseCode::Failure => "FAILURE",
            ResponseCode::Unknown(_) => "UNKNOWN",
        }
    }
}

impl core::fmt::Display for CommandId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "0x{:04X} ({})", self.value(), self.name())
    }
}

impl core::fmt::Display for ResponseCode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} (0x{:04X})", self.name(), self.value())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_ids_per_d5() {
        let ids: std::vec::Vec<u16> = CommandId::ALL.iter().map(|c| c.value()).collect();
        assert_eq!(
            ids,
            [
                0x03, 0x04, 0x05, 0x07, 0x0D, 0x10, 0x11, 0x12, 0x13, 0x14, 0x15, 0x16, 0x17, 0x18,
                0x19
            ]
        );
    }

    #[test]
    fn every_u16_round_trips() {
        for v in 0..=u16::MAX {
            assert_eq!(u16::from(CommandId::from(v)), v);
            assert_eq!(u16::from(ResponseCode::from(v)), v);
        }
    }

    #[test]
    fn unknown_arm_for_new_values() {
        assert_eq!(CommandId::from(0x0006), CommandId::Unknown(6));
        assert!(!CommandId::from(0x001A).is_known());
        assert_eq!(ResponseCode::from(0x00FE), ResponseCode::InvCmd);
        assert_eq!(ResponseCode::from(2), ResponseCode::Unknown(2));
    }

    #[test]
    fn response_code_values() {
        assert_eq!(ResponseCode::Success.value(), 0x0000);
        assert_eq!(ResponseCode::Busy.value(), 0x0001);
        assert_eq!(ResponseCode::InvParam.value(), 0x00FD);
        assert_eq!(ResponseCode::InvCmd.value(), 0x00FE);
        assert_eq!(ResponseCode::Failure.value(), 0x00FF);
    }
}

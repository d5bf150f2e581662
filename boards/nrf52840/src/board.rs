//! The pin map: which nRF52840 pin does what, written once.
//!
//! The map targets the nRF52840 DK (PCA10056) and any board that brings the
//! same pins out (see `docs/hardware.md` for the wiring). [`pin_map!`] holds
//! it as a list of `name: PERIPHERAL (port, pin) Function`; the library
//! turns it into [`PINS`], a table the host tests check, and the image turns
//! the same list into the typed pins it drives (`main.rs`), so the table and
//! the firmware cannot disagree.

/// What a pin is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Function {
    /// UARTE0 TXD (the protocol's transmit line, 115200 8N1).
    UartTx,
    /// UARTE0 RXD.
    UartRx,
    /// TWIM0 SDA (LSM6DSOX and VL53L1X, 400 kHz).
    I2cSda,
    /// TWIM0 SCL.
    I2cScl,
    /// The TOF module's XSHUT line (high: MODI powered and out of reset).
    TofXshut,
    /// Push button SW1 to ground (internal pull-up; pressed reads low).
    Sw1,
    /// H-bridge input 1 of motor `n` (1..=4).
    BridgeIn1(u8),
    /// H-bridge input 2 of motor `n` (1..=4).
    BridgeIn2(u8),
    /// Current-sense amplifier output of motor `n` (SAADC positive input).
    SenseOut(u8),
    /// Current-sense amplifier reference of motor `n` (SAADC negative input).
    SenseRef(u8),
    /// Red die of RGB LED `n` (1..=4), lit low.
    LedRed(u8),
    /// Green die of RGB LED `n`, lit low.
    LedGreen(u8),
    /// Blue die of RGB LED `n`, lit low.
    LedBlue(u8),
}

/// One line of the pin map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Assignment {
    /// The name the image uses for the pin.
    pub name: &'static str,
    /// The embassy-nrf peripheral name, `P<port>_<pin>`.
    pub peripheral: &'static str,
    /// GPIO port (0 or 1).
    pub port: u8,
    /// Pin within the port.
    pub pin: u8,
    /// What it does.
    pub function: Function,
}

/// Calls `$then!` with the pin map: one `name: PERIPHERAL (port, pin)
/// Function,` entry a pin.
#[macro_export]
macro_rules! pin_map {
    ($then:ident) => {
        $then! {
            uart_tx: P0_06 (0, 6) UartTx,
            uart_rx: P0_08 (0, 8) UartRx,
            i2c_sda: P0_26 (0, 26) I2cSda,
            i2c_scl: P0_27 (0, 27) I2cScl,
            tof_xshut: P1_09 (1, 9) TofXshut,
            sw1: P0_11 (0, 11) Sw1,
            m1_in1: P1_01 (1, 1) BridgeIn1(1),
            m1_in2: P1_02 (1, 2) BridgeIn2(1),
            m2_in1: P1_03 (1, 3) BridgeIn1(2),
            m2_in2: P1_04 (1, 4) BridgeIn2(2),
            m3_in1: P1_05 (1, 5) BridgeIn1(3),
            m3_in2: P1_06 (1, 6) BridgeIn2(3),
            m4_in1: P1_07 (1, 7) BridgeIn1(4),
            m4_in2: P1_08 (1, 8) BridgeIn2(4),
            m1_sense: P0_02 (0, 2) SenseOut(1),
            m1_ref: P0_03 (0, 3) SenseRef(1),
            m2_sense: P0_04 (0, 4) SenseOut(2),
            m2_ref: P0_05 (0, 5) SenseRef(2),
            m3_sense: P0_28 (0, 28) SenseOut(3),
            m3_ref: P0_29 (0, 29) SenseRef(3),
            m4_sense: P0_30 (0, 30) SenseOut(4),
            m4_ref: P0_31 (0, 31) SenseRef(4),
            rgb1_r: P1_10 (1, 10) LedRed(1),
            rgb1_g: P1_11 (1, 11) LedGreen(1),
            rgb1_b: P1_12 (1, 12) LedBlue(1),
            rgb2_r: P1_13 (1, 13) LedRed(2),
            rgb2_g: P1_14 (1, 14) LedGreen(2),
            rgb2_b: P1_15 (1, 15) LedBlue(2),
            rgb3_r: P0_13 (0, 13) LedRed(3),
            rgb3_g: P0_14 (0, 14) LedGreen(3),
            rgb3_b: P0_15 (0, 15) LedBlue(3),
            rgb4_r: P0_16 (0, 16) LedRed(4),
            rgb4_g: P0_09 (0, 9) LedGreen(4),
            rgb4_b: P0_10 (0, 10) LedBlue(4),
        }
    };
}

macro_rules! table {
    ($($name:ident: $periph:ident ($port:literal, $pin:literal) $($f:ident)::+ $(($n:literal))?,)*) => {
        /// The pin map as a table.
        pub const PINS: &[Assignment] = &[$(Assignment {
            name: stringify!($name),
            peripheral: stringify!($periph),
            port: $port,
            pin: $pin,
            function: Function::$($f)::+ $(($n))?,
        },)*];
    };
}

pin_map!(table);

/// The SAADC analog inputs: (port 0 pin, AIN number).
pub const ANALOG: [(u8, u8); 8] = [
    (2, 0),
    (3, 1),
    (4, 2),
    (5, 3),
    (28, 4),
    (29, 5),
    (30, 6),
    (31, 7),
];

/// Pins the nRF52840 DK wires to something that must not be driven: the
/// 32.768 kHz crystal (P0.00, P0.01), the reset line (P0.18), the QSPI
/// flash (P0.17, P0.19..=P0.23), buttons 2..=4 (P0.12, P0.24, P0.25) and
/// the UART's flow control line the interface chip drives (P0.07).
pub const DK_RESERVED: [(u8, u8); 13] = [
    (0, 0),
    (0, 1),
    (0, 7),
    (0, 12),
    (0, 17),
    (0, 18),
    (0, 19),
    (0, 20),
    (0, 21),
    (0, 22),
    (0, 23),
    (0, 24),
    (0, 25),
];

/// The AIN number of port-0 pin `pin`, if it has one.
#[must_use]
pub fn ain(port: u8, pin: u8) -> Option<u8> {
    if port != 0 {
        return None;
    }
    ANALOG.iter().find(|(p, _)| *p == pin).map(|(_, a)| *a)
}

/// The pin that does `function`.
#[must_use]
pub fn find(function: Function) -> Option<&'static Assignment> {
    PINS.iter().find(|a| a.function == function)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;
    use std::format;

    #[test]
    fn every_pin_is_used_once() {
        let mut seen = HashSet::new();
        for a in PINS {
            assert!(
                seen.insert((a.port, a.pin)),
                "{} reuses P{}.{}",
                a.name,
                a.port,
                a.pin
            );
            let names: HashSet<_> = PINS.iter().map(|a| a.name).collect();
            assert_eq!(names.len(), PINS.len());
        }
    }

    #[test]
    fn pins_exist_and_match_their_peripheral_name() {
        for a in PINS {
            let max = if a.port == 0 { 31 } else { 15 };
            assert!(a.port <= 1 && a.pin <= max, "{}", a.name);
            assert_eq!(
                a.peripheral,
                format!("P{}_{:02}", a.port, a.pin),
                "{}",
                a.name
            );
        }
    }

    #[test]
    fn every_function_is_mapped() {
        use Function::*;
        let mut want = std::vec![UartTx, UartRx, I2cSda, I2cScl, TofXshut, Sw1];
        for n in 1..=4 {
            want.extend([
                BridgeIn1(n),
                BridgeIn2(n),
                SenseOut(n),
                SenseRef(n),
                LedRed(n),
                LedGreen(n),
                LedBlue(n),
            ]);
        }
        for f in &want {
            assert!(find(*f).is_some(), "{f:?} has no pin");
        }
        assert_eq!(want.len(), PINS.len());
    }

    #[test]
    fn sensing_is_on_analog_pins_and_nothing_else_is() {
        for a in PINS {
            let analog = matches!(a.function, Function::SenseOut(_) | Function::SenseRef(_));
            assert_eq!(ain(a.port, a.pin).is_some(), analog, "{}", a.name);
        }
    }

    #[test]
    fn the_wiring_table_of_the_docs_is_this_map() {
        let doc = include_str!("../../../docs/hardware.md");
        let rows: std::vec::Vec<(&str, &str)> = doc
            .lines()
            .filter_map(|l| {
                let mut cells = l.strip_prefix("| P")?.split(" | ");
                Some((cells.next()?, cells.next()?))
            })
            .collect();
        assert_eq!(rows.len(), PINS.len());
        for a in PINS {
            let pin = format!("{}.{:02}", a.port, a.pin);
            assert!(
                rows.contains(&(pin.as_str(), a.name)),
                "docs/hardware.md has no row for P{pin} {}",
                a.name
            );
        }
    }

    #[test]
    fn nothing_on_pins_the_dk_reserves() {
        for a in PINS {
            assert!(!DK_RESERVED.contains(&(a.port, a.pin)), "{}", a.name);
        }
    }
}

//! The report maps and input reports of widely sold BLE game controllers,
//! through the stick parser and into the core's D20 mapping.
//!
//! Sources (public hex dumps of `/sys/.../report_descriptor` and btmon
//! captures, collected by the xpadneo driver project):
//! - Xbox Wireless Controller, Series X|S (model 1914, `045E:0B13`, BLE):
//!   <https://github.com/atar-axis/xpadneo/blob/master/docs/descriptors/xbxs.md>
//!   (descriptor and the btmon notifications of handle 0x001e used below)
//! - Xbox Elite Series 2 (model 1797, `045E:0B22`, BLE firmware 5.23):
//!   <https://github.com/atar-axis/xpadneo/blob/master/docs/descriptors/xbe2_ble.md>
//! - 8BitDo SN30 Pro+ (Windows mode):
//!   <https://github.com/atar-axis/xpadneo/blob/master/docs/descriptors/8bitso_sn30_windows.md>
//!   (descriptor only: its source records no reports, so the reports below
//!   are built from its layout)

use roverhat_ble::hid::{Axis, StickLayout};
use roverhat_firmware::stick_throttle;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|t| u8::from_str_radix(t, 16).unwrap())
        .collect()
}

const XBOX_SERIES: &str = "
05 01 09 05 a1 01 85 01 09 01 a1 00 09 30 09 31 15 00 27 ff
ff 00 00 95 02 75 10 81 02 c0 09 01 a1 00 09 32 09 35 15 00
27 ff ff 00 00 95 02 75 10 81 02 c0 05 02 09 c5 15 00 26 ff
03 95 01 75 0a 81 02 15 00 25 00 75 06 95 01 81 03 05 02 09
c4 15 00 26 ff 03 95 01 75 0a 81 02 15 00 25 00 75 06 95 01
81 03 05 01 09 39 15 01 25 08 35 00 46 3b 01 66 14 00 75 04
95 01 81 42 75 04 95 01 15 00 25 00 35 00 45 00 65 00 81 03
05 09 19 01 29 0f 15 00 25 01 75 01 95 0f 81 02 15 00 25 00
75 01 95 01 81 03 05 0c 0a b2 00 15 00 25 01 95 01 75 01 81
02 15 00 25 00 75 07 95 01 81 03 05 0f 09 21 85 03 a1 02 09
97 15 00 25 01 75 04 95 01 91 02 15 00 25 00 75 04 95 01 91
03 09 70 15 00 25 64 75 08 95 04 91 02 09 50 66 01 10 55 0e
15 00 26 ff 00 75 08 95 01 91 02 09 a7 15 00 26 ff 00 75 08
95 01 91 02 65 00 55 00 09 7c 15 00 26 ff 00 75 08 95 01 91
02 c0 c0";

const XBOX_ELITE_2: &str = "
05 01 09 05 a1 01 85 01 09 01 a1 00 09 30 09 31 15 00 27 ff ff 00 00 95 02 75 10 81 02 c0 09 01
a1 00 09 32 09 35 15 00 27 ff ff 00 00 95 02 75 10 81 02 c0 05 02 09 c5 15 00 26 ff 03 95 01 75
0a 81 02 15 00 25 00 75 06 95 01 81 03 05 02 09 c4 15 00 26 ff 03 95 01 75 0a 81 02 15 00 25 00
75 06 95 01 81 03 05 01 09 39 15 01 25 08 35 00 46 3b 01 66 14 00 75 04 95 01 81 42 75 04 95 01
15 00 25 00 35 00 45 00 65 00 81 03 05 09 19 01 29 0f 15 00 25 01 75 01 95 0f 81 02 15 00 25 00
75 01 95 01 81 03 05 0c 0a b2 00 15 00 25 01 95 01 75 01 81 02 15 00 25 00 75 07 95 01 81 03 05
0c 09 01 a1 01 0a 85 00 15 00 26 ff 00 95 01 75 08 81 02 0a 99 00 15 00 26 ff 00 95 01 75 04 81
02 15 00 25 00 95 01 75 04 81 03 0a 81 00 15 00 26 ff 00 95 01 75 04 81 02 15 00 25 00 95 01 75
04 81 03 c0 05 0f 09 21 85 03 a1 02 09 97 15 00 25 01 75 04 95 01 91 02 15 00 25 00 75 04 95 01
91 03 09 70 15 00 25 64 75 08 95 04 91 02 09 50 66 01 10 55 0e 15 00 26 ff 00 75 08 95 01 91 02
09 a7 15 00 26 ff 00 75 08 95 01 91 02 65 00 55 00 09 7c 15 00 26 ff 00 75 08 95 01 91 02 c0 05
0c 09 01 85 0c a1 01 0a 9e 00 15 00 26 ff 00 95 01 75 08 81 02 0a a1 00 15 00 26 ff 00 95 01 75
08 81 02 0a a2 00 15 00 26 ff 00 95 01 75 08 81 02 0a a3 00 15 00 26 ff 00 95 01 75 08 81 02 c0
c0 05 01 09 06 a1 01 85 05 05 07 19 e0 29 e7 15 00 25 01 75 01 95 08 81 02 95 01 75 08 81 03 95
06 75 08 15 00 25 65 05 07 19 00 29 65 81 00 c0";

const SN30_PRO_PLUS: &str = "
05 01 09 05 a1 01 85 01 09 01 a1 00 09 30 09 31 15 00 27 ff
ff 00 00 95 02 75 10 81 02 c0 09 01 a1 00 09 33 09 34 15 00
27 ff ff 00 00 95 02 75 10 81 02 c0 05 01 09 32 15 00 26 ff
03 95 01 75 0a 81 02 15 00 25 00 75 06 95 01 81 03 05 01 09
35 15 00 26 ff 03 95 01 75 0a 81 02 15 00 25 00 75 06 95 01
81 03 05 01 09 39 15 01 25 08 35 00 46 3b 01 66 14 00 75 04
95 01 81 42 75 04 95 01 15 00 25 00 35 00 45 00 65 00 81 03
05 09 19 01 29 0a 15 00 25 01 75 01 95 0a 81 02 15 00 25 00
75 06 95 01 81 03 05 01 09 80 85 02 a1 00 09 85 15 00 25 01
95 01 75 01 81 02 15 00 25 00 75 07 95 01 81 03 c0 05 0f 09
21 85 03 a1 02 09 97 15 00 25 01 75 04 95 01 91 02 15 00 25
00 75 04 95 01 91 03 09 70 15 00 25 64 75 08 95 04 91 02 09
50 66 01 10 55 0e 15 00 26 ff 00 75 08 95 01 91 02 09 a7 15
00 26 ff 00 75 08 95 01 91 02 65 00 55 00 09 7c 15 00 26 ff
00 75 08 95 01 91 02 c0 85 04 05 06 09 20 15 00 26 ff 00 75
08 95 01 81 02 c0 00";

fn axis(bit_offset: u32) -> Axis {
    Axis {
        bit_offset,
        bits: 16,
        min: 0,
        max: 65535,
    }
}

#[test]
fn xbox_series_layout_is_x_y_then_z_rz() {
    let map = hex(XBOX_SERIES);
    assert_eq!(map.len(), 283, "the source gives 283 bytes");
    let l = StickLayout::parse(&map).unwrap();
    assert_eq!(l.report_id, Some(1));
    assert_eq!(
        [l.lx, l.ly, l.rx, l.ry],
        [axis(0), axis(16), axis(32), axis(48)]
    );
}

#[test]
fn xbox_series_recorded_reports_at_rest_drive_nothing() {
    let l = StickLayout::parse(&hex(XBOX_SERIES)).unwrap();
    // btmon, handle 0x001e: Select, Share and Back pressed, sticks at rest.
    for value in [
        "eb 7e 5f 80 eb 7f 85 80 00 00 00 00 00 00 08 00",
        "eb 7e 5f 80 eb 7f 85 80 00 00 00 00 00 00 00 01",
        "eb 7e 5f 80 eb 7f 85 80 00 00 00 00 00 00 04 00",
    ] {
        let s = l.sticks(&hex(value)).unwrap();
        // 0x7eeb, 0x805f, 0x7feb, 0x8085 around the middle 0x8000 (Y negated).
        assert_eq!((s.lx, s.ly, s.rx, s.ry), (-277, -95, -21, -133));
        // D20: a resting stick moves no motor even at the default dead zone
        // (the left X offset is past 20 but truncates to throttle 0).
        for (v, dz) in [(s.ly, 20), (s.ry, 20)] {
            assert_eq!(stick_throttle(v, dz).get(), 0);
        }
    }
}

#[test]
fn xbox_series_full_deflection_is_full_throttle() {
    let l = StickLayout::parse(&hex(XBOX_SERIES)).unwrap();
    // Left stick pushed forward (HID Y = 0), right stick pulled back
    // (HID Rz = 0xFFFF).
    let mut r = hex("00 80 00 00 00 80 ff ff 00 00 00 00 00 00 00 00");
    let s = l.sticks(&r).unwrap();
    assert_eq!((s.ly, s.ry), (32767, -32767));
    assert_eq!(stick_throttle(s.ly, 20).get(), 100);
    assert_eq!(stick_throttle(s.ry, 20).get(), -100);
    // A report cut short reads nothing.
    r.truncate(7);
    assert_eq!(l.sticks(&r), None);
}

#[test]
fn xbox_elite_2_picks_the_gamepad_report_among_five() {
    let map = hex(XBOX_ELITE_2);
    assert_eq!(map.len(), 464, "the source gives 464 bytes");
    let l = StickLayout::parse(&map).unwrap();
    assert_eq!(l.report_id, Some(1));
    assert_eq!(
        [l.lx, l.ly, l.rx, l.ry],
        [axis(0), axis(16), axis(32), axis(48)]
    );
}

#[test]
fn sn30_pro_plus_uses_rx_ry_for_the_right_stick() {
    let map = hex(SN30_PRO_PLUS);
    assert_eq!(map.len(), 307, "the source gives 307 bytes");
    let l = StickLayout::parse(&map).unwrap();
    assert_eq!(l.report_id, Some(1));
    // Rx/Ry follow X/Y; Z and Rz are its 10-bit triggers.
    assert_eq!(
        [l.lx, l.ly, l.rx, l.ry],
        [axis(0), axis(16), axis(32), axis(48)]
    );
    // A report built from that layout: left half forward, right at rest,
    // triggers fully pressed (must not leak into the sticks).
    let r = hex("00 80 00 40 00 80 00 80 ff 03 ff 03 0f 00 00");
    let s = l.sticks(&r).unwrap();
    assert_eq!((s.lx, s.rx, s.ry), (0, 0, 0));
    assert_eq!(s.ly, 16384);
    assert_eq!(stick_throttle(s.ly, 20).get(), 50);
}

#[test]
fn every_cut_of_the_real_maps_is_handled() {
    for map in [XBOX_SERIES, XBOX_ELITE_2, SN30_PRO_PLUS].map(hex) {
        for n in 0..map.len() {
            let _ = StickLayout::parse(&map[..n]);
        }
    }
}

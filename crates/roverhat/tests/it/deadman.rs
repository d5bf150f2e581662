//! The dead-man helper against the fake device's 0x0014 timeouts (D8).

use crate::common;

use std::time::{Duration, Instant};

use common::{ble, t, uart};
use roverhat::{CommandId, DeadMan, Error};

#[test]
fn motors_hold_while_refreshed() {
    let (device, mut rover) = uart();
    let mut guard = DeadMan::new(&mut rover, Duration::from_millis(100)).unwrap();
    assert_eq!(guard.period(), Duration::from_millis(40));
    guard.drive([t(50), t(50), t(-50), t(-50)]).unwrap();
    let until = Instant::now() + Duration::from_millis(350);
    while Instant::now() < until {
        guard.tick().unwrap();
        assert_eq!(device.motors(), [50, 50, -50, -50]);
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(guard);
    let refreshes = device
        .received_ids()
        .iter()
        .filter(|id| **id == CommandId::SetAllFinite)
        .count();
    // 350 ms at one refresh per 40 ms.
    assert!((8..=11).contains(&refreshes), "{refreshes}");
}

#[test]
fn a_host_that_stops_refreshing_stops_the_rover_within_the_timeout() {
    let (device, mut rover) = uart();
    let mut guard = DeadMan::new(&mut rover, Duration::from_millis(100)).unwrap();
    guard.drive([t(80); 4]).unwrap();
    let last_refresh = Instant::now();
    // The host "crashes": no more refreshes, no Drop.
    std::mem::forget(guard);
    std::thread::sleep(Duration::from_millis(60));
    assert_eq!(device.motors(), [80; 4], "still inside the timeout");
    while device.motors() != [0; 4] {
        assert!(
            last_refresh.elapsed() < Duration::from_millis(110),
            "motors still running after the timeout"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(last_refresh.elapsed() >= Duration::from_millis(95));
    // The board stopped them by itself: the host sent no Kill.
    assert!(!device.received_ids().contains(&CommandId::KillAll));
}

#[test]
fn dropping_the_guard_kills_at_once() {
    let (device, mut rover) = uart();
    {
        let mut guard = DeadMan::new(&mut rover, Duration::from_millis(250)).unwrap();
        guard.drive([t(30); 4]).unwrap();
        guard.rover().nop().unwrap();
        assert_eq!(guard.throttles(), [t(30); 4]);
    }
    assert_eq!(device.motors(), [0; 4]);
    assert_eq!(device.received_ids().last(), Some(&CommandId::KillAll));
}

#[test]
fn stop_keeps_the_guard() {
    let (device, mut rover) = uart();
    let mut guard = DeadMan::new(&mut rover, Duration::from_millis(250)).unwrap();
    guard.drive([t(30); 4]).unwrap();
    guard.stop().unwrap();
    assert_eq!(device.motors(), [0; 4]);
    guard.refresh().unwrap();
    assert_eq!(device.motors(), [0; 4], "refresh after stop holds zero");
    assert!(guard.next_refresh() > Instant::now());
}

#[test]
fn a_zero_timeout_is_a_usage_error() {
    let (_device, mut rover) = uart();
    let err = DeadMan::new(&mut rover, Duration::ZERO).unwrap_err();
    assert!(matches!(err, Error::Invalid(_)), "{err:?}");
    assert_eq!(err.kind(), roverhat::ErrorKind::Usage);
}

#[test]
fn works_over_ble_too() {
    let (device, mut rover) = ble();
    let mut guard = DeadMan::new(&mut rover, Duration::from_millis(80)).unwrap();
    guard.drive([t(10); 4]).unwrap();
    assert_eq!(device.motors(), [10; 4]);
    std::mem::forget(guard);
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(device.motors(), [0; 4]);
}

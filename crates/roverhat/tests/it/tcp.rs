//! The client over a real TCP socket on loopback, with the fake device
//! served behind it (as `rover sim --tcp` serves the simulator).

use crate::common;

use std::io::{Read, Write};
use std::net::TcpListener;
use std::thread;
use std::time::{Duration, Instant};

use common::t;
use roverhat::testing::FakeDevice;
use roverhat::transport::{TcpTransport, Transport};
use roverhat::{Error, Rover};

/// Serves `device` to one TCP client until it disconnects or 5 s pass.
fn serve(device: FakeDevice) -> (String, thread::JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let handle = thread::spawn(move || {
        let (mut sock, _) = listener.accept().unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(1)))
            .unwrap();
        let mut uart = device.transport();
        let give_up = Instant::now() + Duration::from_secs(5);
        let mut buf = [0u8; 256];
        while Instant::now() < give_up {
            match sock.read(&mut buf) {
                Ok(0) => return,
                Ok(n) => uart.write_all(&buf[..n]).unwrap(),
                Err(_) => {}
            }
            let n = uart.read(&mut buf, Instant::now()).unwrap();
            if n > 0 && sock.write_all(&buf[..n]).is_err() {
                return;
            }
        }
    });
    (addr, handle)
}

#[test]
fn commands_over_tcp() {
    let device = FakeDevice::new();
    let (addr, server) = serve(device.clone());
    let mut rover = Rover::connect_tcp(&addr).unwrap();
    assert!(rover.link_name().starts_with("tcp 127.0.0.1:"));
    rover.set_all([t(12); 4]).unwrap();
    assert_eq!(device.motors(), [12; 4]);
    for _ in 0..10 {
        rover.nop().unwrap();
    }
    assert_eq!(rover.stats().responses, 11);
    assert!(rover.stats().latency.p99().unwrap() < Duration::from_millis(50));
    drop(rover);
    server.join().unwrap();
}

#[test]
fn a_closed_connection_is_disconnected() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let link = TcpTransport::connect(&addr).unwrap();
    drop(listener.accept().unwrap());
    let mut rover = Rover::new(link);
    let err = rover.nop().unwrap_err();
    assert!(
        matches!(err, Error::Disconnected { .. } | Error::Io { .. }),
        "{err:?}"
    );
    assert_eq!(err.kind(), roverhat::ErrorKind::Transport);
}

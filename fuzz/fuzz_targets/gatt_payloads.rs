//! Every BLE payload parser on arbitrary bytes: telemetry notifications,
//! Command Response values, Mailbox and Command writes. Nothing panics, and
//! what parses writes back to the same bytes (reserved bytes aside).
#![no_main]

use roverhat_protocol::ble::{
    command_write, parse_command_write, parse_mailbox_write, CommandResponse, Telemetry,
    TELEMETRY_LEN,
};
use roverhat_protocol::command::{Command, MAILBOX_LEN};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(pkt) = Telemetry::parse(data) {
        assert_eq!(data.len(), TELEMETRY_LEN);
        let bytes = pkt.to_bytes();
        let used = if pkt.packet_id() == 1 { 16 } else { 18 };
        assert_eq!(bytes.get(..used), data.get(..used));
        assert!(bytes.get(used..).is_some_and(|r| r.iter().all(|&b| b == 0)));
        let again = Telemetry::parse(&bytes).map(|p| p.to_bytes());
        assert_eq!(again, Ok(bytes));
    }

    match CommandResponse::parse(data) {
        Ok(r) => assert_eq!(&r.to_bytes()[..], data),
        Err(_) => assert_ne!(data.len(), CommandResponse::LEN),
    }

    match parse_mailbox_write(data) {
        Ok(mb) => {
            assert!((1..=MAILBOX_LEN).contains(&data.len()));
            assert_eq!(mb.get(..data.len()), Some(data));
            assert!(mb
                .get(data.len()..)
                .is_some_and(|r| r.iter().all(|&b| b == 0)));
        }
        Err(_) => assert!(data.is_empty() || data.len() > MAILBOX_LEN),
    }

    match parse_command_write(data) {
        Ok(id) => assert_eq!(&command_write(id)[..], data),
        Err(_) => assert_ne!(data.len(), 2),
    }

    // The firmware's BLE path: a Command write (2 bytes) with the rest as
    // the Mailbox write.
    if let (Some(id), Some(mb)) = (
        data.get(..2).and_then(|w| parse_command_write(w).ok()),
        data.get(2..).and_then(|w| parse_mailbox_write(w).ok()),
    ) {
        if let Ok(cmd) = Command::decode(id, &mb) {
            assert_eq!(Command::decode(id, &cmd.encode_mailbox()), Ok(cmd));
        }
    }
});

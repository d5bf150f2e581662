//! Any command id and mailbox: decoding never panics, and what decodes
//! re-encodes to a mailbox that decodes to the same command.
//!
//! Input: bytes 0..=1 the command id (little-endian), then up to 20 mailbox
//! bytes (missing ones are zero).
#![no_main]

use roverhat_protocol::command::{Command, MAILBOX_LEN};
use roverhat_protocol::frame::CommandFrame;
use roverhat_protocol::{CommandId, Error};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let id = CommandId::from(u16::from_le_bytes([
        data.first().copied().unwrap_or(0),
        data.get(1).copied().unwrap_or(0),
    ]));
    let mut mailbox = [0u8; MAILBOX_LEN];
    for (dst, src) in mailbox.iter_mut().zip(data.iter().skip(2)) {
        *dst = *src;
    }
    match Command::decode(id, &mailbox) {
        Ok(cmd) => {
            assert_eq!(cmd.id(), id);
            let again = cmd.encode_mailbox();
            assert_eq!(Command::decode(id, &again), Ok(cmd));
            assert_eq!(
                Command::decode(id, &again).map(|c| c.encode_mailbox()),
                Ok(again)
            );
        }
        Err(Error::UnknownCommand(raw)) => assert!(!id.is_known() && raw == id.value()),
        Err(Error::InvalidParam { command, .. }) => assert!(id.is_known() && command == id),
        Err(other) => panic!("unexpected error {other:?}"),
    }
    // The frame around it survives the wire unchanged.
    let frame = CommandFrame::new(id, mailbox);
    assert_eq!(CommandFrame::parse(&frame.to_bytes()), Ok(frame));
    assert_eq!(frame.command(), Command::decode(id, &mailbox));
});

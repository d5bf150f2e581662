//! trouble-host 0.8's behaviour while a new link waits to be accepted, and
//! the workarounds the BLE application has for it (`peripheral` module
//! docs):
//!
//! - (a) a central that holds a bond the board lost, and encrypts the
//!   moment the link is up, gets no answer to its encryption request (no
//!   LTK negative reply): it hangs. Workaround: bonds persisted and given
//!   to the stack at boot, so the board never lacks one a central holds
//!   from it.
//! - (b) `set_bondable` exists only on an accepted link: a central that
//!   pairs before the link is accepted is answered without bonding.
//!   Workaround: `set_bondable` is the first call on a new link, so a
//!   central pairing on the taken link (after its first GATT exchange, or
//!   its first refused write, D25) bonds.
//!
//! Each test shows the stack's behaviour first, then the workaround. When
//! the first half fails, the stack is fixed and the workaround can go.
//!
//! The harness (`tests/bumble/harness.py`, scenarios `bonded-peer`,
//! `pair-at-once` and `pair-after-discovery`) prints one check line with the outcome seen by the
//! Bumble phone.

use super::*;
use roverhat_firmware::settings::{self, Settings};
use roverhat_firmware::{AddressKind, Security};

/// The phone's identity (`F0:F1:F2:F3:F4:F5`, random static), as the
/// stack's address bytes (least significant first).
const PHONE: [u8; 6] = [0xF5, 0xF4, 0xF3, 0xF2, 0xF1, 0xF0];
/// The harness's `PEER_LTK`, as the stack holds a key (little-endian).
const PEER_LTK: [u8; 16] = [
    0x10, 0x11, 0x12, 0x13, 0x14, 0x15, 0x16, 0x17, 0x18, 0x19, 0x1A, 0x1B, 0x1C, 0x1D, 0x1E, 0x1F,
];
/// Long enough for the phone to act before the link is accepted.
const LATE_ACCEPT_MS: u64 = 400;

/// A Peripheral-role core that boots with the phone's bond in its
/// settings, as a board that kept it would.
fn core_with_the_phones_bond() -> DeviceCore {
    let mut board = StillBoard::<NVM_MIN_CAPACITY>::still();
    let mut s = Settings::DEFAULT;
    s.hosts.touch(Bond {
        peer: PHONE,
        kind: AddressKind::Random,
        key: PEER_LTK,
        irk: None,
        security: Security::Encrypted,
    });
    settings::save(&mut board.nvm, None, &s).unwrap();
    let mut c = DeviceCore::new();
    c.dev = Device::new(board, Instant::ZERO, ButtonState::Pressed);
    c.drain();
    assert_eq!(
        c.dev.settings().hosts.len(),
        1,
        "the bond is restored at boot"
    );
    c
}

/// Runs the Peripheral role with `core` against the harness's `scenario`;
/// the outcome the phone reported, whether its pairing (if any) agreed on
/// bonding, and the core afterwards.
fn run_quick_peer(
    python: &std::ffi::OsStr,
    scenario: &str,
    core: DeviceCore,
    accept: peripheral::Accept,
) -> (String, bool, DeviceCore) {
    let Started {
        mut child,
        port,
        lines: rx,
        reader,
    } = start_harness(python, &[scenario]);
    let core = RefCell::new(core);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let status = rt.block_on(async {
        let stream = tokio::net::TcpStream::connect(("127.0.0.1", port)).await.unwrap();
        stream.set_nodelay(true).unwrap();
        let (r, w) = tokio::io::split(stream);
        let transport: SerialTransport<NoopRawMutex, _, _> =
            SerialTransport::new(FromTokio::new(r), FromTokio::new(w));
        let controller: ExternalController<_, 10> = ExternalController::new(transport);
        let done = tokio::task::spawn_blocking(move || child.wait());
        tokio::select! {
            r = peripheral::run_with(controller, &core, "RoverHat-Twin", [0xC7, 0x11, 0x22, 0x33, 0x44, 0xC5], accept) => {
                panic!("the BLE application ended: {r:?}");
            }
            s = done => s.unwrap().unwrap(),
        }
    });
    reader.join().unwrap();
    let lines: Vec<String> = rx.try_iter().collect();
    for l in &lines {
        println!("{l}");
    }
    assert!(status.success(), "harness exit {status}: {lines:#?}");
    let line = lines
        .iter()
        .find(|l| l.contains(&format!("\"check\": \"{scenario}\"")))
        .unwrap_or_else(|| panic!("no {scenario} line: {lines:#?}"));
    let outcome = line
        .split("\"outcome\": \"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .unwrap_or("?")
        .to_owned();
    let bonding = line.contains("\"bonding\": true");
    (outcome, bonding, core.into_inner())
}

/// Workaround (a). The board lost the bond (a fresh core): the phone's
/// encryption request on a link not yet accepted gets no answer at all.
/// Beside it, the board that kept the bond and restored it at boot: the
/// same phone re-encrypts at once.
#[test]
fn peripheral_bond_lost_by_the_board_leaves_the_peer_hanging() {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let (outcome, _, core) = run_quick_peer(
        &python,
        "bonded-peer",
        DeviceCore::new(),
        peripheral::Accept::After(LATE_ACCEPT_MS),
    );
    assert_eq!(
        outcome, "hang",
        "trouble-host now answers an encryption request for a bond it lacks \
         while the link waits to be accepted ({outcome}): workaround (a) can go \
         (peripheral.rs, bonds restored before advertising)"
    );
    assert!(core.dev.settings().hosts.is_empty());

    // The workaround: the bond restored at boot. Same phone, same timing.
    let (outcome, _, core) = run_quick_peer(
        &python,
        "bonded-peer",
        core_with_the_phones_bond(),
        peripheral::Accept::After(LATE_ACCEPT_MS),
    );
    assert_eq!(outcome, "encrypted", "{:?}", core.events);
}

/// Workaround (b). A phone that pairs before the link is accepted is
/// answered without bonding (the link cannot be made bondable yet), and
/// the board keeps no bond. Beside it, the link made bondable first thing
/// after accept(): a phone pairing on the taken link bonds. (The
/// workaround cannot help a phone that pairs before the board takes the
/// link at all.)
#[test]
fn peripheral_pairing_before_accept_is_answered_without_bonding() {
    let Some(python) = std::env::var_os("ROVERHAT_BUMBLE_PYTHON") else {
        return;
    };
    let (outcome, bonding, core) = run_quick_peer(
        &python,
        "pair-at-once",
        DeviceCore::new(),
        peripheral::Accept::After(LATE_ACCEPT_MS),
    );
    assert_eq!(outcome, "encrypted", "{:?}", core.events);
    assert!(
        !bonding && core.dev.settings().hosts.is_empty(),
        "trouble-host now bonds a pairing that came before accept() \
         (bonding agreed: {bonding}, core bonds: {}): workaround (b) can go \
         (peripheral.rs, set_bondable right after accept)",
        core.dev.settings().hosts.len()
    );

    // The workaround: the link made bondable first thing, so a phone that
    // pairs once the board has taken the link (here after discovering the
    // services; phones pair on the first refused write, D25) bonds.
    let (outcome, bonding, core) = run_quick_peer(
        &python,
        "pair-after-discovery",
        DeviceCore::new(),
        peripheral::Accept::AtOnce,
    );
    assert_eq!(outcome, "encrypted", "{:?}", core.events);
    assert!(bonding, "{:?}", core.events);
    assert_eq!(core.dev.settings().hosts.len(), 1, "{:?}", core.events);
}

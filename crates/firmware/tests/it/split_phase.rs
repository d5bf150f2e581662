//! A split-phase NVM (writes cached, committed later, as flash behind a
//! radio scheduler is): the reset that applies new settings waits for the
//! commit, and a power cut before it leaves the old settings (D18).

use roverhat_firmware::hal::{self, ErrorKind, Nvm, Parts, Still};
use roverhat_firmware::Settings;
use roverhat_firmware::{
    ButtonState, Device, Input, Instant, Output, ResetCause, NVM_COMMIT_POLL_MS,
    NVM_COMMIT_WAIT_MS, SETTINGS_RESET_MS,
};
use roverhat_protocol::command::{Command, CsaGain, Throttle};
use roverhat_protocol::frame::{CommandFrame, ResponseFrame};
use roverhat_protocol::ResponseCode;

const LEN: usize = 512;

/// The image the core writes, and the copy that a commit puts on "flash".
#[derive(Debug, Clone)]
struct WriteBack {
    image: [u8; LEN],
    flash: [u8; LEN],
    pending: bool,
}

impl WriteBack {
    fn erased() -> Self {
        WriteBack {
            image: [0xFF; LEN],
            flash: [0xFF; LEN],
            pending: false,
        }
    }

    fn commit(&mut self) {
        self.flash = self.image;
        self.pending = false;
    }

    /// What a board finds after a power cut: the committed copy.
    fn after_power_cut(&self) -> Self {
        WriteBack {
            image: self.flash,
            flash: self.flash,
            pending: false,
        }
    }
}

impl hal::ErrorType for WriteBack {
    type Error = ErrorKind;
}

impl Nvm for WriteBack {
    fn capacity(&self) -> usize {
        LEN
    }
    fn read(&mut self, offset: usize, buf: &mut [u8]) -> Result<(), ErrorKind> {
        let src = self
            .image
            .get(offset..offset + buf.len())
            .ok_or(ErrorKind::OutOfRange)?;
        buf.copy_from_slice(src);
        Ok(())
    }
    fn write(&mut self, offset: usize, data: &[u8]) -> Result<(), ErrorKind> {
        let dst = self
            .image
            .get_mut(offset..offset + data.len())
            .ok_or(ErrorKind::OutOfRange)?;
        dst.copy_from_slice(data);
        self.pending = true;
        Ok(())
    }
    fn pending(&self) -> bool {
        self.pending
    }
}

type Dev = Device<Parts<Still, Still, Still, WriteBack>>;

fn boot(nvm: WriteBack) -> Dev {
    let board = Parts {
        imu: Still,
        tof: Still,
        current: Still,
        nvm,
    };
    let mut d = Device::new(board, Instant::ZERO, ButtonState::Released);
    while d.poll_output().is_some() {}
    d
}

/// Sends `cmd` at `ms`; the response code.
fn cmd(d: &mut Dev, ms: u64, cmd: Command) -> ResponseCode {
    let f = CommandFrame::from(cmd).to_bytes();
    d.handle(Instant::from_millis(ms), Input::Uart(&f));
    let mut code = None;
    while let Some(o) = d.poll_output() {
        if let Output::Uart(b) = o {
            code = Some(ResponseFrame::parse(&b).unwrap().code);
        }
    }
    code.unwrap()
}

/// Runs timeouts up to `ms`; the time of a settings reset, if one came.
fn run_to(d: &mut Dev, ms: u64) -> Option<u64> {
    let mut reset = None;
    while let Some(at) = d.poll_timeout() {
        if at > Instant::from_millis(ms) {
            break;
        }
        d.handle_timeout(at);
        while let Some(o) = d.poll_output() {
            if o == Output::Reset(ResetCause::SettingsChanged) {
                reset = Some(at.as_micros() / 1000);
            }
        }
    }
    reset
}

#[test]
fn the_settings_reset_waits_for_the_commit() {
    let mut d = boot(WriteBack::erased());
    let gains = [CsaGain::G0_5; 4];
    assert_eq!(
        cmd(&mut d, 10, Command::SetCsaGains(gains)),
        ResponseCode::Success
    );
    assert!(d.board().nvm.pending());
    // Due at 510 ms, held while the write is not durable: the reset window
    // goes on answering BUSY.
    assert_eq!(run_to(&mut d, 600), None);
    let throttle = Throttle::new(10).unwrap();
    assert_eq!(
        cmd(&mut d, 600, Command::SetMotor1(throttle)),
        ResponseCode::Busy
    );
    assert_eq!(d.settings().gains, [CsaGain::G2; 4]);
    d.board_mut().nvm.commit();
    let at = run_to(&mut d, 1000).expect("reset after the commit");
    assert!(at > 600 && at <= 600 + NVM_COMMIT_POLL_MS, "{at}");
    assert_eq!(d.settings().gains, gains);
    // And they are on "flash".
    let d = boot(d.board().nvm.after_power_cut());
    assert_eq!(d.settings().gains, gains);
}

#[test]
fn a_durable_store_resets_on_time() {
    let mut d = boot(WriteBack::erased());
    assert_eq!(
        cmd(&mut d, 10, Command::SetCsaGains([CsaGain::G1; 4])),
        ResponseCode::Success
    );
    d.board_mut().nvm.commit();
    assert_eq!(run_to(&mut d, 2000), Some(10 + SETTINGS_RESET_MS));
}

#[test]
fn a_power_cut_before_the_commit_leaves_the_old_settings() {
    let mut d = boot(WriteBack::erased());
    assert_eq!(
        cmd(&mut d, 10, Command::SetCsaGains([CsaGain::G1; 4])),
        ResponseCode::Success
    );
    d.board_mut().nvm.commit();
    run_to(&mut d, 1000);
    assert_eq!(
        cmd(&mut d, 1000, Command::SetCsaGains([CsaGain::G0_25; 4])),
        ResponseCode::Success
    );
    assert_eq!(run_to(&mut d, 1600), None);
    // Cut now: the last committed settings come back, whole.
    let cut = boot(d.board().nvm.after_power_cut());
    assert_eq!(cut.settings().gains, [CsaGain::G1; 4]);
}

#[test]
fn a_commit_that_never_comes_holds_the_reset_for_a_bounded_time() {
    let mut d = boot(WriteBack::erased());
    assert_eq!(
        cmd(&mut d, 10, Command::SetCsaGains([CsaGain::G1; 4])),
        ResponseCode::Success
    );
    let due = 10 + SETTINGS_RESET_MS;
    let at = run_to(&mut d, 10_000).expect("the reset goes ahead");
    assert!(
        at >= due + NVM_COMMIT_WAIT_MS && at <= due + NVM_COMMIT_WAIT_MS + NVM_COMMIT_POLL_MS,
        "{at}"
    );
    // Never committed: a power cut finds the defaults.
    let cut = boot(d.board().nvm.after_power_cut());
    assert_eq!(cut.settings().gains, [CsaGain::G2; 4]);
}

/// A small deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) % n
    }
}

/// Power cuts at random instants of a run of settings commands, with the
/// commits at random instants too: the board comes back on the settings of
/// the newest command acknowledged before the last commit, whole (D18).
#[test]
fn power_cuts_against_a_split_phase_store() {
    use roverhat_protocol::command::DeadZones;
    let mut rng = Rng(0x5EED_0018);
    for trial in 0..300 {
        let mut d = boot(WriteBack::erased());
        let mut acked = Vec::new();
        let mut durable = d.settings();
        let mut ms = 10;
        let steps = 1 + rng.below(12);
        for k in 0..steps {
            let v = u16::try_from(trial * 100 + k).unwrap();
            let code = cmd(
                &mut d,
                ms,
                Command::SetDeadZones(DeadZones {
                    left_x: v,
                    left_y: v,
                    right_x: v,
                    right_y: v,
                }),
            );
            assert_eq!(code, ResponseCode::Success);
            acked.push(d.settings());
            if rng.below(3) == 0 {
                d.board_mut().nvm.commit();
                durable = d.settings();
            }
            ms += 1 + rng.below(20);
            run_to(&mut d, ms);
        }
        let back = boot(d.board().nvm.after_power_cut()).settings();
        assert_eq!(back, durable, "trial {trial}");
        assert!(back == Settings::DEFAULT || acked.contains(&back));
    }
}

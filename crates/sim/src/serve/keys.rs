//! Keys on the terminal that move the virtual controller's sticks.

use std::io::{self, IsTerminal, Read};
use std::os::fd::AsFd;

use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use nix::sys::termios::{self, LocalFlags, SetArg, SpecialCharacterIndices, Termios};

pub(super) const HELP: &str = "gamepad keys: w/s left stick Y, i/k right stick Y, \
                               space centre, c controller off/on, q or Ctrl-C quit";

/// One step of a stick, raw units (a quarter of full deflection).
const STEP: i16 = 8192;

pub(super) enum Action {
    Sticks { ly: i16, ry: i16 },
    Toggle,
}

/// Standard input in non-canonical, no-echo mode (signals still work),
/// restored on drop.
pub(super) struct Keyboard {
    saved: Termios,
    ly: i16,
    ry: i16,
    eof: bool,
    quit: bool,
}

fn step(v: i16, up: bool) -> i16 {
    let v = if up {
        v.saturating_add(STEP)
    } else {
        v.saturating_sub(STEP)
    };
    v.clamp(-32767, 32767)
}

impl Keyboard {
    /// `None` when standard input is not a terminal.
    pub(super) fn open() -> io::Result<Option<Keyboard>> {
        let stdin = io::stdin();
        if !stdin.is_terminal() {
            return Ok(None);
        }
        let saved = termios::tcgetattr(stdin.as_fd()).map_err(io::Error::from)?;
        let mut t = saved.clone();
        t.local_flags.remove(LocalFlags::ICANON | LocalFlags::ECHO);
        for (index, value) in [
            (SpecialCharacterIndices::VMIN, 1),
            (SpecialCharacterIndices::VTIME, 0),
        ] {
            if let Some(c) = t.control_chars.get_mut(index as usize) {
                *c = value;
            }
        }
        termios::tcsetattr(stdin.as_fd(), SetArg::TCSANOW, &t).map_err(io::Error::from)?;
        Ok(Some(Keyboard {
            saved,
            ly: 0,
            ry: 0,
            eof: false,
            quit: false,
        }))
    }

    pub(super) fn quit(&self) -> bool {
        self.quit
    }

    fn read_byte(&mut self) -> Option<u8> {
        if self.eof {
            return None;
        }
        let stdin = io::stdin();
        let mut fds = [PollFd::new(stdin.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::ZERO) {
            Ok(n) if n > 0 => {}
            _ => return None,
        }
        let mut b = [0u8; 1];
        match stdin.lock().read(&mut b) {
            Ok(1) => Some(b.first().copied().unwrap_or_default()),
            Ok(_) | Err(_) => {
                self.eof = true;
                None
            }
        }
    }

    pub(super) fn next_action(&mut self) -> Option<Action> {
        loop {
            let b = self.read_byte()?;
            match b {
                b'w' | b'W' => self.ly = step(self.ly, true),
                b's' | b'S' => self.ly = step(self.ly, false),
                b'i' | b'I' => self.ry = step(self.ry, true),
                b'k' | b'K' => self.ry = step(self.ry, false),
                b' ' => {
                    self.ly = 0;
                    self.ry = 0;
                }
                b'c' | b'C' => return Some(Action::Toggle),
                b'q' | b'Q' => {
                    self.quit = true;
                    return None;
                }
                _ => continue,
            }
            return Some(Action::Sticks {
                ly: self.ly,
                ry: self.ry,
            });
        }
    }
}

impl Drop for Keyboard {
    fn drop(&mut self) {
        let _ = termios::tcsetattr(io::stdin().as_fd(), SetArg::TCSANOW, &self.saved);
    }
}

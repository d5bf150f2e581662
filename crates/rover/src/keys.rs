//! Key input for `rover teleop` and `rover dashboard`: from the terminal in
//! raw mode, or as named keys read line by line from stdin
//! (`--keys-from-stdin`), for scripts and for hosts without a terminal.
//!
//! # Script lines
//!
//! Each line of a script is one of:
//!
//! | line | meaning |
//! |---|---|
//! | `w`, `a`, `s`, `d`, `m`, `t`, `+`, `-`, `1`..`9`, `0`, ... | a press of that character key |
//! | `up`, `down`, `left`, `right` | an arrow key |
//! | `space`, `esc`, `tab`, `enter`, `q` | those keys (`space` kills, `q` and `esc` quit) |
//! | `ctrl-c` | Ctrl-C (quits, as in the terminal) |
//! | `release KEY`, `repeat KEY` | a release or an auto-repeat of KEY |
//! | `wait DURATION` | pause reading the script, e.g. `wait 500ms` |
//! | empty, or starting with `#` | ignored |
//!
//! Names are case-insensitive except single characters (`W` is Shift+w).
//! A line that is none of these is reported on stderr and skipped. The
//! end of the script (stdin closed) counts as `q`: the motors are stopped
//! and the program ends.
//!
//! ```
//! use roverhat_cli::keys::{parse_line, Line};
//! use roverhat_tui::{Key, KeyCode, KeyKind};
//!
//! assert_eq!(parse_line("up"), Ok(Line::Key(Key::new(KeyCode::Up))));
//! assert_eq!(parse_line("W"), Ok(Line::Key(Key::char('W'))));
//! assert_eq!(
//!     parse_line("release space"),
//!     Ok(Line::Key(Key::char(' ').with_kind(KeyKind::Release)))
//! );
//! assert_eq!(parse_line("wait 0.2s"), Ok(Line::Wait(std::time::Duration::from_millis(200))));
//! assert!(parse_line("jump").is_err());
//! ```

use std::io::{self, BufRead};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread;
use std::time::Duration;

use roverhat_tui::{Event, Key, KeyCode, KeyKind};

/// One line of a key script.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    /// A key event.
    Key(Key),
    /// Pause the script this long.
    Wait(Duration),
    /// Nothing (blank or a comment).
    Nothing,
}

/// Why a script line was not understood.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadLine(String);

impl std::fmt::Display for BadLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadLine {}

/// The key a name stands for (`w`, `up`, `space`, `ctrl-c`, ...).
///
/// # Errors
/// [`BadLine`] naming the keys known.
pub fn parse_key(name: &str) -> Result<Key, BadLine> {
    let mut chars = name.chars();
    if let (Some(c), None) = (chars.next(), chars.next()) {
        if !c.is_control() && !c.is_whitespace() {
            return Ok(Key::char(c));
        }
    }
    let code = match name.to_ascii_lowercase().as_str() {
        "up" => KeyCode::Up,
        "down" => KeyCode::Down,
        "left" => KeyCode::Left,
        "right" => KeyCode::Right,
        "space" => KeyCode::Char(' '),
        "esc" | "escape" => KeyCode::Esc,
        "tab" => KeyCode::Tab,
        "enter" | "return" => KeyCode::Enter,
        "backspace" => KeyCode::Backspace,
        "ctrl-c" | "ctrl+c" | "^c" => return Ok(Key::ctrl('c')),
        _ => {
            return Err(BadLine(format!(
                "'{name}' is not a key name: use a character (w, s, +, 5, ...), up, down, left, \
                 right, space, esc, tab, enter, ctrl-c"
            )))
        }
    };
    Ok(Key::new(code))
}

/// Reads one script line (see the [module docs](self)).
///
/// # Errors
/// [`BadLine`] for a line that is not a key, a `wait` or a comment.
pub fn parse_line(line: &str) -> Result<Line, BadLine> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return Ok(Line::Nothing);
    }
    let (word, rest) = match line.split_once(char::is_whitespace) {
        Some((w, r)) => (w, r.trim()),
        None => (line, ""),
    };
    match word.to_ascii_lowercase().as_str() {
        "wait" | "sleep" if !rest.is_empty() => crate::vocab::parse_duration(rest)
            .map(|ms| Line::Wait(Duration::from_millis(u64::from(ms.get()))))
            .map_err(|e| BadLine(format!("wait {rest}: {e} (e.g. wait 200ms)"))),
        "release" if !rest.is_empty() => {
            Ok(Line::Key(parse_key(rest)?.with_kind(KeyKind::Release)))
        }
        "repeat" if !rest.is_empty() => Ok(Line::Key(parse_key(rest)?.with_kind(KeyKind::Repeat))),
        _ if rest.is_empty() => parse_key(word).map(Line::Key),
        _ => Err(BadLine(format!(
            "'{line}' is not a script line: one key a line, or `wait 200ms`, `release KEY`"
        ))),
    }
}

/// A source of input events for a session.
pub trait Input {
    /// Waits up to `timeout` for one input. `Ok(None)` when nothing came
    /// in time.
    ///
    /// # Errors
    /// The input is gone (the terminal was lost): the session ends as it
    /// does on SIGTERM, stopping the motors first.
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>>;
}

/// No input at all: every wait just passes (text frames, tests).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoInput;

impl Input for NoInput {
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>> {
        thread::sleep(timeout);
        Ok(None)
    }
}

/// The terminal in raw mode (crossterm).
#[derive(Debug, Clone, Copy, Default)]
pub struct TerminalInput;

impl Input for TerminalInput {
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>> {
        roverhat_tui::terminal::poll_event(timeout)
    }
}

/// What the script reader hands over.
#[derive(Debug)]
pub enum Scripted {
    /// A key.
    Key(Key),
    /// A line that was not understood, with its number.
    Bad(usize, BadLine),
    /// The script ended (or stdin failed).
    End,
}

/// Keys read from lines of text on a thread of their own, so waiting for
/// the next key never holds up the drive refresh.
#[derive(Debug)]
pub struct ScriptInput {
    rx: Receiver<Scripted>,
    ended: bool,
    warnings: Vec<String>,
}

impl ScriptInput {
    /// Reads the process's stdin.
    #[must_use]
    pub fn stdin() -> ScriptInput {
        ScriptInput::from_reader(io::stdin())
    }

    /// Reads `reader` line by line.
    pub fn from_reader<R: io::Read + Send + 'static>(reader: R) -> ScriptInput {
        let (tx, rx) = mpsc::channel();
        thread::spawn(move || {
            let mut lines = io::BufReader::new(reader).lines();
            let mut n = 0usize;
            loop {
                n += 1;
                let item = match lines.next() {
                    Some(Ok(text)) => match parse_line(&text) {
                        Ok(Line::Key(k)) => Scripted::Key(k),
                        Ok(Line::Wait(d)) => {
                            thread::sleep(d);
                            continue;
                        }
                        Ok(Line::Nothing) => continue,
                        Err(e) => Scripted::Bad(n, e),
                    },
                    Some(Err(_)) | None => Scripted::End,
                };
                let end = matches!(item, Scripted::End);
                if tx.send(item).is_err() || end {
                    return;
                }
            }
        });
        ScriptInput {
            rx,
            ended: false,
            warnings: Vec::new(),
        }
    }

    /// Messages about script lines that were skipped, taken once.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }
}

impl Input for ScriptInput {
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>> {
        if self.ended {
            // After the end only `q` remains to be said; it was said.
            thread::sleep(timeout);
            return Ok(None);
        }
        match self.rx.recv_timeout(timeout) {
            Ok(Scripted::Key(k)) => Ok(Some(Event::Key(k))),
            Ok(Scripted::Bad(n, e)) => {
                self.warnings.push(format!("line {n}: {e}"));
                Ok(None)
            }
            Ok(Scripted::End) | Err(RecvTimeoutError::Disconnected) => {
                self.ended = true;
                Ok(Some(Event::Key(Key::char('q'))))
            }
            Err(RecvTimeoutError::Timeout) => Ok(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn names_and_lines() {
        for (name, code) in [
            ("down", KeyCode::Down),
            ("LEFT", KeyCode::Left),
            ("Right", KeyCode::Right),
            ("esc", KeyCode::Esc),
            ("tab", KeyCode::Tab),
            ("enter", KeyCode::Enter),
            ("space", KeyCode::Char(' ')),
            ("q", KeyCode::Char('q')),
            ("+", KeyCode::Char('+')),
            ("7", KeyCode::Char('7')),
        ] {
            assert_eq!(parse_key(name), Ok(Key::new(code)), "{name}");
        }
        assert!(parse_key("ctrl-c").unwrap().is_ctrl_c());
        assert_eq!(parse_line("  # comment"), Ok(Line::Nothing));
        assert_eq!(parse_line(""), Ok(Line::Nothing));
        assert_eq!(
            parse_line("repeat w"),
            Ok(Line::Key(Key::char('w').with_kind(KeyKind::Repeat)))
        );
        for bad in ["wait", "wait 5", "w s", "release", "upp", "release jump"] {
            assert!(parse_line(bad).is_err(), "{bad}");
        }
        assert!(parse_line("upp")
            .unwrap_err()
            .to_string()
            .contains("not a key name"));
    }

    #[test]
    fn script_input_delivers_keys_waits_and_ends_with_q() {
        let text = "w\nnonsense here\nwait 60ms\nup\n";
        let mut input = ScriptInput::from_reader(io::Cursor::new(text.as_bytes().to_vec()));
        let t0 = Instant::now();
        let mut got = Vec::new();
        while got.len() < 3 && t0.elapsed() < Duration::from_secs(5) {
            if let Some(e) = input.next_event(Duration::from_millis(20)).unwrap() {
                got.push((e, t0.elapsed()));
            }
        }
        let events: Vec<Event> = got.iter().map(|(e, _)| *e).collect();
        assert_eq!(
            events,
            vec![
                Event::Key(Key::char('w')),
                Event::Key(Key::new(KeyCode::Up)),
                Event::Key(Key::char('q')),
            ]
        );
        assert!(got[1].1 >= Duration::from_millis(55), "{:?}", got[1].1);
        let warnings = input.take_warnings();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].starts_with("line 2:"), "{warnings:?}");
        // Nothing after the end.
        assert_eq!(input.next_event(Duration::from_millis(1)).unwrap(), None);
    }
}

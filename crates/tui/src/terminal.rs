//! The real terminal: raw mode, alternate screen, and getting back out.
//!
//! A dashboard that dies with the terminal in raw mode leaves the user's
//! shell unusable, and one that dies while driving leaves the rover moving.
//! This module handles the first; the caller handles the second by sending
//! [`App::shutdown`]'s command on every way out.
//!
//! - [`TerminalGuard::enter`] switches to raw mode and the alternate
//!   screen; dropping the guard (or [`TerminalGuard::restore`]) switches
//!   back, also when the caller returns early with `?`.
//! - [`install_panic_hook`] restores the terminal before the panic message
//!   is printed, so the message is readable and the shell usable.
//! - In raw mode Ctrl-C is not a signal: it arrives as a key, which
//!   [`convert`] passes on and [`App`] treats as quit (Kill All
//!   Motors first). SIGTERM and SIGHUP still arrive as signals: the caller
//!   sets a flag in its handler, and its loop then sends
//!   `app.shutdown()`, drops the guard and exits.
//! - A lost terminal shows as an error from [`poll_event`]: treat it as a
//!   signal (send `app.shutdown()`, then exit).
//!
//! ```no_run
//! use std::time::{Duration, Instant};
//! use roverhat_tui::terminal::{install_panic_hook, poll_event, TerminalGuard};
//! use roverhat_tui::{Action, App, Event, Teleop};
//!
//! # fn send(_: roverhat_protocol::command::Command) {}
//! # fn main() -> std::io::Result<()> {
//! install_panic_hook();
//! let mut term = TerminalGuard::enter()?;
//! let mut app = App::new().with_teleop(Teleop::default());
//! let start = Instant::now();
//! while !app.should_quit() {
//!     term.draw(&app)?;
//!     let now = start.elapsed();
//!     let wait = app.next_wakeup().map_or(Duration::from_millis(100), |w| w.saturating_sub(now));
//!     let event = match poll_event(wait.min(Duration::from_millis(100))) {
//!         Ok(e) => e.unwrap_or(Event::Tick),
//!         Err(_) => { send(app.shutdown()); break; } // the terminal is gone
//!     };
//!     for action in app.handle_event(start.elapsed(), event) {
//!         match action {
//!             Action::Send(cmd) => send(cmd),
//!             Action::Quit => break,
//!         }
//!     }
//! }
//! term.restore()?;
//! # Ok(())
//! # }
//! ```

use std::io::{self, Stdout, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

pub use ratatui::crossterm;

use crossterm::event::{
    self as ct, DisableFocusChange, EnableFocusChange, KeyEventKind, KeyModifiers,
    KeyboardEnhancementFlags, PopKeyboardEnhancementFlags, PushKeyboardEnhancementFlags,
};
use crossterm::terminal::{EnterAlternateScreen, LeaveAlternateScreen};
use crossterm::{cursor, execute};
use ratatui::backend::CrosstermBackend;
use ratatui::Terminal;

use crate::app::App;
use crate::event::{Event, Key, KeyCode, KeyKind, Modifiers};

/// Whether key-release reporting was switched on, so restoring switches it
/// off again (also from the panic hook, which has no guard at hand).
static KEY_RELEASES: AtomicBool = AtomicBool::new(false);

/// The ratatui terminal the guard owns.
pub type CrosstermTerminal = Terminal<CrosstermBackend<Stdout>>;

/// Raw mode and the alternate screen for as long as it lives.
///
/// ```no_run
/// # fn main() -> std::io::Result<()> {
/// let mut term = roverhat_tui::TerminalGuard::enter()?;
/// term.draw(&roverhat_tui::App::new())?;
/// # Ok(())
/// # }   // dropped here: the terminal is back as it was
/// ```
pub struct TerminalGuard {
    terminal: CrosstermTerminal,
    active: bool,
}

impl core::fmt::Debug for TerminalGuard {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("TerminalGuard")
            .field("active", &self.active)
            .finish_non_exhaustive()
    }
}

impl TerminalGuard {
    /// Enters raw mode and the alternate screen, hides the cursor and asks
    /// for focus events.
    ///
    /// # Errors
    /// The I/O error of the first step that failed (no terminal, for
    /// example); whatever was already switched is switched back first.
    pub fn enter() -> io::Result<TerminalGuard> {
        crossterm::terminal::enable_raw_mode()?;
        let setup = write_enter(&mut io::stdout())
            .and_then(|()| Terminal::new(CrosstermBackend::new(io::stdout())));
        match setup {
            Ok(mut terminal) => {
                terminal.clear()?;
                Ok(TerminalGuard {
                    terminal,
                    active: true,
                })
            }
            Err(e) => {
                let _ = restore_terminal();
                Err(e)
            }
        }
    }

    /// Asks the terminal to report key releases too (the kitty keyboard
    /// protocol), so a drive key stops the moment it is let go. Terminals
    /// without the protocol ignore the request, and the teleop falls back
    /// to its key-hold expiry.
    #[must_use]
    pub fn with_key_releases(self) -> TerminalGuard {
        let flags = KeyboardEnhancementFlags::DISAMBIGUATE_ESCAPE_CODES
            | KeyboardEnhancementFlags::REPORT_EVENT_TYPES;
        if execute!(io::stdout(), PushKeyboardEnhancementFlags(flags)).is_ok() {
            KEY_RELEASES.store(true, Ordering::SeqCst);
        }
        self
    }

    /// The ratatui terminal, to draw other widgets.
    pub fn terminal(&mut self) -> &mut CrosstermTerminal {
        &mut self.terminal
    }

    /// Draws `app` over the whole screen (resizes are picked up here).
    ///
    /// # Errors
    /// The terminal's I/O error.
    pub fn draw(&mut self, app: &App) -> io::Result<()> {
        self.terminal
            .draw(|frame| frame.render_widget(app, frame.area()))
            .map(|_| ())
    }

    /// Leaves the alternate screen and raw mode now. Dropping the guard does
    /// the same; calling this first lets the caller see errors. Safe to call
    /// more than once.
    ///
    /// # Errors
    /// The first I/O error; every step is tried regardless.
    pub fn restore(&mut self) -> io::Result<()> {
        if !self.active {
            return Ok(());
        }
        self.active = false;
        restore_terminal()
    }
}

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        let _ = self.restore();
    }
}

/// Writes what switches a terminal to the dashboard's screen: alternate
/// screen, hidden cursor, focus reporting.
///
/// # Errors
/// The writer's I/O error.
pub fn write_enter<W: Write>(out: &mut W) -> io::Result<()> {
    execute!(out, EnterAlternateScreen, cursor::Hide, EnableFocusChange)
}

/// Writes what switches a terminal back: key-release reporting off (when
/// it was switched on), focus reporting off, cursor shown, main screen.
///
/// # Errors
/// The writer's I/O error.
pub fn write_restore<W: Write>(out: &mut W) -> io::Result<()> {
    if KEY_RELEASES.swap(false, Ordering::SeqCst) {
        execute!(out, PopKeyboardEnhancementFlags)?;
    }
    execute!(out, DisableFocusChange, cursor::Show, LeaveAlternateScreen)
}

/// Puts the terminal back as the shell expects it: leaves raw mode and the
/// alternate screen. Safe to call when neither is on.
///
/// # Errors
/// The first I/O error; both steps are tried regardless.
pub fn restore_terminal() -> io::Result<()> {
    let screen = write_restore(&mut io::stdout());
    let raw = crossterm::terminal::disable_raw_mode();
    screen.and(raw)
}

/// Installs a panic hook that restores the terminal, then runs the hook
/// that was there before (which prints the message). Call once, before
/// [`TerminalGuard::enter`].
///
/// The hook cannot reach the board: the caller's own unwinding or exit path
/// sends Kill All Motors, and failing that the drive commands' timeouts
/// stop the motors within 250 ms.
pub fn install_panic_hook() {
    chain_panic_hook(|| {
        let _ = restore_terminal();
    });
}

fn chain_panic_hook(restore: fn()) {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore();
        previous(info);
    }));
}

/// Waits up to `timeout` for terminal input and converts it.
///
/// `Ok(None)` when nothing came in time, or the input was one this crate
/// has no use for (mouse, paste, resize: the next draw picks up a new
/// size).
///
/// # Errors
/// The terminal's I/O error, which means the terminal is gone.
pub fn poll_event(timeout: Duration) -> io::Result<Option<Event>> {
    if ct::poll(timeout)? {
        Ok(convert(&ct::read()?))
    } else {
        Ok(None)
    }
}

/// A crossterm event as this crate's [`Event`], if it is one.
#[must_use]
pub fn convert(event: &ct::Event) -> Option<Event> {
    match event {
        ct::Event::Key(k) => convert_key(k).map(Event::Key),
        ct::Event::FocusLost => Some(Event::FocusLost),
        _ => None,
    }
}

/// A crossterm key event as a [`Key`], if the key is one this crate names.
#[must_use]
pub fn convert_key(key: &ct::KeyEvent) -> Option<Key> {
    let code = match key.code {
        ct::KeyCode::Char(c) => KeyCode::Char(c),
        ct::KeyCode::Up => KeyCode::Up,
        ct::KeyCode::Down => KeyCode::Down,
        ct::KeyCode::Left => KeyCode::Left,
        ct::KeyCode::Right => KeyCode::Right,
        ct::KeyCode::Esc => KeyCode::Esc,
        ct::KeyCode::Enter => KeyCode::Enter,
        ct::KeyCode::Tab => KeyCode::Tab,
        ct::KeyCode::Backspace => KeyCode::Backspace,
        ct::KeyCode::F(n) => KeyCode::F(n),
        // Modifier keys alone (reported with key releases on) drive nothing.
        ct::KeyCode::Modifier(_) => return None,
        _ => KeyCode::Other,
    };
    let mut modifiers = Modifiers::NONE;
    for (theirs, ours) in [
        (KeyModifiers::SHIFT, Modifiers::SHIFT),
        (KeyModifiers::CONTROL, Modifiers::CTRL),
        (KeyModifiers::ALT, Modifiers::ALT),
    ] {
        if key.modifiers.contains(theirs) {
            modifiers = modifiers | ours;
        }
    }
    let kind = match key.kind {
        KeyEventKind::Press => KeyKind::Press,
        KeyEventKind::Repeat => KeyKind::Repeat,
        KeyEventKind::Release => KeyKind::Release,
    };
    Some(Key {
        code,
        modifiers,
        kind,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    fn ct_key(code: ct::KeyCode, mods: KeyModifiers, kind: KeyEventKind) -> ct::Event {
        ct::Event::Key(ct::KeyEvent::new_with_kind(code, mods, kind))
    }

    #[test]
    fn ctrl_c_arrives_as_a_quit_key() {
        let ev = ct_key(
            ct::KeyCode::Char('c'),
            KeyModifiers::CONTROL,
            KeyEventKind::Press,
        );
        let Some(Event::Key(k)) = convert(&ev) else {
            panic!("not a key");
        };
        assert!(k.is_ctrl_c());
        let mut app = App::new();
        let actions = app.handle_event(Duration::ZERO, Event::Key(k));
        assert_eq!(
            actions,
            vec![
                crate::Action::Send(roverhat_protocol::command::Command::KillAll),
                crate::Action::Quit
            ]
        );
    }

    #[test]
    fn keys_modifiers_and_kinds_convert() {
        let cases = [
            (ct::KeyCode::Up, KeyCode::Up),
            (ct::KeyCode::Down, KeyCode::Down),
            (ct::KeyCode::Left, KeyCode::Left),
            (ct::KeyCode::Right, KeyCode::Right),
            (ct::KeyCode::Esc, KeyCode::Esc),
            (ct::KeyCode::Tab, KeyCode::Tab),
            (ct::KeyCode::Char(' '), KeyCode::Char(' ')),
            (ct::KeyCode::F(5), KeyCode::F(5)),
            (ct::KeyCode::Home, KeyCode::Other),
        ];
        for (theirs, ours) in cases {
            let ev = ct_key(theirs, KeyModifiers::NONE, KeyEventKind::Press);
            assert_eq!(convert(&ev), Some(Event::Key(Key::new(ours))));
        }
        let ev = ct_key(
            ct::KeyCode::Char('W'),
            KeyModifiers::SHIFT | KeyModifiers::ALT,
            KeyEventKind::Release,
        );
        let want = Key::char('W')
            .with_modifiers(Modifiers::SHIFT | Modifiers::ALT)
            .with_kind(KeyKind::Release);
        assert_eq!(convert(&ev), Some(Event::Key(want)));
        let ev = ct_key(
            ct::KeyCode::Char('w'),
            KeyModifiers::NONE,
            KeyEventKind::Repeat,
        );
        assert_eq!(
            convert(&ev),
            Some(Event::Key(Key::char('w').with_kind(KeyKind::Repeat)))
        );
        let shift = ct_key(
            ct::KeyCode::Modifier(ct::ModifierKeyCode::LeftShift),
            KeyModifiers::SHIFT,
            KeyEventKind::Press,
        );
        assert_eq!(convert(&shift), None);
    }

    #[test]
    fn other_events_are_dropped_or_mapped() {
        assert_eq!(convert(&ct::Event::Resize(80, 24)), None);
        assert_eq!(convert(&ct::Event::FocusGained), None);
        assert_eq!(convert(&ct::Event::FocusLost), Some(Event::FocusLost));
        assert_eq!(convert(&ct::Event::Paste("w".into())), None);
    }

    #[test]
    fn enter_and_restore_sequences() {
        let mut enter = Vec::new();
        write_enter(&mut enter).unwrap();
        let enter = String::from_utf8(enter).unwrap();
        assert!(enter.contains("\x1b[?1049h"), "{enter:?}"); // alternate screen
        assert!(enter.contains("\x1b[?25l"), "{enter:?}"); // cursor hidden
        assert!(enter.contains("\x1b[?1004h"), "{enter:?}"); // focus events

        let mut restore = Vec::new();
        write_restore(&mut restore).unwrap();
        let restore = String::from_utf8(restore).unwrap();
        assert!(restore.contains("\x1b[?1049l"), "{restore:?}");
        assert!(restore.contains("\x1b[?25h"), "{restore:?}");
        assert!(restore.contains("\x1b[?1004l"), "{restore:?}");
        // Leaving the alternate screen is the last step.
        assert!(restore.ends_with("\x1b[?1049l"), "{restore:?}");
        // Key-release reporting is popped only when it was pushed.
        assert!(!restore.contains("\x1b[<1u"), "{restore:?}");
        KEY_RELEASES.store(true, Ordering::SeqCst);
        let mut again = Vec::new();
        write_restore(&mut again).unwrap();
        assert!(String::from_utf8(again).unwrap().starts_with("\x1b[<1u"));
        assert!(!KEY_RELEASES.load(Ordering::SeqCst));
    }

    static RESTORED: AtomicUsize = AtomicUsize::new(0);
    static PRINTED_AFTER_RESTORE: AtomicBool = AtomicBool::new(false);

    #[test]
    fn panic_hook_restores_before_the_previous_hook() {
        let original = std::panic::take_hook();
        // Stand-in for the default hook: records whether restore ran first.
        std::panic::set_hook(Box::new(|_| {
            PRINTED_AFTER_RESTORE.store(RESTORED.load(Ordering::SeqCst) > 0, Ordering::SeqCst);
        }));
        chain_panic_hook(|| {
            RESTORED.fetch_add(1, Ordering::SeqCst);
        });
        let result = std::thread::spawn(|| panic!("boom")).join();
        std::panic::set_hook(original);
        assert!(result.is_err());
        assert!(RESTORED.load(Ordering::SeqCst) >= 1);
        assert!(PRINTED_AFTER_RESTORE.load(Ordering::SeqCst));
    }
}

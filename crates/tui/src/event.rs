//! Input events, independent of any terminal library.
//!
//! The dashboard and the teleop state machine only see these types, so
//! tests build them directly and any backend can feed them.
//! [`terminal::convert`](crate::terminal::convert) maps crossterm's events.
//!
//! Terminals normally report key presses and auto-repeats but no releases.
//! A [`KeyKind::Release`] is only seen where the terminal offers it (the
//! kitty keyboard protocol, see
//! [`TerminalGuard::with_key_releases`](crate::TerminalGuard::with_key_releases));
//! the teleop works without it by letting a drive key expire.

use roverhat_protocol::command::{stick_throttle, DeadZones, Throttle};

/// The four stick axes of a game controller, raw int16, up and right
/// positive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Sticks {
    /// Left stick X.
    pub lx: i16,
    /// Left stick Y.
    pub ly: i16,
    /// Right stick X.
    pub rx: i16,
    /// Right stick Y.
    pub ry: i16,
}

impl Sticks {
    /// Sticks at rest.
    pub const CENTRED: Sticks = Sticks {
        lx: 0,
        ly: 0,
        rx: 0,
        ry: 0,
    };

    /// The sticks after the dead zones of D20, as throttles: left X, left
    /// Y, right X, right Y.
    #[must_use]
    pub fn throttles(&self, dz: &DeadZones) -> [Throttle; 4] {
        [
            stick_throttle(self.lx, dz.left_x),
            stick_throttle(self.ly, dz.left_y),
            stick_throttle(self.rx, dz.right_x),
            stick_throttle(self.ry, dz.right_y),
        ]
    }
}

/// One input to [`App::handle_event`](crate::App::handle_event).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A key was pressed, repeated or released.
    Key(Key),
    /// Time has passed: run timers (drive refresh, key-hold expiry, chart
    /// scrolling). Send one whenever [`App::next_wakeup`](crate::App::next_wakeup)
    /// is reached, and at least every 100 ms or so.
    Tick,
    /// The game controller's sticks now read this (raw int16, up and right
    /// positive).
    Gamepad(Sticks),
    /// Stop every motor now (a controller's stop button, for example).
    Kill,
    /// The terminal lost focus: no further key events will come, so held
    /// drive keys are released at once.
    FocusLost,
}

/// A key on the keyboard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KeyCode {
    /// A printable character (letters as typed, so Shift+w is `'W'`).
    Char(char),
    /// Arrow up.
    Up,
    /// Arrow down.
    Down,
    /// Arrow left.
    Left,
    /// Arrow right.
    Right,
    /// Escape.
    Esc,
    /// Enter or Return.
    Enter,
    /// Tab.
    Tab,
    /// Backspace.
    Backspace,
    /// Function key F1..F24.
    F(u8),
    /// Any other key.
    Other,
}

/// What happened to the key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum KeyKind {
    /// Pressed (the usual, and the only kind many terminals report).
    #[default]
    Press,
    /// An auto-repeat while held (reported as such by few terminals; most
    /// send repeats as presses).
    Repeat,
    /// Released (only with terminals that report it).
    Release,
}

/// A set of modifier keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Modifiers(u8);

impl Modifiers {
    /// No modifier.
    pub const NONE: Modifiers = Modifiers(0);
    /// Shift.
    pub const SHIFT: Modifiers = Modifiers(1);
    /// Control.
    pub const CTRL: Modifiers = Modifiers(2);
    /// Alt (Option).
    pub const ALT: Modifiers = Modifiers(4);

    /// `true` when every modifier of `other` is in `self`.
    #[must_use]
    pub fn contains(self, other: Modifiers) -> bool {
        self.0 & other.0 == other.0
    }

    /// Both sets together.
    #[must_use]
    pub fn union(self, other: Modifiers) -> Modifiers {
        Modifiers(self.0 | other.0)
    }
}

impl core::ops::BitOr for Modifiers {
    type Output = Modifiers;
    fn bitor(self, rhs: Modifiers) -> Modifiers {
        self.union(rhs)
    }
}

/// A key event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Key {
    /// Which key.
    pub code: KeyCode,
    /// Modifiers held with it.
    pub modifiers: Modifiers,
    /// Press, repeat or release.
    pub kind: KeyKind,
}

impl Key {
    /// A press of `code` without modifiers.
    #[must_use]
    pub fn new(code: KeyCode) -> Key {
        Key {
            code,
            modifiers: Modifiers::NONE,
            kind: KeyKind::Press,
        }
    }

    /// A press of the character key `c`.
    #[must_use]
    pub fn char(c: char) -> Key {
        Key::new(KeyCode::Char(c))
    }

    /// Control + `c` (how Ctrl-C arrives in raw mode).
    #[must_use]
    pub fn ctrl(c: char) -> Key {
        Key::char(c).with_modifiers(Modifiers::CTRL)
    }

    /// The same key with `modifiers`.
    #[must_use]
    pub fn with_modifiers(mut self, modifiers: Modifiers) -> Key {
        self.modifiers = modifiers;
        self
    }

    /// The same key with `kind`.
    #[must_use]
    pub fn with_kind(mut self, kind: KeyKind) -> Key {
        self.kind = kind;
        self
    }

    /// `true` for Ctrl-C (and Ctrl-Shift-C): in raw mode the terminal sends
    /// no signal for it, so the application treats it as quit.
    #[must_use]
    pub fn is_ctrl_c(&self) -> bool {
        self.modifiers.contains(Modifiers::CTRL) && matches!(self.code, KeyCode::Char('c' | 'C'))
    }

    /// `true` when Control or Alt is held: such keys never drive.
    #[must_use]
    pub fn has_command_modifier(&self) -> bool {
        self.modifiers.contains(Modifiers::CTRL) || self.modifiers.contains(Modifiers::ALT)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ctrl_c_is_recognised() {
        assert!(Key::ctrl('c').is_ctrl_c());
        assert!(Key::ctrl('C').is_ctrl_c());
        assert!(Key::char('c')
            .with_modifiers(Modifiers::CTRL | Modifiers::SHIFT)
            .is_ctrl_c());
        assert!(!Key::char('c').is_ctrl_c());
        assert!(!Key::ctrl('d').is_ctrl_c());
    }

    #[test]
    fn modifier_sets() {
        let m = Modifiers::CTRL | Modifiers::ALT;
        assert!(m.contains(Modifiers::CTRL));
        assert!(m.contains(Modifiers::ALT));
        assert!(!m.contains(Modifiers::SHIFT));
        assert!(m.contains(Modifiers::NONE));
        assert!(Key::char('x')
            .with_modifiers(Modifiers::ALT)
            .has_command_modifier());
        assert!(!Key::char('X')
            .with_modifiers(Modifiers::SHIFT)
            .has_command_modifier());
    }
}

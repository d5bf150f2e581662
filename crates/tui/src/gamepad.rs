//! A real game controller through gilrs (cargo feature `gamepad`).
//!
//! This is a thin adapter: [`Gamepad::poll`] drains gilrs's events into the
//! four stick axes and hands them over as [`Event::Gamepad`], ready for
//! [`App::handle_event`](crate::App::handle_event). All the driving rules
//! (D20 dead zones, tank and arcade mapping) live in [`crate::teleop`].
//!
//! gilrs reports axes as -1.0..=1.0 with up and right positive; they become
//! int16 by [`axis_to_i16`]. Its own dead-zone filters are switched off so
//! the dead zones applied are exactly those of D20. The east face button
//! (B on an Xbox layout) is a stop button: it yields [`Event::Kill`]. When
//! the controller in use disconnects, the sticks read centred at once.
//!
//! ```no_run
//! # fn main() -> Result<(), roverhat_tui::gamepad::Error> {
//! let mut pad = roverhat_tui::gamepad::Gamepad::new()?;
//! for event in pad.poll() {
//!     // app.handle_event(now, event) ...
//! #   let _ = event;
//! }
//! # Ok(())
//! # }
//! ```
//!
//! On Linux gilrs reads evdev devices and needs libudev at build time
//! (Debian: `libudev-dev` and `pkg-config`).

use gilrs::{Axis, Button, EventType, GamepadId, Gilrs, GilrsBuilder};

use crate::event::Event;
use crate::event::Sticks;

/// Why the controller input could not start.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// gilrs has no backend for this platform.
    Unsupported,
    /// The platform backend failed to start (gilrs's message).
    Backend(String),
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Unsupported => {
                f.write_str("game controllers are not supported on this platform")
            }
            Error::Backend(msg) => write!(f, "game controller input failed to start: {msg}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<gilrs::Error> for Error {
    fn from(e: gilrs::Error) -> Self {
        match e {
            gilrs::Error::NotImplemented(_) => Error::Unsupported,
            other => Error::Backend(other.to_string()),
        }
    }
}

/// gilrs's axis value (-1.0..=1.0) as a raw int16 stick value: scaled by
/// 32767, rounded, clamped; NaN reads as 0.
///
/// ```
/// use roverhat_tui::gamepad::axis_to_i16;
/// assert_eq!(axis_to_i16(1.0), 32767);
/// assert_eq!(axis_to_i16(-1.0), -32767);
/// assert_eq!(axis_to_i16(0.5), 16384);
/// ```
#[must_use]
pub fn axis_to_i16(value: f32) -> i16 {
    let v = (value.clamp(-1.0, 1.0) * 32767.0).round();
    // Clamped to the i16 range above; `as` maps NaN to 0.
    #[allow(clippy::cast_possible_truncation)]
    let raw = v as i16;
    raw
}

/// Game controller input; see the [module docs](self).
pub struct Gamepad {
    gilrs: Gilrs,
    active: Option<GamepadId>,
    sticks: Sticks,
}

impl core::fmt::Debug for Gamepad {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Gamepad")
            .field("active", &self.active)
            .field("sticks", &self.sticks)
            .finish_non_exhaustive()
    }
}

impl Gamepad {
    /// Opens gilrs, without its default filters.
    ///
    /// # Errors
    /// [`Error::Unsupported`] when the platform has no gamepad support,
    /// [`Error::Backend`] when its backend fails to start.
    pub fn new() -> Result<Gamepad, Error> {
        let gilrs = GilrsBuilder::new().with_default_filters(false).build()?;
        Ok(Gamepad {
            gilrs,
            active: None,
            sticks: Sticks::CENTRED,
        })
    }

    /// The sticks as last read.
    #[must_use]
    pub fn sticks(&self) -> Sticks {
        self.sticks
    }

    /// `true` while a controller is in use.
    #[must_use]
    pub fn is_connected(&self) -> bool {
        self.active.is_some()
    }

    /// Drains pending controller events without blocking. Returns at most
    /// one [`Event::Gamepad`] (the sticks after all the changes, if any
    /// changed) and an [`Event::Kill`] before it if the stop button was
    /// pressed.
    pub fn poll(&mut self) -> Vec<Event> {
        let before = self.sticks;
        let mut kill = false;
        while let Some(ev) = self.gilrs.next_event() {
            // The first controller that speaks is the one that drives.
            let active = *self.active.get_or_insert(ev.id);
            if ev.id != active {
                continue;
            }
            match ev.event {
                EventType::AxisChanged(axis, value, _) => {
                    let v = axis_to_i16(value);
                    match axis {
                        Axis::LeftStickX => self.sticks.lx = v,
                        Axis::LeftStickY => self.sticks.ly = v,
                        Axis::RightStickX => self.sticks.rx = v,
                        Axis::RightStickY => self.sticks.ry = v,
                        _ => {}
                    }
                }
                EventType::ButtonPressed(Button::East, _) => kill = true,
                EventType::Disconnected => {
                    self.sticks = Sticks::CENTRED;
                    self.active = None;
                }
                _ => {}
            }
        }
        let mut out = Vec::new();
        if kill {
            out.push(Event::Kill);
        }
        if self.sticks != before {
            out.push(Event::Gamepad(self.sticks));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::stick_throttle;

    #[test]
    fn axis_conversion() {
        assert_eq!(axis_to_i16(0.0), 0);
        assert_eq!(axis_to_i16(1.0), 32767);
        assert_eq!(axis_to_i16(-1.0), -32767);
        assert_eq!(axis_to_i16(2.0), 32767);
        assert_eq!(axis_to_i16(-7.0), -32767);
        assert_eq!(axis_to_i16(f32::NAN), 0);
        assert_eq!(axis_to_i16(0.000_5), 16);
        // Full deflection maps to full throttle both ways (D20).
        assert_eq!(stick_throttle(axis_to_i16(1.0), 20).get(), 100);
        assert_eq!(stick_throttle(axis_to_i16(-1.0), 20).get(), -100);
        // Within the default dead zone of 20.
        assert_eq!(stick_throttle(axis_to_i16(0.000_5), 20).get(), 0);
    }

    #[test]
    fn errors_read_well() {
        assert!(Error::Unsupported.to_string().contains("not supported"));
        assert!(Error::Backend("no udev".into())
            .to_string()
            .contains("no udev"));
    }
}

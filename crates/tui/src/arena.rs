//! The twin made visible: the arena seen from above, the rover's pose and
//! the track it drove, so a run can be checked by eye (a `square` mission
//! should draw a square).
//!
//! Only a simulated board knows its pose: the caller hands it over with
//! [`App::set_twin_pose`] (the `rover` CLI does over `--sim`), and the
//! dashboard then shows an arena panel beside its charts. Without a pose
//! nothing changes.
//!
//! ```
//! use roverhat_tui::arena::{ArenaSize, TwinPose};
//! use roverhat_tui::App;
//!
//! let mut app = App::new();
//! let arena = ArenaSize { width_m: 3.0, height_m: 2.0 };
//! app.set_twin_pose(arena, TwinPose { x_m: 1.5, y_m: 1.0, heading_deg: 0.0 });
//! app.set_twin_pose(arena, TwinPose { x_m: 1.8, y_m: 1.0, heading_deg: 0.0 });
//! let view = app.arena().unwrap();
//! assert_eq!(view.track().len(), 2);
//! assert_eq!(view.pose().x_m, 1.8);
//! ```

use std::collections::VecDeque;

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as Segment, Points, Rectangle};
use ratatui::widgets::{Block, Widget};

use crate::app::App;

/// The most track points kept (the oldest go first).
pub const MAX_TRACK: usize = 4096;

/// A track point is added once the rover has moved this far, metres.
const TRACK_STEP_M: f64 = 0.01;

/// The arena's extent, metres (walls at 0 and at the width and height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArenaSize {
    /// Along x.
    pub width_m: f64,
    /// Along y.
    pub height_m: f64,
}

/// Where the rover is in the arena.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwinPose {
    /// Centre, metres from the left wall.
    pub x_m: f64,
    /// Centre, metres from the bottom wall.
    pub y_m: f64,
    /// Heading, degrees counter-clockwise from +x.
    pub heading_deg: f64,
}

/// The arena, the pose and the track, as the dashboard draws them.
#[derive(Debug, Clone, PartialEq)]
pub struct ArenaView {
    size: ArenaSize,
    pose: TwinPose,
    track: VecDeque<(f64, f64)>,
}

impl ArenaView {
    /// The arena's extent.
    #[must_use]
    pub fn size(&self) -> ArenaSize {
        self.size
    }

    /// The latest pose.
    #[must_use]
    pub fn pose(&self) -> TwinPose {
        self.pose
    }

    /// The positions driven through, oldest first, one a centimetre or
    /// more apart.
    #[must_use]
    pub fn track(&self) -> &VecDeque<(f64, f64)> {
        &self.track
    }

    fn push(&mut self, pose: TwinPose) {
        self.pose = pose;
        let moved = self
            .track
            .back()
            .is_none_or(|(x, y)| (pose.x_m - x).hypot(pose.y_m - y) >= TRACK_STEP_M);
        if moved {
            self.track.push_back((pose.x_m, pose.y_m));
            while self.track.len() > MAX_TRACK {
                self.track.pop_front();
            }
        }
    }
}

impl App {
    /// The twin's pose now, in an arena of `size`: the dashboard shows the
    /// arena panel from the first call on. A changed size starts a new
    /// track.
    pub fn set_twin_pose(&mut self, size: ArenaSize, pose: TwinPose) {
        let finite = [
            pose.x_m,
            pose.y_m,
            pose.heading_deg,
            size.width_m,
            size.height_m,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite || size.width_m <= 0.0 || size.height_m <= 0.0 {
            return;
        }
        match self.arena.as_mut() {
            Some(view) if view.size == size => view.push(pose),
            _ => {
                let mut view = ArenaView {
                    size,
                    pose,
                    track: VecDeque::new(),
                };
                view.push(pose);
                self.arena = Some(view);
            }
        }
    }

    /// The arena panel's content, once a pose was given.
    #[must_use]
    pub fn arena(&self) -> Option<&ArenaView> {
        self.arena.as_ref()
    }
}

/// The pose as text: `x 1.50 m  y 1.00 m  heading 90°`.
#[must_use]
pub fn pose_text(pose: &TwinPose) -> String {
    // Adding zero turns a -0 into 0 ("heading 0°", never "-0°").
    format!(
        "x {:.2} m  y {:.2} m  heading {:.0}°",
        pose.x_m + 0.0,
        pose.y_m + 0.0,
        pose.heading_deg.round() + 0.0
    )
}

/// Draws the arena panel into `area`: a border titled with the pose, the
/// walls, the track and the rover with a stroke along its heading, scaled
/// so a metre is as long across as up (terminal cells are about twice as
/// tall as wide).
pub(crate) fn render_arena(view: &ArenaView, area: Rect, buf: &mut Buffer) {
    let title = Line::from(vec![
        Span::raw(" twin ").bold(),
        Span::raw(pose_text(&view.pose)),
        Span::raw(" "),
    ]);
    let block = Block::bordered().title(title);
    let inner = block.inner(area);
    block.render(area, buf);
    if inner.width < 4 || inner.height < 2 {
        return;
    }
    let ArenaSize { width_m, height_m } = view.size;
    let plot = keep_aspect(inner, width_m / height_m);
    let track: Vec<(f64, f64)> = view.track.iter().copied().collect();
    let p = view.pose;
    let reach = 0.08 * width_m.max(height_m);
    let (dx, dy) = {
        let h = p.heading_deg.to_radians();
        (reach * h.cos(), reach * h.sin())
    };
    Canvas::default()
        .marker(Marker::Braille)
        .x_bounds([0.0, width_m])
        .y_bounds([0.0, height_m])
        .paint(|ctx| {
            ctx.draw(&Rectangle {
                x: 0.0,
                y: 0.0,
                width: width_m,
                height: height_m,
                color: Color::DarkGray,
            });
            ctx.draw(&Points {
                coords: &track,
                color: Color::Cyan,
            });
            ctx.layer();
            ctx.draw(&Segment {
                x1: p.x_m,
                y1: p.y_m,
                x2: p.x_m + dx,
                y2: p.y_m + dy,
                color: Color::Yellow,
            });
            ctx.print(p.x_m, p.y_m, Span::raw("●").yellow().bold());
        })
        .render(plot, buf);
}

/// The largest part of `area`, centred, whose width over twice its height
/// is `ratio`.
fn keep_aspect(area: Rect, ratio: f64) -> Rect {
    if !ratio.is_finite() || ratio <= 0.0 {
        return area;
    }
    let (w, h) = (f64::from(area.width), f64::from(area.height));
    let (fw, fh) = if w / (2.0 * h) > ratio {
        (2.0 * h * ratio, h)
    } else {
        (w, w / (2.0 * ratio))
    };
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let (fw, fh) = (
        (fw.round() as u16).clamp(1, area.width),
        (fh.round() as u16).clamp(1, area.height),
    );
    Rect::new(
        area.x + (area.width - fw) / 2,
        area.y + (area.height - fh) / 2,
        fw,
        fh,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const ARENA: ArenaSize = ArenaSize {
        width_m: 3.0,
        height_m: 2.0,
    };

    fn pose(x: f64, y: f64, h: f64) -> TwinPose {
        TwinPose {
            x_m: x,
            y_m: y,
            heading_deg: h,
        }
    }

    #[test]
    fn the_track_keeps_centimetre_steps_and_is_bounded() {
        let mut app = App::new();
        app.set_twin_pose(ARENA, pose(1.0, 1.0, 0.0));
        app.set_twin_pose(ARENA, pose(1.005, 1.0, 0.0));
        assert_eq!(app.arena().map(|a| a.track().len()), Some(1));
        assert_eq!(app.arena().map(|a| a.pose().x_m), Some(1.005));
        for i in 0..(MAX_TRACK + 10) {
            #[allow(clippy::cast_precision_loss)]
            let x = 0.02 * (i % 100) as f64;
            app.set_twin_pose(ARENA, pose(x, 1.0 + 0.02 * ((i / 100) % 2) as f64, 0.0));
        }
        assert_eq!(app.arena().map(|a| a.track().len()), Some(MAX_TRACK));
        // Garbage is ignored; a new arena starts a new track.
        app.set_twin_pose(ARENA, pose(f64::NAN, 1.0, 0.0));
        assert_ne!(app.arena().map(|a| a.pose().x_m.is_nan()), Some(true));
        app.set_twin_pose(
            ArenaSize {
                width_m: 5.0,
                height_m: 5.0,
            },
            pose(2.0, 2.0, 0.0),
        );
        assert_eq!(app.arena().map(|a| a.track().len()), Some(1));
    }

    #[test]
    fn pose_text_has_no_negative_zero() {
        assert_eq!(
            pose_text(&pose(1.5, 1.0, -0.2)),
            "x 1.50 m  y 1.00 m  heading 0°"
        );
        assert_eq!(
            pose_text(&pose(0.0, 2.0, -90.0)),
            "x 0.00 m  y 2.00 m  heading -90°"
        );
    }

    #[test]
    fn aspect_is_kept() {
        let r = keep_aspect(Rect::new(0, 0, 60, 10), 1.5);
        assert_eq!((r.width, r.height), (30, 10));
        assert_eq!(r.x, 15);
        let r = keep_aspect(Rect::new(0, 0, 12, 20), 1.5);
        assert_eq!((r.width, r.height), (12, 4));
    }

    #[test]
    fn a_square_drawn_is_seen_at_its_corners() {
        // The track of a 1 m square from (1, 0.5): every corner region of
        // the canvas has dots, the middle of the square none.
        let mut view = ArenaView {
            size: ARENA,
            pose: pose(1.0, 0.5, 0.0),
            track: VecDeque::new(),
        };
        for k in 0..400 {
            let s = f64::from(k) / 100.0;
            let (x, y) = match k / 100 {
                0 => (1.0 + s, 0.5),
                1 => (2.0, 0.5 + (s - 1.0)),
                2 => (2.0 - (s - 2.0), 1.5),
                _ => (1.0, 1.5 - (s - 3.0)),
            };
            view.push(pose(x, y, 90.0 * f64::from(k / 100)));
        }
        let area = Rect::new(0, 0, 62, 22);
        let mut buf = Buffer::empty(area);
        render_arena(&view, area, &mut buf);
        let text: Vec<String> = (0..area.height)
            .map(|y| {
                (0..area.width)
                    .map(|x| buf[(x, y)].symbol().to_owned())
                    .collect()
            })
            .collect();
        assert!(
            text[0].contains("twin x 1.00 m  y 0.51 m  heading 270°"),
            "{}",
            text[0]
        );
        // Inner canvas 60 x 20: 3 m over 60 columns, 2 m over 20 rows.
        // Whether any cell next to the point (in metres) has dots.
        let dots_near = |x_m: f64, y_m: f64| {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let (c, r) = (
                (x_m / 3.0 * 60.0) as usize + 1,
                ((2.0 - y_m) / 2.0 * 20.0) as usize + 1,
            );
            (r - 1..=r + 1).any(|r| {
                text[r]
                    .chars()
                    .skip(c - 1)
                    .take(3)
                    .any(|ch| ('\u{2801}'..='\u{28FF}').contains(&ch))
            })
        };
        for (x, y) in [(1.5, 0.5), (2.0, 1.0), (1.5, 1.5), (1.0, 1.0)] {
            assert!(dots_near(x, y), "no track at {x},{y}:\n{}", text.join("\n"));
        }
        assert!(!dots_near(1.5, 1.0), "{}", text.join("\n"));
    }
}

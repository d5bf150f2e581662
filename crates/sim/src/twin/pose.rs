//! Pose events in the trace: where the rover is, so a run can be checked
//! against the path it should have driven (a square, a line).
//!
//! With [`Twin::trace_pose_every`] on, the plant is sampled at every
//! multiple of the period in virtual time, and a `pose` event is written
//! when the pose differs from the last one written (to the millimetre or
//! the tenth of a degree): at most one event a period while the rover
//! moves, none while it stands still. The first sample is always written.
//! Splitting the plant's integration at the sample times changes nothing:
//! it integrates in whole fixed steps and carries the remainder.
//!
//! ```text
//! {"t_ms":1200.0,"event":"pose","x_m":1.734,"y_m":1.0,"heading_deg":0.0}
//! ```

use super::*;

/// The period `rover sim --trace` samples the pose at, µs (10 Hz).
pub const POSE_PERIOD_US: u64 = 100_000;

/// The state of pose sampling.
#[derive(Debug, Clone, Copy)]
pub(super) struct PoseTrace {
    period_us: u64,
    next_us: u64,
    last: Option<(i64, i64, i64)>,
}

/// A pose rounded as traced: millimetres and tenths of a degree.
#[allow(clippy::cast_possible_truncation)]
fn rounded(p: &Pose) -> (i64, i64, i64) {
    (
        (p.x_m * 1000.0).round() as i64,
        (p.y_m * 1000.0).round() as i64,
        (p.heading_deg() * 10.0).round() as i64,
    )
}

impl Twin {
    /// Writes the rover's pose to the trace every `period_us` of virtual
    /// time while it changes (see the [module docs](self)); a period of 0
    /// turns it off. Samples from now on; the pose now is written at once.
    pub fn trace_pose_every(&mut self, period_us: u64) {
        if period_us == 0 {
            self.pose_trace = None;
            return;
        }
        self.pose_trace = Some(PoseTrace {
            period_us,
            next_us: self.now,
            last: None,
        });
        self.sample_pose_due(self.now);
    }

    /// Runs the plant up to `t_us`, stopping at every pose sample due on
    /// the way.
    pub(super) fn move_sampling_pose(&mut self, t_us: u64) {
        while let Some(next) = self.pose_trace.map(|p| p.next_us).filter(|&n| n <= t_us) {
            self.dev.board_mut().plant.advance_to(next, self.throttles);
            self.now = self.now.max(next);
            self.sample_pose_due(next);
        }
        self.dev.board_mut().plant.advance_to(t_us, self.throttles);
        self.now = self.now.max(t_us);
    }

    fn sample_pose_due(&mut self, at: u64) {
        let Some(mut p) = self.pose_trace else { return };
        let pose = self.dev.board().plant.pose();
        let r = rounded(&pose);
        if p.last != Some(r) {
            p.last = Some(r);
            #[allow(clippy::cast_precision_loss)]
            let event = TraceEvent::Pose {
                x_m: r.0 as f64 / 1000.0,
                y_m: r.1 as f64 / 1000.0,
                heading_deg: r.2 as f64 / 10.0,
            };
            self.trace_event(at, &event);
        }
        p.next_us = at.saturating_add(p.period_us);
        self.pose_trace = Some(p);
    }
}

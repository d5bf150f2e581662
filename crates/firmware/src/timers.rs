//! Every deadline of the core in one table, so the next wakeup is a min.

use crate::time::Instant;

/// One entry of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Timer {
    /// Finite timeout of motor 1..=4 (D8); the payload is the motor index.
    Motor(u8),
    /// Partial UART frame discarded (D4).
    InterByte,
    /// Power-on reset at the end of the reset window (D10).
    Reset,
    /// Next telemetry notification (D15).
    Telemetry,
    /// Restart of scanning or advertising after the radio stopped.
    RadioRetry,
}

const COUNT: usize = 8;

impl Timer {
    const ALL: [Timer; COUNT] = [
        Timer::Motor(0),
        Timer::Motor(1),
        Timer::Motor(2),
        Timer::Motor(3),
        Timer::InterByte,
        Timer::Reset,
        Timer::Telemetry,
        Timer::RadioRetry,
    ];

    fn slot(self) -> usize {
        match self {
            Timer::Motor(i) => usize::from(i.min(3)),
            Timer::InterByte => 4,
            Timer::Reset => 5,
            Timer::Telemetry => 6,
            Timer::RadioRetry => 7,
        }
    }
}

/// Deadlines by [`Timer`]; `None` is disarmed.
#[derive(Debug, Clone, Default)]
pub(crate) struct Timers {
    at: [Option<Instant>; COUNT],
}

impl Timers {
    pub(crate) fn set(&mut self, t: Timer, at: Option<Instant>) {
        if let Some(slot) = self.at.get_mut(t.slot()) {
            *slot = at;
        }
    }

    pub(crate) fn arm(&mut self, t: Timer, at: Instant) {
        self.set(t, Some(at));
    }

    pub(crate) fn clear(&mut self, t: Timer) {
        self.set(t, None);
    }

    pub(crate) fn clear_all(&mut self) {
        self.at = [None; COUNT];
    }

    pub(crate) fn get(&self, t: Timer) -> Option<Instant> {
        self.at.get(t.slot()).copied().flatten()
    }

    /// The earliest deadline.
    pub(crate) fn next(&self) -> Option<Instant> {
        self.at.iter().flatten().min().copied()
    }

    /// The timer with the earliest deadline at or before `now` (ties go to
    /// the lower slot), with its deadline.
    pub(crate) fn next_due(&self, now: Instant) -> Option<(Timer, Instant)> {
        let mut best: Option<(Timer, Instant)> = None;
        for (t, at) in Timer::ALL.iter().zip(self.at.iter()) {
            if let Some(at) = *at {
                if at <= now && best.is_none_or(|(_, b)| at < b) {
                    best = Some((*t, at));
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_is_the_min() {
        let mut t = Timers::default();
        assert_eq!(t.next(), None);
        t.arm(Timer::Telemetry, Instant::from_millis(30));
        t.arm(Timer::Motor(2), Instant::from_millis(10));
        t.arm(Timer::Reset, Instant::from_millis(20));
        assert_eq!(t.next(), Some(Instant::from_millis(10)));
        assert_eq!(t.next_due(Instant::from_millis(9)), None);
        assert_eq!(
            t.next_due(Instant::from_millis(25)),
            Some((Timer::Motor(2), Instant::from_millis(10)))
        );
        t.clear(Timer::Motor(2));
        assert_eq!(
            t.next_due(Instant::from_millis(25)),
            Some((Timer::Reset, Instant::from_millis(20)))
        );
        assert_eq!(t.get(Timer::Telemetry), Some(Instant::from_millis(30)));
        t.clear_all();
        assert_eq!(t.next(), None);
    }

    #[test]
    fn ties_go_to_lower_slot() {
        let mut t = Timers::default();
        t.arm(Timer::Motor(3), Instant::from_millis(5));
        t.arm(Timer::Motor(1), Instant::from_millis(5));
        assert_eq!(
            t.next_due(Instant::from_millis(5)).map(|x| x.0),
            Some(Timer::Motor(1))
        );
    }
}

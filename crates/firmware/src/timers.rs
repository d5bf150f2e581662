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
    /// Bit `i`: slot `i` is armed. The scans look at armed slots only
    /// (none, most of the time).
    armed: u8,
}

impl Timers {
    pub(crate) fn set(&mut self, t: Timer, at: Option<Instant>) {
        let i = t.slot();
        if let Some(slot) = self.at.get_mut(i) {
            *slot = at;
            let bit = 1u8 << i;
            if at.is_some() {
                self.armed |= bit;
            } else {
                self.armed &= !bit;
            }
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
        self.armed = 0;
    }

    /// The armed slots with their deadlines, lowest slot first.
    fn armed(&self) -> impl Iterator<Item = (usize, Instant)> + '_ {
        let mut bits = self.armed;
        core::iter::from_fn(move || {
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                if let Some(Some(at)) = self.at.get(i) {
                    return Some((i, *at));
                }
            }
            None
        })
    }

    pub(crate) fn get(&self, t: Timer) -> Option<Instant> {
        self.at.get(t.slot()).copied().flatten()
    }

    /// The earliest deadline.
    pub(crate) fn next(&self) -> Option<Instant> {
        self.armed().map(|(_, at)| at).min()
    }

    /// The timer with the earliest deadline at or before `now` (ties go to
    /// the lower slot), with its deadline.
    pub(crate) fn next_due(&self, now: Instant) -> Option<(Timer, Instant)> {
        let mut best: Option<(Timer, Instant)> = None;
        for (i, at) in self.armed() {
            if at <= now && best.is_none_or(|(_, b)| at < b) {
                if let Some(t) = Timer::ALL.get(i) {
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
    fn scans_see_every_armed_slot_and_only_those() {
        let mut t = Timers::default();
        let naive = |t: &Timers| t.at.iter().flatten().min().copied();
        for k in 0u64..200 {
            let timer = Timer::ALL[(k * 5 % 8) as usize];
            if k % 3 == 0 {
                t.clear(timer);
            } else {
                t.arm(timer, Instant::from_millis(1000 - k * 7 % 300));
            }
            if k % 50 == 49 {
                t.clear_all();
            }
            assert_eq!(t.next(), naive(&t));
            let now = Instant::from_millis(800 + k % 100);
            let due = Timer::ALL
                .iter()
                .zip(t.at.iter())
                .filter_map(|(tm, at)| at.filter(|a| *a <= now).map(|a| (*tm, a)))
                .fold(None, |best: Option<(Timer, Instant)>, (tm, a)| match best {
                    Some((_, b)) if b <= a => best,
                    _ => Some((tm, a)),
                });
            assert_eq!(t.next_due(now), due);
        }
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

//! What a teleop session is set up with: the drive mode, the speed steps
//! and the dead-man timings ([`TeleopConfig`]), checked when built.

use std::time::Duration;

use roverhat_protocol::command::{DeadZones, Millis};

use super::{DEFAULT_FIRST_HOLD, DEFAULT_MOTOR_TIMEOUT, DEFAULT_REPEAT_HOLD, DEFAULT_TICK};

/// How key presses and sticks map to the two sides of the rover.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum DriveMode {
    /// Each side has its own control.
    #[default]
    Tank,
    /// One control for forward/back, one for turning.
    Arcade,
}

impl DriveMode {
    /// The other mode.
    #[must_use]
    pub fn toggled(self) -> DriveMode {
        match self {
            DriveMode::Tank => DriveMode::Arcade,
            DriveMode::Arcade => DriveMode::Tank,
        }
    }

    /// The mode's name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            DriveMode::Tank => "tank",
            DriveMode::Arcade => "arcade",
        }
    }
}

/// The keyboard speed: a level 1..=10, 10 % of full throttle a level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Speed(u8);

impl Speed {
    /// The slowest, 10 %.
    pub const MIN: Speed = Speed(1);
    /// Full throttle.
    pub const MAX: Speed = Speed(10);

    /// The speed of `level` (1..=10), `None` outside that.
    #[must_use]
    pub fn new(level: u8) -> Option<Speed> {
        (1..=10).contains(&level).then_some(Speed(level))
    }

    /// The level, 1..=10.
    #[must_use]
    pub fn level(self) -> u8 {
        self.0
    }

    /// The throttle percentage, 10..=100.
    #[must_use]
    pub fn percent(self) -> i32 {
        i32::from(self.0) * 10
    }

    /// One step faster (stays at full).
    #[must_use]
    pub fn up(self) -> Speed {
        Speed(self.0.saturating_add(1).min(10))
    }

    /// One step slower (stays at 10 %).
    #[must_use]
    pub fn down(self) -> Speed {
        Speed(self.0.saturating_sub(1).max(1))
    }
}

impl Default for Speed {
    /// Half throttle.
    fn default() -> Self {
        Speed(5)
    }
}

/// What is wrong with a [`TeleopConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ConfigError {
    /// The refresh interval is zero.
    ZeroTick,
    /// The motor timeout does not outlast the refresh interval, so motors
    /// would stop between refreshes.
    TimeoutNotAfterTick {
        /// The motor timeout.
        motor_timeout: Duration,
        /// The refresh interval.
        tick: Duration,
    },
    /// The motor timeout does not fit the command (1..=2^31-1 ms, D8).
    TimeoutOutOfRange(Duration),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::ZeroTick => f.write_str("the drive refresh interval must not be zero"),
            ConfigError::TimeoutNotAfterTick {
                motor_timeout,
                tick,
            } => write!(
                f,
                "motor timeout {} ms must be longer than the refresh interval {} ms",
                motor_timeout.as_millis(),
                tick.as_millis()
            ),
            ConfigError::TimeoutOutOfRange(t) => write!(
                f,
                "motor timeout {} ms is outside 1..=2147483647 ms",
                t.as_millis()
            ),
        }
    }
}

impl std::error::Error for ConfigError {}

/// Settings of a [`Teleop`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TeleopConfig {
    /// Interval between drive refreshes (default 100 ms).
    pub tick: Duration,
    /// Per-motor timeout in each drive command (default 250 ms); must be
    /// longer than `tick`.
    pub motor_timeout: Duration,
    /// How long a drive key holds after its first press (default 600 ms).
    pub first_hold: Duration,
    /// How long a drive key holds after an auto-repeat (default 150 ms).
    pub repeat_hold: Duration,
    /// The mode to start in.
    pub mode: DriveMode,
    /// The keyboard speed to start with.
    pub speed: Speed,
    /// Stick dead zones applied to the game controller (D20; default 20).
    pub dead_zones: DeadZones,
}

impl Default for TeleopConfig {
    fn default() -> Self {
        TeleopConfig {
            tick: DEFAULT_TICK,
            motor_timeout: DEFAULT_MOTOR_TIMEOUT,
            first_hold: DEFAULT_FIRST_HOLD,
            repeat_hold: DEFAULT_REPEAT_HOLD,
            mode: DriveMode::default(),
            speed: Speed::default(),
            dead_zones: DeadZones::DEFAULT,
        }
    }
}

impl TeleopConfig {
    /// Sets the refresh interval.
    #[must_use]
    pub fn tick(mut self, tick: Duration) -> Self {
        self.tick = tick;
        self
    }

    /// Sets the per-motor timeout.
    #[must_use]
    pub fn motor_timeout(mut self, timeout: Duration) -> Self {
        self.motor_timeout = timeout;
        self
    }

    /// Sets the key holds after a first press and after a repeat.
    #[must_use]
    pub fn holds(mut self, first: Duration, repeat: Duration) -> Self {
        self.first_hold = first;
        self.repeat_hold = repeat;
        self
    }

    /// Sets the starting mode.
    #[must_use]
    pub fn mode(mut self, mode: DriveMode) -> Self {
        self.mode = mode;
        self
    }

    /// Sets the starting speed.
    #[must_use]
    pub fn speed(mut self, speed: Speed) -> Self {
        self.speed = speed;
        self
    }

    /// Sets the stick dead zones.
    #[must_use]
    pub fn dead_zones(mut self, dead_zones: DeadZones) -> Self {
        self.dead_zones = dead_zones;
        self
    }

    pub(super) fn timeout(&self) -> Result<Millis, ConfigError> {
        if self.tick.is_zero() {
            return Err(ConfigError::ZeroTick);
        }
        if self.motor_timeout <= self.tick {
            return Err(ConfigError::TimeoutNotAfterTick {
                motor_timeout: self.motor_timeout,
                tick: self.tick,
            });
        }
        u64::try_from(self.motor_timeout.as_millis())
            .ok()
            .and_then(|ms| Millis::new(ms).ok())
            .ok_or(ConfigError::TimeoutOutOfRange(self.motor_timeout))
    }
}

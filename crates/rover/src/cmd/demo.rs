//! `rover demo`: the digital twin drives a short mission, unattended.
//!
//! The twin runs in-process ([`roverhat::sim::SimHandle`]), faster than real
//! time (`--speed`, 4 by default), and the mission talks to it only
//! through the SDK, as a program would talk to a board:
//!
//! 1. telemetry on; MODI (the TOF module) on, which resets the board (the
//!    client waits out the 500 ms window and turns telemetry back on,
//!    D10, D12);
//! 2. a moment standing still to measure the gyro's bias;
//! 3. out to the wall ahead, slowing down near it, stopping at about
//!    300 mm on the TOF sensor;
//! 4. a turn of about 180 degrees on the spot, measured by integrating the
//!    gyro;
//! 5. back for as long as the way out took.
//!
//! Every drive command is Set All Motor Throttles (Finite) with a 300 ms
//! timeout, refreshed each 50 ms step and carrying the sensor block back,
//! so if `rover` died mid-mission the twin would stop by itself (D8, D21).
//! Progress lines go to stdout (stderr with `--json`); the summary gives
//! distance driven and final pose (from the twin's own state, which a real
//! board could not tell), the smallest TOF distance, the peak motor
//! currents, and the commands sent and errors met. Ctrl-C stops the
//! motors and prints the summary so far.

use std::thread;
use std::time::{Duration, Instant};

use clap::Args;
use roverhat::sim::{SimHandle, TwinConfig, TwinView};
use roverhat::{Error, Peripheral, Reading, Rover, Switch, Throttle, TimedThrottle, Timeout};
use roverhat_protocol::units;
use serde::Serialize;
use serde_json::Value;

use crate::output::decimal_value;
use crate::sim::client_config;
use crate::{interrupt, Console, Exit, Failure};

/// Arguments of `rover demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Virtual seconds per real second
    #[arg(long, value_name = "N", default_value_t = 4.0, value_parser = parse_speed)]
    pub speed: f64,

    /// Seed of the twin's noise
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,

    /// Record the mission to this MCAP file (see `rover record`)
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<std::path::PathBuf>,
}

/// Parses `--speed`: a factor in 0.1..=50.
///
/// # Errors
/// A message naming the range.
pub fn parse_speed(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(x) if (0.1..=50.0).contains(&x) => Ok(x),
        _ => Err(format!("'{text}' is not a speed factor in 0.1 to 50")),
    }
}

/// Control step in virtual time.
const STEP: Duration = Duration::from_millis(50);
/// Board-side timeout of every drive command (D8).
const DRIVE_TIMEOUT_MS: u64 = 300;
/// Where to stop in front of the wall.
const STOP_MM: u16 = 300;
/// Where to slow down.
const SLOW_MM: u16 = 650;
/// The TOF sensor reports at least this when nothing is in range.
const NOTHING_MM: u16 = 4000;
/// Seconds of the current yaw rate the rover turns on after its motors stop.
const COAST_S: f64 = 0.03;
/// Longest a leg may take, virtual.
const LEG_LIMIT: Duration = Duration::from_secs(20);

/// `rover demo --json`: the mission's summary.
#[derive(Serialize)]
struct SummaryJson {
    completed: bool,
    distance_m: Value,
    final_pose: Option<PoseJson>,
    min_tof_mm: Option<u16>,
    peak_currents_a: [Value; 4],
    turned_deg: Value,
    virtual_s: Value,
    wall_s: Value,
    commands_sent: u64,
    errors: u64,
    timeouts: u64,
    link: String,
}

/// Where the twin's rover ended.
#[derive(Serialize)]
struct PoseJson {
    x_m: Value,
    y_m: Value,
    heading_deg: Value,
}

/// What the mission measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// Metres the twin's rover travelled.
    pub distance_m: f64,
    /// Final pose: x, y in metres, heading in degrees.
    pub final_pose: Option<(f64, f64, f64)>,
    /// Smallest TOF distance read, mm.
    pub min_tof_mm: Option<u16>,
    /// Largest |current| per motor, A.
    pub peak_currents_a: [f32; 4],
    /// Degrees turned, by the gyro.
    pub turned_deg: f64,
    /// Virtual seconds the mission took.
    pub virtual_s: f64,
    /// Commands sent (retries included).
    pub commands: u64,
    /// Commands that failed.
    pub errors: u64,
    /// Attempts that timed out.
    pub timeouts: u64,
    /// Whether every phase finished.
    pub completed: bool,
}

struct Mission<'c, 'o> {
    rover: Rover,
    twin: SimHandle,
    speed: f64,
    con: &'c mut Console<'o>,
    quiet: bool,
    summary: Summary,
    last_pose: Option<TwinView>,
    start_us: u64,
    gyro_bias_dps: f64,
    last_print_us: u64,
}

/// Why a phase stopped early.
enum Stop {
    Interrupted,
    Failed(Error),
    Limit(&'static str),
}

impl From<Error> for Stop {
    fn from(e: Error) -> Self {
        Stop::Failed(e)
    }
}

fn t(percent: i64) -> Throttle {
    Throttle::new(percent.clamp(-100, 100)).unwrap_or(Throttle::ZERO)
}

impl Mission<'_, '_> {
    fn elapsed_s(&self, view: &TwinView) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let s = view.t_us.saturating_sub(self.start_us) as f64 / 1e6;
        s
    }

    fn say(&mut self, text: &str) {
        let view = self.twin.view();
        let line = format!("[{:6.2} s] {text}\n", self.elapsed_s(&view));
        if self.quiet {
            self.con.note(&line);
        } else {
            self.con.print(&line);
        }
    }

    /// Waits one control step of virtual time.
    fn pause(&self) {
        thread::sleep(STEP.div_f64(self.speed));
    }

    /// Tracks the pose and the sensor extremes.
    fn observe(&mut self, reading: Option<&Reading>) {
        let view = self.twin.view();
        if let Some(last) = &self.last_pose {
            let dx = view.pose.x_m - last.pose.x_m;
            let dy = view.pose.y_m - last.pose.y_m;
            self.summary.distance_m += dx.hypot(dy);
        }
        self.last_pose = Some(view);
        if let Some(r) = reading {
            let tof = r.tof_mm();
            if tof > 0 && tof < NOTHING_MM {
                self.summary.min_tof_mm = Some(self.summary.min_tof_mm.map_or(tof, |m| m.min(tof)));
            }
            for (peak, c) in self.summary.peak_currents_a.iter_mut().zip(r.currents_a()) {
                *peak = peak.max(c.abs());
            }
        }
    }

    /// One drive step: throttles for the left (1, 3) and right (2, 4)
    /// sides with the board-side timeout; returns the answer's reading.
    fn drive(&mut self, left: i64, right: i64) -> Result<Reading, Stop> {
        if interrupt::requested() {
            return Err(Stop::Interrupted);
        }
        let timeout = Timeout::millis(DRIVE_TIMEOUT_MS).map_err(Error::from)?;
        let l = TimedThrottle::new(t(left), timeout);
        let r = TimedThrottle::new(t(right), timeout);
        let reply = match self.rover.set_all_finite([l, r, l, r]) {
            Ok(reply) => reply,
            Err(e) => {
                self.summary.errors += 1;
                return Err(Stop::Failed(e));
            }
        };
        let reading = reply.reading.ok_or(Error::NoTelemetry {
            waited: reply.latency,
        })?;
        self.observe(Some(&reading));
        Ok(reading)
    }

    fn stop_motors(&mut self) {
        if self.rover.kill().is_err() {
            self.summary.errors += 1;
        }
        self.observe(None);
    }

    fn progress(&mut self, phase: &str, r: &Reading) {
        let view = self.twin.view();
        if view.t_us.saturating_sub(self.last_print_us) < 500_000 {
            return;
        }
        self.last_print_us = view.t_us;
        let c = r.currents_a();
        let tof = match r.tof_mm() {
            0 => String::from("   -"),
            mm if mm >= NOTHING_MM => String::from(" far"),
            mm => format!("{mm:4}"),
        };
        self.say(&format!(
            "{phase:<5} TOF {tof} mm  currents {:5.2} {:5.2} {:5.2} {:5.2} A  pose {:.2},{:.2} m {:5.1} deg",
            c[0],
            c[1],
            c[2],
            c[3],
            view.pose.x_m,
            view.pose.y_m,
            view.pose.heading_rad.to_degrees()
        ));
    }

    fn setup(&mut self) -> Result<(), Stop> {
        self.say("telemetry on");
        self.rover.set_telemetry(Switch::On)?;
        self.say("MODI on: the board stores it and resets (500 ms, D10)");
        self.rover.set_peripheral(Peripheral::Modi, Switch::On)?;
        // The client waits out the reset on the next command and turns
        // telemetry back on; then the TOF reads.
        let give_up = Instant::now() + Duration::from_secs(3).div_f64(self.speed.min(1.0));
        loop {
            if interrupt::requested() {
                return Err(Stop::Interrupted);
            }
            let r = self.rover.read_sensors()?;
            self.observe(Some(&r));
            if r.tof_mm() > 0 {
                self.say(&format!(
                    "back after the reset; TOF reads {} mm",
                    r.tof_mm()
                ));
                break;
            }
            if Instant::now() > give_up {
                return Err(Stop::Limit("the TOF never read after MODI was enabled"));
            }
            self.pause();
        }
        // Standing still: the gyro's Z bias.
        let mut sum = 0.0;
        let n = 10;
        for _ in 0..n {
            let r = self.rover.read_sensors()?;
            sum += f64::from(units::gyro_mdps(r.raw.gyro[2])) / 1000.0;
            self.pause();
        }
        self.gyro_bias_dps = sum / f64::from(n);
        self.say(&format!(
            "gyro Z bias {:.3} deg/s (measured standing still)",
            self.gyro_bias_dps
        ));
        Ok(())
    }

    /// Drives straight until the TOF reads `stop_mm` or `limit` passes;
    /// returns the TOF readings at the start and at the end (0 when
    /// nothing was read).
    fn leg(
        &mut self,
        phase: &'static str,
        stop_mm: u16,
        limit: Duration,
    ) -> Result<(u16, u16), Stop> {
        let start = self.twin.view().t_us;
        let limit_us = u64::try_from(limit.as_micros()).unwrap_or(u64::MAX);
        let slow_mm = stop_mm.saturating_add(SLOW_MM - STOP_MM);
        let mut throttle = 60;
        let mut first = None;
        loop {
            let r = self.drive(throttle, throttle)?;
            self.progress(phase, &r);
            let tof = r.tof_mm();
            let seen = (tof > 0 && tof < NOTHING_MM).then_some(tof);
            first = first.or(Some(seen.unwrap_or(0)));
            if seen.is_some_and(|mm| mm <= stop_mm) {
                self.stop_motors();
                self.say(&format!("{phase}: TOF {tof} mm, stopped"));
                return Ok((first.unwrap_or(0), tof));
            }
            if self.twin.view().t_us.saturating_sub(start) >= limit_us {
                self.stop_motors();
                self.say(&format!("{phase}: time is up, stopped"));
                return Ok((first.unwrap_or(0), seen.unwrap_or(0)));
            }
            throttle = if seen.is_some_and(|mm| mm < slow_mm) {
                30
            } else {
                60
            };
            self.pause();
        }
    }

    /// Turns left on the spot until the gyro says `target` degrees.
    fn turn(&mut self, target: f64) -> Result<(), Stop> {
        let start = self.twin.view().t_us;
        let mut turned = 0.0f64;
        let mut last_at: Option<Instant> = None;
        loop {
            let power = if turned.abs() > target - 50.0 { 25 } else { 45 };
            let r = self.drive(-power, power)?;
            let rate = f64::from(units::gyro_mdps(r.raw.gyro[2])) / 1000.0 - self.gyro_bias_dps;
            if let Some(prev) = last_at {
                let dt = r.at.saturating_duration_since(prev).as_secs_f64() * self.speed;
                turned += rate * dt;
            }
            last_at = Some(r.at);
            self.summary.turned_deg = turned.abs();
            self.progress("turn", &r);
            // Stop early by what the rover turns while it coasts to rest.
            if turned.abs() + rate.abs() * COAST_S >= target {
                break;
            }
            if self.twin.view().t_us.saturating_sub(start) > 10_000_000 {
                self.stop_motors();
                return Err(Stop::Limit("the turn did not finish in 10 s"));
            }
            self.pause();
        }
        self.stop_motors();
        // Settle, still integrating the coast.
        for _ in 0..6 {
            self.pause();
            let r = self.rover.read_sensors()?;
            if let Some(prev) = last_at {
                let dt = r.at.saturating_duration_since(prev).as_secs_f64() * self.speed;
                let rate = f64::from(units::gyro_mdps(r.raw.gyro[2])) / 1000.0 - self.gyro_bias_dps;
                turned += rate * dt;
            }
            last_at = Some(r.at);
            self.observe(Some(&r));
        }
        self.summary.turned_deg = turned.abs();
        self.say(&format!("turned {:.0} deg (gyro)", turned.abs()));
        Ok(())
    }

    fn fly(&mut self) -> Result<(), Stop> {
        self.setup()?;
        self.say("driving out to the wall");
        let out_start = self.twin.view().t_us;
        let (from, to) = self.leg("out", STOP_MM, LEG_LIMIT)?;
        let out_time = Duration::from_micros(self.twin.view().t_us.saturating_sub(out_start));
        self.say("turning about 180 deg on the spot");
        self.turn(180.0)?;
        // Back as far as the way out, by the TOF on the opposite wall when
        // it is in range, else by time.
        let r = self.rover.read_sensors()?;
        let ahead = r.tof_mm();
        let driven = from.saturating_sub(to);
        if from > 0 && driven > 0 && ahead > driven && ahead < NOTHING_MM {
            let stop = ahead - driven;
            self.say(&format!(
                "driving back {driven} mm: the far wall reads {ahead} mm, stopping at {stop} mm"
            ));
            self.leg("back", stop, LEG_LIMIT)?;
        } else {
            self.say(&format!(
                "driving back for {:.1} s, as long as the way out",
                out_time.as_secs_f64()
            ));
            self.leg("back", 0, out_time)?;
        }
        self.say("stopped; mission complete");
        Ok(())
    }
}

/// `rover demo`.
pub fn run(args: &DemoArgs, json: bool, con: &mut Console<'_>) -> Exit {
    let twin = match crate::sim::open(TwinConfig::default().with_seed(args.seed), args.speed) {
        Ok(t) => t,
        Err(e) => return con.fail(&Failure::Usage(format!("cannot start the twin: {e}"))),
    };
    interrupt::install();
    let mut rover = Rover::new(twin.transport()).with_config(client_config(args.speed));
    let recorder = match args.record.as_deref().map(crate::cmd::record::create) {
        Some(Ok(r)) => Some(r.track_twin(twin.clone())),
        Some(Err(f)) => return con.fail(&f),
        None => None,
    };
    if let Some(r) = &recorder {
        r.attach(&mut rover);
    }
    let start_us = twin.view().t_us;
    let wall = Instant::now();
    let mut m = Mission {
        rover,
        twin,
        speed: args.speed,
        con,
        quiet: json,
        summary: Summary::default(),
        last_pose: None,
        start_us,
        gyro_bias_dps: 0.0,
        last_print_us: 0,
    };
    let view = m.twin.view();
    m.say(&format!(
        "twin in a 3 x 2 m arena at {:.2},{:.2} m facing {:.0} deg, running x{}",
        view.pose.x_m,
        view.pose.y_m,
        view.pose.heading_rad.to_degrees(),
        args.speed
    ));
    let outcome = m.fly();
    if !matches!(outcome, Ok(())) {
        m.stop_motors();
    }
    let view = m.twin.view();
    m.summary.final_pose = Some((
        view.pose.x_m,
        view.pose.y_m,
        view.pose.heading_rad.to_degrees(),
    ));
    m.summary.virtual_s = m.elapsed_s(&view);
    let stats = m.rover.stats().clone();
    m.summary.commands = stats.commands_sent;
    m.summary.timeouts = stats.timeouts;
    m.summary.completed = outcome.is_ok();
    if let Some(r) = &recorder {
        r.record_link(&stats);
        match r.finish() {
            Ok(s) => m.con.note(&format!(
                "recorded {} messages to {}\n",
                s.total(),
                r.path().display()
            )),
            Err(e) => m.con.note(&format!("error: {e}\n")),
        }
    }
    let s = m.summary.clone();
    let wall_s = wall.elapsed().as_secs_f64();
    let text = if json {
        let r2 = |v: f64| decimal_value(&format!("{v:.3}"));
        format!(
            "{}\n",
            crate::output::to_json(&SummaryJson {
                completed: s.completed,
                distance_m: r2(s.distance_m),
                final_pose: s.final_pose.map(|(x, y, h)| PoseJson {
                    x_m: r2(x),
                    y_m: r2(y),
                    heading_deg: r2(h),
                }),
                min_tof_mm: s.min_tof_mm,
                peak_currents_a: s.peak_currents_a.map(|c| r2(f64::from(c))),
                turned_deg: r2(s.turned_deg),
                virtual_s: r2(s.virtual_s),
                wall_s: r2(wall_s),
                commands_sent: s.commands,
                errors: s.errors,
                timeouts: s.timeouts,
                link: m.rover.link_name(),
            })
        )
    } else {
        let mut t = String::from("summary:\n");
        let line = |t: &mut String, k: &str, v: String| {
            crate::output::line(t, k, &v);
        };
        line(&mut t, "distance driven", format!("{:.2} m", s.distance_m));
        if let Some((x, y, h)) = s.final_pose {
            line(
                &mut t,
                "final pose",
                format!("{x:.2}, {y:.2} m, heading {h:.1} deg"),
            );
        }
        line(
            &mut t,
            "minimum TOF",
            s.min_tof_mm
                .map_or_else(|| String::from("none read"), |mm| format!("{mm} mm")),
        );
        line(
            &mut t,
            "peak currents",
            format!(
                "{:.3} {:.3} {:.3} {:.3} A",
                s.peak_currents_a[0],
                s.peak_currents_a[1],
                s.peak_currents_a[2],
                s.peak_currents_a[3]
            ),
        );
        line(&mut t, "turned", format!("{:.0} deg (gyro)", s.turned_deg));
        line(
            &mut t,
            "time",
            format!("{:.1} s of twin time in {wall_s:.1} s", s.virtual_s),
        );
        line(
            &mut t,
            "commands sent",
            format!(
                "{} ({} timed out, {} failed)",
                s.commands, s.timeouts, s.errors
            ),
        );
        t
    };
    m.con.print(&text);
    match outcome {
        Ok(()) | Err(Stop::Interrupted) => Exit::Success,
        Err(Stop::Failed(e)) => m.con.fail(&Failure::Sdk(e)),
        Err(Stop::Limit(why)) => {
            m.con
                .note(&format!("error: the mission stopped early: {why}\n"));
            Exit::Invalid
        }
    }
}

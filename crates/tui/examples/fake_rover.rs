//! The dashboard with driving on, fed by a made-up rover instead of a board.
//!
//! Shows the event loop a front end writes: wait for input until the next
//! wakeup, hand events to the `App`, carry out its actions, draw. Commands
//! are "sent" to a pretend rover that echoes the throttles back in its
//! samples. Quit with q, Esc or Ctrl-C; the commands sent are listed after
//! the terminal is restored.
//!
//! ```text
//! cargo run -p roverhat-tui --example fake_rover
//! ```

use std::time::{Duration, Instant};

use roverhat_protocol::command::{Command, CsaGain, Throttle, Timeout};
use roverhat_tui::terminal::{install_panic_hook, poll_event};
use roverhat_tui::{
    Action, App, DeviceInfo, Event, LinkHealth, Rgb, Role, Sample, Teleop, TerminalGuard,
};

/// What the pretend rover is doing.
struct FakeRover {
    throttle: [Throttle; 4],
    /// When each motor's 0x0014 timeout runs out.
    expires: [Option<Duration>; 4],
    telemetry: bool,
    sent: Vec<(Duration, Command)>,
}

impl FakeRover {
    fn send(&mut self, now: Duration, cmd: Command) {
        self.sent.push((now, cmd));
        match cmd {
            Command::KillAll => {
                self.throttle = [Throttle::ZERO; 4];
                self.expires = [None; 4];
            }
            Command::SetAllFinite(motors) => {
                for (i, m) in motors.iter().enumerate() {
                    if let (Some(t), Some(e)) = (self.throttle.get_mut(i), self.expires.get_mut(i))
                    {
                        match m.timeout {
                            Timeout::Unchanged => {}
                            Timeout::Forever => (*t, *e) = (m.throttle, None),
                            Timeout::After(ms) => {
                                *t = m.throttle;
                                *e = Some(now + Duration::from_millis(ms.get().into()));
                            }
                        }
                    }
                }
            }
            Command::ControlTelemetry(s) => self.telemetry = s.is_on(),
            _ => {}
        }
    }

    fn sample(&mut self, now: Duration) -> Sample {
        for (t, e) in self.throttle.iter_mut().zip(self.expires.iter_mut()) {
            if e.is_some_and(|e| now >= e) {
                (*t, *e) = (Throttle::ZERO, None);
            }
        }
        let s = now.as_secs_f32();
        let amps = self.throttle.map(|t| f32::from(t.get()) / 100.0 * 0.7);
        Sample {
            accel_g: [0.05 * (s * 2.0).sin(), 0.03 * (s * 1.3).cos(), 1.0],
            gyro_dps: [5.0 * (s * 0.9).sin(), 2.0 * s.cos(), 30.0 * (s * 0.4).sin()],
            tof_mm: Some(400 + (150.0 * (s * 0.5).sin()) as u16),
            current_a: amps,
            csa_gains: [CsaGain::G2; 4],
            throttle: self.throttle,
        }
    }
}

fn main() -> std::io::Result<()> {
    install_panic_hook();
    let mut rover = FakeRover {
        throttle: [Throttle::ZERO; 4],
        expires: [None; 4],
        telemetry: false,
        sent: Vec::new(),
    };
    let mut app = App::new().with_teleop(Teleop::default());
    let start = Instant::now();
    let mut term = TerminalGuard::enter()?.with_key_releases();
    let mut last_sample = Duration::ZERO;
    'run: loop {
        let now = start.elapsed();
        if rover.telemetry && now >= last_sample + Duration::from_millis(50) {
            last_sample = now;
            let sample = rover.sample(now);
            app.push_sample(now, sample);
        }
        app.set_link_stats(LinkHealth {
            commands_per_sec: rover.sent.len() as f64 / now.as_secs_f64().max(1.0),
            latency_p50: Some(Duration::from_micros(5_900)),
            latency_p99: Some(Duration::from_micros(7_100)),
            ..LinkHealth::default()
        });
        app.set_device_info(DeviceInfo {
            transport: "fake rover (in memory)".into(),
            telemetry: rover.telemetry,
            role: Some(Role::Central),
            leds: Some([Rgb::BLUE, Rgb::BLUE, Rgb::OFF, Rgb::OFF]),
        });
        term.draw(&app)?;

        let wait = app
            .next_wakeup()
            .map_or(Duration::from_millis(50), |w| w.saturating_sub(now))
            .min(Duration::from_millis(50));
        let event = match poll_event(wait) {
            Ok(e) => e.unwrap_or(Event::Tick),
            Err(_) => {
                // The terminal is gone: stop the motors, then leave.
                rover.send(start.elapsed(), app.shutdown());
                break;
            }
        };
        for action in app.handle_event(start.elapsed(), event) {
            match action {
                Action::Send(cmd) => rover.send(start.elapsed(), cmd),
                Action::Quit => break 'run,
            }
        }
    }
    term.restore()?;
    println!("{} commands sent; the last five:", rover.sent.len());
    for (t, cmd) in rover.sent.iter().rev().take(5).rev() {
        let detail = match cmd {
            Command::SetAllFinite(m) => format!("{:?}", m.map(|x| x.throttle.get())),
            _ => String::new(),
        };
        println!("  {:>8.3} s  {} {detail}", t.as_secs_f64(), cmd.id());
    }
    Ok(())
}

//! The board's own thread: the blocking client ([`Rover`]) behind a
//! channel, and the latest state the server shows.
//!
//! Everything that reaches the board goes through one [`Job`] queue, so
//! the web handlers, the browsers' drives and the `--server` links never
//! interleave on the wire. Between jobs the thread polls the sensors with
//! NOP at a steady rate (UART telemetry, D14) and keeps a [`Snapshot`].

use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread;
use std::time::{Duration, Instant};

use roverhat::protocol::command::{Command, CsaGain, Switch, Throttle, TimedThrottle, Timeout};
use roverhat::{Error, LinkStats, Reading, Reply, Rover};
use tokio::sync::oneshot;

use crate::vocab::Request;

/// How long each drive from a browser holds on the board: if no newer
/// drive comes in time (tab closed, phone asleep, Wi-Fi gone, server
/// killed), the board stops the motors itself.
pub const DRIVE_TIMEOUT: Duration = Duration::from_millis(250);

/// How often the thread polls the sensors when nothing else is queued.
pub const POLL_PERIOD: Duration = Duration::from_millis(50);

/// The answer to a job: the board's reply or the client's error.
pub type Answer = Result<Reply, Error>;

/// What the board thread is asked to do.
#[derive(Debug)]
pub enum Job {
    /// A request of the vocabulary (`POST /api/command`, a `--server`
    /// link's frame).
    Request(Request, oneshot::Sender<Answer>),
    /// Left and right side throttles, percent, asked for at the instant
    /// given: one Set All Motor Throttles (Finite) with [`DRIVE_TIMEOUT`] on
    /// each motor. A drive still queued after [`DRIVE_TIMEOUT`] (the link
    /// was slow or gone) is dropped: it would have ended by now, and
    /// replaying it would move the rover on a stale stick.
    Drive(i32, i32, Instant),
    /// Kill All Motors, answered when `Some`.
    Kill(Option<oneshot::Sender<Answer>>),
}

/// What the server shows of the board.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The link's description (`tcp 127.0.0.1:7878`).
    pub link: String,
    /// The latest reading with sensors, if any.
    pub reading: Option<Reading>,
    /// The client's link statistics.
    pub stats: LinkStats,
    /// Whether telemetry is on as far as the client knows.
    pub telemetry: bool,
    /// The last link error, cleared by the next answer.
    pub error: Option<String>,
    /// The throttles last commanded through the server, motors 1..=4.
    pub throttles: [i8; 4],
    /// The CSA gains last set through the server (D16; the board's
    /// default until then).
    pub gains: [CsaGain; 4],
}

/// The state shared between the board thread and the web handlers.
pub type Shared = Arc<Mutex<Snapshot>>;

/// Reads the snapshot, poisoned or not (a panicked handler leaves the
/// data as consistent as it was).
#[must_use]
pub fn snapshot(shared: &Shared) -> Snapshot {
    shared
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .clone()
}

fn update(shared: &Shared, f: impl FnOnce(&mut Snapshot)) {
    f(&mut shared.lock().unwrap_or_else(PoisonError::into_inner));
}

/// Starts the board thread over `rover`; it turns telemetry on (so that
/// answers carry the sensors) and runs until every sender is dropped,
/// then kills the motors.
#[must_use]
pub fn start(mut rover: Rover, jobs: Receiver<Job>) -> (Shared, thread::JoinHandle<()>) {
    let shared: Shared = Arc::new(Mutex::new(Snapshot {
        link: rover.link_name(),
        reading: None,
        stats: rover.stats().clone(),
        telemetry: false,
        error: None,
        throttles: [0; 4],
        gains: [CsaGain::default(); 4],
    }));
    let state = Arc::clone(&shared);
    let handle = thread::spawn(move || {
        let r = rover.set_telemetry(Switch::On);
        record(&state, &rover, r.as_ref().map(|_| ()));
        run(&mut rover, &jobs, &state);
        let _ = rover.kill();
    });
    (shared, handle)
}

fn run(rover: &mut Rover, jobs: &Receiver<Job>, shared: &Shared) {
    let mut next_poll = Instant::now();
    loop {
        let wait = next_poll.saturating_duration_since(Instant::now());
        match jobs.recv_timeout(wait) {
            Ok(job) => do_job(rover, job, shared),
            Err(RecvTimeoutError::Timeout) => {
                next_poll = Instant::now() + POLL_PERIOD;
                if rover.telemetry_wanted() {
                    let r = rover.read_sensors();
                    if let Ok(reading) = &r {
                        let reading = *reading;
                        update(shared, |s| s.reading = Some(reading));
                    }
                    record(shared, rover, r.as_ref().map(|_| ()));
                } else {
                    record(shared, rover, Ok(()));
                }
            }
            Err(RecvTimeoutError::Disconnected) => return,
        }
    }
}

fn do_job(rover: &mut Rover, job: Job, shared: &Shared) {
    match job {
        Job::Request(req, answer) => {
            let r = crate::device::execute(rover, &req);
            if r.is_ok() {
                note_command(shared, req.command());
            }
            finish(shared, rover, r, Some(answer));
        }
        Job::Drive(_, _, asked) if asked.elapsed() > DRIVE_TIMEOUT => {}
        Job::Drive(left, right, _) => {
            let command = drive_command(left, right);
            let r = rover.send(command);
            if r.is_ok() {
                note_command(shared, Some(&command));
            }
            finish(shared, rover, r, None);
        }
        Job::Kill(answer) => {
            let r = rover.kill();
            if r.is_ok() {
                update(shared, |s| s.throttles = [0; 4]);
            }
            finish(shared, rover, r, answer);
        }
    }
}

fn finish(shared: &Shared, rover: &Rover, r: Answer, answer: Option<oneshot::Sender<Answer>>) {
    if let Ok(reading) = r.as_ref().map(|reply| reply.reading) {
        if let Some(reading) = reading.filter(|r| !r.is_blank()) {
            update(shared, |s| s.reading = Some(reading));
        }
    }
    record(shared, rover, r.as_ref().map(|_| ()));
    if let Some(answer) = answer {
        // A handler that gave up waiting has dropped its end.
        let _ = answer.send(r);
    }
}

fn record(shared: &Shared, rover: &Rover, r: Result<(), &Error>) {
    let stats = rover.stats().clone();
    let telemetry = rover.telemetry_wanted();
    let link = rover.link_name();
    update(shared, |s| {
        s.stats = stats;
        s.telemetry = telemetry;
        s.link = link;
        match r {
            Ok(()) => s.error = None,
            Err(e) if e.is_device_error() => {}
            Err(e) => s.error = Some(e.to_string()),
        }
    });
}

/// Keeps what a successful command changed: throttles, CSA gains.
fn note_command(shared: &Shared, command: Option<&Command>) {
    let Some(command) = command else { return };
    update(shared, |s| match *command {
        Command::SetMotor1(t) => s.throttles[0] = t.get(),
        Command::SetMotor2(t) => s.throttles[1] = t.get(),
        Command::SetMotors12([a, b]) => {
            s.throttles[0] = a.get();
            s.throttles[1] = b.get();
        }
        Command::SetMotor3(t) => s.throttles[2] = t.get(),
        Command::SetMotor4(t) => s.throttles[3] = t.get(),
        Command::SetMotors34([a, b]) => {
            s.throttles[2] = a.get();
            s.throttles[3] = b.get();
        }
        Command::SetAll(all) => s.throttles = all.map(Throttle::get),
        Command::SetAllFinite(all) => {
            for (slot, m) in s.throttles.iter_mut().zip(all) {
                if m.timeout != Timeout::Unchanged {
                    *slot = m.throttle.get();
                }
            }
        }
        Command::KillAll => s.throttles = [0; 4],
        Command::SetCsaGains(gains) => s.gains = gains,
        _ => {}
    });
}

/// The Set All Motor Throttles (Finite) of a drive: left side motors 1
/// and 3, right side 2 and 4, each for [`DRIVE_TIMEOUT`].
#[must_use]
pub fn drive_command(left: i32, right: i32) -> Command {
    let side = |p: i32| {
        let throttle = Throttle::saturating(i64::from(p));
        let ms = u64::try_from(DRIVE_TIMEOUT.as_millis()).unwrap_or(250);
        match Timeout::millis(ms) {
            Ok(timeout) => TimedThrottle::new(throttle, timeout),
            Err(_) => TimedThrottle::UNCHANGED,
        }
    };
    let (l, r) = (side(left), side(right));
    Command::SetAllFinite([l, r, l, r])
}

/// A sender of jobs, as the web handlers hold it.
pub type Jobs = Sender<Job>;

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat::sim::{SimHandle, TwinConfig};

    #[test]
    fn a_drive_holds_250_ms_on_each_side() {
        let Command::SetAllFinite(m) = drive_command(150, -40) else {
            panic!("not 0x0014");
        };
        assert_eq!(m.map(|t| t.throttle.get()), [100, -40, 100, -40]);
        assert!(m.iter().all(|t| t.timeout == Timeout::millis(250).unwrap()));
    }

    #[test]
    fn stale_drives_are_dropped() {
        let sim = SimHandle::new(TwinConfig::default()).unwrap();
        let rover = Rover::new(sim.transport()).with_config(sim.client_config());
        let (jobs, queue) = std::sync::mpsc::channel();
        let (shared, board) = start(rover, queue);
        let stale = Instant::now()
            .checked_sub(Duration::from_millis(300))
            .unwrap();
        jobs.send(Job::Drive(50, 50, stale)).unwrap();
        assert!(sim
            .wait_for(Duration::from_millis(200), |v| v.throttles != [0; 4])
            .is_none());
        jobs.send(Job::Drive(50, 50, Instant::now())).unwrap();
        assert!(sim
            .wait_for(Duration::from_millis(200), |v| v.throttles == [50; 4])
            .is_some());
        assert_eq!(snapshot(&shared).throttles, [50; 4]);
        // The last sender gone: the thread kills the motors and ends.
        drop(jobs);
        board.join().unwrap();
        assert_eq!(sim.view().throttles, [0; 4]);
    }
}

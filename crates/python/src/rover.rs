//! `roverhat.Rover`, its telemetry iterator and its dead-man guard.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pyo3::prelude::*;
use pyo3::types::PyType;

use roverhat::protocol::command::Field;
use roverhat::protocol::Error as WireError;
use roverhat::transport::{SerialTransport, TcpTransport};
use roverhat::{
    Config, CsaGain, DeadZones, Error, Millis, Motor, Peripheral, Switch, Throttle, TimedThrottle,
    Timeout,
};

use crate::values::{Reading, Reply, Stats};
use crate::{detached, seconds, Clock, Failure, Result};

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// One SDK client and how its waits pass, shared by the Python objects
/// made from it (the rover, its telemetry iterators, its dead-man guards).
pub(crate) struct Shared {
    rover: Mutex<Option<roverhat::Rover>>,
    clock: Clock,
    link: String,
}

impl Shared {
    /// Runs `f` on the client (blocking: call inside `detach`).
    fn with<T>(
        &self,
        f: impl FnOnce(&mut roverhat::Rover) -> std::result::Result<T, Error>,
    ) -> Result<T> {
        let mut guard = lock(&self.rover);
        let rover = guard.as_mut().ok_or_else(|| {
            Failure::Usage(format!(
                "the rover on {} is closed; open a new one to send commands",
                self.link
            ))
        })?;
        Ok(f(rover)?)
    }
}

fn throttle(value: i64) -> Result<Throttle> {
    Ok(Throttle::new(value)?)
}

fn four<T: Copy>(
    what: &str,
    values: &[i64],
    f: impl Fn(usize, i64) -> Result<T>,
) -> Result<[T; 4]> {
    let [a, b, c, d] = <[i64; 4]>::try_from(values).map_err(|_| {
        Failure::Value(format!(
            "{what} takes 4 values, for motors 1..4 (got {}); nothing was sent",
            values.len()
        ))
    })?;
    Ok([f(0, a)?, f(1, b)?, f(2, c)?, f(3, d)?])
}

fn throttles(values: &[i64]) -> Result<[Throttle; 4]> {
    four("throttles", values, |_, v| throttle(v))
}

fn switch(on: bool) -> Switch {
    if on {
        Switch::On
    } else {
        Switch::Off
    }
}

fn board_millis(what: &str, s: f64) -> Result<Millis> {
    let d = seconds(what, s)?;
    let ms = u64::try_from(d.as_millis()).unwrap_or(u64::MAX);
    Ok(Millis::new(ms)?)
}

fn config(timeout: f64, attempts: u32) -> Result<Config> {
    let t = seconds("timeout", timeout)?;
    if t.is_zero() {
        return Err(Failure::Value(
            "timeout must be more than 0 s (the default is 0.05); nothing was opened".into(),
        ));
    }
    Ok(Config::default().timeout(t).attempts(attempts))
}

/// A RoverHat over one link: a serial port, TCP to `rover sim --tcp`, or
/// an in-process twin (`Sim.rover()`, `Twin.rover()`).
///
/// Every command blocks until its answer arrives (with the interpreter
/// released) and raises a `roverhat.errors` exception when it does not.
/// Several threads may share one rover. `with rover:` kills the motors and
/// closes the link however the block is left.
#[pyclass(frozen, module = "roverhat")]
pub struct Rover {
    shared: Arc<Shared>,
}

impl Rover {
    pub(crate) fn from_sdk(rover: roverhat::Rover, clock: Clock) -> Rover {
        let link = rover.link_name();
        Rover {
            shared: Arc::new(Shared {
                rover: Mutex::new(Some(rover)),
                clock,
                link,
            }),
        }
    }

    fn call<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut roverhat::Rover) -> std::result::Result<T, Error> + Send,
    ) -> PyResult<T> {
        let shared = &self.shared;
        detached(py, || shared.with(f))
    }

    fn reply(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut roverhat::Rover) -> std::result::Result<roverhat::Reply, Error> + Send,
    ) -> PyResult<Reply> {
        self.call(py, f).map(Reply::from)
    }

    fn close_inner(&self, py: Python<'_>, kill: bool) -> PyResult<()> {
        let shared = &self.shared;
        detached(py, || {
            let mut guard = lock(&shared.rover);
            let result = match guard.as_mut() {
                Some(r) if kill => r.kill().map(drop),
                _ => Ok(()),
            };
            // Dropping the client closes the link.
            *guard = None;
            result.map_err(Failure::from)
        })
    }
}

#[pymethods]
impl Rover {
    /// Opens a serial port (`/dev/serial0` on a Raspberry Pi).
    #[classmethod]
    #[pyo3(signature = (path, baud = 115_200, timeout = 0.05, attempts = 3))]
    fn open_serial(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        path: String,
        baud: u32,
        timeout: f64,
        attempts: u32,
    ) -> PyResult<Rover> {
        let config = config(timeout, attempts).map_err(|e| e.into_py(py))?;
        let rover = detached(py, || {
            let t = SerialTransport::builder(path).baud_rate(baud).open()?;
            Ok(roverhat::Rover::new(t).with_config(config))
        })?;
        Ok(Rover::from_sdk(rover, Clock::Wall { speed: 1.0 }))
    }

    /// Connects over TCP, to the simulator's `rover sim --tcp ADDR`.
    #[classmethod]
    #[pyo3(signature = (addr, timeout = 0.05, attempts = 3))]
    fn connect_tcp(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        addr: String,
        timeout: f64,
        attempts: u32,
    ) -> PyResult<Rover> {
        let config = config(timeout, attempts).map_err(|e| e.into_py(py))?;
        let rover = detached(py, || {
            let t = TcpTransport::connect(addr)?;
            Ok(roverhat::Rover::new(t).with_config(config))
        })?;
        Ok(Rover::from_sdk(rover, Clock::Wall { speed: 1.0 }))
    }

    /// Sets one motor (1..4) to a throttle in percent (-100..100).
    fn set_motor(&self, py: Python<'_>, motor: i64, throttle_percent: i64) -> PyResult<Reply> {
        let (m, t) = (|| Ok((Motor::from_number(motor)?, throttle(throttle_percent)?)))()
            .map_err(|e: Failure| e.into_py(py))?;
        self.reply(py, move |r| r.set_motor(m, t))
    }

    /// Sets all four motors (0x0013) to throttles in percent.
    fn set_all(&self, py: Python<'_>, throttles_percent: Vec<i64>) -> PyResult<Reply> {
        let t = throttles(&throttles_percent).map_err(|e| e.into_py(py))?;
        self.reply(py, move |r| r.set_all(t))
    }

    /// Runs the motors for `seconds` (0x0014): the board stops each one
    /// itself when its time is up (D8). With `wait` (the default) returns
    /// once the time has passed; otherwise at once.
    #[pyo3(signature = (seconds, throttles_percent, wait = true))]
    fn run_for(
        &self,
        py: Python<'_>,
        seconds: f64,
        throttles_percent: Vec<i64>,
        wait: bool,
    ) -> PyResult<Reply> {
        let (ms, t) = (|| {
            Ok((
                board_millis("run_for", seconds)?,
                throttles(&throttles_percent)?,
            ))
        })()
        .map_err(|e: Failure| e.into_py(py))?;
        let timeout = Timeout::After(ms);
        let reply = self.reply(py, move |r| {
            r.set_all_finite(t.map(|t| TimedThrottle::new(t, timeout)))
        })?;
        if wait {
            let d = Duration::from_millis(u64::from(ms.get()));
            self.shared.clock.wait(py, d, None)?;
        }
        Ok(reply)
    }

    /// Stops every motor (0x0007).
    fn kill(&self, py: Python<'_>) -> PyResult<Reply> {
        self.reply(py, roverhat::Rover::kill)
    }

    /// Does nothing (0x0016); the answer carries the sensors.
    fn nop(&self, py: Python<'_>) -> PyResult<Reply> {
        self.reply(py, roverhat::Rover::nop)
    }

    /// Resets the board 1 s after answering (0x0015).
    fn system_reset(&self, py: Python<'_>) -> PyResult<Reply> {
        self.reply(py, roverhat::Rover::system_reset)
    }

    /// Turns telemetry on or off (0x0019): while it is off the sensors of
    /// every answer read zero (D14).
    fn set_telemetry(&self, py: Python<'_>, on: bool) -> PyResult<Reply> {
        self.reply(py, move |r| r.set_telemetry(switch(on)))
    }

    /// Enables or disables a peripheral (0x000D; only `"modi"`, the TOF
    /// module). Stored in the board's memory; it resets 500 ms later.
    fn set_peripheral(&self, py: Python<'_>, name: &str, on: bool) -> PyResult<Reply> {
        let p = match name.to_ascii_lowercase().as_str() {
            "modi" => Peripheral::Modi,
            _ => {
                return Err(Failure::Value(format!(
                    "unknown peripheral {name:?}; the board has one, \"modi\" (the TOF module)"
                ))
                .into_py(py))
            }
        };
        self.reply(py, move |r| r.set_peripheral(p, switch(on)))
    }

    /// Sets the game-controller stick dead zones (0x0017), 0..65535 each.
    fn set_dead_zones(
        &self,
        py: Python<'_>,
        left_x: i64,
        left_y: i64,
        right_x: i64,
        right_y: i64,
    ) -> PyResult<Reply> {
        let dz = (|| {
            let z = |v: i64| {
                u16::try_from(v).map_err(|_| {
                    Failure::Value(format!(
                        "dead zone {v} is out of range 0..=65535; nothing was sent"
                    ))
                })
            };
            Ok(DeadZones {
                left_x: z(left_x)?,
                left_y: z(left_y)?,
                right_x: z(right_x)?,
                right_y: z(right_y)?,
            })
        })()
        .map_err(|e: Failure| e.into_py(py))?;
        self.reply(py, move |r| r.set_dead_zones(dz))
    }

    /// Sets the current-sense gains (0x0018) by code, 0..3 (0.25, 0.5, 1,
    /// 2 V/A). Stored in the board's memory; it resets 500 ms later.
    fn set_csa_gains(&self, py: Python<'_>, codes: Vec<i64>) -> PyResult<Reply> {
        let gains = four("set_csa_gains", &codes, |i, v| {
            let motor = Motor::ALL.get(i).copied();
            let out = || WireError::OutOfRange {
                field: Field::CsaGain(motor),
                value: v,
            };
            let code = u8::try_from(v).map_err(|_| out())?;
            CsaGain::from_code(code).map_err(|_| Failure::from(out()))
        })
        .map_err(|e| e.into_py(py))?;
        self.reply(py, move |r| r.set_csa_gains(gains))
    }

    /// Sends any command id (0..0xFFFF) with up to 20 mailbox bytes (the
    /// rest zero), unchecked: the board answers as it sees fit.
    #[pyo3(signature = (command, mailbox = None))]
    fn send_raw(&self, py: Python<'_>, command: i64, mailbox: Option<&[u8]>) -> PyResult<Reply> {
        let mailbox = mailbox.unwrap_or_default();
        let id = u16::try_from(command).map_err(|_| {
            Failure::Value(format!(
                "command id {command} is out of range 0..=0xFFFF; nothing was sent"
            ))
            .into_py(py)
        })?;
        let mut mb = [0u8; 20];
        if mailbox.len() > mb.len() {
            return Err(Failure::Value(format!(
                "the mailbox holds 20 bytes (got {}); nothing was sent",
                mailbox.len()
            ))
            .into_py(py));
        }
        for (slot, b) in mb.iter_mut().zip(mailbox) {
            *slot = *b;
        }
        self.reply(py, move |r| r.send_raw(id, mb))
    }

    /// Sends NOP and returns the sensors of its answer (all zero while
    /// telemetry is off, D14).
    fn read_sensors(&self, py: Python<'_>) -> PyResult<Reading> {
        self.call(py, roverhat::Rover::read_sensors)
            .map(Reading::from)
    }

    /// Turns telemetry on and returns an iterator of readings, one per
    /// `period` seconds (of the twin's time for a twin), for as long as the
    /// loop runs.
    #[pyo3(signature = (period = 0.05))]
    fn telemetry(&self, py: Python<'_>, period: f64) -> PyResult<Telemetry> {
        let period = seconds("period", period).map_err(|e| e.into_py(py))?;
        self.call(py, |r| r.set_telemetry(Switch::On))?;
        Ok(Telemetry {
            shared: Arc::clone(&self.shared),
            period,
            last: Mutex::new(None),
        })
    }

    /// The link's counters and latency percentiles so far.
    #[getter]
    fn stats(&self, py: Python<'_>) -> PyResult<Stats> {
        self.call(py, |r| Ok(Stats::from(r.stats())))
    }

    /// Clears the counters.
    fn reset_stats(&self, py: Python<'_>) -> PyResult<()> {
        self.call(py, |r| {
            r.reset_stats();
            Ok(())
        })
    }

    /// A dead-man guard: motors driven through it stop `timeout` seconds
    /// after the last refresh reached the board (0x0014, refreshed in the
    /// background every 40 % of the timeout). Leaving its `with` block
    /// kills the motors.
    #[pyo3(signature = (timeout = 0.25))]
    fn deadman(&self, py: Python<'_>, timeout: f64) -> PyResult<DeadMan> {
        let ms = board_millis("deadman timeout", timeout).map_err(|e| e.into_py(py))?;
        Ok(DeadMan {
            shared: Arc::clone(&self.shared),
            timeout: ms,
            period: Duration::from_millis(u64::from(ms.get()) * 2 / 5)
                .max(Duration::from_millis(1)),
            state: Arc::new(DmState::default()),
        })
    }

    /// The link, as the SDK describes it.
    #[getter]
    fn link(&self) -> String {
        self.shared.link.clone()
    }

    /// Whether `close()` has been called.
    #[getter]
    fn closed(&self, py: Python<'_>) -> bool {
        let shared = &self.shared;
        py.detach(|| lock(&shared.rover).is_none())
    }

    /// Closes the link (without a command). Later calls raise `UsageError`.
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        self.close_inner(py, false)
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    /// Kills the motors and closes the link. A failed kill is raised only
    /// when the block ended normally.
    fn __exit__(
        &self,
        py: Python<'_>,
        exc_type: Option<&Bound<'_, PyAny>>,
        _exc: Option<&Bound<'_, PyAny>>,
        _tb: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        let result = self.close_inner(py, true);
        match (result, exc_type) {
            (Err(e), None) => Err(e),
            _ => Ok(false),
        }
    }

    fn __repr__(&self) -> String {
        format!("Rover({:?})", self.shared.link)
    }
}

/// Telemetry readings, one per period; from `Rover.telemetry()`.
#[pyclass(frozen, module = "roverhat")]
pub struct Telemetry {
    shared: Arc<Shared>,
    period: Duration,
    last: Mutex<Option<Instant>>,
}

#[pymethods]
impl Telemetry {
    fn __iter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Reading> {
        let last = *lock(&self.last);
        if let Some(last) = last {
            let d = match &self.shared.clock {
                Clock::Virtual(_) => self.period,
                Clock::Wall { speed } => {
                    let done = Duration::try_from_secs_f64(last.elapsed().as_secs_f64() * speed)
                        .unwrap_or(self.period);
                    self.period.saturating_sub(done)
                }
            };
            self.shared.clock.wait(py, d, None)?;
        }
        *lock(&self.last) = Some(Instant::now());
        let shared = &self.shared;
        detached(py, || shared.with(roverhat::Rover::read_sensors)).map(Reading::from)
    }

    /// The period, seconds.
    #[getter]
    fn period(&self) -> f64 {
        self.period.as_secs_f64()
    }
}

#[derive(Default)]
struct DmState {
    throttles: Mutex<[Throttle; 4]>,
    stop: Mutex<bool>,
    wake: Condvar,
    error: Mutex<Option<Error>>,
    thread: Mutex<Option<JoinHandle<()>>>,
    refreshes: AtomicU64,
}

impl DmState {
    fn refresh(&self, shared: &Shared, timeout: Millis) -> Result<roverhat::Reply> {
        let t = *lock(&self.throttles);
        let timeout = Timeout::After(timeout);
        let reply = shared.with(|r| r.set_all_finite(t.map(|t| TimedThrottle::new(t, timeout))))?;
        self.refreshes.fetch_add(1, Ordering::Relaxed);
        Ok(reply)
    }

    fn halt(&self) {
        *lock(&self.stop) = true;
        self.wake.notify_all();
    }
}

/// Motors that run only while the host keeps saying so; from
/// `Rover.deadman()`. See `docs/python.md` for the guarantees.
#[pyclass(frozen, module = "roverhat")]
pub struct DeadMan {
    shared: Arc<Shared>,
    timeout: Millis,
    period: Duration,
    state: Arc<DmState>,
}

impl DeadMan {
    /// Starts the background refresh (wall-clock links only; a twin is
    /// refreshed by `hold`, as it steps).
    fn start(&self) {
        let Clock::Wall { speed } = self.shared.clock else {
            return;
        };
        let mut thread = lock(&self.state.thread);
        if thread.is_some() || *lock(&self.state.stop) {
            return;
        }
        let (shared, state, timeout) = (
            Arc::clone(&self.shared),
            Arc::clone(&self.state),
            self.timeout,
        );
        let period = Duration::try_from_secs_f64(self.period.as_secs_f64() / speed)
            .unwrap_or(self.period)
            .max(Duration::from_millis(1));
        *thread = Some(std::thread::spawn(move || {
            let mut stop = lock(&state.stop);
            loop {
                stop = state
                    .wake
                    .wait_timeout(stop, period)
                    .map_or_else(|e| e.into_inner().0, |(g, _)| g);
                if *stop {
                    return;
                }
                drop(stop);
                if let Err(Failure::Sdk(e)) = state.refresh(&shared, timeout) {
                    *lock(&state.error) = Some(e);
                }
                stop = lock(&state.stop);
            }
        }));
    }

    fn raise_background(&self, py: Python<'_>) -> PyResult<()> {
        match lock(&self.state.error).take() {
            Some(e) => Err(Failure::Sdk(e).into_py(py)),
            None => Ok(()),
        }
    }

    fn finish(&self, py: Python<'_>) -> PyResult<()> {
        self.state.halt();
        let state = &self.state;
        let shared = &self.shared;
        detached(py, || {
            if let Some(t) = lock(&state.thread).take() {
                let _ = t.join();
            }
            *lock(&state.throttles) = [Throttle::ZERO; 4];
            shared.with(roverhat::Rover::kill).map(drop)
        })
    }
}

impl Drop for DeadMan {
    fn drop(&mut self) {
        // Without close or `with`, the background refresh ends with the
        // guard, and the board stops the motors within the timeout.
        self.state.halt();
    }
}

#[pymethods]
impl DeadMan {
    /// Sets the four throttles (percent), each for the timeout, at once.
    fn drive(&self, py: Python<'_>, throttles_percent: Vec<i64>) -> PyResult<Reply> {
        let t = throttles(&throttles_percent).map_err(|e| e.into_py(py))?;
        *lock(&self.state.throttles) = t;
        let reply = self.refresh(py)?;
        self.start();
        Ok(reply)
    }

    /// Sends the held throttles again, restarting the board's timers.
    fn refresh(&self, py: Python<'_>) -> PyResult<Reply> {
        let (state, shared, timeout) = (&self.state, &self.shared, self.timeout);
        detached(py, || state.refresh(shared, timeout)).map(Reply::from)
    }

    /// Keeps the motors running for `seconds` (waking for Ctrl-C); raises
    /// what stopped a background refresh. On a twin, steps it, refreshing
    /// every period.
    fn hold(&self, py: Python<'_>, seconds: f64) -> PyResult<()> {
        let d = crate::seconds("hold", seconds).map_err(|e| e.into_py(py))?;
        self.raise_background(py)?;
        let mut each = |py: Python<'_>| -> PyResult<()> {
            match &self.shared.clock {
                Clock::Virtual(_) => self.refresh(py).map(drop),
                Clock::Wall { .. } => self.raise_background(py),
            }
        };
        let every = match &self.shared.clock {
            Clock::Virtual(_) => self.period,
            Clock::Wall { .. } => crate::SLICE,
        };
        self.shared.clock.wait(py, d, Some((every, &mut each)))?;
        self.raise_background(py)
    }

    /// Stops the motors now (0x0007); the guard holds zero throttles.
    fn stop(&self, py: Python<'_>) -> PyResult<Reply> {
        *lock(&self.state.throttles) = [Throttle::ZERO; 4];
        let shared = &self.shared;
        detached(py, || shared.with(roverhat::Rover::kill)).map(Reply::from)
    }

    /// Ends the background refresh and kills the motors.
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        self.finish(py)
    }

    /// The board-side timeout, seconds.
    #[getter]
    fn timeout_s(&self) -> f64 {
        f64::from(self.timeout.get()) / 1000.0
    }

    /// The refresh period, seconds (of the twin's time for a twin).
    #[getter]
    fn period_s(&self) -> f64 {
        self.period.as_secs_f64()
    }

    /// Refreshes sent so far (drive, refresh and the background ones).
    #[getter]
    fn refreshes(&self) -> u64 {
        self.state.refreshes.load(Ordering::Relaxed)
    }

    /// The throttles being held, percent.
    #[getter]
    fn throttles(&self) -> (i8, i8, i8, i8) {
        let [a, b, c, d] = lock(&self.state.throttles).map(Throttle::get);
        (a, b, c, d)
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    /// Ends the refresh and kills the motors; a failed kill is raised only
    /// when the block ended normally.
    fn __exit__(
        &self,
        py: Python<'_>,
        exc_type: Option<&Bound<'_, PyAny>>,
        _exc: Option<&Bound<'_, PyAny>>,
        _tb: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        match (self.finish(py), exc_type) {
            (Err(e), None) => Err(e),
            _ => Ok(false),
        }
    }
}

//! The `roverhat` Python package: the SDK through PyO3.
//!
//! This crate is the compiled half of the package, `roverhat._roverhat`;
//! the pure-Python half (`python/roverhat/`: the exception classes, the
//! asyncio facade, the Gymnasium environment, the type stubs) sits beside
//! it and re-exports what is here. `pip install .` at the repository root
//! builds both with maturin (see `docs/python.md`).
//!
//! # Calling rules
//!
//! - Every call that waits on the link or the clock runs inside
//!   [`Python::detach`], so other Python threads run meanwhile.
//! - A [`roverhat::Rover`] is `Send` but not `Sync`: each Python `Rover`
//!   is a frozen class around a `Mutex` that is only ever taken inside
//!   `detach` (a thread that held the interpreter while it waited for the
//!   lock would stop the thread holding the lock from ever getting back).
//! - Long waits sleep in short slices and look for signals in between, so
//!   Ctrl-C ends them.
//! - SDK errors become the exception classes of `roverhat.errors`
//!   (defined in Python so they can also subclass the builtins), each with
//!   the SDK's message, its hint, the command id and the CLI's exit code.

use std::time::{Duration, Instant};

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyModule;

use roverhat::stepped::SteppedTwin;
use roverhat::Error;

mod rover;
mod twin;
mod values;

pub use rover::{DeadMan, Rover, Telemetry};
pub use twin::{Sim, Twin};
pub use values::{Reading, Reply, Stats};

/// Longest sleep between two looks for signals (Ctrl-C).
const SLICE: Duration = Duration::from_millis(20);

/// Why a call failed, before it becomes a Python exception.
#[derive(Debug)]
pub(crate) enum Failure {
    /// The SDK's error.
    Sdk(Error),
    /// A value refused before anything was sent (`InvalidValueError`).
    Value(String),
    /// A call the object cannot serve now (`UsageError`).
    Usage(String),
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure::Sdk(e)
    }
}

impl From<roverhat::protocol::Error> for Failure {
    fn from(e: roverhat::protocol::Error) -> Self {
        Failure::Sdk(Error::Invalid(e))
    }
}

pub(crate) type Result<T> = std::result::Result<T, Failure>;

/// The exception class of `roverhat.errors` for `e`, and the command it
/// concerns.
fn class_of(e: &Error) -> (&'static str, Option<u16>) {
    match e {
        Error::InvalidParam { command } => ("InvalidParamError", Some(command.value())),
        Error::InvalidCommand { command } => ("InvalidCommandError", Some(command.value())),
        Error::Busy { command, .. } => ("BusyError", Some(command.value())),
        Error::Failure { command } => ("FailureError", Some(command.value())),
        Error::UnknownCode { command, .. } => ("DeviceError", Some(command.value())),
        Error::NoResponse { command, .. } => ("NoResponseError", Some(command.value())),
        Error::NoTelemetry { .. } => ("NoResponseError", None),
        Error::PermissionDenied { .. } => ("PermissionDeniedError", None),
        Error::PortNotFound { .. } => ("PortNotFoundError", None),
        Error::PortBusy { .. } => ("PortBusyError", None),
        Error::Connect { .. } => ("ConnectError", None),
        Error::Disconnected { .. } | Error::LinkLost => ("LinkLostError", None),
        Error::Invalid(_) => ("InvalidValueError", None),
        Error::Usage(_) => ("UsageError", None),
        _ if e.is_device_error() => ("DeviceError", None),
        _ => ("TransportError", None),
    }
}

static ERRORS: PyOnceLock<Py<PyModule>> = PyOnceLock::new();

impl Failure {
    /// The Python exception.
    pub(crate) fn into_py(self, py: Python<'_>) -> PyErr {
        let (class, command, message, hint) = match &self {
            Failure::Sdk(e) => {
                let (class, command) = class_of(e);
                (class, command, e.to_string(), e.hint().unwrap_or_default())
            }
            Failure::Value(m) => ("InvalidValueError", None, m.clone(), ""),
            Failure::Usage(m) => ("UsageError", None, m.clone(), ""),
        };
        let hint = hint.to_owned();
        let make = || -> PyResult<PyErr> {
            let module =
                ERRORS.get_or_try_init(py, || py.import("roverhat.errors").map(Bound::unbind))?;
            let cls = module.bind(py).getattr(class)?;
            let exc = cls.call1((message.clone(), hint.clone(), command))?;
            Ok(PyErr::from_value(exc))
        };
        make().unwrap_or_else(|e| e)
    }
}

/// Runs `f` with the interpreter released and turns its failure into the
/// Python exception.
pub(crate) fn detached<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> Result<T> + Send,
) -> PyResult<T> {
    py.detach(f).map_err(|e| e.into_py(py))
}

/// A callback run at each period of a wait.
pub(crate) type Each<'a> = &'a mut dyn FnMut(Python<'_>) -> PyResult<()>;

/// How a rover's waits pass: on the wall clock (a board, `rover sim`, a
/// [`Sim`] running `speed` times as fast), or by stepping a [`Twin`].
#[derive(Clone, Debug)]
pub(crate) enum Clock {
    /// Wall-clock waits, divided by the speed of the twin behind the link
    /// (1 for a board).
    Wall {
        /// Virtual seconds per real second.
        speed: f64,
    },
    /// Waits are steps of this twin's virtual time.
    Virtual(SteppedTwin),
}

impl Clock {
    /// Lets `d` of the rover's time pass: sleeps (waking for signals) or
    /// steps the twin. `every`, if given, runs after each `period` of it
    /// (and its error ends the wait).
    pub(crate) fn wait(
        &self,
        py: Python<'_>,
        d: Duration,
        mut every: Option<(Duration, Each<'_>)>,
    ) -> PyResult<()> {
        match self {
            Clock::Virtual(twin) => {
                // In pieces, so that Ctrl-C ends a long run too.
                let step = |py: Python<'_>, d: Duration| -> PyResult<()> {
                    let mut left = d;
                    while !left.is_zero() {
                        let piece = left.min(VIRTUAL_PIECE);
                        py.detach(|| twin.step(piece));
                        left -= piece;
                        py.check_signals()?;
                    }
                    Ok(())
                };
                let mut left = d;
                if let Some((period, f)) = every.as_mut() {
                    let period = (*period).max(Duration::from_micros(1));
                    while left >= period {
                        step(py, period)?;
                        left -= period;
                        f(py)?;
                    }
                }
                step(py, left)
            }
            Clock::Wall { speed } => {
                let scale =
                    |x: Duration| Duration::try_from_secs_f64(x.as_secs_f64() / speed).unwrap_or(x);
                let start = Instant::now();
                let end = later(start, scale(d));
                let mut next = every.as_ref().map(|(p, _)| later(start, scale(*p)));
                loop {
                    let now = Instant::now();
                    if let (Some(at), Some((period, f))) = (next, every.as_mut()) {
                        if now >= at {
                            f(py)?;
                            next = Some(later(at, scale(*period).max(Duration::from_millis(1))));
                        }
                    }
                    if now >= end {
                        return Ok(());
                    }
                    let until = next.map_or(end, |n| n.min(end)).min(now + SLICE);
                    py.detach(|| std::thread::sleep(until.saturating_duration_since(now)));
                    py.check_signals()?;
                }
            }
        }
    }
}

/// The longest piece of virtual time stepped between two looks for signals.
const VIRTUAL_PIECE: Duration = Duration::from_secs(1);

/// `at + d`, or a century after `at` where that would not fit.
fn later(at: Instant, d: Duration) -> Instant {
    at.checked_add(d)
        .or_else(|| at.checked_add(Duration::from_secs(100 * 365 * 24 * 3600)))
        .unwrap_or(at)
}

/// A duration from seconds given in Python: finite and not negative.
pub(crate) fn seconds(what: &str, s: f64) -> Result<Duration> {
    if s.is_finite() && s >= 0.0 {
        Duration::try_from_secs_f64(s)
            .map_err(|_| Failure::Value(format!("{what} {s} s is too long; give fewer seconds")))
    } else {
        Err(Failure::Value(format!(
            "{what} must be a finite number of seconds, 0 or more (got {s}); nothing was sent"
        )))
    }
}

/// The extension module `roverhat._roverhat`.
#[pymodule]
fn _roverhat(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Rover>()?;
    m.add_class::<Telemetry>()?;
    m.add_class::<DeadMan>()?;
    m.add_class::<Reply>()?;
    m.add_class::<Reading>()?;
    m.add_class::<Stats>()?;
    m.add_class::<Sim>()?;
    m.add_class::<Twin>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use roverhat::CommandId;

    #[test]
    fn every_error_has_its_class_and_a_hint() {
        let cases = [
            (
                Error::InvalidParam {
                    command: CommandId::SetMotor1,
                },
                "InvalidParamError",
                "check the values against the command's ranges",
            ),
            (
                Error::PortNotFound {
                    port: "/dev/nothing".into(),
                },
                "PortNotFoundError",
                "check the cable",
            ),
            (Error::LinkLost, "LinkLostError", "move closer"),
        ];
        for (e, class, hint) in cases {
            assert_eq!(class_of(&e).0, class);
            let h = e.hint().unwrap_or_default();
            assert!(h.starts_with(hint), "{e} -> {h}");
        }
    }

    #[test]
    fn seconds_are_checked() {
        assert_eq!(seconds("t", 0.25).ok(), Some(Duration::from_millis(250)));
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(seconds("t", bad), Err(Failure::Value(_))));
        }
    }
}

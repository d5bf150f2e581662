//! The digital twin from Python: `roverhat.Sim` on the wall clock and
//! `roverhat.Twin` in virtual time.

use pyo3::prelude::*;

use roverhat::sim::{SimHandle, TwinConfig, TwinView, SPEED_RANGE};
use roverhat::stepped::SteppedTwin;

use crate::rover::Rover;
use crate::{Clock, Failure};

fn config(seed: u64) -> TwinConfig {
    TwinConfig::default().with_seed(seed)
}

fn twin_error(e: &roverhat::sim::TwinError) -> Failure {
    Failure::Usage(format!("the twin could not be built: {e}"))
}

/// The picture of the twin both classes share.
fn pose(v: &TwinView) -> (f64, f64, f64) {
    (v.pose.x_m, v.pose.y_m, v.pose.heading_rad)
}

fn throttles(v: &TwinView) -> (i8, i8, i8, i8) {
    let [a, b, c, d] = v.throttles;
    (a, b, c, d)
}

/// The digital twin in this process, on the wall clock: `speed` virtual
/// seconds pass per real second (1.0 is real time). For reproducible runs
/// use `Twin`.
#[pyclass(frozen, module = "roverhat")]
pub struct Sim {
    handle: SimHandle,
}

#[pymethods]
impl Sim {
    #[new]
    #[pyo3(signature = (seed = 0, speed = 1.0))]
    fn new(py: Python<'_>, seed: u64, speed: f64) -> PyResult<Sim> {
        if !(speed.is_finite() && (SPEED_RANGE.0..=SPEED_RANGE.1).contains(&speed)) {
            return Err(Failure::Value(format!(
                "speed {speed} is out of range {}..={}; 1.0 is real time",
                SPEED_RANGE.0, SPEED_RANGE.1
            ))
            .into_py(py));
        }
        let handle = SimHandle::new(config(seed)).map_err(|e| twin_error(&e).into_py(py))?;
        Ok(Sim {
            handle: handle.with_speed(speed),
        })
    }

    /// A rover on the twin's UART, with the client's reset waits scaled to
    /// the speed.
    fn rover(&self) -> Rover {
        let r =
            roverhat::Rover::new(self.handle.transport()).with_config(self.handle.client_config());
        Rover::from_sdk(
            r,
            Clock::Wall {
                speed: self.handle.speed(),
            },
        )
    }

    /// Virtual seconds per real second.
    #[getter]
    fn speed(&self) -> f64 {
        self.handle.speed()
    }

    /// The twin's virtual time, seconds.
    #[getter]
    fn time_s(&self, py: Python<'_>) -> f64 {
        let h = &self.handle;
        py.detach(|| h.view().t_us as f64 / 1e6)
    }

    /// The throttles the board applies, motors 1..4, percent.
    #[getter]
    fn throttles(&self, py: Python<'_>) -> (i8, i8, i8, i8) {
        let h = &self.handle;
        py.detach(|| throttles(&h.view()))
    }

    /// Where the rover is: x, y (metres in the arena) and heading (rad).
    #[getter]
    fn pose(&self, py: Python<'_>) -> (f64, f64, f64) {
        let h = &self.handle;
        py.detach(|| pose(&h.view()))
    }

    fn __repr__(&self) -> String {
        format!("Sim(speed={})", self.handle.speed())
    }
}

/// The digital twin in virtual time: it moves only when stepped, so the
/// same seed and the same calls give the same readings, bit for bit.
#[pyclass(frozen, module = "roverhat")]
pub struct Twin {
    twin: SteppedTwin,
    seed: u64,
}

#[pymethods]
impl Twin {
    #[new]
    #[pyo3(signature = (seed = 0))]
    fn new(py: Python<'_>, seed: u64) -> PyResult<Twin> {
        let twin = SteppedTwin::new(config(seed)).map_err(|e| twin_error(&e).into_py(py))?;
        Ok(Twin { twin, seed })
    }

    /// Moves virtual time forward by `seconds`: the rover drives, the
    /// board's timers fire.
    fn step(&self, py: Python<'_>, seconds: f64) -> PyResult<()> {
        let d = crate::seconds("step", seconds).map_err(|e| e.into_py(py))?;
        Clock::Virtual(self.twin.clone()).wait(py, d, None)
    }

    /// A rover whose commands the twin answers at its current virtual time.
    /// `run_for(wait=True)`, telemetry periods and dead-man holds step the
    /// twin instead of sleeping; a command inside a reset window raises
    /// `BusyError` at once (step past the window and send again).
    fn rover(&self) -> Rover {
        let r =
            roverhat::Rover::new(self.twin.transport()).with_config(SteppedTwin::client_config());
        Rover::from_sdk(r, Clock::Virtual(self.twin.clone()))
    }

    /// The seed of the twin's random streams.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// Virtual time, seconds.
    #[getter]
    fn time_s(&self) -> f64 {
        self.twin.now_us() as f64 / 1e6
    }

    /// The throttles the board applies, motors 1..4, percent.
    #[getter]
    fn throttles(&self) -> (i8, i8, i8, i8) {
        throttles(&self.twin.view())
    }

    /// Where the rover is: x, y (metres in the arena) and heading (rad).
    #[getter]
    fn pose(&self) -> (f64, f64, f64) {
        pose(&self.twin.view())
    }

    /// Forward speed, m/s.
    #[getter]
    fn speed_mps(&self) -> f64 {
        self.twin.view().speed_mps
    }

    /// Whether the rover is against a wall.
    #[getter]
    fn at_wall(&self) -> bool {
        self.twin.view().at_wall
    }

    /// True distance from the TOF sensor to the wall ahead, metres.
    #[getter]
    fn wall_distance_m(&self) -> f64 {
        self.twin.view().tof_distance_m
    }

    fn __repr__(&self) -> String {
        format!("Twin(seed={}, time_s={})", self.seed, self.time_s())
    }
}

"""A Gymnasium environment on the virtual-time twin (``pip install ".[gym]"``).

:class:`RoverEnv` drives the twin of the board, rover and arena with the
same commands a program would send to the board: each step sets the four
throttles (Set All Motor Throttles), lets ``dt`` seconds of virtual time
pass and reads the sensors from the answer to a NOP. It is deterministic:
the same seed and actions give the same observations, bit for bit.

- action: four throttles, -1..1 (scaled to -100..100 percent);
- observation (float32): acceleration X, Y, Z (m/s^2), angular rate X, Y, Z
  (rad/s), the TOF distance (m, 0 when out of range), the four motor
  currents (A) -- what the board reports, noise included;
- bounds: what the board can report (``HIGH``), the TOF 0 and up;
- reward: metres driven forward in the step; hitting a wall costs 1 and
  ends the episode; an episode is cut off after ``max_steps`` steps.

The MODI module (the TOF sensor) is enabled on every reset, which the board
stores and acts on after its reset (D10, D12): the environment steps the
twin through that second before the first observation.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Tuple

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from ._roverhat import Reading, Rover, Twin

__all__ = ["RoverEnv"]

Obs = NDArray[np.float32]

# The largest values the board can report: +/-8 g and +/-500 dps full scale
# with some headroom of the 16-bit range (D17), the 16-bit TOF in metres,
# 6.6 A at the lowest current-sense gain (D16).
HIGH = np.array((80.0,) * 3 + (10.1,) * 3 + (65.535,) + (6.6,) * 4, dtype=np.float32)


def observation(reading: Reading) -> Obs:
    """The observation vector of one reading."""
    tof = reading.tof_m if reading.tof_m is not None else 0.0
    return np.array(
        (*reading.accel_mps2, *reading.gyro_rad_s, tof, *reading.currents_a),
        dtype=np.float32,
    )


class RoverEnv(gymnasium.Env[Obs, Obs]):
    """Drive forward as far as you can without touching a wall."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(self, dt: float = 0.05, max_steps: int = 200) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds (got {dt})")
        self.dt = dt
        self.max_steps = max_steps
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        low = -HIGH
        low[6] = 0.0
        self.observation_space = spaces.Box(low, HIGH, dtype=np.float32)
        self.twin: Optional[Twin] = None
        self.rover: Optional[Rover] = None
        self._steps = 0

    def _info(self, twin: Twin) -> Dict[str, Any]:
        x, y, heading = twin.pose
        return {"x_m": x, "y_m": y, "heading_rad": heading, "time_s": twin.time_s}

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[Obs, Dict[str, Any]]:
        super().reset(seed=seed)
        if self.rover is not None:
            self.rover.close()
        twin = Twin(seed=int(self.np_random.integers(0, 2**63 - 1)))
        rover = twin.rover()
        rover.set_peripheral("modi", True)
        twin.step(1.0)  # the board resets 500 ms after storing the setting
        rover.set_telemetry(True)
        self.twin, self.rover, self._steps = twin, rover, 0
        return observation(rover.read_sensors()), self._info(twin)

    def step(self, action: Obs) -> Tuple[Obs, float, bool, bool, Dict[str, Any]]:
        if self.twin is None or self.rover is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        twin, rover = self.twin, self.rover
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        throttles = tuple(int(round(float(v) * 100)) for v in a)
        x0, y0, heading = twin.pose
        rover.set_all(throttles)
        twin.step(self.dt)
        obs = observation(rover.read_sensors())
        x1, y1, _ = twin.pose
        reward = (x1 - x0) * math.cos(heading) + (y1 - y0) * math.sin(heading)
        terminated = twin.at_wall
        if terminated:
            reward -= 1.0
        self._steps += 1
        truncated = self._steps >= self.max_steps
        return obs, float(reward), terminated, truncated, self._info(twin)

    def close(self) -> None:
        if self.rover is not None:
            self.rover.close()
        self.rover = self.twin = None

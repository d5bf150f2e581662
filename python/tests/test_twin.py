"""The virtual-time twin: stepped, and reproducible bit for bit."""

from __future__ import annotations

import math
from typing import Any, List, Tuple

import pytest

import roverhat


def episode(seed: int) -> List[Tuple[Any, ...]]:
    twin = roverhat.Twin(seed=seed)
    rover = twin.rover()
    rover.set_telemetry(True)
    out: List[Tuple[Any, ...]] = []
    for i in range(40):
        rover.set_all((60, 60 - i, 60, 60 - i))
        twin.step(0.05)
        r = rover.read_sensors()
        out.append((r.raw, r.accel_mps2, r.gyro_rad_s, r.currents_a, r.tof_m, twin.pose))
    return out


def test_same_seed_same_readings_bit_for_bit() -> None:
    a, b = episode(7), episode(7)
    assert a == b
    # Floats compared by their bits too, not only by value.
    assert [x[3] for x in a] == [x[3] for x in b]
    assert [tuple(map(float.hex, x[5])) for x in a] == [tuple(map(float.hex, x[5])) for x in b]
    assert episode(8) != a


def test_readings_equal_as_values() -> None:
    def first(seed: int) -> roverhat.Reading:
        twin = roverhat.Twin(seed=seed)
        rover = twin.rover()
        rover.set_telemetry(True)
        twin.step(0.1)
        return rover.read_sensors()

    assert first(5) == first(5)
    assert hash(first(5)) == hash(first(5))


def test_time_moves_only_when_stepped() -> None:
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    for _ in range(20):
        rover.nop()
    assert twin.time_s == 0.0
    twin.step(0.25)
    assert twin.time_s == 0.25
    assert twin.seed == 1
    with pytest.raises(roverhat.InvalidValueError):
        twin.step(-1.0)


def test_driving_moves_the_rover() -> None:
    twin = roverhat.Twin(seed=2)
    rover = twin.rover()
    x0, y0, h0 = twin.pose
    rover.set_all((60, 60, 60, 60))
    twin.step(1.0)
    x1, y1, _ = twin.pose
    assert math.hypot(x1 - x0, y1 - y0) > 0.1
    assert twin.speed_mps > 0.05
    assert twin.wall_distance_m > 0
    assert not twin.at_wall


def test_run_for_steps_virtual_time() -> None:
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    rover.run_for(0.5, (50, 50, 50, 50))
    assert twin.time_s == pytest.approx(0.5)
    assert twin.throttles == (0, 0, 0, 0)  # the board stopped them at 500 ms (D8)
    rover.run_for(0.5, (50, 50, 50, 50), wait=False)
    assert twin.throttles == (50, 50, 50, 50)
    twin.step(0.6)
    assert twin.throttles == (0, 0, 0, 0)


def test_reset_window_is_busy_until_stepped_past() -> None:
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    rover.set_peripheral("modi", True)
    with pytest.raises(roverhat.BusyError) as e:
        rover.set_all((10, 10, 10, 10))
    assert e.value.command == 0x0013
    rover.kill()  # still served in the window (D10)
    twin.step(0.6)
    rover.set_telemetry(True)
    r = rover.read_sensors()
    assert r.tof_m is not None and r.tof_m > 0


def test_telemetry_steps_the_period() -> None:
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    readings = []
    for r in rover.telemetry(period=0.1):
        readings.append(r)
        if len(readings) == 4:
            break
    assert twin.time_s == pytest.approx(0.3)
    assert not readings[-1].is_blank


def test_deadman_on_the_twin() -> None:
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    with rover.deadman(timeout=0.25) as dm:
        dm.drive((40, 40, 40, 40))
        dm.hold(2.0)
        assert twin.time_s == pytest.approx(2.0)
        assert twin.throttles == (40, 40, 40, 40)
        assert dm.refreshes == 1 + 20  # drive, then every 100 ms
        # Without refreshes the board's timers stop the motors.
        twin.step(0.3)
        assert twin.throttles == (0, 0, 0, 0)
        dm.drive((20, 20, 20, 20))
    assert twin.throttles == (0, 0, 0, 0)

"""Every method of Rover against the in-process twin (Sim)."""

from __future__ import annotations

import math
import time

import pytest

import roverhat


@pytest.fixture
def sim() -> roverhat.Sim:
    # Ten times real time: the reset windows (D10) pass in 50..100 ms.
    return roverhat.Sim(seed=1, speed=10.0)


def test_motors(sim: roverhat.Sim) -> None:
    with sim.rover() as rover:
        reply = rover.set_motor(1, 50)
        assert isinstance(reply, roverhat.Reply)
        assert reply.command == 0x0003 and reply.attempts == 1
        assert 0 <= reply.latency_s < 0.05
        assert sim.throttles == (50, 0, 0, 0)
        rover.set_motor(3, -20)
        rover.set_motor(4, 100)
        assert sim.throttles == (50, 0, -20, 100)
        assert rover.set_all((50, -50, 50, -50)).command == 0x0013
        assert sim.throttles == (50, -50, 50, -50)
        assert rover.kill().command == 0x0007
        assert sim.throttles == (0, 0, 0, 0)
        # Lists work as well as tuples.
        rover.set_all([10, 20, 30, 40])
        assert sim.throttles == (10, 20, 30, 40)


def test_run_for_stops_on_the_board(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    reply = rover.run_for(1.0, (40, 40, 40, 40), wait=False)
    assert reply.command == 0x0014
    assert sim.throttles == (40, 40, 40, 40)
    t0 = time.monotonic()
    rover.run_for(0.5, (30, 30, 30, 30))  # 0.5 virtual s = 0.05 s at 10x
    assert time.monotonic() - t0 >= 0.045
    time.sleep(0.02)
    assert sim.throttles == (0, 0, 0, 0)
    rover.close()


def test_nop_and_sensors(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    assert rover.nop().command == 0x0016
    assert rover.read_sensors().is_blank  # telemetry off (D14)
    assert rover.set_telemetry(True).command == 0x0019
    r = rover.read_sensors()
    assert isinstance(r, roverhat.Reading)
    assert r.source == "uart" and not r.is_blank
    assert abs(r.accel_mps2[2] - 9.8) < 0.5  # level, at rest
    assert all(abs(g) < 0.1 for g in r.gyro_rad_s)
    assert len(r.currents_a) == 4 and len(r.raw) == 7
    assert r.tof_m is None  # MODI off
    reply = rover.nop()
    assert reply.reading is not None and not reply.reading.is_blank
    rover.set_telemetry(False)
    assert rover.read_sensors().is_blank


def test_peripheral_resets_and_tof_appears(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    assert rover.set_peripheral("modi", True).command == 0x000D
    # The client waits out the reset window and turns telemetry back on
    # after the reset it caused.
    rover.set_telemetry(True)
    time.sleep(0.1)
    r = rover.read_sensors()
    assert r.tof_m is not None and 0.0 < r.tof_m < 4.0
    assert rover.stats.resets_seen >= 1
    with pytest.raises(roverhat.InvalidValueError):
        rover.set_peripheral("lidar", True)


def test_settings(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    assert rover.set_dead_zones(20, 30, 40, 50).command == 0x0017
    assert rover.set_csa_gains((3, 2, 1, 0)).command == 0x0018
    time.sleep(0.1)  # its reset
    assert rover.nop().command == 0x0016
    assert rover.system_reset().command == 0x0015
    # The next command waits out the 1 s (0.1 s at 10x) reset.
    assert rover.set_motor(2, 10).command == 0x0004
    assert sim.throttles == (0, 10, 0, 0)


def test_send_raw(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    reply = rover.send_raw(0x0003, bytes([25]) + bytes(19))
    assert reply.command == 0x0003
    assert sim.throttles[0] == 25
    rover.send_raw(0x0007)  # an empty mailbox is all zero
    assert sim.throttles == (0, 0, 0, 0)


def test_telemetry_iterator(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    stream = rover.telemetry(period=0.2)  # 20 ms of wall time at 10x
    assert math.isclose(stream.period, 0.2)
    t0 = time.monotonic()
    readings = []
    for r in stream:
        readings.append(r)
        if len(readings) == 5:
            break
    assert time.monotonic() - t0 >= 0.07
    assert all(not r.is_blank for r in readings)


def test_stats(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    s = rover.stats
    assert s.commands == 0 and s.latency_p50_s is None
    for _ in range(10):
        rover.nop()
    s = rover.stats
    assert isinstance(s, roverhat.Stats)
    assert (s.commands, s.responses, s.timeouts, s.retries) == (10, 10, 0, 0)
    assert s.latency_p50_s is not None and s.latency_p90_s is not None
    assert s.latency_p99_s is not None and s.latency_max_s is not None
    assert 0 < s.latency_p50_s <= s.latency_p99_s <= s.latency_max_s
    assert s.loss == 0.0
    rover.reset_stats()
    assert rover.stats.commands == 0


def test_deadman() -> None:
    # Real time: 150 ms of slack between a refresh and the timeout, enough
    # for a loaded machine.
    sim = roverhat.Sim(seed=1)
    rover = sim.rover()
    with rover.deadman(timeout=0.25) as dm:
        assert math.isclose(dm.timeout_s, 0.25) and math.isclose(dm.period_s, 0.1)
        dm.drive((40, 40, 40, 40))
        assert sim.throttles == (40, 40, 40, 40)
        dm.hold(0.6)  # far past the timeout
        assert sim.throttles == (40, 40, 40, 40)
        assert dm.refreshes >= 4
        assert dm.throttles == (40, 40, 40, 40)
    assert sim.throttles == (0, 0, 0, 0)
    # Without refreshes the board stops the motors by itself.
    dm = rover.deadman(timeout=0.25)
    dm.drive((30, 30, 30, 30))
    dm.close()
    assert sim.throttles == (0, 0, 0, 0)


def test_deadman_stops_when_refreshes_stop(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    dm = rover.deadman(timeout=0.5)
    dm.drive((30, 30, 30, 30))
    del dm  # the background refresh ends with the guard
    time.sleep(0.1)  # 1 virtual second
    assert sim.throttles == (0, 0, 0, 0)


def test_close(sim: roverhat.Sim) -> None:
    rover = sim.rover()
    assert not rover.closed and "twin" in rover.link
    rover.close()
    assert rover.closed
    with pytest.raises(roverhat.UsageError, match="closed"):
        rover.nop()
    rover.close()  # twice is fine


def test_sim_arguments() -> None:
    assert roverhat.Sim().speed == 1.0
    with pytest.raises(roverhat.InvalidValueError):
        roverhat.Sim(speed=0)
    with pytest.raises(roverhat.InvalidValueError):
        roverhat.Sim(speed=float("nan"))
    s = roverhat.Sim(seed=3, speed=100.0)
    x, y, heading = s.pose
    assert 0 < x < 10 and 0 < y < 10 and -math.pi <= heading <= math.pi
    t = s.time_s
    time.sleep(0.01)
    assert s.time_s > t

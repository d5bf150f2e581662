"""The methods against `rover sim --tcp` in a subprocess."""

from __future__ import annotations

import time

import pytest

import roverhat

from conftest import Served


@pytest.fixture
def rover(tcp_sim: Served) -> roverhat.Rover:
    # A generous timeout: CI machines are shared.
    return roverhat.Rover.connect_tcp(tcp_sim.wait_for("tcp"), timeout=0.5, attempts=3)


def test_commands(rover: roverhat.Rover) -> None:
    with rover:
        assert "tcp" in rover.link
        assert rover.set_motor(1, 50).command == 0x0003
        assert rover.set_all((50, -50, 50, -50)).command == 0x0013
        assert rover.run_for(0.2, (30, 30, 30, 30)).command == 0x0014
        assert rover.kill().command == 0x0007
        assert rover.nop().command == 0x0016
        assert rover.set_dead_zones(20, 20, 20, 20).command == 0x0017
        reply = rover.send_raw(0x0003, bytes([10]))
        assert reply.command == 0x0003 and reply.latency_s > 0
        with pytest.raises(roverhat.InvalidParamError):
            rover.send_raw(0x0004, bytes([150]))  # -106 as int8 (D6)
        with pytest.raises(roverhat.InvalidCommandError):
            rover.send_raw(0x0099)


def test_sensors_and_telemetry(rover: roverhat.Rover) -> None:
    assert rover.read_sensors().is_blank
    rover.set_telemetry(True)
    r = rover.read_sensors()
    assert abs(r.accel_mps2[2] - 9.8) < 0.5
    t0 = time.monotonic()
    n = 0
    for r in rover.telemetry(period=0.02):
        assert not r.is_blank
        n += 1
        if n == 5:
            break
    assert time.monotonic() - t0 >= 0.07
    rover.close()


def test_resets_over_tcp(rover: roverhat.Rover) -> None:
    rover.set_telemetry(True)
    rover.set_peripheral("modi", True)
    rover.set_csa_gains((3, 3, 3, 3))  # waits out the first reset window
    rover.system_reset()
    r = rover.read_sensors()  # after the reset: telemetry turned back on
    assert not r.is_blank and r.tof_m is not None
    assert rover.stats.resets_seen >= 2
    rover.close()


def test_deadman_over_tcp(rover: roverhat.Rover) -> None:
    with rover.deadman(timeout=0.25) as dm:
        dm.drive((40, 40, 40, 40))
        dm.hold(0.5)
        assert dm.refreshes >= 4
    s = rover.stats
    assert s.timeouts == 0 and s.responses == s.commands
    rover.close()

"""`with` blocks stop the motors and close the link, however they end."""

from __future__ import annotations

import pytest

import roverhat

from conftest import Served


class Boom(Exception):
    pass


def test_exception_in_with_kills_and_closes() -> None:
    sim = roverhat.Sim(seed=1)
    rover = sim.rover()
    with pytest.raises(Boom):
        with rover:
            rover.set_all((60, 60, 60, 60))
            assert sim.throttles == (60, 60, 60, 60)
            raise Boom()
    assert sim.throttles == (0, 0, 0, 0)
    assert rover.closed


def test_normal_exit_kills_and_closes() -> None:
    twin = roverhat.Twin(seed=1)
    with twin.rover() as rover:
        rover.set_motor(2, 30)
        assert twin.throttles == (0, 30, 0, 0)
    assert twin.throttles == (0, 0, 0, 0)
    assert rover.closed


def test_exception_in_deadman_block_kills() -> None:
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    with pytest.raises(Boom):
        with rover.deadman(timeout=10.0) as dm:
            dm.drive((50, 50, 50, 50))
            raise Boom()
    # Killed at once, not after the 10 s of the timeout.
    assert twin.throttles == (0, 0, 0, 0)
    assert twin.time_s == 0.0
    assert not rover.closed


def test_exit_keeps_the_exception_when_the_kill_fails() -> None:
    rover = roverhat.Twin(seed=1).rover()
    with pytest.raises(Boom):
        with rover:
            rover.close()  # the kill on exit cannot be sent now
            raise Boom()


def test_exit_after_close_is_quiet() -> None:
    rover = roverhat.Twin(seed=1).rover()
    with rover:
        rover.close()
    assert rover.closed


def test_exit_raises_a_failed_kill_after_a_normal_block() -> None:
    served = Served(["--tcp", "127.0.0.1:0"])
    rover = roverhat.Rover.connect_tcp(served.wait_for("tcp"))
    with pytest.raises(ConnectionError):
        with rover:
            rover.nop()
            served.stop()  # the kill on exit finds the link gone
    assert rover.closed

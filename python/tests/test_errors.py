"""Every exception class, with its builtin base, and each raised for real
where a link can produce it."""

from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path

import pytest

import roverhat
from roverhat import errors

from conftest import Served

HIERARCHY = [
    # class, parent, builtin base, exit code
    (errors.DeviceError, errors.RoverError, None, 1),
    (errors.InvalidParamError, errors.DeviceError, ValueError, 1),
    (errors.InvalidCommandError, errors.DeviceError, None, 1),
    (errors.BusyError, errors.DeviceError, None, 1),
    (errors.FailureError, errors.DeviceError, None, 1),
    (errors.TransportError, errors.RoverError, None, 3),
    (errors.NoResponseError, errors.TransportError, TimeoutError, 3),
    (errors.PortNotFoundError, errors.TransportError, FileNotFoundError, 3),
    (errors.PermissionDeniedError, errors.TransportError, PermissionError, 3),
    (errors.PortBusyError, errors.TransportError, None, 3),
    (errors.ConnectError, errors.TransportError, ConnectionError, 3),
    (errors.LinkLostError, errors.TransportError, ConnectionError, 3),
    (errors.UsageError, errors.RoverError, None, 2),
    (errors.InvalidValueError, errors.UsageError, ValueError, 2),
]


@pytest.mark.parametrize("cls,parent,builtin,code", HIERARCHY)
def test_hierarchy(cls: type, parent: type, builtin: type, code: int) -> None:
    assert issubclass(cls, parent) and issubclass(cls, errors.RoverError)
    assert issubclass(cls, Exception)
    if builtin is not None:
        assert issubclass(cls, builtin)
    e = cls("something failed; try this", "try this", 0x0003)
    assert str(e) == "something failed; try this"
    assert e.hint == "try this" and e.command == 0x0003 and e.exit_code == code
    assert getattr(roverhat, cls.__name__) is cls
    with pytest.raises(builtin or parent):
        raise e


def test_every_class_is_listed() -> None:
    listed = {c for c, *_ in HIERARCHY} | {errors.RoverError}
    assert {getattr(errors, n) for n in errors.__all__} == listed


def test_refused_tcp_port() -> None:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    with pytest.raises(ConnectionError) as e:
        roverhat.Rover.connect_tcp(f"127.0.0.1:{port}")
    assert isinstance(e.value, roverhat.ConnectError)
    assert "rover sim --tcp" in e.value.hint


def test_missing_serial_port(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError) as e:
        roverhat.Rover.open_serial(str(tmp_path / "no-such-port"))
    assert isinstance(e.value, roverhat.PortNotFoundError)
    assert "check the cable" in e.value.hint


def test_silent_serial_port() -> None:
    # A pseudo-terminal nobody answers on.
    master, slave = os.openpty()
    try:
        rover = roverhat.Rover.open_serial(os.ttyname(slave), timeout=0.02, attempts=2)
        t0 = time.monotonic()
        with pytest.raises(TimeoutError) as e:
            rover.nop()
        assert time.monotonic() - t0 >= 0.035
        assert isinstance(e.value, roverhat.NoResponseError)
        assert e.value.command == 0x0016
        assert "115200" in e.value.hint
        assert rover.stats.timeouts == 2
        rover.close()
    finally:
        os.close(master)
        os.close(slave)


def test_inv_param_from_the_board() -> None:
    rover = roverhat.Twin(seed=1).rover()
    with pytest.raises(ValueError) as e:
        rover.send_raw(0x0003, bytes([150]))  # throttle 150 (D6)
    assert isinstance(e.value, roverhat.InvalidParamError)
    assert e.value.command == 0x0003 and e.value.exit_code == 1
    assert "INV_PARAM" in str(e.value)


def test_inv_cmd_from_the_board() -> None:
    rover = roverhat.Twin(seed=1).rover()
    with pytest.raises(roverhat.InvalidCommandError) as e:
        rover.send_raw(0x0042)
    assert e.value.command == 0x0042 and "INV_CMD" in str(e.value)


def test_busy_from_the_board() -> None:
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    rover.system_reset()
    with pytest.raises(roverhat.BusyError):
        rover.set_motor(1, 10)


@pytest.mark.parametrize(
    "call",
    [
        lambda r: r.set_motor(1, 150),
        lambda r: r.set_motor(5, 10),
        lambda r: r.set_motor(0, 10),
        lambda r: r.set_all((10, 10, 10)),
        lambda r: r.set_all((10, 10, 10, -101)),
        lambda r: r.run_for(-1.0, (10, 10, 10, 10)),
        lambda r: r.run_for(0.0, (10, 10, 10, 10)),
        lambda r: r.set_csa_gains((3, 3, 3, 4)),
        lambda r: r.set_csa_gains((3, 3, 3, -1)),
        lambda r: r.set_dead_zones(0, 0, 0, 70000),
        lambda r: r.send_raw(0x10000),
        lambda r: r.send_raw(0x0003, bytes(21)),
        lambda r: r.telemetry(period=float("inf")),
        lambda r: r.deadman(timeout=0),
    ],
)
def test_values_refused_before_sending(call) -> None:  # type: ignore[no-untyped-def]
    twin = roverhat.Twin(seed=1)
    rover = twin.rover()
    with pytest.raises(ValueError) as e:
        call(rover)
    assert isinstance(e.value, roverhat.InvalidValueError)
    assert e.value.exit_code == 2
    assert rover.stats.commands == 0  # nothing was sent


def test_link_lost_when_the_simulator_stops() -> None:
    s = Served(["--tcp", "127.0.0.1:0"])
    addr = s.wait_for("tcp")
    rover = roverhat.Rover.connect_tcp(addr)
    rover.nop()
    s.stop()
    with pytest.raises(ConnectionError) as e:
        for _ in range(5):
            rover.nop()
            time.sleep(0.05)
    assert isinstance(e.value, roverhat.LinkLostError)
    assert "reconnect" in e.value.hint


def test_closed_rover_is_a_usage_error() -> None:
    rover = roverhat.Twin().rover()
    rover.close()
    with pytest.raises(roverhat.UsageError) as e:
        rover.kill()
    assert not isinstance(e.value, ValueError)


def test_ctrl_c_ends_a_long_wait() -> None:
    # A child process waits 30 s on the dead-man guard; SIGINT ends it and
    # the `with` block kills the motors.
    code = (
        "import roverhat, sys\n"
        "sim = roverhat.Sim(seed=1)\n"
        "try:\n"
        "    with sim.rover() as r, r.deadman(timeout=0.25) as dm:\n"
        "        dm.drive((40, 40, 40, 40)); print('driving', flush=True); dm.hold(30.0)\n"
        "except KeyboardInterrupt:\n"
        "    print('stopped', sim.throttles, flush=True); sys.exit(0)\n"
        "sys.exit(1)\n"
    )
    import sys

    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "driving"
    time.sleep(0.2)
    t0 = time.monotonic()
    p.send_signal(2)
    out, _ = p.communicate(timeout=10)
    assert time.monotonic() - t0 < 2.0
    assert p.returncode == 0
    assert out.strip() == "stopped (0, 0, 0, 0)"


def test_ctrl_c_ends_a_long_step_of_the_twin() -> None:
    import sys

    code = (
        "import roverhat, sys\n"
        "twin = roverhat.Twin(seed=1)\n"
        "twin.rover().set_all((40, 40, 40, 40))\n"
        "print('stepping', flush=True)\n"
        "try:\n"
        "    twin.step(1e9)\n"
        "except KeyboardInterrupt:\n"
        "    print('stopped', twin.time_s < 1e9, flush=True); sys.exit(0)\n"
        "sys.exit(1)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "stepping"
    time.sleep(0.3)
    p.send_signal(2)
    out, _ = p.communicate(timeout=10)
    assert p.returncode == 0 and out.strip() == "stopped True"

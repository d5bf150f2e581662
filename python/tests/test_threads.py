"""Several threads share one rover; calls release the interpreter."""

from __future__ import annotations

import threading
import time
from typing import List

import roverhat

from conftest import Served


def hammer(rover: roverhat.Rover, n: int, errors: List[BaseException], motor: int) -> None:
    try:
        for i in range(n):
            rover.set_motor(motor, i % 100)
            rover.read_sensors()
    except BaseException as e:  # noqa: B902 - reported to the main thread
        errors.append(e)


def run_three(rover: roverhat.Rover, n: int) -> None:
    errors: List[BaseException] = []
    threads = [threading.Thread(target=hammer, args=(rover, n, errors, m)) for m in (1, 2, 3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not errors, errors
    s = rover.stats
    assert s.responses == 3 * n * 2
    assert s.commands == s.responses and s.timeouts == 0


def test_three_threads_on_a_sim() -> None:
    sim = roverhat.Sim(seed=1)
    rover = sim.rover()
    rover.set_telemetry(True)
    rover.reset_stats()
    run_three(rover, 100)
    assert sim.throttles[:3] == (99, 99, 99)


def test_three_threads_over_tcp(tcp_sim: Served) -> None:
    rover = roverhat.Rover.connect_tcp(tcp_sim.wait_for("tcp"), timeout=0.5)
    run_three(rover, 30)
    rover.close()


def test_waits_release_the_interpreter() -> None:
    # While one thread holds a dead-man guard for 0.3 s, another counts.
    sim = roverhat.Sim(seed=1)
    rover = sim.rover()
    ticks = 0
    done = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    with rover.deadman(timeout=0.25) as dm:
        dm.drive((20, 20, 20, 20))
        dm.hold(0.3)
    done.set()
    t.join()
    assert ticks > 10  # held the interpreter, it would be 0 or 1

#!/usr/bin/env python3
"""The roverhat Python package as a client of the RoverHatGen2 UART, for the
benchmark beside the pyserial peer (bench/pyserial_ping.py).

Sends NOP (0x0016) through `roverhat.Rover.nop()`, each command waiting for
its answer with the SDK's discipline (match by command id, checksum, retry
policy), over a serial port or TCP (`tcp:ADDR`, the simulator's
`rover sim --tcp ADDR`).

Prints one JSON object with the fields of pyserial_ping.py: count,
answered, lost, elapsed_s, commands_per_s, round trips (min, p50, p99, max,
ms, nearest rank, each measured around the `nop()` call) and the process's
own CPU time (user + system, getrusage) over the command loop alone, plus
cpu_per_command_us.

Usage: python_ping.py PORT [--count N] [--timeout SECONDS]

Against the same twin as the pyserial peer, rounds taking turns:

    cargo build --release -p roverhat-cli
    python3 -m venv venv && venv/bin/pip install . -r bench/requirements.txt
    target/release/rover sim --baud 115200 --pty-link /tmp/rover-pty --nvm :memory: &
    python3 bench/cpu_time.py py-cpu.json venv/bin/python bench/python_ping.py /tmp/rover-pty --count 1500
    python3 bench/cpu_time.py ps-cpu.json venv/bin/python bench/pyserial_ping.py /tmp/rover-pty --count 1500
    kill %1
"""

import argparse
import json
import math
import resource
import sys
import time

import roverhat


def percentile(sorted_values, q):
    """Nearest-rank percentile, as `rover ping` computes it."""
    if not sorted_values:
        return None
    rank = max(1, math.ceil(q * len(sorted_values)))
    return sorted_values[rank - 1]


def cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime, r.ru_stime


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("port", help="a serial port, or tcp:ADDR")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--timeout", type=float, default=0.05, help="seconds to wait for an answer")
    args = ap.parse_args()

    if args.port.startswith("tcp:"):
        rover = roverhat.Rover.connect_tcp(args.port[4:], timeout=args.timeout, attempts=1)
    else:
        rover = roverhat.Rover.open_serial(args.port, timeout=args.timeout, attempts=1)
    latencies = []
    lost = 0
    user0, sys0 = cpu_seconds()
    start = time.perf_counter()
    for _ in range(args.count):
        t0 = time.perf_counter()
        try:
            rover.nop()
        except roverhat.RoverError:
            lost += 1
            continue
        latencies.append(time.perf_counter() - t0)
    elapsed = time.perf_counter() - start
    user1, sys1 = cpu_seconds()
    rover.close()

    latencies.sort()
    ms = lambda v: None if v is None else round(v * 1e3, 4)  # noqa: E731
    cpu = (user1 - user0) + (sys1 - sys0)
    print(
        json.dumps(
            {
                "client": "roverhat " + roverhat.__version__ + " (Python)",
                "port": args.port,
                "count": args.count,
                "answered": len(latencies),
                "lost": lost,
                "elapsed_s": round(elapsed, 6),
                "commands_per_s": round(len(latencies) / elapsed, 3) if elapsed > 0 else 0.0,
                "min_ms": ms(latencies[0] if latencies else None),
                "p50_ms": ms(percentile(latencies, 0.5)),
                "p99_ms": ms(percentile(latencies, 0.99)),
                "max_ms": ms(latencies[-1] if latencies else None),
                "loop_user_s": round(user1 - user0, 6),
                "loop_sys_s": round(sys1 - sys0, 6),
                "cpu_per_command_us": round(cpu / args.count * 1e6, 1) if args.count else None,
            }
        )
    )
    return 0 if latencies else 3


if __name__ == "__main__":
    sys.exit(main())

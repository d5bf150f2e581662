#!/usr/bin/env python3
"""A plain pyserial client for the RoverHatGen2 UART, used as a peer benchmark.

It talks to the board the way the vendor's guide describes, with nothing
from this project: open the port at 115200 8N1, write a 27-byte NOP
command frame (0x0016), read exactly 39 bytes of response, check the
preamble, the command id echoed back, and the XOR checksum of bytes
4..=37 (decisions.md D1), and do that again, each command waiting for its
answer. A short or bad answer counts as lost and the input buffer is
flushed so the next command starts clean.

Prints one JSON object: count, answered, lost, elapsed_s, commands_per_s,
the round-trip times (min, p50, p99, max, in ms, nearest rank; from just
before the write to the 39th byte read) and the process's own CPU time
(user + system, from getrusage) over the command loop alone.

Usage: pyserial_ping.py PORT [--count N] [--timeout SECONDS] [--baud B]
"""

import argparse
import json
import math
import resource
import sys
import time

import serial

PREAMBLE = bytes([0xEF, 0xBE, 0xAD, 0xDE])
NOP = 0x0016
COMMAND_LEN = 27
RESPONSE_LEN = 39


def xor_crc(data):
    crc = 0
    for b in data:
        crc ^= b
    return crc


def command_frame(command_id, mailbox=bytes(20)):
    body = command_id.to_bytes(2, "little") + mailbox
    return PREAMBLE + body + bytes([xor_crc(body)])


def response_ok(resp, command_id):
    """Whether `resp` is a well-formed 39-byte answer to `command_id`."""
    return (
        len(resp) == RESPONSE_LEN
        and resp[:4] == PREAMBLE
        and int.from_bytes(resp[4:6], "little") == command_id
        and xor_crc(resp[4:38]) == resp[38]
    )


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
    ap.add_argument("port")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--timeout", type=float, default=0.05, help="seconds to wait for an answer")
    ap.add_argument("--baud", type=int, default=115200)
    args = ap.parse_args()

    frame = command_frame(NOP)
    assert len(frame) == COMMAND_LEN

    ser = serial.Serial(args.port, args.baud, timeout=args.timeout)
    ser.reset_input_buffer()
    latencies = []
    lost = 0
    user0, sys0 = cpu_seconds()
    start = time.perf_counter()
    for _ in range(args.count):
        t0 = time.perf_counter()
        ser.write(frame)
        resp = ser.read(RESPONSE_LEN)
        t1 = time.perf_counter()
        if response_ok(resp, NOP):
            latencies.append(t1 - t0)
        else:
            lost += 1
            ser.reset_input_buffer()
    elapsed = time.perf_counter() - start
    user1, sys1 = cpu_seconds()
    ser.close()

    latencies.sort()
    ms = lambda v: None if v is None else round(v * 1e3, 4)
    print(
        json.dumps(
            {
                "client": "pyserial " + serial.__version__,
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
            }
        )
    )
    return 0 if latencies else 3


if __name__ == "__main__":
    sys.exit(main())

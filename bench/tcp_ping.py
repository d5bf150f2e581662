#!/usr/bin/env python3
"""A plain socket client for the RoverHatGen2 UART behind a TCP bridge, used as a peer benchmark.

It talks to the board the way the vendor's guide describes, through a
serial-to-TCP bridge (ser2net, socat) and with nothing from this project
nor any package outside Python's standard library: connect, write a
27-byte NOP command frame (0x0016), read until 39 bytes of response have
arrived or the timeout runs out, check the preamble, the command id echoed
back, and the XOR checksum of bytes 4..=37 (decisions.md D1), and do that
again, each command waiting for its answer. A short or bad answer counts as
lost and waiting input is thrown away so the next command starts clean.

The socket is used as a first program would use it: no options set.
`--nodelay` sets TCP_NODELAY; `--quickack` (Linux) sets TCP_QUICKACK before
each recv, so this end does not delay its acknowledgements. `--tls-ca FILE`
speaks TLS (Python's ssl module) to a bridge whose certificate chains to
FILE, such as ser2net's TLS accepter.

Prints one JSON object: count, answered, lost, elapsed_s, commands_per_s
and the round-trip times (min, p50, p99, max, in ms, nearest rank; from
just before the send to the 39th byte received).

Usage: tcp_ping.py HOST:PORT [--count N] [--timeout SECONDS] [--nodelay] [--quickack]
                   [--tls-ca FILE]
"""

import argparse
import json
import math
import socket
import ssl
import sys
import time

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


def read_answer(sock, deadline, quickack):
    """Up to RESPONSE_LEN bytes, or fewer once `deadline` passes."""
    resp = b""
    while len(resp) < RESPONSE_LEN:
        left = deadline - time.perf_counter()
        if left <= 0:
            break
        sock.settimeout(left)
        if quickack:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_QUICKACK, 1)
        try:
            chunk = sock.recv(RESPONSE_LEN - len(resp))
        except (socket.timeout, ssl.SSLWantReadError):
            break
        if not chunk:
            raise ConnectionError("the bridge closed the connection")
        resp += chunk
    return resp


def drain(sock):
    sock.setblocking(False)
    try:
        while sock.recv(4096):
            pass
    except (BlockingIOError, ssl.SSLWantReadError):
        pass
    finally:
        sock.setblocking(True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("addr", help="HOST:PORT of the bridge")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--timeout", type=float, default=0.5, help="seconds to wait for an answer")
    ap.add_argument("--nodelay", action="store_true", help="set TCP_NODELAY")
    ap.add_argument("--quickack", action="store_true", help="set TCP_QUICKACK before each recv")
    ap.add_argument("--tls-ca", metavar="FILE", help="speak TLS, trusting the CA certificates in FILE")
    args = ap.parse_args()
    if args.quickack and not hasattr(socket, "TCP_QUICKACK"):
        print("TCP_QUICKACK is not available on this system", file=sys.stderr)
        return 2

    host, _, port = args.addr.rpartition(":")
    frame = command_frame(NOP)
    assert len(frame) == COMMAND_LEN

    sock = socket.create_connection((host, int(port)), timeout=2.0)
    if args.nodelay:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    if args.tls_ca:
        context = ssl.create_default_context(cafile=args.tls_ca)
        sock = context.wrap_socket(sock, server_hostname=host)
    latencies = []
    lost = 0
    start = time.perf_counter()
    for _ in range(args.count):
        t0 = time.perf_counter()
        sock.sendall(frame)
        resp = read_answer(sock, t0 + args.timeout, args.quickack)
        t1 = time.perf_counter()
        if response_ok(resp, NOP):
            latencies.append(t1 - t0)
        else:
            lost += 1
            drain(sock)
    elapsed = time.perf_counter() - start
    sock.close()

    latencies.sort()
    ms = lambda v: None if v is None else round(v * 1e3, 4)
    options = [
        o
        for o, on in (("nodelay", args.nodelay), ("quickack", args.quickack), ("tls", args.tls_ca))
        if on
    ]
    print(
        json.dumps(
            {
                "client": "python socket" + ("".join(" +" + o for o in options)),
                "addr": args.addr,
                "count": args.count,
                "answered": len(latencies),
                "lost": lost,
                "elapsed_s": round(elapsed, 6),
                "commands_per_s": round(len(latencies) / elapsed, 3) if elapsed > 0 else 0.0,
                "min_ms": ms(latencies[0] if latencies else None),
                "p50_ms": ms(percentile(latencies, 0.5)),
                "p99_ms": ms(percentile(latencies, 0.99)),
                "max_ms": ms(latencies[-1] if latencies else None),
            }
        )
    )
    return 0 if latencies else 3


if __name__ == "__main__":
    sys.exit(main())

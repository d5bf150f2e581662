"""The least a request/response costs on a serial port: for each NOP, one
write, one select and one read (more reads only when the answer comes in
pieces), with Python's os calls and no serial library.

    python3 bench/raw_ping.py /tmp/rover-pty 10000

against `rover sim --pty-link /tmp/rover-pty --nvm :memory:` (unpaced).
Prints how many answers came and the process's user and system CPU per
command over the loop; the system time is the floor of any client's.
"""

import os
import resource
import select
import sys
import time
import tty

PREAMBLE = bytes([0xEF, 0xBE, 0xAD, 0xDE])
NOP = 0x0016
RESPONSE_LEN = 39


def nop_frame():
    body = NOP.to_bytes(2, "little") + bytes(20)
    crc = 0
    for b in body:
        crc ^= b
    return PREAMBLE + body + bytes([crc])


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: raw_ping.py PORT COUNT")
    path, count = sys.argv[1], int(sys.argv[2])
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    frame = nop_frame()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.monotonic()
    answered = 0
    for _ in range(count):
        os.write(fd, frame)
        got = b""
        while len(got) < RESPONSE_LEN:
            ready, _, _ = select.select([fd], [], [], 0.2)
            if not ready:
                break
            got += os.read(fd, RESPONSE_LEN - len(got))
        answered += got[:4] == PREAMBLE and len(got) == RESPONSE_LEN
    elapsed = time.monotonic() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    user = (r1.ru_utime - r0.ru_utime) / count * 1e6
    system = (r1.ru_stime - r0.ru_stime) / count * 1e6
    print(
        f"answered {answered}/{count} in {elapsed:.3f} s; "
        f"user {user:.1f} us, system {system:.1f} us a command"
    )
    os.close(fd)


if __name__ == "__main__":
    main()

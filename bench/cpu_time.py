#!/usr/bin/env python3
"""Runs a command and reports the CPU time of that one process.

Usage: cpu_time.py OUT.json COMMAND [ARG...]

The command's standard output and error pass through unchanged. When it
exits, OUT.json gets {"user_s", "sys_s", "wall_s", "status"}: user and
system time of the child alone (os.wait4's resource usage, microsecond
resolution; no grandchildren, nothing of this wrapper), and its wall time.
Exits with the command's status.
"""

import json
import os
import sys
import time


def main():
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    out, argv = sys.argv[1], sys.argv[2:]
    start = time.perf_counter()
    pid = os.fork()
    if pid == 0:
        try:
            os.execvp(argv[0], argv)
        finally:
            os._exit(127)
    _, status, ru = os.wait4(pid, 0)
    wall = time.perf_counter() - start
    code = os.waitstatus_to_exitcode(status)
    with open(out, "w") as f:
        json.dump(
            {"user_s": ru.ru_utime, "sys_s": ru.ru_stime, "wall_s": round(wall, 6), "status": code},
            f,
        )
        f.write("\n")
    return code if code >= 0 else 128 - code


if __name__ == "__main__":
    sys.exit(main())

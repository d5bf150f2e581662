"""Fixtures: the `rover` binary serving the twin on TCP and on a
pseudo-terminal, in a subprocess."""

from __future__ import annotations

import os
import queue
import shutil
import subprocess
import threading
import time
from pathlib import Path
from typing import Dict, Iterator, List

import pytest

ROOT = Path(__file__).resolve().parents[2]


def rover_binary() -> str:
    """The `rover` command: $ROVERHAT_ROVER_BIN, else the newest build in
    target/, else the one on PATH. A missing binary fails the test: build
    it with `cargo build -p roverhat-cli`."""
    env = os.environ.get("ROVERHAT_ROVER_BIN")
    if env:
        return env
    built = [ROOT / "target" / p / "rover" for p in ("release", "debug")]
    built = [p for p in built if p.exists()]
    if built:
        return str(max(built, key=lambda p: p.stat().st_mtime))
    on_path = shutil.which("rover")
    if on_path:
        return on_path
    pytest.fail("no `rover` binary: run `cargo build -p roverhat-cli` (or set ROVERHAT_ROVER_BIN)")


class Served:
    """A `rover sim` process and the lines of its banner."""

    def __init__(self, args: List[str]) -> None:
        self.proc = subprocess.Popen(
            [rover_binary(), "sim", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: "queue.Queue[str]" = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.banner: Dict[str, str] = {}

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def wait_for(self, key: str, timeout: float = 20.0) -> str:
        end = time.monotonic() + timeout
        while key not in self.banner:
            left = end - time.monotonic()
            try:
                line = self.lines.get(timeout=max(left, 0.01))
            except queue.Empty:
                self.stop()
                err = self.proc.stderr.read() if self.proc.stderr else ""
                pytest.fail(f"`rover sim` printed no {key!r} line: {err}")
            if ":" in line:
                k, v = line.split(":", 1)
                self.banner[k.strip()] = v.strip()
        return self.banner[key]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def tcp_sim() -> Iterator[Served]:
    """`rover sim --tcp 127.0.0.1:0`; `.wait_for("tcp")` is its address."""
    s = Served(["--tcp", "127.0.0.1:0"])
    s.wait_for("tcp")
    yield s
    s.stop()


@pytest.fixture
def pty_sim(tmp_path: Path) -> Iterator[Path]:
    """`rover sim --baud 115200 --pty-link PATH`: the twin behind a
    pseudo-terminal, paced as the wire would be."""
    link = tmp_path / "rover"
    s = Served(["--baud", "115200", "--pty-link", str(link)])
    s.wait_for("pty-link")
    yield link
    s.stop()

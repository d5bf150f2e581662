"""The real serial transport, over the twin's pseudo-terminal
(`rover sim --pty-link PATH`)."""

from __future__ import annotations

from pathlib import Path

import roverhat


def test_serial_commands(pty_sim: Path) -> None:
    with roverhat.Rover.open_serial(str(pty_sim), baud=115200, timeout=0.5) as rover:
        assert "serial" in rover.link
        rover.set_telemetry(True)
        rover.set_all((25, 25, 25, 25))
        r = rover.read_sensors()
        assert abs(r.accel_mps2[2] - 9.8) < 0.5
        # 115200 baud: a command (27 bytes) and its answer (39 bytes) take
        # 5.73 ms on the wire (D23).
        assert rover.nop().latency_s > 0.005
        for i, r in enumerate(rover.telemetry(period=0.01)):
            assert not r.is_blank
            if i == 3:
                break
        with rover.deadman(timeout=0.25) as dm:
            dm.drive((30, 30, 30, 30))
            dm.hold(0.3)
        s = rover.stats
        assert s.timeouts == 0 and s.crc_drops == 0
    assert rover.closed

"""The same calls for asyncio.

Each coroutine runs the blocking call in a worker thread
(:func:`asyncio.to_thread`), where it releases the interpreter while it
waits on the link; the event loop keeps running. Nothing here starts an
event loop of its own::

    import asyncio
    import roverhat
    from roverhat import aio

    async def main() -> None:
        async with aio.Rover(roverhat.Twin(seed=1).rover()) as rover:
            await rover.set_all((40, 40, 40, 40))
            async for reading in rover.telemetry(period=0.05):
                print(reading.accel_mps2)
                break

    asyncio.run(main())
"""

from __future__ import annotations

import asyncio
from types import TracebackType
from typing import AsyncIterator, Optional, Sequence, Type

from . import _roverhat
from ._roverhat import Reading, Reply, Stats

__all__ = ["DeadMan", "Rover"]


class DeadMan:
    """:class:`roverhat.DeadMan` for asyncio; from :meth:`Rover.deadman`."""

    def __init__(self, guard: _roverhat.DeadMan) -> None:
        self.sync = guard

    async def drive(self, throttles_percent: Sequence[int]) -> Reply:
        return await asyncio.to_thread(self.sync.drive, tuple(throttles_percent))

    async def refresh(self) -> Reply:
        return await asyncio.to_thread(self.sync.refresh)

    async def hold(self, seconds: float) -> None:
        await asyncio.to_thread(self.sync.hold, seconds)

    async def stop(self) -> Reply:
        return await asyncio.to_thread(self.sync.stop)

    async def close(self) -> None:
        await asyncio.to_thread(self.sync.close)

    async def __aenter__(self) -> DeadMan:
        return self

    async def __aexit__(
        self,
        exc_type: Optional[Type[BaseException]],
        exc: Optional[BaseException],
        tb: Optional[TracebackType],
    ) -> bool:
        return await asyncio.to_thread(self.sync.__exit__, exc_type, exc, tb)


class Rover:
    """:class:`roverhat.Rover` for asyncio: wrap one, or open one with
    :meth:`open_serial` / :meth:`connect_tcp`. ``async with`` kills the
    motors and closes the link however the block is left."""

    def __init__(self, rover: _roverhat.Rover) -> None:
        self.sync = rover

    @classmethod
    async def open_serial(
        cls, path: str, baud: int = 115200, timeout: float = 0.05, attempts: int = 3
    ) -> Rover:
        return cls(
            await asyncio.to_thread(_roverhat.Rover.open_serial, path, baud, timeout, attempts)
        )

    @classmethod
    async def connect_tcp(cls, addr: str, timeout: float = 0.05, attempts: int = 3) -> Rover:
        return cls(await asyncio.to_thread(_roverhat.Rover.connect_tcp, addr, timeout, attempts))

    async def set_motor(self, motor: int, throttle_percent: int) -> Reply:
        return await asyncio.to_thread(self.sync.set_motor, motor, throttle_percent)

    async def set_all(self, throttles_percent: Sequence[int]) -> Reply:
        return await asyncio.to_thread(self.sync.set_all, tuple(throttles_percent))

    async def run_for(
        self, seconds: float, throttles_percent: Sequence[int], wait: bool = True
    ) -> Reply:
        return await asyncio.to_thread(
            self.sync.run_for, seconds, tuple(throttles_percent), wait
        )

    async def kill(self) -> Reply:
        return await asyncio.to_thread(self.sync.kill)

    async def nop(self) -> Reply:
        return await asyncio.to_thread(self.sync.nop)

    async def system_reset(self) -> Reply:
        return await asyncio.to_thread(self.sync.system_reset)

    async def set_telemetry(self, on: bool) -> Reply:
        return await asyncio.to_thread(self.sync.set_telemetry, on)

    async def set_peripheral(self, name: str, on: bool) -> Reply:
        return await asyncio.to_thread(self.sync.set_peripheral, name, on)

    async def set_dead_zones(
        self, left_x: int, left_y: int, right_x: int, right_y: int
    ) -> Reply:
        return await asyncio.to_thread(
            self.sync.set_dead_zones, left_x, left_y, right_x, right_y
        )

    async def set_csa_gains(self, codes: Sequence[int]) -> Reply:
        return await asyncio.to_thread(self.sync.set_csa_gains, tuple(codes))

    async def send_raw(self, command: int, mailbox: Optional[bytes] = None) -> Reply:
        return await asyncio.to_thread(self.sync.send_raw, command, mailbox)

    async def read_sensors(self) -> Reading:
        return await asyncio.to_thread(self.sync.read_sensors)

    async def telemetry(self, period: float = 0.05) -> AsyncIterator[Reading]:
        """Turns telemetry on and yields a reading per period, for as long
        as the ``async for`` runs."""
        stream = await asyncio.to_thread(self.sync.telemetry, period)
        while True:
            yield await asyncio.to_thread(next, stream)

    @property
    def stats(self) -> Stats:
        return self.sync.stats

    def reset_stats(self) -> None:
        self.sync.reset_stats()

    def deadman(self, timeout: float = 0.25) -> DeadMan:
        return DeadMan(self.sync.deadman(timeout))

    @property
    def link(self) -> str:
        return self.sync.link

    @property
    def closed(self) -> bool:
        return self.sync.closed

    async def close(self) -> None:
        await asyncio.to_thread(self.sync.close)

    async def __aenter__(self) -> Rover:
        return self

    async def __aexit__(
        self,
        exc_type: Optional[Type[BaseException]],
        exc: Optional[BaseException],
        tb: Optional[TracebackType],
    ) -> bool:
        return await asyncio.to_thread(self.sync.__exit__, exc_type, exc, tb)

"""The asyncio facade."""

from __future__ import annotations

import asyncio
import time

import pytest

import roverhat
from roverhat import aio

from conftest import Served


def test_async_with_and_every_call() -> None:
    twin = roverhat.Twin(seed=1)

    async def main() -> None:
        async with aio.Rover(twin.rover()) as rover:
            assert (await rover.set_motor(1, 20)).command == 0x0003
            assert (await rover.set_all([30, 30, 30, 30])).command == 0x0013
            assert twin.throttles == (30, 30, 30, 30)
            await rover.run_for(0.2, (10, 10, 10, 10))
            assert twin.throttles == (0, 0, 0, 0)
            await rover.kill()
            await rover.nop()
            await rover.set_telemetry(True)
            r = await rover.read_sensors()
            assert not r.is_blank
            await rover.set_dead_zones(20, 20, 20, 20)
            with pytest.raises(roverhat.InvalidCommandError):
                await rover.send_raw(0x0042)
            n = 0
            async for r in rover.telemetry(period=0.1):
                n += 1
                if n == 3:
                    break
            async with rover.deadman(timeout=0.25) as dm:
                await dm.drive((40, 40, 40, 40))
                await dm.hold(0.5)
                await dm.refresh()
                assert twin.throttles == (40, 40, 40, 40)
            assert twin.throttles == (0, 0, 0, 0)
            await rover.set_peripheral("modi", True)
            twin.step(0.6)
            await rover.set_csa_gains((3, 3, 3, 3))
            twin.step(0.6)
            await rover.system_reset()
            assert rover.stats.commands > 10
            rover.reset_stats()
            assert "twin" in rover.link and not rover.closed
        assert rover.closed

    asyncio.run(main())


def test_exception_in_async_with_kills() -> None:
    sim = roverhat.Sim(seed=1)

    async def main() -> None:
        async with aio.Rover(sim.rover()) as rover:
            await rover.set_all((50, 50, 50, 50))
            raise KeyError("boom")

    with pytest.raises(KeyError):
        asyncio.run(main())
    assert sim.throttles == (0, 0, 0, 0)


def test_the_loop_runs_while_a_command_waits() -> None:
    # A silent link: each attempt waits its timeout in a worker thread while
    # another task keeps ticking.
    import os

    master, slave = os.openpty()

    async def main() -> int:
        rover = await aio.Rover.open_serial(os.ttyname(slave), timeout=0.05, attempts=4)
        ticks = 0

        async def tick() -> None:
            nonlocal ticks
            while True:
                ticks += 1
                await asyncio.sleep(0.005)

        t = asyncio.ensure_future(tick())
        with pytest.raises(TimeoutError):
            await rover.nop()
        t.cancel()
        await rover.close()
        return ticks

    try:
        assert asyncio.run(main()) > 5
    finally:
        os.close(master)
        os.close(slave)


def test_connect_tcp(tcp_sim: Served) -> None:
    async def main() -> None:
        async with await aio.Rover.connect_tcp(tcp_sim.wait_for("tcp")) as rover:
            t0 = time.monotonic()
            await asyncio.gather(*(rover.nop() for _ in range(20)))
            assert rover.stats.responses == 20
            assert time.monotonic() - t0 < 10

    asyncio.run(main())

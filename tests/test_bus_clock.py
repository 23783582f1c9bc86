"""Virtual clock: fast, exact, deterministic; real I/O still served."""
import asyncio
import socket
import time

import pytest

from bus.clock import VirtualEventLoop, VirtualEventLoopPolicy, is_virtual, run_virtual


def test_one_hour_of_timers_in_well_under_a_second():
    fired = []

    async def ticker(name, period, until):
        loop = asyncio.get_running_loop()
        while loop.time() < until:
            await asyncio.sleep(period)
            fired.append((round(loop.time(), 9), name))

    async def main():
        loop = asyncio.get_running_loop()
        assert is_virtual(loop)
        await asyncio.gather(ticker("a", 1.0, 3600), ticker("b", 0.5, 3600),
                             ticker("c", 7.0, 3600))
        return loop.time()

    t = time.perf_counter()
    end = run_virtual(main())
    wall = time.perf_counter() - t
    assert wall < 1.0
    assert end == pytest.approx(3605.0, abs=1e-6)  # c's last sleep ends at 515*7
    assert len(fired) == 3600 + 7200 + 515
    assert fired == sorted(fired, key=lambda x: x[0])  # time never goes backwards
    first = list(fired)
    fired.clear()
    run_virtual(main())
    assert fired == first  # same order, run after run


def test_exact_times_and_same_time_order():
    async def main():
        loop = asyncio.get_running_loop()
        order = []
        for i in range(5):
            loop.call_at(10.0, order.append, i)  # same time: FIFO
        loop.call_at(5.0, order.append, "early")
        await asyncio.sleep(20)
        return order, loop.time()

    order, t = run_virtual(main(), start=0.0)
    assert order == ["early", 0, 1, 2, 3, 4] and t == 20.0


def test_start_time_and_no_real_sleep():
    async def main():
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await asyncio.sleep(86400 * 3)  # beyond the selector's 24 h cap
        return t0, loop.time()

    w = time.perf_counter()
    t0, t1 = run_virtual(main(), start=1000.0)
    assert t0 == 1000.0 and t1 == 1000.0 + 86400 * 3
    assert time.perf_counter() - w < 0.5


def test_wait_for_timeout_on_virtual_time():
    async def main():
        fut = asyncio.get_running_loop().create_future()
        with pytest.raises(asyncio.TimeoutError):
            await asyncio.wait_for(fut, 30)
        return asyncio.get_running_loop().time()

    assert run_virtual(main()) == pytest.approx(30.0)


def test_real_fd_io_still_served():
    a, b = socket.socketpair()
    a.setblocking(False)
    b.setblocking(False)

    async def main():
        loop = asyncio.get_running_loop()
        got = loop.create_future()
        loop.add_reader(b.fileno(), lambda: got.set_result(b.recv(10)) if not got.done() else None)
        a.send(b"hi")
        data = await asyncio.wait_for(got, 5)
        loop.remove_reader(b.fileno())
        return data

    try:
        assert run_virtual(main()) == b"hi"
    finally:
        a.close()
        b.close()


def test_policy_creates_virtual_loops():
    loop = VirtualEventLoopPolicy(start=5.0).new_event_loop()
    try:
        assert isinstance(loop, VirtualEventLoop) and loop.time() == 5.0
        loop.run_until_complete(asyncio.sleep(100))
        assert loop.time() == 105.0
    finally:
        loop.close()

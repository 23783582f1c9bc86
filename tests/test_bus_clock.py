"""Virtual clock: fast, exact, deterministic; real I/O still served."""
import asyncio
import selectors
import socket

import pytest

from bus.clock import VirtualEventLoop, VirtualEventLoopPolicy, is_virtual, run_virtual


class _RecordingSelector(selectors.DefaultSelector):
    """The real selector under the virtual loop, recording every timeout it was asked to wait."""

    def __init__(self):
        super().__init__()
        self.timeouts: list = []

    def select(self, timeout=None):
        self.timeouts.append(timeout)
        return super().select(timeout)


def _run_recorded(main, start=0.0):
    """``run_virtual``, and how the loop used its selector: (result, timeouts, jumps)."""
    sel = _RecordingSelector()
    loops = []

    def factory():
        loops.append(VirtualEventLoop(start, selector=sel))
        return loops[0]
    with asyncio.Runner(loop_factory=factory) as runner:
        out = runner.run(main)
    return out, sel.timeouts, loops[0].jumps


def test_one_hour_of_timers_without_real_waiting():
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

    end, timeouts, jumps = _run_recorded(main())
    # the clock jumped once to every distinct instant (b's 7,200 half seconds, which a's and
    # c's times fall on, and c's last at 3605 s); the real selector was polled, never waited
    assert set(timeouts) == {0} and jumps == 7201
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

    (t0, t1), timeouts, jumps = _run_recorded(main(), start=1000.0)
    assert t0 == 1000.0 and t1 == 1000.0 + 86400 * 3
    assert set(timeouts) == {0} and jumps == 1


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

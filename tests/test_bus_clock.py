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
    # c's times fall on, and c's last at 3605 s); the real selector was polled (the loop's own
    # wake-up pipe, every 256 iterations), never waited
    assert set(timeouts) == {0} and jumps == 7201
    assert 7201 // 256 <= len(timeouts) <= 2 * (3600 + 7200 + 515) // 256 + 1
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
    assert set(timeouts) <= {0} and jumps == 1  # never waited for real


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


def test_a_registered_fd_is_polled_every_iteration():
    """While the program has a file descriptor of its own on the loop, every iteration polls
    the selector (without waiting: timers are pending); without one, only the loop's wake-up
    pipe is drained, every 256 iterations."""
    a, b = socket.socketpair()

    async def ticks(k):
        for _ in range(k):
            await asyncio.sleep(1.0)

    async def main(with_fd):
        loop = asyncio.get_running_loop()
        if with_fd:
            loop.add_reader(b.fileno(), lambda: None)
        await ticks(600)
        if with_fd:
            loop.remove_reader(b.fileno())

    try:
        _, with_fd, jumps = _run_recorded(main(True))
        _, without, jumps2 = _run_recorded(main(False))
    finally:
        a.close()
        b.close()
    assert jumps == jumps2 == 600
    assert set(with_fd) == set(without) == {0}
    assert len(with_fd) >= 1200  # at least the sleep's and the wake-up's iteration per tick
    assert 1200 // 256 <= len(without) <= 1300 // 256 + 1


def test_call_soon_threadsafe_from_a_thread_runs_on_virtual_time():
    import threading

    async def main():
        loop = asyncio.get_running_loop()
        got = loop.create_future()
        t = threading.Thread(target=loop.call_soon_threadsafe, args=(got.set_result, "hi"))
        t.start()
        t.join()
        return await got, loop.time()

    assert run_virtual(main(), start=3.0) == ("hi", 3.0)


def test_a_raising_callback_goes_to_the_exception_handler():
    seen = []

    def boom(x):
        raise ValueError(x)

    async def main():
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(lambda _loop, ctx: seen.append(ctx))
        t0 = loop.time()
        loop.call_at(t0 + 0.01, boom, 7)
        h = loop.call_at(t0 + 0.02, boom, 8)
        h.cancel()
        loop.call_soon(boom, 9)
        await asyncio.sleep(0.05)
        return loop.time() - t0

    assert run_virtual(main()) == 0.05
    assert [str(c["exception"]) for c in seen] == ["9", "7"]
    assert isinstance(seen[1]["handle"], asyncio.TimerHandle)
    virtual = [c["message"] for c in seen]
    assert "boom(7)" in virtual[1]
    seen.clear()
    asyncio.run(main())  # the stock loop says the same
    assert [c["message"] for c in seen] == virtual


def test_many_cancelled_timers_are_dropped_and_order_kept():
    """More than half of the timers cancelled: the heap is rebuilt without them (as the stock
    loop does); the rest still fire in time order, equal times first-in first-out."""
    async def main():
        loop = asyncio.get_running_loop()
        fired = []
        hs = [loop.call_at(1.0 + (i % 7), fired.append, i) for i in range(1000)]
        for h in hs[::3] + hs[1::3]:
            h.cancel()
        await asyncio.sleep(0)
        left = len(loop._scheduled)
        await asyncio.sleep(10)
        return fired, left

    fired, left = run_virtual(main())
    keep = list(range(2, 1000, 3))
    assert fired == sorted(keep, key=lambda i: (i % 7, i))
    assert left == len(keep)  # the cancelled ones are gone


def test_the_same_code_runs_on_the_stock_loop_in_the_same_order():
    async def main():
        loop = asyncio.get_running_loop()
        order = []
        t0 = loop.time()
        for i in range(20):
            loop.call_at(t0 + 0.001 * (i % 4), order.append, i)
        await asyncio.sleep(0.01)
        return order

    want = sorted(range(20), key=lambda i: (i % 4, i))
    assert run_virtual(main()) == want
    # the stock loop keeps the time order (its heap does not promise FIFO at equal times)
    got = asyncio.run(main())
    assert sorted(got, key=lambda i: i % 4) == got and sorted(got) == list(range(20))


def test_the_result_is_not_formatted_on_the_way_out():
    """asyncio.Runner's SIGINT check formats the finished task with its result; run_virtual's
    result (a simulation's report) is never formatted."""
    shown = []

    class Report:
        def __repr__(self):
            shown.append(1)
            return "Report()"

    async def main():
        return {"_structure": Report()}

    out = run_virtual(main())
    assert isinstance(out["_structure"], Report) and shown == []

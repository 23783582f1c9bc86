"""The virtual loop's own iteration changes nothing a simulation does.

``StockIterationLoop`` is virtual time on the stock selector loop's own ``_run_once``: its
timers are handles on the stock heap (first-in first-out at equal times, as the virtual loop
promises) and its selector jumps the clock whenever the stock iteration would wait. A whole
fold (faults included) on it and on :class:`bus.clock.VirtualEventLoop` gives the same frames at
the same times and the same report.
"""
from __future__ import annotations

import asyncio
import heapq
import itertools

from bus.clock import _FifoTimerHandle
from chainfold.sim import public_report, simulate_async
from chainfold.sim.plans import strip_plan


class _JumpingSelector:
    def __init__(self, sel, loop):
        self._sel, self._loop = sel, loop

    def select(self, timeout=None):
        events = self._sel.select(0)
        if events or timeout == 0:
            return events
        if timeout is None:
            return self._sel.select(None)
        loop = self._loop
        loop.vtime = max(loop.vtime, loop._scheduled[0]._when)
        return []

    def __getattr__(self, name):
        return getattr(self._sel, name)


class StockIterationLoop(asyncio.SelectorEventLoop):
    def __init__(self):
        super().__init__()
        self.vtime = 0.0
        self._seq = itertools.count()
        self._selector = _JumpingSelector(self._selector, self)

    def time(self):
        return self.vtime

    def call_at(self, when, callback, *args, context=None):
        h = _FifoTimerHandle(next(self._seq), when, callback, args, self, context)
        heapq.heappush(self._scheduled, h)
        return h


def _fold(loop_factory, tmp_path, name, faults):
    log = tmp_path / f"{name}.log"
    with asyncio.Runner(loop_factory=loop_factory) as runner:
        rep = runner.run(simulate_async(strip_plan(6), seed=4, log=str(log), faults=faults,
                                        log_epoch=1e9))
    rep = public_report(rep)
    rep.pop("wall_time_s")
    rep.pop("log")
    return rep, log.read_text()


def test_a_fold_on_the_stock_iteration_is_the_same(tmp_path):
    from bus.clock import VirtualEventLoop
    for faults in (None, "loss=0.1,dup=0.05,node=9:reboot@1.5"):
        stock, stock_log = _fold(StockIterationLoop, tmp_path, "stock", faults)
        ours, our_log = _fold(VirtualEventLoop, tmp_path, "ours", faults)
        assert stock["ok"] and stock["links"] == 25
        assert our_log == stock_log and len(our_log.splitlines()) > 40
        assert ours == stock

"""Virtual (fast-forward) time for asyncio: whole simulations, not only tests.

:class:`VirtualEventLoop` is a selector event loop whose ``time()`` is a virtual clock. When
nothing is ready to run, instead of sleeping until the next timer, it jumps the clock to that
timer. Timers therefore fire in exactly the order and at exactly the times they would in real
time, with no real sleeping: one hour of simulated timers runs in milliseconds. Deterministic:
same program, same order.

    from bus.clock import run_virtual
    result = run_virtual(main())              # like asyncio.run, on virtual time

It is the stock selector loop with its own iteration (``_run_once``) and timers: the timer heap
holds ``(when, seq, handle)`` tuples (compared in C; equal times first-in first-out), a timer
handle is filled in without the generic constructor chain, and a callback runs without a call
of its own. Real I/O still works: while a file descriptor of the program's is registered, it is
polled every iteration, and when no timer is pending the loop blocks on the selector for real;
the loop's own wake-up pipe (``call_soon_threadsafe``) is drained every 256 iterations (a
callback another thread hands over is in the ready queue at once: the pipe only wakes a blocked
loop). Anything driven by another thread or process does not hold the virtual clock back: use it
for in-process simulations (bus.simbus), not with threads (see docs/protocol.md on python-can
and virtual time).
"""
from __future__ import annotations

import asyncio
import collections
import contextvars
import heapq
import itertools
import selectors
import time as _time
from asyncio import format_helpers
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

T = TypeVar("T")

_copy_context = contextvars.copy_context
_heappush = heapq.heappush
_heappop = heapq.heappop

#: as BaseEventLoop: with more timers than this, of which more than the fraction below are
#: cancelled, the heap is rebuilt without them
_MIN_SCHEDULED_TIMER_HANDLES = 100
_MIN_CANCELLED_TIMER_HANDLES_FRACTION = 0.5
#: the loop's own wake-up pipe is drained every this many iterations (a power of two)
_SELF_PIPE_EVERY = 256


class _FifoTimerHandle(asyncio.TimerHandle):
    """A timer of :class:`VirtualEventLoop`: its heap entry ``(when, seq, self)`` orders it;
    equal-time timers fire first-in first-out."""

    __slots__ = ("_seq",)

    def __init__(self, seq, when, callback, args, loop, context=None):
        if loop._debug:  # the generic chain: it records where the timer was made
            super().__init__(when, callback, args, loop, context)
        else:
            self._context = context if context is not None else _copy_context()
            self._loop = loop
            self._callback = callback
            self._args = args
            self._cancelled = False
            self._repr = None
            self._source_traceback = None
            self._when = when
        self._scheduled = True
        self._seq = seq

    # the heap orders tuples, never handles; these order handles as their entries are ordered
    def __lt__(self, other):
        if self._when == other._when:
            return self._seq < getattr(other, "_seq", 0)
        return self._when < other._when

    def __le__(self, other):
        return not other < self

    def __gt__(self, other):
        return other < self

    def __ge__(self, other):
        return not self < other

    def __eq__(self, other):
        return self is other

    __hash__ = asyncio.TimerHandle.__hash__


class VirtualEventLoop(asyncio.SelectorEventLoop):
    """Selector event loop on a fast-forward virtual clock starting at ``start`` seconds.

    Timers due at the same time fire in the order they were scheduled (FIFO), unlike the
    stock loop whose heap does not keep that order. ``jumps`` counts the clock's jumps to a
    timer; ``polls`` the selector polls.
    """

    # the stock loop's own attributes that the iteration below uses (not in typeshed)
    _ready: collections.deque
    _scheduled: list
    _stopping: bool
    _debug: bool
    _clock_resolution: float
    _timer_cancelled_count: int
    _internal_fds: int
    _selector: selectors.BaseSelector
    _process_events: Callable[[list], None]
    _current_handle: Any

    def __init__(self, start: float = 0.0, selector: selectors.BaseSelector | None = None):
        super().__init__(selector)
        self._vtime = float(start)
        self._timer_seq = itertools.count()
        self.jumps = 0
        self.polls = 0
        self._iteration = 0
        # the registered fds, live (the stock selectors' own dict: no call to count them)
        sel = self._selector
        fds = getattr(sel, "_fd_to_key", None)
        self._fd_map = fds if isinstance(fds, dict) else sel.get_map()
        self._wall_start = _time.perf_counter()

    def time(self) -> float:
        return self._vtime

    def call_at(self, when, callback, *args, context=None):
        if when is None:
            raise TypeError("when cannot be None")
        if self._closed:
            raise RuntimeError("Event loop is closed")
        if self._debug:
            self._check_thread()
            self._check_callback(callback, "call_at")
        seq = next(self._timer_seq)
        timer = _FifoTimerHandle(seq, when, callback, args, self, context)
        if timer._source_traceback:
            del timer._source_traceback[-1]
        _heappush(self._scheduled, (when, seq, timer))
        return timer

    def _poll(self, timeout: float | None) -> None:
        self.polls += 1
        self._process_events(self._selector.select(timeout))

    def _run_once(self) -> None:
        """One iteration, as BaseEventLoop's: drop cancelled timers, poll the selector (see
        the module docstring), move the timers due now to the ready queue, run what was ready.
        With nothing ready the clock jumps to the next timer first."""
        sched = self._scheduled
        n = len(sched)
        if (n > _MIN_SCHEDULED_TIMER_HANDLES and
                self._timer_cancelled_count / n > _MIN_CANCELLED_TIMER_HANDLES_FRACTION):
            keep = []
            for e in sched:
                if e[2]._cancelled:
                    e[2]._scheduled = False
                else:
                    keep.append(e)
            heapq.heapify(keep)
            self._scheduled = sched = keep
            self._timer_cancelled_count = 0
        else:
            while sched and sched[0][2]._cancelled:
                self._timer_cancelled_count -= 1
                _heappop(sched)[2]._scheduled = False
        ready = self._ready
        self._iteration += 1
        if ready or self._stopping:
            if len(self._fd_map) > self._internal_fds or \
                    not self._iteration % _SELF_PIPE_EVERY:
                self._poll(0)
        elif sched:
            if len(self._fd_map) > self._internal_fds:
                self._poll(0)
            elif not self._iteration % _SELF_PIPE_EVERY:
                self._poll(0)
            if not ready:  # nothing came in: the clock jumps to the next timer
                when = sched[0][0]
                if when > self._vtime:
                    self._vtime = when
                    self.jumps += 1
        else:  # no timers at all: only I/O can wake us, so wait for it for real
            self._poll(None)
        end = self._vtime + self._clock_resolution
        while sched and sched[0][0] < end:
            h = _heappop(sched)[2]
            h._scheduled = False
            ready.append(h)
        popleft = ready.popleft
        for _ in range(len(ready)):
            h = popleft()
            if h._cancelled:
                continue
            if self._debug:
                try:
                    self._current_handle = h
                    h._run()
                finally:
                    self._current_handle = None
                continue
            try:
                h._context.run(h._callback, *h._args)
            except (SystemExit, KeyboardInterrupt):
                raise
            except BaseException as exc:  # as Handle._run: to the exception handler
                ctx = {"message": "Exception in callback "
                       + format_helpers._format_callback_source(h._callback, h._args),
                       "exception": exc, "handle": h}
                if h._source_traceback:
                    ctx["source_traceback"] = h._source_traceback
                self.call_exception_handler(ctx)
        h = None  # breaks a cycle through an exception's traceback

    def advance(self, dt: float) -> None:
        """Move the clock forward by ``dt`` (timers due by then fire on the next iteration)."""
        self._vtime += dt

    def wall_time(self) -> float:
        """Real seconds since the loop was created (for progress displays and reports)."""
        return _time.perf_counter() - self._wall_start


def is_virtual(loop: asyncio.AbstractEventLoop | None = None) -> bool:
    loop = loop or asyncio.get_running_loop()
    return isinstance(loop, VirtualEventLoop)


def new_virtual_loop(start: float = 0.0) -> VirtualEventLoop:
    return VirtualEventLoop(start)


def run_virtual(main: Coroutine[Any, Any, T], *, start: float = 0.0,
                debug: bool | None = None) -> T:
    """Run a coroutine to completion on a fresh :class:`VirtualEventLoop` (like asyncio.run)."""
    with asyncio.Runner(debug=debug, loop_factory=lambda: VirtualEventLoop(start)) as runner:
        return runner.run(_boxed(main)).value


class _Box:
    """A result the runner's task holds without showing it: asyncio.Runner's SIGINT check
    formats its handler, the task and the task's result with them (a simulation's report
    of 10^5 vertices: ~1 % of a fold's CPU)."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value


async def _boxed(main: Coroutine[Any, Any, T]) -> _Box:
    return _Box(await main)


class VirtualEventLoopPolicy(asyncio.DefaultEventLoopPolicy):
    """Event loop policy whose new loops are virtual (e.g. for pytest-asyncio's
    ``event_loop_policy`` fixture)."""

    def __init__(self, start: float = 0.0):
        super().__init__()
        self.start = start

    def new_event_loop(self) -> VirtualEventLoop:
        return VirtualEventLoop(self.start)

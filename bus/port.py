"""The port API shared by the simulated bus and the python-can adapter.

A port is one node's CAN controller: acceptance filters, a receive queue (or a callback), and
``send``. Code written against :class:`Port` runs unchanged on :class:`bus.simbus.SimBus` and
on :class:`bus.pcan.PcanBus` (any python-can interface).

Filters are ``(can_id, can_mask)`` pairs or python-can dicts ``{"can_id", "can_mask",
"extended"}``; a frame passes when ``id & mask == can_id & mask`` for any filter. ``None`` (or
an empty list) accepts everything, as in python-can.
"""
from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any, TypeAlias

from .frame import Frame

if TYPE_CHECKING:
    import can

FULL_MASK = 0x1FFFFFFF

#: acceptance filters as given: ``(can_id, can_mask)`` pairs or python-can dicts; None: all
Filters = Sequence[tuple[int, int] | dict[str, Any]] | None


def normalize_filters(filters: Filters) -> list[tuple[int, int]] | None:
    """``[(can_id, can_mask), ...]`` or None for accept-all."""
    if not filters:
        return None
    out = []
    for f in filters:
        if type(f) is tuple and len(f) == 2 and type(f[0]) is int and type(f[1]) is int \
                and 0 <= f[0] <= FULL_MASK and 0 <= f[1] <= FULL_MASK:
            out.append(f)  # already normal: the caller's tuple, not a copy (10^5 links)
        elif isinstance(f, dict):
            out.append((int(f["can_id"]) & FULL_MASK, int(f.get("can_mask", FULL_MASK)) &
                        FULL_MASK))
        else:
            can_id, mask = f
            out.append((int(can_id) & FULL_MASK, int(mask) & FULL_MASK))
    return out


def matches(filters: list[tuple[int, int]] | None, arbitration_id: int) -> bool:
    if filters is None:
        return True
    for can_id, mask in filters:
        if arbitration_id & mask == can_id & mask:
            return True
    return False


def as_frame(frame_or_tuple: Frame | tuple[int, bytes] | can.Message) -> Frame:
    """Accept a Frame, an ``(arbitration_id, data)`` tuple or a ``can.Message``."""
    if isinstance(frame_or_tuple, Frame):
        return frame_or_tuple
    if isinstance(frame_or_tuple, tuple):
        arb, data = frame_or_tuple
        return Frame(arb, data)
    m = frame_or_tuple  # can.Message
    return Frame(m.arbitration_id, bytes(m.data), is_extended=m.is_extended_id,
                 is_remote=m.is_remote_frame, is_error=m.is_error_frame, is_fd=m.is_fd,
                 timestamp=m.timestamp, channel=None if m.channel is None else str(m.channel))


_NO_FRAMES: tuple = ()


class PortClosed(Exception):
    pass


class Port:
    """Base class: receive queue, callback, filters. Subclasses implement ``_submit``.

    Receive either by ``await port.recv(timeout)`` / ``async for frame in port`` or by a
    ``callback(frame)`` called synchronously at delivery (cheapest; it must not block).
    ``rx_queue_size`` bounds the queue; frames beyond it are dropped and counted in
    ``rx_overflow`` (a receive-queue overrun, as real controllers do).
    """

    # 10^5 simulated links have a port each: no instance dict (subclasses may have one)
    __slots__ = ("_dfilters", "_rx", "_seen", "_waiter", "bus_off", "callback", "closed",
                 "filters", "forwards", "name", "node", "online", "receive_errors",
                 "receive_own", "rx_count", "rx_missed", "rx_overflow", "rx_queue_size",
                 "tx_count", "tx_dropped")

    def __init__(self, name: str, filters: Filters = None,
                 callback: Callable[[Frame], None] | None = None,
                 rx_queue_size: int | None = None, receive_own: bool = False,
                 receive_errors: bool = False, node: int | None = None):
        self.name = name
        self.node = node  # optional node number tag (fault targeting, statistics)
        self.filters = normalize_filters(filters)
        self.callback = callback
        self.rx_queue_size = rx_queue_size
        self.receive_own = receive_own
        self.receive_errors = receive_errors
        # the receive queue, made at the first frame queued (a callback port never has one)
        self._rx: deque[Frame] | tuple = _NO_FRAMES
        self._waiter: asyncio.Future | None = None
        self.closed = False
        self.online = True
        self._seen = -1  # dispatch stamp (see bus.dispatch)
        self.tx_count = 0
        self.rx_count = 0
        self.rx_overflow = 0
        self.rx_missed = 0  # frames that passed the filters while the port was off the bus
        self.bus_off = False
        self.tx_dropped = 0
        #: a gateway's controller (:mod:`bus.gateway_shell`): what it sends from another
        #: segment is a copy, which the fault layer leaves to the receiver rules
        #: (docs/segments.md)
        self.forwards = False

    # -- receive side ----------------------------------------------------------------------
    def _deliver(self, frame: Frame) -> None:
        """Called by the bus for every frame that passed this port's filters."""
        self.rx_count += 1
        cb = self.callback
        if cb is not None:
            cb(frame)
            return
        rx = self._rx
        if self.rx_queue_size is not None and len(rx) >= self.rx_queue_size:
            self.rx_overflow += 1
            return
        if type(rx) is not deque:
            rx = self._rx = deque()
        rx.append(frame)
        w = self._waiter
        if w is not None:
            self._waiter = None
            if not w.done():
                w.set_result(None)

    def recv_nowait(self) -> Frame | None:
        return self._rx.popleft() if self._rx else None  # type: ignore[union-attr]

    async def recv(self, timeout: float | None = None) -> Frame | None:
        """Next frame, or None after ``timeout`` seconds (loop time). Several coroutines may
        wait on one port; each frame goes to one of them."""
        if self._rx:
            return self._rx.popleft()  # type: ignore[union-attr]
        if self.closed:
            raise PortClosed(self.name)
        loop = asyncio.get_running_loop()
        deadline = None if timeout is None else loop.time() + timeout
        while True:
            w = self._waiter
            if w is None or w.done():
                w = self._waiter = loop.create_future()
            if deadline is None:
                await w
            else:
                h = loop.call_at(deadline, _timeout, w)
                try:
                    await w
                finally:
                    h.cancel()
            if self._rx:
                return self._rx.popleft()  # type: ignore[union-attr]
            if self.closed:
                raise PortClosed(self.name)
            if deadline is not None and loop.time() >= deadline:
                return None

    def pending(self) -> int:
        return len(self._rx)

    def __aiter__(self) -> Port:
        return self

    async def __anext__(self) -> Frame:
        try:
            f = await self.recv()
        except PortClosed:
            raise StopAsyncIteration from None
        if f is None:
            raise StopAsyncIteration
        return f

    def wants(self, arbitration_id: int) -> bool:
        return matches(self.filters, arbitration_id)

    def set_filters(self, filters: Filters) -> None:
        self.filters = normalize_filters(filters)

    # -- send side -------------------------------------------------------------------------
    def send(self, frame: Frame | tuple[int, bytes] | can.Message) -> None:
        """Queue a frame (Frame, ``(id, data)`` or ``can.Message``) for transmission."""
        if self.closed:
            raise PortClosed(self.name)
        self.tx_count += 1
        self._submit(as_frame(frame), None)

    async def transmit(self, frame: Frame | tuple[int, bytes] | can.Message) -> float:
        """Send and wait until the frame is on the wire; returns the loop time it ended."""
        if self.closed:
            raise PortClosed(self.name)
        fut: asyncio.Future[float] = asyncio.get_running_loop().create_future()
        self.tx_count += 1
        self._submit(as_frame(frame), fut)
        return await fut

    def submit(self, frame: Frame | tuple[int, bytes] | can.Message,
               on_done: Callable[[bool], None]) -> None:
        """Queue a frame; ``on_done(True)`` once it left the wire, ``on_done(False)`` if it
        was dropped (the port off the bus, its queue full, the interface gone). For a sender
        that keeps its own transmit queue (a gateway's mailboxes), without a future or a task
        per frame."""
        if self.closed:
            raise PortClosed(self.name)
        self.tx_count += 1
        self._submit(as_frame(frame), _Completion(on_done))

    def send_msg(self, name: str, signals: dict | None = None, node: int = 0,
                 **kw: Any) -> None:
        """Encode a protocol message with the default codec and send it."""
        from .codec import default_codec
        arb, data = default_codec().encode(name, signals, node, **kw)
        self.send(Frame(arb, data))

    def _submit(self, frame: Frame, fut: FrameDone) -> None:
        raise NotImplementedError

    def close(self) -> None:
        self.closed = True
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)


class _Completion:
    """What the buses call on a frame's future (``done``, ``set_result``,
    ``set_exception``), calling ``on_done(ok)`` once."""

    __slots__ = ("_done", "on_done")

    def __init__(self, on_done: Callable[[bool], None]):
        self.on_done = on_done
        self._done = False

    def done(self) -> bool:
        return self._done

    def set_result(self, _t: float) -> None:
        if not self._done:
            self._done = True
            self.on_done(True)

    def set_exception(self, _exc: BaseException) -> None:
        if not self._done:
            self._done = True
            self.on_done(False)


def _timeout(w: asyncio.Future) -> None:
    if not w.done():
        w.set_result(None)


def iter_filters(filters: Filters) -> Iterable[tuple[int, int]]:
    return normalize_filters(filters) or [(0, 0)]


#: what a bus completes when a frame leaves the wire or is dropped: a future (``send``), a
#: callback's :class:`_Completion` (``submit``), or nothing
FrameDone: TypeAlias = "asyncio.Future | _Completion | None"

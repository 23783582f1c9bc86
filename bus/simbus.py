"""In-process asyncio CAN bus: acceptance filters, arbitration, bit timing, statistics.

    bus = SimBus(bitrate=1_000_000, seed=7)
    host = bus.attach("host")                                # accepts everything
    link = bus.attach("link5", filters=[(make_id(FOLD_DONE, 4), 0x1FFFFFFF)], callback=on_frame)
    host.send(frame)                                         # queued; arbitrated; delivered

Timing model
    One frame at a time. When the bus goes idle, the pending frame with the lowest ID (over all
    ports; ties by submission order) wins arbitration. Frames submitted at the same loop time
    compete together (arbitration runs in a callback scheduled for "now"). A frame occupies the
    bus for ``frame_bits(...) / bitrate`` seconds: SOF..CRC with the exact stuff bits computed
    from the real bits (incl. the real CRC-15), + CRC delimiter, ACK slot, ACK delimiter, 7 EOF
    bits and the 3-bit interframe space. It is delivered to the receivers at the end of that
    time (the IFS included), which is also when the next arbitration starts. Transmit queues
    are priority-ordered (like multi-mailbox controllers): a node's lower ID goes first.
    A corrupted frame occupies the bus for its length plus a 14-bit error frame (6-bit flag,
    8-bit delimiter) and is not delivered; receivers that asked for error frames get one.

Dispatch is indexed (:mod:`bus.dispatch`): delivery costs O(1) per interested receiver, so
10^4 links on one bus stay cheap.

Everything runs on ``loop.time()`` / ``loop.call_at``: the same code runs in real time and on
the virtual clock of :mod:`bus.clock`. No threads. Deterministic for a given seed.
"""
from __future__ import annotations

import asyncio
import heapq
import random
from collections.abc import Callable
from typing import TYPE_CHECKING

from .dispatch import Dispatcher
from .errors import (
    CAN_ERR_BUSERROR,
    CAN_ERR_FLAG,
    CAN_ERR_PROT,
    CAN_ERR_PROT_LOC_CRC_SEQ,
    error_data,
)
from .frame import Frame
from .interface import BusLost
from .port import Port, normalize_filters
from .stats import BusStats
from .wire import ERROR_FRAME_BITS, arbitration_key, frame_bit_list, frame_bits, stuff_bits

if TYPE_CHECKING:
    from .faults import FaultLayer

#: the error frame a corrupted frame leaves, as SocketCAN reports a CRC error: a protocol
#: violation in the CRC sequence, with the bus-error class python-can's candump reader needs
CORRUPT_ERROR_CLASSES = CAN_ERR_PROT | CAN_ERR_BUSERROR
CORRUPT_ERROR_DATA = error_data(prot_location=CAN_ERR_PROT_LOC_CRC_SEQ)

__all__ = [
    "CAN_ERR_BUSERROR",
    "CAN_ERR_FLAG",
    "CAN_ERR_PROT",
    "ERROR_FRAME_BITS",
    "BusStats",
    "SimBus",
    "SimPort",
    "arbitration_key",
    "frame_bit_list",
    "frame_bits",
    "stuff_bits",
]

class _TapName:
    def __init__(self, fn):
        self.name = f"tap {getattr(fn, '__qualname__', fn)!s}"


class SimPort(Port):
    """A node on a :class:`SimBus`. ``online`` is False while cut off or bus-off."""

    __slots__ = ("bus", "tx_pending", "tx_queue_size")

    def __init__(self, bus: SimBus, name: str, **kw):
        super().__init__(name, **kw)
        self.bus = bus
        self.tx_queue_size: int | None = None
        self.tx_pending = 0

    def _submit(self, frame, fut):
        self.bus._submit(self, frame, fut)

    def set_filters(self, filters) -> None:
        self.filters = normalize_filters(filters)
        if not self.closed:  # a closed port is in no index (its bus may be closed whole)
            self.bus.dispatcher.refilter(self)

    def close(self) -> None:
        if not self.closed:
            self.bus.detach(self)
        super().close()


class SimBus:
    """The simulated bus. ``faults`` is a :class:`bus.faults.FaultLayer` (or None)."""

    def __init__(self, bitrate: int = 1_000_000, *, seed: int = 0, stuffing: bool = True,
                 stats_window: float = 0.1, name: str = "sim0", faults=None):
        self.bitrate = bitrate
        self.bit_time = 1.0 / bitrate
        self.stuffing = stuffing
        self.name = name
        self.rng = random.Random(seed)  # for simulation components that want a seeded RNG
        self.stats = BusStats(stats_window)
        self._ports: dict[int, SimPort] = {}  # id -> port, in the order they attached
        self.dispatcher = Dispatcher()
        self._pending: list = []  # heap of (id, seq, frame, port, fut, t_submit)
        self._seq = 0
        self._busy = False
        self._arb_scheduled = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self.taps: list[Callable[[Frame], None]] = []
        self._idle_waiters: list[asyncio.Future] = []
        self.t_start = 0.0
        self.lost: BusLost | None = None
        self._loss_listeners: list[Callable[[BusLost], None]] = []
        self.faults: FaultLayer | None = None
        if faults is not None:
            faults.attach(self)

    # -- ports -----------------------------------------------------------------------------
    def attach(self, name: str | None = None, filters=None, *, callback=None,
               rx_queue_size: int | None = None, tx_queue_size: int | None = None,
               receive_own: bool = False, receive_errors: bool = False,
               node: int | None = None) -> SimPort:
        """A new port (node). ``filters`` as in :mod:`bus.port`; None = accept all.
        ``node`` tags the port with a node number (fault targeting)."""
        p = SimPort(self, name or f"port{len(self._ports)}", filters=filters, callback=callback,
                    rx_queue_size=rx_queue_size, receive_own=receive_own,
                    receive_errors=receive_errors, node=node)
        p.tx_queue_size = tx_queue_size
        self._ports[id(p)] = p
        self._index(p)
        if self._loop is None:
            try:
                self._set_loop(asyncio.get_running_loop())
            except RuntimeError:
                pass
        return p

    @property
    def ports(self) -> list[SimPort]:
        """The ports attached, in the order they attached."""
        return list(self._ports.values())

    def detach(self, port: SimPort) -> None:
        self._unindex(port)
        self._ports.pop(id(port), None)  # O(1): 10^5 links detach at the end of a fold

    def port(self, name: str) -> SimPort | None:
        for p in self._ports.values():
            if p.name == name:
                return p
        return None

    def _index(self, p: SimPort) -> None:
        self.dispatcher.add(p)

    def _unindex(self, p: SimPort) -> None:
        self.dispatcher.remove(p)

    def add_tap(self, fn: Callable[[Frame], None]) -> None:
        """``fn(frame)`` for every frame on the wire (error frames included), e.g. a logger."""
        self.taps.append(fn)

    def remove_tap(self, fn) -> None:
        self.taps.remove(fn)

    def _tap(self, frame: Frame) -> None:
        for t in self.taps:
            try:
                t(frame)
            except Exception as e:  # a broken logger must not stop the bus
                self.dispatcher.error(_TapName(t), frame, e)

    # -- transmission ----------------------------------------------------------------------
    @property
    def loop(self) -> asyncio.AbstractEventLoop:
        if self._loop is None:
            return self._set_loop(asyncio.get_running_loop())
        return self._loop

    def _set_loop(self, loop: asyncio.AbstractEventLoop) -> asyncio.AbstractEventLoop:
        self._loop = loop
        self.t_start = loop.time()
        if self.faults is not None:
            self.faults.start(self)
        return loop

    def time(self) -> float:
        return self.loop.time()

    def _submit(self, port: SimPort, frame: Frame, fut) -> None:
        if not port.online:
            port.tx_dropped += 1
            self.stats.tx_dropped += 1
            self.stats.faults["offline_tx"] += 1
            if fut is not None:
                fut.set_exception(ConnectionError(f"{port.name} is off the bus"))
            return
        if port.tx_queue_size is not None and port.tx_pending >= port.tx_queue_size:
            port.tx_dropped += 1
            self.stats.tx_dropped += 1
            if fut is not None:
                fut.set_exception(BufferError(f"{port.name}: transmit queue full"))
            return
        port.tx_pending += 1
        self._seq += 1
        loop = self.loop
        key = arbitration_key(frame.arbitration_id, frame.is_extended, frame.is_remote)
        heapq.heappush(self._pending, (key, self._seq, frame, port, fut, loop.time()))
        if not self._busy and not self._arb_scheduled:
            self._arb_scheduled = True
            loop.call_soon(self._arbitrate)

    def _arbitrate(self) -> None:
        self._arb_scheduled = False
        if self._busy:
            return
        pend = self._pending
        while pend:
            arb, _, frame, port, fut, t_sub = heapq.heappop(pend)
            port.tx_pending -= 1
            if not port.online:  # went bus-off / cut while queued
                port.tx_dropped += 1
                self.stats.tx_dropped += 1
                if fut is not None and not fut.done():
                    fut.set_exception(ConnectionError(f"{port.name} is off the bus"))
                continue
            if pend and pend[0][0] == arb and pend[0][3] is not port:
                self.stats.id_collisions += 1
            self._start(frame, port, fut, t_sub)
            return
        for w in self._idle_waiters:
            if not w.done():
                w.set_result(None)
        self._idle_waiters.clear()

    def _start(self, frame: Frame, port: SimPort, fut, t_sub: float) -> None:
        loop = self.loop
        now = loop.time()
        nbits = frame_bits(frame.arbitration_id, frame.data, frame.is_extended, frame.is_remote,
                           self.stuffing)
        fate = None
        faults = self.faults
        if faults is not None:
            fate = faults.on_wire(frame, port, now)
            if fate is not None and fate.corrupt:
                nbits += ERROR_FRAME_BITS
        end = now + nbits * self.bit_time
        self._busy = True
        lat = end - t_sub
        st = self.stats
        st.latency_sum += lat
        if lat > st.latency_max:
            st.latency_max = lat
        loop.call_at(end, self._end, frame, port, fut, nbits, now, fate)

    def _end(self, frame: Frame, port: SimPort, fut, nbits: int, start: float, fate) -> None:
        loop = self.loop
        faults = self.faults
        now = loop.time()
        st = self.stats
        st.bits += nbits
        st._busy(start, now)
        self._busy = False
        if fate is not None and fate.corrupt:
            st.error_frames += 1
            err = Frame(CORRUPT_ERROR_CLASSES, CORRUPT_ERROR_DATA, is_error=True,
                        timestamp=now, channel=self.name, sender=None)
            self._tap(err)
            for p in tuple(self._ports.values()):
                if p.receive_errors and p.online:
                    self.dispatcher.deliver(p, err)
            if fate.retransmit and port.online:
                port.tx_pending += 1
                self._seq += 1
                heapq.heappush(self._pending, (arbitration_key(  # retried first: seq < 0
                    frame.arbitration_id, frame.is_extended, frame.is_remote), -self._seq, frame,
                    port, fut, now))
            elif fut is not None and not fut.done():
                fut.set_result(now)
        else:
            st.frames += 1
            st.per_id[frame.arbitration_id] += 1
            st.per_node[port.name] += 1
            wire = Frame(frame.arbitration_id, frame.data, is_extended=frame.is_extended,
                         is_remote=frame.is_remote, is_fd=frame.is_fd, timestamp=now,
                         channel=self.name, sender=port.name)
            self._tap(wire)
            if fate is None:
                self._dispatch(wire, port)
                if faults is not None and faults._held:
                    faults._release_held(self)
            else:
                assert faults is not None  # a fate comes from the fault layer
                faults.deliver(self, wire, port, fate)
                if fate.dup and port.online:  # retransmitted after a late error: seen twice
                    port.tx_pending += 1
                    self._seq += 1
                    copy = frame.copy()
                    faults.mark_copy(copy)
                    heapq.heappush(self._pending, (arbitration_key(
                        frame.arbitration_id, frame.is_extended, frame.is_remote), -self._seq,
                        copy, port, None, now))
            if fut is not None and not fut.done():
                fut.set_result(now)
        self._arbitrate()

    def _receivers(self, arb: int, sender: SimPort) -> list[SimPort]:
        return self.dispatcher.receivers(arb, sender)

    def _dispatch(self, wire: Frame, sender: SimPort) -> None:
        self.dispatcher.dispatch(wire, sender)

    # -- control ---------------------------------------------------------------------------
    def set_online(self, port: SimPort, online: bool, flush: bool = False) -> None:
        """Take a port off the bus (no tx, no rx) or back; ``flush`` drops its queued frames
        (as a bus-off does)."""
        port.online = online
        if flush and not online:
            keep = []
            for e in self._pending:
                if e[3] is port:
                    port.tx_pending -= 1
                    port.tx_dropped += 1
                    self.stats.tx_dropped += 1
                    if e[4] is not None and not e[4].done():
                        e[4].set_exception(ConnectionError(f"{port.name} bus-off"))
                else:
                    keep.append(e)
            heapq.heapify(keep)
            self._pending = keep

    @property
    def idle(self) -> bool:
        return not self._busy and not self._pending and not self._arb_scheduled

    async def wait_idle(self) -> None:
        """Wait until nothing is queued or on the wire."""
        while not self.idle:
            w = self.loop.create_future()
            self._idle_waiters.append(w)
            await w
            await asyncio.sleep(0)

    def close(self) -> None:
        """Close every port (API parity with PcanBus): all at once, the dispatcher's index
        dropped whole (10^5 links detach at the end of a fold: one by one, ~2 % of it)."""
        ports = list(self._ports.values())
        self._ports.clear()
        old = self.dispatcher
        self.dispatcher = Dispatcher()
        self.dispatcher.callback_errors = old.callback_errors
        self.dispatcher.last_errors = old.last_errors
        for p in ports:
            if not p.closed:
                Port.close(p)

    # -- loss ------------------------------------------------------------------------------
    def add_loss_listener(self, fn: Callable[[BusLost], None]) -> None:
        if self.lost is not None:
            fn(self.lost)
        else:
            self._loss_listeners.append(fn)

    def lose(self, cause: str = "simulated interface failure") -> BusLost:
        """The interface goes away for good (as a python-can bus whose socket closed): every
        port stops hearing and sending, queued frames are dropped, the loss listeners are
        told. For testing what the host and the fleet do when the bus is lost."""
        if self.lost is None:
            self.lost = BusLost(cause)
            for p in self.ports:
                self.set_online(p, False, flush=True)
            for fn in self._loss_listeners:
                fn(self.lost)
            self._loss_listeners.clear()
        return self.lost

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def callback_errors(self) -> int:
        """Receiver callbacks that raised (contained: the bus goes on delivering)."""
        return self.dispatcher.callback_errors

    def pending_count(self) -> int:
        return len(self._pending)

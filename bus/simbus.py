"""In-process asyncio CAN bus: acceptance filters, arbitration, bit timing, statistics.

    bus = SimBus(bitrate=1_000_000, seed=7)
    host = bus.attach("host")                                # accepts everything
    link = bus.attach("link5", filters=[(FOLD_DONE << 16 | 4, 0x1FFFFFFF)], callback=on_frame)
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
import re
from collections import Counter
from typing import Callable

from .frame import Frame
from .dispatch import Dispatcher
from .port import Port, normalize_filters

ERROR_FRAME_BITS = 14  # 6-bit active error flag + 8-bit error delimiter (IFS already counted)
CAN_ERR_FLAG = 0x20000000
CAN_ERR_PROT = 0x00000008  # protocol violation class (candump error frames)
CAN_ERR_BUSOFF = 0x00000040


def _crc15(bits: list[int]) -> int:
    crc = 0
    for b in bits:
        nxt = b ^ (crc >> 14)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def _bits(value: int, n: int) -> list[int]:
    return [(value >> (n - 1 - i)) & 1 for i in range(n)]


def frame_bit_list(arbitration_id: int, data: bytes, extended: bool = True,
                   remote: bool = False, dlc: int | None = None) -> list[int]:
    """The bits SOF..CRC of a classic CAN frame before stuffing (CRC-15 included)."""
    n = len(data) if dlc is None else dlc
    if extended:
        head = ([0] + _bits(arbitration_id >> 18, 11) + [1, 1] +
                _bits(arbitration_id & 0x3FFFF, 18) + [1 if remote else 0, 0, 0])
    else:
        head = [0] + _bits(arbitration_id, 11) + [1 if remote else 0, 0, 0]
    body = head + _bits(n, 4)
    if not remote:
        for byte in data:
            body += _bits(byte, 8)
    return body + _bits(_crc15(body), 15)


def stuff_bits(bits: list[int]) -> int:
    """Number of stuff bits a transmitter inserts into ``bits`` (after 5 equal bits)."""
    count = 0
    run = 0
    prev = -1
    for b in bits:
        if b == prev:
            run += 1
        else:
            prev = b
            run = 1
        if run == 5:
            count += 1
            prev = 1 - b  # the stuff bit starts a new run
            run = 1
    return count


def _crc15_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = 0
        for i in range(8):
            b = (byte >> (7 - i)) & 1
            nxt = b ^ (crc >> 14)
            crc = (crc << 1) & 0x7FFF
            if nxt:
                crc ^= 0x4599
        table.append(crc)
    return table


_CRC15_T = _crc15_table()
_RUNS = re.compile(r"0+|1+")


def _crc15_int(value: int, n: int) -> int:
    """CRC-15/CAN of the ``n``-bit message ``value`` (MSB first), 8 bits at a time."""
    crc = 0
    lead = n % 8
    for i in range(lead):  # leading bits one by one
        b = (value >> (n - 1 - i)) & 1
        nxt = b ^ (crc >> 14)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    t = _CRC15_T
    for byte in (value & ((1 << (n - lead)) - 1)).to_bytes((n - lead) // 8, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ t[((crc >> 7) ^ byte) & 0xFF]
    return crc


def _stuff_count_str(bits: str) -> int:
    """Stuff bits for a '0'/'1' string, by runs: a run of L equal bits preceded by c stuff bits
    of the same value (0 or 1) gets (c+L)//5 stuff bits; one that ends on a stuff bit passes
    c=1 to the next run."""
    count = 0
    carry = 0
    for m in _RUNS.finditer(bits):
        total = carry + (m.end() - m.start())
        count += total // 5
        carry = 1 if total % 5 == 0 else 0
    return count


_BITS_CACHE: dict[tuple, int] = {}


def arbitration_key(arbitration_id: int, extended: bool = True, remote: bool = False) -> int:
    """Integer whose order is the order of arbitration on the wire (lower wins): base ID,
    then SRR/RTR, IDE, extended ID bits, RTR. A standard frame beats an extended one with the
    same base ID; a data frame beats a remote frame with the same ID."""
    if extended:
        return ((arbitration_id >> 18) << 21) | (1 << 20) | (1 << 19) | \
            ((arbitration_id & 0x3FFFF) << 1) | (1 if remote else 0)
    return (arbitration_id << 21) | ((1 if remote else 0) << 20)


def frame_bits(arbitration_id: int, data: bytes, extended: bool = True, remote: bool = False,
               stuffing: bool = True) -> int:
    """Length on the wire in bits, incl. stuffing, delimiters, ACK, EOF and the 3-bit IFS."""
    key = (arbitration_id, data, extended, remote, stuffing)
    n = _BITS_CACHE.get(key)
    if n is None:
        dlc = len(data)
        if extended:  # SOF, base ID, SRR=1, IDE=1, ext ID, RTR, r1, r0, DLC
            v = ((((arbitration_id >> 18) << 2 | 3) << 18 | (arbitration_id & 0x3FFFF)) << 3 |
                 (4 if remote else 0)) << 4 | dlc
            nb = 1 + 11 + 2 + 18 + 3 + 4
        else:  # SOF, ID, RTR, IDE=0, r0, DLC
            v = (arbitration_id << 3 | (4 if remote else 0)) << 4 | dlc
            nb = 1 + 11 + 3 + 4
        if not remote and dlc:
            v = v << (8 * dlc) | int.from_bytes(data, "big")
            nb += 8 * dlc
        crc = _crc15_int(v, nb)
        v = v << 15 | crc
        nb += 15
        n = nb + 13  # CRC delimiter, ACK slot + delimiter, 7 EOF, 3 IFS
        if stuffing:
            n += _stuff_count_str(format(v, f"0{nb}b"))
        if len(_BITS_CACHE) > 200_000:
            _BITS_CACHE.clear()
        _BITS_CACHE[key] = n
    return n


class BusStats:
    """Per-bus statistics. Times are loop times (seconds)."""

    def __init__(self, window: float):
        self.window = window
        self.t0: float | None = None
        self.frames = 0
        self.bits = 0
        self.busy_time = 0.0
        self.error_frames = 0
        self.id_collisions = 0
        self.rx_dropped = 0  # per-receiver drops by faults
        self.tx_dropped = 0  # tx overflow, cut-off or bus-off flushes
        self.per_id: Counter = Counter()
        self.per_node: Counter = Counter()  # by sender port name
        self.faults: Counter = Counter()
        self.windows: dict[int, float] = {}
        self.latency_sum = 0.0
        self.latency_max = 0.0
        self.last_time = 0.0

    def _busy(self, start: float, end: float) -> None:
        if self.t0 is None:
            self.t0 = start
        w = self.window
        self.busy_time += end - start
        self.last_time = end
        a = start - self.t0
        b = end - self.t0
        i = int(a // w)
        wins = self.windows
        while True:
            edge = (i + 1) * w
            if b <= edge:
                wins[i] = wins.get(i, 0.0) + (b - a)
                return
            wins[i] = wins.get(i, 0.0) + (edge - a)
            a = edge
            i += 1

    def load_series(self) -> list[tuple[float, float]]:
        """``[(window start time, load 0..1), ...]`` over every window since the first frame."""
        if self.t0 is None:
            return []
        last = max(self.windows) if self.windows else -1
        return [(self.t0 + i * self.window, self.windows.get(i, 0.0) / self.window)
                for i in range(last + 1)]

    def load_mean(self, now: float | None = None) -> float:
        if self.t0 is None:
            return 0.0
        span = (now if now is not None else self.last_time) - self.t0
        return self.busy_time / span if span > 0 else 0.0

    def load_max(self) -> float:
        return max((v for v in self.windows.values()), default=0.0) / self.window

    def per_function(self) -> Counter:
        """Frames per message name (function code in hex for codes not in the protocol)."""
        from .protocol import Fn
        out: Counter = Counter()
        for arb, n in self.per_id.items():
            fn = (arb >> 16) & 0x1FFF
            try:
                out[Fn(fn).name] += n
            except ValueError:
                out[f"0x{fn:03X}"] += n
        return out

    def as_dict(self) -> dict:
        return {"frames": self.frames, "bits": self.bits, "busy_time_s": self.busy_time,
                "load_mean": self.load_mean(), "load_max": self.load_max(),
                "error_frames": self.error_frames, "id_collisions": self.id_collisions,
                "rx_dropped": self.rx_dropped, "tx_dropped": self.tx_dropped,
                "faults": dict(self.faults), "latency_max_s": self.latency_max,
                "latency_mean_s": self.latency_sum / self.frames if self.frames else 0.0}


class _TapName:
    def __init__(self, fn):
        self.name = f"tap {getattr(fn, '__qualname__', fn)!s}"


class SimPort(Port):
    """A node on a :class:`SimBus`. ``online`` is False while cut off or bus-off."""

    def __init__(self, bus: "SimBus", name: str, **kw):
        super().__init__(name, **kw)
        self.bus = bus
        self.tx_queue_size: int | None = None
        self.tx_pending = 0

    def _submit(self, frame, fut):
        self.bus._submit(self, frame, fut)

    def set_filters(self, filters) -> None:
        self.bus._unindex(self)
        self.filters = normalize_filters(filters)
        self.bus._index(self)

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
        self.ports: list[SimPort] = []
        self.dispatcher = Dispatcher()
        self._pending: list = []  # heap of (id, seq, frame, port, fut, t_submit)
        self._seq = 0
        self._busy = False
        self._arb_scheduled = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self.taps: list[Callable[[Frame], None]] = []
        self._idle_waiters: list[asyncio.Future] = []
        self.t_start = 0.0
        self.faults = None
        if faults is not None:
            faults.attach(self)

    # -- ports -----------------------------------------------------------------------------
    def attach(self, name: str | None = None, filters=None, *, callback=None,
               rx_queue_size: int | None = None, tx_queue_size: int | None = None,
               receive_own: bool = False, receive_errors: bool = False,
               node: int | None = None) -> SimPort:
        """A new port (node). ``filters`` as in :mod:`bus.port`; None = accept all.
        ``node`` tags the port with a node number (fault targeting)."""
        p = SimPort(self, name or f"port{len(self.ports)}", filters=filters, callback=callback,
                    rx_queue_size=rx_queue_size, receive_own=receive_own,
                    receive_errors=receive_errors, node=node)
        p.tx_queue_size = tx_queue_size
        self.ports.append(p)
        self._index(p)
        if self._loop is None:
            try:
                self._set_loop(asyncio.get_running_loop())
            except RuntimeError:
                pass
        return p

    def detach(self, port: SimPort) -> None:
        self._unindex(port)
        try:
            self.ports.remove(port)
        except ValueError:
            pass

    def port(self, name: str) -> SimPort | None:
        for p in self.ports:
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
            self._set_loop(asyncio.get_running_loop())
        return self._loop

    def _set_loop(self, loop) -> None:
        self._loop = loop
        self.t_start = loop.time()
        if self.faults is not None:
            self.faults.start(self)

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
            err = Frame(CAN_ERR_PROT, bytes(8), is_error=True, timestamp=now,
                        channel=self.name, sender=None)
            self._tap(err)
            for p in self.ports:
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
                self.faults.deliver(self, wire, port, fate)
                if fate.dup and port.online:  # retransmitted after a late error: seen twice
                    port.tx_pending += 1
                    self._seq += 1
                    copy = frame.copy()
                    self.faults.mark_copy(copy)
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
        """Close every port (API parity with PcanBus)."""
        for p in list(self.ports):
            p.close()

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

"""Thin driver of one link's firmware: frames, hardware events and timers in, actions out.

The shell owns nothing but plumbing. Its clock is the scheduler's (``loop.time()`` /
``loop.call_at`` of an asyncio loop, the virtual loop of :mod:`bus.clock`, or
:class:`link_firmware.sim.scheduler.ManualScheduler`), so it runs unchanged on virtual time.
There is no task per link and nothing polls: a link costs something only when a frame for it
arrives, one of its timers fires or its hardware reports an event.

    shell = LinkShell(Firmware(), sim_link, scheduler=loop)
    shell.attach(bus)            # a port on a SimBus or a PcanBus, filters set by the firmware
    shell.power_on()

Every input reaches the firmware as an event through ``Firmware.handle``: frames
(``FrameReceived``, or ``ChunkReceived`` for a PLAN_CHUNK, recognised by its ID and left
undecoded), timer expiries, hardware events (the answer to ``ReadBoundaryAt`` included). Events
raised while actions are being executed (a hardware callback during ``set_target``, a frame
looped back by the bus during ``send``) are queued and handled after the current batch, so the
firmware never sees a re-entrant call.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bus.frame import Frame
from bus.protocol import FUNCTION_SHIFT, NODE_MASK, Fn

from .events import (
    CancelTimer,
    ChunkReceived,
    EngageLatch,
    FrameReceived,
    HoldActuator,
    PowerOn,
    ReadBoundaryAt,
    Reboot,
    ReleaseLatch,
    RequestReboot,
    SendFrame,
    SetAcceptanceFilters,
    SetActuatorTarget,
    SetChainLineOut,
    SetTimer,
    SwingAbove,
    TimerExpired,
)
from .firmware import Firmware

_CHUNK_FN = int(Fn.PLAN_CHUNK)


#: the last frame made into an event (its ID, data and timestamp, which a frame delivered by a
#: bus never changes, and the codec that decoded it) and its event: a bus hands one frame
#: object to all its receivers in turn, so the 10^4 links that hear a broadcast frame get one
#: (immutable) event, decoded once
_last: list = [None, 0, b"", 0.0, None, None]


def _event_of(frame: Frame, codec: Any) -> FrameReceived | ChunkReceived:
    """The firmware's event of ``frame``: ``ChunkReceived`` for a well-formed PLAN_CHUNK
    (10^4 links hear every chunk: recognised by its ID, no generic decode), else
    ``FrameReceived``, decoded by ``codec`` (the firmware's) when it decodes (else the
    firmware decodes it again, to count why not)."""
    last = _last
    arb, data, ts = frame.arbitration_id, frame.data, frame.timestamp
    if last[0] is frame and last[1] == arb and last[2] is data and last[3] == ts and \
            last[5] is codec:
        return last[4]
    if (arb >> FUNCTION_SHIFT) == _CHUNK_FN and len(data) == 8 \
            and not (frame.is_error or frame.is_remote) and frame.is_extended:
        ev: FrameReceived | ChunkReceived = ChunkReceived(arb & NODE_MASK, data)
    else:
        d = None
        if codec is not None:
            try:
                d = codec.decode_frame(frame)
            except Exception:
                pass  # the firmware's own decode counts why
        ev = FrameReceived(arb, data, ts, frame=frame, decoded=d)
    last[:] = frame, arb, data, ts, ev, codec
    return ev


class LinkShell:
    """Drives one :class:`Firmware` with one hardware bundle (a
    :class:`link_firmware.hardware.LinkHardware`, e.g. :class:`link_firmware.sim.SimLink`).

    The bundle's ``notify`` must be :meth:`on_hw_event` (``SimLink(..., notify=shell.on_hw_event)``,
    or set ``hw.notify``).
    """

    boot_time_s = 0.020  # a reboot keeps the link off the bus this long

    __slots__ = ("_busy", "_codec", "_queue", "_timers", "dropped_while_off", "filters_elsewhere",
                 "fw", "hw", "name", "offline", "on_action", "port", "powered_off",
                 "program_filters", "reboots", "sched", "sent")

    def __init__(self, firmware: Firmware, hw: Any, scheduler: Any, port: Any = None,
                 name: str | None = None):
        self.fw = firmware
        #: the firmware's codec, which decodes a frame once for all the links that hear it
        #: (None: a firmware without one decodes for itself)
        self._codec = getattr(firmware, "codec", None)
        self.hw = hw
        self.sched = scheduler
        self.port = port
        self.name = name or f"link{getattr(hw, 'node', '')}"
        self._timers: dict[str, Any] = {}
        self._queue: list = []  # events raised while actions execute (a few at most)
        self._busy = False
        self.offline = False  # rebooting: deaf and mute
        self.sent = 0
        self.dropped_while_off = 0
        self.reboots = 0
        #: optional hook(action) for tests and tracing
        self.on_action: Callable[[Any], None] | None = None
        self.program_filters = True
        self.powered_off = False  # power_off(): for good
        #: filters the shell leaves out of the port (another port takes those frames for it:
        #: a simulated fleet's shared chunk port)
        self.filters_elsewhere: frozenset = frozenset()

    # -- wiring -----------------------------------------------------------------------------
    def attach(self, bus, filters=None, **kw) -> Any:
        """Attach a port (callback-driven) to a SimBus / PcanBus. ``filters``: initial
        acceptance filters (default: the firmware's current ones, i.e. ESTOP and broadcast NMT
        until it has a node number); the firmware reprograms them when its number changes."""
        f = list(filters) if filters is not None else list(self.fw.acceptance_filters())
        self.port = bus.attach(self.name, filters=f, callback=self.on_frame, **kw)
        return self.port

    # -- inputs -----------------------------------------------------------------------------
    def power_on(self, reason: int = 0) -> None:
        self._feed(PowerOn(self.hw.snapshot(), now=self.sched.time(), reason=reason))

    def reboot(self, reason: int = 2, down_s: float | None = None) -> None:
        """Reboot the link (watchdog by default): off the bus for ``down_s``, then Reboot."""
        for h in self._timers.values():
            h.cancel()
        self._timers.clear()
        self._queue.clear()
        self.hw.actuator.reboot()
        if hasattr(self.hw, "line"):
            self.hw.line.set_out(None)  # the output drops while the module is unpowered
        self.offline = True
        unshare = getattr(self.fw, "unshare_download", None)
        if unshare is not None:
            unshare()  # deaf from now on: no longer one of the links a fleet feeds at once
        self.reboots += 1
        delay = self.boot_time_s if down_s is None else down_s
        self.sched.call_at(self.sched.time() + delay, self._rebooted, reason)

    def power_off(self) -> None:
        """The module loses power for good: its timers stop, the brake holds the joint, the
        chain line output drops; it hears and sends nothing any more."""
        for h in self._timers.values():
            h.cancel()
        self._timers.clear()
        self._queue.clear()
        self.hw.actuator.reboot()
        if hasattr(self.hw, "line"):
            self.hw.line.set_out(None)
        self.offline = True
        self.powered_off = True
        unshare = getattr(self.fw, "unshare_download", None)
        if unshare is not None:
            unshare()  # dead: a fleet must not go on feeding its download

    def _rebooted(self, reason: int) -> None:
        if self.powered_off:
            return
        self.offline = False
        self._feed(Reboot(self.hw.snapshot(), now=self.sched.time(), reason=reason))

    def on_frame(self, frame: Frame) -> None:
        if self.offline:
            self.dropped_while_off += 1
            return
        self._feed(_event_of(frame, self._codec))

    @property
    def busy(self) -> bool:
        """Executing actions: an event now is queued, handled after them."""
        return self._busy

    def on_chunk(self, ev: ChunkReceived) -> None:
        """A well-formed PLAN_CHUNK (the fleet's shared chunk port gives every link the same
        event)."""
        if self.offline:
            self.dropped_while_off += 1
            return
        self._feed(ev)

    def on_hw_event(self, ev) -> None:
        if self.offline:
            return
        self._feed(ev)

    def _timer(self, name: str) -> None:
        self._timers.pop(name, None)
        if self.offline:
            return
        self._feed(TimerExpired(name, self.sched.time()))

    # -- core -------------------------------------------------------------------------------
    def _feed(self, ev) -> None:
        if self._busy:
            self._queue.append(ev)  # raised while actions execute: handled after them
            return
        actions = self.fw.handle(ev)
        if actions:
            self._busy = True
            try:
                self._execute(actions)
            finally:
                self._busy = False
            self._drain()

    def _drain(self) -> None:
        q = self._queue
        self._busy = True
        try:
            while q:
                ev = q.pop(0)
                self._execute(self.fw.handle(ev))
        finally:
            self._busy = False

    def _execute(self, actions) -> None:
        hook = self.on_action
        for a in actions:
            if hook is not None:
                hook(a)
            t = type(a)
            if t is SendFrame:
                if self.port is not None and not self.offline:
                    self.sent += 1
                    self.port.send(Frame(a.arbitration_id, a.data))
            elif t is SetTimer:
                h = self._timers.pop(a.name, None)
                if h is not None:
                    h.cancel()
                self._timers[a.name] = self.sched.call_at(self.sched.time() + a.after,
                                                          self._timer, a.name)
            elif t is CancelTimer:
                h = self._timers.pop(a.name, None)
                if h is not None:
                    h.cancel()
            elif t is SetActuatorTarget:
                self.hw.actuator.set_target(a.angle_deg)
            elif t is HoldActuator:
                self.hw.actuator.hold()
            elif t is EngageLatch:
                self.hw.latch.engage()
            elif t is ReleaseLatch:
                self.hw.latch.release()
            elif t is SetChainLineOut:
                self.hw.line.set_out(a.value)
            elif t is ReadBoundaryAt:
                self.hw.boundary.read_at(a.aim_deg, a.station)  # answers BoundaryRead
            elif t is SwingAbove:
                self.hw.actuator.swing_above(a.angle_deg)
            elif t is SetAcceptanceFilters:
                # re-indexing a port is costly on a bus of 10^4 ports: only when it changes
                # (the fleet pre-programs the filters of the number a link will get)
                # (and never narrowed to the pre-enumeration set: the firmware itself ignores
                # everything but ESTOP / NMT until it has a number)
                p = self.port
                want = [f for f in a.filters if f not in self.filters_elsewhere] \
                    if self.filters_elsewhere else list(a.filters)
                # (a port's filters are normalised: (can_id, mask) tuples, compared as they are)
                if p is not None and self.program_filters and self.fw.node is not None and \
                        (p.filters or []) != want:
                    p.set_filters(want)
            elif t is RequestReboot:
                self.sched.call_at(self.sched.time(), self.reboot, a.reason)
            else:  # pragma: no cover
                raise TypeError(f"unknown action {a!r}")

    def pending_timers(self) -> list[str]:
        return sorted(self._timers)

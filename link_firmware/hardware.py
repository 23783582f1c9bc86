"""Hardware layer of a link module: interfaces and simulated implementations.

A link module carries (see ``docs/hardware.md`` for the parameters and why they are realistic):

* a revolute **actuator** on joint ``k-1`` (node ``k``) with a trapezoidal velocity profile
  (max speed, acceleration), a settle tolerance and time, an absolute encoder and stall detection;
* a **latch** at its tip (engage, release, a contact sensor, an engaged sensor);
* a **boundary sensor** at its tip (is the tip over the target region?), a strip along the link
  that can be read at any station (``SimBoundarySensor.read_at``, docs/online.md);
* the **chain line**: a daisy-chained neighbour line (input from the predecessor, output to the
  successor) used for enumeration and for the plan-ready AND-chain.

The simulated implementations never tick. A motion is a :class:`TrapezoidProfile` computed once;
its arrival and settle instants are scheduled through an injected :class:`Scheduler` (anything
with ``time()`` and ``call_at(when, callback, *args)``, e.g. an asyncio loop). The encoder at time
``t`` is evaluated from the profile. So 10^4 idle links cost nothing.

Hardware reports changes through a ``notify(event)`` callable with the events of
:mod:`link_firmware.events`. Simulated hardware reads the physical truth from a
:class:`link_firmware.world.World`; the firmware never does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol, runtime_checkable

from .events import (ActuatorArrived, ActuatorSettled, ActuatorStalled, BoundaryChanged,
                     ChainLineIn, Event, HardwareState, LatchContact, LatchEngaged, LineValue)

if TYPE_CHECKING:  # pragma: no cover
    from .world import World

Notify = Callable[[Event], None]


# --------------------------------------------------------------------------------------------
# Scheduler
# --------------------------------------------------------------------------------------------
@runtime_checkable
class Handle(Protocol):
    def cancel(self) -> None: ...


@runtime_checkable
class Scheduler(Protocol):
    """The subset of an asyncio event loop the hardware needs."""

    def time(self) -> float: ...

    def call_at(self, when: float, callback: Callable[..., Any], *args: Any) -> Handle: ...


class ManualScheduler:
    """A tiny deterministic scheduler for tests without an event loop: ``run_until(t)``."""

    class _H:
        __slots__ = ("when", "cb", "args", "cancelled", "seq")

        def __init__(self, when, cb, args, seq):
            self.when, self.cb, self.args, self.cancelled, self.seq = when, cb, args, False, seq

        def cancel(self):
            self.cancelled = True

        def __lt__(self, other):
            return (self.when, self.seq) < (other.when, other.seq)

    def __init__(self, t0: float = 0.0):
        import heapq
        self._heapq = heapq
        self._now = t0
        self._q: list = []
        self._seq = 0

    def time(self) -> float:
        return self._now

    def call_at(self, when, callback, *args):
        self._seq += 1
        h = self._H(max(when, self._now), callback, args, self._seq)
        self._heapq.heappush(self._q, h)
        return h

    def call_later(self, delay, callback, *args):
        return self.call_at(self._now + delay, callback, *args)

    def run_until(self, t: float) -> None:
        while self._q and self._q[0].when <= t:
            h = self._heapq.heappop(self._q)
            if h.cancelled:
                continue
            self._now = h.when
            h.cb(*h.args)
        self._now = max(self._now, t)

    def run(self, limit: float = 1e9) -> None:
        """Run every pending callback (up to time ``limit``)."""
        while self._q:
            h = self._heapq.heappop(self._q)
            if h.cancelled:
                continue
            if h.when > limit:
                self._heapq.heappush(self._q, h)
                break
            self._now = h.when
            h.cb(*h.args)

    def pending(self) -> int:
        return sum(1 for h in self._q if not h.cancelled)


# --------------------------------------------------------------------------------------------
# Motion profile
# --------------------------------------------------------------------------------------------
class TrapezoidProfile:
    """1-D trapezoidal (or triangular) velocity profile from ``(x0, v0)`` at ``t0`` to rest at ``x1``.

    Piecewise constant acceleration; ``segments`` are ``(t_start, x_start, v_start, a)``.
    If the initial velocity points away from the target or cannot stop in time, it first
    brakes to rest, then does a rest-to-rest profile.
    """

    __slots__ = ("t0", "x0", "x1", "segments", "t_end")

    def __init__(self, t0: float, x0: float, x1: float, vmax: float, amax: float, v0: float = 0.0):
        if vmax <= 0 or amax <= 0:
            raise ValueError("vmax and amax must be positive")
        self.t0, self.x0, self.x1 = t0, x0, x1
        segs: list[tuple[float, float, float, float]] = []
        t, x, v = t0, x0, v0
        d = x1 - x
        s = 1.0 if d > 0 else -1.0 if d < 0 else (1.0 if v >= 0 else -1.0)
        stop_dist = v * v / (2 * amax)
        if v != 0 and (v * s < 0 or stop_dist > abs(d) + 1e-12):
            # brake to rest first
            a = -math.copysign(amax, v)
            dt = abs(v) / amax
            segs.append((t, x, v, a))
            x = x + v * dt + 0.5 * a * dt * dt
            t += dt
            v = 0.0
            d = x1 - x
            s = 1.0 if d >= 0 else -1.0
        D = abs(d)
        u = abs(v)  # now moving towards the target (or at rest)
        if D > 1e-12 or u > 0:
            # peak speed of a triangle profile: from u up to vp then down to 0 over D
            vp = math.sqrt(max(amax * D + 0.5 * u * u, 0.0))
            if vp > vmax:
                vp = vmax
            if u > vp:  # faster than allowed: decelerate to vp first
                dt1 = (u - vp) / amax
                acc1 = -amax
            else:
                dt1 = (vp - u) / amax
                acc1 = amax
            d1 = (u + vp) / 2 * dt1
            dt3 = vp / amax
            d3 = vp / 2 * dt3
            d2 = max(D - d1 - d3, 0.0)
            dt2 = d2 / vp if vp > 0 else 0.0
            xs = x
            if dt1 > 0:
                segs.append((t, xs, s * u, s * acc1))
                xs += s * d1
                t += dt1
            if dt2 > 0:
                segs.append((t, xs, s * vp, 0.0))
                xs += s * d2
                t += dt2
            if dt3 > 0:
                segs.append((t, xs, s * vp, -s * amax))
                t += dt3
        self.segments = segs
        self.t_end = t

    @property
    def duration(self) -> float:
        return self.t_end - self.t0

    def _seg(self, t: float):
        segs = self.segments
        for i in range(len(segs) - 1, -1, -1):
            if t >= segs[i][0]:
                return segs[i]
        return None

    def position(self, t: float) -> float:
        if t >= self.t_end:
            return self.x1
        seg = self._seg(t)
        if seg is None:
            return self.x0
        ts, xs, vs, a = seg
        dt = t - ts
        return xs + vs * dt + 0.5 * a * dt * dt

    def velocity(self, t: float) -> float:
        if t >= self.t_end:
            return 0.0
        seg = self._seg(t)
        if seg is None:
            return 0.0
        ts, _xs, vs, a = seg
        return vs + a * (t - ts)

    def time_at(self, x: float) -> float | None:
        """First time the profile passes position ``x`` (None if it never does)."""
        for i, (ts, xs, vs, a) in enumerate(self.segments):
            te = self.segments[i + 1][0] if i + 1 < len(self.segments) else self.t_end
            dt_max = te - ts
            # solve xs + vs dt + a/2 dt^2 = x on [0, dt_max]
            c = xs - x
            if abs(a) < 1e-15:
                if abs(vs) < 1e-15:
                    if abs(c) < 1e-12:
                        return ts
                    continue
                dt = -c / vs
                roots = [dt]
            else:
                disc = vs * vs - 2 * a * c
                if disc < 0:
                    continue
                r = math.sqrt(disc)
                roots = sorted(((-vs - r) / a, (-vs + r) / a))
            for dt in roots:
                if -1e-12 <= dt <= dt_max + 1e-12:
                    return ts + min(max(dt, 0.0), dt_max)
        return None


def move_time(distance_deg: float, vmax: float, amax: float) -> float:
    """Duration of a rest-to-rest trapezoidal move (used by the firmware for deadlines)."""
    D = abs(distance_deg)
    if D <= 0:
        return 0.0
    if D <= vmax * vmax / amax:  # triangle
        return 2.0 * math.sqrt(D / amax)
    return D / vmax + vmax / amax


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ActuatorParams:
    """Revolute joint actuator (a small geared servo with an absolute magnetic encoder).

    Defaults: 180 deg/s no-load speed after gearing, 720 deg/s^2 (reaches full speed in 0.25 s),
    settle tolerance 0.5 deg held for 50 ms, stall = no progress for 100 ms (a driver's
    following-error trip), mechanical range +-170 deg (a fold-back of 180 is impossible).
    ``static_error_deg`` is a positioning bias (must stay well inside the settle tolerance).
    """

    max_speed_dps: float = 180.0
    accel_dps2: float = 720.0
    settle_tol_deg: float = 0.5
    settle_time_s: float = 0.050
    stall_detect_s: float = 0.100
    range_deg: float = 170.0
    static_error_deg: float = 0.0


@dataclass(frozen=True)
class LatchParams:
    """Tip latch (solenoid-driven pin into the vertex socket, Hall-effect engaged sensor).

    Defaults: engage 80 ms, release 60 ms. The firmware's latch deadline (see
    ``FirmwareConfig.latch_deadline_s``) is 250 ms: a missed latch becomes a fault.
    """

    engage_time_s: float = 0.080
    release_time_s: float = 0.060


@dataclass(frozen=True)
class ChainLineParams:
    """Daisy-chained neighbour line (a level + short serial word, opto-isolated).

    Propagation to the successor takes ``delay_s`` (10 us: a few bit times of a 1 MHz UART).
    """

    delay_s: float = 10e-6


# --------------------------------------------------------------------------------------------
# Interfaces
# --------------------------------------------------------------------------------------------
class Actuator(Protocol):
    params: ActuatorParams

    def set_target(self, angle_deg: float) -> None:
        """Start a trapezoidal move to ``angle_deg`` (ActuatorArrived, then ActuatorSettled)."""

    def hold(self) -> None:
        """Brake: stop where the joint is now and hold it (no further events)."""

    def encoder(self) -> float:
        """Absolute joint angle now, degrees (CCW positive)."""

    @property
    def stalled(self) -> bool: ...

    @property
    def moving(self) -> bool: ...


class Latch(Protocol):
    params: LatchParams

    def engage(self) -> None:
        """Drive the latch pin; LatchEngaged(True) when it seats (only if there is a contact)."""

    def release(self) -> None:
        """Withdraw the pin; LatchEngaged(False) when it is out."""

    @property
    def contact(self) -> bool:
        """Tip contact sensor: the tip touches a vertex."""

    @property
    def engaged(self) -> bool:
        """Engaged sensor: the pin is seated."""


class BoundarySensor(Protocol):
    @property
    def inside(self) -> bool:
        """The tip is over the target region."""


class ChainLine(Protocol):
    @property
    def value_in(self) -> LineValue | None:
        """Level currently driven by the predecessor (the base for the head link)."""

    def set_out(self, value: LineValue | None) -> None:
        """Drive the successor's input (ChainLineIn at the successor after the line delay)."""

    @property
    def is_head(self) -> bool: ...

    @property
    def is_tail(self) -> bool: ...


# --------------------------------------------------------------------------------------------
# Simulated implementations
# --------------------------------------------------------------------------------------------
class SimActuator:
    """Simulated joint actuator of node ``node`` (drives joint ``node-1``) in a World.

    The joint angle of the world is updated at arrival (and at a hold or stall). Fault
    injection: :meth:`jam` (the joint sticks at its current angle: every move stalls).
    A link still inside the spool (its predecessor not laid out) cannot move: it stalls.
    A link whose own latch is engaged cannot move either (the pin holds the tip): it stalls.
    A move whose final pose collides with the structure is blocked: the joint stops short,
    the world records the collision fault, and the actuator reports a stall.
    """

    def __init__(self, node: int, world: "World", scheduler: Scheduler, notify: Notify,
                 params: ActuatorParams = ActuatorParams()):
        self.node = node
        self.world = world
        self.sched = scheduler
        self.notify = notify
        self.params = params
        self._angle = world.joint_angle(node)  # angle when at rest
        self._profile: TrapezoidProfile | None = None
        self._handles: list[Handle] = []
        self._stalled = False
        self._jammed = False
        self.latch: "SimLatch | None" = None  # set by SimLink
        self.boundary: "SimBoundarySensor | None" = None  # set by SimLink
        self.moves = 0

    # -- reading --------------------------------------------------------------------------
    def encoder(self) -> float:
        p = self._profile
        if p is None:
            return self._angle
        return p.position(self.sched.time())

    @property
    def stalled(self) -> bool:
        return self._stalled

    @property
    def moving(self) -> bool:
        p = self._profile
        return p is not None and self.sched.time() < p.t_end

    # -- commands -------------------------------------------------------------------------
    def _cancel(self) -> None:
        for h in self._handles:
            h.cancel()
        self._handles.clear()

    def set_target(self, angle_deg: float) -> None:
        now = self.sched.time()
        x0 = self.encoder()
        v0 = self._profile.velocity(now) if self._profile is not None else 0.0
        self._cancel()
        self._stalled = False
        lim = self.params.range_deg
        target = min(max(angle_deg, -lim), lim)
        blocked = (self._jammed or not self.world.can_move(self.node)
                   or (self.latch is not None and self.latch.engaged))
        if blocked:
            self._freeze(x0)
            self._stall_at(now + self.params.stall_detect_s)
            return
        self.moves += 1
        self.world.lay_out(self.node)
        prof = TrapezoidProfile(now, x0, target + self.params.static_error_deg,
                                self.params.max_speed_dps, self.params.accel_dps2, v0)
        self._profile = prof
        b = self.boundary
        if b is not None and b.lie is None and self.world.has_target:
            # the tip sweeps an arc: its boundary sensor changes where the arc crosses the edge
            for ang, inside in self.world.boundary_crossings(self.node, x0, prof.x1):
                t = prof.time_at(ang)
                if t is not None:
                    self._handles.append(self.sched.call_at(t, b._crossed, inside, ang))
        self._handles.append(self.sched.call_at(prof.t_end, self._arrive))

    def hold(self) -> None:
        self._cancel()
        self._freeze(self.encoder())

    def jam(self, jammed: bool = True) -> None:
        """Fault injection: the joint sticks where it is (a stalled gearbox)."""
        if jammed and self.moving:
            self._cancel()
            self._freeze(self.encoder())
            self._stall_at(self.sched.time() + self.params.stall_detect_s)
        self._jammed = jammed

    def reboot(self) -> None:
        """Power loss of the driver: the brake holds the joint where it is."""
        self.hold()
        self._stalled = False

    # -- internals ------------------------------------------------------------------------
    def _freeze(self, angle: float) -> None:
        self._profile = None
        self._angle = angle
        self.world.set_joint_angle(self.node, angle)

    def _stall_at(self, when: float) -> None:
        def fire():
            self._stalled = True
            self.notify(ActuatorStalled(self._angle))
        self._handles.append(self.sched.call_at(when, fire))

    def _arrive(self) -> None:
        prof = self._profile
        assert prof is not None
        self._handles.clear()
        final = prof.x1
        faults = self.world.set_joint_angle(self.node, final, check=True)
        if faults:
            # blocked by the structure: stop short at the start angle of the move
            self._freeze(prof.x0)
            self._stall_at(self.sched.time() + self.params.stall_detect_s)
            return
        self._profile = None
        self._angle = final
        self.notify(ActuatorArrived(final))
        self._handles.append(self.sched.call_at(self.sched.time() + self.params.settle_time_s,
                                                self._settled))

    def _settled(self) -> None:
        self._handles.clear()
        self.notify(ActuatorSettled(self._angle))


class SimLatch:
    """Simulated tip latch of node ``node``. Fault injection: ``fail`` (never seats)."""

    def __init__(self, node: int, world: "World", scheduler: Scheduler, notify: Notify,
                 params: LatchParams = LatchParams(), engaged: bool = False):
        self.node = node
        self.world = world
        self.sched = scheduler
        self.notify = notify
        self.params = params
        self._engaged = engaged
        self._contact = world.contact_vertex(node) is not None
        self._handle: Handle | None = None
        self.fail = False

    @property
    def contact(self) -> bool:
        return self._contact

    @property
    def engaged(self) -> bool:
        return self._engaged

    def engage(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
        self._handle = self.sched.call_at(self.sched.time() + self.params.engage_time_s,
                                          self._seat)

    def release(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
        self._handle = self.sched.call_at(self.sched.time() + self.params.release_time_s,
                                          self._unseat)

    def _seat(self) -> None:
        self._handle = None
        v = self.world.contact_vertex(self.node)
        if v is None or self.fail or self._engaged:
            return  # no socket under the pin (or a failed solenoid): nothing happens
        self._engaged = True
        self.world.latch(self.node, v)
        self.notify(LatchEngaged(True))

    def _unseat(self) -> None:
        self._handle = None
        if not self._engaged:
            return
        self._engaged = False
        self.world.unlatch(self.node)
        self.notify(LatchEngaged(False))

    def refresh(self) -> None:
        """Re-read the contact sensor from the world (called when the tip moved)."""
        c = self.world.contact_vertex(self.node) is not None
        if c != self._contact:
            self._contact = c
            self.notify(LatchContact(c))


class SimBoundarySensor:
    """Simulated boundary sensor: is node ``node``'s tip over the world's target region.

    Fault injection: ``lie`` (None = truthful, True/False = stuck at that reading).
    """

    def __init__(self, node: int, world: "World", notify: Notify, actuator: SimActuator | None = None):
        self.node = node
        self.world = world
        self.notify = notify
        self.actuator = actuator
        self.lie: bool | None = None
        self._inside = self._read()

    def _read(self) -> bool:
        if self.lie is not None:
            return self.lie
        return bool(self.world.boundary(self.node))

    @property
    def inside(self) -> bool:
        return self._inside

    def read_at(self, angle_deg: float, station: float = 0.0) -> bool:
        """The sensor strip read at ``station`` (link lengths from the hinge; 0 = the tip) with
        the joint at ``angle_deg`` (docs/online.md). A lying sensor lies here too."""
        if self.lie is not None:
            return self.lie
        return bool(self.world.boundary_at(self.node, angle_deg, station))

    def refresh(self) -> None:
        v = self._read()
        if v != self._inside:
            self._inside = v
            ang = self.actuator.encoder() if self.actuator is not None else 0.0
            self.notify(BoundaryChanged(v, ang))

    def _crossed(self, inside: bool, angle: float) -> None:
        """The moving tip crossed the region's edge (scheduled by the actuator)."""
        if self.lie is None and inside != self._inside:
            self._inside = inside
            self.notify(BoundaryChanged(inside, angle))


class SimChainWiring:
    """The chain lines of a whole chain of ``n`` links: link k's output is link k+1's input.

    The base drives the head link's input with ``LineValue(1)``. A value written by link k
    reaches link k+1 after ``params.delay_s`` (scheduled, never recursive, so a cascade down 10^4
    links is 10^4 cheap timer events). ``cut(k)`` breaks the line between k and k+1.
    """

    def __init__(self, n: int, scheduler: Scheduler, params: ChainLineParams = ChainLineParams()):
        self.n = n
        self.sched = scheduler
        self.params = params
        self._in: list[LineValue | None] = [None] * (n + 2)
        self._in[1] = LineValue(1)
        self._notify: dict[int, Notify] = {}
        self._cut: set[int] = set()

    def attach(self, node: int, notify: Notify) -> "SimChainLine":
        self._notify[node] = notify
        return SimChainLine(self, node)

    def cut(self, k: int, cut: bool = True) -> None:
        (self._cut.add if cut else self._cut.discard)(k)

    def _write(self, node: int, value: LineValue | None) -> None:
        succ = node + 1
        if succ > self.n or node in self._cut:
            return
        self.sched.call_at(self.sched.time() + self.params.delay_s, self._deliver, succ, value)

    def _deliver(self, node: int, value: LineValue | None) -> None:
        self._in[node] = value
        cb = self._notify.get(node)
        if cb is not None:
            cb(ChainLineIn(value))


class SimChainLine:
    __slots__ = ("wiring", "node", "out")

    def __init__(self, wiring: SimChainWiring, node: int):
        self.wiring = wiring
        self.node = node
        self.out: LineValue | None = None

    @property
    def value_in(self) -> LineValue | None:
        return self.wiring._in[self.node]

    def set_out(self, value: LineValue | None) -> None:
        self.out = value
        self.wiring._write(self.node, value)

    @property
    def is_head(self) -> bool:
        return self.node == 1

    @property
    def is_tail(self) -> bool:
        return self.node == self.wiring.n or self.node in self.wiring._cut


class SimLink:
    """All the simulated hardware of one link module, wired to a world and a chain wiring."""

    def __init__(self, node: int, world: "World", scheduler: Scheduler, wiring: SimChainWiring,
                 notify: Notify, actuator_params: ActuatorParams = ActuatorParams(),
                 latch_params: LatchParams = LatchParams()):
        self.node = node
        self.world = world
        self.notify = notify
        self.actuator = SimActuator(node, world, scheduler, notify, actuator_params)
        self.latch = SimLatch(node, world, scheduler, notify, latch_params)
        self.actuator.latch = self.latch
        self.boundary = SimBoundarySensor(node, world, notify, self.actuator)
        self.actuator.boundary = self.boundary
        self.line = wiring.attach(node, notify)
        world.attach_sensors(node, self)

    def sensors_changed(self) -> None:
        """Called by the world when this link's tip moved."""
        self.latch.refresh()
        self.boundary.refresh()

    def snapshot(self) -> HardwareState:
        a, l = self.actuator.params, self.latch.params
        return HardwareState(
            encoder_deg=self.actuator.encoder(), latch_engaged=self.latch.engaged,
            latch_contact=self.latch.contact, boundary=self.boundary.inside,
            chain_in=self.line.value_in, is_head=self.line.is_head, is_tail=self.line.is_tail,
            max_speed_dps=a.max_speed_dps, accel_dps2=a.accel_dps2,
            settle_time_s=a.settle_time_s, latch_engage_s=l.engage_time_s)

"""Simulated hardware of a link module: actuator, latch, boundary sensor, chain line.

The implementations of the interfaces of :mod:`link_firmware.hardware`, reading the physical
truth from a :class:`link_firmware.sim.world.World` (the firmware never does). They never tick.
A motion is a :class:`TrapezoidProfile` computed once; its arrival and settle instants are
scheduled through an injected scheduler (anything with ``time()`` and
``call_at(when, callback, *args)``: an asyncio loop, or
:class:`link_firmware.sim.scheduler.ManualScheduler`). The encoder at time ``t`` is evaluated
from the profile. So 10^4 idle links cost nothing.

The physical parameters are :mod:`link_spec`'s (the ones the host plans with);
:class:`ChainLineParams` is the simulated chain line's own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from link_spec import ActuatorParams, LatchParams, LinkParams

from ..events import (
    ActuatorArrived,
    ActuatorSettled,
    ActuatorStalled,
    BoundaryChanged,
    BoundaryRead,
    ChainLineIn,
    HardwareState,
    LatchContact,
    LatchEngaged,
    LineValue,
)
from ..hardware import Handle, Notify, Scheduler

if TYPE_CHECKING:  # pragma: no cover
    from .world import World

__all__ = ["ChainLineParams", "SimActuator", "SimBoundarySensor", "SimChainLine",
           "SimChainWiring", "SimLatch", "SimLink", "TrapezoidProfile"]

# --------------------------------------------------------------------------------------------
# Motion profile
# --------------------------------------------------------------------------------------------
class TrapezoidProfile:
    """1-D trapezoidal (or triangular) velocity profile from ``(x0, v0)`` at ``t0`` to rest at
    ``x1``.

    Piecewise constant acceleration; ``segments`` are ``(t_start, x_start, v_start, a)``.
    If the initial velocity points away from the target or cannot stop in time, it first
    brakes to rest, then does a rest-to-rest profile.
    """

    __slots__ = ("segments", "t0", "t_end", "x0", "x1")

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


@dataclass(frozen=True)
class ChainLineParams:
    """Daisy-chained neighbour line (a level + short serial word, opto-isolated).

    Propagation to the successor takes ``delay_s`` (10 us: a few bit times of a 1 MHz UART).
    """

    delay_s: float = 10e-6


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

    __slots__ = ("_angle", "_handles", "_jammed", "_profile", "_stalled", "boundary", "latch",
                 "moves", "node", "notify", "params", "sched", "world")

    def __init__(self, node: int, world: World, scheduler: Scheduler, notify: Notify,
                 params: ActuatorParams | None = None):
        self.node = node
        self.world = world
        self.sched = scheduler
        self.notify = notify
        self.params = params or ActuatorParams()
        self._angle = world.joint_angle(node)  # angle when at rest
        self._profile: TrapezoidProfile | None = None
        self._handles: list[Handle] = []
        self._stalled = False
        self._jammed = False
        self.latch: SimLatch | None = None  # set by SimLink
        self.boundary: SimBoundarySensor | None = None  # set by SimLink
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

    def swing_above(self, angle_deg: float) -> None:
        """The free link, lifted above the folded layer, swung to ``angle_deg`` and held: a
        station probe that stays at its aim (the firmware times the swing). Nothing of the
        world moves (the link is not in the lattice plane until it folds); the next
        :meth:`set_target` starts from this angle. A link that cannot move stays put."""
        if self.moving or self._jammed or not self.world.can_move(self.node) or \
                (self.latch is not None and self.latch.engaged):
            return
        lim = self.params.range_deg
        self._angle = min(max(float(angle_deg), -lim), lim)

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

    __slots__ = ("_contact", "_engaged", "_handle", "fail", "node", "notify", "params", "sched",
                 "world")

    def __init__(self, node: int, world: World, scheduler: Scheduler, notify: Notify,
                 params: LatchParams | None = None, engaged: bool = False):
        self.node = node
        self.world = world
        self.sched = scheduler
        self.notify = notify
        self.params = params or LatchParams()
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

    __slots__ = ("_inside", "actuator", "lie", "node", "notify", "world")

    def __init__(self, node: int, world: World, notify: Notify,
                 actuator: SimActuator | None = None):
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

    def sense_at(self, angle_deg: float, station: float = 0.0) -> bool:
        """The sensor strip at ``station`` (link lengths from the hinge; 0 = the tip) with the
        joint at ``angle_deg`` (docs/online.md). A lying sensor lies here too."""
        if self.lie is not None:
            return self.lie
        return bool(self.world.boundary_at(self.node, angle_deg, station))

    def read_at(self, angle_deg: float, station: float = 0.0) -> None:
        """The firmware's ``ReadBoundaryAt``: :meth:`sense_at`, answered as ``BoundaryRead``.

        The joint itself does not move in the simulation: the free link hangs above the folded
        layer, so its swing cannot touch the structure (the firmware times the swing)."""
        self.notify(BoundaryRead(self.sense_at(angle_deg, station)))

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

    def __init__(self, n: int, scheduler: Scheduler, params: ChainLineParams | None = None):
        self.n = n
        self.sched = scheduler
        self.params = params or ChainLineParams()
        self._in: list[LineValue | None] = [None] * (n + 2)
        self._in[1] = LineValue(1)
        self._notify: dict[int, Notify] = {}
        self._cut: set[int] = set()

    def attach(self, node: int, notify: Notify) -> SimChainLine:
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
    __slots__ = ("node", "out", "wiring")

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

    __slots__ = ("actuator", "boundary", "latch", "line", "node", "notify", "params", "world")

    def __init__(self, node: int, world: World, scheduler: Scheduler, wiring: SimChainWiring,
                 notify: Notify, params: LinkParams | None = None):
        self.node = node
        self.world = world
        self.notify = notify
        self.params = params = params or LinkParams()
        self.actuator = SimActuator(node, world, scheduler, notify, params.actuator)
        self.latch = SimLatch(node, world, scheduler, notify, params.latch)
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
        return HardwareState(
            encoder_deg=self.actuator.encoder(), latch_engaged=self.latch.engaged,
            latch_contact=self.latch.contact, boundary=self.boundary.inside,
            chain_in=self.line.value_in, is_head=self.line.is_head, is_tail=self.line.is_tail,
            params=self.params)

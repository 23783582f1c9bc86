"""Seeded, composable fault layer for :class:`bus.simbus.SimBus`.

    faults = (FaultLayer(seed=7)
              .loss(0.1)                               # every receiver misses 10 % of frames
              .loss(0.3, rx=5)                         # link 5 alone misses 30 % more
              .burst(0.01, 4, fn="PLAN_CHUNK")          # 1 % of chunks start a 4-frame burst
              .dup(0.01).reorder(0.01).delay(0.002, jitter=0.001, fn="FOLD_DONE")
              .corrupt(0.001)                          # error frame + lost frame
              .cut(5, at=2.0, duration=1.5)            # node 5 off the wire for 1.5 s
              .bus_off(9, at="FOLD_DONE:8", duration=0.5))  # when node 8's FOLD_DONE is seen
    bus = SimBus(faults=faults, seed=7)

or from text: ``parse_fault_spec("loss=0.1,dup=0.01,burst=0.01:4,node=5:cut@2.0+1.5")`` (the
grammar is in docs/faults.md, its parser and checks in :mod:`bus.fault_spec`).

Targeting (keyword arguments of every rule; each takes one value or a collection):
``id`` arbitration IDs, ``fn`` function codes or message names, ``node`` the node bits of the ID
(the sender for link frames, the target for host commands), ``sender`` the sending port (name or
node tag); ``rx`` the receiving port (name or node tag) makes a rule per receiver. Node events
(``cut``, ``bus_off``) select ports by node tag or name. Times are seconds since the bus
started (its first port attached on the running loop); ``at`` may instead be ``"FN:node"``: the
moment that frame first goes on the wire.

Semantics per frame on the wire, in rule order, with one ``random.Random(seed)``:

* ``corrupt``: the frame occupies the bus plus a 14-bit error frame, receivers that ask for
  error frames get one, and the frame is lost (or retransmitted with ``retransmit=True``, as a
  real controller would);
* ``loss`` / ``burst``: no receiver gets it (with ``rx``: only the selected receivers miss it,
  independently);
* ``dup``: delivered, then transmitted again (a late error makes the sender repeat a frame that
  some receivers already took);
* ``reorder``: its delivery is held back until ``depth`` later frames were delivered (or
  ``max_hold`` seconds passed);
* ``delay``: delivered ``delay + U(0, jitter)`` seconds late (with ``rx``: to those receivers).

Every injected fault is counted in ``bus.stats.faults`` (``loss``, ``loss_rx``, ``burst``,
``dup``, ``reorder``, ``delay``, ``corrupt``, ``cut``, ``bus_off``, ``offline_tx``); every rule
counts the frames it matched (``Rule.matched``) and the faults it injected (``Rule.fired``), so
that a rule which never did anything can be named after a run (``bus.fault_spec.idle_rules``).
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Any

from .frame import Frame
from .protocol import FUNCTION_MASK, FUNCTION_SHIFT, NODE_MASK, Fn


class FaultSpecError(ValueError):
    """A fault rule or spec that is malformed or can never do anything (one-line message)."""


def _as_set(v) -> frozenset | None:
    if v is None:
        return None
    if isinstance(v, (str, int)):
        return frozenset([v])
    return frozenset(v)


def _fn_code(v) -> int:
    if isinstance(v, str):
        try:
            return int(Fn[v.upper()])
        except KeyError:
            return int(v, 0)
    return int(v)


class Match:
    """Frame selector: arbitration IDs, function codes, ID node bits, sending port."""

    __slots__ = ("fns", "ids", "nodes", "senders")

    def __init__(self, id=None, fn=None, node=None, sender=None):
        self.ids = _as_set(id)
        f = _as_set(fn)
        self.fns = frozenset(_fn_code(x) for x in f) if f is not None else None
        self.nodes = _as_set(node)
        self.senders = frozenset(str(s) for s in _as_set(sender)) if sender is not None else None

    def __call__(self, frame: Frame, port) -> bool:
        arb = frame.arbitration_id
        if self.ids is not None and arb not in self.ids:
            return False
        if self.fns is not None and ((arb >> FUNCTION_SHIFT) & FUNCTION_MASK) not in self.fns:
            return False
        if self.nodes is not None and (arb & NODE_MASK) not in self.nodes:
            return False
        if self.senders is not None and not port_selected(port, self.senders):
            return False
        return True

    @property
    def any(self) -> bool:
        return self.ids is None and self.fns is None and self.nodes is None and \
            self.senders is None


def port_selected(port, names: frozenset) -> bool:
    """A port is selected by its name or by its node tag (as a string)."""
    return port.name in names or (port.node is not None and str(port.node) in names)


@dataclass
class Rule:
    kind: str
    p: float
    match: Match
    rx: frozenset | None = None
    length: int = 1       # burst length
    depth: int = 1        # reorder depth
    delay: float = 0.0
    jitter: float = 0.0
    retransmit: bool = False
    remaining: int = 0    # burst state
    rx_remaining: dict = field(default_factory=dict)  # per-receiver burst state
    source: str = ""      # the spec item it came from (bus.fault_spec)
    matched: int = 0      # frames on the wire its selectors matched
    fired: int = 0        # faults it injected


class Fate:
    """What the fault layer decided for one frame on the wire."""

    __slots__ = ("corrupt", "delay", "drop", "dup", "reorder", "retransmit", "rx_rules")

    def __init__(self):
        self.corrupt = False
        self.retransmit = False
        self.drop = False
        self.dup = False
        self.delay = 0.0
        self.reorder = 0
        self.rx_rules: list[Rule] = []


@dataclass
class NodeEvent:
    kind: str            # "cut" | "bus_off" (bus level); others are kept for the harness
    node: str
    at: Any              # seconds since start, or "FN:node" trigger
    duration: float | None
    fired: bool = False
    params: dict = field(default_factory=dict)
    source: str = ""     # the spec item it came from (bus.fault_spec)


class FaultLayer:
    """A list of fault rules and node events with one seeded RNG. Builder methods chain."""

    BUS_EVENTS = ("cut", "bus_off")

    def __init__(self, seed: int = 0, max_hold: float = 0.01):
        self.seed = seed
        self.rng = random.Random(seed)
        self.rules: list[Rule] = []
        self.events: list[NodeEvent] = []
        self.extra: list[NodeEvent] = []  # node events for the harness (reboot, stuck, ...)
        self.max_hold = max_hold
        self.bus: Any = None  # the SimBus it is attached to
        self._held: list[list] = []  # [remaining, wire, sender, receivers, deadline handle]
        self._copies: set[int] = set()
        self._triggers: list[NodeEvent] = []

    # -- builders --------------------------------------------------------------------------
    def _add(self, kind, p, rx=None, **kw) -> FaultLayer:
        sel = {k: kw.pop(k) for k in ("id", "fn", "node", "sender") if k in kw}
        if not 0.0 <= p <= 1.0:
            raise FaultSpecError(f"{kind}: probability {p} not in 0..1")
        for name in ("delay", "jitter"):
            v = kw.get(name, 0.0)
            if not (math.isfinite(v) and v >= 0.0):
                raise FaultSpecError(f"{kind}: {name} {v} s must be a finite number >= 0")
        rx_set = _as_set(rx)
        rxs = frozenset(str(x) for x in rx_set) if rx_set is not None else None
        self.rules.append(Rule(kind, p, Match(**sel), rx=rxs, **kw))
        return self

    def loss(self, p: float, *, rx=None, **sel) -> FaultLayer:
        """Lose frames: for all receivers, or (``rx=``) independently per selected receiver."""
        return self._add("loss", p, rx, **sel)

    def burst(self, p: float, length: int, *, rx=None, **sel) -> FaultLayer:
        """With probability p a burst starts that loses this and the next length-1 matching
        frames."""
        if int(length) != length or length < 1:
            raise FaultSpecError(f"burst length must be a whole number >= 1 (got {length})")
        return self._add("burst", p, rx, length=length, **sel)

    def dup(self, p: float, **sel) -> FaultLayer:
        return self._add("dup", p, **sel)

    def reorder(self, p: float, depth: int = 1, **sel) -> FaultLayer:
        if int(depth) != depth or depth < 1:
            raise FaultSpecError(f"reorder depth must be a whole number >= 1 (got {depth})")
        return self._add("reorder", p, depth=int(depth), **sel)

    def delay(self, delay: float, jitter: float = 0.0, p: float = 1.0, *, rx=None,
              **sel) -> FaultLayer:
        return self._add("delay", p, rx, delay=delay, jitter=jitter, **sel)

    def corrupt(self, p: float, retransmit: bool = False, **sel) -> FaultLayer:
        return self._add("corrupt", p, retransmit=retransmit, **sel)

    def cut(self, node, at, duration: float | None) -> FaultLayer:
        """Node (port name or node tag) off the wire from ``at`` for ``duration`` seconds
        (None = for good): it neither sends nor receives; its frames are lost."""
        self.events.append(NodeEvent("cut", str(node), at, duration))
        return self

    def bus_off(self, node, at, duration: float | None) -> FaultLayer:
        """Node goes bus-off: its transmit queue is flushed, it is off the bus for
        ``duration`` and then recovers. ``port.bus_off`` is True meanwhile."""
        self.events.append(NodeEvent("bus_off", str(node), at, duration))
        return self

    def receiver_independent(self) -> bool:
        """True when every receiver meets the same fate for every frame: no rule names
        receivers (``rx``), no node is cut off or goes bus-off. Then one port may take a frame
        for many nodes (a fleet's shared chunk port) without changing a run (tested with
        loss, bursts, duplicates, reordering, delay and corruption together)."""
        return not self.events and all(r.rx is None for r in self.rules)

    # -- wiring (called by SimBus) -----------------------------------------------------------
    def attach(self, bus) -> None:
        self.bus = bus
        bus.faults = self

    def start(self, bus) -> None:
        loop = bus.loop
        for ev in self.events:
            if isinstance(ev.at, (int, float)):
                loop.call_at(bus.t_start + float(ev.at), self._fire, ev)
            else:
                ev.params["trigger"] = self._parse_trigger(ev.at)
                self._triggers.append(ev)

    def _parse_trigger(self, at: str) -> tuple[int, int]:
        fn_s, _, node_s = at.partition(":")
        return _fn_code(fn_s), int(node_s, 0)

    def _fire(self, ev: NodeEvent) -> None:
        bus = self.bus
        sel = frozenset([ev.node])
        ports = [p for p in bus.ports if port_selected(p, sel)]
        ev.fired = True
        for p in ports:
            bus.stats.faults[ev.kind] += 1
            if ev.kind == "bus_off":
                p.bus_off = True
                bus.set_online(p, False, flush=True)
            else:
                bus.set_online(p, False)
        if ev.duration is not None:
            bus.loop.call_at(bus.loop.time() + ev.duration, self._restore, ports)

    def _restore(self, ports) -> None:
        for p in ports:
            p.bus_off = False
            self.bus.set_online(p, True)

    def mark_copy(self, frame: Frame) -> None:
        self._copies.add(id(frame))

    # -- per frame -----------------------------------------------------------------------------
    def on_wire(self, frame: Frame, port, now: float) -> Fate | None:
        if self._triggers:
            arb = frame.arbitration_id
            for ev in list(self._triggers):
                fn, node = ev.params["trigger"]
                if (arb >> FUNCTION_SHIFT) & FUNCTION_MASK == fn and arb & NODE_MASK == node:
                    self._triggers.remove(ev)
                    self._fire(ev)
        is_copy = id(frame) in self._copies
        if is_copy:
            self._copies.discard(id(frame))
        # a gateway's copy of a frame from another segment met its fate there: receiver rules
        # only (the receivers on this segment), so that a rule means what it does on one bus
        forwarded = getattr(port, "forwards", False) and frame.channel is not None \
            and frame.channel != getattr(self.bus, "name", None)
        fate = None
        rng = self.rng
        for r in self.rules:
            if forwarded and r.rx is None:
                continue
            if not r.match(frame, port):
                continue
            r.matched += 1
            if r.rx is not None:
                if fate is None:
                    fate = Fate()
                fate.rx_rules.append(r)
                continue
            k = r.kind
            if k == "burst":
                if r.remaining > 0:
                    r.remaining -= 1
                    hit = True
                elif rng.random() < r.p:
                    r.remaining = r.length - 1
                    hit = True
                else:
                    hit = False
                if hit:
                    r.fired += 1
                    fate = fate or Fate()
                    if not fate.drop:
                        fate.drop = True
                        self.bus.stats.faults["burst"] += 1
                continue
            if rng.random() >= r.p:
                continue
            r.fired += 1
            fate = fate or Fate()
            st = self.bus.stats.faults
            if k == "loss":
                if not fate.drop:
                    fate.drop = True
                    st["loss"] += 1
            elif k == "corrupt":
                fate.corrupt = True
                fate.retransmit = r.retransmit
                st["corrupt"] += 1
            elif k == "dup":
                if not is_copy:
                    fate.dup = True
                    st["dup"] += 1
            elif k == "reorder":
                fate.reorder = max(fate.reorder, r.depth)
                st["reorder"] += 1
            elif k == "delay":
                fate.delay += r.delay + (rng.random() * r.jitter if r.jitter else 0.0)
                st["delay"] += 1
        return fate

    def deliver(self, bus, wire: Frame, sender, fate: Fate) -> None:
        """Deliver a frame that went on the wire, applying its fate."""
        if fate.drop:
            self._release_held(bus)
            return
        receivers = bus._receivers(wire.arbitration_id, sender)
        per_rx_delay: dict[int, float] = {}
        if fate.rx_rules:
            rng = self.rng
            st = bus.stats
            kept = []
            for p in receivers:
                lost = False
                extra = 0.0
                for r in fate.rx_rules:
                    assert r.rx is not None  # rx_rules are the per-receiver rules
                    if not port_selected(p, r.rx) and (
                            "*" not in r.rx or getattr(p, "forwards", False)):
                        continue  # "*": every link (a gateway's forwarding is no receiver)
                    if r.kind in ("loss", "burst"):
                        if r.kind == "burst":
                            left = r.rx_remaining.get(p.name, 0)
                            if left > 0:
                                r.rx_remaining[p.name] = left - 1
                                hit = True
                            elif rng.random() < r.p:
                                r.rx_remaining[p.name] = r.length - 1
                                hit = True
                            else:
                                hit = False
                        else:
                            hit = rng.random() < r.p
                        if hit:
                            r.fired += 1
                            lost = True
                            st.faults["loss_rx" if r.kind == "loss" else "burst"] += 1
                            st.rx_dropped += 1
                            break
                    elif r.kind == "delay" and rng.random() < r.p:
                        r.fired += 1
                        extra += r.delay + (rng.random() * r.jitter if r.jitter else 0.0)
                        st.faults["delay"] += 1
                if not lost:
                    kept.append(p)
                    if extra:
                        per_rx_delay[id(p)] = extra
            receivers = kept
        if fate.reorder:
            h = bus.loop.call_at(bus.loop.time() + self.max_hold, self._flush_one, bus)
            self._held.append([fate.reorder, wire, receivers, h])
            return
        self._send_to(bus, wire, receivers, fate.delay, per_rx_delay)
        self._release_held(bus)

    def _send_to(self, bus, wire, receivers, delay, per_rx_delay) -> None:
        if not delay and not per_rx_delay:
            for p in receivers:
                if p.online:
                    bus.dispatcher.deliver(p, wire)
            return
        loop = bus.loop
        now = loop.time()
        for p in receivers:
            d = delay + per_rx_delay.get(id(p), 0.0)
            if d > 0:
                late = wire.copy(timestamp=now + d)
                loop.call_at(now + d, _late_deliver, bus, p, late)
            elif p.online:
                bus.dispatcher.deliver(p, wire)

    def _release_held(self, bus) -> None:
        if not self._held:
            return
        still = []
        for entry in self._held:
            entry[0] -= 1
            if entry[0] <= 0:
                entry[3].cancel()
                for p in entry[2]:
                    if p.online:
                        bus.dispatcher.deliver(p, entry[1])
            else:
                still.append(entry)
        self._held = still

    def _flush_one(self, bus) -> None:
        now = bus.loop.time()
        still = []
        for entry in self._held:
            if entry[3].when() <= now:
                for p in entry[2]:
                    if p.online:
                        bus.dispatcher.deliver(p, entry[1])
            else:
                still.append(entry)
        self._held = still


def _late_deliver(bus, port, frame: Frame) -> None:
    if port.online:
        bus.dispatcher.deliver(port, frame)


# -- textual spec: bus.fault_spec ----------------------------------------------------------------
def parse_fault_spec(spec: str, seed: int | None = None, max_hold: float = 0.01,
                     **kw) -> FaultLayer:
    """A :class:`FaultLayer` from text (:func:`bus.fault_spec.parse_fault_spec`)."""
    from .fault_spec import parse_fault_spec as parse
    return parse(spec, seed, max_hold, **kw)

"""The chain's network at run time: one bus per segment, their statistics, end-to-end latency.

    net = sim_network(Layout(1000, 32), bitrate=1_000_000, seed=7, faults=layer)
    net.buses[0]                  # segment 0's SimBus ("can0"): the host attaches here
    net.bus_of(40)                # the bus of link 40's controller
    net.add_tap(fn)               # every frame on every segment (frame.channel says which)
    await net.wait_idle()         # no segment busy, no gateway holding a frame
    net.segment_figures()         # frames, load mean and busiest window per segment

A :class:`Network` holds buses in chain order, simulated (:func:`sim_network`) or python-can
channels (one :class:`bus.pcan.PcanBus` each); the gateways (:mod:`bus.gateway_shell`, built by
whoever builds the links) register with it. Each segment is a bus of its own: its own
arbitration, bit timing, statistics and fault layer, not one bus with labels.

Memory: a segment beyond the host's keeps :class:`SegmentStats` (the busiest window and the
current one, frames per function) instead of a load window and a counter per ID for the whole
run: 10^5 links make 3,226 segments, nearly all carrying traffic for the whole fold.
"""
from __future__ import annotations

import asyncio
import dataclasses
from collections import Counter
from collections.abc import Callable
from typing import Any

from .faults import FaultLayer, NodeEvent
from .frame import Frame
from .gateway import HOST_FUNCTIONS, LINK_FUNCTIONS
from .interface import BusLost
from .network import Layout
from .protocol import Fn, function_of, make_id, node_of
from .stats import BusStats

__all__ = ["EndToEnd", "Network", "SegmentStats", "busiest", "clone_faults", "merge_faults",
           "sim_network"]


class _PerFunction(Counter):
    """``per_id`` of a :class:`SegmentStats`: counts by function code (the node bits set to
    0), so that ``per_function()`` still works, in a few entries."""

    def __getitem__(self, arb: int) -> int:
        return super().__getitem__(make_id(function_of(arb)))

    def __setitem__(self, arb: int, v: int) -> None:
        super().__setitem__(make_id(function_of(arb)), v)


class SegmentStats(BusStats):
    """:class:`bus.stats.BusStats` in constant memory: no load series, the busiest window
    kept as it goes (``load_max``, ``load_max_at``), frames per function instead of per ID."""

    def __init__(self, window: float):
        super().__init__(window)
        self.per_id = _PerFunction()
        self._cur = -1
        self._cur_busy = 0.0
        self._max = 0.0
        self._max_i = 0

    def _add(self, i: int, x: float) -> None:
        if i != self._cur:
            self._cur = i
            self._cur_busy = 0.0
        self._cur_busy += x
        if self._cur_busy > self._max:
            self._max = self._cur_busy
            self._max_i = i

    def load_series(self) -> list[tuple[float, float]]:
        return []

    def load_max(self) -> float:
        return self._max / self.window

    def load_max_at(self) -> float:
        return (self.t0 or 0.0) + self._max_i * self.window


def busiest(st: BusStats) -> tuple[float, float]:
    """(load, start time) of the busiest window of a bus's statistics."""
    return st.load_max(), st.load_max_at()


class Network:
    """Buses in chain order (segment 0 first, the host's); ``names`` the interfaces a log
    calls them (``can0``, ``can1``, ... by default, as ``candump -l any`` writes)."""

    def __init__(self, layout: Layout, buses: list[Any], names: list[str] | None = None):
        if len(buses) != layout.n_segments:
            raise ValueError(f"{layout.n_segments} segments need as many buses "
                             f"(got {len(buses)})")
        self.layout = layout
        self.buses = list(buses)
        self.names = list(names) if names is not None else [f"can{j}"
                                                             for j in range(len(buses))]
        self.gateways: dict[int, Any] = {}   # gateway link -> its shell
        self._loss_listeners: list[Callable[[BusLost], None]] = []
        self._lost: BusLost | None = None
        self._listening = False
        self.fault_copies: list[FaultLayer] = []   # the segments' fault layers but the first

    # -- buses ------------------------------------------------------------------------------
    @property
    def host_bus(self) -> Any:
        return self.buses[0]

    @property
    def bitrate(self) -> int:
        return int(self.buses[0].bitrate)

    @property
    def name(self) -> str:
        return " + ".join(self.names)

    def bus_of(self, position: int) -> Any:
        return self.buses[self.layout.segment_of(position)]

    def add_gateway(self, node: int, shell: Any) -> None:
        self.gateways[node] = shell

    def add_tap(self, fn: Callable[[Frame], None]) -> None:
        """``fn(frame)`` for every frame on every segment (``frame.channel``: the bus)."""
        for b in self.buses:
            b.add_tap(fn)

    def remove_tap(self, fn: Callable[[Frame], None]) -> None:
        for b in self.buses:
            try:
                b.remove_tap(fn)
            except ValueError:
                pass

    # -- loss -------------------------------------------------------------------------------
    @property
    def lost(self) -> BusLost | None:
        for b in self.buses:
            if getattr(b, "lost", None) is not None:
                return b.lost
        return None

    def add_loss_listener(self, fn: Callable[[BusLost], None]) -> None:
        """``fn(lost)`` once, when the first segment's bus is lost."""
        if self._lost is not None:
            fn(self._lost)
            return
        self._loss_listeners.append(fn)
        if not self._listening:
            self._listening = True
            for j, b in enumerate(self.buses):
                b.add_loss_listener(lambda lost, j=j: self._on_lost(j, lost))

    def _on_lost(self, j: int, lost: BusLost) -> None:
        if self._lost is not None:
            return
        self._lost = lost if j == 0 else BusLost(f"segment {j} ({self.names[j]}): "
                                                 f"{lost.cause}", lost.exc)
        for fn in self._loss_listeners:
            fn(self._lost)
        self._loss_listeners.clear()

    # -- idle and close ---------------------------------------------------------------------
    @property
    def holding(self) -> int:
        """Frames the gateways hold (processing or queued)."""
        return sum(g.holding for g in self.gateways.values())

    async def wait_idle(self) -> None:
        """Until no segment has a frame queued or on the wire and no gateway holds one."""
        while True:
            for b in self.buses:
                await b.wait_idle()
            if not self.holding and all(getattr(b, "idle", True) for b in self.buses):
                return
            await asyncio.sleep(1e-5)

    def close(self) -> None:
        for b in self.buses:
            b.close()

    # -- figures ----------------------------------------------------------------------------
    def segment_figures(self, link_metres: float | None = None) -> list[dict]:
        """Per segment: its interface, links, nodes, cable (with ``link_metres``), frames,
        load mean (first to last frame) and the busiest window (load, start time)."""
        out = []
        lay = self.layout
        for j, b in enumerate(self.buses):
            st = b.stats
            first, last = lay.segments[j]
            peak, at = busiest(st)
            d = {"segment": j, "interface": self.names[j], "links": [first, last],
                 "nodes": lay.nodes_on(j), "frames": st.frames,
                 "load_mean": st.load_mean(), "load_max": peak,
                 "load_max_at_s": at, "error_frames": st.error_frames,
                 "tx_dropped": st.tx_dropped}
            if link_metres is not None:
                d["cable_m"] = round(lay.links_on(j) * link_metres, 6)
            out.append(d)
        return out

    def gateway_totals(self) -> dict:
        """Frames the gateways forwarded (copies), dropped on full queues, the deepest queue,
        the frames only a forger could have sent, over all gateways; the dead ones."""
        fwd = drop = own = 0
        qmax = 0
        dead = []
        mis = kept = 0
        summary = False
        for node, g in sorted(self.gateways.items()):
            c = g.core
            fwd += c.forwarded[0] + c.forwarded[1]
            drop += c.dropped[0] + c.dropped[1]
            own += c.local
            qmax = max(qmax, *c.queue_max)
            mis += c.counters.get("suspicious", 0)
            kept += c.counters.get("summarised", 0)
            summary = summary or c.cfg.summary
            if c.dead:
                dead.append(node)
        out = {"forwarded": fwd, "dropped": drop, "own_frames": own, "queue_max": qmax,
               "suspicious": mis, "dead": dead}
        if summary:  # FOLD_DONEs a gateway kept on its DOWN segment (summary forwarding)
            out["summarised"] = kept
        return out

    def wire_frames(self) -> int:
        return sum(b.stats.frames for b in self.buses)


# -- the simulated network ---------------------------------------------------------------------
def sim_network(layout: Layout, *, bitrate: int = 1_000_000, seed: int = 0,
                faults: FaultLayer | None = None, stats_window: float = 0.1) -> Network:
    """A :class:`bus.simbus.SimBus` per segment, named ``can0``, ``can1``, .... ``faults``
    applies to every segment: segment 0 gets the layer itself (a flat network is exactly the
    single bus it always was), every other one a copy (:func:`clone_faults`) with its own
    seed; :func:`merge_faults` adds the copies' counts back after the run."""
    from .simbus import SimBus
    buses = []
    for j in range(layout.n_segments):
        fl = faults if j == 0 or faults is None else clone_faults(faults, j)
        b = SimBus(bitrate, seed=seed + j, stats_window=stats_window, name=f"can{j}")
        if j > 0:
            b.stats = SegmentStats(stats_window)
        if fl is not None:  # attached once the stats are the segment's (they count faults)
            fl.attach(b)
        buses.append(b)
    net = Network(layout, buses)
    net.fault_copies = [b.faults for b in buses[1:] if b.faults is not None]
    return net


def clone_faults(layer: FaultLayer, segment: int) -> FaultLayer:
    """The same rules and bus events (``cut``, ``bus_off``: they fire on whichever segment
    holds the port) with fresh counters and the seed of ``segment``; no hardware events
    (the harness applies those once)."""
    c = FaultLayer(seed=layer.seed * 1_000_003 + segment, max_hold=layer.max_hold)
    c.rules = [dataclasses.replace(r, remaining=0, rx_remaining={}, matched=0, fired=0)
               for r in layer.rules]
    c.events = [NodeEvent(e.kind, e.node, e.at, e.duration, source=e.source)
                for e in layer.events]
    hook = getattr(layer, "on_clone", None)  # whoever watches the layer watches its copies
    if hook is not None:
        hook(c)
    return c


def merge_faults(layer: FaultLayer, copies: list[FaultLayer]) -> None:
    """Add what the copies of ``layer`` matched and injected to its own counts (so that
    :func:`bus.fault_spec.idle_rules` speaks of the whole network)."""
    for c in copies:
        for r, rc in zip(layer.rules, c.rules, strict=True):
            r.matched += rc.matched
            r.fired += rc.fired
        for e, ec in zip(layer.events, c.events, strict=True):
            e.fired = e.fired or ec.fired
        c.rules = []
        c.events = []


# -- end-to-end latency ------------------------------------------------------------------------
class _Latency:
    __slots__ = ("max", "n", "total")

    def __init__(self) -> None:
        self.n = 0
        self.total = 0.0
        self.max = 0.0

    def add(self, dt: float) -> None:
        self.n += 1
        self.total += dt
        if dt > self.max:
            self.max = dt

    def to_json(self) -> dict:
        return {"frames": self.n, "mean_s": self.total / self.n if self.n else None,
                "max_s": self.max if self.n else None}


_ESTOP = int(Fn.ESTOP)
_CHUNK = int(Fn.PLAN_CHUNK)
_KEEP = 50_000


class EndToEnd:
    """Latency of the frames that cross the whole chain, from the end of a frame on one end
    segment's wire to the end of its copy on the other's: the host's broadcasts (and every
    ESTOP, on its own) from segment 0 to the last segment, the last segment's links' reports
    to segment 0. A copy is matched to the latest original with its ID and data: a resend
    replaces a frame whose copy never came, so a lost frame does not count as a slow one."""

    def __init__(self, network: Network):
        self.down = _Latency()
        self.estop = _Latency()
        self.up = _Latency()
        self._down: dict = {}
        self._up: dict = {}
        lay = network.layout
        self.active = lay.n_segments > 1
        if not self.active:
            return
        self._far_first = lay.segments[-1][0]
        network.buses[0].add_tap(self._on_first)
        network.buses[-1].add_tap(self._on_last)

    @staticmethod
    def _remember(d: dict, key, t: float) -> None:
        if key in d:
            del d[key]  # a resend: the copy of the earlier one never came (lost, filtered)
        elif len(d) >= _KEEP:  # copies that never come (a dead gateway)
            for k in list(d)[:_KEEP // 4]:
                del d[k]
        d[key] = t

    @staticmethod
    def _match(d: dict, key) -> float | None:
        return d.pop(key, None)

    def _on_first(self, f: Frame) -> None:
        if f.is_error:
            return
        arb = f.arbitration_id
        fn = function_of(arb)
        key = (arb, f.data)
        if fn in HOST_FUNCTIONS:
            if fn == _ESTOP or fn == _CHUNK or node_of(arb) == 0:
                self._remember(self._down, key, f.timestamp)
        elif fn in LINK_FUNCTIONS:
            t = self._match(self._up, key)
            if t is not None:
                self.up.add(f.timestamp - t)

    def _on_last(self, f: Frame) -> None:
        if f.is_error:
            return
        arb = f.arbitration_id
        fn = function_of(arb)
        key = (arb, f.data)
        if fn in HOST_FUNCTIONS:
            t = self._match(self._down, key)
            if t is not None:
                (self.estop if fn == _ESTOP else self.down).add(f.timestamp - t)
        elif fn in LINK_FUNCTIONS and node_of(arb) >= self._far_first:
            self._remember(self._up, key, f.timestamp)

    def to_json(self) -> dict:
        return {"host_to_far_end": self.down.to_json(), "estop_to_far_end": self.estop.to_json(),
                "far_end_to_host": self.up.to_json()}

"""The simulation rig: the network (one bus, or segments joined by gateways), one world, a
fleet of link emulators on it, and a log.

    async with SimRig(n_links, world, seed=7, faults="loss=0.05", log="run.log") as rig:
        rig.attach_host(shell)               # the host hears the chain from power-on
        await rig.power_on()                 # the chain numbers itself; rig.t0 is now
        outcome = await shell.run(timeout)
        await rig.linger(outcome.ok)         # the last frames go out; links hold still
        structure = rig.fleet.structure()    # the world as it physically is
    rig.log_fields()                         # {"log": ..., "log_frames": ...} after the close

Every simulation (``chainfold run``, ``run --online``, ``replay --reinject``) is built and torn
down here, the same way: a :class:`bus.simbus.SimBus` with the seeded fault layer (or a bus
given, e.g. a python-can interface: then it is the caller's to close), a candump recorder, the
:class:`link_firmware.sim.Fleet` of ``n_links`` links in the world (their hardware by
``params``, the links' data sheet :class:`link_spec.LinkParams`; the fleet is built here and
nowhere else), the node events of the fault spec (reboots, stuck actuators, failed latches,
lying sensors, dead gateways). What runs on the bus (a host core, a replayed log) is the
caller's; a host sends through :meth:`SimRig.secure_bus`, which adds the AUTH frames
(:mod:`bus.secoc`) with the key the links hold.

``layout`` (a :class:`bus.network.Layout`; None: one flat bus) makes the network: a SimBus per
segment (``rig.network``, :mod:`bus.segments`), each with its own copy of the fault layer, the
gateway links as gateway modules of the fleet, one log with each segment as its own interface,
and the end-to-end latency measured (``rig.e2e``). ``rig.bus`` is always the host's segment.
"""
from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from bus.network import Layout
from bus.secoc import Authenticator, SecureBus, provisioned_key
from link_spec import LinkParams

from .collector import QuietCollector

NODE_EVENTS = ("reboot", "stuck", "jam", "latch_fail", "sensor_lie", "gateway_dead")


class SimRig:
    """See the module docstring. ``shared_chunks`` (None: for more than 2,000 links without
    faults, or with faults that hit every receiver alike, ``FaultLayer.receiver_independent``)
    delivers plan chunks to all links through one port. ``params``: the links' data
    sheet (None: :class:`link_spec.LinkParams`'s defaults); ``key``: the key the links hold
    (None: :func:`bus.secoc.provisioned_key`)."""

    loop: asyncio.AbstractEventLoop  # the running loop, from ``async with`` on

    def __init__(self, n_links: int, world: Any, *, seed: int = 0, bitrate: int = 1_000_000,
                 faults: Any = None, log: str | None = None, bus: Any = None,
                 shared_chunks: bool | None = None, log_epoch: float | None = None,
                 params: LinkParams | None = None, key: bytes | None = None,
                 layout: Layout | None = None, gateway: Any = None):
        self.n = int(n_links)
        self.layout = layout if layout is not None else Layout.flat(self.n)
        if self.layout.n_links != self.n:
            raise ValueError(f"the layout is of {self.layout.n_links} links, the chain of "
                             f"{self.n}")
        self.gateway = gateway  # bus.gateway.GatewayConfig of every gateway (None: defaults)
        self.world = world
        self.params = params if params is not None else LinkParams()
        self.key = key if key is not None else provisioned_key()
        self.seed = seed
        self.faults = _faults(faults, seed)
        self.log = log
        self.log_epoch = log_epoch  # None: bus.logs.SIM_LOG_EPOCH
        self.given_bus = bus
        self.bitrate = int(getattr(bus, "bitrate", None) or bitrate) if bus is not None \
            else bitrate
        self.shared_chunks = (self.n > 2000 and (self.faults is None or
                                                 self.faults.receiver_independent())) \
            if shared_chunks is None else shared_chunks
        self.bus: Any = None
        self.network: Any = None
        self.e2e: Any = None
        self.fleet: Any = None
        self.rec: Any = None
        self.t0 = 0.0
        self.wall0 = time.perf_counter()
        self._closers: list[Callable[[], Any]] = []
        self._log_count = 0
        self._gc = QuietCollector()  # the fleet is left out of the collector's traversals

    # -- lifecycle --------------------------------------------------------------------------
    async def __aenter__(self) -> SimRig:
        self.loop = asyncio.get_running_loop()
        self.t0 = self.loop.time()
        self._gc.__enter__()
        try:
            return self._build()
        except BaseException:
            self._gc.__exit__()
            raise

    def _build(self) -> SimRig:
        from bus.segments import EndToEnd, Network, sim_network
        from link_firmware.firmware import FirmwareConfig
        from link_firmware.sim import Fleet
        given = self.given_bus
        if given is None:
            self.network = sim_network(self.layout, bitrate=self.bitrate, seed=self.seed,
                                       faults=self.faults)
        elif hasattr(given, "buses"):  # a network of python-can channels
            self.network = given
        else:
            self.network = Network(Layout.flat(self.n), [given])
        if self.network.layout.n_links != self.n:
            raise ValueError(f"the network is laid out for {self.network.layout.n_links} "
                             f"links, the chain has {self.n}")
        self.layout = self.network.layout
        self.bus = self.network.host_bus
        segmented = self.layout.n_segments > 1
        if self.log:
            from bus.logs import LogRecorder
            self.rec = LogRecorder(self.network if segmented else self.bus, self.log,
                                   time_offset=self.log_epoch)
        self.e2e = EndToEnd(self.network)
        self.fleet = Fleet(self.bus, self.n, world=self.world, params=self.params,
                           config=FirmwareConfig(key=self.key),
                           shared_chunks=self.shared_chunks,
                           network=self.network if segmented else None, gateway=self.gateway)
        return self

    async def __aexit__(self, *exc) -> None:
        self._gc.__exit__()
        if self.rec is not None:
            self.rec.close()
            self._log_count = self.rec.count
        if self.given_bus is None:
            self.network.close()  # the rig's own buses: every port at once
        self.fleet.close()  # a bus given: the fleet's ports one by one
        for close in self._closers:
            close()
        if self.faults is not None and self.network.fault_copies:
            from bus.segments import merge_faults
            merge_faults(self.faults, self.network.fault_copies)

    def attach_host(self, shell: Any) -> Any:
        """Attach ``shell`` (anything with ``attach()`` and ``close()``, e.g. a
        :class:`host_planner.host.HostShell`) now, before power-on; closed with the rig."""
        shell.attach()
        self._closers.append(shell.close)
        return shell

    def secure_bus(self, epoch: int = 1) -> SecureBus:
        """The rig's bus for a host: what the host sends carries AUTH frames with the links'
        key, in ``epoch`` (opened by NMT open_session before the first of them)."""
        return SecureBus(self.bus, Authenticator(self.key, epoch=epoch))

    def start(self) -> None:
        """Power the chain on now (cold: it enumerates itself along the chain line) and
        schedule the fault spec's node events; ``t0`` is now."""
        self.fleet.start()
        self._gc.freeze()
        self.t0 = self.loop.time()
        if self.faults is not None and getattr(self.faults, "extra", None):
            schedule_node_events(self, self.faults.extra)

    async def power_on(self, settle_s: float | None = None) -> None:
        """Power the chain on and wait until it has numbered itself and the bus is quiet (the
        operator starts the host then); ``t0`` is that moment. Node events are scheduled."""
        self.fleet.start()
        self._gc.freeze()  # the fleet is built and attached: nothing of it is garbage
        await asyncio.sleep(settle_s if settle_s is not None else 0.01 + 20e-6 * self.n)
        await self.network.wait_idle()
        self.t0 = self.loop.time()
        if self.faults is not None and getattr(self.faults, "extra", None):
            schedule_node_events(self, self.faults.extra)

    async def linger(self, ok: bool) -> None:
        """Let the last frames (ESTOPs, late answers) go out; after a halt, 3 s for any link
        that missed the stop to show itself."""
        await asyncio.sleep(0.05 if ok else 3.0)
        await self.network.wait_idle()

    # -- figures ----------------------------------------------------------------------------
    def at(self, t: float, fn: Callable, *args) -> None:
        """Call ``fn(*args)`` at simulated time ``t`` (seconds from now)."""
        self.loop.call_at(self.loop.time() + t, fn, *args)

    def bus_figures(self, n_links: int) -> dict:
        """Frames, frames per link of ``n_links``, bus load (mean from the first to the last
        frame; busiest 100 ms window). On a segmented network: the frames the links and the
        host sent (the gateways' copies not counted again), the load of the busiest segment,
        and every segment's own figures under ``network``."""
        st = self.bus.stats
        if self.layout.n_segments == 1:
            return {"frames": st.frames, "frames_per_link": st.frames / max(1, n_links),
                    "bus_load_mean": st.load_mean(), "bus_load_max": st.load_max()}
        net = self.network
        gw = net.gateway_totals()
        frames = net.wire_frames() - gw["forwarded"]
        segs = net.segment_figures()
        return {"frames": frames, "frames_per_link": frames / max(1, n_links),
                "bus_load_mean": max(s["load_mean"] for s in segs),
                "bus_load_max": max(s["load_max"] for s in segs)}

    def network_figures(self, link_metres: float | None = None) -> dict:
        """The report's ``network``: the layout, every segment's frames and load (mean and
        busiest window), the gateways' forwarding, and the end-to-end latency."""
        lay = self.layout
        net = self.network
        d = {**lay.to_json(), "bitrate": self.bitrate, "nodes_max": max(
            lay.nodes_on(j) for j in range(lay.n_segments))}
        if link_metres is not None:
            d["link_metres"] = link_metres
            d["cable_m_max"] = round(max(lay.links_on(j) for j in range(lay.n_segments))
                                     * link_metres, 6)
        d["wire_frames"] = net.wire_frames()
        d["gateway_totals"] = net.gateway_totals()
        d["latency"] = self.e2e.to_json() if self.e2e is not None and self.e2e.active else None
        d["per_segment"] = net.segment_figures(link_metres)
        return d

    def link_faults(self) -> list[tuple[int, str]]:
        """``(position, fault code name)`` of the links that reported a fault (an ESTOP
        afterwards leaves them estopped with the code kept)."""
        return [(i, sh.fw.fault_code.name) for i, sh in enumerate(self.fleet, start=1)
                if int(sh.fw.fault_code) != 0]

    def fault_figures(self, structure: Any) -> dict:
        """The ``faults`` fields every report shares (over every segment)."""
        from collections import Counter
        injected: Counter = Counter()
        errors = 0
        for b in self.network.buses:
            injected.update(b.stats.faults)
            errors += b.stats.error_frames
        injected_d = dict(injected)
        return {"link_faults": len(self.link_faults()), "world_faults": len(structure.faults),
                "reboots": sum(sh.reboots for sh in self.fleet),
                "injected": sum(injected_d.values()), "injected_by_kind": injected_d,
                "error_frames": errors}

    def moving(self) -> int:
        """Links moving, settling or latching now (after a halt: must be 0)."""
        from bus.protocol import State
        return sum(1 for sh in self.fleet if sh.fw.state in (State.moving, State.settling,
                                                             State.latching))

    def frames_by_message(self) -> dict:
        return dict(sorted(self.bus.stats.per_function().items()))

    def log_fields(self) -> dict:
        """``log`` and ``log_frames`` (after the rig is closed: the recorder is flushed)."""
        return {"log": str(self.log), "log_frames": self._log_count} if self.log else {}

    def wall_time(self) -> float:
        return time.perf_counter() - self.wall0


def _faults(faults: Any, seed: int) -> Any:
    """A fault layer from a spec string (``docs/faults.md``), or what was given."""
    if isinstance(faults, str):
        from bus.faults import parse_fault_spec
        return parse_fault_spec(faults, seed=seed) if faults.strip() else None
    return faults


def schedule_node_events(rig: Any, events) -> None:
    """Hardware events of a fault spec (``node=5:reboot@2.0``, ``node=7:stuck@FOLD_DONE:6``,
    ``node=4:latch_fail``, ``node=3:sensor_lie@1+2``): at a time since the bus started, or
    when a frame first goes on the wire; ``+DURATION`` undoes it (a reboot: time off the bus).
    ``node=31:gateway_dead@T``: the gateway module at link 31 loses power for good (its link
    and both its controllers: the chain is split there). ``rig``: anything with ``fleet``,
    ``loop`` and ``bus`` (and ``network``: the trigger frames are looked for on every
    segment)."""
    from bus.faults import FaultSpecError
    from bus.protocol import Fn, make_id
    fleet, loop, bus = rig.fleet, rig.loop, rig.bus
    net = getattr(rig, "network", None) or bus
    triggers: dict[int, list] = {}
    for ev in events:
        kind = ev.kind.replace("-", "_")
        if kind not in NODE_EVENTS:
            raise FaultSpecError(f"unknown node event {ev.kind!r} (have: cut, busoff, "
                                 f"{', '.join(NODE_EVENTS)})")
        name = str(ev.node)
        k = int(name[4:] if name.startswith("link") else name, 0)
        if not 1 <= k <= fleet.n:
            raise FaultSpecError(f"node event on link {k}: the chain has {fleet.n} links")
        if kind == "gateway_dead":
            gws = sorted(getattr(fleet, "gateways", {}))
            if k not in gws:
                raise FaultSpecError(
                    f"node={k}:gateway_dead: link {k} is not a gateway ("
                    + (f"the gateways: {_ranges(gws)})" if gws else "a flat bus has none)"))
        fire = _node_event(fleet, loop, bus, kind, k, ev.duration)
        at = ev.at
        if at is None or isinstance(at, (int, float)):
            loop.call_at(bus.t_start + float(at or 0.0), fire)
        else:
            fn_s, _, node_s = str(at).partition(":")
            fn = int(fn_s, 0) if fn_s[:1].isdigit() else int(Fn[fn_s.upper()])
            triggers.setdefault(make_id(fn, int(node_s, 0)), []).append(fire)
    if triggers:
        def tap(frame):
            fs = triggers.pop(frame.arbitration_id, None)
            if fs:
                for f in fs:
                    loop.call_soon(f)
        net.add_tap(tap)


def _node_event(fleet, loop, bus, kind: str, k: int, dur: float | None) -> Callable[[], None]:
    def fire():
        bus.stats.faults[kind] += 1
        if kind == "reboot":
            fleet.reboot(k, down_s=dur)
            return
        if kind == "gateway_dead":
            fleet.power_off(k)
            return
        if kind in ("stuck", "jam"):
            fleet.jam(k, True)
            undo = (fleet.jam, k, False)
        elif kind == "latch_fail":
            fleet.fail_latch(k, True)
            undo = (fleet.fail_latch, k, False)
        else:
            was = fleet.hardware(k).boundary.inside
            fleet.lie_boundary(k, not was)
            undo = (fleet.lie_boundary, k, None)
        if dur is not None:
            loop.call_later(dur, *undo)
    return fire


def _ranges(nodes: list[int]) -> str:
    """``31, 62, 93`` (or the first few and the count)."""
    shown = ", ".join(str(k) for k in nodes[:6])
    return shown if len(nodes) <= 6 else f"{shown}, ... ({len(nodes)} in all)"


__all__ = ["NODE_EVENTS", "SimRig", "schedule_node_events"]

"""One process, one simulated bus: the fleet of link emulators, the world, and the host.

    report = simulate(plan, seed=7, log="run.log")          # virtual time (fast-forward)
    report = simulate(plan, realtime=True)                  # the same on the real clock

The host (:mod:`host_planner.host`) only sees the bus; the fleet (:mod:`link_firmware.sim`)
only sees the bus and its simulated hardware, which reads the world. The rig
(:class:`chainfold.sim.rig.SimRig`) builds bus, world and fleet; this module puts the host on it,
runs the host to its outcome, then checks the world's physical structure (joint positions in
chain order, latch contacts, collisions) against the plan, and returns the report
(``chainfold run --report``).
"""
from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from host_planner.host import Expectation, HostConfig, HostCore, HostShell
from host_planner.host.events import Core
from host_planner.host.timing import actuation_bound
from link_spec import LinkParams

from .rig import SimRig


def plan_actuation_bound(expect: Expectation, model: LinkParams | None = None) -> float:
    return actuation_bound(expect.node_turns(), expect.contacts, model or LinkParams())


@dataclass
class SimContext:
    """What a ``setup`` hook gets: everything built, nothing run yet."""

    bus: Any
    fleet: Any
    world: Any
    host: Core  # a HostCore, or an OnlineHostCore (chainfold.sim.online)
    shell: HostShell
    loop: asyncio.AbstractEventLoop
    expect: Expectation | None  # None online: no plan to expect

    def at(self, t: float, fn: Callable, *args) -> None:
        """Call ``fn(*args)`` at simulated time ``t`` (seconds from the start)."""
        self.loop.call_at(self.loop.time() + t, fn, *args)


def world_check(structure, expect: Expectation, n: int) -> list[str]:
    """Differences between the world's structure and the plan (empty: identical)."""
    bad = []
    if structure.faults:
        f = structure.faults[0]
        bad.append(f"world fault {f.kind}: link {f.node} vs {f.other} "
                   f"({len(structure.faults)} in all)")
    if structure.laid != n:
        bad.append(f"{structure.laid} links laid out, the plan has {n}")
        return bad
    V = np.asarray(structure.vertices, float)
    P = np.asarray(expect.vertices, float)
    if V.shape != P.shape:
        bad.append(f"world has {len(V)} vertices, the plan {len(P)}")
        return bad
    err = np.hypot(*(V - P).T)
    tol = 0.02 * expect.link_length
    if err.max() > tol:
        k = int(np.argmax(err > tol))
        bad.append(f"joint p{k} is at ({V[k][0]:.4g}, {V[k][1]:.4g}), the plan says "
                   f"({P[k][0]:.4g}, {P[k][1]:.4g})")
    # latch contacts: the same nodes, each latched onto a vertex where the plan puts its tip
    # (several chain vertices may share a lattice point: any of them is the same socket)
    want = {k for k, _j in expect.expected_latches()}
    got = {}
    for k, j in structure.latches:
        got[int(k)] = int(j)
    missing = sorted(want - set(got))
    extra = sorted(set(got) - want)
    wrong = [k for k, j in got.items() if k in want and
             float(np.hypot(*(V[j] - P[k]))) > tol]
    if missing or extra or wrong:
        bad.append(f"latch contacts differ from the plan: missing at links {missing[:5]}, "
                   f"unexpected at links {extra[:5]}, elsewhere at links {sorted(wrong)[:5]}")
    return bad


async def simulate_async(plan: Any, *, seed: int = 0, bitrate: int = 1_000_000,
                         log: str | None = None, faults: Any = None, links: int | None = None,
                         target: Any = None, config: HostConfig | None = None,
                         setup: Callable[[SimContext], Any] | None = None,
                         progress: Callable[[dict], None] | None = None,
                         progress_interval: float = 1.0, timeout: float | None = None,
                         shared_chunks: bool | None = None,
                         power_on_s: float | None = None, bus: Any = None,
                         log_epoch: float | None = None, layout: Any = None,
                         gateway: Any = None, link_metres: float | None = None,
                         key: bytes | None = None) -> dict:
    """Build bus + fleet + world + host on the running loop, fold, return the report.

    ``bus``: an open bus to use instead of a new SimBus (e.g. a ``bus.pcan.PcanBus``, or a
    :class:`bus.segments.Network` of them; then ``seed`` and ``faults`` do not apply).
    ``layout``: a :class:`bus.network.Layout` of segments and gateways (None: one flat bus);
    ``gateway``: every gateway's :class:`bus.gateway.GatewayConfig`; ``link_metres``: the
    modules' length, for the report's cable figures. ``setup(ctx)`` runs once everything is
    built (fault injection: ``ctx.at(t, ctx.fleet.jam, 5)``). ``progress(dict)`` is called
    every ``progress_interval`` simulated seconds. ``key``: the key the links and the host
    share (None: :func:`bus.secoc.provisioned_key`).
    """
    from bus.gateway import GatewayConfig
    from link_firmware.sim import World

    expect = Expectation.from_plan(plan)
    n = expect.n_links
    model = LinkParams()  # the links' data sheet: the simulated hardware's and the host's
    world = World.from_plan(plan, n_links=links or n, target=target)
    if layout is not None and layout.n_links != (links or n):
        from bus.network import Layout
        layout = Layout(links or n, layout.segment_size)
    gateway = gateway or GatewayConfig()
    async with SimRig(links or n, world, seed=seed, bitrate=bitrate, faults=faults, log=log,
                      bus=bus, shared_chunks=shared_chunks, log_epoch=log_epoch,
                      params=model, layout=layout, gateway=gateway, key=key) as rig:
        cfg = config or HostConfig()
        cfg.model = model
        cfg.bitrate = float(rig.bitrate)
        # the host knows the network it is on: the gateways and a bound on a hop's delay
        cfg.gateways = rig.layout.gateways
        cfg.hop_s = gateway.hop_bound_s(cfg.bitrate) if cfg.gateways else 0.0
        cfg.summary_reports = bool(gateway.summary and cfg.gateways)
        host = HostCore(expect, cfg)
        # the host's frames carry AUTH frames (bus.secoc), with the key the fleet's links hold
        shell = rig.attach_host(HostShell(host, rig.secure_bus()))
        # the chain powers on first (enumerates itself along the chain line; its tail
        # reports), then the operator starts the host: the figures are the host's run
        await rig.power_on(power_on_s)
        ctx = SimContext(rig.bus, rig.fleet, world, host, shell, rig.loop, expect)
        if setup is not None:
            r = setup(ctx)
            if asyncio.iscoroutine(r):
                await r
        bound = plan_actuation_bound(expect, model)
        outcome = await _fold(rig, shell, host, progress, progress_interval,
                              timeout if timeout is not None else 2 * bound + 120.0)
        report = _report(rig, host, outcome, expect, bound)
        report["network"] = rig.network_figures(link_metres)
    report.update(rig.log_fields())
    report["wall_time_s"] = rig.wall_time()
    report["_structure"] = report.pop("_structure")
    return report


async def _fold(rig: SimRig, shell: HostShell, host: HostCore, progress, interval: float,
                timeout: float):
    """Run the host (``shell``'s core) to its outcome (progress every ``interval`` simulated
    seconds), then let the last frames go out."""
    loop, n = rig.loop, host.n
    ticker = None
    if progress is not None:
        async def tick():
            while True:
                await asyncio.sleep(interval)
                progress(_progress(host, rig.bus, loop.time() - rig.t0, n))
        ticker = loop.create_task(tick())
    try:
        outcome = await shell.run(timeout)
    finally:
        if ticker is not None:
            ticker.cancel()
    if not outcome.time:
        outcome.time = loop.time()
    await rig.linger(outcome.ok)
    if progress is not None:
        progress(_progress(host, rig.bus, outcome.time - rig.t0, n))
    return outcome


def _report(rig: SimRig, host: HostCore, outcome, expect: Expectation, bound: float) -> dict:
    """The report of ``chainfold run`` (docs/host.md, "Report")."""
    n = expect.n_links
    structure = rig.fleet.structure()
    wbad = world_check(structure, expect, n)
    link_faults = rig.link_faults()
    hc = host.counters
    faults = rig.fault_figures(structure)
    return {
        "ok": bool(outcome.ok and not wbad),
        "outcome": outcome.outcome,
        "reason": outcome.reason,
        "culprit": outcome.culprit,
        "links": n,
        "vertices": [[float(x), float(y)] for x, y in structure.vertices],
        **rig.bus_figures(n),
        "sim_time_s": outcome.time - rig.t0,
        "actuation_bound_s": bound,
        "wall_time_s": 0.0,
        "faults": {
            "link_faults": faults["link_faults"],
            "world_faults": faults["world_faults"],
            "emcy": hc.get("emcy", 0),
            "reboots": faults["reboots"],
            "injected": faults["injected"],
            "injected_by_kind": faults["injected_by_kind"],
            "error_frames": faults["error_frames"],
            "host_retries": sum(hc.get(k, 0) for k in (
                "enum_retries", "plan_timeouts", "chunk_resends", "plan_resend_all",
                "status_retries", "fold_cmd_retries")),
            "status_requests": hc.get("tx_STATUS_REQ", 0),
            "fold_commands": hc.get("tx_FOLD_CMD", 0),
            "bad_frames": hc.get("bad_frames", 0),
            # links still moving at the end (after a halt: must be 0, every link holds still)
            "moving_at_end": rig.moving(),
            # host frames the links verified, refused, or hold without a valid AUTH (bus.secoc)
            "link_auth": rig.fleet.auth_summary(),
        },
        "world_ok": not wbad,
        "world_check": wbad,
        "host_check": host.check_structure() if outcome.ok else [],
        "seed": rig.seed,
        "bitrate": rig.bitrate,
        "chain_links": rig.n,
        "frames_by_message": rig.frames_by_message(),
        "link_faults": [[k, c] for k, c in link_faults],
        "host": host.summary(),
        "_structure": structure,
    }


def _progress(host: HostCore, bus, t: float, n: int) -> dict:
    st = bus.stats
    wins = st.windows
    recent = wins.get(max(wins), 0.0) / st.window if wins else 0.0
    return {"phase": host.phase, "folded": host.folded, "links": n, "sim_time_s": t,
            "bus_load": recent, "bus_load_mean": st.load_mean(), "frames": st.frames}


def simulate(plan: Any, *, realtime: bool = False, **kw) -> dict:
    """Run :func:`simulate_async` on virtual time (default) or the real clock."""
    if realtime:
        return asyncio.run(simulate_async(plan, **kw))
    from bus.clock import run_virtual
    return run_virtual(simulate_async(plan, **kw))


def public_report(report: dict) -> dict:
    """The JSON-able report (drops the in-memory structure)."""
    return {k: v for k, v in report.items() if not k.startswith("_")}


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0

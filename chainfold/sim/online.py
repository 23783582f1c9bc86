"""Online folds in simulation: the shape goes to the world (under the sensors) and nowhere else.

    report = run_online(polygon, l, links=800)      # the simulated operator places the base
    report = run_online(polygon, l, base=Base(0.5, -2.0, -30.0), links=800)

The online host (:class:`host_planner.host.online.OnlineHostCore`, driven by
:class:`host_planner.host.HostShell`) gets a bus port and what an operator and the hardware
give: the base's placement and the link length. The chain's length is the world's (``links``):
the host hears it from the chain (CHAIN_REPORT). :func:`simulate_online` is the only place the
shape goes, and it goes to the world only: the host is built from ``base`` and ``link_length``
alone. The rig (:class:`chainfold.sim.rig.SimRig`) puts the shape in the world; the fleet's
links run the one link firmware, whose PROBE_CMD ``Flags.aim`` is the station probe (swing to
``Aim``, read the sensor strip at ``Station``; docs/online.md): the firmware asks its hardware
for the reading (``ReadBoundaryAt``), the simulated sensor reads the world. What the host sends
carries AUTH frames (:mod:`bus.secoc`), as offline.

Beside the online run, and only for the report, :func:`run_online` plans the same shape offline
from the same placement (:func:`offline_from_placement`: the same lattice frame, the walk from
the same start) to report ``identical_to_offline`` and ``fold_time_vs_offline`` (the offline
plan folded on the same bus with the same seed and faults). Nothing of it reaches the host.

Without a base given, :func:`operator_base` is the simulated operator: it looks at the shape
and puts the base at its lower left (docs/online.md, "Placing the base"), as a person would.
"""
from __future__ import annotations

import asyncio
import math
from typing import Any

import numpy as np

from host_planner.online import BASE_DEG, Base
from link_spec import LinkParams

from .rig import SimRig

__all__ = ["ONLINE_LINKS", "offline_from_placement", "operator_base", "run_online",
           "simulate_online", "simulate_online_async"]

#: Links of the simulated chain when ``chainfold run --online`` is given no ``--links``.
ONLINE_LINKS = 1000


def operator_base(polygon, link_length: float, deg: float = BASE_DEG) -> Base:
    """Where the simulated operator puts the base: at the shape's lower left, link 1 pointing
    ``deg``.

    Looking along the lattice lines (the frame of ``deg``): 0.3 l in from the shape's leftmost
    point, so that nothing of the shape lies a lattice column further left, and 0.1 l above
    the shape's bottom edge where component (0, 0)'s lower centroid is (2/3 of a column width
    to the right), so that the base's component is in and the one below it is not.  What a
    person does by eye with a ruler of the link length; the walk checks it
    (:class:`host_planner.online.PlacementError`)."""
    from shapely.geometry import LineString, Polygon

    f0 = Base(0.0, 0.0, deg).frame(link_length)
    loc = f0.world_to_local(np.asarray(polygon.exterior.coords))
    xb = float(loc[:, 0].min()) + 0.3 * link_length
    x1 = xb + 2.0 * f0.h / 3.0
    lo, hi = float(loc[:, 1].min()) - 1.0, float(loc[:, 1].max()) + 1.0
    cut = Polygon(loc).intersection(LineString([(x1, lo), (x1, hi)]))
    yb = (cut.bounds[1] if not cut.is_empty else float(loc[:, 1].min())) + 0.1 * link_length
    x, y = f0.local_to_world([[xb, yb]])[0]
    return Base(float(x), float(y), float(deg))


def offline_from_placement(polygon, base: Base, link_length: float):
    """The offline walk from the same placement (for the report's comparison only): the
    lattice frame of ``base``, the walk from component (0, 0) until every component of the
    sub-lattice is folded.  ``(membership, FoldResult)``; raises PlannerError (FoldError) as
    the walk does."""
    from host_planner.errors import LatticeError
    from host_planner.fold import FoldResult, fold_components
    from host_planner.sublattice import ShapeMembership

    m = ShapeMembership(polygon, base.frame(link_length))
    m.check()
    if not m.contains(0, 0):
        raise LatticeError("the base is not on the shape")
    w = fold_components(m, (0, 0, m.run_end(0, 0, +1)), m.n_components, batch=False)
    stats = {"links": len(w.chain) - 1, "components": m.n_components,
             "links_by_kind": dict(w.counts), "patterns": dict(w.patterns)}
    return m, FoldResult(w.chain, w.labels, stats, w.outside_links)


async def simulate_online_async(world_shape, base: Base, link_length: float, *, links: int,
                                seed: int = 0, bitrate: int = 1_000_000, faults: Any = None,
                                log: str | None = None, config=None,
                                timeout: float | None = None,
                                power_on_s: float | None = None, setup=None,
                                log_epoch: float | None = None, key: bytes | None = None,
                                layout: Any = None, gateway: Any = None,
                                link_metres: float | None = None) -> dict:
    """Fleet + world (``world_shape`` under the sensors: a shapely geometry or a callable
    ``(x, y) -> bool``) + the online host, built from ``base`` and ``link_length`` only.

    ``layout``: the network's segments and gateways (a :class:`bus.network.Layout` of
    ``links``; None: one flat bus), ``gateway`` their :class:`bus.gateway.GatewayConfig`,
    ``link_metres`` the modules' length for the report's cable figures, as offline. The
    gateways forward every report: the online host commands every fold and waits for its
    FOLD_DONE, so summary forwarding is refused.

    ``setup(ctx)`` (a :class:`~chainfold.sim.harness.SimContext`, ``expect`` None) runs once
    the chain has powered on, before the host starts (fault injection, a rogue node)."""
    from bus.gateway import GatewayConfig
    from host_planner.host import HostShell
    from host_planner.host.online import OnlineHostConfig, OnlineHostCore
    from link_firmware.sim import World
    gateway = gateway or GatewayConfig()
    if gateway.summary:
        raise ValueError("--online needs every FOLD_DONE at the host (it commands each fold): "
                         "the gateways cannot forward summaries")
    world = World(links, link_length, (base.x, base.y), base.deg, target=world_shape)
    m = LinkParams()  # the links' data sheet: the simulated hardware's and the host's
    async with SimRig(links, world, seed=seed, bitrate=bitrate, faults=faults, log=log,
                      shared_chunks=False, log_epoch=log_epoch, params=m, key=key,
                      layout=layout, gateway=gateway) as rig:
        cfg = config or OnlineHostConfig()
        cfg.model = m  # the host's link model: the hardware's own parameters (as offline)
        # the host knows the network it is on: the gateways and a bound on a hop's delay
        cfg.gateways = rig.layout.gateways
        cfg.hop_s = gateway.hop_bound_s(float(rig.bitrate)) if cfg.gateways else 0.0
        host = OnlineHostCore(base, link_length, cfg)
        # the host's frames carry AUTH frames (bus.secoc), with the key the fleet's links hold
        shell = rig.attach_host(HostShell(host, rig.secure_bus(), name="online-host"))
        await rig.power_on(power_on_s)
        if setup is not None:
            from .harness import SimContext
            r = setup(SimContext(rig.bus, rig.fleet, world, host, shell, rig.loop, None))
            if asyncio.iscoroutine(r):
                await r
        # simulated time: a link costs about a second (fold + its share of probes)
        outcome = await shell.run(timeout if timeout is not None else 20.0 * links + 600.0)
        if not outcome.time:
            outcome.time = rig.loop.time()
        await rig.linger(outcome.ok)
        report = _online_report(rig, host, outcome)
        report["network"] = rig.network_figures(link_metres)
    report.update(rig.log_fields())
    report["wall_time_s"] = rig.wall_time()
    return report


def _online_report(rig, host, outcome) -> dict:
    """The report of ``chainfold run --online`` (docs/online.md, "REPORT.json")."""
    from host_planner.host import Expectation
    from host_planner.plan import Plan

    from .harness import plan_actuation_bound, world_check

    structure = rig.fleet.structure()
    frame = host.frame
    chain = host.result.chain if host.result is not None else list(host.chain[: host.folded])
    n = len(chain) - 1
    wbad: list[str] = []
    bound = 0.0
    if n >= 1:
        expect = Expectation.from_plan(Plan.from_lattice_chain(chain, None, frame))
        bound = plan_actuation_bound(expect, rig.params)
        if outcome.ok:
            wbad = world_check(structure, expect, n)
    reach = [e[3] for e in host.probe_log]
    probes = len(reach)
    faults = rig.fault_figures(structure)
    return {
        "ok": bool(outcome.ok and not wbad),
        "outcome": outcome.outcome,
        "reason": outcome.reason + ("; the world differs" if outcome.ok and wbad else ""),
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
            "emcy": len(host.emcy),
            "reboots": faults["reboots"],
            "injected": faults["injected"],
            "injected_by_kind": faults["injected_by_kind"],
            "error_frames": faults["error_frames"],
            **host.fault_counts(),
            # links still moving at the end (after a halt: must be 0, every link holds still)
            "moving_at_end": rig.moving(),
            # host frames the links verified, refused, or hold without a valid AUTH (bus.secoc)
            "link_auth": rig.fleet.auth_summary(),
        },
        "world_ok": not wbad,
        "world_check": wbad,
        "seed": rig.seed,
        "bitrate": rig.bitrate,
        "chain_links": rig.n,
        "frames_by_message": rig.frames_by_message(),
        "online": True,
        "probes": probes,
        "probes_per_link": probes / max(1, n),
        "probe_reach_violations": sum(1 for d in reach if d > 1.0 + 1e-9),
        "probe_reach_max": max(reach, default=0.0),
        "probe_reach_mean": float(np.mean(reach)) if reach else 0.0,
        "walk": dict(host.result.stats) if host.result is not None else {},
        "lattice": frame.to_json(),
        "base": [host.base.x, host.base.y, host.base.deg],
        # where the chain was found split, as offline's report.host.split (a silent link
        # behind a gateway: docs/segments.md, "A gateway dies")
        **({"host": {"split": host.split}} if host.split is not None else {}),
        "_chain": chain,
        "_structure": structure,
        "_probe_log": list(host.probe_log),
    }


def simulate_online(world_shape, base: Base, link_length: float, *, realtime: bool = False,
                    **kw) -> dict:
    if realtime:
        return asyncio.run(simulate_online_async(world_shape, base, link_length, **kw))
    from bus.clock import run_virtual
    return run_virtual(simulate_online_async(world_shape, base, link_length, **kw))


def run_online(polygon, link_length: float, *, links: int, base: Base | None = None,
               seed: int = 0, faults: Any = None, log: str | None = None, offline: bool = True,
               stop: str = "frontier", reach: float = 1.0, realtime: bool = False,
               bitrate: int = 1_000_000, config=None, setup=None, world_shape=None,
               log_epoch: float | None = None, key: bytes | None = None, layout: Any = None,
               gateway: Any = None, link_metres: float | None = None) -> dict:
    """Fold ``polygon`` online from ``base`` (None: :func:`operator_base`), then compare with
    the offline walk from the same placement.

    ``links``: the simulated chain's length (hardware). ``offline``: also fold the offline plan
    on the same bus (seed, faults) for ``fold_time_vs_offline``. ``config``: the host's (its
    ``stop`` and ``reach`` are set from the arguments); ``setup``: as
    :func:`simulate_online_async`'s. ``world_shape``: what lies under the sensors, when it is
    not ``polygon`` (a test that nothing of the shape the offline code sees reaches the host).
    ``layout``, ``gateway``, ``link_metres``: the network, as :func:`simulate_online_async`'s
    (the offline fold runs on segments of the same size).
    """
    from host_planner.errors import PlannerError
    from host_planner.host.online import OnlineHostConfig
    from host_planner.online import compare_chains
    from host_planner.plan import Plan

    if base is None:
        base = operator_base(polygon, link_length)
    cfg = config or OnlineHostConfig()
    cfg.stop, cfg.reach = stop, reach
    rep = simulate_online(polygon if world_shape is None else world_shape, base, link_length,
                          links=links, seed=seed, faults=faults, log=log, config=cfg,
                          realtime=realtime, bitrate=bitrate, setup=setup, log_epoch=log_epoch,
                          key=key, layout=layout, gateway=gateway, link_metres=link_metres)
    # the comparison, computed beside the run from the same placement (never given to the host)
    try:
        m, off = offline_from_placement(polygon, base, link_length)
    except PlannerError as e:
        rep.update(offline_links=None, offline_error=str(e).splitlines()[0],
                   identical_to_offline=None, offline_is_prefix=None, extra_links=None,
                   fold_time_vs_offline=None)
        rep["_offline"] = None
        return rep
    cmp = compare_chains(rep["_chain"], off.chain)
    rep["identical_to_offline"] = cmp["identical"]
    rep["offline_is_prefix"] = cmp["offline_is_prefix"]
    rep["extra_links"] = cmp["extra_links"]
    rep["offline_links"] = len(off.chain) - 1
    rep["fold_time_vs_offline"] = None
    if offline:
        from .harness import simulate
        plan = Plan.from_lattice_chain(off.chain, off.labels, m.frame)
        o = simulate(plan, seed=seed, faults=faults, bitrate=bitrate, realtime=realtime, key=key,
                     layout=layout, gateway=gateway)
        rep["offline_sim_time_s"] = o["sim_time_s"]
        rep["offline_ok"] = o["ok"]
        if o["sim_time_s"]:
            rep["fold_time_vs_offline"] = rep["sim_time_s"] / o["sim_time_s"]
    rep["_offline"] = (m, off)
    return rep


def parse_base(text: str) -> Base:
    """``X,Y`` or ``X,Y,DEG`` (world units, degrees) -> :class:`Base`; ValueError, one line."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) not in (2, 3):
        raise ValueError(f"--base {text!r}: give X,Y or X,Y,DEG")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--base {text!r}: X, Y and DEG must be numbers") from None
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"--base {text!r}: X, Y and DEG must be finite")
    return Base(*vals)


def run_cli(args, InputError, load_region, summary_text, views=None) -> int:
    """``chainfold run SHAPE --online`` (called by chainfold.cmd_run); ``views``: the run's
    :class:`chainfold.view.outputs.RunViews` (a temporary log is not reported: it is gone
    once the view is written)."""
    import json
    import sys
    from pathlib import Path

    from bus.network import DEFAULT_LINK_METRES
    from chainfold.network_args import gateway_config
    from host_planner.errors import PlannerError
    try:
        if args.plan:
            raise InputError("--online folds a shape found by the sensors, not a --plan")
        if getattr(args, "interface", None) or getattr(args, "channel", None) or args.realtime:
            raise InputError("--online runs on the simulated bus in virtual time only (for now)")
        if args.faults:
            from bus.faults import parse_fault_spec
            try:
                parse_fault_spec(args.faults)
            except ValueError as e:
                raise InputError(f"--faults: {e}") from None
        if args.l is None:
            raise InputError("--online needs -l/--link-length: the chain's link length is the "
                             "hardware's (an online fold does not know the shape)")
        if not args.l > 0 or not math.isfinite(args.l):
            raise InputError(f"link length must be positive (got {args.l!r})")
        links = ONLINE_LINKS if args.links is None else int(args.links)
        if links < 1:
            raise InputError(f"--links {links}: the chain needs at least one link")
        try:
            base = parse_base(args.base) if getattr(args, "base", None) else None
        except ValueError as e:
            raise InputError(str(e)) from None
        try:
            region = load_region(args.shape or "default")
            if base is None:
                base = operator_base(region, args.l)
            rep = run_online(region, args.l, base=base, seed=args.seed, faults=args.faults,
                             links=links, log=args.log,
                             bitrate=int(getattr(args, "bitrate", None) or 1_000_000),
                             log_epoch=getattr(args, "log_epoch", None),
                             key=getattr(args, "key", None),
                             layout=getattr(args, "network_layout", None),
                             gateway=gateway_config(args),
                             link_metres=getattr(args, "link_metres", None) or
                             DEFAULT_LINK_METRES)
        except (PlannerError, OSError, ValueError) as e:
            raise InputError(str(e).splitlines()[0] if str(e) else type(e).__name__) from None
    except InputError as e:
        print(f"chainfold run: error: {e}", file=sys.stderr)
        return 2
    if args.png:
        from chainfold.sim.draw import draw_structure
        from host_planner.plan import Plan
        plan = Plan.from_lattice_chain(rep["_chain"], None, base.frame(args.l)) \
            if rep["links"] >= 1 else None
        draw_structure(rep["_structure"], args.png, plan=plan, region=region,
                       title=f"online: {rep['links']} links, {rep['probes']} probes")
    out = {k: v for k, v in rep.items() if not k.startswith("_")}
    if views is not None:
        views.done(out, None, region)  # drops the log's path when the log is temporary
    out["key"] = getattr(args, "key_source", "demo")
    if args.report:
        Path(args.report).write_text(json.dumps(out, indent=1) + "\n")
    if not args.quiet:
        print(summary_text(out))
        who = "" if args.base else " (the simulated operator's: the shape's lower left)"
        print(f"  online: base at {base.text()}{who}, a chain of {links} links")
        if out.get("offline_links") is None:
            print(f"  offline from the same placement: {out.get('offline_error')}")
        else:
            vs = out.get("fold_time_vs_offline")
            print(f"  identical to offline {out['identical_to_offline']} (offline from the same "
                  f"placement {out['offline_links']} links, {out['extra_links']:+d}), probes "
                  f"{out['probes']} ({out['probes_per_link']:.3f}/link), reach violations "
                  f"{out['probe_reach_violations']}, fold time vs offline "
                  f"{'n/a' if vs is None else f'{vs:.2f}'}x")
    return 0 if out["ok"] else 1

"""``--online`` for ``chainfold host`` and ``chainfold fleet``: an online fold across processes.

    chainfold fleet --online --shape disc --links 400 -l 0.75 --base -2.7,-2.6 -i remote -c URL
    chainfold host --online -l 0.75 --base -2.7,-2.6 -i remote -c URL --report host.json

The fleet's world holds the shape under the links' sensors and the base where the operator put
it (``--base``; without it the simulated operator's placement, printed for the host's operator).
The host gets what an operator and the hardware give and nothing else: ``--base`` (where, and
which way link 1 points), ``-l`` (the links' length) and, if the operator knows it, ``--links``
(checked against the chain's own CHAIN_REPORT). It never sees the shape: every fold is decided
from probe answers heard on the bus (docs/online.md, "On a real interface").
"""
from __future__ import annotations

import asyncio
import sys
import time

from chainfold.arg_checks import number, refuse_given
from chainfold.boundary import InputError

__all__ = ["check_fleet_online_args", "check_host_online_args", "fleet_world",
           "run_online_host"]

#: ``chainfold host --online``: what makes no sense with it (dest -> the flag as typed)
HOST_ONLINE_REFUSES = {
    "plan": ("--plan", "an online fold has no plan: the host decides every fold from probe "
                       "answers"),
    "shape": ("SHAPE", "the host has no boundary sensors: the region under them goes to the "
                       "fleet (chainfold fleet --online --shape)"),
    "no_verify": ("--no-verify", "there is no --plan to check in an online fold"),
    "recover": ("--recover", "lifts a stop and folds nothing; run it without --online"),
    "segments": ("--segments", "an online fold runs on one bus segment (for now)"),
    "segment_size": ("--segment-size", "an online fold runs on one bus segment (for now)"),
}

#: ``chainfold fleet --online``: what makes no sense with it
FLEET_ONLINE_REFUSES = {
    "plan": ("--plan", "an online fold has no plan: place the base with --base"),
    "no_verify": ("--no-verify", "there is no --plan to check in an online fold"),
    "shared_chunks": ("--shared-chunks", "an online fold downloads no plan chunks"),
    "segment_size": ("--segment-size", "an online fold runs on one bus segment (for now)"),
}


def _refuse(args, table: dict) -> None:
    for dest, (flag, why) in table.items():
        refuse_given(args, {dest: flag}, why)


def _base(args):
    from chainfold.sim.online import parse_base
    try:
        return parse_base(args.base)
    except ValueError as e:
        raise InputError(str(e)) from None


def check_host_online_args(args) -> None:
    """``chainfold host --online``: -l and --base required (the hardware's, the operator's)."""
    _refuse(args, HOST_ONLINE_REFUSES)
    if args.l is None:
        raise InputError("--online needs -l/--link-length: the links' length is the "
                         "hardware's (the host does not know the shape)")
    number(args.l, "-l/--link-length", lo=0, lo_open=True)
    if args.base is None:
        raise InputError("--online needs --base X,Y[,DEG]: where the operator put the base "
                         "(the host does not know the shape; the fleet prints its base)")
    args.base_pose = _base(args)
    if args.links is not None:
        from bus.protocol import NODE_MASK
        if not 1 <= args.links <= NODE_MASK:
            raise InputError(f"--links {args.links}: node numbers are 1..{NODE_MASK}")


def check_fleet_online_args(args) -> None:
    """``chainfold fleet --online``: a shape under the sensors and the links' length."""
    _refuse(args, FLEET_ONLINE_REFUSES)
    if args.shape is None:
        raise InputError("--online needs --shape: the region under the links' sensors (the "
                         "host never sees it)")
    if args.link_length is None:
        raise InputError("--online needs -l/--link-length: the links' length")
    from bus.pcan import channels_of
    if len(channels_of(args)) > 1:
        raise InputError("-c given more than once: an online fold runs on one bus segment "
                         "(for now)")
    args.base_pose = None if args.base is None else _base(args)


def fleet_world(args):
    """The fleet's world of an online fold: the shape under the sensors, the base at --base
    (None: the simulated operator's placement, :func:`chainfold.sim.online.operator_base`)."""
    from chainfold.cmd_run import load_region
    from chainfold.sim.online import ONLINE_LINKS, operator_base
    from host_planner.errors import PlannerError
    from link_firmware.sim import World
    try:
        region = load_region(args.shape)
        base = args.base_pose or operator_base(region, args.link_length)
    except (PlannerError, OSError, ValueError) as e:
        raise InputError(str(e).splitlines()[0] if str(e) else type(e).__name__) from None
    args.base_pose = base
    n = args.links or ONLINE_LINKS
    return World(n, args.link_length, (base.x, base.y), base.deg, target=region)


def _config(args, bus, model):
    """The online host's settings for a real interface (real time, frames in batches)."""
    from host_planner.host import OnlineHostConfig
    cfg = OnlineHostConfig(session=args.session, model=model, bitrate=float(bus.bitrate),
                           timeout_margin_s=0.3, settle_after_s=0.05, links=args.links)
    # enumeration asked again (at most cfg.retries times) until --wait has elapsed
    cfg.enum_timeout_s = max(0.5, args.wait / cfg.retries)
    return cfg


async def run_online_host(args, bus, out=sys.stdout) -> dict:
    """The online host on ``bus`` until its outcome; the report (docs/online.md)."""
    from host_planner.host import LinkParams, OnlineHostCore
    wall0 = time.perf_counter()
    model = LinkParams()
    base = args.base_pose
    core = OnlineHostCore(base, args.l, _config(args, bus, model))
    timeout = args.timeout if args.timeout is not None else (
        4.0 * args.links + 60.0 if args.links else 3600.0)
    from chainfold.host_run import drive_host
    return await drive_host(
        args, bus, core, timeout, lambda t0: _progress(bus, core, base, args.l, t0, out),
        lambda outcome, sim_s, wall_s: online_host_report(core, outcome, bus, sim_s, wall_s,
                                                          model),
        wall0, name="online-host", out=out)


def _progress(bus, core, base, l, t0: float, out) -> asyncio.Task:
    loop = asyncio.get_running_loop()
    print(f"host: online, base {base.text()}, link length {l:g}, bus "
          f"{getattr(bus, 'name', bus)} at {bus.bitrate} bit/s", file=out, flush=True)

    async def tick():
        last = None
        while True:
            await asyncio.sleep(1.0)
            p = core.progress()
            line = (p["phase"], p["folded"], len(core.probe_log))
            if line != last:
                print(f"  t={loop.time() - t0:8.2f}s {p['phase']:9} folded {p['folded']} "
                      f"of {p['links']} planned, {line[2]} probes, chain {p['chain']}",
                      file=out, flush=True)
            last = line
    return loop.create_task(tick())


def online_host_report(core, outcome, bus, run_s: float, wall_s: float, model) -> dict:
    """What the online host knows: the outcome, the chain it folded (lattice vertices and
    their world points), what the links reported, the probes, the bus."""
    import numpy as np

    from bus.protocol import Latch
    from host_planner.host.timing import actuation_bound
    from host_planner.lattice import direction, turn_code

    chain = [(int(v[0]), int(v[1])) for v in (
        core.result.chain if core.result is not None else list(core.chain[: core.folded]))]
    n = len(chain) - 1
    turns = [0] + [turn_code(direction(chain[k - 2], chain[k - 1]),
                             direction(chain[k - 1], chain[k])) for k in range(2, n + 1)]
    seen: set = set()
    contacts = []  # node k latches where its tip lands on p0..p(k-2) (never on p(k-1))
    for k in range(1, n + 1):
        seen.add(chain[k - 1])
        contacts.append(chain[k] in seen)
    ks = sorted(core.reports)
    reach = [e[3] for e in core.probe_log]
    stats = bus.stats
    return {
        "ok": outcome.ok, "outcome": outcome.outcome, "reason": outcome.reason,
        "culprit": outcome.culprit, "online": True,
        "base": [core.base.x, core.base.y, core.base.deg],
        "link_length": core.frame.link_length, "lattice": core.frame.to_json(),
        "links": n, "folded": core.folded - 1, "chain_links": core.chain_count,
        "chain": [list(v) for v in chain],
        "vertices": (core.frame.vertices_to_world(np.asarray(chain, float)).tolist()
                     if chain else []),
        "reported": {"angles_deg": [core.reports[k][0] for k in ks],
                     "latched_nodes": [k for k in ks if core.reports[k][1] == Latch.engaged]},
        "probes": len(reach), "probes_per_link": len(reach) / max(1, n),
        "probe_reach_max": max(reach, default=0.0),
        "walk": dict(core.result.stats) if core.result is not None else {},
        "frames": stats.frames, "frames_per_link": stats.frames / max(1, n),
        "bus_load_mean": stats.load_mean(), "bus_load_max": stats.load_max(),
        "sim_time_s": run_s,
        "actuation_bound_s": actuation_bound(turns, contacts, model) if n else 0.0,
        "wall_time_s": wall_s,
        "bitrate": bus.bitrate, "bitrate_source": getattr(bus, "bitrate_source", "given"),
        "bus_lost": None if bus.lost is None else str(bus.lost),
        "faults": {"emcy": len(core.emcy), **core.fault_counts()},
    }

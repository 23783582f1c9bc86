"""Fold a shape, or a plan, in simulation: one firmware per link with its simulated hardware in
a simulated world, and the host, on a CAN network of bus segments joined by gateway links.

    chainfold run                                   # the built-in default shape, virtual time
    chainfold run disc -l 0.5 --segment-size 110    # segments of 110 nodes (typical parts)
    chainfold run disc -l 0.5 --flat                # every link on one bus, for comparison
    chainfold run disc -l 0.5 --report r.json --png r.png
    chainfold run --plan plan.json --seed 7 --log run.log
    chainfold run --plan plan.json --faults loss=0.05,node=12:reboot@3
    chainfold run disc --online                     # the shape only under the links' sensors
    chainfold run --plan plan.json --realtime       # the same on the real clock
    chainfold run --plan plan.json -i socketcan -c vcan0    # links and host on a real interface

Virtual time by default (a fold of 10^4 links simulates in seconds); real time with --realtime
or on a real interface. The network is segmented by default: 32 CAN nodes per segment (what
ISO 11898-2 transceivers guarantee), every 31st link a gateway to the next segment; each
segment's cable (its links times --link-metres, 0.05 m) must suit the bit rate (-b): 40 m at
1 Mbit/s, 100 m at 500 kbit/s, 250 m at 250 kbit/s, 500 m at 125 kbit/s (docs/segments.md).
While folding: a progress bar (links folded, simulated time, bus load), then a short summary.
--report writes REPORT.json: ok, outcome (folded or halted) and reason, links, vertices (the
world's final joint positions in chain order), frames, frames_per_link, bus_load_mean,
bus_load_max (the busiest segment's), sim_time_s, actuation_bound_s, wall_time_s, faults
(docs/host.md, "Report"; with --online docs/online.md), network (every segment's frames, load
mean and busiest window, the gateways, the latency from the host to the far end;
docs/segments.md), fault_warnings when a fault rule did nothing, and plan_verified: false with
--no-verify. With --log, one candump log for the whole network, each segment as its own
interface (can0, can1, ...). A --plan file must pass the verifier's structural checks before
anything moves. Exit status: 0 folded as planned, 1 halted (or the world differs from the plan),
2 bad input (one line, before anything moves), 3 internal error (docs/errors.md).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from chainfold.boundary import InputError  # bad input: one line, exit 2
from chainfold.cli import subcommand


def add_parser(subparsers) -> argparse.ArgumentParser:
    return subcommand(subparsers, "run",
                      "fold a shape or a plan in simulation: links, world and host on one bus",
                      __doc__, add_arguments, run)


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("shape", nargs="?", metavar="SHAPE",
                   help="shape file (GeoJSON/WKT/SVG) or built-in name (default: 'default'); "
                        "with --plan: the region under the boundary sensors")
    p.add_argument("-l", "--link-length", dest="l", type=float, default=None,
                   help="link length (default: r/4 from the shape's local feature size)")
    p.add_argument("--plan", metavar="PLAN.json", help="fold this plan instead of planning")
    p.add_argument("--no-verify", action="store_true",
                   help="fold --plan without the structural checks (lengths, lattice, edges, "
                        "turns, rigidity after every link): loudly")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plan_arguments(p)
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the simulated bus (faults; default 0)")
    p.add_argument("--log", metavar="RUN.log", help="record every frame (candump .log, .asc, .blf)")
    p.add_argument("--log-epoch", type=float, default=None, metavar="SECONDS",
                   help="timestamp of simulated time 0 in --log (default 1000000000, "
                        "2001-09-09T01:46:40Z; real-time runs log the wall clock)")
    p.add_argument("--report", metavar="REPORT.json", help="write the report here")
    p.add_argument("--png", metavar="FILE", help="draw the folded structure as the world has it")
    p.add_argument("--realtime", action="store_true", help="run on the real clock")
    p.add_argument("--links", type=int, default=None,
                   help="links in the chain (default: as many as the plan needs; with --online "
                        "the simulated chain's length, hardware: 1000)")
    p.add_argument("--faults", metavar="SPEC", default=None,
                   help="fault spec for the simulated bus (docs/faults.md)")
    p.add_argument("--session", type=int, default=None,
                   help="plan session number 1..15 (default 1)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument("--online", action="store_true",
                   help="fold online: the shape goes only to the world under the sensors, the "
                        "host decides every fold from probe answers (docs/online.md); needs -l "
                        "(the links' length)")
    p.add_argument("--base", metavar="X,Y[,DEG]", default=None,
                   help="with --online: where the operator puts the base, and the direction of "
                        "link 1 in degrees (default -30: lattice lines straight up); default: "
                        "the simulated operator's placement at the shape's lower left")
    from chainfold.network_args import add_network_arguments
    add_network_arguments(p)
    from bus.pcan import add_bus_arguments
    add_bus_arguments(p)
    from chainfold.view.outputs import add_run_arguments
    add_run_arguments(p)
    from chainfold.keys import add_key_argument
    add_key_argument(p)


def load_region(spec: str):
    """A shape from a file or a built-in name (``chainfold plan``'s resolver when present)."""
    try:
        from chainfold.cmd_plan import resolve_shape
    except ImportError:
        pass
    else:
        return resolve_shape(spec)[0]
    from host_planner.shape_io import builtin_shape, load_shape
    if Path(spec).exists():
        return load_shape(spec)
    return builtin_shape(spec)


def build_plan(shape: str | None, l: float | None, simulate: bool = False):
    """Plan the fold of ``shape`` (file or built-in name; None: the built-in default) with the
    planner's pipeline (``host_planner.planner.plan_shape``, as ``chainfold plan`` does):
    ``(plan, polygon)``.  A plan too big to make (or, with ``simulate``, to simulate) is refused
    before the planner allocates it (chainfold.size_guard)."""
    from chainfold.size_guard import check_link_length, check_shape_fold
    from host_planner.planner import default_link_length, plan_shape
    poly = load_region(shape or "default")
    r = None
    if l is None:
        l, r = default_link_length(poly)  # what plan_shape does without l: l = r/4
    else:
        l = check_link_length(l, poly)
    check_shape_fold(poly, l, simulate=simulate, how="" if r is None else f" (r/4, r = {r:.4g})")
    return plan_shape(poly, l, r=r).plan, poly


def get_plan(args, simulate: bool = False, command: str = "run"):
    """``(plan, region or None)`` from ``--plan`` or SHAPE; InputError on bad input.  A --plan
    file must pass the verifier's structural checks (chainfold.plan_check) unless
    ``--no-verify``; with ``simulate``, a plan too big to simulate is refused."""
    from chainfold.plan_check import load_plan
    from chainfold.size_guard import check_addressable, check_simulated_links
    from host_planner.errors import PlannerError
    links = getattr(args, "links", None)
    try:
        if args.plan:
            if args.l is not None:
                raise InputError("-l applies to planning a shape, not to --plan")
            plan = load_plan(args.plan, command=command, no_verify=args.no_verify,
                             simulate=simulate, links=links)
            return plan, (load_region(args.shape) if args.shape else None)
        plan, region = build_plan(args.shape, args.l, simulate=simulate)
    except InputError:
        raise
    except (PlannerError, OSError, ValueError) as e:
        raise InputError(str(e).splitlines()[0] if str(e) else type(e).__name__) from None
    n = max(plan.n_links, links or 0)
    what = f"--links {n}" if n > plan.n_links else "the plan"
    check_addressable(n, what)
    if simulate:
        check_simulated_links(n, what)
    return plan, region


def _guard_online(args) -> None:
    """The size guards of an online fold (it plans the shape offline too, and simulates)."""
    from chainfold.size_guard import check_link_length, check_shape_fold, check_simulated_links
    from host_planner.errors import PlannerError
    try:
        poly = load_region(args.shape or "default")
        check_shape_fold(poly, check_link_length(args.l, poly), simulate=True)
    except InputError:
        raise
    except (PlannerError, OSError, ValueError) as e:
        raise InputError(str(e).splitlines()[0] if str(e) else type(e).__name__) from None
    if args.links is not None:
        check_simulated_links(args.links, f"--links {args.links}")


def _bus_requested(args) -> bool:
    return bool(getattr(args, "interface", None) or getattr(args, "channel", None))


def _check_log_epoch(args) -> None:
    """--log-epoch in range (CAN FD: chainfold.arg_checks.refuse_fd)."""
    import math
    e = getattr(args, "log_epoch", None)
    if e is not None and not (math.isfinite(e) and 0 <= e < 1e11):
        raise InputError(f"--log-epoch {e!r}: seconds since 1970, 0 .. 1e11")


def run(args) -> int:
    from chainfold.boundary import guarded
    return guarded("run", _checked_run, args)


def _checked_run(args) -> int:
    from chainfold.arg_checks import check_run_args
    from chainfold.view.outputs import OutputError, RunViews
    check_run_args(args)  # flags, numbers, output paths, the fault spec: before anything
    _check_log_epoch(args)
    from chainfold.network_args import check_network_args
    check_network_args(args)
    from chainfold.keys import resolve_key
    resolve_key(args)
    try:
        views = RunViews.from_args(args)  # --html/--gif/--mp4: checked before any work
    except OutputError as e:
        raise InputError(str(e)) from None
    with views:
        return views.finish(_run(args, views), args)


def _run(args, views) -> int:
    from chainfold.network_args import gateway_config, run_layout
    if getattr(args, "online", False):
        return _run_online(args, views)
    plan, region = get_plan(args, simulate=True)
    if args.links is not None and args.links < plan.n_links:
        raise InputError(f"--links {args.links}: the plan needs {plan.n_links} links")
    n_chain = args.links or plan.n_links
    if _bus_requested(args):
        layout = None  # the channels given are the segments (_run_on_interface)
    else:
        layout, notes = run_layout(args, n_chain)
        _warn_all(notes)
    faults, fault_notes = _fault_layer(args, n_chain, layout)
    from host_planner.host import HostConfig

    cfg = HostConfig(session=args.session)
    progress, close_progress = _progress_bar(plan.n_links, args.quiet)
    kw = dict(seed=args.seed, log=args.log, faults=views.faults(faults), links=args.links,
              target=region, config=cfg, progress=progress, log_epoch=args.log_epoch,
              bitrate=int(getattr(args, "bitrate", None) or 1_000_000),  # -b: SimBus too
              layout=layout, link_metres=_link_metres(args), key=args.key,
              gateway=gateway_config(args))
    try:
        report = _fold(args, plan, kw)
    except KeyboardInterrupt:
        close_progress()
        print("chainfold run: interrupted", file=sys.stderr)
        return 130
    finally:
        close_progress()
    if report is None:  # the interface would not open (said on stderr)
        return 2
    return _finish(args, views, report, plan, region, faults, fault_notes)


def _warn_all(notes, prefix: str = "") -> None:
    from chainfold.boundary import warn
    for w in notes:
        warn("run", f"{prefix}{w}")


def _run_online(args, views) -> int:
    """``--online``: the shape only under the links' sensors (chainfold.sim.online)."""
    from chainfold.network_args import run_layout
    from chainfold.sim.online import ONLINE_LINKS, run_cli
    _guard_online(args)
    args.network_layout, notes = run_layout(args, args.links or ONLINE_LINKS)
    _warn_all(notes)
    return run_cli(args, InputError, load_region, summary_text, views)


def _fault_layer(args, n_chain: int, layout):
    """(the fault layer of --faults or None, its warnings): the layer the harness would parse,
    checked against this chain and network before anything moves."""
    if not args.faults:
        return None, []
    from chainfold.arg_checks import fault_layer, fault_warnings
    faults = fault_layer(args.faults, args.seed)
    fault_notes = fault_warnings(faults, n_chain)
    _check_gateway_events(faults, layout)
    _warn_all(fault_notes, "--faults: ")
    return faults, fault_notes


def _fold(args, plan, kw):
    """The fold's report: on the interfaces given, on the real clock, or in virtual time.
    None when an interface would not open."""
    from chainfold.sim.harness import simulate_async
    if _bus_requested(args):
        return _run_on_interface(args, plan, kw)
    if args.realtime:
        import asyncio
        return asyncio.run(simulate_async(plan, **kw))
    from bus.clock import run_virtual
    return run_virtual(simulate_async(plan, **kw))


def _finish(args, views, report, plan, region, faults, fault_notes) -> int:
    """After the fold: --png, the views, REPORT.json, the summary, the exit status."""
    from chainfold.sim import public_report
    if args.png:
        from chainfold.sim.draw import draw_structure
        draw_structure(report["_structure"], args.png, plan=plan, region=region,
                       title=(f"folded: {report['links']} links" if report["ok"] else
                              f"{report['outcome']}: {len(report['vertices']) - 1} of "
                              f"{report['links']} links laid ({report['reason'][:60]})"))
    out = public_report(report)
    out["key"] = args.key_source
    views.done(out, plan, region)
    if faults is not None:
        from bus.fault_spec import idle_rules
        idle = idle_rules(faults)
        _warn_all(idle, "--faults: ")
        if fault_notes or idle:
            out["fault_warnings"] = fault_notes + idle
    if args.plan and args.no_verify:
        out["plan_verified"] = False
    if args.report:
        Path(args.report).write_text(json.dumps(out, indent=1) + "\n")
    if report.get("bus_lost"):
        print(f"chainfold run: {report['bus_lost']}", file=sys.stderr)
        from chainfold.cmd_host import EXIT_BUS_LOST
        return EXIT_BUS_LOST
    if not args.quiet:
        print(summary_text(out))
    return 0 if out["ok"] else 1


def _link_metres(args) -> float:
    from bus.network import DEFAULT_LINK_METRES
    return getattr(args, "link_metres", None) or DEFAULT_LINK_METRES


def _check_gateway_events(faults, layout) -> None:
    """``node=K:gateway_dead``: K must be a gateway of this network (one line, exit 2)."""
    for ev in getattr(faults, "extra", ()):
        if ev.kind != "gateway_dead":
            continue
        name = str(ev.node)
        k = int(name[4:] if name.startswith("link") else name)
        gws = layout.gateways if layout is not None else ()
        if k not in gws:
            from chainfold.sim.rig import _ranges
            where = (f"the gateways are links {_ranges(list(gws))}" if gws else
                     "a flat bus has no gateways")
            raise InputError(f"--faults: node={name}:gateway_dead: link {k} is not a gateway "
                             f"({where})")


def _run_on_interface(args, plan, kw):
    """Fleet + world + host in this process on python-can interfaces (real time): one bus,
    or one channel per segment (several -c), the gateways in this process too."""
    import asyncio

    from bus.pcan import channels_of, from_namespace_channel
    from bus.segments import Network
    from chainfold.boundary import warn
    from chainfold.keys import warn_demo_key
    from chainfold.network_args import cable_notes, channel_layout
    from chainfold.sim.harness import simulate_async

    chans = channels_of(args)
    layout = channel_layout(args, kw.get("links") or plan.n_links, len(chans))

    async def main():
        buses = []
        try:
            for ch in chans:
                buses.append(from_namespace_channel(args, ch))
        except Exception as e:  # python-can: no such interface or channel
            for b in buses:
                b.close()
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            print(f"chainfold run: error: cannot open the bus: {msg}", file=sys.stderr)
            return None
        net = Network(layout, buses, names=_interface_names(chans))
        for w in cable_notes(layout, args, buses[0].bitrate, refuse=False):
            warn("run", w)
        warn_demo_key(args, "run")  # every input checked, the bus open
        try:
            kw.pop("faults", None)
            kw["layout"] = None
            report = await simulate_async(plan, bus=net if len(buses) > 1 else buses[0], **kw)
            if net.lost is not None:  # the interface went away: the cause, exit 4
                report["bus_lost"] = str(net.lost)
            return report
        finally:
            net.close()
    return asyncio.run(main())


def _interface_names(chans) -> list[str]:
    """How a log names the segments' interfaces: the channels when they are interface names
    (vcan0, can1), else can0, can1, ... (remote URLs, numbers)."""
    import re
    names = [str(c) for c in chans]
    if all(re.fullmatch(r"[A-Za-z][A-Za-z0-9_.-]{0,14}", n) for n in names) and \
            len(set(names)) == len(names):
        return names
    return [f"can{j}" for j in range(len(chans))]


def summary_text(r: dict) -> str:
    f = r["faults"]
    ratio = r["sim_time_s"] / r["actuation_bound_s"] if r["actuation_bound_s"] else float("nan")
    lines = [
        f"{r['outcome']}: {r['reason']}" + ("" if r["ok"] or r["outcome"] == "halted" else
                                            f" -- but the world differs: {r['world_check']}"),
        f"  links {r['links']}   frames {r['frames']} ({r['frames_per_link']:.3f}/link)   "
        f"bus load mean {100 * r['bus_load_mean']:.3f} %, max {100 * r['bus_load_max']:.1f} %",
        f"  simulated {r['sim_time_s']:.2f} s = {ratio:.4f} x the actuation bound "
        f"{r['actuation_bound_s']:.2f} s   wall {r['wall_time_s']:.2f} s",
        *network_lines(r.get("network")),
        f"  faults: link {f['link_faults']}, world {f['world_faults']}, injected "
        f"{f['injected']}, reboots {f['reboots']}, host retries {f['host_retries']}",
    ]
    if r.get("log"):
        lines.append(f"  log: {r['log']} ({r.get('log_frames', 0)} frames)")
    return "\n".join(lines)


def network_lines(net: dict | None) -> list[str]:
    """The summary's lines on a segmented network (none for a flat bus)."""
    if not net or net.get("mode") != "segmented":
        return []
    segs = net["per_segment"]
    busy = max(segs, key=lambda s: s["load_max"])
    gws = net["gateways"]
    shown = ", ".join(str(g) for g in gws[:4]) + (", ..." if len(gws) > 4 else "")
    k = net["segments"]
    where = f"gateways at links {shown}" if gws else "no gateway"
    lines = [f"  network: {k} segment{'s' if k != 1 else ''} of up to {net['nodes_max']} "
             f"nodes, {where}; busiest segment {busy['segment']} "
             f"({busy['interface']}): load mean {100 * busy['load_mean']:.3f} %, max "
             f"{100 * busy['load_max']:.1f} %"]
    lat = net.get("latency") or {}
    down, up = lat.get("host_to_far_end") or {}, lat.get("far_end_to_host") or {}
    if down.get("frames") or up.get("frames"):
        def ms(d):
            return "n/a" if not d.get("frames") else \
                f"{1e3 * d['mean_s']:.2f} ms mean, {1e3 * d['max_s']:.2f} ms max"
        lines.append(f"  host to the far end {ms(down)}; far end to host {ms(up)}")
    gt = net.get("gateway_totals") or {}
    if gt.get("dead"):
        lines.append(f"  dead gateways: {', '.join(str(g) for g in gt['dead'])}")
    return lines


def _progress_bar(n: int, quiet: bool):
    """A rich progress bar fed by the harness's progress callback; (callback, close)."""
    if quiet:
        return None, lambda: None
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
    prog = Progress(TextColumn("[bold]{task.fields[phase]:>9}"), BarColumn(),
                    MofNCompleteColumn(), TextColumn("links"),
                    TextColumn("sim {task.fields[t]:>9.1f} s"),
                    TextColumn("bus {task.fields[load]:>5.1f} %"),
                    console=Console(stderr=True), transient=False, redirect_stdout=False,
                    redirect_stderr=False)
    task = prog.add_task("fold", total=n, phase="start", t=0.0, load=0.0)
    prog.start()
    closed = [False]

    def cb(d: dict) -> None:
        prog.update(task, completed=d["folded"], phase=d["phase"], t=d["sim_time_s"],
                    load=100 * d["bus_load"])

    def close() -> None:
        if not closed[0]:
            closed[0] = True
            prog.stop()
    return cb, close


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="chainfold run", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""Run the host alone on a CAN interface: fold a chain that runs elsewhere (chainfold fleet in
another process, or real link modules).

    chainfold host --plan plan.json -i socketcan -c vcan0
    chainfold host disc -l 0.5 -i remote -c ws://127.0.0.1:54701/ --report host.json
    chainfold host --plan plan.json -i socketcan -c vcan0 --segments 3   # a segmented network
    chainfold host --online -l 0.75 --base -2.7,-2.6 -i socketcan -c vcan0   # no plan, no shape

It enumerates the chain, downloads the plan, starts the fold and supervises it (docs/host.md),
in real time. On a segmented network (a fleet on several channels) the host is on the first
segment and --segments K (or --segment-size) tells it where the gateways are: its timeouts
grow per gateway crossed, and a gateway that dies is found and named (docs/segments.md).
A --plan file must pass the verifier's structural checks before anything moves.
With --online there is no plan and no shape: the host gets the base's placement (--base), the
links' length (-l) and the chain's length from the chain (--links, if given, is checked against
it), and decides every fold from the links' probe answers (docs/online.md); the fleet holds the
shape (chainfold fleet --online --shape).
The report has the host's view: ok, outcome, reason, links, the structure as the links reported
it over CAN (reported: node angles, latched nodes, the vertices those angles give), the frames
this process heard on the bus, sim_time_s (here: the real duration), actuation_bound_s, bitrate
(and where it came from), the host controller's states, bus_lost. Exit status: 0 folded as
planned, 1 halted, 2 bad input (one line, before anything moves), 3 internal error, 4 CAN bus
lost (the interface went away: one line on stderr names the cause, the report is written with
outcome: halted); docs/errors.md.

    chainfold host --recover -i socketcan -c vcan0 [--links N] [--report R.json]

lifts the emergency stop of a stopped chain (it latches in every link until its host, holding
the key, recovers it): every link is asked, the stopped ones cleared, checked; nothing moves
(chainfold/host_recover.py; docs/security.md). Exit status 0 when every link answered and none
is stopped, 1 otherwise.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path

from chainfold.cli import subcommand

#: exit status when the CAN interface is lost mid-run (docs/protocol.md, docs/errors.md)
EXIT_BUS_LOST = 4  # 3 is an internal error (docs/errors.md)


def add_parser(subparsers) -> argparse.ArgumentParser:
    return subcommand(subparsers, "host",
                      "run the host alone on a CAN interface (the chain runs elsewhere)",
                      __doc__, add_arguments, run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from chainfold.cmd_run import add_plan_arguments
    add_plan_arguments(p)
    p.add_argument("--report", metavar="REPORT.json", help="write the host's report here")
    p.add_argument("--log", metavar="RUN.log", help="record every frame heard (candump .log)")
    p.add_argument("--session", type=int, default=None,
                   help="plan session number 1..15 (default 1)")
    p.add_argument("--timeout", type=float, default=None,
                   help="give up (ESTOP) after this many seconds (default: 2 x the "
                        "actuation bound + 60 s)")
    p.add_argument("--wait", type=float, default=None,
                   help="keep asking the chain to enumerate this long (default 10 s)")
    p.add_argument("--recover", action="store_true",
                   help="lift the emergency stop of a stopped chain (no plan: every link is "
                        "asked, the stopped ones cleared with the key; nothing moves)")
    p.add_argument("--links", type=int, default=None,
                   help="with --recover: the chain's link count (links that do not answer "
                        "are named; default: 1 .. the highest node that answers); with "
                        "--online: the chain's length as the operator knows it (a chain "
                        "reporting another halts)")
    p.add_argument("--online", action="store_true",
                   help="fold online: no plan, no shape; every fold decided from the links' "
                        "probe answers (docs/online.md); needs -l and --base")
    p.add_argument("--base", metavar="X,Y[,DEG]", default=None,
                   help="with --online: where the operator put the base and the direction of "
                        "link 1 in degrees (default -30)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    from bus.pcan import add_bus_arguments
    add_bus_arguments(p)
    from chainfold.network_args import add_network_arguments
    add_network_arguments(p, segments=True)
    from chainfold.keys import add_key_argument
    add_key_argument(p)


async def run_host(args, plan, bus, out=sys.stdout) -> dict:
    from host_planner.host import Expectation, HostCore, LinkParams
    from host_planner.host.timing import actuation_bound

    wall0 = time.perf_counter()
    expect = Expectation.from_plan(plan)
    model = LinkParams()  # the links' data sheet (link_spec)
    bound = actuation_bound(expect.node_turns(), expect.contacts, model)
    cfg = _host_config(args, bus, model)
    # on a segmented network (--segments / --segment-size: docs/segments.md) the host on the
    # first segment knows its gateways: its timeouts grow per gateway, it can name a dead one
    from bus.gateway import GatewayConfig
    from chainfold.network_args import channel_layout
    layout = channel_layout(args, expect.n_links, 1, fleet=False)
    cfg.gateways = layout.gateways
    cfg.hop_s = GatewayConfig().hop_bound_s(cfg.bitrate) if cfg.gateways else 0.0
    cfg.summary_reports = bool(args.summary_reports and cfg.gateways)
    core = HostCore(expect, cfg)
    n = expect.n_links
    from chainfold.host_run import drive_host
    return await drive_host(
        args, bus, core, args.timeout if args.timeout is not None else 2 * bound + 60.0,
        lambda t0: _show_progress(bus, core, n, cfg.session, t0, out),
        lambda outcome, sim_s, wall_s: _report(outcome, core, bus, n, bound, sim_s, wall_s),
        wall0, out=out)


def _host_config(args, bus, model):
    """The host's settings for a real interface (real time, frames delivered in batches)."""
    from host_planner.host import HostConfig

    # enumeration retried with growing timeouts 0.5, 1.0, ... until --wait has elapsed
    tries, total = 0, 0.0
    while total < args.wait:
        tries += 1
        total += 0.5 * tries
    return HostConfig(session=args.session, model=model, bitrate=float(bus.bitrate),
                      enum_retries=max(1, tries - 1), status_timeout_s=0.3, cmd_timeout_s=0.3,
                      fold_margin_s=1.0,
                      # an interface delivers in batches (USB, a network): wait longer than
                      # 16 frame times for a link's report of a forged last FOLD_DONE
                      settle_after_s=0.05)


def _show_progress(bus, core, n: int, session: int, t0: float, out) -> asyncio.Task:
    """The CAN controller's state changes (python-can), the header, then a line whenever the
    phase or the count of folded links changed, once a second; returns the ticker task."""
    loop = asyncio.get_running_loop()
    states = getattr(bus, "add_state_listener", None)  # python-can: the controller's state
    if states is not None:
        states(lambda st, _f: print(f"  t={loop.time() - t0:8.2f}s CAN controller "
                                    f"{st.replace('_', '-')}", file=out, flush=True))
    print(f"host: {n} links, session {session}, bus "
          f"{getattr(bus, 'name', bus)} at {bus.bitrate} bit/s", file=out, flush=True)

    async def tick():
        last = None
        while True:
            await asyncio.sleep(1.0)
            line = (core.phase, core.folded)
            if line != last:
                print(f"  t={loop.time() - t0:8.2f}s {core.phase:9} folded "
                      f"{core.folded}/{n}", file=out, flush=True)
            last = line
    return loop.create_task(tick())


def _report(outcome, core, bus, n: int, bound: float, run_s: float, wall_s: float) -> dict:
    """The host's report (docs/host.md): the outcome, what the links reported, the bus."""
    stats = bus.stats
    return {
        "ok": outcome.ok, "outcome": outcome.outcome, "reason": outcome.reason,
        "culprit": outcome.culprit, "links": n, "folded": core.folded,
        "reported": core.reported_structure(),
        "frames": stats.frames, "frames_per_link": stats.frames / n,
        "bus_load_mean": stats.load_mean(), "bus_load_max": stats.load_max(),
        "sim_time_s": run_s, "actuation_bound_s": bound,
        "wall_time_s": wall_s,
        "bitrate": bus.bitrate, "bitrate_source": getattr(bus, "bitrate_source", "given"),
        "bus_lost": None if bus.lost is None else str(bus.lost),
        "controller": {"state": core.controller_state,
                       "entered": dict(getattr(bus, "controller_states", {}))},
        "faults": {"emcy": core.counters.get("emcy", 0),
                   "reboots": core.counters.get("reboots", 0),
                   "host_retries": sum(core.counters.get(k, 0) for k in (
                       "enum_retries", "plan_timeouts", "chunk_resends", "plan_resend_all",
                       "status_retries", "fold_cmd_retries")),
                   "status_requests": core.counters.get("tx_STATUS_REQ", 0),
                   "fold_commands": core.counters.get("tx_FOLD_CMD", 0),
                   "bad_frames": core.counters.get("bad_frames", 0)},
        "host": core.summary(),
    }


def run(args) -> int:
    from chainfold.boundary import guarded
    return guarded("host", _run, args)


def _run(args) -> int:
    from chainfold.arg_checks import check_host_args
    from chainfold.cmd_run import get_plan
    check_host_args(args)  # flags, numbers, output paths: before anything
    from bus.pcan import channels_of
    from chainfold.boundary import InputError
    from chainfold.network_args import channel_layout, check_network_args
    check_network_args(args)
    if len(channels_of(args)) > 1:
        raise InputError("-c given more than once: the host runs on the first segment alone "
                         "(one -c); tell it the network with --segments K or --segment-size")
    if args.online:
        from chainfold.online_cli import check_host_online_args
        check_host_online_args(args)
    elif args.base is not None:
        raise InputError("--base: places the base of an online fold (--online); a plan "
                         "carries its own base pose")
    from chainfold.keys import resolve_key
    resolve_key(args)
    if args.recover:
        return _recover(args)
    if args.online:
        return _online(args)
    plan, _region = get_plan(args, command="host")
    channel_layout(args, plan.n_links, 1, fleet=False)  # a layout that cannot be: refused
    report = _on_bus(args, lambda bus: run_host(args, plan, bus))
    if report is not None and args.plan and args.no_verify:
        report["plan_verified"] = False
    return _write_report(args, report)


def _online(args) -> int:
    from chainfold.online_cli import run_online_host
    return _write_report(args, _on_bus(args, lambda bus: run_online_host(args, bus)))


def _recover(args) -> int:
    from chainfold.host_recover import run_recover
    return _write_report(args, _on_bus(args, lambda bus: run_recover(args, bus)))


def _on_bus(args, job):
    """Open the bus (a one-line error and None when it cannot be), warn of the demo key, run
    ``await job(bus)`` and close the bus: the host's report, or None."""
    from bus.pcan import from_namespace
    from chainfold.keys import warn_demo_key

    async def main():
        try:
            bus = from_namespace(args)
        except OSError as e:  # bus.pcan.BusOpenError: one line already
            print(f"chainfold host: error: {e}", file=sys.stderr)
            return None
        warn_demo_key(args, "host")  # every input checked, the bus open
        try:
            return await job(bus)
        finally:
            bus.close()
    return asyncio.run(main())


def _write_report(args, report) -> int:
    """Exit status of a run: 2 when the bus did not open, the report written if asked."""
    if report is None:
        return 2
    if args.report:
        Path(args.report).write_text(json.dumps(report, indent=1) + "\n")
    if report["bus_lost"]:
        return EXIT_BUS_LOST
    return 0 if report["ok"] else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="chainfold host", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

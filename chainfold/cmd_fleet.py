"""Run the chain of link emulators as its own process on a CAN bus: one firmware per link with
its simulated hardware, in one simulated world, for a host elsewhere to fold.

    chainfold fleet --links 200 -i socketcan -c vcan0
    chainfold fleet --plan plan.json --shape default -i remote -c ws://127.0.0.1:54701/
    chainfold fleet --plan plan.json -i socketcan -c vcan0 -c vcan1 -c vcan2   # 3 segments
    chainfold fleet --online --shape disc -l 0.75 --links 400 -i socketcan -c vcan0

Several -c channels are the segments of a network in chain order (docs/segments.md): the links
split evenly over them (or by --segment-size), the gateway links between them run here, each
with a controller on either channel; the host (chainfold host --segments K) is on the first.
The links learn their plan over CAN from the host (chainfold host, in another process or on
another machine). --plan gives the world only its base pose (p0, the direction of link 1, the
link length), --shape the region under the boundary sensors. A --plan file must pass the
verifier's structural checks first (--no-verify skips them, loudly). With --online the
world holds --shape under the sensors and the base at --base (default: the simulated
operator's placement at the shape's lower left, printed for the host's operator), and no plan
comes: the host (chainfold host --online) folds link by link from probe answers;
--exit-when-done then exits once links have folded and the bus has been quiet for 5 s, or the
chain halted. The fleet runs in real time
until interrupted, until --duration has passed or, with --exit-when-done, until the chain has
folded or halted; then it prints a summary and writes --report: the world's structure as it
physically is (joint positions p0..pk in chain order, latch contacts, world faults, link
states). Exit status: 0 no link reported a fault and nothing collided, 1 otherwise, 2 bad
input (one line, before the fleet starts) or a bus that cannot be opened, 3 internal error,
4 CAN bus lost (the interface went away mid-run: one line on stderr names the cause, --report
is written with bus_lost); docs/errors.md.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
import time
from pathlib import Path

from chainfold.cli import subcommand
from chainfold.cmd_host import EXIT_BUS_LOST

#: --online --exit-when-done: the bus this long quiet after folds means the host is done (its
#: longest command, a probe swing out and back, is answered within about 2.5 s)
ONLINE_QUIET_S = 5.0


def add_parser(subparsers) -> argparse.ArgumentParser:
    return subcommand(subparsers, "fleet",
                      "run the chain of link emulators on a CAN bus, for a host elsewhere",
                      __doc__, add_arguments, run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--links", "-n", type=int, default=None,
                   help="number of links (default: the plan's link count, else 100)")
    p.add_argument("--plan", metavar="PLAN.json", help="take the base pose from this plan")
    p.add_argument("--no-verify", action="store_true",
                   help="take --plan without the structural checks (loudly)")
    p.add_argument("--shape", metavar="SHAPE",
                   help="target region for the boundary sensors: a shape file or a built-in name")
    p.add_argument("--link-length", "-l", type=float, default=None,
                   help="link length (default: the plan's, else 1.0)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--exit-when-done", action="store_true",
                   help="exit once every planned link has folded or the chain halted")
    p.add_argument("--report", metavar="REPORT.json", help="write the final structure here")
    p.add_argument("--shared-chunks", action="store_true",
                   help="deliver plan chunks to all links through one port (faster downloads "
                        "for 10^4 links; per-link bus faults then hit all links' chunks)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress lines")
    p.add_argument("--online", action="store_true",
                   help="an online fold: no plan; --shape under the sensors, the base at "
                        "--base (docs/online.md)")
    p.add_argument("--base", metavar="X,Y[,DEG]", default=None,
                   help="with --online: where the base stands and the direction of link 1 "
                        "(default: the simulated operator's placement)")
    from bus.pcan import add_bus_arguments
    add_bus_arguments(p)
    from chainfold.network_args import add_network_arguments
    add_network_arguments(p)
    from chainfold.keys import add_key_argument
    add_key_argument(p)


def _load_shape(spec: str):
    from chainfold.cmd_run import load_region  # files, built-in names, WKT text: as run
    return load_region(spec)


def build_world(args):
    if getattr(args, "online", False):
        from chainfold.online_cli import fleet_world
        return fleet_world(args)
    from chainfold.plan_check import load_plan
    from link_firmware.sim import World
    target = _load_shape(args.shape) if args.shape else None
    if args.plan:
        # checked as run and host check theirs; the chain within the size guard
        plan = load_plan(args.plan, command="fleet", no_verify=getattr(args, "no_verify", False),
                         simulate=True, links=args.links)
        n = args.links or plan.n_links
        w = World.from_plan(plan, n_links=n, target=target)
        if args.link_length:
            w = World(n, args.link_length, w.p0, w.direction_deg, target=target)
        return w
    n = args.links or 100
    return World(n, args.link_length or 1.0, target=target)


async def run_fleet(args, bus, out=sys.stdout, world=None) -> dict:
    from chainfold.sim.rig import SimRig
    world = world if world is not None else build_world(args)
    n = world.n_links if args.links is None else args.links
    # the rig builds the fleet on the given bus (the caller's to close) and closes it again
    from chainfold.network_args import gateway_config
    async with SimRig(n, world, bus=bus, shared_chunks=bool(args.shared_chunks),
                      key=getattr(args, "key", None), gateway=gateway_config(args)) as rig:
        rig.start()  # powered on (cold): the chain numbers itself
        return await _serve(args, bus, rig.fleet, world, n, out)


async def _serve(args, bus, fleet, world, n: int, out) -> dict:
    """Run until stopped (a signal, --duration, --exit-when-done, a lost bus); the summary."""
    from bus.protocol import State
    loop = asyncio.get_running_loop()
    stop = _stop_event(bus, loop)
    t0 = loop.time()
    wall0 = time.perf_counter()
    if not args.quiet:
        print(f"fleet: {n} links, link length {world.link_length:g}, base {world.p0} "
              f"dir {world.direction_deg:g} deg, bus {getattr(bus, 'name', bus)}", file=out,
              flush=True)
        if getattr(args, "online", False):
            p0 = world.p0
            print(f"  online: give the host --base {p0[0]:.6g},{p0[1]:.6g},"
                  f"{world.direction_deg:.6g} -l {world.link_length:g}", file=out, flush=True)
    last = None
    online = getattr(args, "online", False)
    quiet = (bus.stats.frames if online else 0, loop.time())  # online: the last frame heard
    while not stop.is_set():
        try:
            await asyncio.wait_for(stop.wait(), 0.25 if args.exit_when_done else 1.0)
        except TimeoutError:
            pass
        st = fleet.states()
        line = (fleet.folded(), st.get("fault", 0), st.get("estopped", 0), world.laid)
        if not args.quiet and line != last:
            print(f"  t={loop.time() - t0:8.2f}s folded {line[0]}/{n} laid {line[3]} "
                  f"fault {line[1]} estopped {line[2]}", file=out, flush=True)
        last = line
        if args.duration is not None and loop.time() - t0 >= args.duration:
            break
        if args.exit_when_done and online:
            heard = bus.stats.frames
            if heard != quiet[0]:
                quiet = (heard, loop.time())
            halted = st.get("fault", 0) + st.get("estopped", 0)
            if halted or (fleet.folded() and loop.time() - quiet[1] >= ONLINE_QUIET_S):
                await asyncio.sleep(0.5)  # let the last frames out
                break
        elif args.exit_when_done:
            planned = [sh.fw for sh in fleet if sh.fw.plan_ok and
                       (sh.fw.own_turn is not None or sh.fw.node == 1)]
            halted = st.get("fault", 0) + st.get("estopped", 0)
            if halted or (planned and all(fw.state == State.folded for fw in planned)):
                await asyncio.sleep(0.5)  # let the last frames out
                break
    summary = _summary(args, bus, fleet, wall0)
    if bus.lost is not None:
        print(f"chainfold fleet: {bus.lost}", file=sys.stderr, flush=True)
    elif not args.quiet:
        print(f"fleet: done: {dict(fleet.states())}, laid {world.laid}, "
              f"world faults {len(world.faults)}", file=out, flush=True)
    if args.report:
        Path(args.report).write_text(json.dumps(summary, indent=1, default=str) + "\n")
    return summary


def _stop_event(bus, loop) -> asyncio.Event:
    """Set when the bus is lost or on SIGINT / SIGTERM."""
    stop = asyncio.Event()
    bus.add_loss_listener(lambda _lost: stop.set())
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError):  # pragma: no cover
            pass
    return stop


def _summary(args, bus, fleet, wall0: float) -> dict:
    """The fleet's summary (``--report``): the links, the structure, the bus or network;
    ``wall0`` the perf_counter at the start."""
    summary = fleet.summary()
    summary["structure"] = fleet.structure().to_json()
    summary["wall_time_s"] = time.perf_counter() - wall0
    net = getattr(bus, "buses", None)  # a network of channels: the first's, and each one's
    summary["bus"] = (bus.host_bus if net else bus).stats.as_dict()
    if net:
        summary["network"] = {**bus.layout.to_json(), "per_segment": bus.segment_figures(),
                              "gateway_totals": bus.gateway_totals()}
    summary["bitrate"] = bus.bitrate
    summary["bus_lost"] = None if bus.lost is None else str(bus.lost)
    summary["key"] = getattr(args, "key_source", "demo")
    if args.plan and getattr(args, "no_verify", False):
        summary["plan_verified"] = False
    return summary


def run(args) -> int:
    from chainfold.boundary import guarded

    return guarded("fleet", _run, args)


def _run(args) -> int:
    from chainfold.arg_checks import check_fleet_args
    from chainfold.network_args import check_network_args

    check_fleet_args(args)
    if args.online:
        from chainfold.online_cli import check_fleet_online_args
        check_fleet_online_args(args)
    elif args.base is not None:
        from chainfold.boundary import InputError
        raise InputError("--base: places the base of an online fold (--online); a plan "
                         "carries its own base pose")
    check_network_args(args)  # flags, numbers, output paths: before the bus opens
    from chainfold.keys import resolve_key
    resolve_key(args)
    world = build_world(args)  # the shape and the plan (checked) before the bus opens, too
    from chainfold.keys import warn_demo_key

    async def main():
        bus = open_network(args, world.n_links if args.links is None else args.links)
        warn_demo_key(args, "fleet")  # every input checked, the bus open
        try:
            return await run_fleet(args, bus, world=world)
        finally:
            bus.close()
    summary = asyncio.run(main())
    if summary["bus_lost"]:
        return EXIT_BUS_LOST
    return 0 if not summary["link_faults"] and not summary["world_faults"] else 1


def open_network(args, n_links: int):
    """One python-can bus (one -c), or a :class:`bus.segments.Network` of one per channel
    given, in chain order; InputError when the channels and the layout disagree."""
    from bus.pcan import channels_of, from_namespace, from_namespace_channel
    from bus.segments import Network
    from chainfold.cmd_run import _interface_names
    from chainfold.network_args import channel_layout
    chans = channels_of(args)
    layout = channel_layout(args, n_links, len(chans))
    if layout.n_segments == 1:
        return from_namespace(args)
    buses = []
    try:
        for ch in chans:
            buses.append(from_namespace_channel(args, ch))
    except BaseException:
        for b in buses:
            b.close()
        raise
    return Network(layout, buses, names=_interface_names(chans))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="chainfold fleet", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""One host run on a real interface, offline or online: the authenticated shell on the bus,
the candump log, the progress line, the run to its outcome, the last frames let out, the
report and its one-line summary (``chainfold host``; docs/host.md, docs/online.md)."""
from __future__ import annotations

import asyncio
import sys
import time


async def drive_host(args, bus, core, timeout: float, progress, make_report, wall0: float,
                     name: str = "host", out=sys.stdout) -> dict:
    """Run ``core`` on ``bus`` until its outcome. ``progress(t0)`` starts the progress task
    (not called with ``--quiet``); ``make_report(outcome, sim_s, wall_s)`` builds the report."""
    from bus.secoc import Authenticator, SecureBus, provisioned_key
    from host_planner.host import HostShell
    loop = asyncio.get_running_loop()
    # the epoch: wall-clock seconds, above every epoch an earlier host opened (docs/security.md)
    shell = HostShell(core, SecureBus(bus, Authenticator(
        getattr(args, "key", None) or provisioned_key(), int(time.time()))), name=name)
    rec = None
    if args.log:
        from bus.logs import LogRecorder
        rec = LogRecorder(bus, args.log, time_offset="epoch")
    t0 = loop.time()
    ticker = None if args.quiet else progress(t0)
    try:
        outcome = await shell.run(timeout)
    finally:
        if ticker is not None:
            ticker.cancel()
    # let the last frames (ESTOPs) leave; after a halt, stop again any link that still moves
    if bus.lost is None:
        await asyncio.sleep(0.1 if outcome.ok else 2.0)
    report = make_report(outcome, (outcome.time or loop.time()) - t0,
                         time.perf_counter() - wall0)
    report["key"] = getattr(args, "key_source", "demo")
    if rec is not None:
        rec.close()
    shell.close()
    if bus.lost is not None:
        print(f"chainfold host: {bus.lost}", file=sys.stderr, flush=True)
    elif not args.quiet:
        print(f"host: {outcome.outcome}: {outcome.reason} ({report['sim_time_s']:.2f} s, "
              f"{bus.stats.frames} frames)", file=out, flush=True)
    return report

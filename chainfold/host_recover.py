"""``chainfold host --recover``: lift the emergency stop of a chain, as its host, on any bus.

    chainfold host --recover -i socketcan -c can0 --key-file site.key [--links N]

An ESTOP latches in every link until the host of a newer epoch sends an authenticated
clear_fault of the session the link held (docs/security.md): this asks every link for its
state, clears the stopped ones and checks (host_planner/host/recover.py). Nothing moves: the
links keep their angles and latches, and take commands again (a new ``chainfold host --plan``
downloads and folds). The epoch is the next whole second of the wall clock, waited for, so it
is above the epoch of every host that started before (docs/security.md, "Epochs and clocks").

The report: ok, outcome (``recovered`` / ``not_recovered``), reason, culprit, cause, links,
answered, the links' states before and after, recovered / still_stopped / silent nodes, the
rounds, nacks, impersonated links, forged host frames heard, epoch, frames, wall time,
bus_lost, key. Exit status: 0 every link answered and none is stopped, 1 otherwise, 2 bad
input, 4 CAN bus lost (docs/errors.md).
"""
from __future__ import annotations

import asyncio
import sys
import time


async def run_recover(args, bus, out=sys.stdout) -> dict:
    from bus.secoc import Authenticator, SecureBus
    from host_planner.host import HostShell
    from host_planner.host.recover import RecoveryConfig, RecoveryCore

    wall0 = time.perf_counter()
    now = time.time()
    epoch = int(now) + 1  # above every epoch a host opened before now (its start second)
    await asyncio.sleep(epoch - now)
    cfg = RecoveryConfig(links=args.links)
    if args.links:  # every STATUS of a long chain heard (about 130 us each at 1 Mbit/s)
        cfg.survey_max_s = max(cfg.survey_max_s, 4 * args.links * 135 / float(bus.bitrate))
    core = RecoveryCore(cfg)
    shell = HostShell(core, SecureBus(bus, Authenticator(args.key, epoch)))
    rec = None
    if args.log:
        from bus.logs import LogRecorder
        rec = LogRecorder(bus, args.log, time_offset="epoch")
    if not args.quiet:
        print(f"host --recover: asking the chain on {getattr(bus, 'name', bus)} (epoch "
              f"{epoch})", file=out, flush=True)
    try:
        outcome = await shell.run()
    finally:
        if rec is not None:
            rec.close()
        shell.close()
    report = {**outcome.to_json(), **core.summary(), "epoch": epoch,
              "frames": bus.stats.frames, "wall_time_s": time.perf_counter() - wall0,
              "bus_lost": None if bus.lost is None else str(bus.lost),
              "key": getattr(args, "key_source", "demo")}
    if bus.lost is not None:
        print(f"chainfold host: {bus.lost}", file=sys.stderr, flush=True)
    elif not args.quiet:
        print(f"host --recover: {outcome.outcome}: {outcome.reason}", file=out, flush=True)
    return report

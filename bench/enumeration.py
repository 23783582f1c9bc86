"""Enumeration under receive loss and on short segments: how often the tail confirms at once.

    python bench/enumeration.py               # 16 seeds a row
    python bench/enumeration.py --seeds 4
    python bench/enumeration.py --chain 2001 --faults rxloss=0.1 --seeds 100 --epoch-rounds 1 32

Each row runs a 9-link plan (strip_plan(2)) on a longer chain, so that the figures are the
enumeration's: how many seeds confirm enumeration at the first NMT enumerate, the host's retries
(``enum_retries``), the runs that were never confirmed (``enum_unconfirmed``) with how each
went on (the host's ``enumeration``: ``power_on_count``, ``last_link_status``, or none: the
run halted), and the mean time to the plan download (host ``t_plan_ready``).
``--chain N --faults SPEC`` runs that one row instead; ``--epoch-rounds R ...`` runs each row
with the links' no_epoch nacks in at most R rounds of slots (``Firmware.EPOCH_NACK_ROUNDS``; 1:
every link of a slot class in its first round, the rule before stop 25), the same seeds each.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

from bus.network import Layout  # noqa: E402
from chainfold.sim import simulate  # noqa: E402
from chainfold.sim.plans import strip_plan  # noqa: E402

EVERYTHING = "loss=0.1,rxloss=0.1,dup=0.05,reorder=0.05:2,delay=1ms:2ms:0.3"
# (name, links, faults, segment size or None)
ROWS = [
    ("401 links, rxloss 10%", 401, "rxloss=0.1", None),
    ("401 links, everything", 401, EVERYTHING, None),
    ("161 links, 8-link segments", 161, None, 8),
    ("161 links, 4-link segments", 161, None, 4),
]


def row(name: str, links: int, faults: str | None, size: int | None, seeds: int,
        first_seed: int = 0) -> str:
    plan = strip_plan(2)
    hist: dict[int, int] = {}
    first = retries = unconfirmed = 0
    ends: dict[str, int] = {}
    ready = []
    t0 = time.perf_counter()
    for seed in range(first_seed, first_seed + seeds):
        layout = Layout(links, size) if size else None
        r = simulate(plan, seed=seed, faults=faults, links=links, layout=layout)
        c = r["host"]["counters"]
        first += c.get("enum_retries", 0) == 0 and c.get("enum_unconfirmed", 0) == 0
        retries += c.get("enum_retries", 0)
        hist[c.get("enum_retries", 0)] = hist.get(c.get("enum_retries", 0), 0) + 1
        unconfirmed += c.get("enum_unconfirmed", 0)
        if c.get("enum_unconfirmed", 0):
            how = str(r["host"].get("enumeration"))
            ends[how] = ends.get(how, 0) + 1
        if r["host"]["t_plan_ready"] is not None:
            ready.append(r["host"]["t_plan_ready"])
    mean = sum(ready) / len(ready) if ready else float("nan")
    spread = ", ".join(f"{k}: {v}" for k, v in sorted(hist.items()))
    how = "".join(f", {k}: {v}" for k, v in sorted(ends.items()))
    return (f"| {name} | {seeds} | {first} | {retries} | {spread} | {unconfirmed}{how} | "
            f"{mean:.3f} | {time.perf_counter() - t0:.1f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--chain", type=int, help="links of the chain of the one row to run")
    ap.add_argument("--faults", default=None, help="the fault spec of that row")
    ap.add_argument("--epoch-rounds", type=int, nargs="+", default=[], metavar="R",
                    help="run every row with at most R rounds of no_epoch nack slots")
    a = ap.parse_args(argv)
    if a.seeds < 1:
        ap.error("--seeds must be at least 1")
    if a.first_seed < 0:
        ap.error("--first-seed must be at least 0")
    if a.chain is not None and a.chain < 10:
        ap.error("--chain must be at least 10 (the plan has 9 links)")
    if any(r < 1 for r in a.epoch_rounds):
        ap.error("--epoch-rounds must be at least 1")
    if a.faults is not None and a.chain is None:
        ap.error("--faults needs --chain")
    rows = ROWS if a.chain is None else [(f"{a.chain} links, {a.faults or 'no faults'}",
                                          a.chain, a.faults, None)]
    from link_firmware.firmware import Firmware
    default = Firmware.EPOCH_NACK_ROUNDS
    print("| chain | seeds | first try | retries | seeds by retries | unconfirmed | "
          "plan ready (s, mean) | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    try:
        for rounds in a.epoch_rounds or [default]:
            Firmware.EPOCH_NACK_ROUNDS = rounds
            for name, links, faults, size in rows:
                tag = f"{name}, {rounds} no_epoch rounds" if a.epoch_rounds else name
                print(row(tag, links, faults, size, a.seeds, a.first_seed), flush=True)
    finally:
        Firmware.EPOCH_NACK_ROUNDS = default
    return 0


if __name__ == "__main__":
    sys.exit(main())

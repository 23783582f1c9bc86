"""Enumeration under receive loss and on short segments: how often the tail confirms at once.

    python bench/enumeration.py               # 16 seeds a row
    python bench/enumeration.py --seeds 4

Each row runs a 9-link plan (strip_plan(2)) on a longer chain, so that the figures are the
enumeration's: how many seeds confirm enumeration at the first NMT enumerate, the host's retries
(``enum_retries``), the runs that were never confirmed and fell back on the power-on count
(``enum_unconfirmed``), and the mean time to the plan download (host ``t_plan_ready``).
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


def row(name: str, links: int, faults: str | None, size: int | None, seeds: int) -> str:
    plan = strip_plan(2)
    first = retries = unconfirmed = 0
    ready = []
    t0 = time.perf_counter()
    for seed in range(seeds):
        layout = Layout(links, size) if size else None
        r = simulate(plan, seed=seed, faults=faults, links=links, layout=layout)
        c = r["host"]["counters"]
        first += c.get("enum_retries", 0) == 0 and c.get("enum_unconfirmed", 0) == 0
        retries += c.get("enum_retries", 0)
        unconfirmed += c.get("enum_unconfirmed", 0)
        if r["host"]["t_plan_ready"] is not None:
            ready.append(r["host"]["t_plan_ready"])
    mean = sum(ready) / len(ready) if ready else float("nan")
    return (f"| {name} | {seeds} | {first} | {retries} | {unconfirmed} | {mean:.3f} | "
            f"{time.perf_counter() - t0:.1f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=16)
    a = ap.parse_args(argv)
    if a.seeds < 1:
        ap.error("--seeds must be at least 1")
    print("| chain | seeds | first try | retries | unconfirmed | plan ready (s, mean) | wall s |")
    print("|---|---|---|---|---|---|---|")
    for name, links, faults, size in ROWS:
        print(row(name, links, faults, size, a.seeds), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of whole simulated folds: fleet + world + host on the simulated bus at 1 Mbit/s.

    python bench/run.py                        # strips of triangles, ~10^2, 10^3, 10^4 links
    python bench/run.py --shape disc           # planner plans of the disc, l chosen per size
    python bench/run.py --sizes 100 1000 --json bench.json
    python bench/run.py --sizes 100 1000 10000 --segmented   # and flat against segmented

For each size: wall time and links/s, frames per link, bus load (mean over the run and the
busiest 100 ms window), sim_time_s / actuation_bound_s. Targets (issue 5): <= 1.5 frames per
link, sim_time within 5 % of the actuation bound, bus load < 30 %, 10^4 links in < 30 s wall.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from chainfold.sim import public_report, simulate
from chainfold.sim.plans import strip_of_links

TARGETS = {"frames_per_link": 1.5, "time_ratio": 1.05, "load": 0.30, "wall_10k": 30.0}


def shape_plan(shape: str, n: int):
    """A planner plan of ``shape`` with about ``n`` links (l scaled from a calibration plan)."""
    from chainfold.cmd_run import build_plan, load_region
    from host_planner.planner import default_link_length
    poly = load_region(shape)
    l0 = default_link_length(poly)[0]
    plan, _ = build_plan(shape, l0)
    for _ in range(3):
        if abs(plan.n_links - n) <= 0.15 * n:
            break
        l0 *= math.sqrt(plan.n_links / n)
        plan, _ = build_plan(shape, l0)
    return plan, poly


def run_one(plan, target=None, seed: int = 0) -> dict:
    t = time.perf_counter()
    r = public_report(simulate(plan, seed=seed, target=target))
    r["wall_time_s"] = time.perf_counter() - t  # plan construction excluded, fleet included
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--shape", default=None, help="plan this shape (e.g. disc) instead of strips")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument("--segmented", type=int, nargs="*", metavar="NODES", default=None,
                    help="then each size flat and on segments of NODES (default 32): load "
                         "per segment, host to far end latency (bench/network_rows.py)")
    args = ap.parse_args(argv)
    rows = []
    hdr = (f"{'plan':>12} {'links':>6} {'ok':>3} {'wall s':>7} {'links/s':>8} {'frames':>7} "
           f"{'fr/link':>7} {'load mean':>9} {'load max':>8} {'sim s':>9} {'bound s':>9} "
           f"{'sim/bound':>9}")
    print(hdr)
    print("-" * len(hdr))
    for n in args.sizes:
        if args.shape:
            plan, target = shape_plan(args.shape, n)
            name = f"{args.shape} l={plan.link_length:.3g}"
        else:
            plan, target = strip_of_links(n), None
            name = "strip"
        r = run_one(plan, target, args.seed)
        ratio = r["sim_time_s"] / r["actuation_bound_s"]
        row = {"plan": name, "links": r["links"], "ok": r["ok"], "wall_s": r["wall_time_s"],
               "links_per_s": r["links"] / r["wall_time_s"], "frames": r["frames"],
               "frames_per_link": r["frames_per_link"], "load_mean": r["bus_load_mean"],
               "load_max": r["bus_load_max"], "sim_s": r["sim_time_s"],
               "bound_s": r["actuation_bound_s"], "ratio": ratio}
        rows.append(row)
        print(f"{name:>12} {row['links']:>6} {'yes' if row['ok'] else 'NO':>3} "
              f"{row['wall_s']:>7.2f} {row['links_per_s']:>8.0f} {row['frames']:>7} "
              f"{row['frames_per_link']:>7.3f} {100 * row['load_mean']:>8.3f}% "
              f"{100 * row['load_max']:>7.1f}% {row['sim_s']:>9.1f} {row['bound_s']:>9.1f} "
              f"{row['ratio']:>9.5f}", flush=True)
    misses = []
    for row in rows:
        if not row["ok"]:
            misses.append(f"{row['links']} links: did not fold")
        if row["frames_per_link"] > TARGETS["frames_per_link"]:
            misses.append(f"{row['links']} links: {row['frames_per_link']:.3f} frames/link")
        if row["ratio"] > TARGETS["time_ratio"]:
            misses.append(f"{row['links']} links: sim/bound {row['ratio']:.4f}")
        if row["load_max"] >= TARGETS["load"]:
            misses.append(f"{row['links']} links: load max {100 * row['load_max']:.1f} %")
        if row["links"] >= 9000 and row["wall_s"] >= TARGETS["wall_10k"]:
            misses.append(f"{row['links']} links: {row['wall_s']:.1f} s wall")
    print("targets: <= 1.5 frames/link, sim/bound <= 1.05, bus load < 30 %, 10^4 links < 30 s")
    print("all targets met" if not misses else "MISSED: " + "; ".join(misses))
    if args.segmented is not None:
        from network_rows import print_rows, run_rows
        print()
        print_rows(run_rows(args.sizes, args.segmented or [32], args.seed))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0 if not misses else 1


if __name__ == "__main__":
    sys.exit(main())

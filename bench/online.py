"""Benchmark of online folds (issue 9): the chain folds a shape only its sensors see.

    python bench/online.py                     # disc, default, U, ell, crescent over the simulated bus
    python bench/online.py --faults loss=0.05  # the same under frame loss (retried, never guessed)
    python bench/online.py --reach 1.6 --json online.json

For each shape: links offline / online, identical to the offline plan (same shape and lattice
frame), probes per link, probes beyond the free link's reach l (and the farthest, in l), fold
time (simulated) against the offline fold of the same shape on the same bus, wall time.
``--reach``: how far the frontier's speculative probes may reach (in l; beyond 1 they are
counted as violations of the free link's reach l, which the walk's own questions keep).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from shapely.geometry import Point, Polygon  # noqa: E402

from chainfold.sim.online import run_online  # noqa: E402

U = Polygon([(0, 0), (7, 0), (7, 5.03), (5.04, 5.03), (5.04, 2.07), (2.06, 2.07), (2.06, 5.03),
             (0, 5.03)])


def shapes():
    from chainfold.cmd_run import load_region
    return [("disc r=3", Point(0, 0).buffer(3.0, 64), None),
            ("default", load_region("default"), None),
            ("U (concave)", U, 0.5),
            ("ell (concave)", load_region("ell"), None),
            ("crescent (concave)", load_region("crescent"), None)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--faults", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reach", type=float, default=1.0)
    ap.add_argument("--stop", default="frontier", choices=["frontier", "lap"])
    ap.add_argument("--only", nargs="*", help="shape names (prefixes)")
    ap.add_argument("--json", help="write the rows here")
    a = ap.parse_args(argv)
    rows = []
    hdr = (f"{'shape':<20} {'ok':>3} {'identical':>9} {'offline':>7} {'online':>7} {'extra':>6} "
           f"{'probes/link':>11} {'>l':>5} {'max':>5} {'time vs off':>11} {'wall s':>7}")
    print(hdr)
    print("-" * len(hdr))
    for name, poly, l in shapes():
        if a.only and not any(name.startswith(p) for p in a.only):
            continue
        t = time.perf_counter()
        r = run_online(poly, l, seed=a.seed, faults=a.faults, reach=a.reach, stop=a.stop)
        wall = time.perf_counter() - t
        row = {"shape": name, "ok": r["ok"], "identical": r["identical_to_offline"],
               "offline_is_prefix": r["offline_is_prefix"], "offline_links": r["offline_links"],
               "links": r["links"], "extra_links": r["extra_links"], "probes": r["probes"],
               "probes_per_link": r["probes_per_link"],
               "probe_reach_violations": r["probe_reach_violations"],
               "probe_reach_max": r["probe_reach_max"],
               "fold_time_vs_offline": r["fold_time_vs_offline"], "sim_time_s": r["sim_time_s"],
               "offline_sim_time_s": r.get("offline_sim_time_s"),
               "probe_retries": r["faults"]["probe_retries"], "wall_s": wall,
               "reason": r["reason"]}
        rows.append(row)
        vs = row["fold_time_vs_offline"]
        print(f"{name:<20} {'yes' if r['ok'] else 'NO':>3} {str(row['identical']):>9} "
              f"{row['offline_links']:>7} {row['links']:>7} {row['extra_links']:>+6} "
              f"{row['probes_per_link']:>11.3f} {row['probe_reach_violations']:>5} "
              f"{row['probe_reach_max']:>5.2f} {('%.2fx' % vs) if vs else 'n/a':>11} {wall:>7.1f}"
              + ("" if r["ok"] else f"   {r['reason']}"))
        sys.stdout.flush()
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

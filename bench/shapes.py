"""The hard shapes at every lattice angle: failure rate and how far the structure reaches outside.

    python bench/shapes.py                        # every family, 36 angles, l = r/4 and r/8
    python bench/shapes.py --family comb --angles 72 --ratios 4
    python bench/shapes.py --jobs 2 --json sweep.json
    python bench/shapes.py --smooth 40            # the smooth shapes of docs/folding.md's Limits

For every shape of :mod:`chainfold.hard_shapes` (combs, E, M and C glyphs, gears, stars, a thin
spiral, a triangle, a sliver, a rotated bar): r is estimated once (as ``chainfold plan`` does),
then for l = r/k (``--ratios``) and ``--angles`` lattice angles evenly spread over [0, 180)
degrees (the walk's own symmetry is a turn by 180 degrees), the shape is planned at that angle
(kept, as ``chainfold plan --angle`` keeps it) and the plan checked by the verifier against the
shape.  A case fails when the planner refuses or the verifier does; the reach outside is the
verifier's ``coverage_out`` (the farthest link point outside the shape, in l).  Printed per
family: cases, failures (rate), reach outside (median, max), the worst cases, and every failure
with its one-line reason.
"""
from __future__ import annotations

import argparse
import collections
import json
import math
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from bench.environment import describe


def case(job: tuple) -> dict:
    """Plan one (shape, k, angle) and verify it against the shape."""
    from chainfold.hard_shapes import hard_shapes
    from host_planner.errors import PlannerError
    from host_planner.planner import plan_shape
    from host_planner.verify import verify_plan

    family, name, r, k, angle = job
    poly = hard_shapes()[name]
    out = {"family": family, "shape": name, "k": k, "angle": angle, "l": r / k}
    t0 = time.perf_counter()
    try:
        res = plan_shape(poly, r / k, angle)
    except PlannerError as e:
        out.update(ok=False, why=f"refused: {e}", plan_s=time.perf_counter() - t0)
        return out
    out["plan_s"] = time.perf_counter() - t0
    rep = verify_plan(res.plan, poly)
    out.update(ok=bool(rep.ok), links=res.plan.n_links, attempt=res.attempt,
               reach_out=rep.coverage_out, cover_in=rep.coverage_in, gaps=rep.gaps,
               why=None if rep.ok else "verify: " + "; ".join(rep.failures))
    return out


def run_cases(jobs: list[tuple], workers: int) -> list[dict]:
    """:func:`case` for every job, in ``workers`` processes (forked: the shapes and imports are
    shared), the slowest first (the shapes with the most components, by l); a progress line
    every 5 % of the cases, with the failures so far and an estimate of the time left.  Rows
    come back in the jobs' order."""
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i][3] / jobs[i][2])
    todo = [jobs[i] for i in order]
    out: list[dict | None] = [None] * len(jobs)
    t0 = time.perf_counter()
    every = max(1, len(jobs) // 20)
    fails = 0

    def tick(n: int) -> None:
        if n % every == 0 or n == len(jobs):
            dt = time.perf_counter() - t0
            left = dt / n * (len(jobs) - n)
            print(f"  {n}/{len(jobs)} cases, {fails} failed, {dt:.0f} s, about {left:.0f} s left",
                  flush=True)

    if workers > 1:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(workers) as pool:
            for n, (i, row) in enumerate(pool.imap_unordered(_indexed, enumerate(todo)), 1):
                out[order[i]] = row
                fails += not row["ok"]
                tick(n)
    else:
        for n, job in enumerate(todo, 1):
            row = case(job)
            out[order[n - 1]] = row
            fails += not row["ok"]
            tick(n)
    return [r for r in out if r is not None]


def _indexed(item: tuple[int, tuple]) -> tuple[int, dict]:
    return item[0], case(item[1])


def _load() -> str:
    try:
        return " ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        return "?"


def feature_sizes(names: dict[str, str]) -> dict[str, float | str]:
    """r per shape (or the one-line refusal of the estimate)."""
    from chainfold.hard_shapes import hard_shapes
    from host_planner.errors import PlannerError
    from host_planner.planner import default_link_length

    shapes = hard_shapes()
    out: dict[str, float | str] = {}
    for name in names:
        try:
            out[name] = default_link_length(shapes[name])[1]
        except PlannerError as e:
            out[name] = str(e)
    return out


#: How the sweep names a failure, by the words of its one-line reason (first match).
REASONS = (("climbing stuck", "climbing stuck"),
           ("reached unfolded", "a configuration no pattern folds"),
           ("climbing layer reaches", "climbing past 3 l at every offset"),
           ("covers the shape", "shape not covered within 3 l"),
           ("falls apart", "sub-lattice falls apart"),
           ("no r:", "no feature size"),
           ("verify:", "verifier"))


def reason(why: str) -> str:
    return next((name for words, name in REASONS if words in why), "other")


def percentiles(xs: list[float]) -> str:
    """'median p90 p99 max' of ``xs`` (nearest rank), or dashes."""
    if not xs:
        return f"{'-':>6} {'-':>5} {'-':>5} {'-':>5}"
    ys = sorted(xs)
    at = [ys[min(len(ys) - 1, math.ceil(q * len(ys)) - 1)] for q in (0.9, 0.99)]
    return f"{statistics.median(ys):6.2f} {at[0]:5.2f} {at[1]:5.2f} {ys[-1]:5.2f}"


def summary(rows: list[dict]) -> None:
    """Per family and l, then for all: cases, failures (refused or not verified), plans reaching
    more than 2.5 l outside the shape (the issue's bound), reach percentiles (in l), the worst
    case; then the failures by reason and every failure with its one-line reason."""
    by = collections.defaultdict(list)
    for d in rows:
        by[(d["family"], d["k"])].append(d)
    print(f"\n{'family':8} {'l':>5} {'cases':>5} {'failed':>6} {'rate':>6} {'>2.5l':>5}  "
          f"reach out: median   p90   p99   max  worst")

    def line(name: str, k: str, ds: list[dict]) -> None:
        fails = sum(not d["ok"] for d in ds)
        reach = [d["reach_out"] for d in ds if d.get("reach_out") is not None]
        over = sum(x > 2.5 for x in reach)
        worst = max((d for d in ds if d.get("reach_out") is not None),
                    key=lambda d: d["reach_out"], default=None)
        w = f"{worst['shape']} at {worst['angle']:g} deg" if worst else "-"
        print(f"{name:8} {k:>5} {len(ds):5d} {fails:6d} {fails / max(len(ds), 1):6.1%} {over:5d}"
              f"  {'':>11}{percentiles(reach)}  {w}")

    for (fam, k), ds in sorted(by.items()):
        line(fam, f"r/{k}", ds)
    line("all", "", rows)
    fails = [d for d in rows if not d["ok"]]
    reasons = collections.Counter(reason(d["why"]) for d in fails)
    print("failed by reason: " + (", ".join(f"{n} {r}" for r, n in reasons.most_common())
                                  or "none"))
    shapes = collections.Counter(d["shape"] for d in fails)
    print("failed by shape: " + (", ".join(f"{s} {n}" for s, n in shapes.most_common()) or "none"))
    for d in fails:
        print(f"  FAIL {d['shape']:14} r/{d['k']} {d['angle']:6.1f} deg: {d['why'][:150]}")


def smooth(n_blobs: int, angles: list[float]) -> None:
    """The smooth shapes of docs/folding.md's "Limits": a disc, the built-in shapes without
    holes and ``n_blobs`` random smooth blobs (chainfold.holed_shapes.blob, seeds 0..), at l =
    r/4 and each angle kept: how many fold at the first lattice offset, how many at all, and
    how many plans the verifier passes."""
    import numpy as np
    from shapely.geometry import Point

    from chainfold.holed_shapes import blob
    from host_planner.errors import PlannerError
    from host_planner.planner import default_link_length, plan_shape
    from host_planner.shape_io import builtin_shape, builtin_shape_names
    from host_planner.verify import verify_plan

    shapes = {"disc": Point(0, 0).buffer(10, 64)}
    for name in builtin_shape_names():
        poly = builtin_shape(name)
        if not poly.interiors:
            shapes[name] = poly
    for seed in range(n_blobs):
        shapes[f"blob {seed}"] = blob(np.random.default_rng(seed), 10.0)
    first = folded = verified = n = 0
    for name, poly in shapes.items():
        l = default_link_length(poly)[0]
        for angle in angles:
            n += 1
            try:
                res = plan_shape(poly, l, angle)
            except PlannerError as e:
                print(f"  {name:10} {angle:5.0f}  refused: {str(e)[:110]}")
                continue
            folded += 1
            first += res.attempt == 0 and not res.turned
            verified += verify_plan(res.plan, poly).ok
    print(f"smooth shapes ({len(shapes)} x {len(angles)} angles, l = r/4): {first} of {n} fold at "
          f"the first offset, {folded} at all, {verified} verified")


def main(argv=None) -> int:
    from chainfold.hard_shapes import families

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", action="append", help="only these families (default: all)")
    ap.add_argument("--angles", type=int, default=36, help="angles over [0, 180) (default 36)")
    ap.add_argument("--ratios", default="4,8", help="l = r/k for these k (default 4,8)")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--json", metavar="FILE", help="write every case as JSON")
    ap.add_argument("--smooth", type=int, metavar="N",
                    help="instead: a disc, the built-ins and N random blobs at 5 angles")
    a = ap.parse_args(argv)
    print("environment:", describe())
    if a.smooth is not None:
        smooth(a.smooth, [0.0, 17.0, 45.0, 73.0, 120.0])
        return 0
    fams = {f: s for f, s in families().items() if not a.family or f in a.family}
    names = {name: fam for fam, shapes in fams.items() for name in shapes}
    t0 = time.perf_counter()
    rs = feature_sizes(names)
    told = (f"{n} {r:.3g}" if isinstance(r, float) else f"{n}: {r}" for n, r in rs.items())
    print(f"feature sizes ({time.perf_counter() - t0:.1f} s): " + ", ".join(told))
    load0 = _load()
    ks = [int(x) for x in a.ratios.split(",")]
    angles = [180.0 * i / a.angles for i in range(a.angles)]
    jobs, rows = [], []
    for name, fam in names.items():
        r = rs[name]
        for k in ks:
            if not isinstance(r, float):
                rows += [{"family": fam, "shape": name, "k": k, "angle": ang, "ok": False,
                          "why": f"no r: {r}"} for ang in angles]
                continue
            jobs += [(fam, name, r, k, ang) for ang in angles]
    t0 = time.perf_counter()
    rows += run_cases(jobs, a.jobs)
    print(f"{len(jobs)} plans in {time.perf_counter() - t0:.0f} s ({a.jobs} worker(s), load "
          f"average before and after: {load0} / {_load()})")
    summary(rows)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

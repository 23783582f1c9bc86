"""Planning benchmark: time and links/s for ~10^3..10^6 links, scaling exponent, and networkx.

    python bench/plan.py                 # all sizes (about a minute)
    python bench/plan.py --sizes 1e3 1e4 # some
    python bench/plan.py --one 1e5       # one size in this process, JSON out (used internally)

Each size runs in a fresh process, so "whole process" includes interpreter start and imports.  The
shape is a disc of radius 10 with l chosen for the target number of links.  For the largest size,
the plan is also written to a file and checked by ``chainfold verify PLAN.json`` in a subprocess
of its own: its wall time (interpreter start, imports, reading the file, verifying, printing) and
its peak RSS (the child's own, from wait4) against the 4 s and 500 MB targets.  In the same run,
``networkx.eulerian_path`` is timed on the same structure's graph (a trail graph: exactly two odd
vertices) where it finishes in reasonable time, and the strict incremental rigidity test reports the
max number of nonrigid vertices along networkx's order (ours is at most 1 by construction and by
the verifier).  Figures are printed as measured in this run, with ratios.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

# links of a disc of radius 10 at l = 0.5 (measured); links scale as 1/l^2
REF_L, REF_LINKS = 0.5, 4516


def one(target: float, nx_limit: float, plan_only: bool = False, save: str | None = None) -> dict:
    t_start = time.perf_counter()
    import numpy as np
    from shapely.geometry import Point

    from host_planner.planner import plan_shape
    from host_planner.verify import rigidity_steps, verify_plan

    l = REF_L * math.sqrt(REF_LINKS / target)
    poly = Point(0, 0).buffer(10.0, 256)
    t0 = time.perf_counter()
    res = plan_shape(poly, l, 0.0)
    t_plan = time.perf_counter() - t0
    n = res.plan.n_links
    out = {
        "target": target,
        "links": n,
        "l": l,
        "plan_s": t_plan,
        "links_per_s": n / t_plan,
        "climb_share": res.fold.stats["links_by_kind"].get("climb", 0) / n,
    }
    if save:
        res.plan.save(save)
    if plan_only:
        return out
    import scipy.sparse.csgraph  # noqa: F401  (the verifier's, imported on first use: not timed)

    t0 = time.perf_counter()
    rep = verify_plan(res.plan, None)
    out["verify_s"] = time.perf_counter() - t0
    out["verify_ok"] = bool(rep.ok)
    out["max_nonrigid"] = rep.max_nonrigid
    out["links_per_triangle"] = rep.links_per_triangle
    if n <= nx_limit:
        import networkx as nx

        chain = [tuple(v) for v in res.plan.lattice_vertices.tolist()]
        g = nx.Graph()
        g.add_edges_from(zip(chain[:-1], chain[1:]))
        t0 = time.perf_counter()
        path = list(nx.eulerian_path(g))
        out["nx_s"] = time.perf_counter() - t0
        order = [path[0][0]] + [e[1] for e in path]
        ids = {}
        seq = [ids.setdefault(v, len(ids)) for v in order]
        pos = np.zeros((len(ids), 2))
        for v, i in ids.items():
            pos[i] = (v[0] * math.sqrt(3) / 2, v[1] / 2)
        out["nx_max_nonrigid"] = rigidity_steps(seq, pos)["max"]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out["process_s"] = time.perf_counter() - t_start
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="*", type=float, default=[1e3, 1e4, 1e5, 1e6])
    ap.add_argument("--one", type=float)
    ap.add_argument("--nx-limit", type=float, default=2e5, help="largest plan handed to networkx")
    ap.add_argument("--plan-only", action="store_true", help="with --one: plan and exit")
    ap.add_argument("--save", metavar="PLAN.json", help="with --one: write the plan there")
    a = ap.parse_args()
    if a.one:
        print(json.dumps(one(a.one, a.nx_limit, a.plan_only, a.save)))
        return 0
    rows = []
    for s in a.sizes:
        t0 = time.perf_counter()
        r = subprocess.run(
            [sys.executable, os.path.abspath(__file__), "--one", str(s), "--nx-limit", str(a.nx_limit)],
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            print(f"size {s:g}: failed: {r.stderr.strip().splitlines()[-1] if r.stderr else r.returncode}")
            continue
        d = json.loads(r.stdout.strip().splitlines()[-1])
        d["whole_process_s"] = wall
        t0 = time.perf_counter()
        subprocess.run([sys.executable, os.path.abspath(__file__), "--one", str(s), "--plan-only"],
                       capture_output=True, text=True, check=True)
        d["plan_process_s"] = time.perf_counter() - t0
        rows.append(d)
    print(f"{'links':>9} {'plan s':>8} {'links/s':>9} {'plan proc':>9} {'verify s':>9} {'all proc':>9} {'peak MB':>8} "
          f"{'nrig':>4} {'nx s':>8} {'nx/ours':>8} {'nx nrig':>7}")
    for d in rows:
        nx_s = d.get("nx_s")
        nx_col = f"{nx_s:8.3f}" if nx_s is not None else "       -"
        ratio_col = f"{nx_s / d['plan_s']:8.1f}" if nx_s is not None else "       -"
        print(
            f"{d['links']:9d} {d['plan_s']:8.3f} {d['links_per_s']:9.0f} {d['plan_process_s']:9.2f} {d['verify_s']:9.3f} "
            f"{d['whole_process_s']:9.2f} {d['peak_rss_mb']:8.0f} {d['max_nonrigid']:4d} "
            f"{nx_col} {ratio_col} "
            f"{d.get('nx_max_nonrigid', '-'):>7}"
        )
    if len(rows) >= 2:
        big = [d for d in rows if d["links"] >= 5e3]
        if len(big) >= 2:
            a_, b_ = big[0], big[-1]
            for key, what in (("plan_s", "planning"), ("verify_s", "verification (in process)")):
                k = math.log(b_[key] / a_[key]) / math.log(b_["links"] / a_["links"])
                print(f"scaling exponent of {what} time between {a_['links']} and {b_['links']} links: {k:.2f}")
    if a.sizes:
        cli_verify(max(a.sizes))
    print("plan proc: a whole process that imports, plans and exits; all proc: plan + verify + networkx")
    print("targets (issue 2/6): 10^6 links planned in < 2 s whole process, verified in < 4 s, < 500 MB; exponent <= 1.1")
    return 0


def cli_verify(size: float) -> dict | None:
    """Plan ``size`` links into a file, then time ``chainfold verify FILE`` as a whole process."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "plan.json")
        r = subprocess.run([sys.executable, os.path.abspath(__file__), "--one", str(size), "--plan-only",
                            "--save", path], capture_output=True, text=True)
        if r.returncode != 0:
            print(f"chainfold verify: no plan of {size:g} links: {r.stderr.strip().splitlines()[-1:]}")
            return None
        links = json.loads(r.stdout.strip().splitlines()[-1])["links"]
        mb = os.path.getsize(path) / 1e6
        env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
        with open(os.path.join(tmp, "out"), "w+") as out:
            t0 = time.perf_counter()
            p = subprocess.Popen([sys.executable, "-m", "chainfold.cli", "verify", path], stdout=out,
                                 stderr=subprocess.STDOUT, env=env, cwd=ROOT)
            _, status, ru = os.wait4(p.pid, 0)  # the child's own rusage (RUSAGE_CHILDREN is a max)
            wall = time.perf_counter() - t0
            p.returncode = os.waitstatus_to_exitcode(status)
            out.seek(0)
            first = (out.read().splitlines() or ["-"])[0]
    peak = ru.ru_maxrss / 1024.0
    print(f"chainfold verify PLAN.json ({links} links, {mb:.0f} MB of JSON), one whole process: "
          f"{wall:.2f} s wall ({wall / 4.0:.2f} of the 4 s target), {ru.ru_utime + ru.ru_stime:.2f} s CPU, "
          f"peak RSS {peak:.0f} MB ({peak / 500.0:.2f} of 500 MB); exit {p.returncode}: {first}")
    return {"links": links, "wall_s": wall, "peak_rss_mb": peak, "exit": p.returncode}


if __name__ == "__main__":
    sys.exit(main())

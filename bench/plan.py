"""Planning benchmark: time and links/s for ~10^3..10^6 links, scaling exponent, and networkx.

    python bench/plan.py                 # all sizes, disc and holed shapes (about two minutes)
    python bench/plan.py --sizes 1e3 1e4 # some
    python bench/plan.py --one 1e5       # one size in this process, JSON out (used internally)
    python bench/plan.py --sizes --holed annulus --holed-sizes 1e4 1e6   # only holed shapes
    python bench/plan.py --cli annulus --repeat 3   # chainfold plan/verify of 10^6 links, whole

Each size runs in a fresh process, so "whole process" includes interpreter start and imports.  The
shape is a disc of radius 10 with l chosen for the target number of links.  For the largest size,
the plan is also written to a file and checked by ``chainfold verify PLAN.json`` in a subprocess
of its own: its wall time (interpreter start, imports, reading the file, verifying, printing) and
its peak RSS (the child's own, from wait4) against the 4 s and 500 MB targets.  In the same run,
``networkx.eulerian_path`` is timed on the same structure's graph (a trail graph: exactly two odd
vertices) where it finishes in reasonable time, and the strict incremental rigidity test reports the
max number of nonrigid vertices along networkx's order (ours is at most 1 by construction and by
the verifier).  Figures are printed as measured in this run, with ratios.

Shapes with holes (``--holed``, default the built-in ``annulus`` and ``disc3``, a disc of radius 10
minus three discs of radius 1.5) are planned at ``--holed-sizes`` links (default 10^4, 10^5, 10^6),
each size in a fresh process, and verified against the shape there (holes verified: the
structure's holes equal the shape's).  The planner itself counts a holed plan's pieces and holes
(``verify.structure_holes``) and measures how far every plan's climbing reaches out and checks
that it covers the shape (``verify.farthest_uncovered``, timed again on its own for the disc:
"cover s", beside the verifier's own coverage_in, "vcover s") before returning it, so a plan's
time includes those checks; scipy (the verifier's, not the planner's)
is imported before the timer.  A link length at which the planner refuses (a
one-line FoldError / LatticeError) is printed as a refusal.  For the largest holed size the shape
is written as WKT and ``chainfold plan SHAPE.wkt -l L -o PLAN.json`` (r not estimated: -l
gives l), the same with ``--feature-size`` (r estimated too, in a forked worker) and
``chainfold verify PLAN.json SHAPE.wkt`` are timed as whole processes (wall, and CPU of the
process and its children, user + system, and peak RSS, from wait4) against the 2 s / 4 s /
500 MB targets, ``--repeat`` times each, interleaved; the best of each is compared, CPU beside
wall (on a shared machine the wall time is mostly waiting for a core).  ``--cli SHAPE`` runs
only that part, at the largest of ``--holed-sizes``.  At ``--png-sizes`` (default 10^5) the
plan's picture is drawn (``host_planner.draw``, as ``chainfold plan --png`` does) and timed in
process; for the first holed shape at that size ``chainfold plan SHAPE.wkt -l L --png F`` is
timed whole, with and without the picture.
"""
from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import math
import os
import resource
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from bench.environment import OPTIONAL, describe  # noqa: E402

# links of a disc of radius 10 at l = 0.5 (measured); links scale as 1/l^2
REF_L, REF_LINKS = 0.5, 4516

# holed shapes: (description, l, links planned at that l and angle 0 (measured)); links ~ 1/l^2
HOLED = {
    "annulus": ("built-in annulus: disc r = 10 minus disc r = 4", 0.03082, 968926),
    "disc3": ("disc r = 10 minus discs r = 1.5 at (4, 0), (-2, 3.5), (-2, -3.5)", 0.03248, 967076),
}

TARGET_PLAN_S, TARGET_VERIFY_S, TARGET_MB, TARGET_EXP = 2.0, 4.0, 500.0, 1.1


def holed_shape(name: str):
    """The holed benchmark shape ``name`` (a valid shapely Polygon with interiors)."""
    if name == "annulus":
        from host_planner.shape_io import builtin_shape

        return builtin_shape("annulus")
    if name == "disc3":
        import shapely

        from chainfold.holed_shapes import named
        from host_planner.shape_io import parse_shape_text

        poly = named()["disc3"]
        # through WKT, so that this is exactly the shape ``chainfold plan disc3.wkt`` reads
        return parse_shape_text(
            shapely.to_wkt(poly, rounding_precision=-1), fmt="wkt", name="disc3"
        )
    raise SystemExit(f"unknown holed shape {name!r} (have: {', '.join(HOLED)})")


def holed_l(name: str, target: float) -> float:
    _, l_ref, n_ref = HOLED[name]
    return l_ref * math.sqrt(n_ref / target)


def render(plan, poly) -> float:
    """Seconds to draw ``plan`` as ``chainfold plan --png`` does (to a temporary PNG)."""
    import tempfile

    import matplotlib

    from host_planner.draw import draw_plan

    matplotlib.use("Agg")
    import matplotlib.pyplot  # (imported before the timer, as the plan's imports are)

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        draw_plan(
            plan.vertices,
            os.path.join(tmp, "plan.png"),
            poly,
            link_length=plan.link_length,
            labels=plan.labels,
            title=f"{plan.n_links} links",
        )
        return time.perf_counter() - t0


def one_holed(
    name: str,
    target: float,
    angle: float,
    plan_only: bool = False,
    save: str | None = None,
    png: bool = False,
) -> dict:
    t_start = time.perf_counter()
    from host_planner.errors import PlannerError
    from host_planner.planner import plan_shape
    from host_planner.verify import verify_plan

    poly = holed_shape(name)
    l = holed_l(name, target)
    out = {
        "shape": name,
        "target": target,
        "l": l,
        "angle": angle,
        "shape_holes": len(poly.interiors),
    }
    if not plan_only:
        import scipy.sparse.csgraph  # (the verifier's: not timed)
        import scipy.spatial  # noqa: F401
    t0 = time.perf_counter()
    try:
        res = plan_shape(poly, l, angle)
    except PlannerError as e:
        out["refused"] = f"{type(e).__name__}: {e}"
        out["plan_s"] = time.perf_counter() - t0
        return out
    out["plan_s"] = t_plan = time.perf_counter() - t0
    n = res.plan.n_links
    out.update(
        links=n,
        links_per_s=n / t_plan,
        attempt=res.attempt,
        failed_attempts=len(res.failures),
        pipes=len(res.plan.meta.get("pipes") or []),
    )
    if save:
        res.plan.save(save)
    if plan_only:
        return out
    t0 = time.perf_counter()
    rep = verify_plan(res.plan, poly)
    out["verify_s"] = time.perf_counter() - t0
    out["verify_ok"] = bool(rep.ok)
    out["failures"] = list(rep.failures)
    out["holes"] = rep.holes
    out["holes_ok"] = rep.holes == rep.shape_holes == len(poly.interiors)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if png:
        out["png_s"] = render(res.plan, poly)
    out["process_s"] = time.perf_counter() - t_start
    return out


def one(
    target: float,
    nx_limit: float,
    plan_only: bool = False,
    save: str | None = None,
    png: bool = False,
) -> dict:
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
    out.update(_timed_cover(res.plan, poly))
    if save:
        out.update(_timed_save(res.plan, save))
    if plan_only:
        return out
    import scipy.sparse.csgraph  # noqa: F401  (the verifier's, imported on first use: not timed)

    t0 = time.perf_counter()
    rep = verify_plan(res.plan, None)
    out["verify_s"] = time.perf_counter() - t0
    out["verify_ok"] = bool(rep.ok)
    out["max_nonrigid"] = rep.max_nonrigid
    out["links_per_triangle"] = rep.links_per_triangle
    if n <= nx_limit and importlib.util.find_spec("networkx") is None:
        out["nx_missing"] = True
    elif n <= nx_limit:
        import networkx as nx

        chain = [tuple(v) for v in res.plan.lattice_vertices.tolist()]
        g = nx.Graph()
        g.add_edges_from(itertools.pairwise(chain))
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
    if png:
        out["png_s"] = render(res.plan, poly)
    out["process_s"] = time.perf_counter() - t_start
    return out


def _timed_cover(plan, poly) -> dict:
    """Seconds of the planner's coverage check of ``plan`` (``verify.farthest_uncovered``, part
    of ``plan_s``: every returned plan passes it) and of the verifier's own ``coverage_in`` on
    the same plan (the exact farthest distance; scipy imported before either timer)."""
    import numpy as np
    import scipy.spatial  # noqa: F401

    from host_planner.verify import farthest_uncovered
    from host_planner.verify.coverage import _coverage_in

    l, V = plan.link_length, plan.vertices
    t0 = time.perf_counter()
    gap = farthest_uncovered(poly, l, V)
    t1 = time.perf_counter()
    k = np.arange(1, len(V))
    cin = _coverage_in(poly, k - 1, k, V, l, 3.0 * l)[0] / l
    t2 = time.perf_counter()
    return {"cover_s": t1 - t0, "covered": gap is None, "verifier_cover_s": t2 - t1,
            "cover_in": cin}


def _timed_save(plan, path: str) -> dict:
    """Seconds to write ``plan`` to ``path`` (Plan.save), and to make the same JSON text with the
    standard json module (what writing cost before, without a declared fast path)."""
    t0 = time.perf_counter()
    plan.save(path)
    t1 = time.perf_counter()
    text = json.dumps(plan.to_json(), separators=(",", ":"))
    t2 = time.perf_counter()
    return {"save_s": t1 - t0, "json_module_s": t2 - t1, "json_mb": len(text) / 1e6}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="*", type=float, default=[1e3, 1e4, 1e5, 1e6])
    ap.add_argument("--one", type=float)
    ap.add_argument("--nx-limit", type=float, default=2e5, help="largest plan handed to networkx")
    ap.add_argument("--plan-only", action="store_true", help="with --one: plan and exit")
    ap.add_argument("--save", metavar="PLAN.json", help="with --one: write the plan there")
    ap.add_argument(
        "--shape", default="disc", help=f"with --one: disc, or a holed shape ({', '.join(HOLED)})"
    )
    ap.add_argument(
        "--holed", nargs="*", default=list(HOLED), help="holed shapes to plan (none: skip)"
    )
    ap.add_argument("--holed-sizes", nargs="*", type=float, default=[1e4, 1e5, 1e6])
    ap.add_argument("--angle", type=float, default=0.0, help="lattice angle for the holed shapes")
    ap.add_argument(
        "--png-sizes", nargs="*", type=float, default=[1e5], help="sizes whose picture is timed"
    )
    ap.add_argument(
        "--png", action="store_true", help="with --one: time drawing the plan's picture"
    )
    ap.add_argument("--cli", metavar="SHAPE", choices=list(HOLED),
                    help="only the whole-process chainfold plan/verify runs of this holed shape, "
                    "at the largest --holed-sizes")
    ap.add_argument("--repeat", type=int, default=1, metavar="N",
                    help="whole-process CLI runs of each command, interleaved (default 1)")
    a = ap.parse_args()
    if a.repeat < 1:
        ap.error(f"--repeat {a.repeat}: must be at least 1")
    if a.cli:
        print("environment:", describe())
        size = max(a.holed_sizes)
        return 0 if cli_holed(a.cli, holed_l(a.cli, size), a.angle, a.repeat) else 1
    if a.one:
        if a.shape == "disc":
            d = one(a.one, a.nx_limit, a.plan_only, a.save, a.png)
        else:
            d = one_holed(a.shape, a.one, a.angle, a.plan_only, a.save, a.png)
        d["accelerators_imported"] = [n for n in OPTIONAL if n in sys.modules]
        print(json.dumps(d))
        return 0
    print("environment:", describe())
    used: set[str] = set()
    if a.sizes:
        used.update(disc(a))
    if a.holed and a.holed_sizes:
        used.update(holed(a))
    print(
        "optional accelerators imported by the benchmark's processes: "
        f"{', '.join(sorted(used)) or 'none'}"
    )
    print(
        "targets (issue 2/6): 10^6 links planned in < 2 s whole process, verified in < 4 s, < 500 "
        "MB; exponent <= 1.1"
    )
    return 0


def disc(a) -> set[str]:
    """The disc at every size (one process each, then a plan-only one), its table and scaling,
    and ``chainfold verify`` of the largest; returns the optional accelerators imported."""
    used: set[str] = set()
    rows = []
    for s in a.sizes:
        t0 = time.perf_counter()
        argv = ["--one", str(s), "--nx-limit", str(a.nx_limit)] + (
            ["--png"] if s in a.png_sizes else []
        )
        r = _bench(argv)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            print(
                f"size {s:g}: failed: "
                f"{r.stderr.strip().splitlines()[-1] if r.stderr else r.returncode}"
            )
            continue
        d = json.loads(r.stdout.strip().splitlines()[-1])
        used.update(d.get("accelerators_imported", ()))
        d["whole_process_s"] = wall
        t0 = time.perf_counter()
        _bench(["--one", str(s), "--plan-only"], check=True)
        d["plan_process_s"] = time.perf_counter() - t0
        rows.append(d)
    _disc_table(rows)
    cli_verify(max(a.sizes))
    print(
        "plan proc: a whole process that imports, plans and exits; all proc: plan + verify + "
        "networkx"
    )
    print("cover s: the planner's coverage check of the plan (verify.farthest_uncovered, "
          "part of plan s); vcover s: the verifier's coverage_in on the same plan")
    if any(d.get("nx_missing") for d in rows):
        print("networkx is not installed (it is a test extra: pip install -e '.[test]'): "
              "no comparison with networkx.eulerian_path")
    return used


def _disc_table(rows: list[dict]) -> None:
    print("disc r = 10 (simply connected), angle 0:")
    print(
        f"{'links':>9} {'plan s':>8} {'links/s':>9} {'plan proc':>9} {'verify s':>9} "
        f"{'all proc':>9} {'peak MB':>8} "
        f"{'nrig':>4} {'nx s':>8} {'nx/ours':>8} {'nx nrig':>7} {'png s':>6} "
        f"{'cover s':>8} {'cover/plan':>10} {'vcover s':>8}"
    )
    for d in rows:
        nx_s = d.get("nx_s")
        nx_col = f"{nx_s:8.3f}" if nx_s is not None else "       -"
        ratio_col = f"{nx_s / d['plan_s']:8.1f}" if nx_s is not None else "       -"
        print(
            f"{d['links']:9d} {d['plan_s']:8.3f} {d['links_per_s']:9.0f} "
            f"{d['plan_process_s']:9.2f} {d['verify_s']:9.3f} "
            f"{d['whole_process_s']:9.2f} {d['peak_rss_mb']:8.0f} {d['max_nonrigid']:4d} "
            f"{nx_col} {ratio_col} "
            f"{d.get('nx_max_nonrigid', '-'):>7} {_fmt(d.get('png_s'), 6, 2)} "
            f"{d['cover_s']:8.3f} {d['cover_s'] / d['plan_s']:10.1%} "
            f"{d['verifier_cover_s']:8.3f}"
        )
    big = [d for d in rows if d["links"] >= 5e3]
    if len(rows) >= 2 and len(big) >= 2:
        a_, b_ = big[0], big[-1]
        for key, what in (("plan_s", "planning"), ("verify_s", "verification (in process)")):
            k = math.log(b_[key] / a_[key]) / math.log(b_["links"] / a_["links"])
            print(
                f"scaling exponent of {what} time between {a_['links']} and {b_['links']} "
                f"links: {k:.2f}"
            )


def _bench(argv: list[str], check: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, os.path.abspath(__file__), *argv],
        capture_output=True,
        text=True,
        check=check,
    )


def _fmt(x, w: int, p: int) -> str:
    return f"{x:{w}.{p}f}" if x is not None else " " * (w - 1) + "-"


def holed(a) -> set[str]:
    """The holed shapes: one process per size (plan, verify, picture), one plan-only process;
    returns the optional accelerators those processes imported."""
    used: set[str] = set()
    for name in a.holed:
        print(f"\n{name} ({HOLED[name][0]}), angle {a.angle:g}:")
        print(
            f"{'links':>9} {'l':>8} {'plan s':>8} {'links/s':>9} {'plan proc':>9} {'verify s':>9} "
            f"{'all proc':>9} "
            f"{'peak MB':>8} {'holes':>7} {'attempt':>7} {'pipes':>5} {'png s':>6}"
        )
        rows = []
        for s in a.holed_sizes:
            d = _holed_row(a, name, s)
            if d is not None:
                used.update(d.get("accelerators_imported", ()))
                if "refused" not in d:
                    rows.append(d)
        if rows:
            _holed_summary(a, name, rows)
    print(
        "holed: plan s includes the planner's own structure check of the plan; holes: "
        "structure/shape; "
        "attempt: lattice offset used (failed attempts before it)"
    )
    return used


def _holed_row(a, name: str, s: float) -> dict | None:
    """One size of one holed shape, as a table row (None: the process failed; a refusal is
    printed and returned with its ``refused``)."""
    argv = ["--one", str(s), "--shape", name, "--angle", str(a.angle)]
    t0 = time.perf_counter()
    r = _bench(argv + (["--png"] if s in a.png_sizes else []))
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        print(
            f"{s:9g}: failed: "
            f"{r.stderr.strip().splitlines()[-1] if r.stderr else r.returncode}"
        )
        return None
    d = json.loads(r.stdout.strip().splitlines()[-1])
    if "refused" in d:
        print(f"{s:9g} {d['l']:8.5f} refused after {d['plan_s']:.2f} s: {d['refused']}")
        return d
    d["whole_process_s"] = wall
    t0 = time.perf_counter()
    _bench([*argv, "--plan-only"], check=True)
    d["plan_process_s"] = time.perf_counter() - t0
    holes = f"{d['holes']}/{d['shape_holes']}" + ("" if d["holes_ok"] else "!")
    att = f"{d['attempt']}" + (f"({d['failed_attempts']}x)" if d["failed_attempts"] else "")
    print(
        f"{d['links']:9d} {d['l']:8.5f} {d['plan_s']:8.3f} {d['links_per_s']:9.0f} "
        f"{d['plan_process_s']:9.2f} "
        f"{d['verify_s']:9.3f} {d['whole_process_s']:9.2f} {d['peak_rss_mb']:8.0f} "
        f"{holes:>7} {att:>7} "
        f"{d['pipes']:5d} {_fmt(d.get('png_s'), 6, 2)}"
        + ("" if d["verify_ok"] else "  VERIFY FAILED: " + "; ".join(d["failures"]))
    )
    return d


def _holed_summary(a, name: str, rows: list[dict]) -> None:
    """Holes verified at every size, the scaling exponents, the whole-process CLI runs of the
    largest size against the targets (and the picture's, for the first shape)."""
    ok = all(d["verify_ok"] and d["holes_ok"] for d in rows)
    print(
        "holes verified (structure's holes == shape's, verifier passes) at every size: "
        f"{'yes' if ok else 'NO'}"
    )
    if len(rows) >= 2:
        a_, b_ = rows[0], rows[-1]
        for key, what in (
            ("plan_s", "planning (in process, includes its structure check)"),
            ("plan_process_s", "planning (whole process)"),
            ("verify_s", "verification (in process)"),
        ):
            k = math.log(b_[key] / a_[key]) / math.log(b_["links"] / a_["links"])
            print(
                f"scaling exponent of {what} between {a_['links']} and {b_['links']} links: "
                f"{k:.2f} "
                f"({k / TARGET_EXP:.2f} of the {TARGET_EXP} target)"
            )
    big = rows[-1]
    if a.png_sizes and name == a.holed[0]:
        near = min(rows, key=lambda d: abs(math.log(d["target"] / max(a.png_sizes[0], 1.0))))
        if "png_s" in near:
            cli_png(name, near["l"], a.angle)
    cl = cli_holed(name, big["l"], a.angle, a.repeat)
    if cl:
        peak = max(big["peak_rss_mb"], cl[0]["peak_rss_mb"], cl[1]["peak_rss_mb"])
        print(
            f"{name}, {big['links']} links against the targets: plan whole process "
            f"{cl[0]['cpu_s']:.2f} s CPU ({cl[0]['cpu_s'] / TARGET_PLAN_S:.2f} of "
            f"{TARGET_PLAN_S:g} s), {cl[0]['wall_s']:.2f} s wall "
            f"({cl[0]['wall_s'] / TARGET_PLAN_S:.2f}; plan-only bench process "
            f"{big['plan_process_s']:.2f} s wall), verify whole process "
            f"{cl[1]['wall_s']:.2f} s wall ({cl[1]['wall_s'] / TARGET_VERIFY_S:.2f} of "
            f"{TARGET_VERIFY_S:g} s), "
            f"peak {peak:.0f} MB ({peak / TARGET_MB:.2f} of {TARGET_MB:g} MB)"
        )


def _timed(argv: list[str], cwd: str) -> dict:
    """Run ``python -m chainfold.cli ARGV`` as one whole process: wall, CPU, own peak RSS
    (wait4)."""
    import tempfile

    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with tempfile.TemporaryFile("w+") as out:
        t0 = time.perf_counter()
        p = subprocess.Popen(
            [sys.executable, "-m", "chainfold.cli", *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=cwd,
        )
        _, status, ru = os.wait4(p.pid, 0)  # the child's own rusage (RUSAGE_CHILDREN is a max)
        wall = time.perf_counter() - t0
        out.seek(0)
        first = (out.read().splitlines() or ["-"])[0]
    return {
        "wall_s": wall,
        "cpu_s": ru.ru_utime + ru.ru_stime,  # (the child's waited-for children included)
        "user_s": ru.ru_utime,
        "sys_s": ru.ru_stime,
        "peak_rss_mb": ru.ru_maxrss / 1024.0,
        "exit": os.waitstatus_to_exitcode(status),
        "first": first,
    }


def _write_wkt(name: str, path: str) -> None:
    import shapely

    with open(path, "w") as f:
        f.write(shapely.to_wkt(holed_shape(name), rounding_precision=-1) + "\n")


def cli_holed(name: str, l: float, angle: float, repeat: int = 1) -> tuple[dict, dict] | None:
    """``chainfold plan SHAPE.wkt -l L -o PLAN.json``, the same with ``--feature-size``, then
    ``chainfold verify PLAN.json SHAPE.wkt``, each timed whole ``repeat`` times (interleaved);
    returns the best (least CPU) plan and verify runs, None when one failed."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        shp, plan = os.path.join(tmp, f"{name}.wkt"), os.path.join(tmp, "plan.json")
        _write_wkt(name, shp)
        cmds = {
            "plan": ["plan", shp, "-l", repr(l), "--angle", repr(angle), "-o", plan],
            "plan --feature-size": ["plan", shp, "-l", repr(l), "--angle", repr(angle),
                                    "--feature-size", "-o", plan + ".r"],
            "verify": ["verify", plan, shp],
        }
        runs: dict[str, list[dict]] = {k: [] for k in cmds}
        print(f"load average before: {os.getloadavg()[0]:.1f}")
        for _ in range(repeat):
            for what, argv in cmds.items():
                r = _timed(argv, tmp)
                print(
                    f"chainfold {what.split()[0]} "
                    f"{' '.join(os.path.basename(x) if tmp in x else x for x in argv[1:])}: "
                    f"{r['wall_s']:.2f} s wall, {r['cpu_s']:.2f} s CPU ({r['user_s']:.2f} user, "
                    f"{r['sys_s']:.2f} system), peak RSS {r['peak_rss_mb']:.0f} MB; "
                    f"exit {r['exit']}: {r['first']}"
                )
                if r["exit"] != 0:
                    return None
                runs[what].append(r)
        print(f"load average after: {os.getloadavg()[0]:.1f}")
    best = {k: min(v, key=lambda r: r["cpu_s"]) for k, v in runs.items()}
    p, pr = best["plan"], best["plan --feature-size"]
    print(
        f"best of {repeat}: chainfold plan -l {p['cpu_s']:.2f} s CPU, "
        f"{min(r['wall_s'] for r in runs['plan']):.2f} s wall (wall / CPU "
        f"{p['wall_s'] / p['cpu_s']:.1f}); with --feature-size {pr['cpu_s']:.2f} s CPU "
        f"({pr['cpu_s'] / p['cpu_s']:.2f}x), "
        f"{min(r['wall_s'] for r in runs['plan --feature-size']):.2f} s wall"
    )
    return p, best["verify"]


def cli_png(name: str, l: float, angle: float) -> None:
    """``chainfold plan SHAPE.wkt -l L`` with and without ``--png``, whole processes."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        shp = os.path.join(tmp, f"{name}.wkt")
        _write_wkt(name, shp)
        base = ["plan", shp, "-l", repr(l), "--angle", repr(angle)]
        r0 = _timed(base, tmp)
        r1 = _timed([*base, "--png", os.path.join(tmp, "plan.png")], tmp)
    print(
        f"picture: chainfold plan {name}.wkt -l {l:.5g} --png F: {r1['wall_s']:.2f} s wall "
        f"(without --png {r0['wall_s']:.2f} s: the picture adds {r1['wall_s'] - r0['wall_s']:.2f} "
        "s), "
        f"peak RSS {r1['peak_rss_mb']:.0f} MB; exit {r1['exit']}: {r1['first']}"
    )


def cli_verify(size: float) -> dict | None:
    """Plan ``size`` links into a file, then time ``chainfold verify FILE`` as a whole process."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "plan.json")
        r = subprocess.run(
            [
                sys.executable,
                os.path.abspath(__file__),
                "--one",
                str(size),
                "--plan-only",
                "--save",
                path,
            ],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            print(
                f"chainfold verify: no plan of {size:g} links: {r.stderr.strip().splitlines()[-1:]}"
            )
            return None
        child = json.loads(r.stdout.strip().splitlines()[-1])
        links = child["links"]
        print(f"writing the plan of {links} links ({child['json_mb']:.0f} MB): Plan.save "
              f"{child['save_s']:.2f} s; the same text by the json module "
              f"{child['json_module_s']:.2f} s ({child['json_module_s'] / child['save_s']:.1f}x)")
        mb = os.path.getsize(path) / 1e6
        env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
        with open(os.path.join(tmp, "out"), "w+") as out:
            t0 = time.perf_counter()
            p = subprocess.Popen(
                [sys.executable, "-m", "chainfold.cli", "verify", path],
                stdout=out,
                stderr=subprocess.STDOUT,
                env=env,
                cwd=ROOT,
            )
            _, status, ru = os.wait4(p.pid, 0)  # the child's own rusage (RUSAGE_CHILDREN is a max)
            wall = time.perf_counter() - t0
            p.returncode = os.waitstatus_to_exitcode(status)
            out.seek(0)
            first = (out.read().splitlines() or ["-"])[0]
    peak = ru.ru_maxrss / 1024.0
    print(
        f"chainfold verify PLAN.json ({links} links, {mb:.0f} MB of JSON), one whole process: "
        f"{wall:.2f} s wall ({wall / 4.0:.2f} of the 4 s target), {ru.ru_utime + ru.ru_stime:.2f} "
        "s CPU, "
        f"peak RSS {peak:.0f} MB ({peak / 500.0:.2f} of 500 MB); exit {p.returncode}: {first}"
    )
    return {"links": links, "wall_s": wall, "peak_rss_mb": peak, "exit": p.returncode}


if __name__ == "__main__":
    sys.exit(main())

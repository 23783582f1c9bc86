"""Unbraced rhombi per plan, and where each one sits.

    python bench/rhombi.py                        # built-in, hard and holed shapes, 3 angles
    python bench/rhombi.py --angles 0,17,45 --json rhombi.json
    python bench/rhombi.py --before               # each plan also without the brace links

For every shape (the built-in ones at the planner's own angle; chainfold.hard_shapes at
``--angles``, l = r/4; chainfold.holed_shapes' named shapes and ``--holed`` random ones at
l = 0.6) the plan is made and verified against the shape; the count is the verifier's
``unbraced_rhombi``.  Each rhombus (two lattice triangles whose shared edge is not a link) is
then found on the plan's lattice chain and classified by the labels of its four sides and the
direction of its missing edge:

* ``pipe row``: a side is a pipe fill (``pipe:c``): the pipe's verticals (pipes.py);
* ``paired row``: the missing edge is vertical and the sides are strip and zig-zag links: a
  strip's east-line vertical in a row folded together with its neighbour (fold._pair_rows);
* ``junction seam``: a diagonal, bottom or zig-zag edge between strip and zig-zag links: where a
  junction coming down a column met rows folded from below;
* ``climbing``: a side is a climbing or connector link (notches, slits, a junction entered from
  a climbing layer).

Also printed: the seams (paths of missing edges; no vertex has more than two), whether one
ends at the chain's start or end, and the brace links the walk laid at its end
(host_planner.seams); ``--before`` plans every case a second time with the run at the end
replaced by one that lays nothing, and prints that count beside.  The figures of
docs/verifier.md, "Unbraced rhombi".
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from bench.environment import describe

CLASSES = ("paired row", "pipe row", "junction seam", "climbing")


def rhombi(P: list[tuple[int, int]], labels: list[str]) -> list[tuple[tuple, str]]:
    """Every unbraced rhombus of the lattice chain ``P``: (missing edge, class)."""
    from host_planner.lattice import DIRECTIONS

    link = {frozenset((P[k - 1], P[k])): k for k in range(1, len(P))}
    V = set(P)
    out = []
    for u in V:
        for d in range(3):
            v = (u[0] + DIRECTIONS[d][0], u[1] + DIRECTIONS[d][1])
            if v not in V or frozenset((u, v)) in link:
                continue
            ks = []
            for s in (-1, 1):
                ax, ay = DIRECTIONS[(d + s) % 6]
                a = (u[0] + ax, u[1] + ay)
                ks += [link.get(frozenset((u, a))), link.get(frozenset((v, a)))]
            if None in ks:
                continue
            kinds = {labels[k - 1].split(":", 1)[0] for k in ks}
            if "pipe" in kinds:
                cls = "pipe row"
            elif kinds & {"climb", "connector"}:
                cls = "climbing"
            elif u[0] == v[0]:
                cls = "paired row"
            else:
                cls = "junction seam"
            out.append(((u, v), cls))
    return out


def seams(found: list[tuple[tuple, str]]) -> list[set]:
    """The seams: the connected pieces of the missing edges (as vertex sets)."""
    adj = collections.defaultdict(set)
    for (u, v), _ in found:
        adj[u].add(v)
        adj[v].add(u)
    seen: set = set()
    out = []
    for s in adj:
        if s in seen:
            continue
        comp, stack = set(), [s]
        while stack:
            x = stack.pop()
            if x not in comp:
                comp.add(x)
                stack.extend(adj[x])
        seen |= comp
        out.append(comp)
    return out


def _count_without_braces(poly, l, angle) -> int:
    """The verifier's count for the same case planned without the run at the chain's end."""
    import host_planner.fold as fold
    from host_planner.planner import plan_shape
    from host_planner.verify import verify_plan

    keep = fold.close_at_end
    fold.close_at_end = lambda w: 0
    try:
        res = plan_shape(poly, l, angle)
    finally:
        fold.close_at_end = keep
    return int(verify_plan(res.plan, poly).unbraced_rhombi)


def cases(angles: list[float], holed: int, only: set | None = None) -> list[tuple]:
    """(name, polygon, l or None, angle or None) of every case, or of those named in ``only``."""
    from chainfold.hard_shapes import hard_shapes
    from chainfold.holed_shapes import holed as holed_shape
    from chainfold.holed_shapes import named
    from host_planner.feature_size import estimate_feature_size
    from host_planner.shape_io import builtin_shape, builtin_shape_names

    def wanted(n: str) -> bool:
        return only is None or n in only

    out = [(n, builtin_shape(n), None, None) for n in builtin_shape_names() if wanted(n)]
    for n, p in hard_shapes().items():
        if wanted(n):
            r = float(estimate_feature_size(p).r)
            out += [(n, p, r / 4, a) for a in angles]
    out += [(n, p, 0.6, a) for n, p in named().items() for a in angles[:2] if wanted(n)]
    out += [(f"holed {s}", holed_shape(s), 0.6, 0.0) for s in range(holed)
            if wanted(f"holed {s}")]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--angles", default="0,30,75", help="lattice angles of the hard shapes")
    ap.add_argument("--holed", type=int, default=4, help="random holed shapes")
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--only", help="comma-separated shape names: only these cases")
    ap.add_argument("--before", action="store_true",
                    help="also plan each case without the brace links at the chain's end")
    a = ap.parse_args(argv)
    from host_planner.errors import PlannerError
    from host_planner.planner import plan_shape
    from host_planner.verify import verify_plan

    print(describe())
    rows = []
    total: collections.Counter = collections.Counter()
    t0 = time.process_time()
    most = cycles = on_start = 0
    only = None if a.only is None else set(a.only.split(","))
    for name, poly, l, angle in cases([float(x) for x in a.angles.split(",")], a.holed, only):
        try:
            res = plan_shape(poly, l, angle)
        except PlannerError as e:
            print(f"{name:20s} {angle}: refused: {str(e)[:70]}")
            continue
        rep = verify_plan(res.plan, poly)
        P = [tuple(map(int, v)) for v in res.plan.lattice_vertices]
        found = rhombi(P, res.plan.labels)
        if len(found) != rep.unbraced_rhombi:
            raise SystemExit(f"{name}: {len(found)} rhombi found, the verifier counts "
                             f"{rep.unbraced_rhombi}")
        by = collections.Counter(c for _, c in found)
        total.update(by)
        sm = seams(found)
        at = [w for w, v in (("start", P[0]), ("end", P[-1])) if any(v in s for s in sm)]
        deg = collections.Counter(x for (u, v), _ in found for x in (u, v))
        most = max(most, max(deg.values(), default=0))
        cycles += sum(1 for c in sm if sum(deg[x] for x in c) == 2 * len(c))
        on_start += "start" in at
        braces = res.fold.stats["links_by_kind"].get("brace", 0)
        before = _count_without_braces(poly, l, angle) if a.before else None
        rows.append({"shape": name, "angle": angle, "links": res.plan.n_links, "ok": rep.ok,
                     "unbraced_rhombi": rep.unbraced_rhombi, "gaps": rep.gaps, "braces": braces,
                     "seams": len(sm), "classes": dict(by), "before": before})
        ang = "auto" if angle is None else f"{angle:g}"
        was = "" if before is None else f" (before {before:4d})"
        print(f"{name:20s} {ang:>5s} {res.plan.n_links:6d} links"
              f"  {rep.unbraced_rhombi:4d} rhombi{was}"
              f"  {len(sm):3d} seams  braces {braces}  "
              + "  ".join(f"{c} {by[c]}" for c in CLASSES if by[c])
              + (f"  (a seam at the chain's {'/'.join(at)})" if at else "")
              + ("" if rep.ok else "  VERIFY FAILED"))
    n = sum(total.values())
    per = n / max(len(rows), 1)
    print(f"total: {n} unbraced rhombi in {len(rows)} plans ({per:.1f} per plan); "
          + ", ".join(f"{c} {total[c]}" for c in CLASSES)
          + f"; braces laid {sum(r['braces'] for r in rows)}; {time.process_time() - t0:.0f} s CPU")
    print(f"seams: at most {most} missing edges at a vertex, {cycles} closed; "
          f"{on_start} plans with a seam at the chain's start")
    if a.before:
        b = sum(r["before"] for r in rows)
        print(f"before the brace links: {b}; after: {n} ({b - n} closed, "
              f"{sum(1 for r in rows if r['before'] > r['unbraced_rhombi'])} plans of {len(rows)})")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

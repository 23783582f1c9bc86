"""Exhaustive search over the trails that fold a paired row: can another order brace it?

    python bench/trail_search.py                   # the 6x8 comb at 0 degrees, 2 and 3 rows
    python bench/trail_search.py --shape "comb deep" --rows 2,3,4

A junction whose neighbour N ends below it folds N and its own strip S together, row by row
(``fold._pair_rows``), and leaves N's east-line vertical out of every row: one unbraced rhombus
per row (docs/verifier.md, "Unbraced rhombi").  This plans the shape at l = r/4, takes the
first such pair of the plan's walk, and searches every trail from the pair's first row over the
full fill of its first ``rows`` rows (the edges the walk laid there, N's east-line verticals and
S's far-line verticals), under two rules: the walk's (a link to a new vertex is followed by one
that fixes it) and the verifier's (a vertex is rigid once linked to two rigid vertices not in line
with it; at most one nonrigid vertex after every link).  The trail may end anywhere; it must leave
nothing nonrigid.  Printed per rule: the most edges a trail lays and which of the verticals it
lays, beside what the walk laid; once with the trail ending where the walk's row ends (the tip
at S's near line, from which the walk goes on, N's verticals added) and once ending anywhere
(S's far-line verticals added too: the junction would then not come back down to its foot).
"""
from __future__ import annotations

import argparse
import itertools
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def best_trail(edges, rigid0, tip, strict: bool, end=None, limit: int = 5_000_000):
    """(most edges laid, the trail, cut short) from ``tip`` over ``edges`` (frozensets), with
    the vertices ``rigid0`` rigid, ending at ``end`` (None: anywhere) with nothing nonrigid;
    ``strict``: the walk's rule, else the verifier's."""
    inc: dict = {}
    for i, e in enumerate(edges):
        for v in e:
            inc.setdefault(v, []).append(i)
    best: list = [-1, None]
    seen: set = set()
    budget = [limit]

    def inline(p, a, b):
        return (a[0] - p[0]) * (b[1] - p[1]) == (a[1] - p[1]) * (b[0] - p[0])

    def dfs(tip, used, rigid, pend, held, trail):
        budget[0] -= 1
        if budget[0] < 0 or (tip, used, pend, held) in seen:
            return
        seen.add((tip, used, pend, held))
        if pend is None and (end is None or tip == end) and len(trail) - 1 > best[0]:
            best[0], best[1] = len(trail) - 1, list(trail)
        for i in inc.get(tip, ()):
            if used >> i & 1:
                continue
            (v,) = edges[i] - {tip}
            if tip in rigid and v in rigid:
                if strict and pend is not None:
                    continue  # the walk fixes a new vertex with the very next link
                nxt = (rigid, pend, held)
            elif pend is None:
                if tip not in rigid:
                    continue
                nxt = (rigid, v, (tip,))
            else:
                # a link of the nonrigid vertex to a rigid one (either way round)
                other = v if tip == pend else (tip if v == pend else None)
                if other is None or other not in rigid:
                    continue
                hs = (*held, other)
                if any(not inline(pend, hs[0], h) for h in hs[1:]):
                    nxt = (rigid | {pend}, None, None)
                elif strict:
                    continue  # in line: the walk's rule leaves it nonrigid
                else:
                    nxt = (rigid, pend, hs)
            trail.append(v)
            dfs(v, used | 1 << i, *nxt, trail)
            trail.pop()

    sys.setrecursionlimit(100_000)
    dfs(tip, 0, frozenset(rigid0), None, None, [tip])
    return best[0], best[1], budget[0] < 0


def first_pair(shape: str):
    """(lattice chain, index of the pair's first link, N's column's east line) of the first
    ``fold._paired_on`` of the plan's walk."""
    import host_planner.fold as fold
    from chainfold.hard_shapes import hard_shapes
    from host_planner.feature_size import estimate_feature_size
    from host_planner.planner import plan_shape

    starts: list = []
    keep = fold._paired_on

    def record(w, f, unf, x, k, *rest):
        starts.append((w, len(w.chain), f(fold.B(x, k))[0]))
        return keep(w, f, unf, x, k, *rest)

    fold._paired_on = record
    try:
        poly = hard_shapes()[shape]
        res = plan_shape(poly, float(estimate_feature_size(poly).r) / 4, 0.0)
    finally:
        fold._paired_on = keep
    P = [tuple(map(int, v)) for v in res.plan.lattice_vertices]
    for w, s, line in starts:
        if len(w.chain) == len(P) and [tuple(v) for v in w.chain] == P:
            return P, s, line
    raise SystemExit(f"{shape}: the plan's walk folds no paired row")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--shape", default="comb 6x8")
    ap.add_argument("--rows", default="2,3")
    a = ap.parse_args(argv)
    P, s, line = first_pair(a.shape)
    print(f"{a.shape}: the first paired row starts at link {s}, tip {P[s - 1]}, N's east line "
          f"{line}")
    for n in (int(x) for x in a.rows.split(",")):
        m = s + 8 * n  # the walk lays 8 links per paired row
        laid = [frozenset((P[i - 1], P[i])) for i in range(s, m)]
        verts = {v for e in laid for v in e}
        rigid0 = set(P[:s])
        verticals = []
        for i in (line, line + 2):  # N's east line, S's far line
            for v in sorted(x for x in verts if x[0] == i):
                e = frozenset((v, (i, v[1] - 2)))
                if (i, v[1] - 2) in verts | rigid0 and e not in laid:
                    verticals.append(e)
        edges = laid + verticals
        print(f"  {n} rows: the walk lays {len(laid)} links; full fill {len(edges)} edges "
              f"({len(verticals)} verticals: N's and S's)")
        east = [e for e in verticals if next(iter(e))[0] == line]
        for what, es, end in (("ending where the walk's row ends, N's verticals added",
                               laid + east, P[m - 1]),
                              ("ending anywhere, N's and S's verticals added", edges, None)):
            for strict in (True, False):
                t0 = time.process_time()
                k, trail, cut = best_trail(es, rigid0, P[s - 1], strict, end)
                on = {frozenset(e) for e in itertools.pairwise(trail)}
                n_east = sum(1 for e in east if e in on)
                print(f"    {what}, {'walk' if strict else 'verifier'} rule: at most {k} "
                      f"edges, {n_east} of N's {len(east)} east-line verticals, ends at "
                      f"{trail[-1]}{' (search cut short)' if cut else ''}; "
                      f"{time.process_time() - t0:.2f} s CPU")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Seams: the short diagonals a fold walk leaves out, and the run that closes the last one.

Where two parts of the walk meet (a junction coming down onto rows folded from below, a paired
row, a pipe row) a few lattice edges between rigid vertices stay out, and the faces beside them
are *unbraced rhombi*: two lattice triangles whose shared edge is not a link.  The left-out
edges line up into *seams* (docs/folding.md, "Limits"): every vertex inside a seam has exactly
its two seam edges not laid, so a link onto a seam can only go on along it, and a seam can be
closed only by one run from one of its ends to the other.  A run that starts and ends at
vertices the chain passes through changes the parity of both ends' degrees, and in a chain only
its two ends have odd degree: so a seam is closed only where one of its ends is the chain's last
vertex and the run may end the chain at the other (docs/verifier.md, "Unbraced rhombi").

:func:`close_at_end` lays that run: from the walk's tip, while an edge at the tip is the short
diagonal of an unbraced rhombus, it is laid (label ``brace``).  Both its ends are rigid, so the
link adds no nonrigid vertex, and it turns one rhombus into two filled triangles without
touching any other face.  Pure, on the walk's own bookkeeping (its direction bitmasks).
"""
from __future__ import annotations

from collections.abc import Iterator

from .lattice import DIRECTION_OF, DIRECTIONS, Vertex

__all__ = ["BRACE", "close_at_end", "open_diagonals"]

#: The label of the links that close a seam at the chain's end (host_planner.plan.LABEL_KINDS).
BRACE = "brace"


def _has(adj: dict[Vertex, int], u: Vertex, d: int) -> bool:
    return bool(adj.get(u, 0) >> (d % 6) & 1)


def open_diagonals(adj: dict[Vertex, int], u: Vertex) -> Iterator[Vertex]:
    """The vertices v beside u such that u-v is not laid but is the short diagonal of an
    unbraced rhombus: both lattice triangles on u-v have their other two sides laid.

    ``adj``: per vertex the bitmask of the directions of its links (:attr:`fold.Walk.adj`).
    With u-v in direction d, the triangles' apexes are u + D[d-1] and u + D[d+1], and from the
    apex u + D[d+1] the side to v has direction d - 1 (D[d+1] + D[d-1] = D[d])."""
    for d in range(6):
        if _has(adj, u, d):
            continue
        dx, dy = DIRECTIONS[d]
        v = (u[0] + dx, u[1] + dy)
        if v not in adj:
            continue
        ok = True
        for s in (-1, 1):
            if not _has(adj, u, d + s):
                ok = False
                break
            ax, ay = DIRECTIONS[(d + s) % 6]
            if not _has(adj, (u[0] + ax, u[1] + ay), d - s):
                ok = False
                break
        if ok:
            yield v


def _run_from(adj: dict[Vertex, int], tip: Vertex) -> list[Vertex]:
    """The longest run of open diagonals from ``tip`` (a seam from its end; where the tip has
    two, each is followed and the longer kept).  Works on a copy of the bits it would set."""
    best: list[Vertex] = []
    for v in open_diagonals(adj, tip):
        run = [v]
        trial = dict(adj)
        _lay(trial, tip, v)
        u = v
        while True:
            nxt = next(open_diagonals(trial, u), None)
            if nxt is None:
                break
            _lay(trial, u, nxt)
            run.append(nxt)
            u = nxt
        if len(run) > len(best):
            best = run
    return best


def _lay(adj: dict[Vertex, int], u: Vertex, v: Vertex) -> None:
    d = DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]
    adj[u] = adj.get(u, 0) | 1 << d
    adj[v] = adj.get(v, 0) | 1 << ((d + 3) % 6)


def close_at_end(w) -> int:
    """Close the seam that ends at the walk's tip, if any, by laying it to its other end (the
    chain then ends there).  ``w``: a finished :class:`host_planner.fold.Walk` (nothing
    pending).  Returns the number of links laid, each closing one unbraced rhombus."""
    if w.pending is not None or len(w.chain) < 2:
        return 0
    run = _run_from(w.adj, w.tip)
    for v in run:  # every v is rigid: a vertex of the structure, and nothing is pending
        w.step(v, BRACE)
    return len(run)

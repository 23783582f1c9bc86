"""Pipes (Section VI of the paper): how the walk reaches and leaves the holes of a shape.

The fold walk goes counter-clockwise around what it has folded, so on its own it never gets
inside a hole.  For every hole a *pipe* is cut: the strip of one column between the hole and the
outer boundary (or another hole) is taken out of the sub-lattice for the walk, so that the hole
is part of the outside.  The walk climbs into the hole along the pipe's west wall (leaving a line
of rigid climbing apexes on the pipe's near line), goes round the hole, and fills the pipe on its
way out while it folds the strip east of the pipe downwards (:func:`host_planner.fold.pipe_row`).

Which column: the fill happens when the strip east of the pipe is folded from above, past the
pipe, which is how the walk folds the first column beyond the hole's east end.  So the
candidates for each hole are the columns under the hole from its east end westwards, the pipe
being the strip just below the hole, and, rotated, those above its west end.  A pipe opens to
the outside or into another hole, whose own pipe leads on: every hole is reached through a
chain of pipes from the outside, never a ring of them (:func:`pipe_choices`).  Candidates are
ordered by how well the strip beside the pipe can fill it (:func:`_pipe_tier`: one strip all
along the pipe, running on beside the hole), east end first among equals, and the planner tries
them in that order.

Holes too close to each other or to the outer boundary for the link length: the sub-lattice does
not separate them (:func:`check_holes`), or no column below them can be cut; both are refused
with a message naming the hole.
"""
from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from .errors import LatticeError
from .lattice import LatticeFrame

__all__ = ["Pipe", "check_holes", "hole_name", "pipe_candidates", "pipe_choices"]

Pipe = tuple[int, int, int, int]  # (column, lowest row, highest row, mouth: -1 bottom, +1 top)


def hole_name(polygon, n: int) -> str:
    """``hole 2 (around (3.1, -2.0))``: 1-based, in the shape's own coordinates."""
    p = polygon.interiors[n - 1]
    from shapely.geometry import Polygon

    c = Polygon(p).representative_point()
    return f"hole {n} (around ({c.x:.4g}, {c.y:.4g}))"


def pipe_candidates(polygon, membership, frame: LatticeFrame, n: int) -> list[Pipe]:
    """Columns under hole ``n`` (1-based) that can be cut open, best first (:func:`_pipe_tier`),
    east end first among equals."""
    return [p for p, _to in _candidates(polygon, membership, frame, n)]


def _candidates(polygon, membership, frame: LatticeFrame, n: int) -> list[tuple[Pipe, int]]:
    """(pipe, where its mouth opens: 0 the outside, m hole m) for hole ``n``, best first.

    The pipe is the strip of a column just below the hole (or, rotated, just above it).  Its far
    end opens to the outside, or to another hole m, whose own pipe then leads on (a hole stacked
    on another along the lattice lines, as in a bar of holes, has no column that reaches the
    outside without passing beside the other hole).
    """
    ring = polygon.interiors[n - 1]
    pts = frame.world_to_local(np.asarray(ring.coords))
    h2 = 2.0 * frame.h
    l = frame.link_length
    cx0, cx1 = math.floor(pts[:, 0].min() / h2), math.floor(pts[:, 0].max() / h2)
    below: list[tuple[Pipe, int]] = []
    above: list[tuple[Pipe, int]] = []
    for c in range(cx1, cx0 - 1, -1):
        sel = pts[(pts[:, 0] >= c * h2) & (pts[:, 0] <= (c + 1) * h2)]
        if len(sel) == 0:
            continue
        j_mid = math.floor(0.5 * (sel[:, 1].min() + sel[:, 1].max()) / l)  # a row in the hole
        if membership.contains(c, j_mid):
            continue  # the column's sub-lattice runs through the hole here (it is thin)
        strips = membership.column_strips(c)
        low = [s for s in strips if s.hi < j_mid]
        if low and (membership.contains(c + 1, low[-1].lo)
                    or membership.contains(c + 1, low[-1].hi)):
            s = low[-1]
            to = 0 if len(low) == 1 else _opens_to(polygon, frame, n, c, s.lo - 1)
            if to is not None:
                below.append(((s.c, s.lo, s.hi, -1), to))  # mouth at the bottom
        high = [s for s in strips if s.lo > j_mid]
        if high and (membership.contains(c - 1, high[0].lo)
                     or membership.contains(c - 1, high[0].hi)):
            s = high[0]
            to = 0 if len(high) == 1 else _opens_to(polygon, frame, n, c, s.hi + 1)
            if to is not None:
                above.append(((s.c, s.lo, s.hi, +1), to))  # mouth at the top
    # the 180-degree rotation maps a pipe below a hole's east end onto one above its west end
    cands = [p for pair in zip(below, reversed(above), strict=False) for p in pair]
    cands += below[len(above):] + list(reversed(above))[len(below):]
    # stable: east end first per tier
    return sorted(cands, key=lambda pt: _pipe_tier(membership, pt[0]))


def _opens_to(polygon, frame: LatticeFrame, n: int, c: int, j: int) -> int | None:
    """Where the gap in column c at row j (not in the sub-lattice) belongs: 0 the outside, m
    hole m (the boundary ring nearest to the component's centre), None hole n itself."""
    from shapely.geometry import Point

    x, y = frame.local_to_world([[(2 * c + 0.5) * frame.h, (j + 0.25) * frame.link_length]])[0]
    p = Point(x, y)
    rings = [polygon.exterior, *polygon.interiors]
    m = min(range(len(rings)), key=lambda k: p.distance(rings[k]))
    return None if m == n else m


#: a pipe's fill strip running on at least this many rows beside the hole is reached from the
#: hole's side first (:func:`_pipe_tier`)
FILL_BESIDE_HOLE = 5


def _pipe_tier(membership, p: Pipe) -> int:
    """How likely the walk is to fill pipe ``p``: 0 best .. 3 worst.

    The pipe is filled by the strip on its far side from the wall (east of a pipe with its mouth
    at the bottom; west, rotated, of one with its mouth at the top), folded from the hole outwards
    past the pipe.  That works when the fill strip is one strip all along the pipe, and so is the
    wall (3: another hole or the outside breaks one of them; such a pipe was never filled in our
    measurements), and best when the fill strip runs on beside the hole for FILL_BESIDE_HOLE rows
    or more (0): its part beside the hole is folded on the walk round the hole, and the rest is
    reached from there as a hanging part.  A fill strip that ends about where the pipe does (1) or
    short of it (2) is more often folded from its other side first (a zig-zag from the next
    column), and then nothing fills the pipe.  Measured on bench/holes.py's 46 shapes x 3 angles
    x 3 lattice offsets x up to 6 pipe choices: 450 of the 529 pipe sets all of tier 0 folded
    (85 %), 340 of the other 1,852 (18 %); none with a pipe of tier 3.
    """
    c, lo, hi, mouth = p
    fill, wall = (c + 1, c - 1) if mouth < 0 else (c - 1, c + 1)
    fs = [s for s in membership.column_strips(fill) if s.lo <= hi and s.hi >= lo]
    ws = [s for s in membership.column_strips(wall) if s.lo <= hi and s.hi >= lo]
    if len(fs) != 1 or len(ws) != 1:
        return 3
    beside = fs[0].hi - hi if mouth < 0 else lo - fs[0].lo
    return 0 if beside >= FILL_BESIDE_HOLE else (1 if beside >= 0 else 2)


def pipe_choices(polygon, membership, frame: LatticeFrame, limit: int = 4) -> Iterator[list[Pipe]]:
    """Sets of pipes (one per hole) to try, best first, at most ``limit``: the k-th set takes each
    hole's k-th candidate, or the next one that does not clash with the holes' before it nor
    closes a ring of pipes (hole to hole and back: every hole must lead to the outside).
    Raises LatticeError naming a hole that no column below or above can be cut open for."""
    per_hole = []
    for n in range(1, len(polygon.interiors) + 1):
        cands = _candidates(polygon, membership, frame, n)
        if not cands:
            raise LatticeError(
                f"{hole_name(polygon, n)} is too close to another hole or to the outer boundary "
                f"for l={frame.link_length:.4g}: no strip below or above it reaches the outside or "
                f"another hole to cut a pipe; use a smaller link length"
            )
        per_hole.append(cands)
    seen: set[tuple] = set()
    for k in range(limit):
        pipes: list[Pipe] = []
        to: dict[int, int] = {}  # hole -> where its pipe opens (0 the outside)
        for n, cands in enumerate(per_hole, start=1):
            for d in range(len(cands)):
                p, t = cands[(k + d) % len(cands)]
                if not any(_clash(p, q) for q in pipes) and not _ring(to, n, t):
                    pipes.append(p)
                    to[n] = t
                    break
            else:
                break
        key = tuple(pipes)
        if len(pipes) == len(per_hole) and key not in seen:
            seen.add(key)
            yield pipes
        if k + 1 >= max(len(c) for c in per_hole):
            return


def _ring(to: dict[int, int], n: int, t: int) -> bool:
    """Would hole n's pipe opening into t close a ring of pipes (t leads back to n)?"""
    while t and t != n:
        t = to.get(t, 0)  # a hole without a pipe yet: its own choice checks the rest
    return t == n


def _clash(p: Pipe, q: Pipe) -> bool:
    """Two pipes in the same or neighbouring columns whose rows come within one of each other
    (one pipe's wall would be the other pipe)."""
    return abs(p[0] - q[0]) <= 1 and p[1] <= q[2] + 1 and q[1] <= p[2] + 1


def check_holes(polygon, membership, frame: LatticeFrame) -> None:
    """Refuse when the sub-lattice does not keep every hole of the shape apart.

    The region of the sub-lattice (its strips and the zig-zags between them, as polygons: a few
    per column) must have one hole per hole of the shape, each around that hole.  Otherwise
    the hole merges with the outside or with another hole at this link length.
    """
    from shapely.geometry import Point, Polygon
    from shapely.ops import unary_union

    if not len(polygon.interiors):
        return
    # in lattice coordinates (i, Y): integers, so the union is exact (world coordinates left
    # slivers between neighbouring polygons that GEOS could lose whole strips to), and an affine
    # map keeps the topology
    polys = []
    for s in membership.strips:
        polys.append(Polygon([(2 * s.c, 2 * s.lo), (2 * s.c + 1, 2 * s.lo - 1),
                              (2 * s.c + 1, 2 * s.hi + 1), (2 * s.c, 2 * s.hi + 2)]))
    for z in membership.zigzags:
        polys.append(Polygon([(2 * z.c + 1, 2 * z.lo - 1), (2 * z.c + 2, 2 * z.lo),
                              (2 * z.c + 2, 2 * z.hi + 2), (2 * z.c + 1, 2 * z.hi + 1)]))
    region = unary_union(polys)
    parts = list(getattr(region, "geoms", [region]))
    inner = [Polygon(r) for part in parts for r in part.interiors]
    scale = np.array([1.0 / frame.h, 2.0 / frame.link_length])
    owner: dict[int, list[int]] = {}
    for n in range(1, len(polygon.interiors) + 1):
        pt = Polygon(polygon.interiors[n - 1]).representative_point()
        x, y = frame.world_to_local(np.array([[pt.x, pt.y]]))[0] * scale
        hit = [k for k, q in enumerate(inner) if q.contains(Point(x, y))]
        if not hit:
            raise LatticeError(
                f"{hole_name(polygon, n)} is too close to the outer boundary for "
                f"l={frame.link_length:.4g}: the lattice does not close around it; "
                f"use a smaller link length"
            )
        owner.setdefault(hit[0], []).append(n)
    for ns in owner.values():
        if len(ns) > 1:
            raise LatticeError(
                f"{hole_name(polygon, ns[0])} and {hole_name(polygon, ns[1])} are too close to "
                f"each other for l={frame.link_length:.4g}: the lattice does not separate them; "
                f"use a smaller link length"
            )

"""The online walk's clockwise tail: climbing back the short way to neighbours left unsensed.

The offline walk stops after its last fold: it knows the number of components.  Online, the
walk must still sense every lattice neighbour of what it folded (docs/online.md, "Identical to
the offline plan?"), and some of them are out of the free link's reach from every vertex of the
chain so far: only the two ends of a component's short diagonal, ``A(j)`` and ``B(j)``, are
within ``l`` of all three of its feature points.  Most of them lie just *behind* the end of the
walk, so the counter-clockwise walk would reach them only after a lap round the structure.

This module climbs the other way.  A **clockwise hop** over the boundary edge ``t -> p`` (``p``
before ``t`` on the counter-clockwise boundary) is the counter-clockwise hop over ``p -> t``
laid backwards: ``t -> a -> p`` through the apex ``a`` just outside the edge, one new triangle
whose new vertex is fixed by the second link (at a reflex corner, where ``a`` also touches the
vertex before ``p``, straight on there; where ``a`` is already rigid and joined to ``p``, the
one link ``t -> a`` closes the notch).  Where the hop is not free (a pocket, an edge of the
unfolded sub-lattice) the tail ends and the counter-clockwise walk goes on from its tip.

Pure, like the walk: it reads the walk's structure (:class:`host_planner.fold.Walk`) and lays
links through ``Walk.step``.
"""
from __future__ import annotations

from collections import ChainMap
from collections.abc import Callable, Iterable

from .fold import Walk
from .lattice import DIRECTION_OF, DIRECTIONS, Vertex

__all__ = ["apex", "boundary_steps", "cw_hop", "longest_column_run", "reserved_known",
           "sensing_vertices"]


def apex(u: Vertex, v: Vertex) -> Vertex:
    """The lattice point just outside the counter-clockwise boundary edge ``u -> v`` (the apex
    of the counter-clockwise walk's climbing hop over it)."""
    dx, dy = DIRECTIONS[(DIRECTION_OF[(v[0] - u[0], v[1] - u[1])] + 1) % 6]
    return (u[0] + dx, u[1] + dy)


def sensing_vertices(components: Iterable[tuple[int, int]]) -> set[Vertex]:
    """The lattice vertices within ``l`` of all three feature points of a component: the ends
    of its short diagonal, ``A(j)`` and ``B(j)``."""
    out: set[Vertex] = set()
    for c, j in components:
        out.add((2 * c, 2 * j))
        out.add((2 * c + 1, 2 * j + 1))
    return out


def boundary_steps(w: Walk, tip: Vertex, prev: Vertex, targets: set[Vertex], clockwise: bool,
                   limit: int) -> int | None:
    """Boundary edges the walk climbs from ``tip`` (``prev`` before it, counter-clockwise)
    until it stands on a vertex of ``targets`` or lays an apex there; None beyond ``limit``."""
    if clockwise:
        a, s = tip, w.next_boundary(tip, prev)  # s follows a counter-clockwise
        for n in range(limit):
            b = w.prev_boundary(a, s)
            if b == a:
                return None
            if a in targets or apex(b, a) in targets or b in targets:
                return n
            a, s = b, a
        return None
    a, p = tip, prev
    for n in range(limit):
        b = w.next_boundary(a, p)
        if b == a:
            return None
        if a in targets or apex(a, b) in targets or b in targets:
            return n
        a, p = b, a
    return None


def _pocket_ahead_cw(w: Walk, t: Vertex, a: Vertex, p: Vertex) -> bool:
    """:func:`host_planner.fold._pocket_ahead` mirrored: would the clockwise hop ``t -> a -> p``
    (``a`` rigid, on the boundary) shut the tail in the part of the outside from ``p`` on,
    clockwise, to ``a``?  True when that part is the smaller one (both ways round are walked at
    once until one of them reaches ``a``)."""
    x, s = p, t      # ahead: clockwise from p (s follows x counter-clockwise)
    y, q = t, p      # behind: counter-clockwise from t (q comes before y)
    for n in range(1 << 20):
        x, s = w.prev_boundary(x, s), x
        if x == a:
            return n > 0
        if x == y or (x, s) == (q, y):
            return False
        y, q = w.next_boundary(y, q), y
        if y == a:
            return False
        if y == x or (q, y) == (x, s):
            return False
    return False


def longest_column_run(components: Iterable[tuple[int, int]]) -> int:
    """The most components of one column in consecutive rows (a run of unsensed neighbours
    along a column is as often the side of a strip not folded yet as leftovers)."""
    rows: dict[int, set[int]] = {}
    for c, j in components:
        rows.setdefault(c, set()).add(j)
    best = 0
    for js in rows.values():
        for j in js:
            if j - 1 not in js:
                n = 1
                while j + n in js:
                    n += 1
                best = max(best, n)
    return best


def _collinear(u: Vertex, v: Vertex, x: Vertex) -> bool:
    return (v[0] - u[0], v[1] - u[1]) == (x[0] - v[0], x[1] - v[1])


def reserved_known(w: Walk, known: dict, frontier: set, u: Vertex, v: Vertex) -> bool | None:
    """``Walk.reserved(u, v)`` from the sensed components ``known`` alone: True or False when
    every answer to the unsensed ``frontier`` components gives the same, else None (it would
    have to ask).  An unsensed component off the frontier counts as out: it can be in only
    beyond a frontier component that is in, and the tail ends as soon as one turns out in (if
    the tail had climbed over such a component, the walk would refuse to lay its edges twice:
    a clean halt, never a wrong fold).  Reads the walk only."""
    return _reserved_known(w, known, frontier, u, v)[0]


def _reserved_known(w, known, frontier, u, v) -> tuple[bool | None, set]:
    m, cache = w.m, w._cache
    got = set()
    asked: set = set()
    try:
        for default in (False, True):
            w.m = _Defaulted(known, frontier, default, asked)
            w._cache = ChainMap({}, cache)
            got.add(bool(w.reserved(u, v)))
    finally:
        w.m, w._cache = m, cache
    return (got.pop() if len(got) == 1 else None), asked


class _Defaulted:
    """Sensed answers, ``default`` for the frontier, out for the rest."""

    def __init__(self, known: dict, frontier: set, default: bool, asked: set):
        self.known, self.frontier, self.default, self.asked = known, frontier, default, asked

    def contains(self, c: int, j: int) -> bool:
        r = self.known.get((c, j))
        if r is None:
            if (c, j) in self.frontier:
                self.asked.add((c, j))
                return self.default
            return False
        return r


def cw_hop(w: Walk, tip: Vertex, succ: Vertex, known: dict, frontier: set,
           in_reach: Callable[[int, int], bool]) -> tuple[Vertex, Vertex] | None:
    """One clockwise climbing hop from ``tip`` (``succ`` after it on the counter-clockwise
    boundary); returns the new tip and the vertex after it counter-clockwise, or None (nothing
    laid) where the hop is not free, or where telling would need a component not sensed yet
    (``known``: the sensed ones, ``frontier``: the unsensed neighbours of those in); a
    question the hop needs is asked only when ``in_reach(c, j)`` (the free link senses the
    component from the tip), else the hop is not taken."""

    def blocked(u: Vertex, v: Vertex) -> bool:
        r, asked = _reserved_known(w, known, frontier, u, v)
        while r is None:
            near = sorted(cj for cj in asked if in_reach(*cj))
            if not near:
                return False  # out of reach: taken as out (sensed further on; see above)
            w.inside(*near[0])  # asked from the tip: the walk suspends until it is sensed
            r, asked = _reserved_known(w, known, frontier, u, v)
        return r

    p = w.prev_boundary(tip, succ)
    if p == tip or p == succ:
        return None
    a = apex(p, tip)
    if a in w.rigid and w.is_used(a, p) and not w.is_used(tip, a) and not w.reserved(tip, a):
        w.step(a, "climb")   # a notch (the triangle tip, p, a open on one side): close it
        return a, tip
    if a in w.rigid and not (w.is_used(tip, a) or w.is_used(a, p)) and w.pending is None:
        # the apex is on the structure already (a pocket on one side of the edge): the hop
        # links rigid vertices, unless it would shut the tail in a pocket ahead
        if blocked(tip, a) or blocked(a, p) or _pocket_ahead_cw(w, tip, a, p):
            return None
        w.step(a, "climb")
        w.step(p, "climb")
        return p, a
    if a in w.adj or w.is_used(tip, a) or w.is_used(a, p):
        return None
    if blocked(tip, a) or blocked(a, p):
        return None
    pp = w.prev_boundary(p, tip)
    if (pp not in (tip, a, p) and (pp[0] - a[0], pp[1] - a[1]) in DIRECTION_OF
            and not w.is_used(a, pp) and not _collinear(tip, a, pp)
            and not blocked(a, pp)):
        w.step(a, "climb")   # a reflex corner: the apex touches the vertex before p too
        w.step(pp, "climb")
        return pp, a
    w.step(a, "climb")
    w.step(p, "climb")
    return p, a

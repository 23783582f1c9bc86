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

from collections.abc import Iterable

from .fold import Walk
from .lattice import DIRECTION_OF, DIRECTIONS, Vertex

__all__ = ["apex", "boundary_steps", "cw_hop", "sensing_vertices"]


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


def _collinear(u: Vertex, v: Vertex, x: Vertex) -> bool:
    return (v[0] - u[0], v[1] - u[1]) == (x[0] - v[0], x[1] - v[1])


def cw_hop(w: Walk, tip: Vertex, succ: Vertex) -> tuple[Vertex, Vertex] | None:
    """One clockwise climbing hop from ``tip`` (``succ`` after it on the counter-clockwise
    boundary); returns the new tip and the vertex after it counter-clockwise, or None (nothing
    laid) where the hop is not free."""
    p = w.prev_boundary(tip, succ)
    if p == tip or p == succ:
        return None
    a = apex(p, tip)
    if a in w.rigid and w.is_used(a, p) and not w.is_used(tip, a) and not w.reserved(tip, a):
        w.step(a, "climb")   # a notch (the triangle tip, p, a open on one side): close it
        return a, tip
    if a in w.adj or w.is_used(tip, a) or w.is_used(a, p):
        return None
    if w.reserved(tip, a) or w.reserved(a, p):
        return None
    pp = w.prev_boundary(p, tip)
    if (pp not in (tip, a, p) and (pp[0] - a[0], pp[1] - a[1]) in DIRECTION_OF
            and not w.is_used(a, pp) and not _collinear(tip, a, pp)
            and not w.reserved(a, pp)):
        w.step(a, "climb")   # a reflex corner: the apex touches the vertex before p too
        w.step(pp, "climb")
        return pp, a
    w.step(a, "climb")
    w.step(p, "climb")
    return p, a

"""Faces of what lies outside the folded structure, as the fold walk sees them (pure, no I/O).

The walk goes counter-clockwise round the folded structure, the structure on its left: from a
link ``p -> u`` it follows the face on the link's right (:meth:`host_planner.fold.Walk.
next_boundary`).  A pattern whose links close a ring round a small piece of the outside (a gap
of the sub-lattice beside a climbing layer) leaves that piece as a *pocket*: a face of a few
triangles walled in on every side.  A walk that goes on from inside a pocket goes round and
round it and stands, at the end, with every edge round it laid: 'climbing stuck'.  These
helpers tell a pocket from the outside and find the way out of a vertex where both meet.
"""
from __future__ import annotations

from .lattice import DIRECTIONS, Vertex

__all__ = ["POCKET_EDGES", "in_pocket", "outer_side", "wedge_link"]

#: A face closed within this many boundary edges, walked clockwise, is a pocket (the outside,
#: and a hole of the shape that the walk goes round, are far longer or walked the other way).
POCKET_EDGES = 32


def in_pocket(w, p: Vertex, u: Vertex, steps: int = POCKET_EDGES) -> bool:
    """Is the face on the right of the laid link ``p -> u`` a pocket: closed within ``steps``
    boundary edges and walked clockwise (so it lies inside the structure)?  Its signed area is
    summed as the face is walked (the lattice coordinates are a linear image of the plane with a
    positive determinant, so the sign is the plane's)."""
    area2 = p[0] * u[1] - u[0] * p[1]
    prev, cur = p, u
    for _ in range(steps):
        nxt = w.next_boundary(cur, prev)
        if (cur, nxt) == (p, u):
            return area2 < 0
        area2 += cur[0] * nxt[1] - nxt[0] * cur[1]
        prev, cur = cur, nxt
    return False


def wedge_link(w, u: Vertex, toward: Vertex) -> Vertex:
    """The laid link ``p -> u`` whose right-hand face holds the (unlaid) direction from u to
    ``toward``: p is the first laid neighbour of u clockwise from that direction (the walk,
    arriving from p, sweeps counter-clockwise from p and meets the direction before any link):
    the walk's ``prev_boundary`` sweep, which gives ``toward`` back when u has no other link."""
    p = w.prev_boundary(u, toward)
    if p == toward:
        raise ValueError(f"internal: {u} has no laid link")
    return p


def outer_side(w, u: Vertex) -> Vertex | None:
    """A laid neighbour p of u whose link ``p -> u`` has the outside (not a pocket) on its
    right: where the walk standing at u goes on.  None when every face round u is a pocket."""
    mask = w.adj.get(u, 0)
    for d, (dx, dy) in enumerate(DIRECTIONS):
        if mask >> d & 1:
            p = (u[0] + dx, u[1] + dy)
            if not in_pocket(w, p, u):
                return p
    return None

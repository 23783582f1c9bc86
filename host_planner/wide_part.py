"""The part of a shape at least ``w`` wide: the points that lie in a disc of diameter ``w``
inside the shape (its morphological opening by that disc).  Pure numpy and shapely.

This is what a fold is guaranteed to cover (docs/verifier.md, "What a fold covers"): every disc
of radius more than 0.81 l holds a feature point of some parallelogram component, so the
sub-lattice has a component in every disc of diameter 2 l inside the shape, and every point of
such a disc is within 2 l + 0.29 l of that component's links.  Where the shape is narrower (a
sharp corner, the tip of a sliver) the sub-lattice may have nothing, at any link length: a
wedge's part narrower than w is w / (2 tan(a/2)) long.

A point p of the shape is in the part ``w`` wide iff it is within w/2 of the shape eroded by
w/2 (the centres of those discs).  The erosion is shapely's negative buffer; its arcs (round
the shape's reflex corners) are polygons inscribed in the true arcs, so the erosion computed
holds the true one and no point of the wide part is missed.

Only the shape's own methods are called here (no shapely import: the online walk's modules
import the sub-lattice, and never shapely); the verifier's mask of the samples in the wide part
is :func:`host_planner.verify.wide.wide_mask`.
"""
from __future__ import annotations

import functools

__all__ = ["TIP_REACH", "WIDE", "eroded", "without_tips"]

#: The width (in l) of the part of the shape a fold must cover within the bound.
WIDE = 2.0
#: How far (in l) beyond the wide part the sub-lattice goes into narrower parts.
TIP_REACH = 1.5

def eroded(shape, w: float):
    """The centres of the discs of diameter ``w`` inside ``shape`` (may be empty)."""
    return shape.buffer(-w / 2.0, quad_segs=16)


@functools.lru_cache(maxsize=16)
def without_tips(shape, l: float):
    """``shape`` without its parts farther than :data:`TIP_REACH` l from its part
    :data:`WIDE` l wide (the far end of a tip sharper than 47 degrees, a neck narrower than
    2 l and longer than 3 l), or None when there are none, or cutting them off would leave
    other than one polygon with the shape's holes.  The sub-lattice of what is left still has a
    component in every disc of diameter 2 l inside the shape (its feature point is in the disc,
    so in the wide part); the tip's thin runs of components, which the walk could not fold or
    climbed round lap after lap, are gone."""
    E = eroded(shape, WIDE * l)
    if E.is_empty:
        return None
    near = E.buffer((WIDE / 2.0 + TIP_REACH) * l, quad_segs=16)
    if shape.difference(near).area <= 1e-9 * shape.area:
        return None
    out = shape.intersection(near)
    if out.geom_type != "Polygon" or len(out.interiors) != len(shape.interiors):
        return None
    return out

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
"""
from __future__ import annotations

import functools

import numpy as np
import shapely

__all__ = ["TIP_REACH", "WIDE", "wide_mask", "without_tips"]

#: The width (in l) of the part of the shape a fold must cover within the bound.
WIDE = 2.0
#: How far (in l) beyond the wide part the sub-lattice goes into narrower parts.
TIP_REACH = 1.5

#: Cells a dense grid may have beyond the samples (else the cells are looked up sorted).
_DENSE_EXTRA = 1 << 22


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


def wide_mask(shape, w: float, pts: np.ndarray, boundary: np.ndarray | None = None,
              spacing: float | None = None) -> np.ndarray | None:
    """Per point of ``pts`` (points of ``shape``), whether it lies in the part of the shape at
    least ``w`` wide; None when no part is (the erosion is empty).

    ``boundary``: samples of the shape's boundary at most ``spacing`` apart (every boundary
    point within spacing/2 of one).  With them, only the points near the boundary are measured:
    a point with no boundary sample within w/2 + spacing/2 is the centre of a disc of
    diameter w inside the shape (one grid lookup per point)."""
    E = eroded(shape, w)
    if E.is_empty:
        return None
    pts = np.asarray(pts, dtype=float)
    out = np.ones(len(pts), bool)
    near = (np.arange(len(pts)) if boundary is None or spacing is None or not len(boundary)
            else _near(pts, np.asarray(boundary, dtype=float), w / 2.0 + spacing / 2.0))
    if len(near):
        shapely.prepare(E)
        out[near] = shapely.dwithin(E, shapely.points(pts[near]), w / 2.0 * (1.0 + 1e-9))
    return out


def _near(pts: np.ndarray, boundary: np.ndarray, reach: float) -> np.ndarray:
    """Indices of the points that may have a boundary sample within ``reach``: cells of side
    ``reach``, a point is near when a cell within one of its own holds a sample."""
    c = reach
    x0 = min(float(pts[:, 0].min()), float(boundary[:, 0].min())) - 2 * c
    y0 = min(float(pts[:, 1].min()), float(boundary[:, 1].min())) - 2 * c
    ny = int((max(float(pts[:, 1].max()), float(boundary[:, 1].max())) - y0) // c) + 3
    nx = int((max(float(pts[:, 0].max()), float(boundary[:, 0].max())) - x0) // c) + 3

    def key(P: np.ndarray) -> np.ndarray:
        return (np.floor((P[:, 0] - x0) / c).astype(np.int64) * ny
                + np.floor((P[:, 1] - y0) / c).astype(np.int64))

    b = np.unique(key(boundary))
    off = np.array([dx * ny + dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)], np.int64)
    marked = np.unique((b[:, None] + off[None, :]).ravel())
    k = key(pts)
    if nx * ny <= len(pts) + _DENSE_EXTRA:
        grid = np.zeros(nx * ny, bool)
        grid[marked] = True
        return np.flatnonzero(grid[k])
    return np.flatnonzero(np.isin(k, marked))


"""Which shape points ``coverage_in`` checks: those in the part of the shape at least ``w``
wide (:mod:`host_planner.wide_part`), measured only near the boundary."""
from __future__ import annotations

import numpy as np
import shapely

from ..wide_part import eroded

__all__ = ["wide_mask"]

#: A point within (1 + SLACK) w/2 of the erosion counts (a polygon's vertex that turns by less
#: than 16 degrees, a polygonised circle's, is not a corner of a narrow part).
SLACK = 0.01
#: Cells a dense grid may have beyond the samples (else the cells are looked up sorted).
_DENSE_EXTRA = 1 << 22


def wide_mask(shape, w: float, pts: np.ndarray, boundary: np.ndarray | None = None,
              spacing: float | None = None) -> np.ndarray | None:
    """Per point of ``pts`` (points of ``shape``), whether it lies in the part of the shape at
    least ``w`` wide (within (1 + :data:`SLACK`) w/2 of the erosion); None when no part is (the
    erosion is empty).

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
        out[near] = shapely.dwithin(E, shapely.points(pts[near]), w / 2.0 * (1.0 + SLACK))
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


"""The planner's coverage check: is every shape point that ``coverage_in`` measures within the
bound of a link?  Decided without measuring most of them (docs/verifier.md, "The planner's
coverage check").

The verifier finds the largest distance exactly (:mod:`.farthest`: a k-d tree of every link end,
a query per sample).  The planner only needs to know whether some sample is beyond the bound,
and which is farthest when one is.  On a grid of cells of side l over the chain's joints, with
one joint kept per cell:

1. a sample in a cell that holds a joint is within sqrt(2) l of it, so within the bound (3 l) of
   a link: nearly every sample, one array lookup each;
2. for the others (near the boundary, in corners), the distance to the joint kept in each cell
   within the bound's reach is an upper bound of the distance to the links;
3. the few left get their exact distance over the links with an end within the bound + l/2 of
   them (any link nearer than the bound has one), by the verifier's own
   :class:`.farthest.FarthestSearch` on those samples and links.  When one of them is beyond
   the bound, the farthest is measured again over every link, so that the point and distance
   named are the verifier's exact ones (the plan is then dropped: rare, and cheap beside a walk).

A sample is counted as covered only within (1 - 1e-9) of the bound, so that the verifier, which
snaps the joints to the lattice it infers, cannot find it a rounding error beyond.
"""
from __future__ import annotations

import math

import numpy as np

from .coverage import coverage_samples
from .farthest import FarthestSearch

__all__ = ["farthest_uncovered"]

#: Cells a dense grid may have beyond twice the samples and joints (else sorted cell keys).
DENSE_EXTRA = 1 << 20


def farthest_uncovered(shape, l: float, V, bound: float = 3.0) -> tuple[float, list[float]] | None:
    """None when every sample of ``coverage_in`` is within ``bound`` l of the links p[k-1]-p[k]
    of the joints ``V`` (p0..pN, links of length l); else (d, point): the farthest sample and its
    distance from the links, in l."""
    V = np.asarray(V, dtype=float)
    pts, _g = coverage_samples(shape, l, len(V) - 1)
    if not len(pts) or len(V) < 2:
        return None
    bw = bound * l * (1.0 - 1e-9)
    cells = _Cells(V, pts, l, reach=bw + l)
    left = cells.unresolved(bw)
    if not len(left):
        return None
    P = pts[left]
    k = cells.links_near(V, left, bw + 0.5 * l)
    if len(k):
        far = FarthestSearch(P, k - 1, k, V, V[k - 1], V[k], l, math.inf).run()
        if far is not None and far[0] <= bw:
            return None
    k = np.arange(1, len(V))
    far = FarthestSearch(P, k - 1, k, V, V[:-1], V[1:], l, math.inf).run()
    assert far is not None
    return far[0] / l, P[far[1]].tolist()


class _Cells:
    """A grid of square cells of side l over the samples ``pts`` (with a margin of ``reach``),
    one joint of ``V`` kept per cell (-1: none): a dense array, or sorted cell keys when the
    shape's bounding box is much larger than the shape (a long thin diagonal bar)."""

    def __init__(self, V: np.ndarray, pts: np.ndarray, l: float, reach: float):
        self.c = c = float(l)
        self.m = m = math.ceil(reach / c) + 1  # cells of margin
        self.x0 = float(pts[:, 0].min()) - m * c
        self.y0 = float(pts[:, 1].min()) - m * c
        self.nx = int((float(pts[:, 0].max()) - self.x0) // c) + m + 1
        self.ny = int((float(pts[:, 1].max()) - self.y0) // c) + m + 1
        self.pcx, self.pcy = self.cell(pts)
        vcx, vcy = self.cell(V)
        inside = (vcx >= 0) & (vcx < self.nx) & (vcy >= 0) & (vcy < self.ny)
        self.vid = np.flatnonzero(inside)
        self.vkey = vcx[inside] * self.ny + vcy[inside]
        del vcx, vcy, inside
        self.pts, self.V = pts, V
        n_cells = self.nx * self.ny
        if n_cells <= 2 * (len(pts) + len(V)) + DENSE_EXTRA:
            self.dense: np.ndarray | None = np.full(n_cells, -1, np.int64)
            self.dense[self.vkey] = self.vid
            self.keys = self.reps = None
        else:
            self.dense = None
            self.keys, first = np.unique(self.vkey, return_index=True)
            self.reps = self.vid[first]

    def cell(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (np.floor((P[:, 0] - self.x0) / self.c).astype(np.int64),
                np.floor((P[:, 1] - self.y0) / self.c).astype(np.int64))

    def rep(self, cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
        """The joint kept in each cell (cx, cy) (inside the grid), -1 for none."""
        key = cx * self.ny + cy
        if self.dense is not None:
            return self.dense[key]
        assert self.keys is not None and self.reps is not None
        if not len(self.keys):
            return np.full(len(key), -1, np.int64)
        i = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        return np.where(self.keys[i] == key, self.reps[i], -1)

    def unresolved(self, bw: float) -> np.ndarray:
        """Steps 1 and 2: the samples not shown to be within ``bw`` of a joint (so of a link)."""
        pts, V, c = self.pts, self.V, self.c
        r = self.rep(self.pcx, self.pcy)
        if math.sqrt(2.0) * c <= bw:
            left = np.flatnonzero(r < 0)
        else:
            d = np.where(r >= 0, np.hypot(*(pts - V[np.maximum(r, 0)]).T), np.inf)
            left = np.flatnonzero(d > bw)
        del r
        if not len(left):
            return left
        P, cx, cy = pts[left], self.pcx[left], self.pcy[left]
        ub = np.full(len(left), np.inf)
        R = self.m - 1
        for dx in range(-R, R + 1):
            for dy in range(-R, R + 1):
                gap = (max(abs(dx) - 1, 0) ** 2 + max(abs(dy) - 1, 0) ** 2) * c * c
                if gap > bw * bw or (dx == 0 and dy == 0):
                    continue  # (no point of that cell is within bw; the own cell: step 1)
                r = self.rep(cx + dx, cy + dy)
                has = np.flatnonzero(r >= 0)
                if len(has):
                    q = V[r[has]]
                    ub[has] = np.minimum(ub[has], np.hypot(P[has, 0] - q[:, 0],
                                                           P[has, 1] - q[:, 1]))
        return left[ub > bw]

    def links_near(self, V: np.ndarray, left: np.ndarray, radius: float) -> np.ndarray:
        """Links k (p[k-1]-p[k]) with an end in a cell within ``radius`` of a sample of
        ``left``'s cells (so every link end within ``radius`` of those samples)."""
        R = min(math.ceil(radius / self.c), self.m)
        own = np.unique(self.pcx[left] * self.ny + self.pcy[left])
        cx, cy = own // self.ny, own % self.ny
        d = np.arange(-R, R + 1)
        near = np.unique(((cx[:, None] + d[None, :]) * self.ny)[:, :, None]
                         + (cy[:, None] + d[None, :])[:, None, :])
        end = np.zeros(len(V), bool)
        end[self.vid[np.isin(self.vkey, near)]] = True
        return np.flatnonzero(end[:-1] | end[1:]) + 1

"""The planner's coverage check: is every shape point that ``coverage_in`` checks (its samples
in the part of the shape at least 2 l wide) within the bound of a link?  Decided without
measuring most of them (docs/verifier.md, "For the planner: farthest_uncovered").

The verifier finds the largest distance exactly (:mod:`.farthest`: a k-d tree of every link end,
a query per sample).  The planner only needs to know whether some sample is beyond the bound,
and which is farthest when one is.  On a grid of cells of side l over the chain's joints, with
one joint kept per cell:

1. a sample in a cell that holds a joint is within sqrt(2) l of it, so within the bound (3 l) of
   a link: nearly every sample, one array lookup each;
2. for the others (near the boundary, in corners), the distance to the joint kept in each cell
   within the bound's reach is an upper bound of the distance to the links;
3. of the samples left, those of the narrower parts are not checked (the erosion's distance,
   :mod:`host_planner.wide_part`, for these few only);
4. the few left get their distance over the links with an end in the cells within the bound
   + l/2 (any link nearer than the bound has one): exact up to the bound.  When one is beyond
   it, the farthest is measured exactly, over cells within its distance + l/2 (no scipy: the
   planning process imports none, see chainfold/background.py).

A sample is counted as covered only within (1 - 1e-9) of the bound, so that the verifier, which
snaps the joints to the lattice it infers, cannot find it a rounding error beyond.
"""
from __future__ import annotations

import math

import numpy as np

from ..wide_part import WIDE
from .coverage import coverage_samples, wide_samples
from .distance import _point_segment_dist
from .wide import wide_mask

__all__ = ["farthest_uncovered"]

#: Cells a dense grid may have beyond twice the samples and joints (else sorted cell keys).
DENSE_EXTRA = 1 << 20
#: Beyond this distance (in l) the farthest sample is measured by the verifier's k-d tree search.
_FAR = 64.0


def farthest_uncovered(shape, l: float, V, bound: float = 3.0) -> tuple[float, list[float]] | None:
    """None when every sample ``coverage_in`` checks is within ``bound`` l of the links
    p[k-1]-p[k] of the joints ``V`` (p0..pN, links of length l); else (d, point): the farthest
    such sample and its distance from the links, in l."""
    V = np.asarray(V, dtype=float)
    pts, _g, nb = coverage_samples(shape, l, len(V) - 1)
    if not len(pts) or len(V) < 2:
        return None
    bw = bound * l * (1.0 - 1e-9)
    h = 0.5 * l * (1.0 + 1e-6)  # half a link (within the verifier's length tolerance)
    cells = _Cells(V, pts, l, reach=bw + l)
    left = cells.unresolved(bw)
    if len(left):
        left = _checked(shape, l, pts, nb, left)
    rho = bw + h
    first = True
    while len(left):
        if rho > _FAR * l:  # a structure far from the shape (never the planner's): k-d tree
            return _farthest_by_tree(pts[left], V, l)
        if math.ceil(rho / l) > cells.m - 1:  # beyond the grid's margin: a grid with more
            cells = _Cells(V, pts, l, reach=rho)
        d = cells.near_distance(left, rho)
        if first and float(d.max()) <= bw:
            return None
        first = False
        i = int(np.argmax(d))
        if d[i] + h <= rho:  # exact (its nearest link has an end within rho), and the largest
            return float(d[i]) / l, pts[left[i]].tolist()
        left = left[d > rho - h]  # (the others' distances are exact and at most rho - h)
        rho = max(2.0 * rho, float(d[i]) + h) if np.isfinite(d[i]) else 2.0 * rho
    return None


def _checked(shape, l: float, pts: np.ndarray, nb: int, left: np.ndarray) -> np.ndarray:
    """The samples of ``left`` that coverage_in checks (:func:`.coverage.wide_samples`): those
    in the part of the shape 2 l wide, measured for these few only; all of them when no
    part of the shape is that wide, or no sample is in it."""
    wide = wide_mask(shape, WIDE * l, pts[left])
    if wide is None or wide.any():
        return left if wide is None else left[wide]
    if wide_samples(shape, l, pts, nb).all():  # (no sample in the wide part: every one)
        return left
    return left[wide]


def _farthest_by_tree(P: np.ndarray, V: np.ndarray, l: float) -> tuple[float, list[float]]:
    """The farthest of the samples P from every link, by the verifier's FarthestSearch."""
    from .farthest import FarthestSearch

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
        """Steps 1 and 2: the samples not shown to be within ``bw`` of a joint (so of a link).
        The cells around are asked nearest first, each of the samples still open only: a joint
        in a cell whose every point is within ``bw`` of every point of the sample's own covers
        it without a distance (the 8 neighbours, when 2 sqrt(2) l <= bw)."""
        pts, V, c = self.pts, self.V, self.c
        r = self.rep(self.pcx, self.pcy)
        if math.sqrt(2.0) * c <= bw:
            left = np.flatnonzero(r < 0)
        else:
            d = np.where(r >= 0, np.hypot(*(pts - V[np.maximum(r, 0)]).T), np.inf)
            left = np.flatnonzero(d > bw)
        del r
        P, cx, cy = pts[left], self.pcx[left], self.pcy[left]
        R = self.m - 1
        near = []  # (gap^2, farthest, dx, dy): how near and how far two points can be
        for dx in range(-R, R + 1):
            for dy in range(-R, R + 1):
                ax, ay = abs(dx), abs(dy)
                gap = (max(ax - 1, 0) ** 2 + max(ay - 1, 0) ** 2) * c * c
                if gap > bw * bw or (dx == 0 and dy == 0):
                    continue  # (no point of that cell is within bw; the own cell: step 1)
                near.append((gap, math.hypot(ax + 1, ay + 1) * c, dx, dy))
        near.sort()
        for _gap, farthest, dx, dy in near:
            if not len(left):
                break
            r = self.rep(cx + dx, cy + dy)
            covered = r >= 0
            if farthest > bw:
                has = np.flatnonzero(covered)
                q = V[r[has]]
                covered[has] = np.hypot(P[has, 0] - q[:, 0], P[has, 1] - q[:, 1]) <= bw
            if covered.any():
                open_ = ~covered
                left, P, cx, cy = left[open_], P[open_], cx[open_], cy[open_]
        return left

    def near_distance(self, left: np.ndarray, rho: float) -> np.ndarray:
        """Per sample of ``left``, its distance to the links with an end in a cell within ``rho``
        of its own (inf: none): never below its distance to the links, and equal to it when that
        is at most rho - l/2 (the nearest link's closest point is within l/2 of one of its
        ends).  Step 3, on the few samples steps 1 and 2 leave."""
        V, ny, c = self.V, self.ny, self.c
        R = math.ceil(rho / c)
        dx, dy = np.meshgrid(np.arange(-R, R + 1), np.arange(-R, R + 1), indexing="ij")
        gap = (np.maximum(np.abs(dx) - 1, 0) ** 2 + np.maximum(np.abs(dy) - 1, 0) ** 2) * c * c
        far = gap.ravel() <= rho * rho
        off = (dx.ravel() * ny + dy.ravel())[far]
        own = self.pcx[left] * ny + self.pcy[left]
        # the links at the joints in those cells, by cell: (cell key, link k: p[k-1]-p[k])
        sel = np.isin(self.vkey, np.unique(own[:, None] + off[None, :]))
        v, key = self.vid[sel], self.vkey[sel]
        n = len(V) - 1
        ek = np.concatenate([key[v >= 1], key[v < n]])
        el = np.concatenate([v[v >= 1], v[v < n] + 1])
        o = np.argsort(ek, kind="stable")
        ek, el = ek[o], el[o]
        out = np.full(len(left), np.inf)
        P = self.pts[left]
        step = max(1, (1 << 18) // len(off))
        for s0 in range(0, len(left), step):
            keys = (own[s0 : s0 + step, None] + off[None, :]).ravel()
            a = np.searchsorted(ek, keys)
            cnt = np.searchsorted(ek, keys, side="right") - a
            tot = int(cnt.sum())
            if not tot:
                continue
            owner = np.repeat(np.arange(len(keys)) // len(off), cnt)
            k = el[np.repeat(a - (np.cumsum(cnt) - cnt), cnt) + np.arange(tot)]
            d = _point_segment_dist(P[s0 + owner], V[k - 1], V[k])
            starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
            out[s0 + owner[starts]] = np.minimum.reduceat(d, starts)
        return out

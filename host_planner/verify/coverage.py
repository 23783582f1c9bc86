"""Section 5 of the verifier: coverage of the shape by the structure, both ways.

``coverage_in``: no point of the part of the shape at least 2 l wide (the boundary every l/4
and an interior grid; :mod:`host_planner.wide_part`) farther than the bound from a link
(:mod:`.farthest`); the farthest sample of the narrower parts is reported beside it, not
checked.  ``coverage_out``: no link point farther than the bound outside the shape.
"""
from __future__ import annotations

import math

import numpy as np

from ..wide_part import WIDE
from .distance import _dist_to_segments
from .farthest import _farthest_from_links
from .wide import wide_mask


def _interior_grid(shape, g: float) -> np.ndarray:
    """Points of the grid (x0 + g/2 + m g, y0 + g/2 + n g) strictly inside the shape (scanlines)."""
    minx, miny, _, _ = shape.bounds
    rings = [np.asarray(shape.exterior.coords)] + [np.asarray(r.coords) for r in shape.interiors]
    E0 = np.concatenate([r[:-1] for r in rings])
    E1 = np.concatenate([r[1:] for r in rings])
    y0, y1 = E0[:, 1], E1[:, 1]
    ylo, yhi = np.minimum(y0, y1), np.maximum(y0, y1)
    # rows Y_n = miny + g/2 + n g with ylo <= Y_n < yhi
    n_lo = np.ceil((ylo - miny - g / 2) / g).astype(np.int64)
    n_hi = np.ceil((yhi - miny - g / 2) / g).astype(np.int64) - 1
    cnt = np.maximum(n_hi - n_lo + 1, 0)
    if cnt.sum() == 0:
        return np.zeros((0, 2))
    e = np.repeat(np.arange(len(E0)), cnt)
    first = np.repeat(np.cumsum(cnt) - cnt, cnt)
    n = n_lo[e] + (np.arange(len(e)) - first)
    Y = miny + g / 2 + n * g
    t = (Y - y0[e]) / (y1[e] - y0[e])
    X = E0[e, 0] + t * (E1[e, 0] - E0[e, 0])
    order = np.lexsort((X, n))
    n, X = n[order], X[order]
    xa, xb, rows = X[0::2], X[1::2], n[0::2]
    m_lo = np.floor((xa - minx - g / 2) / g).astype(np.int64) + 1
    m_hi = np.ceil((xb - minx - g / 2) / g).astype(np.int64) - 1
    c = np.maximum(m_hi - m_lo + 1, 0)
    k = np.repeat(np.arange(len(c)), c)
    f = np.repeat(np.cumsum(c) - c, c)
    m = m_lo[k] + (np.arange(len(k)) - f)
    return np.stack([minx + g / 2 + m * g, miny + g / 2 + rows[k] * g], axis=1)


def coverage_samples(shape, l: float, n_links: int) -> tuple[np.ndarray, float, int]:
    """The shape points ``coverage_in`` measures, the interior grid's spacing, and how many of
    the points (the first) are on the boundary: the boundary every l/4 and an interior grid at
    l/2, coarser for huge plans (at most about 2 points per link).  The planner's check
    (:mod:`.covered`) measures the same points."""
    from ..boundary_samples import sample_boundary

    bs = sample_boundary(shape, l / 4)
    g = max(l / 2, math.sqrt(shape.area / max(1.0, 2.0 * n_links)))
    return np.concatenate([bs.points, _interior_grid(shape, g)]), g, len(bs.points)


def wide_samples(shape, l: float, pts: np.ndarray, n_boundary: int) -> np.ndarray:
    """Which of :func:`coverage_samples`' points ``coverage_in`` checks: those in the part of
    the shape at least :data:`~host_planner.wide_part.WIDE` l wide; every point when no part
    of the shape is that wide."""
    wide = wide_mask(shape, WIDE * l, pts, boundary=pts[:n_boundary], spacing=l / 4)
    return np.ones(len(pts), bool) if wide is None or not wide.any() else wide


def _coverage(shape, eu, ev, pos, l: float, bound: float):
    """(coverage_in, its shape point, the narrow parts' farthest and its point, coverage_out,
    its link point, interior grid spacing), in world units."""
    cin, cin_at, g, narrow, narrow_at = _coverage_in(shape, eu, ev, pos, l, bound)
    cout, cout_at = _coverage_out(shape, eu, ev, pos, l, bound)
    return cin, cin_at, narrow, narrow_at, cout, cout_at, g


def _coverage_in(shape, eu, ev, pos, l: float, bound: float):
    """Shape -> structure: the boundary sampled every l/4 and an interior grid at l/2 (coarser
    for huge plans, so that the grid has at most about 2 points per link); the farthest sample
    of the part 2 l wide from the links, its point, the grid spacing, and the farthest sample
    of the narrower parts and its point (None, None when every sample is in the wide part)."""
    A, B = pos[eu], pos[ev]
    pts, g, nb = coverage_samples(shape, l, len(eu))
    wide = wide_samples(shape, l, pts, nb)
    P = pts[wide]
    shared: list = []  # (the narrow parts' search reuses the k-d tree of the link ends)
    far = _farthest_from_links(P, eu, ev, pos, A, B, l, bound, shared)
    if far is None:  # beyond the bound (the check fails): every point's distance, as before
        din = _dist_to_segments(P, A, B, l, bound)
        i = int(np.argmax(din))
        far = float(din[i]), i
    narrow, narrow_at = None, None
    Q = pts[~wide]
    if len(Q):
        nf = _farthest_from_links(Q, eu, ev, pos, A, B, l, math.inf, shared)
        if nf is not None:
            narrow, narrow_at = nf[0], Q[nf[1]].tolist()
    return far[0], P[far[1]].tolist(), g, narrow, narrow_at


def _coverage_out(shape, eu, ev, pos, l: float, bound: float):
    """Structure -> shape: links within l of the boundary (or outside) sampled every l/4, the
    distance of the points outside to the boundary (sampled at l/8, the worst 64 refined
    exactly); the largest and its point (0 and None when every sample is inside)."""
    import shapely
    from scipy.spatial import cKDTree

    from ..boundary_samples import sample_boundary

    A, B = pos[eu], pos[ev]
    fine = sample_boundary(shape, l / 8)
    btree = cKDTree(fine.points)
    dv, _ = btree.query(pos, distance_upper_bound=1.5 * l)
    inside_v = shapely.contains_xy(shape, pos[:, 0], pos[:, 1])
    deep = inside_v & (dv > 1.01 * l)  # the whole of any link from a deep vertex is inside
    near = ~(deep[eu] | deep[ev])
    An, Bn = A[near], B[near]
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    S = (An[:, None, :] + t[None, :, None] * (Bn - An)[:, None, :]).reshape(-1, 2)
    outside = ~shapely.intersects_xy(shape, S[:, 0], S[:, 1]) if len(S) else np.zeros(0, bool)
    if not outside.any():
        return 0.0, None
    So = S[outside]
    dd, _ = btree.query(So, distance_upper_bound=bound + l)
    far = ~np.isfinite(dd)
    if far.any():
        fi = np.flatnonzero(far)
        sub = fi[:: max(1, len(fi) // 256)]
        dd[fi] = bound + l
        dd[sub] = np.maximum(btree.query(So[sub])[0], bound + l)
    # refine the worst few exactly
    worst = np.argsort(dd)[-64:]
    dd[worst] = shapely.distance(shapely.points(So[worst]), shape.boundary)
    j = int(np.argmax(dd))
    return float(dd[j]), So[j].tolist()

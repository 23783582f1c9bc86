"""Section 5 of the verifier: coverage of the shape by the structure, both ways.

``coverage_in``: no shape point (the boundary every l/4 and an interior grid) farther than the
bound from a link (:mod:`.farthest`); ``coverage_out``: no link point farther than the bound
outside the shape.
"""
from __future__ import annotations

import math

import numpy as np

from .distance import _dist_to_segments
from .farthest import _farthest_from_links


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


def coverage_samples(shape, l: float, n_links: int) -> tuple[np.ndarray, float]:
    """The shape points ``coverage_in`` measures, and the interior grid's spacing: the boundary
    every l/4 and an interior grid at l/2, coarser for huge plans (at most about 2 points per
    link).  The planner's check (:mod:`.covered`) measures the same points."""
    from ..boundary_samples import sample_boundary

    bs = sample_boundary(shape, l / 4)
    g = max(l / 2, math.sqrt(shape.area / max(1.0, 2.0 * n_links)))
    return np.concatenate([bs.points, _interior_grid(shape, g)]), g


def _coverage(shape, eu, ev, pos, l: float, bound: float):
    """(coverage_in, its shape point, coverage_out, its link point, interior grid spacing), in
    world units."""
    cin, cin_at, g = _coverage_in(shape, eu, ev, pos, l, bound)
    cout, cout_at = _coverage_out(shape, eu, ev, pos, l, bound)
    return cin, cin_at, cout, cout_at, g


def _coverage_in(shape, eu, ev, pos, l: float, bound: float):
    """Shape -> structure: the boundary sampled every l/4 and an interior grid at l/2 (coarser
    for huge plans, so that the grid has at most about 2 points per link); the farthest sample
    from the links, its point, and the grid spacing."""
    A, B = pos[eu], pos[ev]
    pts, g = coverage_samples(shape, l, len(eu))
    far = _farthest_from_links(pts, eu, ev, pos, A, B, l, bound)
    if far is None:  # beyond the bound (the check fails): every point's distance, as before
        din = _dist_to_segments(pts, A, B, l, bound)
        i = int(np.argmax(din))
        far = float(din[i]), i
    return far[0], pts[far[1]].tolist(), g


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

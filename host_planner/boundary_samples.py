"""Samples of a shape's boundary rings at a given spacing (pure numpy, no scipy): the feature
size estimate's samples (:mod:`.feature_size`) and the verifier's and planner's coverage samples
(:mod:`.verify.coverage`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BoundarySamples", "sample_boundary"]


@dataclass
class BoundarySamples:
    points: np.ndarray  # (n, 2)
    ring: np.ndarray  # (n,) ring id (0 = exterior, 1.. holes)
    edge: np.ndarray  # (n,) global edge index (ring-local edge + ring_offset)
    arc: np.ndarray  # (n,) arc length from the ring's first vertex
    ring_offset: np.ndarray  # (n_rings + 1,) edge index offsets
    ring_length: np.ndarray  # (n_rings,)
    turning: np.ndarray  # (n_edges,) signed turning at the start vertex of each edge (CCW +)
    spacing: float


def _rings(polygon) -> list[np.ndarray]:
    rings = [np.asarray(polygon.exterior.coords)[:-1]]
    rings += [np.asarray(h.coords)[:-1] for h in polygon.interiors]
    return rings


def sample_boundary(polygon, spacing: float) -> BoundarySamples:
    """Sample every ring at (at most) ``spacing``, including all vertices."""
    pts, ring_id, edge_id, arcs, turning = [], [], [], [], []
    offsets = [0]
    lengths = []
    for k, ring in enumerate(_rings(polygon)):
        nxt = np.roll(ring, -1, axis=0)
        d = nxt - ring
        seg = np.hypot(d[:, 0], d[:, 1])
        n = np.maximum(1, np.ceil(seg / spacing).astype(np.int64))
        e = np.repeat(np.arange(len(ring)), n)
        first = np.repeat(np.cumsum(n) - n, n)
        t = (np.arange(n.sum()) - first) / n[e]
        pts.append(ring[e] + t[:, None] * d[e])
        start_arc = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        arcs.append(start_arc[e] + t * seg[e])
        ring_id.append(np.full(len(e), k))
        edge_id.append(e + offsets[-1])
        prev = np.roll(d, 1, axis=0)
        cross = prev[:, 0] * d[:, 1] - prev[:, 1] * d[:, 0]
        dot = (prev * d).sum(1)
        turning.append(np.arctan2(cross, dot))
        offsets.append(offsets[-1] + len(ring))
        lengths.append(seg.sum())
    return BoundarySamples(
        points=np.concatenate(pts),
        ring=np.concatenate(ring_id),
        edge=np.concatenate(edge_id),
        arc=np.concatenate(arcs),
        ring_offset=np.asarray(offsets),
        ring_length=np.asarray(lengths),
        turning=np.concatenate(turning),
        spacing=float(spacing),
    )

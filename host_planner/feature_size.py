"""Minimum local feature size r of a shape's boundary (pure, vectorised).

Definitions (Amenta, Bern, Eppstein; the paper's Section III): the medial axis of the boundary
curve F is the closure of the points with two or more closest points on F; LFS(p) for p on F is
the distance from p to the medial axis; r = min over F of LFS.  The planner uses l = r/4.

Method (a sampled medial axis):

1. **Samples.**  Every boundary ring is sampled at spacing ``delta`` (all polygon vertices
   included).  Each sample remembers its ring, its edge and its arc-length position.  ``delta``
   starts at perimeter/4000 and is refined once to r/16 when that is finer (capped at
   :data:`MAX_SAMPLES`), so the sampling error of r is a small fraction of r.
2. **Voronoi.**  ``scipy.spatial.Voronoi`` of the samples.  Its vertices approximate the medial
   axis on *both* sides of the curve: vertices inside the shape sample the inner medial axis,
   vertices outside sample the outer one.  Both count, as in the definition: the outer medial axis
   is what measures concave curvature and narrow gaps/channels between two parts of the shape
   (a channel narrower than a few l would be bridged by the lattice).  Outer vertices farther than
   the shape's diameter from the boundary are dropped (they are far from every sample anyway and
   only carry numerical noise).  The generators ("feet") of a Voronoi vertex are the samples at
   its (equal) nearest distance rho, found with a cKDTree query.
3. **Convex corners.**  A polygon's convex vertex has LFS 0 in theory: a medial-axis branch runs
   into every convex vertex (a polygonised circle has one into each of its vertices).  The paper
   assumes smooth shapes, so such branches are pruned: take the two feet of the Voronoi vertex
   that are farthest apart along the boundary, and the shorter boundary arc between them (the
   arc the vertex "looks at").  The vertex is dropped if that arc contains no polygon vertex (both
   feet on one straight edge: numerical noise), or if one single vertex of the arc that is convex
   *as seen from the Voronoi vertex's side* (a left turn of the CCW exterior for inner points,
   a right turn for outer points; holes are oriented CW so the shape is always on the left)
   accounts for at least :data:`CORNER_DOMINANCE` of the arc's total absolute turning.
   So a sharp corner's branch is ignored until the shape's own curvature takes over: a
   rectangle's corner branches vanish (its two corners at a bar end split the turning 50/50 and
   the central axis stays), a polygonised ellipse keeps its axis up to the centres of curvature
   of its ends, a rounded rectangle keeps its branches up to the centres of its corner arcs.
   Reflex (concave) vertices are the convex corners of the outside and are pruned alike for the
   outer axis (an L-shape's inner corner does not make r small; a narrow notch does).
   Feet on different rings (hole vs. exterior) always count.
4. **r** = min over boundary samples of the distance to the kept medial points (cKDTree), also
   returned per sample for pictures and diagnostics.  When no medial point is kept (every
   branch ran into a corner: a triangle, a sliver), r is half the narrowest width of the
   shape (:func:`min_width`).

Cost: the samples' Voronoi diagram, O(n log n) in the samples; an outline of more vertices than
the first pass's samples is simplified first to a fraction of the sample spacing (or l/16 when
the link length is given), so that thousands of vertices on one circle (degenerate for qhull,
once 20 s and more) cost no more than its samples.

Known limits: very sharp spikes (a convex corner much more acute than 90 degrees) are pruned like
any corner, so a thin spike does not lower r; the verifier's coverage check is what catches a
spike that the lattice misses.  The estimate is that of the polygon as given (a coarse polygon of
a smooth curve is treated as the polygon it is).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.affinity
from scipy.spatial import Delaunay, cKDTree
from shapely.geometry.polygon import orient

from .boundary_samples import BoundarySamples, sample_boundary
from .errors import ShapeError

__all__ = ["FeatureSize", "estimate_feature_size", "local_feature_size", "min_width",
           "sample_boundary"]

CORNER_DOMINANCE = 0.6
INITIAL_SAMPLES = 4000
MAX_SAMPLES = 100_000
JITTER = 1e-10  # of the diameter: how far the samples qhull triangulates are moved
REFINE_FACTOR = 16.0  # final spacing <= r / REFINE_FACTOR (unless MAX_SAMPLES caps it)


@dataclass
class FeatureSize:
    r: float  # minimum local feature size
    argmin: tuple[float, float]  # boundary point where it is attained
    spacing: float  # boundary sample spacing used
    samples: np.ndarray  # (n, 2) boundary samples
    lfs: np.ndarray  # (n,) local feature size per sample
    medial: np.ndarray  # (m, 2) kept medial-axis points
    medial_inside: np.ndarray  # (m,) bool: inner (True) or outer medial axis


class _RangeMax:
    """Sparse table for range-max queries over a (doubled, per ring) array."""

    def __init__(self, a: np.ndarray):
        self.levels = [a]
        k = 1
        while 2 * k <= len(a):
            prev = self.levels[-1]
            self.levels.append(np.maximum(prev[:-k], prev[k:]))
            k *= 2

    def query(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """max a[lo:hi] for hi > lo (vectorised)."""
        length = hi - lo
        lev = np.floor(np.log2(np.maximum(length, 1))).astype(np.int64)
        out = np.empty(len(lo))
        for L in np.unique(lev):
            m = lev == L
            tab = self.levels[L]
            out[m] = np.maximum(tab[lo[m]], tab[hi[m] - (1 << L)])
        return out


def _medial_points(polygon, bs: BoundarySamples, diameter: float):
    """Voronoi vertices of the samples, pruned of convex-corner branches."""
    V = _voronoi_vertices(bs.points, diameter)
    V, idx, is_foot = _with_feet(V, bs.points, diameter)
    inside = shapely.contains_xy(polygon, V[:, 0], V[:, 1])
    best_len, best_a, best_b, multi_ring = _farthest_feet(bs, idx, is_foot)
    has, corner = _corner_arcs(bs, best_a, best_b, inside)
    # feet on two rings always count; otherwise drop noise (no pair, one edge) and corner branches
    drop = (~multi_ring) & ((best_len < 0) | (~has) | corner)
    keepm = ~drop
    return V[keepm], inside[keepm]


def _voronoi_vertices(pts: np.ndarray, diameter: float) -> np.ndarray:
    """The finite Voronoi vertices of the samples, one of each: the circumcentres of their
    Delaunay triangles.

    qhull triangulates the samples moved by up to :data:`JITTER` of the diameter (the same
    moves every time), and each triangle's circumcentre is then taken of the samples themselves.
    Samples along straight edges are collinear and, on edges of one length, cocircular in fours,
    qhull's worst case: a plain triangle's 4,000 samples took 2.5-3.5 s, a circle of 3,000
    vertices 20 s; moved, 0.2-0.4 s.  Where the samples are in general position the moved ones
    have the same triangles, so the same vertices; where they are not (four or more on one
    circle) any triangulation gives the same circumcentres."""
    rng = np.random.default_rng(0x5EED)
    moved = pts + rng.uniform(-JITTER, JITTER, pts.shape) * diameter
    tri = Delaunay(moved, qhull_options="Qbb Qc Qz Q12").simplices
    a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    del tri
    b, c = b - a, c - a
    bb, cc = (b * b).sum(1), (c * c).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = 2.0 * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
        V = a + np.stack([(c[:, 1] * bb - b[:, 1] * cc) / d, (b[:, 0] * cc - c[:, 0] * bb) / d], 1)
    V = V[np.all(np.isfinite(V), axis=1)]
    # one of each (samples on a circle share their Voronoi vertices at its centre, and a k-d
    # query from a point nearly equidistant to n samples costs O(n): O(n^2) for them all)
    q = 1e-9 * diameter
    _, first = np.unique(np.round(V / q), axis=0, return_index=True)
    return V[np.sort(first)]


def _with_feet(V: np.ndarray, pts: np.ndarray, diameter: float):
    """(V, idx, is_foot): the Voronoi vertices off the boundary and within the diameter of it,
    their up to 8 nearest samples and which of those are feet (at the nearest distance:
    cocircular generators)."""
    tree = cKDTree(pts)
    k = min(8, len(pts))
    dist, idx = tree.query(V, k=k)
    rho = dist[:, 0]
    keep = (rho > 1e-12 * diameter) & (rho <= diameter)
    V, dist, idx, rho = V[keep], dist[keep], idx[keep], rho[keep]
    tol = 1e-7 * rho[:, None] + 1e-12 * diameter
    is_foot = dist <= rho[:, None] + tol
    return V, idx, is_foot


def _farthest_feet(bs: BoundarySamples, idx: np.ndarray, is_foot: np.ndarray):
    """Per Voronoi vertex, its two feet on one ring farthest apart along the boundary:
    (the shorter arc's length between them or -1 when no such pair, foot a, foot b with the
    shorter arc running forward from a to b, whether some feet lie on two rings)."""
    m, k = is_foot.shape
    f_ring = bs.ring[idx]
    f_arc = bs.arc[idx]
    L = bs.ring_length[f_ring]  # (m, k)
    best_len = np.full(m, -1.0)
    best_a = np.zeros(m, np.int64)
    best_b = np.zeros(m, np.int64)
    multi_ring = np.zeros(m, bool)
    for i in range(k):
        for j in range(i + 1, k):
            ok = is_foot[:, i] & is_foot[:, j]
            same = f_ring[:, i] == f_ring[:, j]
            multi_ring |= ok & ~same
            fwd = np.mod(f_arc[:, j] - f_arc[:, i], L[:, i])
            short = np.minimum(fwd, L[:, i] - fwd)
            better = ok & same & (short > best_len)
            best_len = np.where(better, short, best_len)
            # orient the pair so that the shorter arc runs forward from a to b
            a_first = fwd <= L[:, i] - fwd
            best_a = np.where(better, np.where(a_first, idx[:, i], idx[:, j]), best_a)
            best_b = np.where(better, np.where(a_first, idx[:, j], idx[:, i]), best_b)
    return best_len, best_a, best_b, multi_ring


def _corner_arcs(bs: BoundarySamples, best_a: np.ndarray, best_b: np.ndarray,
                 inside: np.ndarray):
    """(has, corner) per Voronoi vertex: whether the arc from foot a to foot b holds a polygon
    vertex, and whether one vertex of it, convex as seen from the Voronoi vertex's side,
    accounts for CORNER_DOMINANCE of the arc's absolute turning."""
    n_edges = len(bs.turning)
    # vertices strictly after a's edge start, up to and including b's edge start: edges (ea, eb]
    ea = bs.edge[best_a]
    eb = bs.edge[best_b]
    ring = bs.ring[best_a]
    off = bs.ring_offset[ring]
    nr = bs.ring_offset[ring + 1] - off
    la = ea - off
    lb = eb - off
    lb = np.where(lb < la, lb + nr, lb)
    # arcs that wrap fully (a and b on the same edge but b behind a) count as containing the ring
    wrap = (lb == la) & (bs.arc[best_b] < bs.arc[best_a])
    lb = np.where(wrap, lb + nr, lb)
    nvert = lb - la  # number of vertices in the arc
    # doubled per-ring arrays of turning, global index = 2*off + local
    tau = bs.turning
    doubled_pos = np.empty(2 * n_edges)
    doubled_abs = np.empty(2 * n_edges)
    for rr in range(len(bs.ring_offset) - 1):
        o0, o1 = bs.ring_offset[rr], bs.ring_offset[rr + 1]
        t = tau[o0:o1]
        doubled_pos[2 * o0 : 2 * o1] = np.concatenate([t, t])
        doubled_abs[2 * o0 : 2 * o1] = np.concatenate([np.abs(t), np.abs(t)])
    cum_abs = np.concatenate([[0.0], np.cumsum(doubled_abs)])
    lo = 2 * off + la + 1
    hi = 2 * off + lb + 1
    has = nvert > 0
    total = np.where(has, cum_abs[np.where(has, hi, 0)] - cum_abs[np.where(has, lo, 0)], 0.0)
    max_pos = np.zeros(len(best_a))
    max_neg = np.zeros(len(best_a))
    if has.any():
        rmq_pos = _RangeMax(doubled_pos)
        rmq_neg = _RangeMax(-doubled_pos)
        max_pos[has] = rmq_pos.query(lo[has], hi[has])
        max_neg[has] = rmq_neg.query(lo[has], hi[has])
    convex_max = np.where(inside, max_pos, max_neg)
    corner = has & (convex_max > 0) & (convex_max >= CORNER_DOMINANCE * total)
    return has, corner


def local_feature_size(polygon, spacing: float):
    """(samples, lfs per sample, medial points, inside flags, BoundarySamples) at one spacing."""
    polygon = orient(polygon, sign=1.0)
    minx, miny, maxx, maxy = polygon.bounds
    diameter = float(np.hypot(maxx - minx, maxy - miny))
    bs = sample_boundary(polygon, spacing)
    med, inside = _medial_points(polygon, bs, diameter)
    if len(med) == 0:
        # every branch ran into a corner (a triangle, a sliver): r from the narrowest part
        half = min_width(polygon) / 2.0
        if not half > 0:
            raise ShapeError("cannot estimate the local feature size: the shape has no width")
        return bs.points, np.full(len(bs.points), half), np.zeros((0, 2)), np.zeros(0, bool), bs
    d, _ = cKDTree(med).query(bs.points)
    return bs.points, d, med, inside, bs


def min_width(polygon) -> float:
    """The width of the narrowest strip between two parallel lines that holds ``polygon`` (its
    convex hull's smallest altitude over its edges; a disc's diameter, a triangle's shortest
    altitude)."""
    hull = np.asarray(polygon.convex_hull.exterior.coords)[:-1]
    if len(hull) < 3:
        return 0.0
    e = np.roll(hull, -1, axis=0) - hull
    n = np.hypot(e[:, 0], e[:, 1])
    best = np.inf
    for s0 in range(0, len(hull), 512):  # (edges x vertices, a block of edges at a time)
        E, P, N = e[s0 : s0 + 512], hull[s0 : s0 + 512], n[s0 : s0 + 512]
        d = np.abs(E[:, None, 0] * (hull[None, :, 1] - P[:, None, 1])
                   - E[:, None, 1] * (hull[None, :, 0] - P[:, None, 0])) / N[:, None]
        best = min(best, float(d.max(axis=1).min()))
    return best


def simplified(polygon, tolerance: float):
    """``polygon`` with its outline simplified to within ``tolerance`` (topology kept) when that
    drops vertices: the estimate's cost grows with the vertices, its answer only with features
    far larger than the tolerance."""
    if not tolerance > 0:
        return polygon
    s = polygon.simplify(tolerance, preserve_topology=True)
    if s.geom_type != "Polygon" or s.is_empty or not s.is_valid:
        return polygon
    return orient(s, sign=1.0)


def estimate_feature_size(polygon, *, spacing: float | None = None, refine: bool = True,
                          link_length: float | None = None,
                          progress: Callable[[str], None] | None = None) -> FeatureSize:
    """Estimate r, the minimum local feature size of the boundary of ``polygon``.

    ``refine=False`` skips the second, finer pass (a quick estimate, e.g. only for reporting).
    ``link_length``: the plan's l is given (r is only reported): the boundary is sampled no
    finer than l/8 (unless ``spacing`` says otherwise).  An outline of more than
    :data:`INITIAL_SAMPLES` vertices is first simplified to the precision the link length
    needs (``link_length`` / 16 when it is given, else 1/4 of the first pass's spacing, then
    r / 64 for the finer one), so that the cost is that of the samples, O(n log n), whatever
    the outline.  ``progress(phase)`` is called as each pass starts (for a caller that shows
    it).
    """
    perim = float(polygon.exterior.length + sum(h.length for h in polygon.interiors))
    if not (perim > 0):
        raise ShapeError("shape has an empty boundary")
    # in local coordinates: qhull's Voronoi of samples far from the origin loses most of the
    # medial axis to rounding (the deep comb moved to (10^6, -10^6) kept 83 of its 3,692
    # medial points, at 10^8 one); a shape whose box holds the origin is taken as it is
    minx, miny, maxx, maxy = polygon.bounds
    centre = np.array([(minx + maxx) / 2.0, (miny + maxy) / 2.0])
    if max(abs(centre[0]), abs(centre[1])) > max(maxx - minx, maxy - miny):
        given = shapely.affinity.translate(polygon, -centre[0], -centre[1])
    else:
        centre[:] = 0.0
        given = polygon
    n_vertices = len(polygon.exterior.coords) + sum(len(h.coords) for h in polygon.interiors)
    many = n_vertices > INITIAL_SAMPLES

    def step(phase: str, poly, tol: float):
        if progress is not None:
            progress(phase)
        return simplified(poly, tol) if many else poly

    if spacing is None:
        # with a link length, no finer than l/8: the lattice resolves nothing finer
        spacing = max(perim / INITIAL_SAMPLES, (link_length or 0.0) / 8.0)
        tol = link_length / 16.0 if link_length else spacing / 4.0
        pts, lfs, med, inside, bs = local_feature_size(step("first pass", given, tol), spacing)
        r = float(lfs.min())
        fine = max(r / REFINE_FACTOR, perim / MAX_SAMPLES)
        if refine and fine < spacing * 0.999:
            spacing = fine
            tol = min(tol, r / 64.0)
            pts, lfs, med, inside, bs = local_feature_size(step("finer pass", given, tol), spacing)
    else:
        tol = link_length / 16.0 if link_length else spacing / 4.0
        pts, lfs, med, inside, bs = local_feature_size(step("one pass", given, tol), spacing)
    i = int(np.argmin(lfs))
    pts = pts + centre
    return FeatureSize(
        r=float(lfs[i]),
        argmin=(float(pts[i, 0]), float(pts[i, 1])),
        spacing=float(bs.spacing),
        samples=pts,
        lfs=lfs,
        medial=med + centre,
        medial_inside=inside,
    )

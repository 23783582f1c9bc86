"""The farthest sample: the largest distance from a set of points to the links, without measuring
every point (docs/verifier.md, "The farthest sample")."""
from __future__ import annotations

import copy
import math

import numpy as np

from .distance import _point_segment_dist

__all__ = ["FarthestSearch"]

_FIRST = 4096  # points with the largest cheap bounds (and as many spread evenly) looked at first
_CHUNK = 1 << 17  # points per k-d query


def _farthest_from_links(pts: np.ndarray, eu: np.ndarray, ev: np.ndarray, pos: np.ndarray,
                         A: np.ndarray, B: np.ndarray, l: float, bound: float,
                         shared: list | None = None) -> tuple[float, int] | None:
    """:meth:`FarthestSearch.run` of these points and links (None also when there are none).
    ``shared``: a list that keeps the first search made with it, whose k-d tree of the link
    ends and tables a later call with the same list and links reuses."""
    if len(eu) == 0 or len(pts) == 0:
        return None
    if shared:
        return shared[0].on(pts, bound).run()
    search = FarthestSearch(pts, eu, ev, pos, A, B, l, bound)
    if shared is not None:
        shared.append(search)
    return search.run()


class FarthestSearch:
    """(d, i): the largest distance d from a point of ``pts`` to the union of the links
    A[k]-B[k] = pos[eu[k]]-pos[ev[k]] (exact point-segment distances) and the first point i at
    that distance, as ``np.argmax`` over every point's distance would give; None when
    d > ``bound``.

    Only the maximum is wanted, so most points need no segment distance.  With h half the
    longest link, a point's distance to the links is at most its distance to any link end, and
    at least dv - h with dv the distance to the nearest end (every point of a link is within h
    of one of its ends).  So, with L a lower bound of d (it only grows):

    0. a cheap upper bound per point: the distance to some link end in its cell of a grid of
       side 2h (one end kept per cell; none: infinite); the points with the 4096 largest and
       4096 others evenly spread go first, the rest afterwards and only if their bound reaches
       the L found by then (:meth:`cheap_bounds`, :meth:`run`);
    1. dv (k-d tree of the link ends, k = 1); a point farther than bound + h from every end is
       farther than bound from the links: None;
    2. L >= max(dv) - h; only points with dv >= L can reach d;
    3. u = the distance to the links at the nearest end: an upper bound of the point's
       distance (nearly always equal to it), only points with u >= L go on (:meth:`scan`);
    4. the exact distance (over every link with an end within u + h of the point: the nearest
       link's closest point is within u, its nearer end within h more), for the 64, 256, ...
       largest u of the points left, raising L to the largest found, until no point left has
       u >= L (or u >= the best found: the exact distance is at most u, the same numbers)
       (:meth:`exact`).

    Steps 1-4 run on 2^17 points at a time, so L rises early and little is kept.  Every
    comparison with L has a slack of 1e-9 l, so rounding cannot drop a point that reaches d.
    When nearly every point is near the links (a shape the structure covers tightly) little is
    pruned: the cost is then that of a k-d query and a few segment distances per point, as for
    the per-point search (``_dist_to_segments``).
    """

    def __init__(self, pts: np.ndarray, eu: np.ndarray, ev: np.ndarray, pos: np.ndarray,
                 A: np.ndarray, B: np.ndarray, l: float, bound: float):
        from scipy.spatial import cKDTree

        self.pts, self.eu, self.ev, self.pos, self.A, self.B = pts, eu, ev, pos, A, B
        self.bound = bound
        self.n_links, self.nv, self.n_pts = len(eu), len(pos), len(pts)
        self.h = 0.5 * float(np.hypot(B[:, 0] - A[:, 0], B[:, 1] - A[:, 1]).max())
        self.eps = 1e-9 * max(l, self.h)
        end = np.zeros(self.nv, bool)
        end[eu] = True
        end[ev] = True
        self.vid = np.flatnonzero(end)  # the link ends
        del end
        self.tree = cKDTree(pos[self.vid], balanced_tree=False, compact_nodes=False)
        self._csr: tuple[np.ndarray, np.ndarray] | None = None  # the links at every vertex
        self._table: np.ndarray | None = None  # per vertex its links, padded with its first
        self.L = -math.inf  # lower bound of d
        self.best, self.best_i = -math.inf, -1  # the best exact distance so far, and its point

    def on(self, pts: np.ndarray, bound: float) -> FarthestSearch:
        """The same links searched from other points (the k-d tree and tables shared)."""
        other = copy.copy(self)
        other.pts, other.n_pts, other.bound = pts, len(pts), bound
        other.L, other.best, other.best_i = -math.inf, -math.inf, -1
        return other

    # --- the links at vertices -----------------------------------------------------------------
    def links_at(self, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inc, first, count): the links at verts[j] are inc[first[j] : first[j] + count[j]]."""
        eu, ev, n_links, nv = self.eu, self.ev, self.n_links, self.nv
        if self._csr is not None or 16 * len(verts) > n_links:  # many: for every vertex, once
            if self._csr is None:
                ends = np.concatenate([eu, ev])
                start = np.zeros(nv + 1, np.int64)
                np.cumsum(np.bincount(ends, minlength=nv), out=start[1:])
                self._csr = (start, np.argsort(ends, kind="stable") % n_links)
                del ends
            start, inc = self._csr
            return inc, start[verts], start[verts + 1] - start[verts]
        mark = np.zeros(nv, bool)
        mark[verts] = True
        near = np.flatnonzero(mark[eu] | mark[ev])  # the links at any of them
        ends = np.concatenate([eu[near], ev[near]])
        o = np.argsort(ends, kind="stable")
        ends = ends[o]
        first = np.searchsorted(ends, verts)
        count = np.searchsorted(ends, verts, side="right") - first
        return np.concatenate([near, near])[o], first, count

    def dist_at(self, P: np.ndarray, verts: np.ndarray) -> np.ndarray:
        """Per point P[j], the min distance to the links at the vertex verts[j]."""
        if self._table is None:
            if 16 * len(verts) <= self.n_links:
                return self.min_dist(P, np.arange(len(P)), verts)
            inc, start, c = self.links_at(np.arange(self.nv))
            D = max(int(c.max()), 1)
            if D > 12:  # (not on a lattice: up to 6)
                return self.min_dist(P, np.arange(len(P)), verts)
            first = inc[np.minimum(start, len(inc) - 1)].astype(
                np.int32 if self.n_links < 2**31 else np.int64)
            T = np.repeat(first[:, None], D, axis=1)
            for j in range(1, D):
                m = c > j
                T[m, j] = inc[start[m] + j]
            self._table = T
        T = self._table[verts]
        A, B = self.A, self.B
        d = _point_segment_dist(P, A[T[:, 0]], B[T[:, 0]])
        for j in range(1, T.shape[1]):
            np.minimum(d, _point_segment_dist(P, A[T[:, j]], B[T[:, j]]), out=d)
        return d

    def min_dist(self, P: np.ndarray, owner: np.ndarray, verts: np.ndarray) -> np.ndarray:
        """Per point of P, the min distance to the links at its vertices ``verts[owner == j]``
        (owner sorted, every point owning at least one vertex)."""
        inc, first, c = self.links_at(verts)
        own = np.repeat(owner, c)
        links = inc[np.repeat(first - (np.cumsum(c) - c), c) + np.arange(int(c.sum()))]
        d = _point_segment_dist(P[own], self.A[links], self.B[links])
        return np.minimum.reduceat(d, np.flatnonzero(np.r_[True, own[1:] != own[:-1]]))

    # --- the steps -----------------------------------------------------------------------------
    def exact(self, idx: np.ndarray, iv: np.ndarray, u: np.ndarray) -> None:
        """Step 4 on points idx (nearest ends iv, bounds u): the ones that can still reach L or
        tie the best, the largest u first (a point's exact distance is at most its u: the same
        numbers over more links)."""
        size = 64
        while True:
            left = np.flatnonzero(u >= max(self.L - self.eps, self.best))
            if not len(left):
                return
            if len(left) > size:
                left = left[np.argpartition(-u[left], size)[:size]]
            P = self.pts[idx[left]]
            balls = self.tree.query_ball_point(P, u[left] + self.h + self.eps)
            cnt = np.fromiter((len(b) for b in balls), np.int64, len(balls))
            flat = np.fromiter((j for b in balls for j in b), np.int64, int(cnt.sum()))
            # with the nearest end (its links gave u; the ball holds it but for rounding)
            owner = np.concatenate([np.repeat(np.arange(len(P)), cnt), np.arange(len(P))])
            verts = np.concatenate([self.vid[flat], iv[left]])
            o = np.argsort(owner, kind="stable")
            d = self.min_dist(P, owner[o], verts[o])
            dm = float(d.max())
            if dm >= self.best:
                i = int(idx[left][d == dm].min())
                self.best_i = i if dm > self.best else min(self.best_i, i)
                self.best = dm
            self.L = max(self.L, self.best)
            u[left] = -math.inf  # done
            size *= 4

    def scan(self, sel: np.ndarray) -> bool:
        """Steps 1-4 on the points where ``sel`` (a mask) is set, a piece at a time; False: one
        of them is beyond the bound."""
        pts, eps = self.pts, self.eps
        for s0 in range(0, self.n_pts, _CHUNK):
            idx = s0 + np.flatnonzero(sel[s0 : s0 + _CHUNK])
            if not len(idx):
                continue
            dv, iv = self.tree.query(pts[idx], k=1, distance_upper_bound=self.bound + self.h + eps)
            if not np.isfinite(dv).all():
                return False
            self.L = max(self.L, float(dv.max()) - self.h)
            keep = np.flatnonzero(dv >= self.L - eps)
            idx, iv = idx[keep], self.vid[iv[keep]]
            del dv, keep
            if not len(idx):
                continue
            u = self.dist_at(pts[idx], iv)
            keep = np.flatnonzero(u >= max(self.L - eps, self.best))
            self.exact(idx[keep], iv[keep], u[keep])
        return True

    def cheap_bounds(self) -> np.ndarray:
        """Step 0: per point, the distance to the link end kept in its cell of a grid of side 2h
        (infinite where the cell has none, or everywhere if the grid would be too large)."""
        pts, pos, vid, n_pts = self.pts, self.pos, self.vid, self.n_pts
        ub = np.full(n_pts, np.inf)
        c = 2.0 * self.h
        if not c > 0:
            return ub
        x, y = pts[:, 0], pts[:, 1]
        x0, y0 = float(x.min()) - c, float(y.min()) - c
        nx = int((float(x.max()) - x0) // c) + 2
        ny = int((float(y.max()) - y0) // c) + 2
        if nx * ny > 2 * n_pts + (1 << 20):
            return ub
        cx = np.floor((pos[vid, 0] - x0) / c).astype(np.int64)
        cy = np.floor((pos[vid, 1] - y0) / c).astype(np.int64)
        ok = (cx >= 0) & (cx < nx) & (cy >= 0) & (cy < ny)
        rep = np.full(nx * ny, -1, np.int64)
        rep[cx[ok] * ny + cy[ok]] = vid[ok]
        del cx, cy, ok
        for s0 in range(0, n_pts, 1 << 18):  # (in pieces: a few temporaries of the points)
            xs, ys = x[s0 : s0 + (1 << 18)], y[s0 : s0 + (1 << 18)]
            cell = ((xs - x0) // c).astype(np.int64)
            cell *= ny
            cell += ((ys - y0) // c).astype(np.int64)
            r = rep[cell]
            has = r >= 0
            np.maximum(r, 0, out=r)
            np.copyto(ub[s0 : s0 + len(xs)], np.hypot(xs - pos[r, 0], ys - pos[r, 1]), where=has)
        return ub

    def run(self) -> tuple[float, int] | None:
        """The search: the points with the largest cheap bounds and an even sample first (a good
        L early), then the others whose bound reaches L."""
        n_pts = self.n_pts
        ub = self.cheap_bounds()
        theta = (-math.inf if n_pts <= _FIRST
                 else float(np.partition(ub, n_pts - _FIRST)[n_pts - _FIRST]))
        first = ub >= theta
        first[:: max(1, n_pts // _FIRST)] = True  # and a sample of all, for a good L early
        if not self.scan(first):
            return None
        np.logical_not(first, out=first)
        first &= ub >= self.L - self.eps
        del ub
        if not self.scan(first):  # the rest
            return None
        del first
        if self.best > self.bound or self.best_i < 0:  # (best_i < 0: never, but for rounding)
            return None
        return self.best, self.best_i

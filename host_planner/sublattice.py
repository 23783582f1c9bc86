"""The sub-lattice of a shape: which parallelogram components are in, strips and zig-zags.

The fold walk asks one question, through :class:`Membership`: *is parallelogram component
(c, j) in the sub-lattice?*  Offline the answer comes from the shape (:class:`ShapeMembership`);
a later issue answers it from the links' boundary sensors.  Conventions are those of
:mod:`host_planner.lattice` (column ``c`` = strip band ``2c``; component ``(c, j)`` has the
vertices ``A(j)=(2c,2j)``, ``A(j+1)``, ``B(j-1)=(2c+1,2j-1)``, ``B(j)``).

A component is *in* when at least one of its three feature points lies strictly inside the shape
(the paper's definition).  :class:`ShapeMembership` computes that exactly without testing
components one by one: a column's feature points lie on three vertical lines
``x = (2c + 1/3) h`` (upper triangle centroid, ``y = (j + 1/2) l``), ``x = (2c + 1/2) h``
(short-diagonal midpoint, ``y = (j + 1/4) l``) and ``x = (2c + 2/3) h`` (lower triangle
centroid, ``y = j l``).  Each line is cut with the polygon's edges (half-open crossing rule,
holes included by parity), the inside intervals of each line give runs of rows directly, and the
union of the three lines' runs are the column's rows.  The cost is linear in the number of
(edge, line) crossings plus runs, independent of the area, so it scales to 10^6 links.

Strips are maximal runs of consecutive rows in a column, ``Strip(c, lo, hi)`` (inclusive).
Two strips in neighbouring columns ``c``, ``c+1`` that share a row index overlap and are bound by
a zig-zag in band ``2c+1`` (the paper's Lemma 2); ``ZigZag(c, left, right, lo, hi)`` records the
shared rows.  The sub-lattice is foldable only if the strip graph (strips joined by zig-zags) is
connected; :meth:`ShapeMembership.check` refuses otherwise.

The lattice origin (:func:`make_frame`) puts the shape's bounding box, in lattice coordinates,
at ``x = 0`` (lattice line 0) and ``y = 0``.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from .errors import LatticeError
from .lattice import LatticeFrame
from .wide_part import without_tips

__all__ = [
    "FEATURE_OFFSETS",
    "Membership",
    "SetMembership",
    "ShapeMembership",
    "Strip",
    "ZigZag",
    "make_frame",
]

#: pieces of the sub-lattice this small beside a larger one are dropped (ShapeMembership.check)
STRAY_COMPONENTS = 3

# (x offset in units of h from line 2c, y offset in units of l from row j) of the feature points
FEATURE_OFFSETS: tuple[tuple[float, float], ...] = ((2.0 / 3.0, 0.0), (0.5, 0.25), (1.0 / 3.0, 0.5))


@dataclass(frozen=True, order=True)
class Strip:
    """Maximal run of components ``(c, lo) .. (c, hi)`` (inclusive) in column ``c``."""

    c: int
    lo: int
    hi: int

    @property
    def length(self) -> int:
        return self.hi - self.lo + 1

    def rows(self) -> range:
        return range(self.lo, self.hi + 1)

    def overlaps(self, other: Strip) -> bool:
        return abs(self.c - other.c) == 1 and self.lo <= other.hi and other.lo <= self.hi


@dataclass(frozen=True, order=True)
class ZigZag:
    """Zig-zag in band ``2c+1`` binding strip ids ``left`` (column c) and ``right`` (column c+1).

    ``lo..hi`` are the shared row indices (inclusive, non-empty).
    """

    c: int
    lo: int
    hi: int
    left: int
    right: int


class Membership(ABC):
    """The membership oracle: the only thing the fold walk may ask about the shape."""

    @abstractmethod
    def contains(self, c: int, j: int) -> bool:
        """Is parallelogram component (c, j) in the sub-lattice?"""

    def column_rows(self, c: int) -> np.ndarray:
        """Sorted rows j with (c, j) in the sub-lattice (offline oracles only)."""
        raise NotImplementedError(f"{type(self).__name__} cannot list a column")

    def components(self) -> np.ndarray:
        """All components (c, j), shape (n, 2) (offline oracles only: where the walk starts,
        and how many components it must fold)."""
        raise NotImplementedError(f"{type(self).__name__} cannot list its components")

    @property
    def n_components(self) -> int:
        return len(self.components())

    def start_component(self) -> tuple[int, int]:
        """The bottom of the left-downmost strip, where Algorithm 1 starts (offline only)."""
        comps = np.asarray(self.components(), dtype=np.int64).reshape(-1, 2)
        if not len(comps):
            raise LatticeError("the sub-lattice is empty")
        k = int(np.lexsort((comps[:, 1], comps[:, 0]))[0])
        return int(comps[k, 0]), int(comps[k, 1])

    # helpers built on contains() only, so that they work for any oracle
    def run_end(self, c: int, j: int, step: int) -> int:
        """Last row reached from (c, j) (which must be in) going by ``step`` (+1 up, -1 down)."""
        while self.contains(c, j + step):
            j += step
        return j

    def strip_at(self, c: int, j: int) -> Strip | None:
        """The strip containing component (c, j), or None (asks contains() along the strip)."""
        if not self.contains(c, j):
            return None
        return Strip(c, self.run_end(c, j, -1), self.run_end(c, j, +1))


def make_frame(polygon, link_length: float, angle_deg: float = 0.0) -> LatticeFrame:
    """Lattice frame whose origin puts the shape's lattice-coordinate bounding box at (0, 0)."""
    if not (link_length > 0 and math.isfinite(link_length)):
        raise LatticeError(f"link length must be a positive number (got {link_length})")
    if not math.isfinite(angle_deg):
        raise LatticeError(f"lattice angle must be a finite number of degrees (got {angle_deg})")
    f0 = LatticeFrame(float(link_length), float(angle_deg), (0.0, 0.0))
    pts = np.asarray(polygon.exterior.coords)
    loc = f0.world_to_local(pts)
    m = loc.min(axis=0)
    origin = f0.local_to_world(m[None, :])[0]
    return LatticeFrame(float(link_length), float(angle_deg), (float(origin[0]), float(origin[1])))


def _column_runs(rings_local: list[np.ndarray], h: float, l: float):
    """Runs (c, lo, hi) of rows whose feature point on one of the three lines is inside."""
    cs, los, his = [], [], []
    for ox, oy in FEATURE_OFFSETS:
        xs0, ys0, xs1, ys1 = [], [], [], []
        for ring in rings_local:
            nxt = np.roll(ring, -1, axis=0)
            xs0.append(ring[:, 0])
            ys0.append(ring[:, 1])
            xs1.append(nxt[:, 0])
            ys1.append(nxt[:, 1])
        x0, y0, x1, y1 = (np.concatenate(a) for a in (xs0, ys0, xs1, ys1))
        xmin = np.minimum(x0, x1)
        xmax = np.maximum(x0, x1)
        # lines X_c = (2c + ox) h with xmin <= X_c < xmax
        c_lo = np.ceil((xmin / h - ox) / 2.0).astype(np.int64)
        c_hi = np.ceil((xmax / h - ox) / 2.0).astype(np.int64) - 1
        n = np.maximum(c_hi - c_lo + 1, 0)
        if n.sum() == 0:
            continue
        e = np.repeat(np.arange(len(x0)), n)
        first = np.repeat(np.cumsum(n) - n, n)
        c = c_lo[e] + (np.arange(len(e)) - first)
        X = (2.0 * c + ox) * h
        t = (X - x0[e]) / (x1[e] - x0[e])
        y = y0[e] + t * (y1[e] - y0[e])
        order = np.lexsort((y, c))
        c, y = c[order], y[order]
        # crossings pair up per line (even count per closed ring); consecutive pairs are inside
        ylo, yhi, cc = y[0::2], y[1::2], c[0::2]
        if not np.array_equal(cc, c[1::2]):
            raise LatticeError("internal: odd number of boundary crossings on a lattice line")
        jlo = np.floor(ylo / l - oy).astype(np.int64) + 1
        jhi = np.ceil(yhi / l - oy).astype(np.int64) - 1
        ok = jlo <= jhi
        cs.append(cc[ok])
        los.append(jlo[ok])
        his.append(jhi[ok])
    if not cs or sum(len(a) for a in cs) == 0:
        z = np.zeros(0, np.int64)
        return z, z, z
    c = np.concatenate(cs)
    lo = np.concatenate(los)
    hi = np.concatenate(his)
    order = np.lexsort((lo, c))
    c, lo, hi = c[order], lo[order], hi[order]
    # merge overlapping or adjacent runs within a column: running max of hi per column
    # (columns are shifted apart so that one accumulate never mixes two columns)
    base = lo.min()
    span = int(hi.max() - base + 2)
    shift = (c - c.min()) * span
    run_max = np.maximum.accumulate(hi - base + shift) - shift + base
    new = np.ones(len(c), bool)
    new[1:] = (c[1:] != c[:-1]) | (lo[1:] > run_max[:-1] + 1)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], len(c)) - 1
    return c[starts], lo[starts], run_max[ends]


class ShapeMembership(Membership):
    """Membership answered from a polygon placed in a lattice frame (offline planning)."""

    def __init__(self, polygon, frame: LatticeFrame, trim: bool = True):
        self.polygon = polygon
        self.frame = frame
        # the shape without the far ends of its sharp tips (None: nothing cut off)
        self.trimmed = without_tips(polygon, frame.link_length) if trim else None
        self._build(polygon if self.trimmed is None else self.trimmed)

    def _build(self, region) -> None:
        """The strips and zig-zags of the components with a feature point inside ``region``."""
        l = self.frame.link_length
        rings = [np.asarray(region.exterior.coords)[:-1]]
        rings += [np.asarray(r.coords)[:-1] for r in region.interiors]
        rings_local = [self.frame.world_to_local(r) for r in rings]
        c, lo, hi = _column_runs(rings_local, self.frame.h, l)
        self.strips: list[Strip] = [
            Strip(int(a), int(b), int(d)) for a, b, d in zip(c, lo, hi, strict=False)
        ]
        self._strip_c = c
        self._strip_lo = lo
        self._strip_hi = hi
        self._by_col: dict[int, tuple[list[int], list[int], int]] = {}
        for k, s in enumerate(self.strips):
            if s.c not in self._by_col:
                self._by_col[s.c] = ([], [], k)
            self._by_col[s.c][0].append(s.lo)
            self._by_col[s.c][1].append(s.hi)
        self.zigzags: list[ZigZag] = self._find_zigzags()
        self.__dict__.pop("_adj", None)

    # --- Membership -----------------------------------------------------------------------
    def contains(self, c: int, j: int) -> bool:
        return self.strip_index(c, j) is not None

    def column_rows(self, c: int) -> np.ndarray:
        col = self._by_col.get(c)
        if col is None:
            return np.zeros(0, np.int64)
        return np.concatenate([np.arange(a, b + 1) for a, b in zip(col[0], col[1], strict=False)])

    # --- offline extras ---------------------------------------------------------------------
    def strip_index(self, c: int, j: int) -> int | None:
        """Id (index into :attr:`strips`) of the strip holding component (c, j), or None."""
        col = self._by_col.get(c)
        if col is None:
            return None
        los, his, k0 = col
        i = bisect_right(los, j) - 1
        if i >= 0 and j <= his[i]:
            return k0 + i
        return None

    def run_end(self, c: int, j: int, step: int) -> int:
        """Last row reached from (c, j) (which must be in) going by ``step``: its strip's end
        (the strips are the columns' maximal runs)."""
        k = self.strip_index(c, j)
        if k is None:
            raise ValueError(f"component ({c}, {j}) is not in the sub-lattice")
        return self.strips[k].hi if step > 0 else self.strips[k].lo

    def column_strips(self, c: int) -> list[Strip]:
        col = self._by_col.get(c)
        if col is None:
            return []
        return self.strips[col[2] : col[2] + len(col[0])]

    @property
    def columns(self) -> tuple[int, int]:
        """(first, last) column with components; raises LatticeError when empty."""
        if not self.strips:
            raise LatticeError(self._empty_message())
        return self.strips[0].c, self.strips[-1].c

    @property
    def n_components(self) -> int:
        return int((self._strip_hi - self._strip_lo + 1).sum())

    def components(self) -> np.ndarray:
        """All components (c, j) in the sub-lattice, shape (n, 2), sorted by column then row."""
        lens = self._strip_hi - self._strip_lo + 1
        c = np.repeat(self._strip_c, lens)
        first = np.repeat(np.cumsum(lens) - lens, lens)
        j = np.repeat(self._strip_lo, lens) + (np.arange(lens.sum()) - first)
        return np.stack([c, j], axis=1)

    def start_component(self) -> tuple[int, int]:
        s = self.strips[self.start_strip()]
        return s.c, s.lo

    def start_strip(self) -> int:
        """Id of the left-downmost strip (where Algorithm 1 starts)."""
        _ = self.columns  # raises if empty
        return 0

    def _find_zigzags(self) -> list[ZigZag]:
        out: list[ZigZag] = []
        for c in sorted(self._by_col):
            if c + 1 not in self._by_col:
                continue
            L = self._by_col[c]
            R = self._by_col[c + 1]
            a = b = 0
            while a < len(L[0]) and b < len(R[0]):
                lo = max(L[0][a], R[0][b])
                hi = min(L[1][a], R[1][b])
                if lo <= hi:
                    out.append(ZigZag(c, lo, hi, L[2] + a, R[2] + b))
                if L[1][a] < R[1][b]:
                    a += 1
                else:
                    b += 1
        return out

    def neighbours(self, k: int) -> list[int]:
        """Ids of strips bound to strip ``k`` by a zig-zag."""
        if not hasattr(self, "_adj"):
            adj: list[list[int]] = [[] for _ in self.strips]
            for z in self.zigzags:
                adj[z.left].append(z.right)
                adj[z.right].append(z.left)
            self._adj = adj
        return self._adj[k]

    def pieces(self) -> list[list[int]]:
        """Connected groups of strip ids (strips joined by zig-zags), largest first."""
        parent = list(range(len(self.strips)))

        def find(x: int) -> int:
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        for z in self.zigzags:
            a, b = find(z.left), find(z.right)
            if a != b:
                parent[a] = b
        groups: dict[int, list[int]] = {}
        for k in range(len(self.strips)):
            groups.setdefault(find(k), []).append(k)
        return sorted(groups.values(), key=len, reverse=True)

    def _empty_message(self) -> str:
        return (
            f"shape is too thin for l={self.frame.link_length:.4g}: no parallelogram component has "
            "a "
            f"feature point inside it; use a smaller link length"
        )

    def check(self) -> None:
        """Refuse sub-lattices that cannot be folded (empty, or more than one piece).  Pieces of
        at most :data:`STRAY_COMPONENTS` components beside a larger one are dropped first: the
        tips of spikes sharper than the estimate of r sees (it prunes every sharp corner), a
        feature point inside a sliver of a tip that the structure cannot reach; the verifier's
        coverage check judges what is left.  When the shape without its tips falls apart (a
        neck narrower than 2 l and longer than 3 l cut), the shape's own sub-lattice is
        judged instead."""
        if not self.strips:
            raise LatticeError(self._empty_message())
        pieces = self.pieces()
        if self.trimmed is not None and len(pieces) > 1 and not self._strays(pieces):
            self.trimmed = None
            self._build(self.polygon)
            return self.check()
        if len(pieces) > 1 and self._strays(pieces):
            self._keep(pieces[0])
            pieces = pieces[:1]
        if len(pieces) > 1:
            sizes = sorted((sum(self.strips[k].length for k in p) for p in pieces), reverse=True)
            raise LatticeError(
                f"shape falls apart into {len(pieces)} pieces at l={self.frame.link_length:.4g} "
                "(components per piece: "
                f"{', '.join(map(str, sizes[:6]))}{', ...' if len(sizes) > 6 else ''}): "
                f"a part is too thin for this link length; use a smaller one"
            )

    def _strays(self, pieces: list[list[int]]) -> bool:
        """Are all pieces but the first (the largest) of at most STRAY_COMPONENTS components?"""
        return all(sum(self.strips[k].length for k in p) <= STRAY_COMPONENTS for p in pieces[1:])

    def _keep(self, ids: list[int]) -> None:
        """Keep only the strips ``ids`` (one piece of the sub-lattice)."""
        keep = sorted(ids)
        self.strips = [self.strips[k] for k in keep]
        self._strip_c = self._strip_c[keep]
        self._strip_lo = self._strip_lo[keep]
        self._strip_hi = self._strip_hi[keep]
        self._by_col = {}
        for k, st in enumerate(self.strips):
            if st.c not in self._by_col:
                self._by_col[st.c] = ([], [], k)
            self._by_col[st.c][0].append(st.lo)
            self._by_col[st.c][1].append(st.hi)
        self.zigzags = self._find_zigzags()
        self.__dict__.pop("_adj", None)

    def summary(self) -> dict:
        return {
            "components": self.n_components,
            "strips": len(self.strips),
            "zigzags": len(self.zigzags),
            "columns": list(self.columns) if self.strips else None,
            "pieces": len(self.pieces()) if self.strips else 0,
        }


class SetMembership(Membership):
    """Membership from an explicit set of components (tests, hand-made sub-lattices)."""

    def __init__(self, components):
        self._set = {(int(c), int(j)) for c, j in components}

    def contains(self, c: int, j: int) -> bool:
        return (c, j) in self._set

    def column_rows(self, c: int) -> np.ndarray:
        return np.array(sorted(j for cc, j in self._set if cc == c), dtype=np.int64)

    def components(self) -> np.ndarray:
        return np.array(sorted(self._set), dtype=np.int64).reshape(-1, 2)

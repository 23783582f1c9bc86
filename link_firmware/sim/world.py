"""The physical truth that the simulated hardware reads (the firmware never reads it).

Conventions (docs/design.md):

* The base (the spool) holds ``p0`` and the direction of link 1 (``direction_deg``).
* Node ``k`` (1-based) drives joint ``k-1``: its joint angle is the turn, in degrees (CCW
  positive), from link ``k-1`` to link ``k``; node 1's angle is relative to the base direction
  (the base lays link 1 with angle 0). A plan's turn code ``t`` is ``60*t`` degrees.
* Link ``k`` joins ``p(k-1)`` to ``p(k)``; its tip is ``p(k)``.
* Links come out of the spool in order: link ``k`` is laid out when its actuator first moves,
  and only after link ``k-1`` is out (a link deeper in the spool cannot move: its actuator
  stalls). ``laid`` links are out; the structure is ``p0..p(laid)``.

Geometry checks (tolerance ``tol``, default 2 % of the link length):

* **contact**: a tip within ``tol`` of an existing vertex other than its own base;
* **collision** (a reported fault, never accepted): two links crossing, overlapping
  (collinear with a common stretch, including a fold-back onto the previous link), or a vertex
  (a tip) in the interior of another link. A shared endpoint is not a collision.

Collision and contact queries use a uniform grid hash (cell = one link length), so they cost
O(1) per moved link whatever the size of the structure. Forward kinematics of many links
(a joint moved under laid-out links) is vectorised with numpy.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class WorldFault:
    kind: str           # "collision" | "overlap" | "vertex_on_link" | "spool"
    node: int           # the link that moved
    other: int          # the other link (or vertex index for vertex_on_link), 0 if none
    detail: str = ""

    def to_json(self) -> dict:
        return {"kind": self.kind, "node": self.node, "other": self.other, "detail": self.detail}


@dataclass
class Structure:
    """The structure as it physically is."""

    vertices: list[tuple[float, float]]       # p0..p(laid), chain order (same meaning as a plan's)
    angles_deg: list[float]                   # joint angle of nodes 1..laid
    latches: list[tuple[int, int]]            # (node, vertex index its tip is latched to)
    laid: int
    faults: list[WorldFault] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"vertices": [list(v) for v in self.vertices], "angles_deg": self.angles_deg,
                "latches": [list(x) for x in self.latches], "laid": self.laid,
                "faults": [f.to_json() for f in self.faults]}


def _key(i: int, j: int) -> int:
    """One int for grid cell (i, j) (|j| < 2^31: a chain of 10^9 links)."""
    return (i << 32) + j


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _point_seg_dist(px, py, ax, ay, bx, by):
    """Distance from p to segment ab and the parameter t of the nearest point."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    if L2 == 0:
        return math.hypot(px - ax, py - ay), 0.0
    t = ((px - ax) * dx + (py - ay) * dy) / L2
    tc = min(max(t, 0.0), 1.0)
    return math.hypot(px - (ax + tc * dx), py - (ay + tc * dy)), t


def segment_conflict(a, b, c, d, tol: float) -> str | None:
    """How link ab conflicts with link cd: None, "collision", "overlap" or "vertex_on_link".

    Endpoints within ``tol`` count as shared (a joint or a latch contact: allowed).
    """
    ax, ay = a
    bx, by = b
    cx, cy = c
    dx, dy = d
    # apart by more than tol along x or y: no point of one is within tol of the other (the
    # boxes' sides by comparisons: most pairs end here, min() and max() were half the cost)
    x0, x1 = (ax, bx) if ax < bx else (bx, ax)
    u0, u1 = (cx, dx) if cx < dx else (dx, cx)
    if x1 + tol < u0 or u1 + tol < x0:
        return None
    y0, y1 = (ay, by) if ay < by else (by, ay)
    v0, v1 = (cy, dy) if cy < dy else (dy, cy)
    if y1 + tol < v0 or v1 + tol < y0:
        return None
    # endpoint pairs within tol, in the order (a, c), (a, d), (b, c), (b, d)
    hypot = math.hypot
    shared = []
    if hypot(ax - cx, ay - cy) <= tol:
        shared.append((0, 0))
    if hypot(ax - dx, ay - dy) <= tol:
        shared.append((0, 1))
    if hypot(bx - cx, by - cy) <= tol:
        shared.append((1, 0))
    if hypot(bx - dx, by - dy) <= tol:
        shared.append((1, 1))
    if len(shared) >= 2:
        return "overlap"  # the same edge twice
    # an endpoint of one in the interior of the other
    ends = (((ax, ay), (cx, cy), (dx, dy), 0), ((bx, by), (cx, cy), (dx, dy), 1),
            ((cx, cy), (ax, ay), (bx, by), 2), ((dx, dy), (ax, ay), (bx, by), 3))
    for (px, py), (sx, sy), (ex, ey), who in ends:
        if shared and ((who < 2 and shared[0][0] == who) or
                       (who >= 2 and shared[0][1] == who - 2)):
            continue
        dist, t = _point_seg_dist(px, py, sx, sy, ex, ey)
        L = math.hypot(ex - sx, ey - sy)
        if dist <= tol and tol < t * L < L - tol:
            # interior point: collinear overlap if the segments are parallel, else a T contact
            par = abs(_cross(bx - ax, by - ay, dx - cx, dy - cy)) <= tol * max(
                math.hypot(bx - ax, by - ay), 1e-12)
            return "overlap" if par else "vertex_on_link"
    if shared:
        return None
    # proper crossing
    d1 = _cross(bx - ax, by - ay, cx - ax, cy - ay)
    d2 = _cross(bx - ax, by - ay, dx - ax, dy - ay)
    d3 = _cross(dx - cx, dy - cy, ax - cx, ay - cy)
    d4 = _cross(dx - cx, dy - cy, bx - cx, by - cy)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return "collision"
    return None


class World:
    """Physical state of a chain of ``n_links`` links of length ``link_length``.

    ``target``: the region under the boundary sensors: a shapely geometry, any callable
    ``(x, y) -> bool``, or None (no region: every sensor reads False).
    """

    def __init__(self, n_links: int, link_length: float = 1.0, p0=(0.0, 0.0),
                 direction_deg: float = 0.0, target: Any = None, tol: float | None = None):
        if n_links < 1:
            raise ValueError("n_links must be >= 1")
        self.n_links = int(n_links)
        self.link_length = float(link_length)
        self.p0 = (float(p0[0]), float(p0[1]))
        self.direction_deg = float(direction_deg)
        self.tol = float(tol) if tol is not None else 0.02 * self.link_length
        n = self.n_links
        # Python lists of floats (numpy only where many links move at once: a numpy scalar's
        # read, write and arithmetic cost several times a float's, and a move reads a few)
        self._angle = [0.0] * (n + 1)          # index k: joint angle of node k (0 unused)
        self._theta = [0.0] * (n + 1)          # index k: absolute direction of link k, deg
        self._x = [0.0] * (n + 1)              # index k: p(k) = (_x[k], _y[k])
        self._y = [0.0] * (n + 1)
        self._x[0], self._y[0] = self.p0
        self.laid = 0
        self.faults: list[WorldFault] = []
        self._latches: dict[int, int] = {}
        self._sensors: dict[int, Any] = {}
        # grid cells of side l, each named by one int (``_key``: no tuple per cell). A vertex
        # j is in the grid while j <= laid, a segment k while 1 <= k <= laid; their cells are
        # computed again from the positions to take them out (the positions do not change
        # while they are in: every move takes out what it moves first)
        self._vgrid: dict[int, set[int]] = {}
        # cell -> the links whose segment may touch it (a short list: a set of one takes 216
        # bytes, and 10^5 links fill ~3 cells each)
        self._sgrid: dict[int, list[int]] = {}
        self._cell = self.link_length
        self._add_vertex(0)
        self._target_fn = self._make_target(target)
        self._vec_target = None
        if target is not None and hasattr(target, "geom_type"):
            import shapely
            self._vec_target = lambda xs, ys: shapely.contains_xy(target, xs, ys)
        self.target = target

    # -- construction helpers -----------------------------------------------------------------
    @classmethod
    def from_plan(cls, plan: Any, n_links: int | None = None, target: Any = None, **kw) -> World:
        """Base pose from a plan (a dict of chainfold.plan/1 JSON or an object with attributes).

        Reads ``p0`` (or ``vertices[0]``), the direction of link 1 (``direction_deg`` /
        ``direction`` / from ``vertices[0..1]``) and ``link_length`` (or ``l``).
        """
        get = (lambda k, d=None: plan.get(k, d)) if isinstance(plan, dict) else (
            lambda k, d=None: getattr(plan, k, d))
        verts = get("vertices")
        l = get("link_length", None) or get("l", None)
        start = get("start", None)
        if callable(start):
            start = None
        start = start if isinstance(start, dict) else {}
        p0 = get("p0", None) or start.get("p0")
        direction = get("direction_deg", None)
        if direction is None:
            direction = get("direction", None)
        if direction is None:
            direction = start.get("direction_deg")
        if verts is not None and len(verts) >= 2:
            verts = np.asarray(verts, float)
            v0, v1 = np.asarray(verts[0], float), np.asarray(verts[1], float)
            if p0 is None:
                p0 = tuple(v0)
            if direction is None:
                direction = math.degrees(math.atan2(v1[1] - v0[1], v1[0] - v0[0]))
            if l is None:
                l = float(np.hypot(*(v1 - v0)))
        if n_links is None:
            turns = get("turns", None)
            n_links = (len(turns) + 1 if turns is not None else
                       (len(verts) - 1 if verts is not None and len(verts) else 1))
        return cls(n_links, float(l or 1.0), tuple(p0 or (0.0, 0.0)), float(direction or 0.0),
                   target=target, **kw)

    @staticmethod
    def _make_target(target) -> Callable[[float, float], bool] | None:
        if target is None:
            return None
        if callable(target) and not hasattr(target, "geom_type"):
            return lambda x, y: bool(target(x, y))
        import shapely
        shapely.prepare(target)
        return lambda x, y: bool(shapely.contains_xy(target, x, y))

    def attach_sensors(self, node: int, sensors: Any) -> None:
        """Register an object with ``sensors_changed()``, called when node's tip moves."""
        self._sensors[node] = sensors

    # -- grid -----------------------------------------------------------------------------
    def _vertex_key(self, j: int) -> int:
        c = self._cell
        return _key(math.floor(self._x[j] / c), math.floor(self._y[j] / c))

    def _add_vertex(self, j: int) -> None:
        cell = self._vertex_key(j)
        vs = self._vgrid.get(cell)
        if vs is None:
            self._vgrid[cell] = {j}
        else:
            vs.add(j)

    def _remove_vertex(self, j: int) -> None:
        self._vgrid[self._vertex_key(j)].discard(j)

    def _seg_cells(self, k: int) -> list[int]:
        """The grid cells link k's segment may touch: those of its bounding box, widened by
        the tolerance."""
        xs, ys = self._x, self._y
        ax, ay, bx, by = xs[k - 1], ys[k - 1], xs[k], ys[k]
        t, c = self.tol, self._cell
        floor = math.floor
        x0, x1 = (ax, bx) if ax < bx else (bx, ax)  # min() and max() by comparisons
        y0, y1 = (ay, by) if ay < by else (by, ay)
        i0, i1 = floor((x0 - t) / c), floor((x1 + t) / c)
        j0, j1 = floor((y0 - t) / c), floor((y1 + t) / c)
        if j0 == j1:
            return [(i << 32) + j0 for i in range(i0, i1 + 1)]  # _key
        return [(i << 32) + j for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]

    def _add_segment(self, k: int, cells: list[int] | None = None) -> None:
        grid = self._sgrid
        for c in self._seg_cells(k) if cells is None else cells:
            links = grid.get(c)
            if links is None:
                grid[c] = [k]
            elif k not in links:
                links.append(k)

    def _remove_segment(self, k: int) -> None:
        grid = self._sgrid
        for c in self._seg_cells(k):
            links = grid[c]
            if k in links:
                links.remove(k)

    # -- state ----------------------------------------------------------------------------
    def in_spool(self, node: int) -> bool:
        return node > self.laid

    def can_move(self, node: int) -> bool:
        """A link can move once its predecessor is out of the spool."""
        return 1 <= node <= self.laid + 1

    def lay_out(self, node: int) -> bool:
        """Feed link ``node`` out of the spool (straight on: its current angle)."""
        if node <= self.laid:
            return True
        if node != self.laid + 1:
            self.faults.append(WorldFault("spool", node, self.laid,
                                          "link moved while still in the spool"))
            return False
        self.laid = node
        self._update_from(node)
        self._add_vertex(node)
        self._add_segment(node)
        self._notify_from(node)
        return True

    def joint_angle(self, node: int) -> float:
        return self._angle[node]

    def _update_from(self, node: int) -> None:
        """Recompute directions and positions of links node..laid from the angles."""
        last = self.laid
        if node > last:
            return
        prev_theta = self.direction_deg if node == 1 else self._theta[node - 1]
        if node == last:
            th1 = prev_theta + self._angle[node]
            self._theta[node] = th1
            r1 = math.radians(th1)
            l = self.link_length
            self._x[node] = self._x[node - 1] + l * math.cos(r1)
            self._y[node] = self._y[node - 1] + l * math.sin(r1)
            return
        # many links: vectorised (the same float64 sums as on the lists, in the same order)
        th = prev_theta + np.cumsum(np.array(self._angle[node:last + 1]))
        self._theta[node:last + 1] = th.tolist()
        r = np.radians(th)
        steps = self.link_length * np.stack([np.cos(r), np.sin(r)], axis=-1)
        p = np.array([self._x[node - 1], self._y[node - 1]]) + np.cumsum(steps, axis=0)
        self._x[node:last + 1] = p[:, 0].tolist()
        self._y[node:last + 1] = p[:, 1].tolist()

    def _notify_from(self, node: int) -> None:
        for k in range(node, self.laid + 1):
            s = self._sensors.get(k)
            if s is not None:
                s.sensors_changed()

    def set_joint_angle(self, node: int, angle_deg: float, check: bool = False) -> list[WorldFault]:
        """Set node's joint angle; links node..laid move rigidly.

        With ``check``, the new pose is checked first: if it collides, nothing moves and the
        collision faults are recorded and returned (the simulated actuator then stalls).
        """
        old = self._angle[node]
        self._angle[node] = float(angle_deg)
        if node > self.laid:
            return []
        moved = range(node, self.laid + 1)
        for k in moved:
            self._remove_vertex(k)
            self._remove_segment(k)
        self._update_from(node)
        found: list[WorldFault] = []
        cells: dict[int, list[int]] = {}  # the new pose's cells, from the collision check
        if check:
            found = self._collisions(list(moved), cells)
            if found:
                self._angle[node] = old
                self._update_from(node)
                cells.clear()
        for k in moved:
            self._add_vertex(k)
            self._add_segment(k, cells.get(k))
        if found:
            self.faults.extend(found)
            return found
        self._notify_from(node)
        return []

    def _collisions(self, moved: list[int], cells: dict[int, list[int]] | None = None
                    ) -> list[WorldFault]:
        """Collision faults of the moved links' new pose (``cells``: filled with each moved
        link's grid cells, for putting it back in the grid)."""
        mset = set(moved)
        out: list[WorldFault] = []
        tol = self.tol
        xs, ys = self._x, self._y
        sgrid = self._sgrid
        for k in moved:
            a, b = (xs[k - 1], ys[k - 1]), (xs[k], ys[k])
            cand: set[int] = set()
            ks = self._seg_cells(k)
            if cells is not None:
                cells[k] = ks
            for c in ks:
                cand.update(sgrid.get(c, ()))
            if k - 1 >= 1 and (k - 1) not in mset:
                cand.add(k - 1)
            for o in sorted(cand - mset):
                kind = segment_conflict(a, b, (xs[o - 1], ys[o - 1]), (xs[o], ys[o]), tol)
                if kind is not None:
                    out.append(WorldFault(kind, k, o, f"link {k} vs link {o}"))
        # fold-back onto the previous moved link (inside the moved set, the first one only)
        k = moved[0]
        if k >= 2 and abs(((self._angle[k] + 180.0) % 360.0) - 180.0) >= 180.0 - 1e-6:
            out.append(WorldFault("overlap", k, k - 1, "fold-back onto the previous link"))
        return out

    # -- sensors --------------------------------------------------------------------------
    def tip(self, node: int) -> tuple[float, float] | None:
        if node > self.laid or node < 1:
            return None
        return (self._x[node], self._y[node])

    def contact_vertex(self, node: int) -> int | None:
        """Index j of an existing vertex (not node's own base or tip) under node's tip."""
        if node > self.laid or node < 1:
            return None
        xs, ys = self._x, self._y
        x, y = xs[node], ys[node]
        best, bd = None, self.tol
        c, t, floor = self._cell, self.tol, math.floor
        grid = self._vgrid
        # a vertex within tol of the tip is in a cell that the tip's tol-box touches (1 to 4
        # of them, in the order of the 3 x 3 around the tip's cell)
        js = range(floor((y - t) / c), floor((y + t) / c) + 1)
        for i in range(floor((x - t) / c), floor((x + t) / c) + 1):
            ki = i << 32  # _key(i, j) = ki + j
            for j in js:
                for v in grid.get(ki + j, ()):
                    if v == node or v == node - 1:
                        continue
                    d = math.hypot(xs[v] - x, ys[v] - y)
                    if d <= bd:
                        best, bd = v, d
        return best

    def boundary(self, node: int) -> bool:
        if self._target_fn is None:
            return False
        t = self.tip(node)
        if t is None:
            return False
        return self._target_fn(*t)

    def sense_point(self, node: int, angle_deg: float,
                    station: float = 0.0) -> tuple[float, float] | None:
        """The point node's sensor strip reads at ``station`` (link lengths from its hinge,
        0 = the tip) with its joint at ``angle_deg`` relative to its predecessor: the free link
        swung about the chain's tip p(node-1). None if the hinge is not laid out yet."""
        if node < 1 or node - 1 > self.laid:
            return None
        d = (station if station > 0 else 1.0) * self.link_length
        prev = self.direction_deg if node == 1 else self._theta[node - 1]
        r = math.radians(prev + angle_deg)
        bx, by = self._x[node - 1], self._y[node - 1]
        return (float(bx + d * math.cos(r)), float(by + d * math.sin(r)))

    def boundary_at(self, node: int, angle_deg: float, station: float = 0.0) -> bool:
        """Is :meth:`sense_point` over the target region (station 0 / 1: the tip sensor)."""
        p = self.sense_point(node, angle_deg, station)
        if p is None or self._target_fn is None:
            return False
        return self._target_fn(*p)

    @property
    def has_target(self) -> bool:
        return self._target_fn is not None

    def boundary_crossings(self, node: int, a0: float, a1: float, step_deg: float = 0.5
                           ) -> list[tuple[float, bool]]:
        """Where node's tip crosses the region's edge while its joint sweeps from a0 to a1.

        ``[(joint angle, inside after the crossing), ...]`` in sweep order (resolution
        ``step_deg``, then bisected to 1e-4 deg). Only the node's own tip is followed.
        """
        if self._target_fn is None or node < 1 or node > self.laid or a0 == a1:
            return []
        base = (self._x[node - 1], self._y[node - 1])
        prev = self.direction_deg if node == 1 else self._theta[node - 1]
        l = self.link_length

        def inside(angles):
            r = np.radians(prev + np.asarray(angles, float))
            xs = base[0] + l * np.cos(r)
            ys = base[1] + l * np.sin(r)
            if self._vec_target is not None:
                return np.asarray(self._vec_target(xs, ys), bool)
            return np.array([self._target_fn(x, y) for x, y in zip(xs, ys, strict=True)], bool)
        n = max(2, math.ceil(abs(a1 - a0) / step_deg) + 1)
        angs = np.linspace(a0, a1, n)
        ins = inside(angs)
        out = []
        for i in np.flatnonzero(ins[1:] != ins[:-1]):
            lo, hi, v_lo = float(angs[i]), float(angs[i + 1]), bool(ins[i])
            for _ in range(20):
                mid = 0.5 * (lo + hi)
                if bool(inside([mid])[0]) == v_lo:
                    lo = mid
                else:
                    hi = mid
            out.append((hi, not v_lo))
        return out

    def latch(self, node: int, vertex: int) -> None:
        self._latches[node] = vertex

    def unlatch(self, node: int) -> None:
        self._latches.pop(node, None)

    # -- export ---------------------------------------------------------------------------
    def positions(self) -> np.ndarray:
        """p0..p(laid) as an array (laid+1, 2) (a copy)."""
        m = self.laid + 1
        return np.column_stack([np.array(self._x[:m], float), np.array(self._y[:m], float)])

    def structure(self) -> Structure:
        return Structure(
            vertices=list(zip(self._x[: self.laid + 1], self._y[: self.laid + 1], strict=True)),
            angles_deg=self._angle[1: self.laid + 1],
            latches=sorted(self._latches.items()),
            laid=self.laid, faults=list(self.faults))

    def fk(self, angles_deg) -> np.ndarray:
        """Forward kinematics of a whole angle vector (nodes 1..m), vectorised: p0..pm."""
        a = np.asarray(angles_deg, float)
        th = np.radians(self.direction_deg + np.cumsum(a))
        steps = self.link_length * np.stack([np.cos(th), np.sin(th)], axis=-1)
        return np.vstack([np.asarray(self.p0)[None, :], self.p0 + np.cumsum(steps, axis=0)])


def turns_to_angles(turns) -> list[float]:
    """Plan turns (joints 1..N-1) -> joint angles of nodes 1..N in degrees (node 1: 0)."""
    return [0.0] + [60.0 * float(t) for t in turns]

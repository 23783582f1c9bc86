"""The judge: check a fold plan from its joint positions alone (never trusts the planner).

Input is any plan with at least ``link_length`` and ``vertices`` (world positions p0..pN);
everything else is derived here.  If the plan carries ``turns`` they must agree with the
vertices (the links fold from the turns).  Checks (see docs/verifier.md):

* ``lengths``      every link has length l (|len - l| <= tol * l);
* ``lattice``      every vertex lies on one triangle lattice of spacing l.  The lattice is
  inferred from the plan: angle = circular mean of the link directions modulo 60 degrees,
  origin p0 (then shifted by the mean snapping residual); every vertex is snapped to the
  nearest lattice vertex, the max deviation is reported;
* ``simple``       no lattice edge used twice, and links meet only at endpoints (on the lattice
  this follows from the former; off the lattice a segment intersection test is run);
* ``rigid_steps``  after every link at most ``max_nonrigid`` (1) vertex is nonrigid, by the
  strict incremental rule of docs/design.md: the first link's endpoints form the rigid body; a
  vertex becomes rigid when it has links to two rigid vertices not collinear with it (cascading
  through links between nonrigid vertices);
* ``rigid_final``  0 nonrigid vertices at the end;
* ``one_piece``    the link graph is connected (always, for a chain: every link joins two
  consecutive vertices; kept as a statement of the structure);
* ``coverage_in``  (shape given) no point of the shape farther than ``coverage`` (3) l from a link
  (shape sampled: boundary every l/4 and an interior grid of spacing l/2; exact point-segment
  distances);
* ``coverage_out`` (shape given) no link point farther than 3 l outside the shape (links sampled
  every l/4: the reported value is within l/8 of the true Hausdorff distance);
* ``holes``        (shape given) the number of holes of the structure equals the shape's.  A
  hole is a bounded face of the (planar) link graph that is not a lattice triangle and has a
  lattice vertex strictly inside it (so it is at least the hexagon around a missing vertex).
  Smaller unfilled faces (a rhombus with a missing diagonal, a run of triangles along a missing
  zig-zag edge) are *gaps*: counted and reported, not failed.  The number of non-triangle faces
  is computed twice, by Euler's formula (E - V + C - T) and by labelling the faces (their
  boundary walks on a dense grid of the bounding box, with Pick's theorem telling holes from
  gaps; or, for links that are not unit lattice edges or a huge box, the lattice triangles of
  the box labelled into faces), and the two must agree.

Figures: triangles (lattice triangles all of whose edges are links), links per triangle, pieces,
holes (also the hole count of the union of the filled triangles), max nonrigid count and the first
link where it is reached.  Everything is one pass or a few numpy passes: linear (plus sorting).

``structure_holes(lattice_vertices)`` is the hole count alone (pieces, holes, gaps, by the same
functions), from a lattice chain: for the planner, which checks its structure before returning.
It puts the chain's links straight into the dense grid (no sorting, no scipy): some 20 ms for
10^6 links.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .lattice import DIRECTION_OF, DIRECTIONS, LatticeFrame
from .plan import checked_chain, core_fields

__all__ = ["VerifyReport", "verify_plan", "verify_vertices", "infer_lattice", "rigidity_steps", "structure_holes"]

_DIR = np.array(DIRECTIONS, dtype=np.int64)


def _box(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) of the columns of the (n, 2) array ``a``, as a.min(axis=0), a.max(axis=0)
    (one column at a time: numpy reduces an (n, 2) array along axis 0 some 20 times slower)."""
    c0, c1 = a[:, 0], a[:, 1]
    return np.array([c0.min(), c1.min()]), np.array([c0.max(), c1.max()])


@dataclass
class VerifyReport:
    ok: bool = False
    n_links: int = 0
    link_length: float = 0.0
    checks: dict[str, bool] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    max_length_error: float = 0.0  # units of l
    lattice_deviation: float = 0.0  # units of l
    lattice: dict | None = None
    repeated_edges: int = 0
    first_repeated_link: int | None = None
    bad_contacts: int = 0  # link pairs meeting other than at a shared endpoint (off-lattice test)
    turns_consistent: bool | None = None
    max_nonrigid: int = 0
    max_nonrigid_link: int | None = None  # first link after which max_nonrigid is reached
    first_exceeded_link: int | None = None  # first link after which nonrigid > allowed
    final_nonrigid: int = 0
    vertices: int = 0
    edges: int = 0
    pieces: int = 0
    triangles: int = 0
    links_per_triangle: float | None = None
    holes: int | None = None  # bounded non-triangle faces holding a lattice vertex inside
    faces: int | None = None  # bounded non-triangle faces of the link graph (holes + gaps)
    gaps: int | None = None  # bounded non-triangle faces without a lattice vertex inside
    max_gap: int | None = None  # size of the largest gap, in lattice triangles
    faces_classified: bool = True  # False: bounding box too large, every face counted as a hole
    filled_holes: int | None = None  # holes of the union of filled triangles
    shape_holes: int | None = None
    coverage_in: float | None = None  # max distance shape point -> structure, units of l
    coverage_in_at: list | None = None
    coverage_out: float | None = None  # max distance of a link point outside the shape, units of l
    coverage_out_at: list | None = None
    coverage_bound: float = 3.0
    coverage_grid: float | None = None  # interior sampling grid used, units of l
    timings: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict:
        d = asdict(self)
        return json.loads(json.dumps(d, default=_jsonable))

    def summary(self) -> str:
        def mark(name):
            v = self.checks.get(name)
            return "skip" if v is None else ("ok  " if v else "FAIL")

        lines = [f"{'PASS' if self.ok else 'FAIL'}: {self.n_links} links, l = {self.link_length:.6g}"]
        lines.append(f"  [{mark('lengths')}] link lengths: max error {self.max_length_error:.2e} l")
        lines.append(f"  [{mark('lattice')}] on one triangle lattice: max deviation {self.lattice_deviation:.2e} l")
        rep = f", first at link {self.first_repeated_link}" if self.first_repeated_link else ""
        lines.append(
            f"  [{mark('simple')}] lattice edges used twice: {self.repeated_edges}{rep}; bad contacts: {self.bad_contacts}"
        )
        if self.turns_consistent is not None:
            lines.append(f"  [{mark('turns')}] turns agree with vertices")
        where = f" (first at link {self.max_nonrigid_link})" if self.max_nonrigid_link else ""
        exc = f"; exceeded first at link {self.first_exceeded_link}" if self.first_exceeded_link else ""
        lines.append(f"  [{mark('rigid_steps')}] max nonrigid vertices after a link: {self.max_nonrigid}{where}{exc}")
        lines.append(f"  [{mark('rigid_final')}] nonrigid vertices at the end: {self.final_nonrigid}")
        lines.append(f"  [{mark('one_piece')}] pieces: {self.pieces}")
        if self.coverage_in is not None:
            lines.append(
                f"  [{mark('coverage_in')}] max distance shape -> structure: {self.coverage_in:.3f} l (bound {self.coverage_bound:g} l)"
            )
            lines.append(
                f"  [{mark('coverage_out')}] max distance structure outside shape: {self.coverage_out:.3f} l (bound {self.coverage_bound:g} l)"
            )
        if self.holes is not None:
            sh = f" (shape: {self.shape_holes})" if self.shape_holes is not None else ""
            lines.append(
                f"  [{mark('holes')}] holes: {self.holes}{sh}; gaps (unfilled faces of <= 1 vertex spacing): "
                f"{self.gaps} (largest {self.max_gap} triangles); holes of the filled triangles: {self.filled_holes}"
            )
        lpt = f"{self.links_per_triangle:.3f}" if self.links_per_triangle else "-"
        lines.append(f"  triangles: {self.triangles}, links per triangle: {lpt}, vertices: {self.vertices}")
        for f in self.failures:
            lines.append(f"  - {f}")
        return "\n".join(lines)


def _jsonable(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x).__name__)


# ---------------------------------------------------------------------------------------------


def _plan_fields(plan: Any) -> tuple[float, np.ndarray, Any]:
    """(link_length, vertices, turns or None) from a Plan, a dict, or a (l, vertices) pair."""
    if isinstance(plan, tuple) and len(plan) == 2:
        return float(plan[0]), np.asarray(plan[1], dtype=float), None
    if hasattr(plan, "vertices") and hasattr(plan, "link_length"):
        return float(plan.link_length), np.asarray(plan.vertices, dtype=float), getattr(plan, "turns", None)
    l, V = core_fields(plan)
    return l, V, plan.get("turns")


def infer_lattice(l: float, V: np.ndarray) -> tuple[LatticeFrame, np.ndarray, np.ndarray, float]:
    """Infer the lattice from the plan: (frame, snapped integer vertices, snapped world, max dev).

    The frame is taken from the first link (origin p0, link 1 pointing "up", direction 0).
    If some vertex then deviates, a refit is tried (angle: circular mean of all link directions
    modulo 60 degrees; origin shifted by the mean snapping residual), and the frame with the
    smaller max deviation is kept, so rounding in hand-made plans is not blamed on link 1.
    """
    d = np.diff(V, axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    a0 = float(ang[0]) - math.pi / 2
    frame = LatticeFrame(l, math.degrees(a0), (float(V[0, 0]), float(V[0, 1])))
    iy, W, dev = _snap(frame, V)
    if len(V) > 2 and dev.max() > 1e-9 * l:
        z = np.exp(1j * 6.0 * (ang - a0 - math.pi / 2)).mean()
        da = math.atan2(z.imag, z.real) / 6.0 if abs(z) > 1e-9 else 0.0
        a1 = a0 + da
        f1 = LatticeFrame(l, math.degrees(a1), (float(V[0, 0]), float(V[0, 1])))
        iy1, W1, _ = _snap(f1, V)
        shift = (V - W1).mean(axis=0)
        f1 = LatticeFrame(l, math.degrees(a1), (float(V[0, 0] + shift[0]), float(V[0, 1] + shift[1])))
        iy1, W1, dev1 = _snap(f1, V)
        if dev1.max() < dev.max():
            frame, iy, W, dev = f1, iy1, W1, dev1
    return frame, iy, W, float(dev.max())


def _snap(frame: LatticeFrame, V: np.ndarray):
    """(integer (i, Y), their world positions, distances): V snapped to the nearest lattice vertex.

    Local coordinates as ``frame.world_to_local``; of the two lattice lines around a point
    (i = floor, floor + 1), the nearer row of the right parity on each, then the nearer of the
    two.  Operations in place, a few arrays of N numbers at a time (this runs on 10^6 vertices).
    """
    h = frame.h
    half = frame.link_length / 2.0
    a = math.radians(frame.angle_deg)
    c, s = math.cos(a), math.sin(a)
    x = V[:, 0] - frame.origin[0]
    y = V[:, 1] - frame.origin[1]
    fi = c * x + s * y
    fi /= h
    fY = -s * x
    fY += c * y
    fY /= half
    del x, y

    def candidate(i):
        par = np.mod(i, 2.0)
        Y = fY - par
        Y /= 2.0
        np.round(Y, out=Y)
        Y *= 2.0
        Y += par
        del par
        dx = i - fi
        dx *= h
        dy = Y - fY
        dy *= half
        np.hypot(dx, dy, out=dx)
        return Y, dx

    bi = np.floor(fi)
    bY, bd = candidate(bi)
    i2 = bi + 1.0
    Y2, d2 = candidate(i2)
    m = d2 < bd
    np.copyto(bi, i2, where=m)
    np.copyto(bY, Y2, where=m)
    np.copyto(bd, d2, where=m)
    del i2, Y2, d2, m, fi, fY
    iy = np.empty((len(V), 2), dtype=np.int64)
    iy[:, 0] = bi
    iy[:, 1] = bY
    del bi, bY
    W = frame.vertices_to_world(iy)
    return iy, W, bd


def rigidity_steps(
    ids: list[int] | np.ndarray,
    pos: np.ndarray,
    skip: np.ndarray | None = None,
    allowed: int = 1,
    lines: np.ndarray | None = None,
) -> dict:
    """Strict incremental rigidity along a chain of vertex ids (one pass).

    ``ids[k]`` is the vertex id of p_k, ``pos[id]`` its position, ``skip[k]`` marks link k+1 as
    adding no constraint (a repeated edge or a zero-length link).  Two links at a vertex are
    collinear when the cross product of their vectors is below 1e-6 of the product of their
    lengths; ``lines`` (optional, one integer per link) says the same exactly when it is known,
    e.g. the lattice direction mod 3 of unit lattice links: links are collinear iff their codes
    are equal.  Returns the nonrigid count after every link (``counts``, length N), the max, the
    first link reaching it, the first link where the count exceeds ``allowed``, the final count.
    """
    ids_a = np.asarray(ids, dtype=np.int64).reshape(-1)
    n_links = len(ids_a) - 1
    nv = int(ids_a.max()) + 1 if len(ids_a) else 0
    rigid = bytearray(nv)
    rigid_at = [0] * nv  # link (0-based) after which a vertex became rigid; 0: never or link 1
    first = [-1] * nv  # the link of the first rigid neighbour of a pending vertex
    padj: dict[int, list[tuple[int, int]]] = {}  # pending vertex -> [(pending neighbour, link)]
    if n_links >= 1:
        rigid[int(ids_a[0])] = rigid[int(ids_a[1])] = 1
    # links 2..N that add a constraint, as (link, a, b)
    act = np.arange(1, max(n_links, 1))
    if skip is not None:
        act = act[~np.asarray(skip, dtype=bool)[act]]
    act = act[ids_a[act] != ids_a[act + 1]]
    # per-link data as memoryviews / bytes: indexed like lists, 8 (1) bytes per link
    if lines is None:
        P = np.asarray(pos, dtype=float)[ids_a]
        vec = np.diff(P, axis=0)
        del P
        vx = memoryview(np.ascontiguousarray(vec[:, 0]))
        vy = memoryview(np.ascontiguousarray(vec[:, 1]))
        nrm = memoryview(np.hypot(vec[:, 0], vec[:, 1]))
        del vec
        eps = 1e-6

        def bends(f: int, k: int) -> bool:
            """Links f and k (at one vertex) are not collinear."""
            return abs(vx[f] * vy[k] - vy[f] * vx[k]) > eps * nrm[k] * nrm[f]
    else:
        line = np.asarray(lines).astype(np.uint8).tobytes()  # equal codes stay equal

        def bends(f: int, k: int) -> bool:
            return line[f] != line[k]

    def make_rigid(w: int, k: int) -> None:
        """w is rigid after link k; so, in cascade, are pending neighbours that now qualify."""
        stack = [w]
        while stack:
            x = stack.pop()
            if rigid[x]:
                continue
            rigid[x] = 1
            rigid_at[x] = k
            for y, e in padj.pop(x, ()):
                if not rigid[y]:
                    f = first[y]
                    if f < 0:
                        first[y] = e
                    elif bends(f, e):
                        stack.append(y)

    for c0 in range(0, len(act), 1 << 16):  # in pieces: Python ints for 2^16 links at a time
        sl = act[c0 : c0 + (1 << 16)]
        for k, a, b in zip(sl.tolist(), ids_a[sl].tolist(), ids_a[sl + 1].tolist()):
            if rigid[a]:
                if rigid[b]:
                    continue
                w = b
            elif rigid[b]:
                w = a
            else:
                padj.setdefault(a, []).append((b, k))
                padj.setdefault(b, []).append((a, k))
                continue
            f = first[w]
            if f < 0:
                first[w] = k
            elif bends(f, k):
                if w in padj:
                    make_rigid(w, k)
                else:
                    rigid[w] = 1
                    rigid_at[w] = k
    # nonrigid after link k+1: vertices first seen in p2..p(k+1), less those made rigid by then
    counts = np.zeros(max(n_links, 0), dtype=np.int64)
    if n_links >= 2:
        _, first_seen = np.unique(ids_a, return_index=True)
        new = np.zeros(n_links + 1, dtype=np.int64)
        new[first_seen[first_seen >= 2]] = 1
        made = np.bincount(np.asarray(rigid_at, dtype=np.int64), minlength=n_links)
        made[0] = 0
        counts[1:] = np.cumsum(new[2:]) - np.cumsum(made[1:n_links])
    mx = int(counts.max()) if n_links > 0 else 0
    mx_link = int(np.argmax(counts)) + 1 if mx > 0 else None
    over = np.flatnonzero(counts > allowed)
    return {
        "counts": counts,
        "max": mx,
        "max_link": mx_link,
        "first_exceeded": int(over[0]) + 1 if len(over) else None,
        "final": int(counts[-1]) if n_links > 0 else 0,
        "rigid": rigid,
    }


def verify_plan(plan: Any, shape=None, **kw) -> VerifyReport:
    """Verify a plan (Plan, plan JSON dict or (l, vertices)) optionally against a shape polygon."""
    l, V, turns = _plan_fields(plan)
    return verify_vertices(l, V, shape=shape, turns=turns, **kw)


def verify_vertices(
    l: float,
    V: np.ndarray,
    shape=None,
    *,
    turns=None,
    tol: float = 1e-6,
    max_nonrigid: int = 1,
    coverage: float = 3.0,
) -> VerifyReport:
    l, V = checked_chain(l, V)
    rep = VerifyReport(link_length=l, coverage_bound=coverage)
    t0 = time.perf_counter()
    N = len(V) - 1
    rep.n_links = N
    checks = rep.checks
    fails = rep.failures

    # 1. lengths
    d = np.diff(V, axis=0)
    lens = np.hypot(d[:, 0], d[:, 1])
    err = np.abs(lens - l) / l
    rep.max_length_error = float(err.max())
    checks["lengths"] = bool(rep.max_length_error <= tol)
    if not checks["lengths"]:
        k = int(np.argmax(err > tol))
        fails.append(f"link {k + 1} has length {lens[k]:.9g}, not l = {l:.9g}")
    del lens, err
    # (the turns are compared further down; the link vectors are not needed after that)
    ok_t = None if turns is None else _turns_agree(d, turns)
    del d

    # 2. lattice
    frame, iy, W, dev = infer_lattice(l, V)
    rep.lattice_deviation = dev / l
    rep.lattice = frame.to_json()
    checks["lattice"] = bool(rep.lattice_deviation <= tol)
    on_lattice = checks["lattice"]
    if not on_lattice:
        devs = np.hypot(*(V - W).T)
        k = int(np.argmax(devs > tol * l))
        fails.append(f"vertex p{k} is {devs[k] / l:.3g} l off the lattice inferred from the plan")
    rep.timings["lattice"] = time.perf_counter() - t0

    # vertex ids: snapped lattice vertices, or coordinates quantised at the tolerance
    if on_lattice:
        keys = iy
        P = W
    else:
        q = tol * l * 10.0
        keys = np.round(V / q).astype(np.int64)
        P = V
    uniq, inv = _vertex_ids(keys)
    nv = len(uniq)
    rep.vertices = nv
    pos = np.zeros((nv, 2))
    pos[inv] = P
    # every link a unit lattice edge (or of length 0, skipped): links at a vertex are collinear
    # iff of one lattice direction mod 3, as the cross product test would say (for rigidity)
    lines = _lattice_lines(iy) if on_lattice and checks["lengths"] else None
    del keys, P, W, iy

    a, b = inv[:-1], inv[1:]
    zero = a == b
    lo = np.minimum(a, b).astype(np.int64)
    hi = np.maximum(a, b).astype(np.int64)
    ekey = lo * nv + hi
    order = np.argsort(ekey, kind="stable")
    sk = ekey[order]
    is_first = np.empty(N, bool)
    firsts = np.ones(N, bool)
    firsts[1:] = sk[1:] != sk[:-1]
    is_first[order] = firsts
    repeat = ~is_first & ~zero
    ue = sk[firsts & ~zero[order]]  # the distinct edges (lo * nv + hi), sorted
    del lo, hi, ekey, order, sk, is_first, firsts
    rep.repeated_edges = int(repeat.sum())
    rep.first_repeated_link = int(np.argmax(repeat)) + 1 if rep.repeated_edges else None
    if rep.repeated_edges:
        k = rep.first_repeated_link
        fails.append(f"link {k} reuses the edge p{k - 1}-p{k} already laid by an earlier link")

    # links meeting other than at endpoints (general test; on the lattice implied by the above)
    if not on_lattice and N <= 200_000:
        rep.bad_contacts = _bad_contacts(V, tol * l)
        if rep.bad_contacts:
            fails.append(f"{rep.bad_contacts} pair(s) of links meet other than at a shared endpoint")
    checks["simple"] = rep.repeated_edges == 0 and rep.bad_contacts == 0 and not zero.any()
    rep.timings["edges"] = time.perf_counter() - t0

    # turns given by the plan must agree with the geometry
    if turns is not None:
        rep.turns_consistent = ok_t
        checks["turns"] = ok_t
        if not ok_t:
            fails.append("the plan's 'turns' do not match its vertices")

    # 3. rigidity
    rs = rigidity_steps(inv, pos, skip=repeat | zero, allowed=max_nonrigid, lines=lines)
    rep.max_nonrigid = rs["max"]
    rep.max_nonrigid_link = rs["max_link"]
    rep.first_exceeded_link = rs["first_exceeded"]
    rep.final_nonrigid = rs["final"]
    checks["rigid_steps"] = rep.first_exceeded_link is None
    checks["rigid_final"] = rep.final_nonrigid == 0
    if not checks["rigid_steps"]:
        fails.append(
            f"after link {rep.first_exceeded_link} {int(rs['counts'][rep.first_exceeded_link - 1])} vertices are nonrigid "
            f"(allowed {max_nonrigid})"
        )
    if not checks["rigid_final"]:
        fails.append(f"the final structure has {rep.final_nonrigid} nonrigid vertices")
    rep.timings["rigidity"] = time.perf_counter() - t0

    # 4. pieces, triangles, holes (on unique edges)
    eu, ev = ue // nv, ue % nv
    rep.edges = len(ue)
    # every link joins two consecutive vertices of the chain (a zero-length one joins a vertex to
    # itself), so the link graph of any chain is connected: one piece (no graph search needed)
    rep.pieces = 1
    checks["one_piece"] = rep.pieces == 1
    if rep.pieces != 1:
        fails.append(f"the structure falls into {rep.pieces} pieces")
    if on_lattice:
        tri, faces, rep.filled_holes, rep.holes, rep.gaps, rep.max_gap, n_faces = _faces(
            uniq, ue, eu, ev, nv, rep.pieces, N)
        rep.triangles, rep.faces = tri, faces
        rep.faces_classified = n_faces is not None
        if rep.faces_classified and n_faces != faces:  # two independent counts of the same faces
            fails.append(f"internal: face count {n_faces} != Euler count {faces}")
            checks["faces_consistent"] = False
        rep.links_per_triangle = N / tri if tri else None
    rep.timings["topology"] = time.perf_counter() - t0

    # 5. shape
    if shape is not None:
        rep.shape_holes = len(shape.interiors)
        cin, cin_at, cout, cout_at, grid = _coverage(shape, eu, ev, pos, l, coverage * l)
        rep.coverage_grid = grid / l
        rep.coverage_in, rep.coverage_in_at = cin / l, cin_at
        rep.coverage_out, rep.coverage_out_at = cout / l, cout_at
        checks["coverage_in"] = rep.coverage_in <= coverage
        checks["coverage_out"] = rep.coverage_out <= coverage
        if not checks["coverage_in"]:
            fails.append(f"shape point {np.round(cin_at, 4).tolist()} is {rep.coverage_in:.3f} l from the structure")
        if not checks["coverage_out"]:
            fails.append(f"link point {np.round(cout_at, 4).tolist()} is {rep.coverage_out:.3f} l outside the shape")
        if rep.holes is not None:
            checks["holes"] = rep.holes == rep.shape_holes and checks.get("faces_consistent", True)
            if not checks["holes"]:
                fails.append(f"the structure has {rep.holes} hole(s), the shape {rep.shape_holes}")
        rep.timings["coverage"] = time.perf_counter() - t0
    rep.ok = all(checks.values())
    rep.timings["total"] = time.perf_counter() - t0
    return rep


def _lattice_lines(iy: np.ndarray) -> np.ndarray | None:
    """Per link of a lattice chain: its direction mod 3 (0..2), -1 for a zero-length link; None
    if some link is not a lattice edge."""
    d = np.diff(iy, axis=0)
    code = np.full(len(d), -1, dtype=np.int8)
    for k, (di, dY) in enumerate(DIRECTIONS):
        code[(d[:, 0] == di) & (d[:, 1] == dY)] = k % 3
    if np.any((code < 0) & ((d[:, 0] != 0) | (d[:, 1] != 0))):
        return None
    return code


def _turns_agree(d: np.ndarray, turns) -> bool:
    try:
        t = np.asarray(turns, dtype=np.int64).reshape(-1)
    except (TypeError, ValueError):
        return False
    if len(t) != max(len(d) - 1, 0):
        return False
    if len(t) == 0:
        return True
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.diff(ang)
    turn = (turn + math.pi) % (2 * math.pi) - math.pi  # CCW positive in (-pi, pi]
    geo = np.round(turn / (math.pi / 3)).astype(np.int64)
    return bool(np.array_equal(geo, t))


def _components(nv: int, eu: np.ndarray, ev: np.ndarray) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if nv == 0:
        return 0
    g = coo_matrix((np.ones(len(eu), dtype=np.int8), (eu, ev)), shape=(nv, nv))
    n, _ = connected_components(g, directed=False)
    return int(n)


def _vertex_ids(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(uniq, inv): the distinct rows of the integer (n, 2) ``keys``, lexsorted, and the index
    of every row in them (by one flat key when the bounding box allows, as np.unique would)."""
    kmin, kmax = _box(keys)
    span = kmax - kmin + 1
    if float(span[0]) * float(span[1]) < 2**62:
        flat = (keys[:, 0] - kmin[0]) * span[1] + (keys[:, 1] - kmin[1])
        ukeys, inv = np.unique(flat, return_inverse=True)
        uniq = np.stack([ukeys // span[1] + kmin[0], ukeys % span[1] + kmin[1]], axis=1)
        del flat, ukeys
    else:
        uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


def _faces(uniq: np.ndarray, ue: np.ndarray, eu: np.ndarray, ev: np.ndarray, nv: int, pieces: int,
           n_links: int):
    """Section 4 on a lattice structure: (triangles, non-triangle bounded faces by Euler, holes
    of the filled triangles, holes, gaps, largest gap, faces by labelling or None).

    ``uniq`` the lexsorted lattice vertices, ``ue`` the distinct edges as lo * nv + hi (sorted),
    ``eu``, ``ev`` their ends.  The faces are labelled (holes and gaps told apart) unless the
    bounding box is far larger than the structure (a long diagonal shape): then conservatively
    every non-triangle face counts as a hole, gaps and largest gap None, labelled count None.

    A connected structure of unit links in a box of moderate size is counted on a dense grid
    (:func:`_grid_faces`: faces labelled by their boundary walks); any other by sorting and by
    labelling the box's triangles (:func:`_triangles_and_holes`, :func:`_classify_faces`).
    """
    lo, hi = _box(uniq)
    span = hi - lo + 5
    up = _grid_of_edges(uniq, eu, ev, n_links) if pieces == 1 else None
    if up is not None:
        return _grid_faces(up, n_links, lambda masks: span, filled=True)
    tri, faces, filled_holes = _triangles_and_holes(uniq, eu, ev, nv, pieces)
    if faces <= 0:
        return tri, faces, filled_holes, 0, 0, 0, faces
    if float(span[0]) * float(span[1]) > max(8e6, 40.0 * n_links):
        return tri, faces, filled_holes, faces, None, None, None
    n_faces, holes, gaps, max_gap = _classify_faces(uniq, ue, nv)
    return tri, faces, filled_holes, holes, gaps, max_gap, n_faces


def _turn60(iy: np.ndarray, times: int) -> np.ndarray:
    """Lattice vertices (i, Y) turned by 60 degrees ``times`` times, (i, Y) -> ((i + Y) / 2,
    (Y - 3i) / 2), which takes direction k to k + 1 (in place when ``times`` > 0)."""
    for _ in range(times):
        i, Y = iy[:, 0].copy(), iy[:, 1].copy()
        iy[:, 0] = i + Y
        iy[:, 0] //= 2
        Y -= 3 * i
        Y //= 2
        iy[:, 1] = Y
        del i, Y
    return iy


def structure_holes(lattice_vertices) -> tuple[int, int, int | None]:
    """(pieces, holes, gaps) of the structure laid by a lattice chain, as ``verify_plan`` counts
    them (section 4 of the verifier, the same functions), without lattice inference, rigidity or
    anything else: for the planner, whose walk keeps the chain on the lattice and rigid.

    ``lattice_vertices``: the chain's integer vertices (i, Y), an (N + 1, 2) array or a list of
    pairs, consecutive ones neighbours on the lattice (or equal: a zero-length link, skipped, as
    the verifier skips it); ValueError otherwise.  Even the choice the bounding box decides
    (faces not labelled when it is far larger than the structure: then every non-triangle face
    is a hole and gaps is None) is the verifier's: the box is taken in the frame the verifier
    infers from the plan (p0 at the origin, link 1 up).

    A chain's links join consecutive vertices, so its link graph is connected: pieces is 1.
    The links go straight from the chain into the dense grid of :func:`_grid_faces` (no sorting);
    a chain whose bounding box is too large for it is counted as the verifier does, by sorting.
    """
    iy = np.asarray(lattice_vertices, dtype=np.int64)
    if iy.ndim != 2 or iy.shape[1] != 2 or len(iy) < 2:
        raise ValueError("structure_holes: need an (N + 1, 2) chain of lattice vertices, N >= 1")
    n_links = len(iy) - 1
    grid = _grid_of_chain(iy, n_links)
    if grid is None:
        return _structure_holes_sorted(iy)
    up, code, (i0, Y0) = grid
    if (code == 7).any() or (iy[0, 0] - iy[0, 1]) % 2:
        raise ValueError("structure_holes: consecutive vertices must be neighbours on the lattice")
    turns = (6 - int(code[0])) % 6 if code[0] < 6 else 0  # to link 1 up (direction 0)
    del code

    def frame_span(masks):
        # the verifier's box: its (i, Y) are a linear image of ours, and a linear function on a
        # line i = const is monotone in Y, so its extremes are at the lowest and highest vertex
        # of some line: only those are turned
        present = masks != 0
        a = np.flatnonzero(present.any(axis=1))
        low = present[a].argmax(axis=1)
        high = present.shape[1] - 1 - present[a, ::-1].argmax(axis=1)
        ends = np.stack([np.r_[a, a] + i0, np.r_[low, high] + Y0], axis=1)
        lo, hi = _box(_turn60(ends, turns))
        return hi - lo + 5

    _, _, _, holes, gaps, _, _ = _grid_faces(up, n_links, frame_span, filled=False)
    return 1, holes, gaps


def _structure_holes_sorted(iy: np.ndarray) -> tuple[int, int, int | None]:
    """:func:`structure_holes` by the verifier's own steps: the chain moved to the verifier's
    frame, its vertices and edges sorted, then :func:`_faces` (for a very large bounding box)."""
    n_links = len(iy) - 1
    d = np.diff(iy, axis=0)
    adjacent = (np.abs(d[:, 0]) + np.abs(d[:, 1]) == 2) & (np.abs(d[:, 0]) <= 1)  # (0, +-2), (+-1, +-1)
    if not (adjacent | ((d[:, 0] == 0) & (d[:, 1] == 0))).all() or (iy[0, 0] - iy[0, 1]) % 2:
        raise ValueError("structure_holes: consecutive vertices must be neighbours on the lattice")
    # the verifier's frame: p0 at the origin, then turned until link 1 is direction 0
    k = DIRECTION_OF.get((int(d[0, 0]), int(d[0, 1])), 0)
    del d, adjacent
    iy = _turn60(iy - iy[0], (6 - k) % 6)
    uniq, inv = _vertex_ids(iy)
    nv = len(uniq)
    del iy
    a, b = inv[:-1], inv[1:]
    ekey = np.minimum(a, b) * nv + np.maximum(a, b)
    ue = np.sort(ekey[a != b])
    del a, b, ekey, inv
    ue = ue[np.r_[True, ue[1:] != ue[:-1]]] if len(ue) else ue  # the distinct edges (lo * nv + hi), sorted
    eu, ev = ue // nv, ue % nv
    _, _, _, holes, gaps, _, _ = _faces(uniq, ue, eu, ev, nv, 1, n_links)
    return 1, holes, gaps


def _triangles_and_holes(uniq: np.ndarray, eu: np.ndarray, ev: np.ndarray, nv: int, pieces: int):
    """Filled lattice triangles, non-triangle bounded faces, holes of the filled-triangle union.

    Every edge u-v (u < v) with its lattice direction c is the side of at most two triangles,
    with apex w = u + D[c + 1] or u + D[c - 1]; a triangle is filled when both u-w and v-w are
    links, and each filled one is seen from its three edges.
    """
    U = uniq[eu]
    dd = uniq[ev] - U
    # direction code of each edge u->v (-1: not a unit lattice edge)
    code = np.full(len(eu), -1, dtype=np.int64)
    for k, (di, dY) in enumerate(DIRECTIONS):
        code[(dd[:, 0] == di) & (dd[:, 1] == dY)] = k
    del dd
    lo = uniq.min(axis=0)
    nY = int(uniq[:, 1].max() - lo[1]) + 1
    n_cells = float(uniq[:, 0].max() - lo[0] + 1) * nY
    if len(code) and code.min() >= 0 and n_cells <= max(1 << 23, 16 * nv):
        tri_edges = _triangle_edges_dense(uniq, eu, ev, code, lo, nY, int(n_cells))
    else:
        tri_edges = _triangle_edges_sorted(uniq, eu, ev, U, code, nv)
    del U, code
    T = sum(int(t.sum()) for t in tri_edges) // 3
    E = len(eu)
    holes = E - nv + pieces - T
    # union of filled triangles as a 2-complex: holes = E_f - V_f - T + C_f
    if T == 0:
        return 0, holes, 0
    fe = tri_edges[0] | tri_edges[1]
    del tri_edges
    used = np.zeros(nv, bool)  # vertices of filled triangles (sorted, as np.unique would give)
    used[eu[fe]] = True
    used[ev[fe]] = True
    fv = np.flatnonzero(used)
    remap = -np.ones(nv, np.int64)
    remap[fv] = np.arange(len(fv))
    cf = _components(len(fv), remap[eu[fe]], remap[ev[fe]])
    filled_holes = int(fe.sum()) - len(fv) - T + cf
    return T, int(holes), int(filled_holes)


def _triangle_edges_dense(uniq, eu, ev, code, lo, nY: int, n_cells: int) -> list[np.ndarray]:
    """Per side s = +1, -1: whether edge u-v (direction c) has both other sides of the triangle
    u, v, u + D[c + s].  Unit lattice edges, bounding box of ``n_cells`` cells: one byte per
    cell, bit k set when the vertex there has a link in direction k.  v + D[c + 2s] is the apex
    (D[k] + D[k + 2] = D[k + 1] on the triangle lattice)."""
    cell = (uniq[:, 0] - lo[0]) * nY + (uniq[:, 1] - lo[1])
    cu, cv = cell[eu], cell[ev]
    del cell
    links = np.zeros(n_cells, np.uint8)
    for k in range(6):  # one link per vertex and direction (edges are distinct): no repeats
        m = code == k
        links[cu[m]] |= np.uint8(1 << k)
        links[cv[m]] |= np.uint8(1 << ((k + 3) % 6))
    lu, lv = links[cu], links[cv]
    del links, cu, cv
    out = []
    for s in (1, -1):
        t = (lu >> ((code + s) % 6).astype(np.uint8)) & (lv >> ((code + 2 * s) % 6).astype(np.uint8))
        out.append((t & 1).astype(bool))
    return out


def _triangle_edges_sorted(uniq, eu, ev, U, code, nv: int) -> list[np.ndarray]:
    """The same by binary search in sorted vertex and edge keys (any bounding box, any edges)."""
    OFF = 1 << 30
    vkey = (uniq[:, 0] + OFF) * (1 << 31) + (uniq[:, 1] + OFF)  # sorted since uniq is lexsorted
    ekeys = eu * nv + ev  # sorted unique

    def vid(i, Y):
        k = (i + OFF) * (1 << 31) + (Y + OFF)
        pos = np.searchsorted(vkey, k)
        pos = np.minimum(pos, len(vkey) - 1)
        return np.where(vkey[pos] == k, pos, -1)

    def has_edge(x, y):
        ok = (x >= 0) & (y >= 0)
        lo = np.minimum(x, y)
        hi = np.maximum(x, y)
        k = np.where(ok, lo * nv + hi, -1)
        pos = np.minimum(np.searchsorted(ekeys, k), len(ekeys) - 1)
        return ok & (ekeys[pos] == k)

    out = []
    for s in (1, -1):
        w = U + _DIR[(code + s) % 6]
        wid = vid(w[:, 0], w[:, 1])
        out.append(has_edge(eu, wid) & has_edge(ev, wid))
    return out


# ---------------------------------------------------------------------------------------------
# section 4 on a dense grid: the usual case (unit lattice links, a bounding box of moderate size)
#
# The links go into three boolean grids over the bounding box, one per lattice direction
# 0, 1, 2 (up, up-right, down-right); every count is then a few whole-grid numpy operations, and
# the faces that are not filled triangles are found as the boundary walks of the plane link
# graph (a permutation of the half-links along them), with their areas and lengths.  No sorting
# of the links, no graph library.  Exact for the link graph of a chain (one connected plane
# graph: distinct unit lattice edges meet only at lattice vertices):
#
# * Euler: a connected plane graph has V - E + F = 2, so E - V + 1 bounded faces; T of them are
#   the filled triangles (a lattice triangle whose three edges are links is a face: nothing lies
#   inside it), the others are the holes and gaps.
# * Each face of a connected plane graph has exactly one boundary walk: leave every vertex by the
#   first link clockwise from the one arrived by (the face on the left).  A bounded face is an
#   open disc, its walk runs counterclockwise and its shoelace area A > 0 is the number of lattice
#   triangles in it; the outer face's walk runs clockwise (A < 0).
# * Pick's theorem on the triangle lattice: a bounded face of A triangles whose walk has n links
#   holds I = (A - n) / 2 + 1 lattice vertices inside.  (The face is an open disc of I vertices,
#   e open lattice edges that are not links and A open triangles, so I - e + A = 1; counting
#   triangle sides, 3A = 2e + n.)  Every lattice vertex inside a face is a vertex without links,
#   so the face is a hole (it holds a lattice vertex) iff I > 0, else a gap: as the labelling of
#   the box's triangles (_classify_faces) decides, which remains for the other cases.

_DENSE_CELLS = 1 << 23  # dense grids up to max(this, 16 per link) cells (about 10 bytes a cell)
_LOWEST_BIT = np.array([0] + [(m & -m).bit_length() - 1 for m in range(1, 64)], dtype=np.int64)


def _dense_ok(nb: int, nY: int, n_links: int) -> bool:
    return nb * nY <= max(_DENSE_CELLS, 16 * n_links)


def _grid_offsets(nY: int) -> np.ndarray:
    """Per direction k: how far the flat index of a grid cell (a * nY + b) moves along it."""
    return np.array([di * nY + dY for di, dY in DIRECTIONS], dtype=np.int64)


def _step_codes(dc: np.ndarray, nY: int) -> np.ndarray:
    """Direction code 0..5 of each step between cells of a grid with rows of ``nY`` cells, from
    the difference ``dc`` of their flat indices; 6 for no step, 7 for anything else.

    Exact for two cells of the grid when the grid has two spare cells at each end of a row (so
    that |dY| <= nY - 5): dc = di * nY + dY then determines (di, dY) among the lattice steps,
    since the other solutions of dc = di' * nY + dY' have |dY'| >= nY - 2.
    """
    table = np.full(2 * nY + 5, 7, dtype=np.int8)
    table[_grid_offsets(nY) + nY + 2] = np.arange(6)
    table[nY + 2] = 6
    return np.take(table, dc + (nY + 2), mode="clip")  # out of the table: its ends, 7


def _shift(A: np.ndarray, di: int, dY: int) -> np.ndarray:
    """B with B[a, b] = A[a + di, b + dY], False (0) where that is outside A."""
    nb, nY = A.shape
    B = np.zeros_like(A)
    B[max(0, -di) : nb - max(0, di), max(0, -dY) : nY - max(0, dY)] = \
        A[max(0, di) : nb + min(0, di), max(0, dY) : nY + min(0, dY)]
    return B


def _grid_of_chain(iy: np.ndarray, n_links: int):
    """(up, code, origin): the links of the lattice chain ``iy`` in a dense grid, the code (0..5,
    6 for a zero-length link, 7 not a lattice step) of every link and the vertex of cell (0, 0);
    None if the box is too large.

    ``up`` is (3, nb, nY) bool: ``up[k, a, b]`` when the vertex (i0 + a, Y0 + b) has a link in
    direction k = 0, 1, 2 (each link is stored once, at the end from which it runs up, up-right or
    down-right; a link laid twice is one).  The box has one spare line at each side and two spare
    rows at each end, so every neighbour of a vertex is a cell of the grid: (i0, Y0) is
    (min i - 1, min Y - 2).
    """
    lo, hi = _box(iy)
    nb, nY = int(hi[0] - lo[0]) + 3, int(hi[1] - lo[1]) + 5
    if not _dense_ok(nb, nY, n_links):
        return None
    n = nb * nY
    cell = (iy[:, 0] - (lo[0] - 1)) * nY + (iy[:, 1] - (lo[1] - 2))
    code = _step_codes(np.diff(cell), nY)
    # where link t goes in the flat (4, n) grid: its layer k mod 3 at its tail, or at its head
    # (tail + offset) when it runs down, down-left or up-left; layer 3 takes zero-length links
    off = _grid_offsets(nY)
    to = np.array([0, n, 2 * n, 0 * n + off[3], n + off[4], 2 * n + off[5], 3 * n, 3 * n], dtype=np.int64)
    flat = np.zeros(4 * n, dtype=bool)
    flat[np.take(to, code) + cell[:-1]] = True
    return flat[: 3 * n].reshape(3, nb, nY), code, (int(lo[0]) - 1, int(lo[1]) - 2)


def _grid_of_edges(uniq: np.ndarray, eu: np.ndarray, ev: np.ndarray, n_links: int):
    """The ``up`` grid of :func:`_grid_of_chain` from the distinct edges ``eu`` < ``ev`` of the
    lexsorted vertices ``uniq``; None if some edge is not a unit lattice edge or the box is too
    large.  Cell (0, 0) is (min i - 1, min Y - 2), as there."""
    lo, hi = _box(uniq)
    nb, nY = int(hi[0] - lo[0]) + 3, int(hi[1] - lo[1]) + 5
    if len(eu) == 0 or not _dense_ok(nb, nY, n_links):
        return None
    n = nb * nY
    cell = (uniq[:, 0] - (lo[0] - 1)) * nY + (uniq[:, 1] - (lo[1] - 2))
    cu = cell[eu]
    code = _step_codes(cell[ev] - cu, nY)  # 0, 1 or 2 (u < v lexsorted) if a unit edge
    if code.max() > 2:
        return None
    flat = np.zeros(3 * n, dtype=bool)
    flat[code.astype(np.int64) * n + cu] = True
    return flat.reshape(3, nb, nY)


def _link_masks(up: np.ndarray) -> np.ndarray:
    """uint8 grid: bit k set where the vertex has a link in direction k (0..5)."""
    u8 = up.view(np.uint8)
    m = u8[0] | (u8[1] << 1) | (u8[2] << 2)
    m |= _shift(u8[0], 0, -2) << 3  # down: the up link of the vertex below
    m |= _shift(u8[1], -1, -1) << 4  # down-left: the up-right link of that neighbour
    m |= _shift(u8[2], -1, 1) << 5  # up-left: the down-right link of that neighbour
    return m


def _filled_triangles(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, L): R[v] when the triangle v, v + (0, 2), v + (1, 1) has all three edges links, L[v]
    for v, v + (1, 1), v + (1, -1).  Every lattice triangle is one of these at exactly one v."""
    U0, U1, U2 = up
    R = U0 & U1 & _shift(U2, 0, 2)
    L = U1 & U2 & _shift(U0, 1, -1)
    return R, L


def _face_walks(masks: np.ndarray, R: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A2, n) per boundary walk of a face that is not a filled triangle: twice its shoelace area
    in (i, Y) coordinates (= 2 x lattice triangles, > 0 for a bounded face, < 0 for the outer
    one) and its number of links.  Walks along half-links, the face on their left.

    The half-link v -> v + D[k] has on its left the triangle v, v + D[k], v + D[k - 1]; it is on
    such a walk iff that triangle is not filled.  The walk goes on from w = v + D[k] by w's first
    link clockwise from the way back (k + 3), i.e. the first of k + 4, k + 5, k, ... (k + 4 first:
    the left triangle; the next half-link's left triangle is not filled either, so the walks
    close among these half-links).  The walks are the cycles of this permutation, labelled by
    their smallest member with pointer doubling (log2 of the longest walk rounds).
    """
    nb, nY = masks.shape
    n = nb * nY
    left = (_shift(L, -1, 1), R, L, _shift(R, 0, -2), _shift(L, -1, -1), _shift(R, -1, -1))
    cells = [np.flatnonzero(((masks >> k) & 1).astype(bool) & ~left[k]) for k in range(6)]
    k = np.repeat(np.arange(6, dtype=np.int64), [len(c) for c in cells])
    cell = np.concatenate(cells)
    del cells, left
    key = k * n + cell  # sorted: by direction, then by cell
    w = cell + _grid_offsets(nY)[k]
    s = (k + 4) % 6
    mw = masks.reshape(-1)[w].astype(np.int64)
    j = (s + _LOWEST_BIT[((mw >> s) | (mw << (6 - s))) & 63]) % 6
    nxt = np.searchsorted(key, j * n + w)
    assert np.array_equal(key[nxt], j * n + w), "internal: face walk left the half-links"
    del mw, j, s
    lab = np.arange(len(key))
    p = nxt
    while True:
        new = np.minimum(lab, lab[p])
        if np.array_equal(new, lab):  # the same min over twice the span: every walk's min
            break
        lab, p = new, p[p]
    D = _DIR[k]
    cross = (cell // nY) * D[:, 1] - D[:, 0] * (cell % nY)  # x_v y_w - x_w y_v, w = v + D[k]
    roots = np.flatnonzero(lab == np.arange(len(lab)))
    A2 = np.bincount(lab, weights=cross, minlength=len(lab))[roots].astype(np.int64)  # exact: small integers
    length = np.bincount(lab, minlength=len(lab))[roots]
    return A2, length


def _grid_faces(up: np.ndarray, n_links: int, frame_span, filled: bool):
    """Section 4 from the ``up`` grid of a connected lattice structure: the tuple of
    :func:`_faces`, by Euler's formula and the boundary walks (see above).

    ``frame_span(masks)``: the bounding box (+ 5) in the verifier's frame, for the decision not
    to tell holes from gaps when it is far larger than the structure (as _faces makes it).
    ``filled``: also the holes of the union of the filled triangles (else None).
    """
    masks = _link_masks(up)
    R, L = _filled_triangles(up)
    T = int(np.count_nonzero(R)) + int(np.count_nonzero(L))
    E = int(np.count_nonzero(up))
    V = max(int(np.count_nonzero(masks)), 1)  # no links: the chain stays at one vertex
    faces = E - V + 1 - T
    filled_holes = _filled_holes(R, L, T) if filled else None
    if faces <= 0:
        return T, faces, filled_holes, 0, 0, 0, faces
    span = frame_span(masks)
    if float(span[0]) * float(span[1]) > max(8e6, 40.0 * n_links):
        return T, faces, filled_holes, faces, None, None, None
    A2, length = _face_walks(masks, R, L)
    bounded = A2 > 0
    inside4 = A2 - 2 * length + 4  # 4 x the lattice vertices inside (Pick), for bounded faces
    holes = bounded & (inside4 > 0)
    gaps = bounded & (inside4 == 0)
    max_gap = int(A2[gaps].max()) // 2 if gaps.any() else 0
    return T, faces, filled_holes, int(holes.sum()), int(gaps.sum()), max_gap, int(bounded.sum())


def _filled_holes(R: np.ndarray, L: np.ndarray, T: int) -> int:
    """Holes of the union of the filled triangles, E_f - V_f - T + C_f (its edges, vertices,
    triangles and pieces), with C_f from its boundary walks: a plane graph of C pieces has
    W = F + C - 1 boundary walks (one per face and piece it borders), so with Euler's
    V - E + F = 1 + C, C = (V - E + W) / 2; W = T + the walks of its non-triangle faces, so the
    holes are (E_f - V_f - T + those walks) / 2."""
    if T == 0:
        return 0
    up_f = np.stack([R | _shift(L, -1, 1), R | L, L | _shift(R, 0, -2)])  # the sides of filled triangles
    masks_f = _link_masks(up_f)
    E_f = int(np.count_nonzero(up_f))
    V_f = int(np.count_nonzero(masks_f))
    del up_f
    walks = len(_face_walks(masks_f, R, L)[0])
    return (E_f - V_f - T + walks) // 2


def _bad_contacts(V: np.ndarray, eps: float) -> int:
    """Pairs of links that touch other than at a shared endpoint (general position test)."""
    import shapely

    A, B = V[:-1], V[1:]
    segs = shapely.linestrings(np.stack([A, B], axis=1))
    tree = shapely.STRtree(segs)
    i, j = tree.query(segs, predicate="intersects")
    m = i < j
    i, j = i[m], j[m]
    if len(i) == 0:
        return 0

    def close(p, q):
        return np.hypot(*(p - q).T) <= eps

    share = (
        close(A[i], A[j]) | close(A[i], B[j]) | close(B[i], A[j]) | close(B[i], B[j])
    )
    di = B[i] - A[i]
    dj = B[j] - A[j]
    cross = di[:, 0] * dj[:, 1] - di[:, 1] * dj[:, 0]
    collinear = np.abs(cross) <= 1e-9 * np.hypot(*di.T) * np.hypot(*dj.T)
    # two links sharing an endpoint are fine unless they overlap (collinear, same side)
    overlap = np.zeros(len(i), bool)
    if collinear.any():
        inter = shapely.intersection(segs[i[collinear]], segs[j[collinear]])
        overlap[np.flatnonzero(collinear)] = shapely.length(inter) > eps
    # sharing an endpoint and touching only there
    only_end = share & ~overlap
    if only_end.any():
        # a shared endpoint plus a second contact (e.g. the far end on the other link) is bad too
        inter = shapely.intersection(segs[i[only_end]], segs[j[only_end]])
        npts = shapely.get_num_geometries(inter)
        kinds = shapely.get_type_id(inter)
        single = (kinds == 0) | ((kinds == 4) & (npts == 1))
        only_end[np.flatnonzero(only_end)] = single
    return int((~only_end).sum())


def _point_segment_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|p - q|, q the point of the segment a-b nearest to p (arrays of [x, y]), coordinate by
    coordinate: the same numbers as ``norm(p - (a + t (b - a)))`` with t clipped to [0, 1]."""
    ax, ay = a[..., 0], a[..., 1]
    abx = b[..., 0] - ax
    aby = b[..., 1] - ay
    t = (p[..., 0] - ax) * abx + (p[..., 1] - ay) * aby
    t /= np.maximum(abx * abx + aby * aby, 1e-300)
    np.clip(t, 0.0, 1.0, out=t)
    dx = p[..., 0] - (ax + t * abx)
    dy = p[..., 1] - (ay + t * aby)
    dx *= dx
    dy *= dy
    dx += dy
    return np.sqrt(dx, out=dx)


def _dist_to_segments(pts: np.ndarray, A: np.ndarray, B: np.ndarray, l: float, bound: float) -> np.ndarray:
    """Distance from points to the union of segments of length <= l (cKDTree on midpoints).

    Per point, the distance to the nearest of the segments with the 4 nearest midpoints,
    refined by a ball search where a farther one could be nearer and that distance is above
    ``bound``; so never below the true distance, and above it (rarely: about 1 point in 10^4 on
    random chains) when a segment beyond those 4 is nearer and the distance is within the bound.
    Points farther than bound + l from every midpoint get bound + l/2 (a sample of them
    max(distance to the nearest midpoint - l/2, bound + l/2)), below their true distance.  Used
    for the coverage only when the exact maximum (``_farthest_from_links``) is beyond the bound.
    """
    from scipy.spatial import cKDTree

    M = (A + B) / 2
    tree = cKDTree(M)
    k = min(4, len(M))
    out = np.empty(len(pts))
    CH = 200_000
    for s0 in range(0, len(pts), CH):
        P = pts[s0 : s0 + CH]
        # search only up to the bound (far points are expensive for a kd-tree and fail anyway)
        dm, im = tree.query(P, k=k, distance_upper_bound=bound + l)
        if k == 1:
            dm, im = dm[:, None], im[:, None]
        far = ~np.isfinite(dm[:, 0])
        im = np.where(np.isfinite(dm), im, im[:, :1].clip(max=len(M) - 1))
        im = np.minimum(im, len(M) - 1)
        dist = np.full(len(P), np.inf)
        for c in range(k):
            dist = np.minimum(dist, _point_segment_dist(P, A[im[:, c]], B[im[:, c]]))
        if far.any():
            # farther than bound + l/2 for sure: report a few of them exactly-ish, the rest as the bound
            fi = np.flatnonzero(far)
            sub = fi[:: max(1, len(fi) // 256)]
            d1, i1 = tree.query(P[sub], k=1)
            dist[fi] = bound + l / 2
            dist[sub] = np.maximum(d1 - l / 2, bound + l / 2)
        dm = np.where(np.isfinite(dm), dm, np.inf)
        # a segment beyond the k nearest midpoints is >= dm[:, -1] - l/2 away; refine only where
        # that could matter for the bound
        unsure = np.flatnonzero((dist > dm[:, -1] - l / 2) & (dist > bound) & (dm[:, 0] - l / 2 <= bound))
        if k < len(M) and len(unsure):
            cands = tree.query_ball_point(P[unsure], dist[unsure] + l / 2 + 1e-12)
            for n, cand in zip(unsure, cands):
                cand = np.asarray(cand, dtype=np.int64)
                if len(cand):
                    q = np.repeat(P[n][None, :], len(cand), 0)
                    dist[n] = min(dist[n], float(_point_segment_dist(q, A[cand], B[cand]).min()))
        out[s0 : s0 + CH] = dist
    return out


def _farthest_from_links(pts: np.ndarray, eu: np.ndarray, ev: np.ndarray, pos: np.ndarray,
                         A: np.ndarray, B: np.ndarray, l: float, bound: float) -> tuple[float, int] | None:
    """(d, i): the largest distance d from a point of ``pts`` to the union of the links
    A[k]-B[k] = pos[eu[k]]-pos[ev[k]] (exact point-segment distances) and the first point i at
    that distance, as ``np.argmax`` over every point's distance would give; None when
    d > ``bound`` (or there are no links).

    Only the maximum is wanted, so most points need no segment distance.  With h half the
    longest link, a point's distance to the links is at most its distance to any link end, and
    at least dv - h with dv the distance to the nearest end (every point of a link is within h
    of one of its ends).  So, with L a lower bound of d (it only grows):

    0. a cheap upper bound per point: the distance to some link end in its cell of a grid of
       side 2h (one end kept per cell; none: infinite); the points with the 4096 largest and
       4096 others evenly spread go first, the rest afterwards and only if their bound reaches
       the L found by then;
    1. dv (k-d tree of the link ends, k = 1); a point farther than bound + h from every end is
       farther than bound from the links: None;
    2. L >= max(dv) - h; only points with dv >= L can reach d;
    3. u = the distance to the links at the nearest end: an upper bound of the point's
       distance (nearly always equal to it), only points with u >= L go on;
    4. the exact distance (over every link with an end within u + h of the point: the nearest
       link's closest point is within u, its nearer end within h more), for the 64, 256, ...
       largest u of the points left, raising L to the largest found, until no point left has
       u >= L (or u >= the best found: the exact distance is at most u, the same numbers).

    Steps 1-4 run on 2^17 points at a time, so L rises early and little is kept.  Every
    comparison with L has a slack of 1e-9 l, so rounding cannot drop a point that reaches d.
    When nearly every point is near the links (a shape the structure covers tightly) little is
    pruned: the cost is then that of a k-d query and a few segment distances per point, as for
    the per-point search (``_dist_to_segments``).
    """
    from scipy.spatial import cKDTree

    n_links, nv, n_pts = len(eu), len(pos), len(pts)
    if n_links == 0 or n_pts == 0:
        return None
    h = 0.5 * float(np.hypot(B[:, 0] - A[:, 0], B[:, 1] - A[:, 1]).max())
    eps = 1e-9 * max(l, h)
    end = np.zeros(nv, bool)
    end[eu] = True
    end[ev] = True
    vid = np.flatnonzero(end)  # the link ends
    del end
    tree = cKDTree(pos[vid], balanced_tree=False, compact_nodes=False)

    csr: list = []  # the links at every vertex, once many vertices are asked for

    def links_at(verts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inc, first, count): the links at verts[j] are inc[first[j] : first[j] + count[j]]."""
        if csr or 16 * len(verts) > n_links:
            if not csr:
                ends = np.concatenate([eu, ev])
                start = np.zeros(nv + 1, np.int64)
                np.cumsum(np.bincount(ends, minlength=nv), out=start[1:])
                csr.append((start, np.argsort(ends, kind="stable") % n_links))
                del ends
            start, inc = csr[0]
            return inc, start[verts], start[verts + 1] - start[verts]
        mark = np.zeros(nv, bool)
        mark[verts] = True
        near = np.flatnonzero(mark[eu] | mark[ev])  # the links at any of them
        ends = np.concatenate([eu[near], ev[near]])
        o = np.argsort(ends, kind="stable")
        ends = ends[o]
        first = np.searchsorted(ends, verts)
        return np.concatenate([near, near])[o], first, np.searchsorted(ends, verts, side="right") - first

    table: list = []  # per vertex its links, padded with its first link (once many are asked for)

    def dist_at(P: np.ndarray, verts: np.ndarray) -> np.ndarray:
        """Per point P[j], the min distance to the links at the vertex verts[j]."""
        if not table and 16 * len(verts) <= n_links:
            return min_dist(P, np.arange(len(P)), verts)
        if not table:
            inc, start, c = links_at(np.arange(nv))
            D = max(int(c.max()), 1)
            if D > 12:  # (not on a lattice: up to 6)
                return min_dist(P, np.arange(len(P)), verts)
            first = inc[np.minimum(start, len(inc) - 1)].astype(np.int32 if n_links < 2**31 else np.int64)
            T = np.repeat(first[:, None], D, axis=1)
            for j in range(1, D):
                m = c > j
                T[m, j] = inc[start[m] + j]
            table.append(T)
        T = table[0][verts]
        d = _point_segment_dist(P, A[T[:, 0]], B[T[:, 0]])
        for j in range(1, T.shape[1]):
            np.minimum(d, _point_segment_dist(P, A[T[:, j]], B[T[:, j]]), out=d)
        return d

    def min_dist(P: np.ndarray, owner: np.ndarray, verts: np.ndarray) -> np.ndarray:
        """Per point of P, the min distance to the links at its vertices ``verts[owner == j]``
        (owner sorted, every point owning at least one vertex)."""
        inc, first, c = links_at(verts)
        own = np.repeat(owner, c)
        links = inc[np.repeat(first - (np.cumsum(c) - c), c) + np.arange(int(c.sum()))]
        d = _point_segment_dist(P[own], A[links], B[links])
        return np.minimum.reduceat(d, np.flatnonzero(np.r_[True, own[1:] != own[:-1]]))

    L, best, best_i = -math.inf, -math.inf, -1  # lower bound of d; the best exact so far

    def exact(idx: np.ndarray, iv: np.ndarray, u: np.ndarray) -> None:
        """Step 4 on points idx (nearest ends iv, bounds u): the ones that can still reach L or
        tie the best, the largest u first (a point's exact distance is at most its u: the same
        numbers over more links)."""
        nonlocal L, best, best_i
        size = 64
        while True:
            left = np.flatnonzero(u >= max(L - eps, best))
            if not len(left):
                return
            if len(left) > size:
                left = left[np.argpartition(-u[left], size)[:size]]
            P = pts[idx[left]]
            balls = tree.query_ball_point(P, u[left] + h + eps)
            cnt = np.fromiter((len(b) for b in balls), np.int64, len(balls))
            flat = np.fromiter((j for b in balls for j in b), np.int64, int(cnt.sum()))
            # with the nearest end (its links gave u; the ball holds it but for rounding)
            owner = np.concatenate([np.repeat(np.arange(len(P)), cnt), np.arange(len(P))])
            verts = np.concatenate([vid[flat], iv[left]])
            o = np.argsort(owner, kind="stable")
            d = min_dist(P, owner[o], verts[o])
            dm = float(d.max())
            if dm >= best:
                i = int(idx[left][d == dm].min())
                best_i = i if dm > best else min(best_i, i)
                best = dm
            L = max(L, best)
            u[left] = -math.inf  # done
            size *= 4

    def scan(sel: np.ndarray) -> bool:
        """Steps 1-4 on the points where ``sel`` (a mask) is set, a piece at a time; False: one
        of them is beyond the bound."""
        nonlocal L
        CH = 1 << 17
        for s0 in range(0, n_pts, CH):
            idx = s0 + np.flatnonzero(sel[s0 : s0 + CH])
            if not len(idx):
                continue
            dv, iv = tree.query(pts[idx], k=1, distance_upper_bound=bound + h + eps)
            if not np.isfinite(dv).all():
                return False
            L = max(L, float(dv.max()) - h)
            keep = np.flatnonzero(dv >= L - eps)
            idx, iv = idx[keep], vid[iv[keep]]
            del dv, keep
            if not len(idx):
                continue
            u = dist_at(pts[idx], iv)
            keep = np.flatnonzero(u >= max(L - eps, best))
            exact(idx[keep], iv[keep], u[keep])
        return True

    # 0. the cheap bound: one link end per grid cell (no grid if it would be too large)
    ub = np.full(n_pts, np.inf)
    c = 2.0 * h
    x, y = pts[:, 0], pts[:, 1]
    x0, y0 = float(x.min()) - c, float(y.min()) - c
    if c > 0:
        nx = int((float(x.max()) - x0) // c) + 2
        ny = int((float(y.max()) - y0) // c) + 2
    if c > 0 and nx * ny <= 2 * n_pts + (1 << 20):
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
        del rep
    K = 4096
    theta = -math.inf if n_pts <= K else float(np.partition(ub, n_pts - K)[n_pts - K])
    first = ub >= theta
    first[:: max(1, n_pts // K)] = True  # and a sample of all, for a good L early
    if not scan(first):
        return None
    np.logical_not(first, out=first)
    first &= ub >= L - eps
    del ub
    if not scan(first):  # the rest
        return None
    del first
    if best > bound or best_i < 0:  # (best_i < 0: never, but for rounding beyond the slack)
        return None
    return best, best_i


def _interior_grid(shape, g: float) -> np.ndarray:
    """Points of the grid (x0 + g/2 + m g, y0 + g/2 + n g) strictly inside the shape (scanlines)."""
    minx, miny, maxx, maxy = shape.bounds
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


def _coverage(shape, eu, ev, pos, l: float, bound: float):
    import shapely
    from scipy.spatial import cKDTree

    from .feature_size import sample_boundary

    A, B = pos[eu], pos[ev]
    n_edges = len(eu)
    # shape -> structure: boundary every l/4, interior grid at l/2 (coarser for huge plans, so
    # that the grid has at most about 2 points per link)
    bs = sample_boundary(shape, l / 4)
    g = max(l / 2, math.sqrt(shape.area / max(1.0, 2.0 * n_edges)))
    pts = np.concatenate([bs.points, _interior_grid(shape, g)])
    far = _farthest_from_links(pts, eu, ev, pos, A, B, l, bound)
    if far is None:  # beyond the bound (the check fails): every point's distance, as before
        din = _dist_to_segments(pts, A, B, l, bound)
        i = int(np.argmax(din))
        far = float(din[i]), i
    cin, cin_at = far[0], pts[far[1]].tolist()
    # structure -> shape: links within l of the boundary (or outside), sampled every l/4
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
    if outside.any():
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
        cout, cout_at = float(dd[j]), So[j].tolist()
    else:
        cout, cout_at = 0.0, None
    return cin, cin_at, cout, cout_at, g


def _classify_faces(uniq: np.ndarray, ue: np.ndarray, nv: int):
    """Label the lattice triangles of the bounding box into faces of the link graph.

    Returns (bounded non-triangle faces, holes, gaps, largest gap in triangles).  The cell
    (b, Y) of the box holds one triangle: ``R(b, Y)`` = (b, Y), (b, Y+2), (b+1, Y+1) when
    b = Y (mod 2), else ``L(b, Y)`` = (b+1, Y), (b+1, Y+2), (b, Y+1).  Two triangles sharing an
    edge are in one face unless that edge is a link.  Dense grids: vertex presence and, per
    vertex, its links in directions 0 (up), 1 (up-right), 2 (down-right).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    i0, Y0 = (uniq.min(axis=0) - 3).tolist()
    i1, Y1 = (uniq.max(axis=0) + 3).tolist()
    nb, nY = i1 - i0 + 1, Y1 - Y0 + 1
    present = np.zeros((nb, nY), bool)
    present[uniq[:, 0] - i0, uniq[:, 1] - Y0] = True
    eu, ev = ue // nv, ue % nv
    P, Q = uniq[eu], uniq[ev]
    del eu, ev
    swap = (Q[:, 0] < P[:, 0]) | ((Q[:, 0] == P[:, 0]) & (Q[:, 1] < P[:, 1]))
    if swap.any():  # (never: ids are ranks of lexsorted vertices and u < v)
        P, Q = np.where(swap[:, None], Q, P), np.where(swap[:, None], P, Q)
    d = Q - P  # (0, 2), (1, 1) or (1, -1)
    del Q, swap
    E = np.zeros((3, nb, nY), bool)
    code = np.where(d[:, 0] == 0, 0, np.where(d[:, 1] > 0, 1, 2))
    del d
    E[code, P[:, 0] - i0, P[:, 1] - Y0] = True
    del P, code
    E0, E1, E2 = E

    # the cells (b, Y), b < nb - 1, Y < nY - 2, as grids (b down, Y across), so that every
    # (b + db, Y + dY) lookup below is a slice; graph nodes numbered b * (nY - 2) + Y
    mb, mY = nb - 1, nY - 2
    b_ = np.arange(mb)[:, None]
    Y_ = np.arange(mY)[None, :]
    isR = ((b_ + i0) - (Y_ + Y0)) % 2 == 0
    n_nodes = mb * mY
    idx = np.int32 if n_nodes < 2**31 - 1 else np.int64
    node = np.arange(n_nodes, dtype=idx).reshape(mb, mY)
    src, dst = [], []
    # R(b,Y) -- L(b, Y-1) across (b,Y)-(b+1,Y+1): E1[b, Y]
    m = isR & (Y_ >= 1) & ~E1[:mb, :mY]
    src.append(node[m]); dst.append(node[m] - 1)
    # R(b,Y) -- L(b, Y+1) across (b,Y+2)-(b+1,Y+1): E2[b, Y+2]
    m = isR & (Y_ + 1 < mY) & ~E2[:mb, 2:]
    src.append(node[m]); dst.append(node[m] + 1)
    # R(b,Y) -- L(b-1, Y) across the vertical (b,Y)-(b,Y+2): E0[b, Y]
    m = isR & (b_ >= 1) & ~E0[:mb, :mY]
    src.append(node[m]); dst.append(node[m] - mY)
    del node, m
    src = np.concatenate(src)
    dst = np.concatenate(dst)
    A = coo_matrix((np.ones(len(src), np.int8), (src, dst)), shape=(n_nodes, n_nodes))
    del src, dst
    n, lab = connected_components(A, directed=False)
    del A
    lab = lab.reshape(mb, mY)
    border = (b_ == 0) | (b_ == nb - 2) | (Y_ <= 1) | (Y_ >= nY - 4)
    outer = np.zeros(n, bool)
    outer[lab[border]] = True
    # filled triangles and triangles with a vertex that is not in the structure
    filledR = E0[:mb, :mY] & E1[:mb, :mY] & E2[:mb, 2:]
    filledL = E0[1:, :mY] & E2[:mb, 1 : mY + 1] & E1[:mb, 1 : mY + 1]
    filled = np.where(isR, filledR, filledL)
    del filledR, filledL, E, E0, E1, E2
    freeR = ~present[:mb, :mY] | ~present[:mb, 2:] | ~present[1:, 1 : mY + 1]
    freeL = ~present[1:, :mY] | ~present[1:, 2:] | ~present[:mb, 1 : mY + 1]
    free = np.where(isR, freeR, freeL)
    del freeR, freeL
    size = np.bincount(lab.ravel(), minlength=n)
    face_filled = np.zeros(n, bool)
    face_filled[lab[filled]] = True  # a filled triangle is a face of its own
    bounded = ~outer & ~face_filled & (size > 0)
    has_free = np.zeros(n, bool)
    has_free[lab[free]] = True
    holes = bounded & has_free
    gaps = bounded & ~has_free
    max_gap = int(size[gaps].max()) if gaps.any() else 0
    return int(bounded.sum()), int(holes.sum()), int(gaps.sum()), max_gap

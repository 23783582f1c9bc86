"""``verify_plan``: the verifier's sections in order, each filling its part of the report.

1. lengths; 2. the lattice (and the vertex ids); the edges (no lattice edge twice, contacts off
the lattice) and the turns; 3. rigidity after every link; 4. triangles, faces, holes and gaps;
5. with a shape, coverage both ways and the hole count.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..plan import checked_chain, core_fields
from .coverage import _coverage
from .edges import _bad_contacts
from .faces import _faces
from .lattice import _lattice_lines, _turns_agree, _vertex_ids, infer_lattice
from .report import VerifyReport
from .rigidity import rigidity_steps

__all__ = ["verify_plan", "verify_vertices"]

_CONTACTS_MAX_LINKS = 200_000  # the off-lattice segment test runs up to this many links


@dataclass
class _Structure:
    """What section 2 leaves for the others: vertex ids of p0..pN (``inv``) into ``uniq`` (the
    distinct keys, lexsorted) with positions ``pos``; ``lines``: per link its lattice direction
    mod 3 when every link is a unit lattice edge (collinearity, for rigidity), else None."""

    on_lattice: bool
    uniq: np.ndarray
    inv: np.ndarray
    pos: np.ndarray
    lines: np.ndarray | None


def _plan_fields(plan: Any) -> tuple[float, np.ndarray, Any]:
    """(link_length, vertices, turns or None) from a Plan, a dict, or a (l, vertices) pair."""
    if isinstance(plan, tuple) and len(plan) == 2:
        return float(plan[0]), np.asarray(plan[1], dtype=float), None
    if hasattr(plan, "vertices") and hasattr(plan, "link_length"):
        V = np.asarray(plan.vertices, dtype=float)
        return float(plan.link_length), V, getattr(plan, "turns", None)
    l, V = core_fields(plan)
    return l, V, plan.get("turns")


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
    """Every check of docs/verifier.md on the joints ``V`` (p0..pN) of links of length ``l``."""
    l, V = checked_chain(l, V)
    rep = VerifyReport(link_length=l, coverage_bound=coverage, n_links=len(V) - 1)
    t0 = time.perf_counter()
    d = np.diff(V, axis=0)
    _check_lengths(rep, d, l, tol)
    ok_t = turns is None or _turns_agree(d, turns)  # compared with the edges, below
    del d
    st = _check_lattice(rep, V, l, tol)
    rep.timings["lattice"] = time.perf_counter() - t0
    repeat, zero, ue = _check_edges(rep, V, st, l, tol)
    rep.timings["edges"] = time.perf_counter() - t0
    if turns is not None:  # turns given by the plan must agree with the geometry
        rep.turns_consistent = rep.checks["turns"] = ok_t
        if not ok_t:
            rep.failures.append("the plan's 'turns' do not match its vertices")
    _check_rigidity(rep, st, repeat | zero, max_nonrigid)
    rep.timings["rigidity"] = time.perf_counter() - t0
    nv = len(st.uniq)
    eu, ev = ue // nv, ue % nv
    rep.edges = len(ue)
    if st.on_lattice:
        _check_faces(rep, st, ue, eu, ev)
    rep.timings["topology"] = time.perf_counter() - t0
    if shape is not None:
        _check_shape(rep, shape, eu, ev, st.pos, l, coverage)
        rep.timings["coverage"] = time.perf_counter() - t0
    rep.ok = all(rep.checks.values())
    rep.timings["total"] = time.perf_counter() - t0
    return rep


def _check_lengths(rep: VerifyReport, d: np.ndarray, l: float, tol: float) -> None:
    """1. Every link (the vectors ``d``) has length l."""
    lens = np.hypot(d[:, 0], d[:, 1])
    err = np.abs(lens - l) / l
    rep.max_length_error = float(err.max())
    ok = rep.checks["lengths"] = bool(rep.max_length_error <= tol)
    if not ok:
        k = int(np.argmax(err > tol))
        rep.failures.append(f"link {k + 1} has length {lens[k]:.9g}, not l = {l:.9g}")


def _check_lattice(rep: VerifyReport, V: np.ndarray, l: float, tol: float) -> _Structure:
    """2. Every joint on one lattice; then the vertex ids: snapped lattice vertices, or
    coordinates quantised at the tolerance."""
    frame, iy, W, dev = infer_lattice(l, V)
    rep.lattice_deviation = dev / l
    rep.lattice = frame.to_json()
    on_lattice = rep.checks["lattice"] = bool(rep.lattice_deviation <= tol)
    if not on_lattice:
        devs = np.hypot(*(V - W).T)
        k = int(np.argmax(devs > tol * l))
        rep.failures.append(f"vertex p{k} is {devs[k] / l:.3g} l off the lattice inferred from "
                            f"the plan")
    if on_lattice:
        keys, P = iy, W
    else:
        keys, P = np.round(V / (tol * l * 10.0)).astype(np.int64), V
    uniq, inv = _vertex_ids(keys)
    rep.vertices = len(uniq)
    pos = np.zeros((len(uniq), 2))
    pos[inv] = P
    # every link a unit lattice edge (or of length 0, skipped): links at a vertex are collinear
    # iff of one lattice direction mod 3, as the cross product test would say (for rigidity)
    lines = _lattice_lines(iy) if on_lattice and rep.checks["lengths"] else None
    return _Structure(on_lattice, uniq, inv, pos, lines)


def _check_edges(rep: VerifyReport, V: np.ndarray, st: _Structure, l: float, tol: float):
    """No lattice edge used twice, no zero-length link, and (off the lattice) links meeting only
    at endpoints.  Returns (repeat, zero, ue): per link whether it repeats an edge or has length
    0, and the distinct edges as lo * nv + hi, sorted."""
    N, nv, inv = len(V) - 1, len(st.uniq), st.inv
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
    ue = sk[firsts & ~zero[order]]
    del lo, hi, ekey, order, sk, is_first, firsts
    rep.repeated_edges = int(repeat.sum())
    rep.first_repeated_link = None
    if rep.repeated_edges:
        k = rep.first_repeated_link = int(np.argmax(repeat)) + 1
        rep.failures.append(f"link {k} reuses the edge p{k - 1}-p{k} already laid by an "
                            f"earlier link")
    # links meeting other than at endpoints (general test; on the lattice implied by the above)
    if not st.on_lattice and N <= _CONTACTS_MAX_LINKS:
        rep.bad_contacts = _bad_contacts(V, tol * l)
        if rep.bad_contacts:
            rep.failures.append(f"{rep.bad_contacts} pair(s) of links meet other than at a "
                                f"shared endpoint")
    rep.checks["simple"] = rep.repeated_edges == 0 and rep.bad_contacts == 0 and not zero.any()
    return repeat, zero, ue


def _check_rigidity(rep: VerifyReport, st: _Structure, skip: np.ndarray, max_nonrigid: int) -> None:
    """3. At most ``max_nonrigid`` nonrigid vertices after every link, none at the end."""
    rs = rigidity_steps(st.inv, st.pos, skip=skip, allowed=max_nonrigid, lines=st.lines)
    rep.max_nonrigid = rs["max"]
    rep.max_nonrigid_link = rs["max_link"]
    rep.first_exceeded_link = rs["first_exceeded"]
    rep.final_nonrigid = rs["final"]
    rep.checks["rigid_steps"] = rep.first_exceeded_link is None
    rep.checks["rigid_final"] = rep.final_nonrigid == 0
    if not rep.checks["rigid_steps"]:
        k = rep.first_exceeded_link
        rep.failures.append(f"after link {k} {int(rs['counts'][k - 1])} vertices are nonrigid "
                            f"(allowed {max_nonrigid})")
    if not rep.checks["rigid_final"]:
        rep.failures.append(f"the final structure has {rep.final_nonrigid} nonrigid vertices")


def _check_faces(rep: VerifyReport, st: _Structure, ue, eu, ev) -> None:
    """4. Triangles, holes and gaps of a structure on the lattice, counted twice (Euler's
    formula, and labelling the faces) where the faces can be labelled."""
    (tri, faces, rep.filled_holes, rep.holes, rep.gaps, rep.max_gap, n_faces,
     rep.unbraced_rhombi) = _faces(st.uniq, ue, eu, ev, len(st.uniq), rep.n_links)
    rep.triangles, rep.faces = tri, faces
    rep.faces_classified = n_faces is not None
    if rep.faces_classified and n_faces != faces:  # two independent counts of the same faces
        rep.failures.append(f"internal: face count {n_faces} != Euler count {faces}")
        rep.checks["faces_consistent"] = False
    rep.links_per_triangle = rep.n_links / tri if tri else None


def _check_shape(rep: VerifyReport, shape, eu, ev, pos, l: float, coverage: float) -> None:
    """5. Coverage within ``coverage`` l both ways, and the shape's number of holes."""
    rep.shape_holes = len(shape.interiors)
    cin, cin_at, narrow, narrow_at, cout, cout_at, grid = _coverage(shape, eu, ev, pos, l,
                                                                    coverage * l)
    rep.coverage_grid = grid / l
    rep.coverage_in, rep.coverage_in_at = cin / l, cin_at
    rep.coverage_narrow = None if narrow is None else narrow / l
    rep.coverage_narrow_at = narrow_at
    rep.coverage_out, rep.coverage_out_at = cout / l, cout_at
    checks, fails = rep.checks, rep.failures
    checks["coverage_in"] = rep.coverage_in <= coverage
    checks["coverage_out"] = rep.coverage_out <= coverage
    if not checks["coverage_in"]:
        fails.append(f"shape point {np.round(cin_at, 4).tolist()} is {rep.coverage_in:.3f} l "
                     f"from the structure")
    if not checks["coverage_out"]:
        fails.append(f"link point {np.round(cout_at, 4).tolist()} is {rep.coverage_out:.3f} l "
                     f"outside the shape")
    if rep.holes is not None:
        checks["holes"] = rep.holes == rep.shape_holes and checks.get("faces_consistent", True)
        if not checks["holes"]:
            fails.append(f"the structure has {rep.holes} hole(s), the shape {rep.shape_holes}")

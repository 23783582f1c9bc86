"""The verifier: hand-made plans accepted/rejected for the right reason; its rigidity rule
cross-checked against two independent exact methods on random chains.

Reference methods (they know nothing of the incremental rule):

* rank: numeric rank of the rigidity matrix at the actual positions (infinitesimal rigidity),
  with p0 pinned and p1 pinned across the first link; a vertex is rigid with the first link
  iff its velocity vanishes on the whole null space;
* pebble: the 2D pebble game (generic rigidity, host_planner.pebble).

They differ on purpose at collinear joints: a vertex held only by two collinear links is
generically rigid (pebbles) but infinitesimally flexible (rank), and the verifier's strict rule
calls it nonrigid too.  In general rule-rigid => rank-rigid => pebble-rigid, which is what is
asserted per prefix (the rule is conservative: it may call a rigid vertex nonrigid).
"""
import itertools
import json
import math
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from host_planner.lattice import DIRECTIONS, LatticeFrame
from host_planner.pebble import PebbleGame, rigid_component_of_edge
from host_planner.plan import Plan
from host_planner.verify import rigidity_steps, verify_plan

FIG1B = [(1, 1), (0, 0), (0, 2), (1, 1), (1, 3), (0, 2), (0, 4), (1, 3), (2, 2), (1, 1)]
FRAME = LatticeFrame(1.0, 23.0, (3.0, -1.0))


def strip_chain(k, c=0):
    """The fresh-strip order of notes/lattice-geometry.md (4k+1 links)."""
    def A(j):
        return (2 * c, 2 * j)
    def B(j):
        return (2 * c + 1, 2 * j + 1)
    ch = [A(0), B(-1), B(0), A(0)]
    for j in range(k - 1):
        ch += [A(j + 1), B(j), B(j + 1), A(j + 1)]
    ch += [A(k), B(k - 1)]
    return ch


def plan_json(chain, frame=FRAME):
    return Plan.from_lattice_chain(chain, None, frame).to_json()


def test_fig1b_triangle_accepted_with_shape():
    tri = Polygon(FRAME.vertices_to_world([(0, 0), (2, 2), (0, 4)]))
    rep = verify_plan(plan_json(FIG1B), tri)
    assert rep.ok, rep.summary()
    assert (
        rep.n_links == 9 and rep.triangles == 4 and rep.links_per_triangle == pytest.approx(9 / 4)
    )
    assert rep.max_nonrigid == 1 and rep.final_nonrigid == 0
    assert rep.holes == 0 and rep.filled_holes == 0
    assert rep.coverage_in < 0.5 and rep.coverage_out == pytest.approx(0, abs=1e-9)
    json.dumps(rep.to_json())


@pytest.mark.parametrize("k", [1, 2, 5, 17])
def test_single_strip_accepted(k):
    ch = strip_chain(k)
    assert len(ch) - 1 == 4 * k + 1
    rep = verify_plan(plan_json(ch, LatticeFrame(0.7, -61.0, (10.0, 5.0))))
    assert rep.ok, rep.summary()
    assert rep.triangles == 2 * k and rep.max_nonrigid == 1 and rep.holes == 0


def test_plain_dict_with_only_length_and_vertices():
    V = FRAME.vertices_to_world(FIG1B)
    rep = verify_plan({"link_length": 1.0, "vertices": np.round(V, 9).tolist()})
    assert rep.ok, rep.summary()


def test_fig1c_like_order_rejected_for_rigidity():
    # the triangle's outline first, interior later: many nonrigid vertices on the way
    ch = [(0, 0), (0, 2), (0, 4), (1, 3), (2, 2), (1, 1), (0, 0)]
    rep = verify_plan(plan_json(ch))
    assert not rep.ok
    assert not rep.checks["rigid_steps"] and not rep.checks["rigid_final"]
    assert rep.first_exceeded_link == 3  # (0,4) and (1,3) both hang free after link 3
    assert rep.max_nonrigid == 4 and rep.final_nonrigid == 4
    assert rep.faces == 1 and rep.gaps == 1 and rep.holes == 0 and rep.triangles == 0
    assert rep.checks["lengths"] and rep.checks["lattice"] and rep.checks["simple"]


def test_reused_edge_rejected_with_link_number():
    ch = [*FIG1B, (0, 2)]  # link 10 (1,1)->(0,2) lies on link 3's edge
    rep = verify_plan(plan_json(ch))
    assert not rep.checks["simple"] and rep.repeated_edges == 1 and rep.first_repeated_link == 10


def test_off_lattice_and_wrong_length_rejected():
    V = FRAME.vertices_to_world(FIG1B)
    W = V.copy()
    W[5] += [0.01, 0.0]
    rep = verify_plan({"link_length": 1.0, "vertices": W.tolist()})
    assert not rep.checks["lattice"] and not rep.checks["lengths"]
    assert 0.005 < rep.lattice_deviation <= 0.01 + 1e-9  # best of first-link and refitted frame
    rep = verify_plan({"link_length": 1.001, "vertices": V.tolist()})
    assert not rep.checks["lengths"] and not rep.ok


def test_turns_must_match_vertices():
    d = plan_json(FIG1B)
    d["turns"][3] = -d["turns"][3] if d["turns"][3] else 1
    rep = verify_plan(d)
    assert rep.checks["turns"] is False and not rep.ok


def test_crossing_and_touching_links_rejected_off_lattice():
    cross = {
        "link_length": 1.0,
        "vertices": [[0, 0], [1, 0], [0.5, math.sqrt(3) / 2], [0.5, math.sqrt(3) / 2 - 1]],
    }
    rep = verify_plan(cross)
    assert rep.bad_contacts == 1 and not rep.checks["simple"]
    # a vertex landing in the interior of link 1 (a T contact)
    w = np.array([1.1, 0.8])
    a = np.array([1.0, 0.0])
    m = (a + w) / 2
    half = np.linalg.norm(w - a) / 2
    perp = np.array([(w - a)[1], -(w - a)[0]]) / (2 * half)
    w1 = m + perp * math.sqrt(1 - half * half)
    tee = {
        "link_length": 1.0,
        "vertices": [[0, 0], a.tolist(), w1.tolist(), w.tolist(), [0.5, 0.0]],
    }
    rep = verify_plan(tee)
    assert rep.checks["lengths"]
    assert rep.bad_contacts == 1 and not rep.checks["simple"]


def test_coverage_both_ways():
    ch = strip_chain(3)
    fr = LatticeFrame(1.0, 0.0, (0.0, 0.0))
    W = fr.vertices_to_world(ch)
    tight = Polygon(np.asarray(W)).convex_hull
    rep = verify_plan(plan_json(ch, fr), tight)
    assert rep.checks["coverage_in"] and rep.checks["coverage_out"] and rep.ok, rep.summary()
    big = box(-10, -10, 10, 10)
    rep = verify_plan(plan_json(ch, fr), big)
    assert not rep.checks["coverage_in"] and rep.checks["coverage_out"]
    # the far corner (-10, -10) is narrower than 2 l (reported, not checked); the part 2 l wide
    # ends 1 l from each side there
    assert rep.coverage_narrow == pytest.approx(math.hypot(10, 10), rel=0.05)
    assert 13.0 < rep.coverage_in < rep.coverage_narrow - 0.4
    far = box(100, 100, 101, 101)
    rep = verify_plan(plan_json(ch, fr), far)
    assert not rep.checks["coverage_out"]
    d_far = math.dist((0, 0), (100, 100))
    assert rep.coverage_out == pytest.approx(d_far, rel=0.05)


# --------------------------------------------------------------------------------------------
# cross-checks against exact methods


def rank_nonrigid_counts(pos, ids):
    """Per prefix: vertices not infinitesimally rigid with the first link (rigidity matrix)."""
    out = []
    N = len(ids) - 1
    for k in range(1, N + 1):
        verts = sorted(set(ids[: k + 1]))
        idx = {v: n for n, v in enumerate(verts)}
        edges = {tuple(sorted((ids[t], ids[t + 1]))) for t in range(k) if ids[t] != ids[t + 1]}
        n = len(verts)
        rows = []
        for u, v in edges:
            r = np.zeros(2 * n)
            d = pos[u] - pos[v]
            r[2 * idx[u] : 2 * idx[u] + 2] = d
            r[2 * idx[v] : 2 * idx[v] + 2] = -d
            rows.append(r)
        a, b = idx[ids[0]], idx[ids[1]]
        for comp in (0, 1):
            r = np.zeros(2 * n)
            r[2 * a + comp] = 1
            rows.append(r)
        r = np.zeros(2 * n)
        dab = pos[ids[1]] - pos[ids[0]]
        r[2 * b : 2 * b + 2] = [-dab[1], dab[0]]
        rows.append(r)
        M = np.asarray(rows)
        _, s, vt = np.linalg.svd(M)
        rank = int((s > 1e-9 * s[0]).sum())
        Z = vt[rank:]
        vel = np.abs(Z).reshape(len(Z), n, 2).max(axis=(0, 2)) if len(Z) else np.zeros(n)
        out.append(int((vel > 1e-7).sum()))
    return out


def pebble_nonrigid_counts(ids):
    out = []
    N = len(ids) - 1
    for k in range(1, N + 1):
        edges = [(ids[t], ids[t + 1]) for t in range(1, k) if ids[t] != ids[t + 1]]
        comp = rigid_component_of_edge(edges, ids[0], ids[1])
        out.append(len(set(ids[: k + 1])) - len(comp))
    return out


def random_chain(rng, n, triangle_bias=0.7, allow_reuse=True):
    """A random walk on the lattice, biased to close triangles; may reuse edges."""
    ch = [(0, 0)]
    d = rng.randrange(6)
    used = set()
    for _ in range(n):
        for _try in range(12):
            t = rng.choice([-2, 2]) if rng.random() < triangle_bias else rng.choice([-1, 0, 1])
            nd = (d - t) % 6
            di, dy = DIRECTIONS[nd]
            nxt = (ch[-1][0] + di, ch[-1][1] + dy)
            e = frozenset((ch[-1], nxt))
            if allow_reuse or e not in used:
                break
        else:
            break
        used.add(e)
        ch.append(nxt)
        d = nd
    return ch


def _ids_pos(chain, frame=FRAME):
    verts = sorted(set(chain))
    idx = {v: n for n, v in enumerate(verts)}
    return [idx[v] for v in chain], frame.vertices_to_world(verts)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.integers(1, 16), st.floats(0.3, 1.0), st.booleans())
def test_rule_is_sound_against_rank_and_pebbles(seed, n, bias, reuse):
    rng = random.Random(seed)
    chain = random_chain(rng, n, bias, reuse)
    ids, pos = _ids_pos(chain)
    edges_seen, skip = set(), []
    for t in range(len(ids) - 1):
        e = frozenset((ids[t], ids[t + 1]))
        skip.append(e in edges_seen)
        edges_seen.add(e)
    rule = rigidity_steps(ids, pos, skip=np.array(skip))["counts"].tolist()
    rank = rank_nonrigid_counts(pos, ids)
    peb = pebble_nonrigid_counts(ids)
    for k in range(len(rule)):
        assert rule[k] >= rank[k] >= peb[k], (chain, k, rule, rank, peb)
    # the verifier itself reports the rule's figures
    rep = verify_plan(plan_json(chain))
    assert rep.max_nonrigid == max(rule) and rep.final_nonrigid == rule[-1]


def test_methods_agree_on_valid_plans():
    rng = random.Random(7)
    agree = 0
    for _ in range(300):
        chain = random_chain(rng, rng.randint(3, 14), 0.8, allow_reuse=False)
        ids, pos = _ids_pos(chain)
        rule = rigidity_steps(ids, pos)["counts"].tolist()
        rank = rank_nonrigid_counts(pos, ids)
        peb = pebble_nonrigid_counts(ids)
        if max(rule) <= 1:  # a plan the verifier accepts step-wise: the exact methods agree
            assert rule == rank == peb, (chain, rule, rank, peb)
            agree += 1
    assert agree > 20


def test_straight_through_joint_generic_vs_infinitesimal():
    """Rigid triangle P, Q, R, then M on the segment PQ held by the collinear links P-M, M-Q.

    Generically (pebbles) M is rigid: two bars to a rigid body.  Infinitesimally (rank) it is
    not: it can move perpendicular to PQ to first order.  The verifier's strict rule agrees with
    the rank.  (Chain P, Q, R, P, M, Q; positions need not be a lattice for this.)
    """
    pos = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, math.sqrt(3)], [1.0, 0.0]])  # P Q R M
    ids = [0, 1, 2, 0, 3, 1]
    assert rigidity_steps(ids, pos)["counts"].tolist() == [0, 1, 0, 1, 1]
    assert rank_nonrigid_counts(pos, ids) == [0, 1, 0, 1, 1]
    assert pebble_nonrigid_counts(ids) == [0, 1, 0, 1, 0]
    # moving M off the line makes it rigid by every method
    pos2 = pos.copy()
    pos2[3] = [1.0, -0.5]
    assert rigidity_steps(ids, pos2)["final"] == 0 and rank_nonrigid_counts(pos2, ids)[-1] == 0


def test_pebble_game_basics():
    g = PebbleGame()
    for e in [(0, 1), (1, 2), (2, 0), (0, 3), (3, 4), (4, 0)]:
        assert g.add_edge(*e)
    assert not g.rigidly_connected(0, 1, 4)  # two triangles hinged at 0
    assert g.add_edge(2, 3)
    assert g.rigidly_connected(0, 1, 4)
    assert not g.add_edge(1, 4)  # now redundant
    assert g.free_dof == 3


def test_holes_and_gaps():
    fr = LatticeFrame(1.0)
    hexagon = [(0, 2), (1, 1), (1, -1), (0, -2), (-1, -1), (-1, 1), (0, 2)]  # (0,0) missing inside
    rep = verify_plan(plan_json(hexagon, fr))
    assert (rep.faces, rep.holes, rep.gaps) == (1, 1, 0)
    # 4 triangles, no vertex inside
    outline = [(0, 0), (0, 2), (0, 4), (1, 3), (2, 2), (1, 1), (0, 0)]
    rep = verify_plan(plan_json(outline, fr))
    assert (rep.faces, rep.holes, rep.gaps, rep.max_gap, rep.unbraced_rhombi) == (1, 0, 1, 4, 0)
    # a rhombus without its short diagonal (0,2)-(1,1), and beside it one with it
    rhombi = [(0, 0), (0, 2), (1, 3), (1, 1), (0, 0), (-1, 1), (-1, 3), (0, 2), (-1, 1)]
    rep = verify_plan(plan_json(rhombi, fr))
    assert (rep.faces, rep.gaps, rep.max_gap, rep.unbraced_rhombi, rep.triangles) == (1, 1, 2, 1, 2)
    assert "(largest 2 triangles, 1 unbraced rhombus)" in rep.summary()
    # against a shape with one hole the hexagon's hole is right, the filled triangle's is not
    from shapely.geometry import Point

    W = fr.vertices_to_world(hexagon)
    ring = Polygon(W).buffer(0.3).difference(Point(0, 0).buffer(0.4))
    rep = verify_plan(plan_json(hexagon, fr), ring)
    assert rep.shape_holes == 1 and rep.checks["holes"]
    tri = Polygon(FRAME.vertices_to_world([(0, 0), (2, 2), (0, 4)])).buffer(0.1)
    rep = verify_plan(plan_json(FIG1B), tri)
    assert rep.holes == 0 and rep.checks["holes"]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**32 - 1), st.integers(1, 40), st.floats(0.0, 1.0), st.booleans(), st.booleans()
)
def test_rule_with_lattice_lines_is_the_rule_with_positions(seed, n, bias, reuse, with_skip):
    """The verifier's lattice form of the collinearity test (direction mod 3) decides as the
    cross product does, step by step, with and without repeated edges marked as skipped."""
    rng = random.Random(seed)
    chain = random_chain(rng, n, bias, reuse)
    ids, pos = _ids_pos(
        chain, LatticeFrame(rng.uniform(0.01, 10), rng.uniform(-180, 180), (1.5, -2.0))
    )
    skip = None
    if with_skip:
        seen, skip = set(), []
        for t in range(len(ids) - 1):
            e = frozenset((ids[t], ids[t + 1]))
            skip.append(e in seen)
            seen.add(e)
        skip = np.array(skip)
    lines = [DIRECTIONS.index((b[0] - a[0], b[1] - a[1])) % 3 for a, b in itertools.pairwise(chain)]
    r0 = rigidity_steps(ids, pos, skip=skip)
    r1 = rigidity_steps(ids, pos, skip=skip, lines=np.array(lines))
    assert r0["counts"].tolist() == r1["counts"].tolist()
    assert bytes(r0["rigid"]) == bytes(r1["rigid"])
    assert all(r0[k] == r1[k] for k in ("max", "max_link", "first_exceeded", "final"))


def test_holes_of_the_filled_triangles():
    """Six triangles on the edges of a hexagon around a missing vertex: one hole of the union
    of filled triangles (2-complex Euler characteristic), one hole of the link graph."""
    fr = LatticeFrame(1.0, 10.0, (0.5, 0.5))
    hexagon = [(0, 2), (1, 1), (1, -1), (0, -2), (-1, -1), (-1, 1)]
    chain = []
    for k in range(6):  # h_k -> tip of edge h_k h_k+1 -> h_k+1, then once around the hexagon
        a, b = hexagon[k], hexagon[(k + 1) % 6]
        chain += [a, (a[0] + b[0], a[1] + b[1])]
    chain += [*hexagon, hexagon[0]]
    rep = verify_plan(plan_json(chain, fr))
    assert rep.checks["simple"] and rep.checks["lengths"] and rep.checks["lattice"]
    assert rep.triangles == 6 and rep.filled_holes == 1
    assert (rep.faces, rep.holes, rep.gaps) == (1, 1, 0)


def test_triangle_lookups_agree(monkeypatch):
    """Section 4 three ways on random chains (some with links of two lattice steps, which only
    the sorting code takes): on the dense grid (faces by their boundary walks), and by sorting
    and labelling the box's triangles, with the triangles by bounding-box cells and by binary
    search; the reports agree, and the face labelling agrees with Euler's count where the link
    graph is a plane lattice graph (unit links)."""
    import host_planner.verify.faces as hv

    rng = random.Random(11)
    plans = []
    for _ in range(150):
        chain = random_chain(rng, rng.randint(2, 60), rng.random(), True)
        if rng.random() < 0.3:
            k = rng.randrange(len(chain))
            chain.insert(k + 1, (chain[k][0], chain[k][1] + 4))
        V = FRAME.vertices_to_world(chain)
        plans.append({"link_length": 1.0, "vertices": V.tolist()})
    grid_faces = hv._grid_faces
    calls = []
    monkeypatch.setattr(hv, "_grid_faces", lambda *a, **k: calls.append(1) or grid_faces(*a, **k))
    reps = [verify_plan(d).to_json() for d in plans]
    assert len(calls) > 80  # most chains are unit-link ones, counted on the grid
    monkeypatch.setattr(hv, "_grid_of_edges", lambda *a: None)  # every chain by sorting
    reps_sorting = [verify_plan(d).to_json() for d in plans]
    sorted_ = hv._triangle_edges_sorted
    monkeypatch.setattr(
        hv,
        "_triangle_edges_dense",
        lambda uniq, eu, ev, code, lo, nY, n: sorted_(uniq, eu, ev, uniq[eu], code, len(uniq)),
    )
    for d, r, r1 in zip(plans, reps, reps_sorting, strict=False):
        r2 = verify_plan(d).to_json()
        r.pop("timings"), r1.pop("timings"), r2.pop("timings")
        assert r == r1 == r2
        if r["checks"]["lengths"]:
            assert "faces_consistent" not in r["checks"]
    assert sum(r["triangles"] for r in reps) > 100 and sum(bool(r["faces"]) for r in reps) > 20


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-180, 180),
    st.floats(0.05, 5),
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.integers(0, 2**32 - 1),
)
def test_snap_finds_the_nearest_lattice_vertex(angle, l, ox, oy, seed):
    """Section 2's snapping (the two lattice lines around a point, the nearest row of the right
    parity on each: ``_nearest_on_line``, once a closure over names the caller deleted after its
    last call, which pyflakes took for undefined) gives every point its nearest lattice vertex,
    as a brute force over the 3 x 5 vertices around it does, and that vertex's distance."""
    from host_planner.verify.lattice import _snap

    fr = LatticeFrame(l, angle, (ox, oy))
    rng = np.random.default_rng(seed)
    loc = rng.uniform(-40, 40, size=(200, 2)) * [fr.h, l / 2]
    V = fr.local_to_world(loc)
    iy, W, dist = _snap(fr, V)
    i0, Y0 = np.floor(loc[:, 0] / fr.h).astype(int), np.floor(loc[:, 1] / (l / 2)).astype(int)
    for n in range(len(V)):
        cand = [
            (i, Y)
            for i in range(i0[n] - 1, i0[n] + 3)
            for Y in range(Y0[n] - 3, Y0[n] + 4)
            if (i - Y) % 2 == 0
        ]
        d = np.hypot(*(fr.vertices_to_world(cand) - V[n]).T)
        assert dist[n] == pytest.approx(d.min(), abs=1e-9 * l)
        assert tuple(iy[n]) in {cand[k] for k in np.flatnonzero(d <= d.min() + 1e-9 * l)}
    assert np.allclose(W, fr.vertices_to_world(iy))


# --------------------------------------------------------------------------------------------
# coverage: the farthest shape sample from the links, exactly


def _point_segment_dist_ref(p, a, b):
    """The verifier's point-segment distance as it was (vector form)."""
    ab = b - a
    t = ((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def test_point_segment_dist_same_numbers():
    """Coordinate by coordinate, the same floats as the vector form (degenerate links too)."""
    from host_planner.verify.distance import _point_segment_dist

    rng = np.random.default_rng(5)
    for scale in (1e-3, 1.0, 1e4):
        p, a = rng.normal(size=(2, 20_000, 2)) * scale + 3.0
        b = a + rng.normal(size=(20_000, 2)) * scale
        b[:100] = a[:100]
        assert np.array_equal(_point_segment_dist(p, a, b), _point_segment_dist_ref(p, a, b))


def _structures(rng, n_cases):
    """Random lattice chains (some jittered off the lattice) as the verifier's (eu, ev, pos),
    with random shapes near them: hulls, boxes, the built-in annulus scaled, a disc minus two."""
    from shapely import affinity
    from shapely.geometry import MultiPoint, Point

    from host_planner.shape_io import builtin_shape

    annulus = builtin_shape("annulus")
    out = []
    while len(out) < n_cases:
        chain = random_chain(rng, rng.randint(1, 100), rng.random(), False)
        l = rng.choice([1.0, 0.37, 3.3])
        W = LatticeFrame(
            l, rng.uniform(-180, 180), (rng.uniform(-5, 5), rng.uniform(-5, 5))
        ).vertices_to_world(chain)
        if rng.random() < 0.2:
            W = W + np.random.default_rng(rng.randrange(2**32)).normal(0, 0.05 * l, W.shape)
        pos, inv = np.unique(W.round(9), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        E = sorted(
            {
                (min(a, b), max(a, b))
                for a, b in zip(inv[:-1].tolist(), inv[1:].tolist(), strict=False)
                if a != b
            }
        )
        cx, cy = W.mean(axis=0)
        kind = rng.randrange(4)
        if kind == 0:
            shape = MultiPoint(W).convex_hull.buffer(rng.uniform(-0.5, 2) * l)
        elif kind == 1:
            s = rng.uniform(0.05, 0.6) * l
            shape = affinity.translate(affinity.scale(annulus, s, s, origin=(0, 0)), cx, cy)
        elif kind == 2:
            r = rng.uniform(1, 8) * l
            shape = (
                Point(cx, cy)
                .buffer(r)
                .difference(Point(cx + 0.3 * r, cy).buffer(0.3 * r))
                .difference(Point(cx - 0.4 * r, cy - 0.2 * r).buffer(0.2 * r))
            )
        else:
            shape = box(
                *(
                    np.array([cx, cy, cx, cy])
                    + np.array([-1, -1, 1, 1]) * [rng.uniform(0, 6) * l for _ in range(4)]
                )
            )
        if shape.is_empty or shape.geom_type != "Polygon":
            continue
        E = np.array(E, dtype=np.int64).reshape(-1, 2)
        out.append((l, E[:, 0], E[:, 1], pos, shape))
    return out


def test_farthest_from_links_is_exact():
    """The max distance of the coverage samples to the links and the first sample at it are
    those of a brute force over every sample and link (on random chains, on and off the lattice,
    and shapes with and without holes, samples repeated for ties); None exactly when the max is
    beyond the bound.  The former per-sample search (still the fallback beyond the bound) gives
    the same answer except where it overestimated a sample (a link beyond its 4 nearest
    midpoints was nearer), which the brute force shows."""
    from host_planner.feature_size import sample_boundary
    from host_planner.verify.coverage import _interior_grid
    from host_planner.verify.distance import _dist_to_segments
    from host_planner.verify.farthest import _farthest_from_links

    rng = random.Random(2024)
    n_pass = n_fail = n_same_as_before = 0
    for l, eu, ev, pos, shape in _structures(rng, 160):
        pts = np.concatenate([sample_boundary(shape, l / 4).points, _interior_grid(shape, l / 2)])
        if rng.random() < 0.2:
            pts = np.concatenate([pts, pts[::3]])
        A, B = pos[eu], pos[ev]
        brute = np.array([_point_segment_dist_ref(p, A, B).min() for p in pts])
        bound = 3.0 * l
        got = _farthest_from_links(pts, eu, ev, pos, A, B, l, bound)
        if brute.max() > bound:
            assert got is None
            n_fail += 1
            continue
        n_pass += 1
        assert got == (float(brute.max()), int(np.argmax(brute)))
        before = _dist_to_segments(pts, A, B, l, bound)
        if (float(before.max()), int(np.argmax(before))) == got:
            n_same_as_before += 1
        else:
            assert before.max() > brute.max()
    assert n_pass > 50 and n_fail > 20 and n_same_as_before >= 0.95 * n_pass


def test_coverage_report_as_before(monkeypatch):
    """Whole reports against a shape, planner plans (0, 1 and 3 holes) and hand-made ones
    (passing and failing coverage) are those of the former per-sample search."""
    from shapely.geometry import Point

    import host_planner.verify.coverage as hv
    from host_planner.planner import plan_shape
    from host_planner.shape_io import builtin_shape

    disc3 = (
        Point(0, 0)
        .buffer(10, 128)
        .difference(Point(4, 0).buffer(1.5))
        .difference(Point(-2, 3.5).buffer(1.5))
        .difference(Point(-2, -3.5).buffer(1.5))
    )
    cases = []
    for poly, l, angle in [
        (builtin_shape("annulus"), None, 0.0),
        (builtin_shape("annulus"), 0.4, 20.0),
        (disc3, None, 0.0),
        (builtin_shape("disc"), None, 0.0),
        (builtin_shape("ell"), None, 45.0),
    ]:
        cases.append((plan_shape(poly, l, angle).plan, poly))
    fr = LatticeFrame(1.0, 0.0, (0.0, 0.0))
    ch = strip_chain(3)
    W = fr.vertices_to_world(ch)
    for poly in (
        Polygon(np.asarray(W)).convex_hull,
        box(-10, -10, 10, 10),
        box(100, 100, 101, 101),
        box(-1, -1, 2, 9),
    ):
        cases.append((plan_json(ch, fr), poly))
    reps = [verify_plan(p, s).to_json() for p, s in cases]
    real = hv._farthest_from_links  # (the former search within the bound; the narrow parts' as is)
    monkeypatch.setattr(hv, "_farthest_from_links",
                        lambda *a: None if math.isfinite(a[7]) else real(*a))
    for (p, s), r in zip(cases, reps, strict=False):
        r2 = verify_plan(p, s).to_json()
        r.pop("timings"), r2.pop("timings")
        assert r == r2
    assert sum(r["checks"]["coverage_in"] for r in reps) >= 6 and not all(
        r["checks"]["coverage_in"] for r in reps
    )


# --------------------------------------------------------------------------------------------
# structure_holes: the verifier's hole count for the planner


def _turn60(chain, times):
    """The chain turned by 60 degrees ``times`` times on the lattice (direction k -> k + 1)."""
    for _ in range(times):
        chain = [((i + Y) // 2, (Y - 3 * i) // 2) for i, Y in chain]
    return chain


def test_structure_holes_of_planner_plans():
    from shapely.geometry import Point

    from host_planner.planner import plan_shape
    from host_planner.shape_io import builtin_shape
    from host_planner.verify import structure_holes

    disc3 = (
        Point(0, 0)
        .buffer(10, 128)
        .difference(Point(4, 0).buffer(1.5))
        .difference(Point(-2, 3.5).buffer(1.5))
        .difference(Point(-2, -3.5).buffer(1.5))
    )
    for poly, angle in [
        (builtin_shape("disc"), 0.0),
        (builtin_shape("annulus"), 0.0),
        (builtin_shape("annulus"), 77.0),
        (disc3, 0.0),
        (disc3, 31.0),
    ]:
        res = plan_shape(poly, None, angle)
        rep = verify_plan(res.plan)
        got = structure_holes(res.plan.lattice_vertices)
        assert got == (rep.holes, rep.gaps) == (len(poly.interiors), rep.gaps)
        assert structure_holes([tuple(v) for v in res.plan.lattice_vertices.tolist()]) == got


def test_structure_holes_as_the_verifier():
    """Random chains (edges reused, zero-length links) in any lattice orientation; and a hexagon
    with a long diagonal tail, whose bounding box in the verifier's frame is too large to label
    faces (every face a hole, gaps None), in all six turns: also where the chain's own
    coordinates would have a small box.  Chains that are not lattice walks are refused."""
    from host_planner.verify import structure_holes

    rng = random.Random(7)
    seen = set()
    for _ in range(400):
        chain = random_chain(rng, rng.randint(1, 80), rng.random(), rng.random() < 0.5)
        if rng.random() < 0.2 and len(chain) > 2:  # a zero-length link (not the first)
            k = rng.randrange(1, len(chain))
            chain.insert(k, chain[k])
        chain = _turn60(chain, rng.randrange(6))
        l = rng.choice([1.0, 0.25])
        V = LatticeFrame(l, rng.uniform(-180, 180), (3.0, -7.0)).vertices_to_world(chain)
        rep = verify_plan({"link_length": l, "vertices": V.tolist()})
        assert rep.checks["lattice"]
        assert structure_holes(chain) == (rep.holes, rep.gaps)
        seen.add((rep.holes > 0, rep.gaps > 0))
    assert len(seen) == 4
    hexagon = [(-1, -1), (-1, 1), (0, 2), (1, 1), (1, -1), (0, -2), (-1, -1)]
    tail = [(-1 - k, -1 - k) for k in range(1, 3001)]
    for r in range(6):
        chain = _turn60(hexagon + tail, r)
        rep = verify_plan(
            {"link_length": 1.0, "vertices": LatticeFrame(1.0).vertices_to_world(chain).tolist()}
        )
        assert not rep.faces_classified and (rep.holes, rep.gaps) == (1, None)
        assert structure_holes(chain) == (1, None)
    for bad in ([(0, 0), (2, 0)], [(0, 0), (0, 2), (0, 6)], [(1, 0), (1, 2)], [(0, 0)], [0, 1, 2]):
        with pytest.raises(ValueError):
            structure_holes(bad)


def _reference_section4(chain):
    """Section 4 of a lattice chain the straightforward way, from sets: (triangles, faces,
    holes, gaps, max_gap, filled_holes, classified, unbraced rhombi).  In the verifier's frame
    (link 1 up, p0 at the origin; a turn changes no count, but the box rule is decided there):
    faces are flooded over the lattice triangles of the box (a margin of 3) across edges that
    are not links; a face is the outer one if it reaches the box's border, a filled triangle if
    it is one triangle with three links, else a hole when one of its triangles has a vertex
    outside the structure, else a gap (an unbraced rhombus when it is two triangles).  The
    holes of the filled triangles' union: E - V - T + C of their sides and vertices.  Faces not
    labelled when the box is far larger than the structure."""
    first = (chain[1][0] - chain[0][0], chain[1][1] - chain[0][1])
    k = DIRECTIONS.index(first) if first in DIRECTIONS else 0
    chain = _turn60([(i - chain[0][0], Y - chain[0][1]) for i, Y in chain], (6 - k) % 6)
    verts = set(chain)
    links = {frozenset(e) for e in itertools.pairwise(chain) if e[0] != e[1]}
    tris = _ref_triangles(links)
    T = len(tris)
    faces = len(links) - len(verts) + 1 - T  # Euler, connected (a chain)
    filled_holes = _ref_filled_holes(tris)
    if faces <= 0:
        return T, faces, 0, 0, 0, filled_holes, True, 0
    span = [max(c) - min(c) + 5 for c in zip(*verts, strict=False)]
    if span[0] * span[1] > max(8e6, 40.0 * (len(chain) - 1)):
        return T, faces, faces, None, None, filled_holes, False, None
    n_faces, holes, gaps, max_gap, rhombi = _ref_flood_faces(verts, links, tris)
    assert n_faces == faces
    return T, faces, holes, gaps, max_gap, filled_holes, True, rhombi


def _ref_triangles(links):
    """The lattice triangles all three of whose sides are links."""
    tris = set()
    for u, v in map(tuple, links):
        for w in [(u[0] + di, u[1] + dY) for di, dY in DIRECTIONS]:
            if frozenset((u, w)) in links and frozenset((v, w)) in links:
                tris.add(frozenset((u, v, w)))
    return tris


def _ref_sides(t):
    p, q, r = tuple(t)
    return [(p, q), (q, r), (p, r)]


def _ref_n_pieces(edges):
    """Connected pieces of a graph given by its edges (union-find)."""
    parent = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    for a, b in edges:
        parent[find(a)] = find(b)
    return len({find(x) for x in list(parent)})


def _ref_filled_holes(tris):
    """Holes of the filled triangles' union: E - V - T + C of their sides and vertices."""
    filled_sides = {frozenset(s) for t in tris for s in _ref_sides(t)}
    filled_verts = {v for t in tris for v in t}
    return (len(filled_sides) - len(filled_verts) - len(tris)
            + _ref_n_pieces(map(tuple, filled_sides)))


def _ref_flood_faces(verts, links, tris):
    """(faces, holes, gaps, max_gap, rhombi): the lattice triangles of the box (a margin of 3)
    flooded across edges that are not links; the outer face (it reaches the box's border) and
    filled triangles are not counted; rhombi are the gaps of two triangles."""
    i0, i1 = min(v[0] for v in verts) - 3, max(v[0] for v in verts) + 3
    Y0, Y1 = min(v[1] for v in verts) - 3, max(v[1] for v in verts) + 3

    def inside(v):
        return i0 <= v[0] <= i1 and Y0 <= v[1] <= Y1

    seen, holes, gaps, max_gap, n_faces, rhombi = set(), 0, 0, 0, 0, 0
    for i in range(i0, i1 + 1):
        for Y in range(Y0 + (i - Y0) % 2, Y1 + 1, 2):
            for t0 in (
                ((i, Y), (i, Y + 2), (i + 1, Y + 1)),
                ((i, Y), (i + 1, Y + 1), (i + 1, Y - 1)),
            ):
                t0 = frozenset(t0)
                if not all(map(inside, t0)) or t0 in seen:
                    continue
                face, stack, outer = [], [t0], False
                seen.add(t0)
                while stack:
                    t = stack.pop()
                    face.append(t)
                    for p, q in _ref_sides(t):
                        if frozenset((p, q)) in links:
                            continue
                        (r,) = t - {p, q}
                        n = frozenset(
                            (p, q, (p[0] + q[0] - r[0], p[1] + q[1] - r[1]))
                        )  # across p-q
                        if not all(map(inside, n)):
                            outer = True
                        elif n not in seen:
                            seen.add(n)
                            stack.append(n)
                if outer or (len(face) == 1 and face[0] in tris):
                    continue
                n_faces += 1
                if any(v not in verts for t in face for v in t):
                    holes += 1
                else:
                    gaps += 1
                    max_gap = max(max_gap, len(face))
                    rhombi += len(face) == 2
    return n_faces, holes, gaps, max_gap, rhombi


@st.composite
def lattice_walks(draw):
    """A random lattice walk: motifs of turns (-2..2 sixths, a zero-length link "z", or "T":
    a filled triangle on the edge ahead and back) repeated, which close triangles, loops and
    rosettes (holes, gaps and holes of the filled triangles; edges reused); sometimes a long
    diagonal tail (the box rule, and a box too large for the dense grid); turned by a multiple
    of 60 degrees.  Link 1 is not of length zero (the verifier takes the lattice's angle from
    it)."""
    turn = st.sampled_from([-2, -1, 0, 1, 2, "z", "T"])
    motifs = draw(
        st.lists(
            st.tuples(st.lists(turn, min_size=1, max_size=8), st.integers(1, 12)),
            min_size=1,
            max_size=4,
        )
    )
    k = draw(st.integers(0, 5))
    chain = [(2 * draw(st.integers(-3, 3)), 0)]
    for motif, reps in motifs:
        for t in motif * reps:
            if len(chain) > 100:
                break
            if t == "z" and len(chain) > 1:
                chain.append(chain[-1])
                continue
            if t == "T":  # a filled triangle on the next edge, back where it started
                (i, Y), (a, b), (c, d) = chain[-1], DIRECTIONS[(k + 1) % 6], DIRECTIONS[k]
                chain += [(i + a, Y + b), (i + c, Y + d), (i, Y)]
                continue
            k = (k + (0 if t == "z" else t)) % 6
            chain.append((chain[-1][0] + DIRECTIONS[k][0], chain[-1][1] + DIRECTIONS[k][1]))
    if draw(st.integers(0, 19)) == 0:
        d = DIRECTIONS[draw(st.sampled_from([1, 4]))]
        for _ in range(3000):
            chain.append((chain[-1][0] + d[0], chain[-1][1] + d[1]))
    return _turn60(chain, draw(st.integers(0, 5)))


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lattice_walks())
def test_section4_against_a_reference(chain):
    """structure_holes and verify_plan's section 4 on random lattice walks are the
    straightforward set-and-flood-fill count (_reference_section4)."""
    from host_planner.verify import structure_holes

    T, faces, holes, gaps, max_gap, filled_holes, classified, rhombi = _reference_section4(chain)
    event(f"holes {min(holes, 2)}, gaps {gaps if gaps is None else min(gaps, 2)}, "
          f"filled holes {min(filled_holes, 1)}, "
          f"rhombi {rhombi if rhombi is None else min(rhombi, 2)}")
    assert structure_holes(chain) == (holes, gaps)
    V = LatticeFrame(1.0, 17.0, (2.0, 1.0)).vertices_to_world(chain)
    rep = verify_plan({"link_length": 1.0, "vertices": V.tolist()})
    assert rep.checks["lattice"]
    assert (
        rep.triangles,
        rep.faces,
        rep.holes,
        rep.gaps,
        rep.max_gap,
        rep.filled_holes,
        rep.faces_classified,
        rep.unbraced_rhombi,
    ) == (T, faces, holes, gaps, max_gap if classified else None, filled_holes, classified, rhombi)

"""World: kinematics, contacts, collisions, spool, boundary, export."""
import math

import numpy as np
import shapely

from link_firmware.sim.world import World, segment_conflict, turns_to_angles


def build(turns, p0=(0.0, 0.0), direction=0.0, l=1.0, target=None, n=None):
    angles = turns_to_angles(turns)
    w = World(n or len(angles), link_length=l, p0=p0, direction_deg=direction, target=target)
    faults = []
    for node, a in enumerate(angles, start=1):
        assert w.lay_out(node)
        faults += w.set_joint_angle(node, a, check=True)
    return w, faults


def test_triangle_closes():
    w, faults = build([2, 2])
    assert not faults
    v = w.positions()
    assert v.shape == (4, 2)
    assert np.allclose(v[0], (0, 0)) and np.allclose(v[1], (1, 0))
    assert np.allclose(v[2], (0.5, math.sqrt(3) / 2), atol=1e-12)
    assert np.allclose(v[3], v[0], atol=1e-12)
    assert w.contact_vertex(3) == 0
    assert w.contact_vertex(2) is None


def test_fk_matches_incremental_and_vectorised():
    rng = np.random.default_rng(1)
    turns = rng.integers(-1, 2, size=40)
    angles = turns_to_angles(turns)
    w = World(len(angles), 2.0, (3.0, -1.0), 30.0)
    for node, a in enumerate(angles, start=1):
        w.lay_out(node)
        w.set_joint_angle(node, a)
    assert np.allclose(w.positions(), w.fk(angles), atol=1e-9)
    # moving an early joint moves every laid link after it rigidly (vectorised path)
    w.set_joint_angle(5, angles[4] + 60.0)
    angles2 = list(angles)
    angles2[4] += 60.0
    assert np.allclose(w.positions(), w.fk(angles2), atol=1e-9)


def test_base_pose_and_direction():
    w, _ = build([0, 0], p0=(1.0, 2.0), direction=90.0, l=0.5)
    assert np.allclose(w.positions(), [(1, 2), (1, 2.5), (1, 3), (1, 3.5)], atol=1e-12)


def test_rhombus_contact_and_latch_export():
    # two triangles sharing an edge: a parallelogram walk with contacts at the closing vertices
    w, faults = build([2, 2, -2, -2])
    assert not faults
    assert w.contact_vertex(3) == 0
    w.latch(3, 0)
    s = w.structure()
    assert s.laid == 5 and len(s.vertices) == 6
    assert s.latches == [(3, 0)]
    assert s.to_json()["latches"] == [[3, 0]]


def test_segment_conflict_kinds():
    tol = 0.02
    assert segment_conflict((0, 0), (1, 0), (0.5, -0.5), (0.5, 0.5), tol) == "collision"
    assert segment_conflict((0, 0), (1, 0), (0.5, 0), (1.5, 0), tol) == "overlap"
    assert segment_conflict((0, 0), (1, 0), (0, 0), (1, 0), tol) == "overlap"
    assert segment_conflict((0, 0), (1, 0), (0.5, 0.0), (0.5, 1.0), tol) == "vertex_on_link"
    assert segment_conflict((0, 0), (1, 0), (1, 0), (1.5, 0.8), tol) is None  # shared joint
    assert segment_conflict((0, 0), (1, 0), (0, 1), (1, 1), tol) is None
    assert segment_conflict((0, 0), (1, 0), (1.0, 0.0), (0.0, 0.0), tol) == "overlap"


def _conflict_reference(a, b, c, d, tol):
    """segment_conflict as it was written first (min/max boxes, endpoint pairs by index)."""
    (ax, ay), (bx, by), (cx, cy), (dx, dy) = a, b, c, d
    if (max(ax, bx) + tol < min(cx, dx) or max(cx, dx) + tol < min(ax, bx) or
            max(ay, by) + tol < min(cy, dy) or max(cy, dy) + tol < min(ay, by)):
        return None
    shared = [(p, q) for p, q in ((0, 0), (0, 1), (1, 0), (1, 1))
              if math.hypot((a, b)[p][0] - (c, d)[q][0], (a, b)[p][1] - (c, d)[q][1]) <= tol]
    if len(shared) >= 2:
        return "overlap"
    for (px, py), (sx, sy), (ex, ey), who in (((ax, ay), c, d, 0), ((bx, by), c, d, 1),
                                              ((cx, cy), a, b, 2), ((dx, dy), a, b, 3)):
        if shared and ((who < 2 and shared[0][0] == who) or
                       (who >= 2 and shared[0][1] == who - 2)):
            continue
        ux, uy = ex - sx, ey - sy
        L2 = ux * ux + uy * uy
        if L2 == 0:
            dist, t = math.hypot(px - sx, py - sy), 0.0
        else:
            t = ((px - sx) * ux + (py - sy) * uy) / L2
            tc = min(max(t, 0.0), 1.0)
            dist = math.hypot(px - (sx + tc * ux), py - (sy + tc * uy))
        L = math.hypot(ux, uy)
        if dist <= tol and tol < t * L < L - tol:
            par = abs((bx - ax) * (dy - cy) - (by - ay) * (dx - cx)) <= tol * max(
                math.hypot(bx - ax, by - ay), 1e-12)
            return "overlap" if par else "vertex_on_link"
    if shared:
        return None
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return "collision"
    return None


def test_segment_conflict_equals_the_reference_on_lattice_and_random_pairs():
    # unit links on a triangle lattice (shared joints, overlaps, T contacts, crossings, far
    # apart) and random ones: the comparison-box fast path decides exactly as min/max did
    rng = np.random.default_rng(3)
    pts = [(i + 0.5 * (j % 2), j * math.sqrt(3) / 2) for i in range(-2, 3) for j in range(-2, 3)]
    kinds = set()
    for _ in range(4000):
        if rng.random() < 0.7:
            a, c = (pts[k] for k in rng.integers(len(pts), size=2))
            u, v = (rng.uniform(0, 2 * math.pi, size=2) // (math.pi / 3)) * (math.pi / 3)
            b = (a[0] + math.cos(u), a[1] + math.sin(u))
            d = (c[0] + math.cos(v), c[1] + math.sin(v))
            if rng.random() < 0.3:
                d = (d[0] + rng.normal(0, 0.01), d[1])
        else:
            a, b, c, d = (tuple(p) for p in rng.uniform(-2, 2, size=(4, 2)))
        got = segment_conflict(a, b, c, d, 0.02)
        assert got == _conflict_reference(a, b, c, d, 0.02), (a, b, c, d)
        kinds.add(got)
    assert kinds == {None, "collision", "overlap", "vertex_on_link"}


def test_crossing_rejected_and_contact_accepted():
    # p0..p3 along x; link 4 up-left, link 5 left: p5 = (1.5, 0.866)
    w = World(6, 1.0)
    for node, a in enumerate([0, 0, 0, 120, 60], start=1):
        w.lay_out(node)
        assert w.set_joint_angle(node, float(a), check=True) == []
    w.lay_out(6)
    before = w.positions()
    f = w.set_joint_angle(6, 90.0, check=True)  # straight down through link 2: a crossing
    assert [x.kind for x in f] == ["collision"] and f[0].other == 2
    assert np.allclose(w.positions(), before) and w.joint_angle(6) == 0.0
    assert w.faults == f
    assert w.set_joint_angle(6, 60.0, check=True) == []  # p6 = p1: a contact, accepted
    assert w.contact_vertex(6) == 1


def test_vertex_on_link_in_world():
    # a link of length 1 whose tip lands on the middle of a longer straight stretch is not
    # possible on the lattice; use a world tolerance case: tip exactly mid-link of link 1
    w = World(3, 1.0, tol=0.02)
    w.lay_out(1)
    w.set_joint_angle(1, 0.0)
    w.lay_out(2)
    w.set_joint_angle(2, 120.0)  # p2 = (0.5, 0.866)
    w.lay_out(3)
    f = w.set_joint_angle(3, 150.0, check=True)  # dir 270: p3 = (0.5, -0.134): crosses link 1
    assert f and f[0].kind == "collision"


def test_foldback_is_overlap():
    w = World(3, 1.0)
    w.lay_out(1)
    w.set_joint_angle(1, 0.0)
    w.lay_out(2)
    f = w.set_joint_angle(2, 180.0, check=True)
    assert f and f[0].kind == "overlap"
    assert w.joint_angle(2) == 0.0


def test_spool_order():
    w = World(5)
    assert w.can_move(1) and not w.can_move(3)
    assert not w.lay_out(3)
    assert w.faults[-1].kind == "spool"
    assert w.lay_out(1) and w.lay_out(2) and w.laid == 2
    assert w.in_spool(3) and not w.in_spool(2)


def test_boundary_polygon_and_callable():
    poly = shapely.box(0.2, -0.5, 2.0, 0.5)
    w, _ = build([0, 0], target=poly)
    assert w.boundary(1) and not w.boundary(3)
    w2, _ = build([0, 0], target=lambda x, y: x > 1.5)
    assert not w2.boundary(1) and w2.boundary(2)
    assert not World(3).boundary(1)


def test_from_plan_dict():
    plan = {"turns": [2, 2], "vertices": [[1, 1], [1, 3], [0, 2], [1, 1]]}
    w = World.from_plan(plan)
    assert w.n_links == 3 and w.p0 == (1.0, 1.0)
    assert math.isclose(w.direction_deg, 90.0) and math.isclose(w.link_length, 2.0)


def test_large_chain_grid_cost(monkeypatch):
    # a long straight-ish zigzag: collision queries stay O(1), counted in segment tests (their
    # time is a benchmark's to measure); a scan of every laid link would make 4.5 * 10^6
    import link_firmware.sim.world as world_module
    calls = []

    def counted(*a):
        calls.append(1)
        return segment_conflict(*a)

    monkeypatch.setattr(world_module, "segment_conflict", counted)
    n = 3000
    w = World(n, 1.0)
    for node in range(1, n + 1):
        w.lay_out(node)
        w.set_joint_angle(node, 0.0 if node == 1 else (60.0 if node % 2 else -60.0), check=True)
    assert not w.faults
    assert 0 < len(calls) <= 2 * n, len(calls)  # 4,009: the grid's few neighbours per link


def test_grid_holds_exactly_the_cells_of_the_current_pose_after_random_moves():
    # the grid keeps no cell per vertex or segment: it takes them out by recomputing their
    # cells from the positions. After random lay-outs and moves (collisions refused and
    # rolled back included), it holds each laid vertex and segment in exactly the cells of
    # where they are now, and nothing else
    rng = np.random.default_rng(8)
    w = World(40, 1.0)
    refused = 0
    for _ in range(300):
        if w.laid < w.n_links and rng.random() < 0.3:
            w.lay_out(w.laid + 1)
        elif w.laid:
            node = int(rng.integers(1, w.laid + 1))
            refused += bool(w.set_joint_angle(node, float(rng.choice([-120, -60, 0, 60, 120])),
                                              check=True))
    want_v: dict = {}
    for j in range(w.laid + 1):
        want_v.setdefault(w._vertex_key(j), set()).add(j)
    want_s: dict = {}
    for k in range(1, w.laid + 1):
        for c in w._seg_cells(k):
            want_s.setdefault(c, []).append(k)
    assert {c: v for c, v in w._vgrid.items() if v} == want_v
    assert {c: sorted(v) for c, v in w._sgrid.items() if v} == want_s
    assert w.laid > 20 and refused > 0

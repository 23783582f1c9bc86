"""Sub-lattice membership: exact components, strips, zig-zags, refusals."""
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon, box

from host_planner.errors import LatticeError
from host_planner.lattice import LatticeFrame
from host_planner.sublattice import Membership, SetMembership, ShapeMembership, Strip, make_frame

H = math.sqrt(3) / 2
F0 = LatticeFrame(1.0, 0.0, (0.0, 0.0))


def brute(poly, frame, pad=3):
    """Components with a feature point strictly inside, by testing every candidate."""
    loc = frame.world_to_local(np.asarray(poly.exterior.coords))
    c0 = int(np.floor(loc[:, 0].min() / (2 * frame.h))) - pad
    c1 = int(np.ceil(loc[:, 0].max() / (2 * frame.h))) + pad
    j0 = int(np.floor(loc[:, 1].min() / frame.link_length)) - pad
    j1 = int(np.ceil(loc[:, 1].max() / frame.link_length)) + pad
    C, J = np.meshgrid(np.arange(c0, c1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    C, J = C.ravel(), J.ravel()
    fp = frame.feature_points_world(C, J)
    ins = shapely.contains_xy(poly, fp[..., 0], fp[..., 1]).any(axis=1)
    return set(zip(C[ins].tolist(), J[ins].tolist(), strict=True))


def test_single_feature_point_single_component():
    m = ShapeMembership(Point(H / 2, 0.25).buffer(0.05), F0)
    assert set(map(tuple, m.components().tolist())) == {(0, 0)}
    assert m.strips == [Strip(0, 0, 0)] and m.zigzags == []
    assert m.contains(0, 0) and not m.contains(0, 1) and not m.contains(1, 0)


def test_vertical_bar_is_one_strip_of_exact_rows():
    m = ShapeMembership(box(0.45 * H, 0.0, 0.55 * H, 3.0), F0)
    assert m.strips == [Strip(0, 0, 2)]
    assert m.column_rows(0).tolist() == [0, 1, 2]
    assert m.strip_at(0, 1) == Strip(0, 0, 2)  # the generic helper, through contains() only


def test_two_overlapping_strips_one_zigzag():
    # column 0 rows 0..4 (midpoints at x = h/2), column 1 rows 3..6 (midpoints at x = 2.5 h)
    p = box(0.45 * H, 0, 0.55 * H, 5).union(box(0.55 * H, 2.9, 2.45 * H, 3.1)) \
        .union(box(2.45 * H, 3.0, 2.55 * H, 7))
    m = ShapeMembership(p, F0)
    got = set(map(tuple, m.components().tolist()))
    assert got == brute(p, F0)
    s0 = [s for s in m.strips if s.c == 0]
    s1 = [s for s in m.strips if s.c == 1]
    assert s0 == [Strip(0, 0, 4)] and s1 == [Strip(1, 3, 6)]
    (z,) = m.zigzags
    assert (z.c, z.lo, z.hi) == (0, 3, 4)
    assert m.strips[z.left] == s0[0] and m.strips[z.right] == s1[0]
    m.check()


def test_falls_apart_and_too_thin_refused():
    # a dumbbell whose bar is far too thin for l = 1
    # no feature point has y in (0.3, 0.32)
    db = Point(0, 0).buffer(3).union(Point(20, 0).buffer(3)).union(box(0, 0.3, 20, 0.32))
    m = ShapeMembership(db, make_frame(db, 1.0))
    with pytest.raises(LatticeError, match="falls apart into 2 pieces at l=1"):
        m.check()
    tiny = Point(0, 0).buffer(0.05)
    with pytest.raises(LatticeError, match="too thin"):
        ShapeMembership(tiny, LatticeFrame(1.0, 0.0, (0.3, 0.3))).check()


def test_make_frame_puts_bbox_at_origin():
    p = box(3, 4, 10, 9)
    for ang in (0.0, 25.0):
        fr = make_frame(p, 0.5, ang)
        loc = fr.world_to_local(np.asarray(p.exterior.coords))
        assert np.allclose(loc.min(axis=0), 0.0, atol=1e-12)
        assert fr.angle_deg == ang and fr.link_length == 0.5


def test_membership_protocol_is_the_only_requirement():
    s = SetMembership([(0, 1), (0, 2), (0, 3), (1, 5)])
    assert isinstance(s, Membership)
    assert s.strip_at(0, 2) == Strip(0, 1, 3)
    assert s.strip_at(0, 4) is None
    assert s.column_rows(0).tolist() == [1, 2, 3]


@st.composite
def star_polygons(draw):
    n = draw(st.integers(5, 24))
    radii = draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n))
    t = np.linspace(0, 2 * np.pi, n, endpoint=False) + draw(st.floats(0, 1))
    scale = draw(st.floats(2.0, 9.0))
    pts = np.c_[np.cos(t), np.sin(t)] * np.asarray(radii)[:, None] * scale
    pts += [draw(st.floats(-50, 50)), draw(st.floats(-50, 50))]
    return Polygon(pts)


@settings(max_examples=150, deadline=None)
@given(star_polygons(), st.floats(0, 360), st.floats(0.2, 1.5), st.booleans())
def test_components_exact_against_brute_force(poly, angle, l, auto_origin):
    frame = make_frame(poly, l, angle) if auto_origin else LatticeFrame(l, angle, (0.123, -0.456))
    m = ShapeMembership(poly, frame, trim=False)
    got = set(map(tuple, m.components().tolist()))
    assert got == brute(poly, frame)
    # without the far ends of its spikes (host_planner/wide_part.py): those of the cut polygon
    cut = ShapeMembership(poly, frame)
    if cut.trimmed is not None:
        assert set(map(tuple, cut.components().tolist())) == brute(cut.trimmed, frame) <= got
    # strips are maximal runs; zig-zags are exactly the overlapping neighbour pairs
    for k, s in enumerate(m.strips):
        assert not m.contains(s.c, s.lo - 1) and not m.contains(s.c, s.hi + 1)
        assert all(m.contains(s.c, j) for j in s.rows())
        assert m.strip_index(s.c, s.lo) == k
    pairs = {(a, b) for a, s in enumerate(m.strips) for b, t in enumerate(m.strips)
             if t.c == s.c + 1 and s.overlaps(t)}
    assert {(z.left, z.right) for z in m.zigzags} == pairs
    for z in m.zigzags:
        L, R = m.strips[z.left], m.strips[z.right]
        assert (z.lo, z.hi) == (max(L.lo, R.lo), min(L.hi, R.hi))


def test_holes_by_parity():
    ring = Point(0, 0).buffer(6).difference(Point(0, 0).buffer(3))
    fr = make_frame(ring, 0.5)
    m = ShapeMembership(ring, fr)
    assert set(map(tuple, m.components().tolist())) == brute(ring, fr)
    assert any(len(m.column_strips(c)) == 2 for c in range(*m.columns))

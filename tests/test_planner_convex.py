"""Issue 17: every convex polygon plans, triangles and thin slivers included, at the link
length its feature size allows (r/4, r half its narrowest width when it has sharp corners), and
the plan passes the verifier against the shape.  What the sub-lattice of a shape with sharp
tips is: the shape without the tips' far ends (host_planner/wide_part.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import MultiPoint, Point, Polygon, box

from chainfold.hard_shapes import hard_shapes
from host_planner.planner import default_link_length, plan_shape
from host_planner.sublattice import ShapeMembership, make_frame
from host_planner.verify import verify_plan
from host_planner.verify.wide import wide_mask
from host_planner.wide_part import TIP_REACH, WIDE, without_tips

SLIVER = hard_shapes()["sliver"]


@st.composite
def convex_polygons(draw):
    """A triangle, a sliver (tip of 3 to 15 degrees), a long thin rectangle, or the hull of 4-8
    random points; about 10 to 30 across, turned by any angle, anywhere."""
    kind = draw(st.sampled_from(["triangle", "sliver", "bar", "hull"]))
    u = st.floats(0.0, 1.0)
    if kind == "sliver":
        tip = math.radians(3 + 12 * draw(u))
        L = 15 + 15 * draw(u)
        apex = (L * (0.7 + 0.3 * draw(u)), 0.0)
        poly = Polygon([(0, 0), (L, 0), (apex[0], apex[0] * math.tan(tip))])
    elif kind == "bar":
        poly = box(0, 0, 15 + 15 * draw(u), 1 + 3 * draw(u))
    else:
        n = 3 if kind == "triangle" else draw(st.integers(4, 8))
        pts = [(20 * draw(u), 20 * draw(u)) for _ in range(n)]
        poly = MultiPoint(pts).convex_hull
    event(kind)
    poly = affinity.rotate(poly, 360 * draw(u), origin=(0, 0))
    return affinity.translate(poly, 100 * draw(u) - 50, 100 * draw(u) - 50)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.filter_too_much])
@given(poly=convex_polygons())
def test_every_convex_polygon_plans_and_verifies(poly):
    """A convex polygon of area at least 4 and narrowest width at least 0.5: r from its
    narrowest part, l = r/4, the planner's own choice of angle: a plan the verifier passes."""
    from hypothesis import assume

    from host_planner.feature_size import min_width

    assume(poly.geom_type == "Polygon" and poly.area >= 4 and min_width(poly) >= 0.5)
    l, r = default_link_length(poly)
    assert r <= min_width(poly) / 2 * (1 + 1e-3)
    res = plan_shape(poly, l)
    rep = verify_plan(res.plan, poly)
    assert rep.ok, rep.failures


def test_the_sliver_plans_at_angles_that_fell_apart_or_stuck():
    """The sliver at 45 degrees fell apart (pieces of 205, 4, 1, 1 components: its tip) and at
    15 degrees the walk met unfolded sub-lattice at every offset (the tip's runs one component
    long); without the tip's far end, both plan and verify."""
    for angle, k in ((45.0, 4), (15.0, 4), (75.0, 8)):
        res = plan_shape(SLIVER, 1.1 / k, angle)
        rep = verify_plan(res.plan, SLIVER)
        assert rep.ok, (angle, rep.failures)
        assert rep.coverage_narrow is not None and rep.coverage_narrow > 3.0


def test_without_tips_keeps_the_wide_part_and_its_reach():
    """The sliver without its tip: the points within 1.5 l of the part 2 l wide, no more; a
    disc, a square and an equilateral triangle (no corner sharper than 47 degrees) are kept
    whole (None), and so is a shape whose cut would change its holes."""
    l = 0.275
    cut = without_tips(SLIVER, l)
    assert cut is not None and cut.within(SLIVER.buffer(1e-9))
    rng = np.random.default_rng(3)
    P = rng.uniform((0, 0), (24, 2.2), (4000, 2))
    P = P[shapely.contains_xy(SLIVER, P[:, 0], P[:, 1])]
    E = SLIVER.buffer(-WIDE * l / 2, quad_segs=64)
    d = shapely.distance(E, shapely.points(P)) - WIDE * l / 2  # distance to the wide part
    inside = shapely.contains_xy(cut.buffer(1e-6), P[:, 0], P[:, 1])
    assert inside[d <= TIP_REACH * l * 0.99].all() and not inside[d >= TIP_REACH * l * 1.01].any()
    # the disc of radius l nearest the apex has its centre l / sin(half the tip angle) from it
    # on the bisector; the cut is 1.5 l beyond that disc, 18.5 l from the apex
    half = math.atan(2.2 / 23) / 2
    assert cut.bounds[0] == pytest.approx((l / math.sin(half) - 2.5 * l) * math.cos(half),
                                          rel=2e-3)
    for whole in (Point(0, 0).buffer(5, 64), box(0, 0, 5, 5),
                  Polygon([(0, 0), (5, 0), (2.5, 2.5 * math.sqrt(3))])):
        assert without_tips(whole, 0.5) is None
    ring = Point(0, 0).buffer(6, 64).difference(Polygon([(0, 0), (5.5, -0.3), (5.5, 0.3)]))
    assert without_tips(ring, 0.5) is None or len(without_tips(ring, 0.5).interiors) == 0


def test_a_neck_cut_off_keeps_the_whole_shape(monkeypatch):
    """Two discs joined by a neck 0.6 l wide and 8 l long: cutting the neck off would leave two
    polygons, so the shape is kept whole.  And where the cut shape's sub-lattice falls apart
    (forced here: the discs joined by a bridge 0.002 l wide), the shape's own sub-lattice,
    joined through the neck, is the one checked and walked."""
    from host_planner import sublattice

    l = 0.5
    discs = Point(0, 0).buffer(4, 32).union(Point(12, 0).buffer(4, 32))
    shape = discs.union(box(3.9, -0.15, 8.1, 0.15))
    assert without_tips(shape, l) is None
    whole = ShapeMembership(shape, make_frame(shape, l, 0.0))
    assert whole.trimmed is None and len(whole.pieces()) == 1
    bridge = discs.union(box(3.9, 0.1, 8.1, 0.101))  # (between the rows of feature points)
    monkeypatch.setattr(sublattice, "without_tips", lambda poly, l: bridge)
    m = ShapeMembership(shape, make_frame(shape, l, 0.0))
    assert m.trimmed is bridge and len(m.pieces()) == 2
    m.check()
    assert m.trimmed is None and m.strips == whole.strips and m.zigzags == whole.zigzags


def test_wide_mask_near_the_boundary_only_is_the_mask_of_every_point():
    """The mask measured only for the points near the boundary samples is the one measured for
    every point (random points of the sliver, the comb, a star, at two link lengths)."""
    from host_planner.boundary_samples import sample_boundary

    rng = np.random.default_rng(5)
    for poly in (SLIVER, hard_shapes()["comb deep"], hard_shapes()["star 5 sharp"]):
        for l in (0.2, 0.6):
            minx, miny, maxx, maxy = poly.bounds
            P = rng.uniform((minx, miny), (maxx, maxy), (6000, 2))
            P = P[shapely.contains_xy(poly, P[:, 0], P[:, 1])]
            b = sample_boundary(poly, l / 4).points
            fast = wide_mask(poly, WIDE * l, P, boundary=b, spacing=l / 4)
            slow = wide_mask(poly, WIDE * l, P)
            assert fast is not None and (fast == slow).all()
            assert 0 < (~fast).sum() < len(P)

"""Minimum local feature size r on shapes with known answers."""
import numpy as np
import pytest
from shapely.geometry import Point, Polygon, box
from shapely.affinity import rotate

from host_planner.feature_size import estimate_feature_size


def ellipse(a, b, n=720):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Polygon(np.c_[a * np.cos(t), b * np.sin(t)])


def test_disc_r_is_radius():
    assert estimate_feature_size(Point(0, 0).buffer(5, quad_segs=64)).r == pytest.approx(5, rel=2e-3)


def test_coarse_polygon_disc_ignores_vertex_branches():
    # a 16-gon: its convex vertices have LFS 0 in theory; pruned, r is about the inradius
    fs = estimate_feature_size(Point(0, 0).buffer(5, quad_segs=4))
    assert 4.8 < fs.r <= 5.0


@pytest.mark.parametrize("a,b", [(4, 2), (3, 1), (2, 1.5)])
def test_ellipse_min_radius_of_curvature(a, b):
    assert estimate_feature_size(ellipse(a, b)).r == pytest.approx(b * b / a, rel=0.02)


def test_rounded_rectangle_corner_radius():
    p = box(0, 0, 10, 4).buffer(-0.5).buffer(0.5, quad_segs=32)
    assert estimate_feature_size(p).r == pytest.approx(0.5, rel=0.02)


@pytest.mark.parametrize("angle", [0, 33])
def test_thin_bar_half_width(angle):
    p = rotate(box(0, 0, 20, 1), angle)
    assert estimate_feature_size(p).r == pytest.approx(0.5, rel=0.01)


def test_concave_corner_and_narrow_gap_use_outer_axis():
    # an L: the reflex corner's outer branch is pruned, r = half arm width
    L = box(0, 0, 4, 1).union(box(0, 0, 1, 4))
    assert estimate_feature_size(L).r == pytest.approx(0.5, rel=0.01)
    # a C whose mouth is a narrow gap (0.4 wide): the outer medial axis in the gap gives r = 0.2
    C = Point(0, 0).buffer(5, quad_segs=64).difference(box(-1, -1, 6, 1)).union(box(-1, -1, 0, 1))
    C = C.union(box(-1, 0.2, 4.5, 1)).union(box(-1, -1, 4.5, -0.2))
    assert estimate_feature_size(C).r == pytest.approx(0.2, rel=0.05)


def test_orientation_and_scale_invariance():
    p = ellipse(4, 2)
    r1 = estimate_feature_size(p).r
    r2 = estimate_feature_size(Polygon(np.asarray(p.exterior.coords)[::-1] * 3)).r
    assert r2 == pytest.approx(3 * r1, rel=1e-3)


def test_shape_with_hole_ready_for_issue_6():
    ring = Point(0, 0).buffer(6, quad_segs=64).difference(Point(0.5, 0).buffer(3, quad_segs=64))
    assert len(ring.interiors) == 1
    # narrowest part: 6 - 3.5 = 2.5 wide on the +x side -> r = 1.25 (feet on two rings)
    assert estimate_feature_size(ring).r == pytest.approx(1.25, rel=0.01)

"""Minimum local feature size r on shapes with known answers."""
import numpy as np
import pytest
from shapely.affinity import rotate, translate
from shapely.geometry import Point, Polygon, box

from host_planner.feature_size import estimate_feature_size


def ellipse(a, b, n=720):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Polygon(np.c_[a * np.cos(t), b * np.sin(t)])


def test_disc_r_is_radius():
    r = estimate_feature_size(Point(0, 0).buffer(5, quad_segs=64)).r
    assert r == pytest.approx(5, rel=2e-3)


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


@pytest.mark.parametrize("poly, half_width", [
    (Polygon([(0, 0), (10, 0), (5, 8.66)]), 4.33),  # shortest altitude / 2
    (Polygon([(0, 0), (24, 0), (23, 2.2)]), 1.1),
    (rotate(box(0, 0, 24, 3), 23.0), 1.5),
])
def test_r_of_shapes_without_medial_axis_is_half_the_narrowest_width(poly, half_width):
    """Every medial-axis branch of a triangle runs into a corner and is pruned: r comes from the
    narrowest part (half the smallest width), and so does a slender bar's."""
    from host_planner.feature_size import min_width

    assert min_width(poly) / 2 == pytest.approx(half_width, rel=1e-6)
    assert estimate_feature_size(poly).r == pytest.approx(half_width, rel=2e-3)
    assert estimate_feature_size(poly, refine=False, link_length=0.3).r == pytest.approx(
        half_width, rel=2e-3)


def test_min_width_of_a_disc_and_a_square():
    from host_planner.feature_size import min_width

    assert min_width(Point(0, 0).buffer(5, quad_segs=256)) == pytest.approx(10, rel=1e-4)
    assert min_width(rotate(box(0, 0, 3, 3), 17.0)) == pytest.approx(3, rel=1e-9)


@pytest.mark.parametrize("n", [6_000, 40_000])
def test_outline_of_many_vertices_is_simplified_first(n):
    """An outline of many vertices is simplified to the precision the estimate needs before
    the Voronoi diagram (qhull on thousands of points of one circle took 20 s and more, or
    failed): r within 2 % (the estimate of the simplified polygon), and the passes reported to
    ``progress``."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    circle = Polygon(np.c_[10 * np.cos(t), 10 * np.sin(t)])
    phases = []
    fs = estimate_feature_size(circle, progress=phases.append)
    assert fs.r == pytest.approx(10, rel=2e-2)
    assert phases[0] == "first pass" and len(fs.samples) < n


@pytest.mark.parametrize("far", [1e6, 1e8])
def test_shape_far_from_the_origin_has_the_r_it_has_at_the_origin(far):
    """qhull's Voronoi of samples 10^6 from the origin lost most of the medial axis to rounding
    (83 of the deep comb's 3,692 medial points at 10^6, one at 10^8): the estimate works in
    local coordinates, and gives back the shape's own points."""
    from chainfold.hard_shapes import hard_shapes

    comb = hard_shapes()["comb deep"]
    near = estimate_feature_size(comb)
    moved = estimate_feature_size(translate(comb, far, -far))
    assert len(moved.medial) == len(near.medial)
    assert moved.r == pytest.approx(near.r, rel=1e-6)
    assert np.abs(moved.samples - (near.samples + np.array([far, -far]))).max() < 1e-3
    assert np.abs(moved.lfs - near.lfs).max() < 1e-6 * near.r
    a, b = np.round(moved.medial - np.array([far, -far]), 3), np.round(near.medial, 3)
    assert (a[np.lexsort(a.T)] == b[np.lexsort(b.T)]).all()  # the same points (in another order)


@pytest.mark.parametrize("name", ["triangle", "rotated bar", "star 7", "gear 12", "C"])
def test_voronoi_vertices_are_those_of_the_samples_themselves(name):
    """qhull triangulates the samples moved by 10^-10 of the diameter (straight edges are its
    worst case, collinear and cocircular samples) and the vertices are the circumcentres of
    the samples themselves: the Voronoi vertices of the unmoved samples, each within 10^-9 of
    the diameter, on straight-edged shapes (degenerate) and curved ones."""
    from scipy.spatial import Voronoi, cKDTree

    from chainfold.hard_shapes import hard_shapes
    from host_planner.feature_size import _voronoi_vertices, sample_boundary

    poly = hard_shapes()[name]
    pts = sample_boundary(poly, poly.length / 600).points
    minx, miny, maxx, maxy = poly.bounds
    diameter = float(np.hypot(maxx - minx, maxy - miny))
    got = _voronoi_vertices(pts, diameter)
    want = Voronoi(pts, qhull_options="Qbb Qc Qz").vertices
    centre = np.array([(minx + maxx) / 2, (miny + maxy) / 2])

    def near(V):  # the vertices within the diameter of the samples (the estimate's)
        return V[np.hypot(*(V - centre).T) < diameter]

    got, want = near(got), near(want)
    tol = 1e-9 * diameter
    assert cKDTree(got).query(want)[0].max() < tol
    assert cKDTree(want).query(got)[0].max() < tol
    assert len(got) > len(pts) / 4

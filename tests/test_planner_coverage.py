"""The planner's coverage check (issue 17): every plan ``plan_shape`` returns covers the part of
the shape at least 2 l wide within the verifier's bound (``coverage_in``), and a shape no
lattice offset covers is refused in one line naming the farthest uncovered point.
``verify.farthest_uncovered`` is checked against brute force (shapely's exact distances to
every link, and to the shape's erosion) and against the verifier."""
from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, box

from chainfold.cli import main
from chainfold.hard_shapes import hard_shapes
from host_planner import planner
from host_planner.errors import PlannerError
from host_planner.plan import Plan
from host_planner.planner import UncoveredError, lattice_offsets, plan_shape
from host_planner.sublattice import ShapeMembership, make_frame
from host_planner.verify import covered, farthest_uncovered, verify_plan
from host_planner.verify.coverage import coverage_samples

SHAPES = hard_shapes()
SLIVER = SHAPES["sliver"]  # [[0, 0], [24, 0], [23, 2.2]]: r = 1.1, l = r/4 = 0.275
# a disc with a bell of radius 1.1 on a stalk 0.3 wide and 6 long: at l = 1 the bell (2.2 l
# wide) is a piece of the sub-lattice of at most 3 components, dropped, and left uncovered
BELL = (Point(0, 0).buffer(6, 32).union(box(5.9, -0.15, 12, 0.15))
        .union(Point(13, 0).buffer(1.1, 32)))


def _brute(shape, l, V):
    """The samples coverage_in checks (those within 1.01 l of the shape eroded by l, by
    shapely's distance to a finer erosion) and their distances (in l) from the links, by shapely."""
    pts, _g, _nb = coverage_samples(shape, l, len(V) - 1)
    E = shape.buffer(-l, quad_segs=64)
    if not E.is_empty:
        pts = pts[shapely.distance(E, shapely.points(pts)) <= l * 1.01]
    links = shapely.linestrings(np.stack([V[:-1], V[1:]], axis=1))
    _i, d = shapely.STRtree(links).query_nearest(shapely.points(pts), return_distance=True,
                                                 all_matches=False)
    return pts, d / l


def _walk(poly, l, angle, offset, trim=True):
    """The plan of one walk, as the planner walks it at a lattice angle (+ 180: turned) and
    offset (None: the walk refuses); ``trim=False``: the sub-lattice of the whole shape, tips
    included."""
    frame = list(lattice_offsets(make_frame(poly, l, angle), offset + 1))[offset]
    m = ShapeMembership(poly, frame, trim=trim)
    try:
        m.check()
        res = planner.plan_fold(m, frame)
    except PlannerError:
        return None
    return Plan.from_lattice_chain(res.chain, res.labels, frame)


CASES = [("sliver", 0.275, 180.0, 3), ("sliver", 0.1375, 245.0, 3),
         ("star 5 sharp", 0.5625, 37.0, 0), ("triangle", 1.0825, 0.0, 0),
         ("comb deep", 0.3, 80.0, 0), ("spiral", 0.27, 10.0, 0)]


@pytest.mark.parametrize("name, l, angle, offset", CASES)
def test_farthest_uncovered_is_the_exact_farthest_sample(name, l, angle, offset):
    """At bounds below and above each plan's farthest sample: None exactly when brute force
    finds every sample within the bound, else brute force's distance and point; and the
    verifier's coverage_in check agrees on pass or fail."""
    poly = SHAPES[name]
    plan = _walk(poly, l, angle, offset)
    assert plan is not None
    V = plan.vertices
    pts, dist = _brute(poly, l, V)
    d = float(dist.max())
    seen = set()
    for bound in (0.8, 1.5, 0.9 * d, 0.999 * d, 1.001 * d, 3.0):
        got = farthest_uncovered(poly, l, V, bound)
        rep = verify_plan(plan, poly, coverage=bound)
        assert rep.checks["coverage_in"] == (got is None), (bound, got, rep.coverage_in)
        if d <= bound:
            assert got is None, bound
        else:
            assert got is not None and got[0] == pytest.approx(d, rel=1e-9), (bound, got, d)
            at = np.flatnonzero((pts == got[1]).all(axis=1))  # a sample at that distance
            assert len(at) and dist[at[0]] == pytest.approx(d, rel=1e-9)
            assert got[0] >= rep.coverage_in - 1e-9  # (the verifier's, beyond: a lower bound)
        seen.add(got is None)
    assert seen == {True, False}


def test_sorted_cells_give_what_the_dense_grid_gives(monkeypatch):
    """A shape whose bounding box is far larger than itself uses sorted cell keys instead of a
    dense grid; forced here, both give the same answer on the same plans."""
    poly = SHAPES["rotated bar"]
    plan = _walk(poly, 0.375, 5.0, 1)
    assert plan is not None
    bounds = (0.5, 0.8, 1.2, 3.0)
    dense = [farthest_uncovered(poly, 0.375, plan.vertices, b) for b in bounds]
    monkeypatch.setattr(covered, "DENSE_EXTRA", -(1 << 40))
    assert [farthest_uncovered(poly, 0.375, plan.vertices, b) for b in bounds] == dense
    assert dense[-1] is None and dense[0] is not None


def test_sliver_at_0_degrees_plans_a_covering_fold(tmp_path):
    """Issue 17's report: `chainfold plan sliver.geojson --angle 0 --verify` printed "verify:
    FAIL - shape point [0.0, 0.0] is 3.027 l from the structure" (the lattice turned, offset 3).
    That plan is dropped now and a later offset covers the tip."""
    shape = tmp_path / "sliver.geojson"
    shape.write_text(json.dumps({"type": "Polygon",
                                 "coordinates": [[[0, 0], [24, 0], [23, 2.2], [0, 0]]]}))
    out = tmp_path / "s.json"
    assert main(["plan", str(shape), "--angle", "0", "-o", str(out), "--verify"]) == 0
    rep = verify_plan(json.loads(out.read_text()), SLIVER)
    assert rep.ok and rep.coverage_in <= 3.0, rep.failures


def test_a_shape_no_offset_covers_is_refused_naming_the_point():
    """The bell on its stalk, at 0 degrees: the walks that fold leave the bell's far side
    [14.1, -0.054] 6.978 l from the structure at best: refused, in one line, by that point."""
    with pytest.raises(UncoveredError) as e:
        plan_shape(BELL, 1.0, 0.0, attempts=8)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith("no lattice offset covers the shape: at best shape point [14.1, "
                          "-0.05397] is 6.978 l from the structure (bound 3 l; 2 plan(s) folded "
                          "at 8 lattice ")
    d, at = e.value.uncovered
    assert at == pytest.approx([14.0987, -0.05397], abs=1e-4)
    assert d == pytest.approx(6.978, abs=1e-3)


def test_the_narrow_tip_of_the_sliver_is_not_checked():
    """The sliver's whole sub-lattice at 0 degrees, the turned lattice's offset 3 (the plan the
    planner returned before its check): the 5.5-degree tip [0, 0] is 3.027 l from the
    structure.  The tip is narrower than 2 l for its last 20.0 l; the part 2 l wide is covered
    within 0.28 l: the verifier passes it and reports the tip beside the check."""
    plan = _walk(SLIVER, 0.275, 180.0, 3, trim=False)
    rep = verify_plan(plan, SLIVER)
    assert rep.ok and rep.coverage_in == pytest.approx(0.28, abs=0.01)
    assert rep.coverage_narrow == pytest.approx(3.0265, abs=1e-4)
    assert rep.coverage_narrow_at == [0.0, 0.0]
    assert farthest_uncovered(SLIVER, 0.275, plan.vertices) is None
    assert farthest_uncovered(SLIVER, 0.275, plan.vertices, 0.2)[0] == pytest.approx(
        rep.coverage_in, rel=1e-9)


def test_cli_refusal_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    """docs/errors.md: a shape the planner cannot plan is exit 2, one line, no file written."""
    monkeypatch.setattr(planner, "OFFSETS_KEPT", 8)
    shape = tmp_path / "bell.wkt"
    shape.write_text(BELL.wkt)
    out = tmp_path / "s.json"
    assert main(["plan", str(shape), "-l", "1", "--angle", "0", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    assert ("no lattice offset covers the shape: at best shape point [14.1, -0.05397] is 6.978 l"
            in err)
    assert not out.exists()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@example(name="sliver", k=8, angle=62.3, attempts=6)  # (returned offset 4: 16 l uncovered)
@example(name="sliver", k=4, angle=99.1, attempts=3)  # (returned offset 0)
@given(name=st.sampled_from(["sliver", "sliver", *sorted(SHAPES)]), k=st.sampled_from([4, 8]),
       angle=st.floats(0, 180), attempts=st.integers(1, 5))
def test_every_plan_returned_for_a_hard_shape_passes_the_verifier(name, k, angle, attempts):
    """Any hard shape (the sliver twice as often: before this check 11 of its 72 sweep plans
    failed coverage_in, up to 19.1 l at 65 degrees; the examples are two such plans of a random
    search), l = r/4 or r/8, any angle, a few offsets: plan_shape refuses in one line or
    returns a plan the verifier passes against the shape."""
    r = {"sliver": 1.1, "triangle": 4.33}.get(name, 1.0)
    poly = SHAPES[name]
    try:
        res = plan_shape(poly, r / k, angle, attempts=attempts)
    except PlannerError as e:
        assert "\n" not in str(e)
        event("refused: uncovered" if "covers" in str(e) else "refused")
        return
    rep = verify_plan(res.plan, poly)
    assert rep.ok, rep.failures
    event("planned")


def test_a_structure_far_from_the_shape_is_measured_exactly():
    """A plan moved 100 l away (farther than the grid search goes: the verifier's k-d tree
    search takes over): the farthest sample and its distance are brute force's."""
    poly = SHAPES["triangle"]
    plan = _walk(poly, 1.0825, 0.0, 0)
    V = plan.vertices + np.array([108.25, 0.0])
    pts, dist = _brute(poly, 1.0825, V)
    d, at = farthest_uncovered(poly, 1.0825, V)
    assert d == pytest.approx(float(dist.max()), rel=1e-9) and d > 90
    assert dist[np.flatnonzero((pts == at).all(axis=1))[0]] == pytest.approx(d, rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_unresolved_samples_are_those_no_kept_joint_covers(seed):
    """Steps 1 and 2 of farthest_uncovered (_Cells.unresolved, the cells asked nearest first,
    the 8 neighbours without a distance when the bound allows): exactly the samples farther
    than the bound from every joint the grid keeps (one per cell), by brute force, at bounds
    below and above 2 sqrt(2) l, on clustered joints with empty cells between them."""
    g = np.random.default_rng(seed)
    l = 0.3
    centres = g.uniform(0, 6, size=(8, 2))
    V = (centres[g.integers(0, 8, 400)] + g.normal(scale=0.4, size=(400, 2)))
    pts = g.uniform(-0.5, 6.5, size=(3000, 2))
    for bound in (0.5, 1.2, 2.0, 2.9, 3.0, 4.5):
        bw = bound * l
        cells = covered._Cells(V, pts, l, reach=bw + l)
        kept = cells.dense[cells.dense >= 0]
        d = np.hypot(pts[:, None, 0] - V[kept][None, :, 0], pts[:, None, 1] - V[kept][None, :, 1])
        want = np.flatnonzero(d.min(axis=1) > bw)
        got = cells.unresolved(bw)
        assert np.array_equal(np.sort(got), want), bound
        assert 0 < len(want) < len(pts)

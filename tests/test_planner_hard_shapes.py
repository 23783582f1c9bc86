"""Shapes that are hard for the walk (chainfold.hard_shapes): deep narrow concavities at awkward
angles, spikes, corners without a medial axis; the planner's angle choice; a lean sample of
bench/shapes.py's sweep, every plan checked by the verifier against the shape."""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from chainfold.cli import main
from chainfold.hard_shapes import comb, families, hard_shapes
from host_planner import planner
from host_planner.errors import LatticeError
from host_planner.fold import FoldError, _start_strip, fold_components
from host_planner.planner import AUTO_ANGLES, REACH_WANTED, lattice_offsets, plan_shape
from host_planner.shape_io import builtin_shape
from host_planner.sublattice import ShapeMembership, make_frame
from host_planner.verify import verify_plan

SHAPES = hard_shapes()


def test_families_are_valid_polygons():
    fams = families()
    assert {"comb", "glyph", "gear", "star", "spiral", "corners"} <= set(fams)
    for name, poly in SHAPES.items():
        assert poly.is_valid and poly.geom_type == "Polygon" and not poly.interiors, name
        assert 20 < poly.area < 500, name


def _verified(poly, l, angle=None):
    res = plan_shape(poly, l, angle)
    rep = verify_plan(res.plan, poly)
    assert rep.ok, rep.failures
    return res, rep


# --------------------------------------------------------------------------------------------
# a lean sample of bench/shapes.py's sweep (l = r/4 and r/8, r as the CLI estimates it): cases
# that were refusals before the slit fix ('climbing stuck'), the stray-piece rule (stars) and
# the narrowest-width r (triangle); the deep comb at 75 and 135 degrees, whose climbing piled up
# (refused at 75, 3.31 l at every offset; 2.44 l at 135) before junctions folded on beside a
# neighbour ending below them (fold._paired_on).  Every one within the 2.5 l (the
# sample reached 2.2-2.5 l before, 1.35-1.6 l since)

SAMPLE = [("comb 6x8", 1.0000888860730544, 4, 70.0), ("comb deep", 0.8000088295835861, 4, 80.0),
          ("comb wide gaps", 1.0000622435056339, 4, 75.0), ("E", 1.5000109413567522, 4, 80.0),
          ("rotated bar", 1.5000009331326525, 4, 10.0), ("star 7", 5.999999999999998, 4, 30.0),
          ("triangle", 4.33, 8, 15.0), ("comb deep", 0.8000088295835861, 4, 75.0),
          ("comb deep", 0.8000088295835861, 4, 135.0)]


@pytest.mark.parametrize("name, r, k, angle", SAMPLE)
def test_sample_of_the_sweep_folds_within_the_bounds(name, r, k, angle):
    res, rep = _verified(SHAPES[name], r / k, angle)
    assert res.angle == angle  # given: kept
    assert rep.coverage_out <= REACH_WANTED and rep.coverage_in <= 3.0


def test_climbing_reach_is_kept_to_the_wanted_bound_where_an_offset_allows():
    """The M at 10 degrees, l = r/4, reached 2.63-2.94 l at every one of the 36 offsets of the
    angle kept, and the plan came from the lattice turned by 180 degrees (2.5 l or less at its
    first offset).  Walked again without the pairs that left a fan the walk was stuck at
    (planner._OffsetSearch.walk), its first offset folds within 2.5 l, on the lattice as
    given; the wait for a plan within the bound is test_a_kept_angle_waits_... below."""
    res, rep = _verified(SHAPES["M"], 0.4, 10.0)
    assert rep.coverage_out <= REACH_WANTED
    assert res.failures == [] and res.attempt == 0 and not res.turned
    assert res.plan.meta["fold"]["fans_avoided"]  # (walked again without them before)


def test_a_kept_angle_waits_for_every_offset_before_reaching_past_the_wanted_bound():
    """The M at 15 degrees, l = r/4: every offset of the lattice as given reaches 2.54-2.98 l,
    the turned lattice's first 2.83 l and its 7th 2.5 l or less.  Waiting for 4 more offsets
    after the first plan past 2.5 l (planner.REACH_TRIES, now only for an angle the planner
    chooses), the plan returned reached 2.70 l; bench/shapes.py's spiral at 50 degrees, r/4,
    went so from 2.86 to 2.43 l."""
    poly = SHAPES["M"]
    res, rep = _verified(poly, planner.default_link_length(poly)[1] / 4, 15.0)
    # since the walks again past a fan (planner._OffsetSearch.walk), the lattice as given folds
    # within 2.5 l at its second offset (it was the turned lattice's 7th)
    assert res.angle == 15.0 and not res.turned and res.attempt == 1
    assert rep.coverage_out <= REACH_WANTED


def test_a_junction_from_outside_ends_on_the_apex_the_walk_came_over():
    """The deep comb at 45 degrees, l = r/4, lattice offset 1, junctions paired on only where
    the strip ends no later than its neighbour (``pair_on`` 1): a strip's column has a one-row
    gap below its foot, the walk climbs over the gap's apex to the tip below the strip, and
    stopped there, 'the walk reached unfolded sub-lattice at lattice vertex (20, 112)', until
    the junction's far line ended on that apex (fold._up_from_apex).  Now every component is
    folded, and the verifier finds the chain rigid and simple: its one failure is the climbing
    piled up round the teeth (why the planner still refuses this angle, docs/folding.md)."""
    poly = SHAPES["comb deep"]
    frame = list(lattice_offsets(make_frame(poly, 0.8000088295835861 / 4, 45.0), 2))[1]
    m = ShapeMembership(poly, frame)
    w = fold_components(m, _start_strip(m), m.n_components, pair_on=1)
    assert len(w.folded) == m.n_components == 1992 and w.apex_junctions == 1
    plan = planner.Plan.from_lattice_chain(w.chain, w.labels, frame)
    rep = verify_plan(plan, poly)
    assert rep.checks["rigid_steps"] and rep.checks["rigid_final"] and rep.checks["simple"]
    assert rep.failures == ["link point [15.0492, 0.8149] is 3.246 l outside the shape"]


def _deep_comb_walk(angle: float, k: int, offset: int, no_pair=()):
    poly = SHAPES["comb deep"]
    frame = list(lattice_offsets(make_frame(poly, 0.8000088295835861 / k, angle), offset + 1))[-1]
    m = ShapeMembership(poly, frame)
    # (avoid_fans False: the pairs that fold._pair_on_fits now leaves out where S goes on one
    # row past N's end, the walk made before)
    return m, frame, lambda: fold_components(m, _start_strip(m), m.n_components, pair_on=2,
                                             no_pair=no_pair, avoid_fans=False)


def test_a_pair_past_its_neighbours_end_leaves_a_fan_the_walk_is_stuck_at():
    """The deep comb at 45 degrees, l = r/4, lattice offset 1, pairing everywhere
    (``pair_on`` 2): the junction up column 54 from row 42 folds on together with column 53
    (N) from row 51 (fold._paired_on) to N's top row 52, column 54 going on to row 53.  Its
    rows lay N's top edge A_N(53) B_N(52) = (106, 106)-(107, 105) and the zig-zag edge
    B_N(52) A_S(53) = (107, 105)-(108, 106); once column 54's row 53 is folded, the point
    B_N(53) = (107, 107) outside has four rigid neighbours in a row joined by laid edges.  The
    walk, coming down column 54's west side, hops over (107, 107) to B_N(52) and stands with
    every edge laid.  The walk names that pair (FoldError.fan, fold._pair_fan); walked again
    without it, it gets past that tooth's top and stops at the next such fan, lower down."""
    _m, _f, walk = _deep_comb_walk(45.0, 4, 1)
    with pytest.raises(FoldError) as e:
        walk()
    assert str(e.value) == ("internal: climbing stuck at (107, 105) (from (107, 107), next "
                            "(106, 106), apex (107, 107))")
    assert e.value.fan == (False, 53, 51)
    _m, _f, walk = _deep_comb_walk(45.0, 4, 1, no_pair={(False, 53, 51)})
    with pytest.raises(FoldError) as e:
        walk()
    assert str(e.value).startswith("internal: climbing stuck at (99, 91) ")
    assert e.value.fan == (False, 49, 44)


def test_a_pair_left_out_leaves_its_neighbours_top_to_a_hanging_part():
    """The planner's walk at the deep comb at 45 degrees, l = r/4 (offset 1, the first that
    folds), without the 30 pairs where S goes on one row past N's end (fold._pair_on_fits:
    the 22 that left a fan and were walked again without before, the one above among them):
    column 53's top row 52 is not paired on with column 54 (no link labelled ``strip:53,51``).  The
    walk comes down column 54's west side over the climbing apex (107, 107), which is fixed at
    once by A_S(53) = (108, 106) below it, and folds the row from there, downwards (the
    rotated junction: ``zigzag:53|54,52``, ``strip:53,52``); the climb round the top later
    hops from B_N(52) over (107, 107) to A_N(53), the fan's point now part of the structure."""
    res, rep = _verified(SHAPES["comb deep"], 0.8000088295835861 / 4, 45.0)
    assert res.attempt == 1 and rep.coverage_out <= REACH_WANTED
    assert res.plan.meta["fold"]["fans_avoided"] == 30
    assert "pairs_left_out" not in res.plan.meta["fold"]  # one walk: no fan to walk again past
    assert "strip:53,51" not in res.plan.labels
    V = [tuple(v) for v in res.plan.lattice_vertices.tolist()]
    links = [(V[i], V[i + 1], res.plan.labels[i]) for i in range(5810, 5818)]
    assert links == [
        ((108, 108), (107, 107), "climb"),
        ((107, 107), (108, 106), "climb"),
        ((108, 106), (107, 105), "zigzag:53|54,52"),
        ((107, 105), (108, 104), "zigzag:53|54,52"),
        ((108, 104), (107, 103), "zigzag:53|54,52"),
        ((107, 103), (107, 105), "strip:53,52"),
        ((107, 105), (106, 104), "strip:53,52"),
        ((106, 104), (107, 103), "strip:53,52"),
    ]
    later = [(V[i], V[i + 1], res.plan.labels[i]) for i in (5823, 5824)]
    assert later == [((107, 105), (107, 107), "climb"), ((107, 107), (106, 106), "climb")]


@pytest.mark.parametrize("angle, k, attempt", [(50.0, 4, 1), (55.0, 4, 1)])
def test_the_deep_comb_folds_at_50_and_55_degrees_within_the_wanted_reach(angle, k, attempt):
    """Cases of bench/shapes.py's sweep that did not fold (50 degrees, and 45, the test above:
    'a climbing layer reaches 3.19-3.30 l' at every offset that folded, pairing only where the
    strip ends no later than its neighbour) or reached past 2.5 l (55 degrees: 2.92 l), l =
    r/4 (r/8 is the bench's): walked again without each pair that left a fan the walk was
    stuck at (planner._OffsetSearch.walk), every tooth is folded in one lap (1.3-1.6 l out).
    At 60 degrees it does not help (940 walks, 2.82-2.88 l): the plan is pair_on 1's, 2.54 l.
    Now the pairs that left those fans are not made (fold._pair_on_fits): one walk each."""
    res, rep = _verified(SHAPES["comb deep"], 0.8000088295835861 / k, angle)
    assert res.angle == angle and res.attempt == attempt and not res.turned
    assert rep.coverage_out <= REACH_WANTED
    assert res.plan.meta["fold"]["fans_avoided"] and "pairs_left_out" not in res.plan.meta["fold"]


# --------------------------------------------------------------------------------------------
# slits: two folded strips side by side whose zig-zag was never laid


def test_slit_is_bridged_not_entered():
    """The rotated bar at 5 degrees: a stacked part folded beside a column folded from its other
    end leaves a slit between them; the walk used to zip it down and stand at its bottom,
    'climbing stuck'.  Now it links across the mouth and goes on; the slit stays a gap."""
    poly = SHAPES["rotated bar"]
    base = make_frame(poly, 0.375, 5.0)
    m = ShapeMembership(poly, base)
    res = planner.plan_fold(m, base)  # offset 0: the case that got stuck
    plan = planner.Plan.from_lattice_chain(res.chain, res.labels, base)
    rep = verify_plan(plan, None)
    assert rep.checks["rigid_steps"] and rep.checks["rigid_final"] and rep.checks["simple"]
    assert rep.max_gap >= 4  # the slit, unbraced


def test_slit_bridges_keep_every_walk_rigid_on_random_combs():
    """Random combs at random angles and offsets, walked as the planner walks them: every walk
    that completes is rigid after every link, uses no edge twice and stays within the coverage
    bound (the verifier's word, against the shape), and the slit rule was used on the way."""
    import random

    from host_planner.fold import _start_strip, fold_components

    rng = random.Random(17)
    done = bridged = 0
    for _ in range(30):
        tooth, gap = rng.uniform(1.2, 2.4), rng.uniform(1.2, 2.4)
        poly = comb(teeth=rng.randint(3, 5), tooth=tooth, gap=gap, depth=rng.uniform(4, 9))
        l = min(tooth, gap) / rng.choice([8, 10])
        base = make_frame(poly, l, rng.uniform(0, 180))
        frame = list(lattice_offsets(base, 3))[rng.randrange(3)]
        m = ShapeMembership(poly, frame)
        try:
            m.check()
            w = fold_components(m, _start_strip(m), m.n_components)
        except (FoldError, LatticeError):
            continue
        done += 1
        bridged += w.slits
        plan = planner.Plan.from_lattice_chain(w.chain, w.labels, frame)
        rep = verify_plan(plan, poly)
        assert rep.checks["rigid_steps"] and rep.checks["rigid_final"], rep.failures
        assert rep.checks["simple"] and rep.checks["lattice"] and rep.coverage_in <= 3.0
    assert done >= 15 and bridged >= 4


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(teeth=st.integers(3, 5), tooth=st.floats(1.2, 2.4), gap=st.floats(1.2, 2.4),
       depth=st.floats(4.0, 9.0), k=st.sampled_from([4, 8]), angle=st.floats(0, 180),
       offset=st.integers(0, 5))
def test_planner_on_random_combs_is_what_the_verifier_accepts(teeth, tooth, gap, depth, k, angle,
                                                              offset):
    """Random combs, any angle and lattice offset, through the planner's own walk: a walk that
    completes is rigid after every link with at most one nonrigid vertex, none at the end, no
    edge twice, the shape covered within 3 l both ways (the verifier's word); one that does not
    is a one-line FoldError, never another exception."""
    from host_planner.fold import _start_strip, fold_components

    poly = comb(teeth=teeth, tooth=tooth, gap=gap, depth=depth)
    l = min(tooth, gap) / 2 / k
    frame = list(lattice_offsets(make_frame(poly, l, angle), offset + 1))[offset]
    m = ShapeMembership(poly, frame)
    try:
        m.check()
        w = fold_components(m, _start_strip(m), m.n_components)
    except (FoldError, LatticeError) as e:
        assert "\n" not in str(e)
        event("refused")
        return
    event(f"slits bridged: {min(w.slits, 2)}")
    rep = verify_plan(planner.Plan.from_lattice_chain(w.chain, w.labels, frame), poly)
    assert rep.checks["rigid_steps"] and rep.checks["rigid_final"] and rep.max_nonrigid <= 1
    assert rep.checks["simple"] and rep.checks["lattice"]
    assert rep.coverage_in <= 3.0, rep.failures


# --------------------------------------------------------------------------------------------
# the lattice angle: kept when given, chosen when not


def test_angle_tried_in_turn_when_none_is_given(monkeypatch):
    real = planner._angle
    seen = []

    def fails_at_zero(polygon, l, angle, attempts, r, reach_tries=planner.REACH_TRIES):
        seen.append((angle, attempts, reach_tries))
        if angle == 0.0:
            raise FoldError("the fold walk failed at 12 lattice offsets (last: x); try another")
        return real(polygon, l, angle, attempts, r, reach_tries)

    monkeypatch.setattr(planner, "_angle", fails_at_zero)
    ell = builtin_shape("ell")
    res = plan_shape(ell, 0.8)
    tries = planner.REACH_TRIES
    assert seen == [(0.0, planner.OFFSETS, tries), (AUTO_ANGLES[1], planner.OFFSETS, tries)]
    assert res.angle == AUTO_ANGLES[1]
    assert res.failures[0].startswith("angle 0: the fold walk failed")
    seen.clear()
    with pytest.raises(FoldError, match="failed at 12 lattice offsets"):
        plan_shape(ell, 0.8, 0.0)  # given: kept, refused, after more offsets than per angle
    # (and a plan past the wanted reach waits for every one of them)
    assert seen == [(0.0, planner.OFFSETS_KEPT, planner.OFFSETS_KEPT)]
    assert planner.OFFSETS_KEPT > planner.OFFSETS
    seen.clear()

    def fails(polygon, l, angle, attempts, r, reach_tries=planner.REACH_TRIES):
        seen.append(angle)
        raise FoldError(f"the fold walk failed at angle {angle:g}; try another --angle")

    monkeypatch.setattr(planner, "_angle", fails)
    with pytest.raises(FoldError, match="failed at angle 0; the other lattice angles"):
        plan_shape(ell, 0.8)
    assert seen == list(AUTO_ANGLES)


def test_a_kept_angle_gets_more_lattice_offsets():
    """The fine gear at 15 degrees, l = r/8: none of the first 12 offsets folds (it was
    refused), the 14th does; the angle is kept and the plan verifies.  (The sharp star at 135
    degrees was the example here; without its spikes' far ends it folds at an earlier offset.)"""
    res, _rep = _verified(SHAPES["gear 20 fine"], 0.867445 / 8, 15.0)
    assert res.angle == 15.0 and not res.turned
    assert planner.OFFSETS <= res.attempt < planner.OFFSETS_KEPT


def test_the_lattice_turned_by_180_degrees_keeps_the_angle(monkeypatch):
    """When no offset folds with the walk starting at the left-downmost strip, the same lattice
    turned by 180 degrees (the same lines) starts it at the other end.  The E at 115 degrees,
    l = r/8, was such a case until junctions folded on beside their neighbour (it now folds
    unturned), so the unturned search is made to fail here."""
    real = planner._OffsetSearch.run

    def unturned_fails(search):
        if search.base.angle_deg == 115.0:
            raise FoldError("the fold walk failed at 36 lattice offsets (last: x); try another")
        return real(search)

    monkeypatch.setattr(planner._OffsetSearch, "run", unturned_fails)
    res, _rep = _verified(SHAPES["E"], 0.1875, 115.0)
    assert res.turned and res.angle == 115.0 and res.plan.lattice.angle_deg == 295.0
    assert res.failures[0].startswith("lattice not turned: the fold walk failed")


def test_cli_says_which_angle_it_chose(tmp_path, capsys, monkeypatch):
    real = planner._angle

    def fails_at_zero(polygon, l, angle, attempts, r, reach_tries=planner.REACH_TRIES):
        if angle == 0.0:
            raise FoldError("the fold walk failed at 12 lattice offsets (last: x); try another")
        return real(polygon, l, angle, attempts, r, reach_tries)

    monkeypatch.setattr(planner, "_angle", fails_at_zero)
    out = tmp_path / "p.json"
    assert main(["plan", "ell", "-l", "0.8", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"angle {AUTO_ANGLES[1]:g} deg (chosen: the walk failed at angle 0)" in text
    assert main(["plan", "ell", "-l", "0.8", "--angle", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "failed at 12 lattice offsets" in err


# --------------------------------------------------------------------------------------------
# corners without a medial axis, spikes


def test_triangle_plans_with_and_without_l(capsys):
    """The issue's triangle: refused with 'no medial axis found' even at -l 0.5."""
    tri = "POLYGON((0 0,10 0,5 8.66,0 0))"
    assert main(["plan", tri, "-l", "0.5", "--verify"]) == 0
    assert main(["plan", tri, "--verify"]) == 0
    out = capsys.readouterr().out
    assert out.count("verify: PASS") == 2 and "r = 4.33 " in out


def test_spike_tips_stray_pieces_are_dropped():
    """A star's sharp tips hold single components cut off from the rest (r, from the pruned
    axis, does not see the spikes): they are dropped, and the verifier judges the coverage."""
    poly = SHAPES["star 5 sharp"]
    frame = list(lattice_offsets(make_frame(poly, 1.125, 0.0), 2))[1]
    m = ShapeMembership(poly, frame, trim=False)  # (the spikes' far ends kept)
    pieces = m.pieces()
    assert len(pieces) == 2 and len(pieces[1]) == 1
    n = m.n_components
    m.check()
    assert len(m.pieces()) == 1 and m.n_components == n - 1
    _verified(poly, 1.125)  # (at 0 degrees the walk fails at every offset: another angle)


@pytest.mark.parametrize("far", [1e6, 1e8])
def test_shapes_far_from_the_origin_plan_as_they_do_at_the_origin(far, capsys):
    """A square at (10^6, 10^6) plans from its own r, and so do shapes 10^8 away: the feature
    size is estimated in local coordinates, the lattice laid from the shape's own corner, so
    the plan far away is the plan at the origin, moved, and it verifies."""
    from shapely import wkt
    from shapely.affinity import translate

    square = wkt.loads("POLYGON((0 0,10 0,10 10,0 10,0 0))")
    moved = translate(square, far, far)
    assert main(["plan", moved.wkt, "--verify"]) == 0
    out = capsys.readouterr().out
    assert "verify: PASS" in out and "r = 5 " in out
    for poly in (SHAPES["star 7"], SHAPES["triangle"]):
        there = translate(poly, far, -far)
        near, away = plan_shape(poly, None, 17.0), plan_shape(there, None, 17.0)
        assert away.plan.n_links == near.plan.n_links and away.attempt == near.attempt
        assert away.r == pytest.approx(near.r, rel=1e-6)
        d = away.plan.vertices - near.plan.vertices - [far, -far]
        assert abs(d).max() < 1e-6 * far
        assert verify_plan(away.plan, there).ok

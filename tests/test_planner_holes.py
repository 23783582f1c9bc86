"""Shapes with holes (Section VI): pipes cut to every hole, filled on the way out.

Every plan is checked by the independent verifier, holes included: the structure has exactly as
many holes as the shape, in one piece, rigid after every link with at most one nonrigid vertex.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chainfold.holed_shapes import disc, holed, named
from host_planner.errors import LatticeError, PlannerError
from host_planner.fold import A, FoldError, Walk, climb_step, pipe_row
from host_planner.lattice import DIRECTION_OF
from host_planner.planner import plan_shape
from host_planner.shape_io import builtin_shape
from host_planner.sublattice import SetMembership
from host_planner.verify import verify_plan

SHAPES = named()
ANNULUS, TWO, THREE = SHAPES["annulus"], SHAPES["two holes"], SHAPES["three holes"]
NEAR, BAR, DISC3 = SHAPES["hole near boundary"], SHAPES["bar of 5 holes"], SHAPES["disc3"]


def _check(poly, l=None, angle=0.0):
    res = plan_shape(poly, l, angle)
    rep = verify_plan(res.plan, poly)
    assert rep.ok, rep.failures
    assert rep.holes == len(poly.interiors) == rep.shape_holes
    assert rep.max_nonrigid == 1 and rep.final_nonrigid == 0
    assert len(res.plan.meta["pipes"]) == len(poly.interiors)
    kinds = [lab.split(":")[0] for lab in res.plan.labels]
    assert kinds.count("pipe") > 0
    return res, rep


@pytest.mark.parametrize(
    "name,poly,angle",
    [("annulus", ANNULUS, 0.0), ("annulus-77", ANNULUS, 77.0), ("two holes", TWO, 0.0),
     ("three holes", THREE, 0.0), ("hole near the boundary", NEAR, 0.0),
     ("bar of five holes", BAR, 0.0)],
)
def test_holed_shapes_fold_and_verify(name, poly, angle):
    _check(poly, None, angle)


@pytest.mark.parametrize("l", [1.0097227019700012, 1.1289043000148418])
def test_two_pipes_in_one_column(l):
    """Holes one above the other: a pipe below the upper one and one above the lower one may
    share a column (this used to raise KeyError: the pipes were kept by column)."""
    res, _ = _check(DISC3, l)
    assert len(res.plan.meta["pipes"]) == 3
    # some attempt on the way had two pipes in one column (the planner tries them in turn)
    from host_planner.pipes import pipe_choices
    from host_planner.planner import lattice_offsets
    from host_planner.sublattice import ShapeMembership, make_frame

    base = make_frame(DISC3, l, 0.0)
    shared = 0
    for fr in lattice_offsets(base, res.attempt + 1):
        for pipes in pipe_choices(DISC3, ShapeMembership(DISC3, fr), fr, limit=6):
            cols = [p[0] for p in pipes]
            shared += len(cols) != len(set(cols))
    assert shared > 0


def test_builtin_annulus():
    res, _rep = _check(builtin_shape("annulus"))
    assert res.plan.n_links > 1000


def test_pipe_fill_order_is_exact():
    """Each pipe row is four links A_P(k) B_P(k) A_P(k+1) B_N(k) that come back to where they
    started (the strip's vertex beside the pipe), the first and last being zig-zag edges."""
    res = plan_shape(ANNULUS, None, 0.0)
    ch, labs = res.plan.lattice_vertices, res.plan.labels
    i = 0
    rows = 0
    while i < len(labs):
        if labs[i].startswith("pipe:") and (i == 0 or not labs[i - 1].startswith("pipe:")):
            j = i
            while j < len(labs) and labs[j] == labs[i]:
                j += 1
            assert (j - i) % 4 == 0
            for k in range(i, j, 4):
                u = tuple(ch[k])  # the tip before the row: the strip's vertex beside the pipe
                a0, bp, a1, back = (
                    tuple(ch[k + 1]),
                    tuple(ch[k + 2]),
                    tuple(ch[k + 3]),
                    tuple(ch[k + 4]),
                )
                assert back == u
                assert a0[0] == a1[0] and abs(a1[1] - a0[1]) == 2  # the pipe's near line, one row
                assert abs(bp[0] - a0[0]) == 1  # its far line (a climbing apex)
                assert abs(u[0] - a0[0]) == 1 and u[0] != bp[0]  # the strip is on the other side
                rows += 1
            i = j
        else:
            i += 1
    pipes = res.plan.meta["pipes"]
    assert rows >= pipes[0][2] - pipes[0][1] - 2  # all but the rows next to the hole


def test_pipe_row_refuses_without_apexes():
    """pipe_row lays nothing unless the pipe's far line is rigid (the walk climbed it)."""
    w = Walk(SetMembership([(0, 0), (1, 0)]))
    w.start(A(0, 0))
    w.pipes = {0: (1, 0, 0, -1)}
    w.pipe_cells = {(1, 0): 0}
    assert pipe_row(w, lambda v: v, 0, 0) is None
    assert len(w.chain) == 1


def test_hole_too_close_to_the_boundary_is_refused_by_name():
    poly = disc(0, 0, 10, 128).difference(disc(0, -9.0, 0.9))  # 0.1 from the outside
    with pytest.raises(LatticeError) as ei:
        plan_shape(poly, 1.0, 0.0)
    msg = str(ei.value)
    assert msg.startswith("hole 1 (around (") and "too close" in msg and "\n" not in msg


def test_holes_too_close_to_each_other_are_refused_by_name():
    poly = disc(0, 0, 10, 128).difference(disc(-1.05, 0, 1.0)).difference(disc(1.05, 0, 1.0))
    with pytest.raises(LatticeError) as ei:
        plan_shape(poly, 1.0, 0.0)
    msg = str(ei.value)
    assert "hole 1 (around (" in msg and "hole 2 (around (" in msg and "each other" in msg


def test_cli_plans_and_verifies_a_shape_with_a_hole(tmp_path):
    import subprocess
    import sys

    wkt = tmp_path / "ring.wkt"
    wkt.write_text(ANNULUS.wkt)
    out = tmp_path / "ring.json"
    r = subprocess.run(
        [sys.executable, "-m", "chainfold.cli", "plan", str(wkt), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "chainfold.cli", "verify", str(out), str(wkt)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0 and "holes: 1 (shape: 1)" in r.stdout, r.stdout + r.stderr


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.sampled_from([0.0, 30.0, 77.0]))
def test_random_smooth_shapes_with_random_holes(seed, angle):
    """Either a plan that passes the verifier with the shape's holes, or a one-line refusal."""
    poly = holed(seed)
    try:
        res = plan_shape(poly, 0.6, angle)
    except PlannerError as e:
        assert "\n" not in str(e) and isinstance(e, (LatticeError, FoldError))
        return
    rep = verify_plan(res.plan, poly)
    assert rep.ok and rep.holes == len(poly.interiors), rep.failures


def test_most_random_holed_shapes_fold():
    """The pipes work on most shapes: at least 6 of these 8 seeds plan (all verified)."""
    ok = 0
    for seed in range(8):
        poly = holed(seed)
        try:
            res = plan_shape(poly, 0.6, 0.0)
        except PlannerError:
            continue
        assert verify_plan(res.plan, poly).ok
        ok += 1
    assert ok >= 6, ok


def test_holed_plan_folds_end_to_end_on_the_simulated_bus():
    """The annulus's plan folded by the firmware fleet on the simulated bus: the world's joints
    are the plan's, with the pipe filled (the world checks every contact and collision)."""
    from chainfold.sim import simulate

    res = plan_shape(builtin_shape("annulus"), 1.2, 0.0)
    r = simulate(res.plan, seed=3)
    assert r["ok"] and r["outcome"] == "folded"
    assert np.allclose(np.asarray(r["vertices"]), res.plan.vertices, atol=1e-6)
    assert r["frames_per_link"] <= 1.1


def _walk_with(edges, chain):
    w = Walk(SetMembership([]))
    for u, v in edges + list(itertools.pairwise(chain)):
        d = DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]
        w.adj[u] = w.adj.get(u, 0) | 1 << d
        w.adj[v] = w.adj.get(v, 0) | 1 << ((d + 3) % 6)
    w.rigid = set(w.adj)
    w.chain = list(chain)
    w.labels = ["climb"] * (len(chain) - 1)
    return w


def test_climbing_skips_a_vertex_between_two_notches():
    """Coming down a line of climbing apexes (3, .) beside the strip on line 4, the walk at
    (3, 59) closes the notch at (4, 58) with a link to (3, 57); but the boundary at (3, 57) turns
    back up to (2, 58) (a 60-degree notch whose hop would go through (3, 59) again): (3, 57) is a
    dead end ('climbing stuck' before).  The walk goes to (2, 58) directly instead, leaving the
    rhombus (3, 59) (4, 58) (3, 57) (2, 58) unbraced."""
    w = _walk_with(
        [
            ((4, 62), (4, 60)),
            ((4, 60), (4, 58)),
            ((4, 58), (4, 56)),
            ((3, 61), (4, 60)),
            ((4, 60), (3, 59)),
            ((3, 59), (4, 58)),
            ((4, 58), (3, 57)),
            ((3, 57), (2, 58)),
            ((2, 58), (2, 56)),
            ((3, 57), (4, 56)),
            ((3, 57), (3, 55)),
            ((3, 55), (4, 56)),
            ((2, 56), (3, 57)),
        ],
        [(3, 61), (3, 59)],
    )
    tip, prev = climb_step(w, (3, 59), (3, 61))
    assert (tip, prev) == ((2, 58), (3, 59))
    assert w.chain[-2:] == [(3, 59), (2, 58)] and not w.is_used((3, 59), (3, 57))
    assert w.pending is None
    climb_step(w, tip, prev)  # and the walk goes on from there


def test_pipe_rows_left_open_stay_open():
    """Pipe rows beyond the filled run are left open (part of the hole, or a notch at the mouth)
    and out of the walk's sub-lattice.  They used to count as done and yet be folded later as a
    strip: on this shape the walk then stopped with one component of the sub-lattice unfolded."""
    from host_planner.fold import _start_strip, fold_components
    from host_planner.sublattice import ShapeMembership, make_frame

    poly = holed(9)
    m = ShapeMembership(poly, make_frame(poly, 0.6, 30.0))
    pipes = [(19, 13, 17, -1), (10, 4, 12, -1), (21, 3, 7, -1)]
    w = fold_components(m, _start_strip(m), int(m.n_components), pipes=pipes)
    assert w.dropped and not (w.dropped & w.folded)
    assert {(int(c), int(j)) for c, j in m.components()} == w.folded | w.dropped
    assert not any(w.unfolded(c, j) for c, j in w.dropped)


def test_pipe_candidates_best_first():
    """Three holes at 77 degrees: under hole 1 the first candidate used to be column 8, whose
    fill strip (column 9) is cut in two by hole 2, so it could never be filled in one piece.
    Candidates now come best first: a pipe of tier 0 first for every hole, that one last."""
    from host_planner.pipes import _pipe_tier, pipe_candidates
    from host_planner.sublattice import ShapeMembership, make_frame

    frame = make_frame(THREE, 0.6, 77.0)
    m = ShapeMembership(THREE, frame)
    for n in (1, 2, 3):
        tiers = [_pipe_tier(m, p) for p in pipe_candidates(THREE, m, frame, n)]
        assert tiers == sorted(tiers) and tiers[0] == 0, (n, tiers)
    cands = pipe_candidates(THREE, m, frame, 1)
    assert (8, 1, 23, -1) in cands and _pipe_tier(m, (8, 1, 23, -1)) == 3
    assert [s.lo for s in m.column_strips(9) if s.lo <= 23 and s.hi >= 1] == [0, 14]


@pytest.mark.parametrize(
    "name,seed,angle",
    [
        ("three holes", None, 77.0),
        ("bar of 5 holes", None, 77.0),
        ("random", 12, 0.0),
        ("random", 14, 77.0),
        ("random", 36, 30.0),
        ("random", 37, 0.0),
        ("random", 37, 30.0),
    ],
)
def test_shapes_the_walk_used_to_refuse(name, seed, angle):
    """bench/holes.py --random 40 refused these at all 36 offsets x 6 pipe choices ('climbing
    stuck', or 'reached unfolded sub-lattice ... it cannot fold')."""
    poly = SHAPES[name] if seed is None else holed(seed)
    res = plan_shape(poly, 0.6, angle)
    rep = verify_plan(res.plan, poly)
    assert rep.ok, rep.failures
    assert rep.holes == len(poly.interiors) == rep.shape_holes


def _opens_into(poly, m, frame, pipes):
    """hole -> where its pipe in ``pipes`` opens (0 the outside), as pipes._candidates says."""
    from host_planner.pipes import _candidates

    to = {}
    for n in range(1, len(poly.interiors) + 1):
        for p, t in _candidates(poly, m, frame, n):
            if p in pipes:
                to[n] = t
    return to


def _leads_out(to):
    for n in to:
        t, seen = to[n], {n}
        while t:
            if t in seen:
                return False
            seen.add(t)
            t = to[t]
    return True


def test_pipes_from_hole_to_hole():
    """A bar of five holes at 77 degrees: the holes are stacked along the lattice lines, and no
    column from a middle hole reaches the outside without passing beside another hole (its
    pipe could not be filled).  Pipes now also open into another hole, whose pipe leads on: the
    plan has pipes from hole to hole, every hole leads to the outside, and no choice the planner
    tries makes a ring."""
    from host_planner.pipes import _ring, pipe_choices
    from host_planner.planner import lattice_offsets
    from host_planner.sublattice import ShapeMembership, make_frame

    res, _rep = _check(BAR, 0.6, 77.0)
    to = _opens_into(BAR, res.membership, res.frame, [tuple(p) for p in res.plan.meta["pipes"]])
    assert sorted(to) == [1, 2, 3, 4, 5] and sum(t != 0 for t in to.values()) >= 2, to
    assert _leads_out(to)
    rings = tried = 0
    for poly in (BAR, holed(38)):  # without the ring check, random 38 had 5 rings here
        for fr in lattice_offsets(make_frame(poly, 0.6, 77.0), 4):
            m = ShapeMembership(poly, fr)
            for pipes in pipe_choices(poly, m, fr, limit=6):
                to = _opens_into(poly, m, fr, pipes)
                assert len(pipes) == len(to) == len(poly.interiors)
                rings += not _leads_out(to)
                tried += 1
    assert rings == 0 and tried > 10
    assert _ring({2: 1}, 1, 2) and _ring({2: 3, 3: 1}, 1, 2) and not _ring({2: 0}, 1, 2)
    assert not _ring({}, 1, 2) and not _ring({2: 3}, 1, 0)


@pytest.mark.slow
def test_bar_of_holes_past_a_hole_and_a_dead_end_reflex_hop():
    """A bar of five holes along the lattice lines, l = 0.35 at 63 degrees: every choice at all
    36 offsets failed, and it needs both of these (without either it is still refused).  A
    stacked part beside a hole ran on past it beside the strip that begins above the hole, and
    the walk never came back down its east side (laps through the pipes until it reached a
    pipe's mouth a third time); in the planner's last pass that strip is folded with it
    (fold._paired_past, Walk.pair_past).  And a reflex hop whose next hop had its apex at the
    hop's own apex stopped the walk ('climbing stuck'); now it goes round by the previous apex
    (fold._reflex_dead_end)."""
    res = plan_shape(BAR, 0.35, 63.0)
    rep = verify_plan(res.plan, BAR)
    assert rep.ok, rep.failures
    assert rep.holes == 5 == rep.shape_holes
    assert res.plan.meta["fold"]["patterns"]["paired"] > 0


def test_last_pass_reruns_only_walks_that_met_a_stacked_part_past_a_hole(monkeypatch):
    """The planner's third pass (Walk.pair_past) re-runs only the (offset, pipe choice) whose walk
    failed after meeting the configuration it changes; the others would fail the same way."""
    import host_planner.planner as planner
    from host_planner.errors import PlannerError

    calls = []

    def fake(membership, frame, *, pipes=(), pair_past=False, **kw):
        calls.append(pair_past)
        e = planner.FoldError("stuck")
        e.pair_past_chances = 1 if len(calls) == 3 else 0  # only the third walk met one
        raise e

    monkeypatch.setattr(planner, "plan_fold", fake)
    with pytest.raises(PlannerError):
        planner.plan_shape(builtin_shape("annulus"), 0.6, 0.0)
    first = calls.index(True)
    # the last pass re-ran that one walk alone; then the lattice turned by 180 degrees was
    # tried (its walks met no such part: none re-run)
    assert not any(calls[:first]) and first > 36 and calls[first:].count(True) == 1
    assert len(calls) - first - 1 == first

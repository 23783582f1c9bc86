"""Shapes with holes folded online in process: a ring whose hole the walk folds round, round
holes whose pipe the walk finds by probe (host_planner.online_pipes), a hole a column wide it
goes round without a pipe, a pipe that can no longer be filled, where it halts early
(PipeError), holes it cannot reach, where it halts cleanly (ShutOutError) instead of climbing
on, and the walk given the offline planner's pipes (OnlineFolder.add_pipe), which folds them.
Everything else the walk learns by probe."""
import pytest
import shapely
from shapely.geometry import Point, box

from chainfold.holed_shapes import named
from chainfold.sim.online import operator_base
from host_planner.fold import FoldError, fold_components
from host_planner.online import (
    SHUT_OUT_DEG,
    HoleCoveredError,
    OnlineFolder,
    OnlineResult,
    PipeError,
    ShutOutError,
    fold_online,
    probe_component,
    sensing_index,
)
from host_planner.pipes import pipe_choices
from host_planner.plan import Plan
from host_planner.sublattice import ShapeMembership
from host_planner.verify import verify_plan

RING = box(0, 0, 6, 6).difference(box(2, 2, 4, 4))
ANNULUS = Point(0, 0).buffer(4, 64).difference(Point(0, 0).buffer(1.6, 32))


def _sense(poly):
    shapely.prepare(poly)
    return lambda x, y: bool(shapely.contains_xy(poly, x, y))


def _frame(poly, l):
    return operator_base(poly, l).frame(l)


def test_square_ring_folds_online_and_verifies():
    """The lattice lines run along the ring's sides: the walk goes round the hole as it
    folds and the plan passes the verifier against the shape (hole check included), with no
    probe beyond l."""
    fr = _frame(RING, 0.5)
    res, log = fold_online(_sense(RING), fr)
    assert isinstance(res, OnlineResult)
    # the hole's neighbours left unsensed are shut in: no lap round the structure for them
    assert res.stats["stop"] == "shut in"
    assert res.stats["links"] == 520
    assert res.stats["components"] == ShapeMembership(RING, fr).n_components
    assert res.stats["probe_reach_violations"] == 0
    assert max(e[3] for e in log) <= 1.0 + 1e-9
    plan = Plan.from_lattice_chain(res.chain, res.labels, fr)
    assert verify_plan(plan, shape=RING).ok


def test_round_hole_halts_when_shut_out():
    """Not finding pipes (find_pipes off), round the annulus's hole the structure closes
    before the components beside the hole are folded: the walk halts after going round
    without progress, naming what is left, not after its step bound (thousands of climbing
    steps).  With the pipe rule on the same fold succeeds (below)."""
    fr = _frame(ANNULUS, 0.5)
    with pytest.raises(ShutOutError) as ei:
        fold_online(_sense(ANNULUS), fr, find_pipes=False)
    e = ei.value
    assert isinstance(e, FoldError)
    msg = str(e)
    assert "\n" not in msg and "hole" in msg and f"{SHUT_OUT_DEG:.0f} degrees" in msg
    assert e.left, "components sensed in are left unfolded"
    # every component left is inside the hole's ring (radius 1.6 .. 4): within the annulus,
    # nearer the hole than the outer boundary
    pts = [fr.feature_points_world([c], [j])[0] for c, j in e.left]
    for p in pts:
        r = min(float(Point(x, y).distance(Point(0, 0))) for x, y in p)
        assert r < 2.8, (e.left, r)

    # the halt comes within a few laps of the boundary: without it the walk climbed on to its
    # step bound (20 x folded + 1000 steps, each laying one or two links)
    n_links = int(msg.split(" after ")[1].split()[0])
    folded = ShapeMembership(ANNULUS, fr).n_components - len(e.left)
    assert n_links < 20 * folded + 1000


def _offline_pipes(poly, fr, m):
    """The first pipe set of the offline planner's choices that the offline walk folds from
    this placement, with that walk."""
    for pipes in pipe_choices(poly, m, fr, limit=4):
        try:
            return pipes, fold_components(m, (0, 0, m.run_end(0, 0, +1)), m.n_components,
                                          pipes=pipes, batch=False)
        except FoldError:
            continue
    raise AssertionError("no pipe choice folds offline")


def _fold_with_pipes(poly, fr, pipes):
    folder = OnlineFolder(fr, find_pipes=False)  # the offline planner's pipes only
    for p in pipes:
        folder.add_pipe(*p)
    sense, log, folded = _sense(poly), [], 1
    while True:
        r = folder.step()
        if isinstance(r, OnlineResult):
            return folder, r, log
        k = sensing_index(fr, r.c, r.j, r.chain, folded)
        folded = max(folded, k + 1)
        folder.answer(r.c, r.j, probe_component(fr, r.c, r.j, r.chain[k], sense, log),
                      at=folded)


@pytest.mark.parametrize("name,poly,l", [("annulus r 1.6..4", ANNULUS, 0.5),
                                         ("hole near boundary", None, 0.8)])
def test_online_walk_with_its_pipes_folds_the_hole(name, poly, l):
    """Given the pipes, the online walk climbs into each hole, folds round it and fills the
    pipe on its way out: every component is folded, the pipe rows left open are the hole's,
    the plan passes the verifier against the shape, and no probe reaches beyond l."""
    poly = named()[name] if poly is None else poly
    fr = _frame(poly, l)
    m = ShapeMembership(poly, fr)
    pipes, off = _offline_pipes(poly, fr, m)
    folder, res, log = _fold_with_pipes(poly, fr, pipes)
    w = folder.w
    assert not w.pipes and not w.pipe_cells  # every pipe filled (or its open rows dropped)
    assert len(w.folded) + len(w.dropped) == m.n_components
    assert w.dropped == off.dropped  # the same pipe rows left open as offline
    assert all(m.contains(*k) for k in w.folded)
    assert max(e[3] for e in log) <= 1.0 + 1e-9
    plan = Plan.from_lattice_chain(res.chain, res.labels, fr)
    assert verify_plan(plan, shape=poly).ok
    assert res.chain[:len(off.chain)] == off.chain, "offline, then the climbing tail"


def test_add_pipe_refuses_rows_folded_or_cut():
    fr = _frame(ANNULUS, 0.5)
    folder = OnlineFolder(fr)
    folder.add_pipe(3, 6, 11, +1)
    with pytest.raises(ValueError, match="cut already"):
        folder.add_pipe(3, 11, 12, -1)
    with pytest.raises(ValueError, match="mouth"):
        folder.add_pipe(5, 0, 1, 0)
    with pytest.raises(ValueError, match=r"lo\.\.hi"):
        folder.add_pipe(5, 2, 1, -1)
    assert folder.w.pipes == {0: (3, 6, 11, 1)}
    assert not folder.w.pair  # its question about the strip beside is beyond reach l


def test_the_walk_finds_the_pipe_of_a_round_hole_by_probe():
    """No pipe given: the walk meets the annulus's column again above the gap it folded
    below, cuts the pipe there, climbs down beside it into the hole, folds round it and fills
    the pipe on its way out; the plan passes the verifier (the hole kept), no probe beyond l."""
    fr = _frame(ANNULUS, 0.5)
    res, _log = fold_online(_sense(ANNULUS), fr)
    assert len(res.stats["pipes_found"]) == 1
    c, lo, hi, mouth = res.stats["pipes_found"][0]
    assert mouth == 1 and lo <= hi
    m = ShapeMembership(ANNULUS, fr)
    assert res.stats["components"] >= m.n_components - (hi - lo + 1)  # open pipe rows at most
    assert all(m.contains(c, k) for k in range(lo, hi + 1))  # the pipe's rows are in
    assert res.stats["probe_reach_violations"] == 0
    plan = Plan.from_lattice_chain(res.chain, res.labels, fr)
    rep = verify_plan(plan, shape=ANNULUS)
    assert rep.ok and rep.holes == 1


def _fold_verified(poly, l):
    fr = _frame(poly, l)
    res, log = fold_online(_sense(poly), fr)
    rep = verify_plan(Plan.from_lattice_chain(res.chain, res.labels, fr), shape=poly)
    return res, log, rep


def test_a_hole_a_column_wide_folds_round_without_a_pipe():
    """holed(0) at l = 0.8: the hole is a column wide and the wall beside it (the next column
    east) has no gap, so the walk cuts no pipe there (a pipe into it was filled over the hole
    and the walk halted); it goes round the hole and the plan keeps it."""
    from chainfold.holed_shapes import holed

    res, log, rep = _fold_verified(holed(0), 0.8)
    assert res.stats["links"] == 2727  # 2,778 before the walk stopped on a shut-in frontier
    assert "pipes_found" not in res.stats
    assert rep.ok and rep.holes == 1
    assert max(e[3] for e in log) <= 1.0 + 1e-9


def test_a_pipe_needs_a_gap_in_the_wall_too():
    """holed(6) at l = 0.8: without a gap in the wall beside it, the walk cut a pipe in column
    9 (rows -2..8) and halted at its top; with the gap required it cuts one in column 8
    (rows -2..9), after one in column 12 (rows -5..7) into the other hole, and the plan
    passes the verifier with both holes kept, no probe beyond l.  (Only the second pipe was
    listed until pipe ids were no longer reused.)"""
    from chainfold.holed_shapes import holed

    res, _log, rep = _fold_verified(holed(6), 0.8)
    assert res.stats["links"] == 2784  # 3,017 before the walk stopped on a shut-in frontier
    assert res.stats["pipes_found"] == [[12, -5, 7, 1], [8, -2, 9, 1]]
    assert res.stats["pipes_released"] == 0
    assert rep.ok and rep.holes == 2
    assert res.stats["probe_reach_violations"] == 0


def test_a_pipe_that_can_no_longer_be_filled_halts_early():
    """two holes at l = 0.8: the pipe cut in column 12 is filled by column 11 folded up past
    it from the hole; the walk comes out of the hole west of column 11 instead (it folds
    column 10 up beside it).  Nothing can fill the pipe any more: the walk halts there,
    naming the pipe, after 1,553 of the 2,366 links the offline walk needs (it used to go on
    round the whole outside and halt at the pipe's top after 2,406 links folded)."""
    poly = named()["two holes"]
    with pytest.raises(PipeError) as ei:
        fold_online(_sense(poly), _frame(poly, 0.8))
    e = ei.value
    assert isinstance(e, FoldError)
    assert e.pipe == (12, 5, 17, 1)
    assert (e.links_folded, e.links_planned) == (1553, 1554)
    assert str(e) == (
        "the walk came out of the hole reached through the pipe in column 12 (rows 5..17) "
        "west of column 11 without folding that column beside the pipe: nothing can fill the "
        "pipe any more (halted after 1554 links; try a smaller link length)")


def test_the_fill_check_lets_a_walk_still_in_the_hole_go_on():
    """holed(20) at l = 1.0: the walk folds column 9 up beside a fill strip (column 10) that is
    hole but for the pipe's top row; with the tip at the pipe's top row and no fill row folded
    the check must not halt (the walk is still in the hole): it later folds that top row from
    above with the pipe's, leaves the rest of the pipe open, and the plan keeps the holes."""
    from chainfold.holed_shapes import holed

    res, _log, rep = _fold_verified(holed(20), 1.0)
    assert res.stats["links"] == 1723
    assert res.stats["pipes_found"] == [[11, 10, 14, 1], [8, 2, 12, 1]]
    assert rep.ok and rep.holes == len(holed(20).interiors)


def test_a_hole_the_climb_would_cover_halts_naming_the_pipe():
    """holed(1) at l = 0.9: the climb round the hole reached through the pipe in column 5
    covers it, which the verifier would refuse.  The walk halts when the pipe is filled,
    naming it, with no plan."""
    from chainfold.holed_shapes import holed

    poly = holed(1)
    with pytest.raises(PipeError, match=r"pipe in column 5 \(rows 8\.\.12\) covered it") as ei:
        fold_online(_sense(poly), _frame(poly, 0.9))
    assert ei.value.pipe == (5, 8, 12, 1)
    assert "\n" not in str(ei.value)


def test_a_fold_that_would_join_two_holes_halts_before_it_is_done():
    """disc3 at l = 1.0: the walk found one pipe (column 7) and folded the rest round two
    holes through a strip it never sensed (column 4, rows 1..7, between folded columns 3 and
    5): one face of the structure holds both, and the plan it used to report done had 2
    holes for the shape's 3 (the verifier refused it).  It halts now, naming the hole, from
    the sensed answers only."""
    poly = named()["disc3"]
    with pytest.raises(HoleCoveredError) as ei:
        fold_online(_sense(poly), _frame(poly, 1.0))
    e = ei.value
    assert isinstance(e, FoldError) and e.component == (4, 0)
    assert (e.links_folded, e.links_planned) == (1181, 1182)  # (1304, 1321) before lapping
    assert str(e) == (
        "the climb round the hole at component (4, 0) (sensed out, shut in by the folded "
        "components) would join it with another hole of the shape in one hole of the "
        "structure: no pipe found for it (halted after 1182 links; try a smaller link length)")


@pytest.mark.parametrize("seed,l,component", [(1, 1.0, (4, -3)), (21, 1.0, (4, -1))])
def test_folds_the_verifier_refused_for_their_holes_halt(seed, l, component):
    """holed(1) and holed(21) at l = 1.0 reported folds whose structure had fewer holes than
    the shape (a strip sensed in left unfolded between two holes joins them); both halt."""
    from chainfold.holed_shapes import holed

    poly = holed(seed)
    with pytest.raises(HoleCoveredError, match="would join it with another hole") as ei:
        fold_online(_sense(poly), _frame(poly, l))
    assert ei.value.component == component


def test_cli_runs_online_on_a_shape_with_a_hole(tmp_path, capsys):
    """`chainfold run --online` no longer refuses holes: the square ring (the walk goes round
    its hole) folds over the simulated bus and the report says so."""
    import json

    from chainfold import cli

    rep = tmp_path / "r.json"
    rc = cli.main(["run", "POLYGON ((0 0, 6 0, 6 6, 0 6, 0 0), (2 2, 4 2, 4 4, 2 4, 2 2))",
                   "--online", "-l", "0.5", "--links", "900", "--report", str(rep)])
    err = capsys.readouterr().err
    assert rc == 0, err
    got = json.loads(rep.read_text())
    assert got["ok"] and got["online"]


SMALL_RING = Point(0, 0).buffer(3.2, 64).difference(Point(0, 0).buffer(1.3, 32))


def test_pipe_found_over_the_bus_keeps_the_fault_guarantee():
    """The small annulus over the simulated CAN bus, its pipe found by probe: the same chain
    as in process, also with 30 % of the PROBE_RESULTs and 10 % of the FOLD_DONEs and ACKs
    lost (retried, never guessed); a stuck link halts the fold cleanly, naming the link."""
    from chainfold.sim.online import run_online

    l = 0.45
    fr = _frame(SMALL_RING, l)
    res, _log = fold_online(_sense(SMALL_RING), fr)
    assert res.stats["pipes_found"], "the ring needs a pipe"
    lossy = run_online(SMALL_RING, l, links=700, seed=3, offline=False,
                       faults="loss=0.3/fn=PROBE_RESULT,loss=0.1/fn=FOLD_DONE|ACK")
    assert lossy["ok"] and lossy["world_ok"], lossy["reason"]
    assert lossy["faults"]["probe_retries"] > 0
    assert [tuple(v) for v in lossy["_chain"]] == [tuple(v) for v in res.chain]
    assert verify_plan(Plan.from_lattice_chain(lossy["_chain"], None, fr), shape=SMALL_RING).ok
    stuck = run_online(SMALL_RING, l, links=700, seed=3, offline=False,
                       faults="node=300:stuck@FOLD_DONE:299")
    assert not stuck["ok"] and stuck["outcome"] != "folded"
    assert "300" in stuck["reason"] and "\n" not in stuck["reason"]

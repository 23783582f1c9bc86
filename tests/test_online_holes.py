"""Shapes with holes folded online in process: a ring whose hole the walk folds round, round
holes it cannot reach, where it halts cleanly (ShutOutError) instead of climbing on, and the
walk given its pipes (OnlineFolder.add_pipe), which folds them.

The pipes here come from the offline planner (host_planner.pipes, from the shape): the online
walk does not find them yet.  Everything else the walk learns by probe."""
import pytest
import shapely
from shapely.geometry import Point, box

from chainfold.holed_shapes import named
from chainfold.sim.online import operator_base
from host_planner.fold import FoldError, fold_components
from host_planner.online import (
    SHUT_OUT_DEG,
    OnlineFolder,
    OnlineResult,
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
    assert res.stats["stop"] in ("frontier", "lap")
    assert res.stats["components"] == ShapeMembership(RING, fr).n_components
    assert res.stats["probe_reach_violations"] == 0
    assert max(e[3] for e in log) <= 1.0 + 1e-9
    plan = Plan.from_lattice_chain(res.chain, res.labels, fr)
    assert verify_plan(plan, shape=RING).ok


def test_round_hole_halts_when_shut_out():
    """Round the annulus's hole the structure closes before the components beside the hole
    are folded: the walk halts after going round without progress, naming what is left, not
    after its step bound (thousands of climbing steps)."""
    fr = _frame(ANNULUS, 0.5)
    with pytest.raises(ShutOutError) as ei:
        fold_online(_sense(ANNULUS), fr)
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
    folder = OnlineFolder(fr)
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


@pytest.mark.parametrize("shape", ["annulus", "POLYGON ((0 0, 6 0, 6 6, 0 6, 0 0), "
                                              "(2 2, 4 2, 4 4, 2 4, 2 2))"])
def test_cli_refuses_online_holes_in_one_line(shape, capsys):
    """The walk does not find its pipes: `chainfold run --online` refuses any shape with a
    hole before a link moves, in one line, exit 2 (a square ring that the walk happens to
    fold round included: nothing tells the host beforehand)."""
    from chainfold import cli

    rc = cli.main(["run", shape, "--online", "-l", "0.5", "--links", "900"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1
    assert "does not fold shapes with holes yet" in err and "Traceback" not in err

"""Shapes with holes folded online in process: a ring whose hole the walk folds round, and
round holes it cannot reach, where it halts cleanly (ShutOutError) instead of climbing on."""
import pytest
import shapely
from shapely.geometry import Point, box

from chainfold.sim.online import operator_base
from host_planner.fold import FoldError
from host_planner.online import SHUT_OUT_DEG, OnlineResult, ShutOutError, fold_online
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

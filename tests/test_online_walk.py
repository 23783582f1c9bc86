"""Online fold walk in process: probe-driven membership gives the offline plan (small shapes)."""
import pytest
import shapely
from shapely.geometry import Point, Polygon

from host_planner.online import (NeedMembership, OnlineFolder, OnlineResult, compare_chains,
                                 fold_online, start_from_membership)
from host_planner.plan import Plan
from host_planner.planner import plan_shape
from host_planner.verify import verify_plan

ELL = Polygon([(0, 0), (6, 0), (6, 2.2), (2.2, 2.2), (2.2, 6), (0, 6)])
CRESCENT = Point(0, 0).buffer(3.2, 32).difference(Point(1.6, 0.6).buffer(2.2, 32))
U = Polygon([(0, 0), (7, 0), (7, 5), (5, 5), (5, 2), (2, 2), (2, 5), (0, 5)])
SHAPES = {"disc": (Point(0, 0).buffer(3.0, 32), None), "ell": (ELL, 0.5),
          "crescent": (CRESCENT, 0.45), "u": (U, 0.5)}


def _sense(poly):
    shapely.prepare(poly)
    return lambda x, y: bool(shapely.contains_xy(poly, x, y))


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_online_is_offline_plus_a_climbing_tail(name):
    """Probe reach l: the online chain is the offline chain, then the climb that certifies that
    nothing is left (identical when the last fold closes the frontier)."""
    poly, l = SHAPES[name]
    off = plan_shape(poly, l)
    assert len(off.fold.chain) - 1 < 800  # keep CI fast
    res, log = fold_online(_sense(poly), off.frame, start_from_membership(off.membership))
    cmp = compare_chains(res.chain, off.fold.chain)
    assert cmp["offline_is_prefix"], (name, cmp, res.stats)
    n_off = len(off.fold.chain) - 1
    assert all(lab == "climb" for lab in res.labels[n_off:])
    assert res.stats["stop"] == "frontier" and res.stats["unsensed_frontier"] == 0
    assert res.stats["components"] == off.membership.n_components
    rep = verify_plan(Plan.from_lattice_chain(res.chain, res.labels, off.frame), shape=poly)
    assert rep.ok, rep
    assert res.stats["probes"] == len(log) > 0


@pytest.mark.parametrize("name", ["disc"])
def test_online_identical_to_offline(name):
    poly, l = SHAPES[name]
    off = plan_shape(poly, l)
    res, _ = fold_online(_sense(poly), off.frame, start_from_membership(off.membership), reach=2.0)
    assert compare_chains(res.chain, off.fold.chain)["identical"], res.stats
    assert verify_plan(Plan.from_lattice_chain(res.chain, res.labels, off.frame), shape=poly).ok


def test_questions_come_with_a_prefix_of_the_final_chain():
    poly, l = SHAPES["ell"]
    off = plan_shape(poly, l)
    sense = _sense(poly)
    from host_planner.online import probe_component
    folder = OnlineFolder(start_from_membership(off.membership), frame=off.frame)
    prefixes = []
    while True:
        r = folder.step()
        if isinstance(r, OnlineResult):
            break
        assert isinstance(r, NeedMembership)
        prefixes.append(r.chain)
        folder.answer(r.c, r.j, probe_component(off.frame, r.c, r.j, r.chain[-1], sense))
    final = [tuple(v) for v in r.chain]
    for p in prefixes:
        assert [tuple(v) for v in p] == final[: len(p)]
    assert [len(p) for p in prefixes] == sorted(len(p) for p in prefixes)


def test_lap_rule_stops_on_a_convex_shape():
    poly, l = SHAPES["disc"]
    off = plan_shape(poly, l)
    res, _ = fold_online(_sense(poly), off.frame, start_from_membership(off.membership), stop="lap")
    cmp = compare_chains(res.chain, off.fold.chain)
    assert cmp["offline_is_prefix"] and res.stats["stop"] == "lap"
    assert verify_plan(Plan.from_lattice_chain(res.chain, res.labels, off.frame), shape=poly).ok

"""The online walk stops once what is left unsensed is shut in, out of its reach
(host_planner.online_pipes.PipeFinder._frontier_shut_in).

Regression: ``holed(3)`` at l = 0.9 reported a fold the verifier refused (a link 3.01 l
outside the shape).  Everything sensed in was folded and the two neighbours left unsensed lay
in a small hole the structure had shut in; nothing could sense them, and the walk lapped its
structure for the 720 degrees of the lap bound, climbing a second layer over the first.  Since
the climbing fixes of fold.py (_notch_corner, _outer_prev) the lap no longer got stuck on the
way, so the fold was reported done.  Now the walk stops as soon as every neighbour left is shut
in beside a component sensed out, with its sensing vertices off the boundary the walk climbs.
"""
import shapely

from chainfold.holed_shapes import holed
from chainfold.sim.online import operator_base
from host_planner.online import OnlineFolder, OnlineResult, probe_component, sensing_index
from host_planner.online_pipes import _shut_in_beside_out
from host_planner.plan import Plan
from host_planner.verify import verify_plan


def _fold(poly, l):
    fr = operator_base(poly, l).frame(l)
    shapely.prepare(poly)
    sense = lambda x, y: bool(shapely.contains_xy(poly, x, y))  # noqa: E731
    f = OnlineFolder(fr)
    folded = 1
    while not isinstance(r := f.step(), OnlineResult):
        k = sensing_index(fr, r.c, r.j, r.chain, folded)
        folded = max(folded, k + 1)
        f.answer(r.c, r.j, probe_component(fr, r.c, r.j, r.chain[k], sense), at=folded)
    return f, r, fr


def test_holed3_at_09_stops_when_the_rest_is_shut_in_and_verifies():
    poly = holed(3)
    f, res, fr = _fold(poly, 0.9)
    assert res.stats["stop"] == "shut in"
    assert res.stats["links"] == 2142  # was 2,376, the last 210 a lap and a half for nothing
    assert sorted(f.m.frontier) == [(6, 7), (6, 8)]  # in the hole west of column 7
    assert f.m.known[(7, 7)] is False and f.m.known[(7, 8)] is False
    assert {(5, 7), (5, 8), (6, 9)} <= f.w.folded
    # both pipes listed (the second one's id reused the first's and overwrote it)
    assert res.stats["pipes_found"] == [[10, -3, 8, 1], [6, 7, 12, 1]]
    rep = verify_plan(Plan.from_lattice_chain(res.chain, res.labels, fr), shape=poly)
    assert rep.ok and rep.holes == len(poly.interiors) == 2
    assert rep.coverage_out < 2.1  # 2.01 l; was 3.01 l, the second climbing layer


# a hole two rows high in column 5 shut in by the components round it
_RING = {(c, j) for c in (4, 5, 6) for j in (4, 5, 6, 7)} - {(5, 5), (5, 6)}


def test_shut_in_beside_a_component_sensed_out():
    assert _shut_in_beside_out(_RING, {(5, 6): False}, {(5, 5)})
    assert _shut_in_beside_out(_RING, {(5, 5): False}, {(5, 6)})


def test_not_shut_in_when_open_or_when_nothing_is_sensed_out():
    # nothing sensed out in the region: no evidence of a hole
    assert not _shut_in_beside_out(_RING, {}, {(5, 5)})
    assert not _shut_in_beside_out(_RING, {(5, 6): True}, {(5, 5)})
    # an opening in the wall (column 6, row 5), to the outside of the structure's box
    assert not _shut_in_beside_out(_RING - {(6, 5)}, {(5, 6): False}, {(5, 5)})
    # on the structure's box: beyond it is the outside
    assert not _shut_in_beside_out(_RING, {(5, 6): False}, {(5, 5), (3, 5)})


def test_a_neighbour_sensed_from_the_boundary_the_walk_climbs_is_not_out_of_reach():
    """The same end state, one more neighbour left unsensed whose A(j) or B(j) is a vertex
    of the outer boundary ten edges on from the tip: the walk could still climb there and
    sense it, so it must not stop (the shut-in flood's answer forced to yes)."""
    f, _res, _fr = _fold(holed(3), 0.9)
    w = f.w
    tip, prev = w.chain[-1], w.chain[-2]
    assert f._frontier_shut_in(tip, prev)
    u, p = tip, prev
    for _ in range(10):
        u, p = w.next_boundary(u, p), u
    k = (u[0] // 2, u[1] // 2)  # u is A(k) or B(k)
    f.m.frontier.add(k)
    f._shut_key, f._shut_ok = (len(w.folded), len(f.m.known), len(f.m.frontier)), True
    assert not f._frontier_shut_in(tip, prev)
    f.m.frontier.discard(k)
    f._shut_key = None
    assert f._frontier_shut_in(tip, prev)

"""'internal: climbing stuck' in the walk round shapes with holes (issue 17), two causes.

* A dead-end corner: a notch closed by a link u -> v, the point o beyond it touching the link
  before u and the next hop's apex, left o with four laid neighbours in a row; the next lap
  climbed into o and could only leave it straight on (fold._notch_corner: climb over u -> v).
* A pattern handed back a previous vertex on the wrong side of a zig-zag laid before: the hop
  from there went through a laid link (fold._outer_prev: go on from the outside).
"""
from __future__ import annotations

import itertools

import pytest
import shapely

from chainfold.holed_shapes import holed, named
from chainfold.sim.online import operator_base
from host_planner.fold import Walk, _notch_corner
from host_planner.lattice import DIRECTION_OF
from host_planner.online import fold_online
from host_planner.plan import Plan
from host_planner.verify import verify_plan


class _Nothing:
    """Membership of an empty sub-lattice: every edge is free for climbing."""

    def contains(self, c: int, j: int) -> bool:
        return False


def _walk(*paths, rigid=()):
    w = Walk(_Nothing())
    w.chain = [(0, 0)]
    for path in paths:
        for u, v in itertools.pairwise(path):
            d = DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]
            w.adj[u] = w.adj.get(u, 0) | 1 << d
            w.adj[v] = w.adj.get(v, 0) | 1 << (d + 3) % 6
            w.rigid |= {u, v}
    w.rigid |= set(rigid)
    return w


# the corner of 'two holes' at l = 1.0, lap one: the walk came down (7, 33) -> (7, 31) and is
# about to link (7, 31) -> (6, 30) across the notch at (7, 29); the next hop, over
# (6, 30) -> (5, 29), puts its apex at (5, 31), beside o = (6, 32)
_WALL = [(7, 33), (7, 31), (7, 29), (6, 30), (5, 29)]


@pytest.mark.parametrize("apex", ["new", "rigid"])  # disc3 at l = 0.9: the step links to it
def test_a_notch_link_that_leaves_a_dead_end_corner_climbs_over_it(apex):
    w = _walk(_WALL, rigid=[(5, 31)] if apex == "rigid" else ())
    assert _notch_corner(w, (7, 31), (6, 30), (7, 33)) == (6, 32)


@pytest.mark.parametrize("case", ["hop away from o", "o laid", "p far from o"])
def test_a_notch_link_without_a_dead_end_corner_is_laid(case):
    w = _walk(_WALL)
    if case == "hop away from o":  # the next hop, over (6, 30) -> (6, 28), has its apex at (5, 29)
        w = _walk([*_WALL[:-1], (6, 28)])
    if case == "o laid":
        w = _walk(_WALL, [(6, 32), (6, 34)])
    p = (8, 32) if case == "p far from o" else (7, 33)
    assert _notch_corner(w, (7, 31), (6, 30), p) is None


@pytest.mark.parametrize(
    "name, l, links",
    [("two holes", 1.0, 1695), ("holed(6)", 1.0, 1855)],  # was: climbing stuck at link
)
def test_holed_shapes_that_got_stuck_fold_online_and_verify(name, l, links):
    poly = holed(6) if name == "holed(6)" else named()[name]
    fr = operator_base(poly, l).frame(l)
    shapely.prepare(poly)
    res, _log = fold_online(lambda x, y: bool(shapely.contains_xy(poly, x, y)), fr)
    assert res.stats["links"] == links
    rep = verify_plan(Plan.from_lattice_chain(res.chain, res.labels, fr), shape=poly)
    assert rep.ok and rep.holes == len(poly.interiors)

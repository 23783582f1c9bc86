"""'Climbing stuck' on the fine gear (chainfold.hard_shapes, l = r/4, 15 and 105 degrees): a
junction's far line reached a climbing layer that had gone round a gap of the sub-lattice, and
its last link walled the walk in beside the gap.  The walk now leaves that link out and goes on
round the outside (fold._foot_walled_in, host_planner.pockets)."""
from __future__ import annotations

import itertools

import pytest

from chainfold.hard_shapes import hard_shapes
from host_planner.fold import Walk, _start_strip, fold_components
from host_planner.lattice import DIRECTION_OF
from host_planner.plan import Plan
from host_planner.planner import lattice_offsets
from host_planner.pockets import in_pocket, outer_side, wedge_link
from host_planner.sublattice import ShapeMembership, make_frame
from host_planner.verify import verify_plan

GEAR = hard_shapes()["gear 20 fine"]
R = 0.8674454632026124  # r as the CLI estimates it (bench/shapes.py)


def _laid(*paths):
    """A walk with the links of ``paths`` (lattice vertices) laid, for the face helpers (only
    the used-edge bookkeeping, which is all they read)."""
    w = Walk(None)
    for path in paths:
        for u, v in itertools.pairwise(path):
            d = DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]
            w.adj[u] = w.adj.get(u, 0) | 1 << d
            w.adj[v] = w.adj.get(v, 0) | 1 << (d + 3) % 6
    return w


def test_an_open_rhombus_is_a_pocket_and_the_outside_is_not():
    # the rhombus (0,0) (0,2) (1,1) (1,-1), its diagonal (0,0)-(1,1) not laid
    w = _laid([(0, 0), (0, 2), (1, 1), (1, -1), (0, 0)])
    inside = wedge_link(w, (0, 0), (1, 1))  # the diagonal's direction lies in the rhombus
    assert inside == (1, -1) and in_pocket(w, inside, (0, 0))
    outside = wedge_link(w, (0, 0), (-1, 1))
    assert outside == (0, 2) and not in_pocket(w, outside, (0, 0))
    assert outer_side(w, (0, 0)) == (0, 2)  # the first link with the outside on its right
    assert not in_pocket(w, (0, 2), (0, 0), steps=3)  # not closed within 3 edges


def test_a_vertex_walled_in_on_every_side_has_no_outer_side():
    # a hexagon of six triangles round (0, 0), every spoke laid: each face is a closed
    # triangle, and the centre has no side on the outside
    ring = [(0, 2), (1, 1), (1, -1), (0, -2), (-1, -1), (-1, 1), (0, 2)]
    w = _laid(ring, *([(0, 0), p] for p in ring[:-1]))
    assert outer_side(w, (0, 0)) is None
    assert outer_side(w, (0, 2)) is not None


@pytest.mark.parametrize("angle, offset", [(15.0, 14), (15.0, 35), (105.0, 14)])
def test_fine_gear_walks_that_got_stuck_fold_and_verify(angle, offset):
    frame = list(lattice_offsets(make_frame(GEAR, R / 4, angle), offset + 1))[offset]
    m = ShapeMembership(GEAR, frame)
    m.check()
    w = fold_components(m, _start_strip(m), m.n_components)  # was: climbing stuck
    assert w.walled_in >= 1
    rep = verify_plan(Plan.from_lattice_chain(w.chain, w.labels, frame), GEAR)
    assert rep.ok, rep.failures
    assert rep.coverage_out <= 2.5 and rep.max_nonrigid <= 1


# --------------------------------------------------------------------------------------------
# junctions that fold on beside a neighbour ending below them (fold._paired_on)


def _walk(poly, l, angle, offset, pair_on):
    frame = list(lattice_offsets(make_frame(poly, l, angle), offset + 1))[offset]
    m = ShapeMembership(poly, frame)
    m.check()
    w = fold_components(m, _start_strip(m), m.n_components, pair_on=pair_on)
    return w, Plan.from_lattice_chain(w.chain, w.labels, frame)


def test_paired_junctions_climb_a_comb_once():
    """The deep comb at 75 degrees, l = r/4: its teeth cross the lattice lines at 15 degrees
    from square, so each strip of a tooth starts a little higher than the one before.  The
    junctions folded only the rows shared with the folded neighbour, a staircase cut off at one
    row, and the teeth's upper parts were folded laps later: the climbing reached 3.31 l out
    (beyond the verifier's 3 l).  Folding on beside the neighbour, 1.37 l."""
    poly = hard_shapes()["comb deep"]
    w0, plan0 = _walk(poly, 0.2, 75.0, 0, pair_on=0)
    w2, plan2 = _walk(poly, 0.2, 75.0, 0, pair_on=2)
    assert w0.patterns["paired"] == 0 < w2.patterns["paired"]
    rep0, rep2 = verify_plan(plan0, poly), verify_plan(plan2, poly)
    assert not rep0.ok and rep0.coverage_out > 3.0  # the piled-up laps
    assert rep2.ok, rep2.failures
    assert rep2.coverage_out <= 1.5 and rep2.max_nonrigid <= 1
    assert w2.counts["climb"] < w0.counts["climb"] / 2


@pytest.mark.parametrize("pair_on", [1, 2])
def test_paired_walks_on_random_combs_are_what_the_verifier_accepts(pair_on):
    """Random combs at random angles and offsets, walked pairing as the planner does: a walk
    that completes is rigid after every link with at most one nonrigid vertex, lays no lattice
    edge twice and covers the shape within 3 l both ways; one that does not is a one-line
    FoldError.  Enough of them pair and complete for the check to mean something."""
    import random

    from chainfold.hard_shapes import comb
    from host_planner.errors import LatticeError
    from host_planner.fold import FoldError

    rng = random.Random(4)
    done = paired = 0
    for _ in range(16):
        tooth, gap = rng.uniform(1.2, 2.4), rng.uniform(1.2, 2.4)
        poly = comb(teeth=rng.randint(3, 4), tooth=tooth, gap=gap, depth=rng.uniform(4, 8))
        l = min(tooth, gap) / 2 / rng.choice([4, 6])
        try:
            w, plan = _walk(poly, l, rng.uniform(0, 180), rng.randrange(3), pair_on)
        except (FoldError, LatticeError) as e:
            assert "\n" not in str(e)
            continue
        done += 1
        paired += w.patterns["paired"] > 0
        rep = verify_plan(plan, poly)
        assert rep.checks["rigid_steps"] and rep.checks["rigid_final"], rep.failures
        assert rep.max_nonrigid <= 1 and rep.checks["simple"] and rep.checks["lattice"]
        assert rep.coverage_in <= 3.0 and rep.coverage_out <= 3.0, rep.failures
    assert done >= 6 and paired >= 4

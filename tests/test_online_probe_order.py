"""The order in which the free link swings through a component's stations (probe_order)."""
import itertools
import random

import pytest

from host_planner.online import Base, StationAim, fresh_chain, probe_order, station_aims
from link_spec import LinkParams

MT = LinkParams().actuator.move_time
FRAME = Base(0.0, 0.0, -30.0).frame(1.0)
CHAIN = fresh_chain(0, 0, 3)


def _all_out_s(aims, start=0.0, covered=0.0):
    t, at = 0.0, start
    for i, a in enumerate(aims):
        sw = MT(round(a.aim_deg, 2) - at)
        t += max(0.0, sw - covered) if i == 0 else sw
        at = round(a.aim_deg, 2)
    return t


def test_from_a_short_diagonals_end_the_link_sweeps_instead_of_going_midpoint_first():
    """From p4 = A(0, 1), an end of component (0, 1)'s short diagonal: its midpoint at -60
    degrees (0.5 l), the centroids at -90 and -30 (0.577 l). Nearest first swings 60, 30,
    60 degrees; the sweep from the end nearer straight 30, 30, 30."""
    aims = station_aims(FRAME, CHAIN, 4, 0, 1)
    assert [(a.feature, round(a.aim_deg, 2)) for a in aims] == [(1, -60.0), (0, -90.0),
                                                                 (2, -30.0)]
    got = probe_order(aims, MT)
    assert [a.feature for a in got] == [2, 1, 0]
    assert _all_out_s(got) == pytest.approx(3 * MT(30.0))
    assert _all_out_s(aims) == pytest.approx(2 * MT(60.0) + MT(30.0))
    # held at -100 from a probe before: the sweep starts at the near end, -90
    assert [a.feature for a in probe_order(aims, MT, start_deg=-100.0)] == [0, 1, 2]


def test_a_first_swing_the_fold_before_hides_is_counted_only_beyond_it():
    """With the pre-swing under a 0.75 s fold, the first swing is free up to 0.75 s (a
    90-degree swing): from straight either end is hidden, and then two 30-degree swings."""
    aims = station_aims(FRAME, CHAIN, 4, 0, 1)
    got = probe_order(aims, MT, covered_s=0.75)
    assert _all_out_s(got, covered=0.75) == pytest.approx(2 * MT(30.0))
    # held at +60 (a probe of another component), a fold of 0.3 s before: -30 first
    got = probe_order(aims, MT, start_deg=60.0, covered_s=0.3)
    assert [a.feature for a in got] == [2, 1, 0]


@pytest.mark.parametrize("seed", range(4))
def test_never_slower_than_nearest_first_when_all_are_out(seed):
    """Over random stations, held angles and covers: the order's swings (all out) take no
    longer than nearest first's, or any other order's."""
    rnd = random.Random(seed)
    for _ in range(200):
        aims = [StationAim(k, rnd.uniform(-170, 170), rnd.uniform(0.4, 1.0)) for k in range(3)]
        start, cover = rnd.uniform(-170, 170), rnd.choice([0.0, rnd.uniform(0, 1)])
        got = probe_order(aims, MT, start, cover)
        assert sorted(a.feature for a in got) == [0, 1, 2]
        best = min(_all_out_s(p, start, cover) for p in itertools.permutations(aims))
        assert _all_out_s(got, start, cover) == pytest.approx(best, abs=1e-9)
        assert _all_out_s(got, start, cover) <= _all_out_s(aims, start, cover) + 1e-9

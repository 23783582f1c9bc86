"""Online fold walk in process: probe-driven membership gives the offline plan from the same
placement of the base (small shapes)."""
import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from chainfold.sim.online import offline_from_placement, operator_base
from host_planner.online import (
    NeedMembership,
    OnlineFolder,
    OnlineResult,
    compare_chains,
    fold_online,
)
from host_planner.plan import Plan
from host_planner.planner import default_link_length
from host_planner.verify import verify_plan

ELL = Polygon([(0, 0), (6, 0), (6, 2.2), (2.2, 2.2), (2.2, 6), (0, 6)])
CRESCENT = Point(0, 0).buffer(3.2, 32).difference(Point(1.6, 0.6).buffer(2.2, 32))
U = Polygon([(0, 0), (7, 0), (7, 5), (5, 5), (5, 2), (2, 2), (2, 5), (0, 5)])
SHAPES = {"disc": (Point(0, 0).buffer(3.0, 32), None), "ell": (ELL, 0.5),
          "crescent": (CRESCENT, 0.45), "u": (U, 0.5)}


def _sense(poly):
    shapely.prepare(poly)
    return lambda x, y: bool(shapely.contains_xy(poly, x, y))


class Placed:
    """A shape, the link length, the simulated operator's base and the offline walk from it."""

    def __init__(self, poly, l=None, angle=0.0):
        self.poly = poly
        self.l = default_link_length(poly)[0] if l is None else l
        self.base = operator_base(poly, self.l, angle - 30.0)
        self.frame = self.base.frame(self.l)
        self.m, self.off = offline_from_placement(poly, self.base, self.l)
        assert len(self.off.chain) - 1 < 800  # keep CI fast

    def fold(self, **kw):
        return fold_online(_sense(self.poly), self.frame, **kw)

    def verified(self, res) -> bool:
        plan = Plan.from_lattice_chain(res.chain, res.labels, self.frame)
        return verify_plan(plan, shape=self.poly).ok


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_online_is_offline_plus_a_climbing_tail(name):
    """Probe reach l: the online chain is the offline chain, then the climb that certifies that
    nothing is left (identical when the last fold closes the frontier)."""
    p = Placed(*SHAPES[name])
    res, log = p.fold()
    cmp = compare_chains(res.chain, p.off.chain)
    assert cmp["offline_is_prefix"], (name, cmp, res.stats)
    n_off = len(p.off.chain) - 1
    assert all(lab == "climb" for lab in res.labels[n_off:])
    assert res.stats["stop"] == "frontier" and res.stats["unsensed_frontier"] == 0
    assert res.stats["components"] == p.m.n_components
    assert p.verified(res)
    assert res.stats["probes"] == len(log) > 0


@pytest.mark.parametrize("name", ["disc"])
def test_online_identical_to_offline(name):
    p = Placed(*SHAPES[name])
    res, _ = p.fold(reach=2.0)
    assert compare_chains(res.chain, p.off.chain)["identical"], res.stats
    assert p.verified(res)


def test_questions_come_with_a_prefix_of_the_final_chain():
    p = Placed(*SHAPES["ell"])
    sense = _sense(p.poly)
    from host_planner.online import probe_component
    folder = OnlineFolder(p.frame)
    prefixes = []
    while True:
        r = folder.step()
        if isinstance(r, OnlineResult):
            break
        assert isinstance(r, NeedMembership)
        prefixes.append(r.chain)
        folder.answer(r.c, r.j, probe_component(p.frame, r.c, r.j, r.chain[-1], sense))
    final = [tuple(v) for v in r.chain]
    for p in prefixes:
        assert [tuple(v) for v in p] == final[: len(p)]
    assert [len(p) for p in prefixes] == sorted(len(p) for p in prefixes)


def test_lap_rule_stops_on_a_convex_shape():
    p = Placed(*SHAPES["disc"])
    res, _ = p.fold(stop="lap")
    cmp = compare_chains(res.chain, p.off.chain)
    assert cmp["offline_is_prefix"] and res.stats["stop"] == "lap"
    assert p.verified(res)


# --- the free link's reach: questions come with the climb step's certain first link ----------


def _blob(seed: int, amp: float) -> Polygon:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    r = np.ones_like(t)
    for m in range(2, 7):
        r += amp / m * rng.normal() * np.cos(m * t + rng.uniform(0, 2 * np.pi))
    return Polygon(np.c_[r * np.cos(t), r * np.sin(t)] * 10)


REACH_CASES = [(SHAPES[n][0], SHAPES[n][1], 0.0) for n in sorted(SHAPES)] + [
    (_blob(s, amp), lf, ang) for s, amp, lf, ang in
    [(1, 0.3, 1.8, 117.0), (2, 0.45, 1.8, 66.5), (3, 0.2, 1.8, 10.0), (4, 0.4, 1.8, 150.0),
     (5, 0.35, 1.8, 41.0)]]


@pytest.mark.parametrize("k", range(len(REACH_CASES)))
def test_every_probe_within_reach_and_the_link_ahead_is_laid(k, monkeypatch):
    """Reach l: every probe is within l of the tip it is sensed from (the walk's questions
    across zig-zag bands are sensed from the hop's apex, folded ahead), the result verifies and
    starts with the offline chain, and every link handed out ahead is the one the walk lays."""
    p = Placed(*REACH_CASES[k])
    ahead = []
    step = OnlineFolder.step

    def recording(self):
        r = step(self)
        if isinstance(r, NeedMembership) and r.ahead is not None:
            assert r.chain[-1] == r.ahead
            ahead.append((len(r.chain) - 1, r.ahead))
        return r

    monkeypatch.setattr(OnlineFolder, "step", recording)
    res, log = p.fold()
    assert res.stats["probe_reach_max"] <= 1.0 + 1e-9, res.stats
    assert res.stats["probe_reach_violations"] == 0 and max(e[3] for e in log) <= 1.0 + 1e-9
    assert ahead and res.stats["questions_with_link_ahead"] == len(ahead)
    chain = [tuple(v) for v in res.chain]
    assert all(chain[i] == v for i, v in ahead)
    assert compare_chains(res.chain, p.off.chain)["offline_is_prefix"]
    assert res.stats["stop"] == "frontier" and res.stats["unsensed_frontier"] == 0
    assert p.verified(res)


def _random_sublattice(seed: int) -> set:
    rng = np.random.default_rng(seed)
    comps = {(0, 0)}
    for _ in range(int(rng.integers(10, 90))):
        c, j = sorted(comps)[int(rng.integers(len(comps)))]
        dc, dj = [(0, 1), (0, -1), (1, 0), (-1, 0), (1, -1), (-1, 1)][int(rng.integers(6))]
        comps.add((c + dc, j + dj))
    return comps


@pytest.mark.parametrize("seed", range(0, 240, 40))
def test_dry_run_of_a_climb_step_contains_its_first_link(seed, monkeypatch):
    """``first_links`` over the answers the walk has not asked yet: the link the step really
    lays is always among them (so a single one is the link laid whatever the answers), the
    walk is unchanged by the dry run, and the plan is the one without it."""
    import host_planner.fold as fold
    from host_planner.fold import FoldError, plan_fold
    from host_planner.online import first_links
    from host_planner.sublattice import SetMembership

    real = fold.climb_step
    seen = {"steps": 0, "single": 0}

    def checked(w, tip, prev):
        if w.m.__class__ is not SetMembership:  # the dry run's own calls
            return real(w, tip, prev)
        known = dict(w._cache)  # what the walk has asked so far; the rest is unknown
        firsts = first_links(w, tip, prev, known)
        n0 = len(w.chain)
        out = real(w, tip, prev)
        assert len(w.chain) > n0 and w.chain[n0] in firsts, (tip, prev, firsts)
        seen["steps"] += 1
        seen["single"] += len(firsts) == 1
        return out

    for s in range(seed, seed + 40):
        m = SetMembership(_random_sublattice(s))
        try:
            plain = plan_fold(m)
        except FoldError:
            continue
        monkeypatch.setattr(fold, "climb_step", checked)
        try:
            again = plan_fold(m)
        finally:
            monkeypatch.setattr(fold, "climb_step", real)
        assert again.chain == plain.chain and again.labels == plain.labels
    assert seen["steps"] > 100 and 0 < seen["single"] < seen["steps"]


def test_a_link_ahead_the_walk_does_not_lay_is_caught(monkeypatch):
    """The driver checks every chain it hands out against what was folded: a wrong link ahead
    (here a forged one, folded by a host that folds the whole prefix) stops the fold."""
    p = Placed(*SHAPES["ell"])
    real = OnlineFolder._link_ahead

    def wrong(self, w, tip, prev):
        v = real(self, w, tip, prev)
        if v is None:
            return None
        for dx, dy in ((0, 2), (1, 1), (1, -1), (0, -2), (-1, -1), (-1, 1)):
            u = (tip[0] + dx, tip[1] + dy)
            if u != v and u != prev and not w.is_used(tip, u):
                return u
        return v

    monkeypatch.setattr(OnlineFolder, "_link_ahead", wrong)
    from host_planner.fold import FoldError
    with pytest.raises(FoldError, match="changed its chain"):
        p.fold(lazy=False)


def test_a_clockwise_tail_reaches_the_neighbours_behind_the_end():
    # the built-in ell: after the last fold the one unsensed neighbour left is behind the tip;
    # counter-clockwise the walk climbs 165 links round the structure to it, clockwise 12
    from chainfold.cmd_run import load_region
    poly = load_region("ell")
    l = default_link_length(poly)[0]
    frame = operator_base(poly, l).frame(l)
    _m, off = offline_from_placement(poly, operator_base(poly, l), l)
    res, _ = fold_online(_sense(poly), frame)
    ccw, _ = fold_online(_sense(poly), frame, tail=False)
    n_off = len(off.chain) - 1
    assert compare_chains(res.chain, off.chain)["offline_is_prefix"]
    assert compare_chains(ccw.chain, off.chain)["offline_is_prefix"]
    assert res.stats["clockwise_hops"] > 0 and ccw.stats["clockwise_hops"] == 0
    assert len(res.chain) - 1 <= 1.01 * n_off < len(ccw.chain) - 1
    assert all(lab == "climb" for lab in res.labels[n_off:])
    assert res.stats["unsensed_frontier"] == 0 and res.stats["components"] == _m.n_components
    plan = Plan.from_lattice_chain(res.chain, res.labels, frame)
    assert verify_plan(plan, shape=poly).ok


def test_the_clockwise_tail_links_across_a_pocket():
    # the disc: the first clockwise hop's apex is on the structure already (a pocket beside
    # the last strip's top); the hop links the rigid vertices and goes on clockwise
    p = Placed(*SHAPES["disc"])
    res, _ = p.fold()
    ccw, _ = p.fold(tail=False)
    n_off = len(p.off.chain) - 1
    assert compare_chains(res.chain, p.off.chain)["offline_is_prefix"]
    assert res.stats["clockwise_tails"] == 1 and res.stats["clockwise_hops"] > 0
    assert n_off < len(res.chain) - 1 < len(ccw.chain) - 1 - 20
    assert res.stats["unsensed_frontier"] == 0 and p.verified(res)


def test_the_tail_waits_when_the_unsensed_neighbours_run_along_a_column():
    from host_planner.online_tail import longest_column_run
    assert longest_column_run([]) == 0
    assert longest_column_run([(10, 9), (11, 6), (11, 7)]) == 2       # default's end: scattered
    assert longest_column_run([(5, 8), (5, 9), (5, 10), (5, 11), (0, -2)]) == 4  # a strip's side
    assert longest_column_run([(3, 1), (3, 3), (4, 2)]) == 1

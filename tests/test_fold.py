"""The fold walk: exact link orders for small sub-lattices, invariants over many shapes."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from host_planner.fold import FoldError, plan_fold
from host_planner.lattice import DIRECTION_OF
from host_planner.planner import plan_shape
from host_planner.sublattice import SetMembership
from host_planner.verify import verify_plan


def _check_chain(chain):
    """Independent minimal checks: lattice steps, no edge twice, at most one pending vertex."""
    used = set()
    rigid = {chain[0], chain[1]}
    pending = None
    for k in range(1, len(chain)):
        u, v = chain[k - 1], chain[k]
        assert (v[0] - u[0], v[1] - u[1]) in DIRECTION_OF, f"link {k} is not a lattice edge"
        e = (min(u, v), max(u, v))
        assert e not in used, f"edge {e} used twice"
        used.add(e)
        if k == 1:
            continue
        if v in rigid:
            if pending is not None:
                assert pending == u
                rigid.add(u)
                pending = None
        else:
            assert pending is None, f"two nonrigid vertices after link {k}"
            pending = v
    assert pending is None, "final structure not rigid"
    return used


def test_single_component_is_the_five_link_parallelogram():
    r = plan_fold(SetMembership([(0, 0)]))
    assert r.chain == [(0, 0), (1, -1), (1, 1), (0, 0), (0, 2), (1, 1)]
    assert r.labels == ["strip:0,0"] * 5


def test_fresh_strip_of_three_exact_order():
    r = plan_fold(SetMembership([(0, 0), (0, 1), (0, 2)]))
    # A0 B-1 B0 A0, then per row A(j+1) B(j) B(j+1) A(j+1), then A3 B2  (4k+1 = 13 links)
    assert r.chain == [
        (0, 0), (1, -1), (1, 1), (0, 0),
        (0, 2), (1, 1), (1, 3), (0, 2),
        (0, 4), (1, 3), (1, 5), (0, 4),
        (0, 6), (1, 5),
    ]
    assert len(r.chain) - 1 == 4 * 3 + 1


def test_two_strips_zigzag_then_strip_exact():
    # column 0 rows 0..1 (fresh strip), then the walk climbs around it counter-clockwise and
    # reaches column 1 rows 0..1 at the foot of their zig-zag.
    r = plan_fold(SetMembership([(0, 0), (0, 1), (1, 0), (1, 1)]))
    _check_chain(r.chain)
    assert r.chain == [
        # the fresh strip, then climbing over its top, down its west side, round its foot
        (0, 0), (1, -1), (1, 1), (0, 0), (0, 2), (1, 1), (1, 3), (0, 2), (0, 4), (1, 3),
        (1, 5), (0, 4), (-1, 3), (0, 2), (-1, 1), (0, 0), (0, -2), (1, -1),
        (2, 0), (1, 1), (2, 2),  # zig-zag up: A(0), Bp(0), A(1)
        (2, 0), (3, 1), (2, 2),  # row 0: A(0) B(0) A(1)
        (1, 3), (2, 4),  # zig-zag top: Bp(1), A(2)
        (2, 2), (3, 3),  # row 1: A(1), B(1)
        (3, 1), (3, -1), (2, 0),  # straight down the far line, back to the zig-zag's foot
    ]
    kinds = [lab.split(":")[0] for lab in r.labels]
    assert kinds.count("zigzag") == 5  # 2*rows + 1
    assert kinds.count("climb") == 8
    assert r.stats["patterns"] == {
        "fresh": 1,
        "zigzag+strip": 1,
        "stacked": 0,
        "hanging": 0,
        "paired": 0,
    }


def test_stacked_and_hanging_parts_are_folded():
    # column 1 longer than column 0 at both ends: rows -2..4 next to rows 0..2
    comps = [(0, j) for j in range(0, 3)] + [(1, j) for j in range(-2, 5)]
    r = plan_fold(SetMembership(comps))
    used = _check_chain(r.chain)
    assert r.stats["patterns"]["stacked"] == 1
    assert r.stats["patterns"]["hanging"] == 1
    # every component's short diagonal A(j)B(j) is a link
    for c, j in comps:
        a, b = (2 * c, 2 * j), (2 * c + 1, 2 * j + 1)
        assert (min(a, b), max(a, b)) in used


def test_walk_only_asks_membership():
    """An oracle that can only answer contains() (as the link sensors will) gives the same walk."""
    from host_planner.fold import fold_components
    from host_planner.sublattice import Membership

    comps = [(c, j) for c in range(5) for j in range(c % 2, 6 - c // 2)]
    offline = plan_fold(SetMembership(comps))
    asked = []

    class OnlyContains(Membership):
        def contains(self, c, j):
            asked.append((c, j))
            return (c, j) in set(comps)

    m = OnlyContains()
    with pytest.raises(NotImplementedError):
        m.components()
    w = fold_components(m, (0, 0, 5), len(comps))
    assert w.chain == offline.chain and w.labels == offline.labels
    # every component beyond the given first strip was asked about: the answers drove the walk
    assert set(comps) - {(0, j) for j in range(6)} <= set(asked)


SHAPES = {
    "disc": Point(0, 0).buffer(10, 96),
    "ellipse": Polygon(
        [
            (12 * math.cos(t), 5 * math.sin(t))
            for t in np.linspace(0, 2 * math.pi, 160, endpoint=False)
        ]
    ),
}


@pytest.mark.parametrize("name", sorted(SHAPES))
@pytest.mark.parametrize("angle", [0.0, 23.0, 90.0])
def test_shapes_verify(name, angle):
    poly = SHAPES[name]
    res = plan_shape(poly, 1.0, angle)
    rep = verify_plan(res.plan, poly)
    assert rep.max_nonrigid <= 1 and rep.final_nonrigid == 0
    assert rep.repeated_edges == 0
    assert rep.coverage_in <= 3.0 and rep.coverage_out <= 3.0


def blob(seed: int, amp: float, k: int = 5) -> Polygon:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 180, endpoint=False)
    r = np.ones_like(t)
    for m in range(2, k + 2):
        r += amp / m * rng.normal() * np.cos(m * t + rng.uniform(0, 2 * np.pi))
    return Polygon(np.c_[r * np.cos(t), r * np.sin(t)] * 10)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    amp=st.floats(0.05, 0.35),
    angle=st.floats(0, 180),
    lf=st.sampled_from([0.35, 0.6, 0.9]),
)
def test_random_shapes_plans_pass_the_invariants(seed, amp, angle, lf):
    poly = blob(seed, amp)
    if not poly.is_valid:
        return
    try:
        res = plan_shape(poly, lf, angle)
    except FoldError:
        # a clear refusal is allowed (rate measured in docs/folding.md); a wrong plan is not
        reject()
    rep = verify_plan(res.plan, poly)
    assert rep.max_nonrigid <= 1, rep.failures
    assert rep.final_nonrigid == 0, rep.failures
    assert rep.repeated_edges == 0
    assert rep.coverage_in <= 3.0 and rep.coverage_out <= 3.0, rep.failures


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    amp=st.floats(0.05, 0.35),
    angle=st.floats(0, 180),
    lf=st.sampled_from([0.35, 0.6, 0.9]),
    holes=st.booleans(),
)
def test_junction_rows_in_bulk_lay_the_same_chain(seed, amp, angle, lf, holes):
    """The offline walk lays a junction's plain rows in bulk (fold._junction_rows): the chain,
    labels and patterns equal those of the walk that lays every link through Walk.run/step."""
    from chainfold.holed_shapes import holed
    from host_planner.fold import _start_strip, fold_components

    poly = holed(seed) if holes else blob(seed, amp)
    if not poly.is_valid:
        return
    try:
        res = plan_shape(poly, lf, angle)
    except FoldError:
        reject()
    m = res.membership
    pipes = [tuple(p) for p in res.plan.meta.get("pipes") or []]
    planned = [tuple(v) for v in res.plan.lattice_vertices.tolist()]
    # plan_fold ends the plan with the links that close the seam at the walk's end (seams.py)
    planned = planned[: len(planned) - res.plan.labels.count("brace")]
    # the planner walks pairing everywhere first, then only where it cannot meet a dead end
    # (planner._OffsetSearch.walk): the walk whose chain is the plan's
    # (and pairing everywhere but where a pair left a fan the walk was stuck at: no_pair)
    # (and, after a fan, without the pairs that go one row past the neighbour: avoid_fans)
    no_pair = [tuple(k) for k in res.plan.meta["fold"].get("pairs_left_out", [])]
    avoid = "fans_avoided" in res.plan.meta["fold"]
    pair_on = 1
    try:
        w2 = fold_components(m, _start_strip(m), int(m.n_components), pipes=pipes, pair_on=2,
                             no_pair=no_pair, avoid_fans=avoid)
        pair_on = 2 if w2.chain == planned else 1
    except FoldError:
        pass
    walks = [
        fold_components(m, _start_strip(m), int(m.n_components), pipes=pipes, batch=b,
                        pair_on=pair_on, no_pair=no_pair if pair_on == 2 else (),
                        avoid_fans=avoid and pair_on == 2)
        for b in (True, False)
    ]
    assert walks[0].batch and not walks[1].batch
    assert walks[0].chain == walks[1].chain
    assert walks[0].labels == walks[1].labels
    assert walks[0].patterns == walks[1].patterns
    assert walks[0].chain == planned



@pytest.mark.parametrize("seed, holes", [(3, False), (11, True), (40, True)])
def test_far_line_at_once_leaves_the_walk_of_link_by_link(seed, holes, monkeypatch):
    """Walk.run lays a junction's far line at once (Walk._run_line) where it comes down over
    rigid vertices: the chain, labels, used edges, rigid set and folded components equal those
    of the walk laying every one of those links through Walk.run's loop, and it did lay some."""
    from chainfold.holed_shapes import holed
    from host_planner.fold import Walk, _start_strip, fold_components

    poly = holed(seed) if holes else blob(seed, 0.2)
    res = plan_shape(poly, 0.35, 0.0)
    m = res.membership
    pipes = [tuple(p) for p in res.plan.meta.get("pipes") or []]
    bulk = Walk._run_line
    laid = []

    def counted(w, vs, label):
        ok = bulk(w, vs, label)
        laid.append(len(vs) if ok else 0)
        return ok

    walks = []
    for line in (counted, lambda w, vs, label: False):
        monkeypatch.setattr(Walk, "_run_line", line)
        walks.append(fold_components(m, _start_strip(m), int(m.n_components), pipes=pipes,
                                     batch=True, pair_on=1))
    assert sum(laid) > 100
    a, b = walks
    assert a.chain == b.chain and a.labels == b.labels
    assert a.adj == b.adj and a.rigid == b.rigid and a.folded == b.folded

"""The planner pipeline judged by the verifier: random smooth shapes (convex and concave),
rotated lattices, several link lengths; and planner output mutated so that it must be rejected."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from host_planner.feature_size import estimate_feature_size
from host_planner.planner import plan_shape
from host_planner.shape_io import builtin_shape, normalize_polygon
from host_planner.verify import verify_plan


@st.composite
def smooth_shapes(draw):
    n = 200
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = np.ones(n)
    for k in range(2, 6):
        r += draw(st.floats(-0.25, 0.25)) / k * np.cos(k * t + draw(st.floats(0, 6.28)))
    scale = draw(st.floats(1.0, 100.0))
    offset = [draw(st.floats(-1e3, 1e3)), draw(st.floats(-1e3, 1e3))]
    p = Polygon(np.c_[r * np.cos(t), r * np.sin(t)] * scale + offset)
    return normalize_polygon(p)


@pytest.mark.slow
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(smooth_shapes(), st.floats(0, 360), st.sampled_from([4.0, 5.0, 7.0]))
def test_every_plan_passes_the_verifier(shape, angle, ratio):
    r = estimate_feature_size(shape).r
    res = plan_shape(shape, r / ratio, angle, r=r)
    rep = verify_plan(res.plan.to_json(), shape)
    assert rep.ok, rep.summary()
    assert rep.max_nonrigid <= 1 and rep.final_nonrigid == 0 and rep.holes == 0
    assert 1.4 < rep.links_per_triangle < 2.5


@pytest.fixture(scope="module")
def default_plan():
    shape = builtin_shape("default")
    return plan_shape(shape).plan, shape


def test_mutations_are_rejected(default_plan):
    plan, shape = default_plan
    d = plan.to_json()
    assert verify_plan(d, shape).ok
    V = np.asarray(d["vertices"])
    N = len(V) - 1
    # 1. a joint moved to another lattice point: two links get the wrong length
    W = V.copy()
    W[N // 2] = 2 * V[N // 2 + 1] - V[N // 2]
    rep = verify_plan({"link_length": d["link_length"], "vertices": W.tolist()}, shape)
    assert not rep.checks["lengths"]
    # 2. the chain folded backwards: same structure, but not rigid link by link
    rep = verify_plan({"link_length": d["link_length"], "vertices": V[::-1].tolist()}, shape)
    assert rep.checks["lengths"] and rep.checks["simple"]
    assert rep.triangles == verify_plan(d).triangles
    assert not rep.checks["rigid_steps"]
    # 3. the chain continued over links it already laid
    W = np.concatenate([V, V[-2::-1][:3]])
    rep = verify_plan({"link_length": d["link_length"], "vertices": W.tolist()}, shape)
    assert not rep.checks["simple"] and rep.first_repeated_link == N + 1
    # 4. the structure translated away from the shape
    away = V + np.array([100.0, 0.0])
    rep = verify_plan({"link_length": d["link_length"], "vertices": away.tolist()}, shape)
    assert not rep.checks["coverage_in"] and not rep.checks["coverage_out"]
    assert rep.checks["rigid_final"]
    # 5. a prefix: rigid at every step but the shape is not covered
    rep = verify_plan({"link_length": d["link_length"], "vertices": V[: N // 3].tolist()}, shape)
    assert rep.checks["rigid_steps"] and not rep.checks["coverage_in"]


def test_plan_shape_pauses_the_cyclic_gc_and_restores_it(monkeypatch):
    """The walk runs with the cyclic GC paused (millions of tuples, no cycles); the caller's
    setting comes back afterwards, also when planning raises."""
    import gc

    import host_planner.planner as planner
    from host_planner.errors import PlannerError
    from host_planner.shape_io import builtin_shape

    seen = []
    real = planner.plan_fold

    def spy(*a, **k):
        seen.append(gc.isenabled())
        return real(*a, **k)

    monkeypatch.setattr(planner, "plan_fold", spy)
    assert gc.isenabled()
    planner.plan_shape(builtin_shape("disc"), 1.0)
    assert seen == [False] and gc.isenabled()
    gc.disable()
    try:
        planner.plan_shape(builtin_shape("disc"), 1.0)
        assert not gc.isenabled()  # a caller's paused GC stays paused
    finally:
        gc.enable()

    def fail(*a, **k):
        raise planner.FoldError("no")

    monkeypatch.setattr(planner, "plan_fold", fail)
    try:
        planner.plan_shape(builtin_shape("disc"), 1.0, attempts=2)
    except PlannerError:
        pass
    assert gc.isenabled()

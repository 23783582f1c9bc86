"""chainfold.sim.outcome.classify: each way a run is correct, halted or wrong."""
import numpy as np
import pytest

from chainfold.sim.outcome import classify
from chainfold.sim.plans import strip_plan

PLAN = strip_plan(2)  # 9 links, link length 1


def report(**kw):
    r = {"ok": True, "outcome": "folded", "vertices": PLAN.vertices.tolist(), "reason": "",
         "faults": {"moving_at_end": 0}}
    r.update(kw)
    return r


def test_a_fold_with_the_plans_joints_is_correct():
    assert classify(report(), PLAN) == "correct"
    near = (PLAN.vertices + 0.019 * PLAN.link_length / np.sqrt(2)).tolist()
    assert classify(report(vertices=near), PLAN) == "correct"


@pytest.mark.parametrize("change", [
    {"outcome": "halted"},                                    # ok, but not folded
    {"vertices": PLAN.vertices[:-1].tolist()},                # a link short
    {"vertices": (PLAN.vertices + np.array([0.0, 0.03])).tolist()},  # 3 % of a link off
    {"ok": False},                                            # folded, the world disagrees
    {"ok": False, "outcome": "halted", "reason": "link 3: stall",
     "faults": {"moving_at_end": 1}},                         # a halt with a link moving
    {"ok": False, "outcome": "halted"},                       # a halt that names nothing
    {"ok": False, "outcome": "aborted", "reason": "x"},       # neither folded nor halted
])
def test_anything_else_is_wrong(change):
    assert classify(report(**change), PLAN) == "wrong"


def test_a_safe_halt_naming_its_cause_is_halted():
    r = report(ok=False, outcome="halted", reason="link 3: stall", vertices=[])
    assert classify(r, PLAN) == "halted"

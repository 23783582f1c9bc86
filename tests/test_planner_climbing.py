"""The planner's check that no climbing layer reaches past the verifier's 3 l outside the shape
(planner.climbing_beyond over Walk.outside_links): exact against brute force, and it makes the
planner retry a walk whose climbing laps piled up (which used to come out as a wrong plan)."""
from __future__ import annotations

import numpy as np
import pytest
import shapely

from chainfold.holed_shapes import holed, named
from host_planner.planner import climbing_beyond, plan_shape
from host_planner.shape_io import builtin_shape
from host_planner.verify import verify_plan


def _brute(plan, links, poly) -> float:
    """Largest distance (in l) outside ``poly`` of the links' points sampled every l/4."""
    k = np.asarray(links)
    V = plan.vertices
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    S = (V[k - 1][:, None, :] + t[None, :, None] * (V[k] - V[k - 1])[:, None, :]).reshape(-1, 2)
    d = np.array([0.0 if poly.intersects(shapely.Point(p)) else poly.distance(shapely.Point(p))
                  for p in S])
    return float(d.max()) / plan.link_length


CASES = [("crescent", None, 0.0), ("default", None, 77.0), ("annulus", 0.5, 30.0),
         ("holed3", 0.6, 0.0)]


@pytest.mark.parametrize("name,l,angle", CASES)
def test_outside_links_are_the_climbing_and_connector_links(name, l, angle):
    poly = holed(3) if name == "holed3" else builtin_shape(name)
    res = plan_shape(poly, l, angle)
    labels = res.plan.labels
    assert res.fold.outside_links == [k for k, lab in enumerate(labels, 1)
                                      if lab in ("climb", "connector")]
    assert res.fold.outside_links  # every walk climbs somewhere


@pytest.mark.parametrize("name,l,angle", CASES)
def test_climbing_beyond_is_exact_against_brute_force(name, l, angle):
    poly = holed(3) if name == "holed3" else builtin_shape(name)
    res = plan_shape(poly, l, angle)
    links = res.fold.outside_links
    reach = _brute(res.plan, links, poly)
    assert 0.5 < reach <= 3.0  # the first climbing layer is outside, the plan within the bound
    assert climbing_beyond(res.plan, links, poly) is None
    assert climbing_beyond(res.plan, links, poly, bound=reach + 1e-9) is None
    got = climbing_beyond(res.plan, links, poly, bound=reach - 1e-9)
    assert got == pytest.approx(reach, abs=1e-9)
    lower = climbing_beyond(res.plan, links, poly, bound=reach / 2)
    assert lower is not None and reach / 2 < lower <= reach + 1e-12
    assert climbing_beyond(res.plan, [], poly) is None


@pytest.mark.slow
def test_piled_up_climbing_layers_are_retried_not_returned():
    """A bar of five holes at 130 degrees, l = 0.45: one attempt on the way climbs round the bar
    three times (3.78 l out); that attempt is refused and a later one verifies.  (At 120 degrees
    the first offset did so, 4.00 l out, until the walk folded a strip beginning beside a
    stacked part past a hole together with it, fold._paired_past.)"""
    poly = named()["bar of 5 holes"]
    res = plan_shape(poly, 0.45, 130.0)
    assert "a climbing layer reaches 3.78 l outside the shape (bound 3 l)" in res.failures
    assert res.failures  # the plan returned is a later attempt's (a later pass's, since the
    # walk links across slits: offset 0 again, pairing the strip past a hole)
    rep = verify_plan(res.plan, poly)
    assert rep.ok and rep.coverage_out <= 3.0 and rep.holes == 5

"""The benchmarks still run (tiny sizes; the figures themselves are not asserted: machines are
noisy)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CASES = {
    "plan": ["bench/plan.py", "--sizes", "1e3", "--nx-limit", "2e3", "--holed"],
    # the holed shapes, their whole-process CLI plan/verify and the picture, at a tiny size
    "plan_holed": ["bench/plan.py", "--sizes", "--holed", "annulus", "--holed-sizes", "2e3",
                   "--png-sizes", "2e3"],
    # only the whole-process CLI runs, twice each (with and without --feature-size)
    "plan_cli": ["bench/plan.py", "--cli", "annulus", "--holed-sizes", "2e3", "--repeat", "2"],
    "holes": ["bench/holes.py", "--random", "1", "--angles", "0", "-l", "1.0"],
    "run": ["bench/run.py", "--sizes", "60", "120", "--online-sizes", "80"],
    "bus": ["bench/bus.py", "--nodes", "10", "--budget", "0.05"],
    "replay": ["bench/replay.py", "--frames", "2000", "--no-cantools"],
    "view": ["bench/view.py", "--sizes", "60", "--frames", "400", "--loads", "1"],
    "enumeration": ["bench/enumeration.py", "--seeds", "1"],
    "environment": ["bench/environment.py"],
    # the hard shapes' sweep through its process pool: 2 shapes x 2 angles at r/4
    "shapes": ["bench/shapes.py", "--family", "star", "--angles", "2", "--ratios", "4", "-j", "2"],
    # the built-in disc and default shape: one rhombus each, the disc's closed by a brace
    "rhombi": ["bench/rhombi.py", "--only", "disc,default", "--holed", "0", "--before"],
    "trail_search": ["bench/trail_search.py", "--rows", "2"],
    "guards": ["bench/guards.py", "--no-estimates", "--sim-sizes", "30", "120",
               "--plan-ls", "2", "1"],
}


SLOW = {"plan_holed", "plan_cli", "guards", "view", "enumeration"}  # more than 5 s each


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n
                                  for n in sorted(CASES)])
def test_bench_runs(name):
    r = subprocess.run([sys.executable, *CASES[name]], cwd=ROOT, capture_output=True, text=True,
                       timeout=240)
    if name == "view" and r.returncode == 2 and "no Chromium" in r.stderr:
        pytest.skip("no Chromium")
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    assert r.stdout.strip(), "a benchmark prints its figures"
    if name == "view":
        assert "1st paint ms" in r.stdout and "disc 60 hb" in r.stdout, r.stdout
    if name == "run":  # every mode's rows, the exponents, the loss ratio, what was not run
        out = r.stdout
        assert "exponent clean:" in out and "exponent loss:" in out, out
        assert "loss / clean wall at 61 links" in out and "not measured: links/s at 10^4" in out
        assert "failed:" not in out, out
    if name == "enumeration":  # its four rows, one seed each, every one confirmed
        rows = [ln for ln in r.stdout.splitlines() if ln.startswith("| ") and "links" in ln]
        assert len(rows) == 4, r.stdout
        assert all(ln.split("|")[2].strip() == "1" for ln in rows), r.stdout
    if name == "plan_cli":  # 3 commands x 2 runs, then the best of each compared
        out = r.stdout
        assert out.count("chainfold plan annulus.wkt") == 4 and out.count("--feature-size -o") == 2
        assert "best of 2: chainfold plan -l" in out and "exit 0" in out, out
    if name == "environment":
        assert "optional accelerators installed:" in r.stdout, r.stdout
    if name == "rhombi":
        assert "before the brace links: 2; after: 1 (1 closed, 1 plans of 2)" in r.stdout, r.stdout
    if name == "trail_search":  # the walk's rows: no trail ending there lays N's verticals
        assert "walk rule: at most 16 edges, 0 of N's 2 east-line verticals" in r.stdout, r.stdout
    if name == "shapes":  # every case came back from the pool, each summed once
        out = r.stdout
        assert "4 plans in " in out and "4/4 cases" in out, out
        assert "\nall                4      0   0.0%     0" in out, out
        assert "failed by reason: none" in out, out
    if name == "holes":
        totals = [ln for ln in r.stdout.splitlines() if "planned and verified" in ln]
        assert len(totals) == 2 and all(ln.endswith(" refused, 0 wrong") for ln in totals), r.stdout
    if name == "plan_holed":
        out = r.stdout
        assert ("holes verified (structure's holes == shape's, verifier passes) at every size: "
                "yes") in out, out
        assert "chainfold verify plan.json annulus.wkt" in out, out
        assert "picture: chainfold plan annulus.wkt" in out, out
        assert "failed:" not in out, out

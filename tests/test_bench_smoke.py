"""The benchmarks still run (tiny sizes; the figures themselves are not asserted: machines are noisy)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CASES = {
    "plan": ["bench/plan.py", "--sizes", "1e3", "--nx-limit", "2e3"],
    "run": ["bench/run.py", "--sizes", "60"],
    "bus": ["bench/bus.py", "--nodes", "10", "--budget", "0.05"],
    "replay": ["bench/replay.py", "--frames", "2000", "--no-cantools"],
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bench_runs(name):
    r = subprocess.run([sys.executable, *CASES[name]], cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    assert r.stdout.strip(), "a benchmark prints its figures"

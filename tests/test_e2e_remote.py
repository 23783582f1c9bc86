"""Three OS processes on a real multi-process bus: a python-can-remote server on loopback,
``chainfold fleet`` and ``chainfold host``, folding a small plan in real time."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("can_remote")

from bus.pcan import RemoteServer
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation

ROOT = Path(__file__).resolve().parents[1]


def _cmd(*args):
    return [sys.executable, "-m", "chainfold.cli", *args]


@pytest.mark.slow
def test_fleet_and_host_as_processes_fold_over_remote(tmp_path):
    plan = strip_plan(6)  # 25 links, ~24 s of actuation
    plan_path = tmp_path / "plan.json"
    plan.save(plan_path)
    key = tmp_path / "site.key"  # the deployment's own key, given to both processes
    key.write_text(os.urandom(32).hex() + "\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with RemoteServer() as srv:
        bus = ["-i", "remote", "-c", srv.url, "--key-file", str(key)]
        fleet = subprocess.Popen(
            _cmd("fleet", "--plan", str(plan_path), "--exit-when-done", "--report",
                 str(tmp_path / "fleet.json"), *bus),
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            first = fleet.stdout.readline()  # the fleet is on the bus
            assert first.startswith("fleet:"), first
            t0 = time.monotonic()
            host = subprocess.run(
                _cmd("host", "--plan", str(plan_path), "--report", str(tmp_path / "host.json"),
                     "--timeout", "50", *bus),
                cwd=ROOT, env=env, capture_output=True, text=True, timeout=70)
            took = time.monotonic() - t0
            fleet_out, _ = fleet.communicate(timeout=20)
        finally:
            if fleet.poll() is None:
                fleet.kill()
                fleet.wait()
    assert host.returncode == 0, host.stdout + host.stderr
    rep = json.loads((tmp_path / "host.json").read_text())
    assert rep["ok"] and rep["outcome"] == "folded" and rep["links"] == 25
    assert rep["key"] == "--key-file" and host.stderr == ""   # no demo key warning
    want = [k for k, c in enumerate(Expectation.from_plan(plan).contacts, start=1) if c]
    assert rep["reported"]["latched_nodes"] == want
    assert np.allclose(rep["reported"]["vertices"], plan.vertices, atol=1e-6)
    # the fleet's world (another process) folded exactly the plan
    assert fleet.returncode == 0, fleet_out
    fr = json.loads((tmp_path / "fleet.json").read_text())
    s = fr["structure"]
    assert s["faults"] == [] and s["laid"] == 25
    assert np.allclose(s["vertices"], plan.vertices, atol=1e-9)
    # real time: the actuation bound plus bus and process latencies
    assert rep["actuation_bound_s"] <= rep["sim_time_s"] < rep["actuation_bound_s"] + 10
    assert took < 60

"""A segmented network over real python-can interfaces in separate processes: two
python-can-remote servers on loopback are two bus segments; ``chainfold fleet`` runs the links
and the gateway link between the segments; ``chainfold host`` runs on the first segment alone,
told the network with ``--segments 2``. Real time (9 links: ~8 s of actuation)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("can_remote")

from bus.pcan import RemoteServer
from chainfold.sim.plans import strip_plan

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _cmd(*args):
    return [sys.executable, "-m", "chainfold.cli", *args]


def _key(tmp_path) -> str:
    """The deployment's own key, given to both processes (no demo-key warning on stderr)."""
    key = tmp_path / "site.key"
    if not key.exists():
        key.write_text(os.urandom(32).hex() + "\n")
    return str(key)


def _fleet(plan_path, tmp_path, urls):
    chans = [a for u in urls for a in ("-c", u)]
    p = subprocess.Popen(_cmd("fleet", "--plan", str(plan_path), "--exit-when-done",
                              "--report", str(tmp_path / "fleet.json"), "-i", "remote", *chans,
                              "--key-file", _key(tmp_path)),
                         cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
    first = p.stdout.readline()  # the fleet is on both buses
    assert first.startswith("fleet:"), first
    return p


def _finish(fleet):
    try:
        out, _ = fleet.communicate(timeout=20)
    finally:
        if fleet.poll() is None:
            fleet.kill()
            fleet.wait()
    return out


def test_fleet_on_two_channels_and_host_on_the_first_fold(tmp_path):
    plan = strip_plan(2)  # 9 links: 1..5 on the first segment (5 the gateway), 6..9 beyond
    plan_path = tmp_path / "plan.json"
    plan.save(plan_path)
    with RemoteServer() as s0, RemoteServer() as s1:
        fleet = _fleet(plan_path, tmp_path, [s0.url, s1.url])
        try:
            host = subprocess.run(
                _cmd("host", "--plan", str(plan_path), "--report", str(tmp_path / "host.json"),
                     "--timeout", "40", "--segments", "2", "-i", "remote", "-c", s0.url,
                     "--key-file", _key(tmp_path)),
                cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
        finally:
            fleet_out = _finish(fleet)
    assert host.returncode == 0, host.stdout + host.stderr
    rep = json.loads((tmp_path / "host.json").read_text())
    assert rep["ok"] and rep["links"] == 9
    assert np.allclose(rep["reported"]["vertices"], plan.vertices, atol=1e-6)
    assert fleet.returncode == 0, fleet_out
    fr = json.loads((tmp_path / "fleet.json").read_text())
    assert np.allclose(fr["structure"]["vertices"], plan.vertices, atol=1e-9)
    net = fr["network"]
    assert net["gateways"] == [5] and [s["links"] for s in net["per_segment"]] == [[1, 5],
                                                                                 [6, 9]]
    assert all(s["frames"] > 0 for s in net["per_segment"])
    assert net["gateway_totals"]["forwarded"] > 0 and net["gateway_totals"]["dropped"] == 0
    # the host heard the far links' FOLD_DONEs through the gateway: the whole fold, on can0
    assert rep["host"]["counters"].get("tx_FOLD_CMD", 0) == 0


def test_a_host_that_is_given_several_channels_is_refused(tmp_path):
    plan_path = tmp_path / "plan.json"
    strip_plan(2).save(plan_path)
    r = subprocess.run(_cmd("host", "--plan", str(plan_path), "-i", "virtual", "-c", "a",
                            "-c", "b"), cwd=ROOT, env=ENV, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == ("chainfold host: error: -c given more than once: the host runs "
                                "on the first segment alone (one -c); tell it the network "
                                "with --segments K or --segment-size")

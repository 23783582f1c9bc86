"""``chainfold host --online`` and ``chainfold fleet --online``: an online fold across OS
processes (a python-can-remote server on loopback, the fleet holding the shape, the host given
the base and the link length only), and the flags that make no sense with it refused."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from shapely import wkt

from chainfold.cli import main

ROOT = Path(__file__).resolve().parents[1]
SQUARE = "POLYGON ((0 0, 1.2 0, 1.2 1, 0 1, 0 0))"  # 21 links, 20 probes at l = 0.6
BASE = "0.18,0.06,-30"


def _main(argv):
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


REFUSED = [
    (["host", "--online", "--base", BASE], "--online needs -l/--link-length"),
    (["host", "--online", "-l", "0.6"], "--online needs --base"),
    (["host", "--online", "-l", "0.6", "--base", "1,nan"], "must be finite"),
    (["host", "--online", "-l", "0.6", "--base", "1"], "give X,Y or X,Y,DEG"),
    (["host", "--online", "-l", "-1", "--base", BASE], "-l/--link-length"),
    (["host", "disc", "--online", "-l", "0.6", "--base", BASE], "SHAPE: the host has no "
                                                                "boundary sensors"),
    (["host", "--online", "--plan", "p.json", "-l", "0.6", "--base", BASE], "--plan"),
    (["host", "--online", "-l", "0.6", "--base", BASE, "--segments", "2"], "--segments"),
    (["host", "--online", "-l", "0.6", "--base", BASE, "--links", "0"], "--links 0"),
    (["host", "--plan", "p.json", "--base", BASE], "--base: places the base of an online"),
    (["fleet", "--online", "-l", "0.6"], "--online needs --shape"),
    (["fleet", "--online", "--shape", "disc"], "--online needs -l/--link-length"),
    (["fleet", "--online", "--shape", "disc", "-l", "0.6", "--plan", "p.json"], "--plan"),
    (["fleet", "--online", "--shape", "disc", "-l", "0.6", "--shared-chunks"],
     "--shared-chunks"),
    (["fleet", "--online", "--shape", "disc", "-l", "0.6", "--base", "x,1"], "must be numbers"),
    (["fleet", "--shape", "disc", "--base", BASE], "--base: places the base of an online"),
    (["fleet", "--online", "--shape", "disc", "-l", "0.6", "-i", "virtual", "-c", "a", "-c", "b"],
     "an online fold runs on one bus segment"),
]


@pytest.mark.parametrize("argv,needle", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_flags_that_make_no_sense_are_refused_in_one_line(argv, needle, capsys, monkeypatch,
                                                          tmp_path):
    monkeypatch.chdir(tmp_path)
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    rc = _main(argv)
    err = capsys.readouterr().err.splitlines()
    assert rc == 2, (argv, err)
    assert len(err) == 1 and err[0].startswith(f"chainfold {argv[0]}: error: "), err
    assert needle in err[0], err


def test_chain_of_another_length_than_links_halts_before_anything_moves():
    from bus.codec import default_codec
    from bus.protocol import ChainKind
    from host_planner.host import OnlineHostConfig, OnlineHostCore
    from host_planner.host.events import FrameIn, SendFrame, Start
    from host_planner.online import Base

    codec = default_codec()
    core = OnlineHostCore(Base(0.18, 0.06), 0.6, OnlineHostConfig(links=40))
    core.handle(Start(0.0))
    arb, data = codec.encode("CHAIN_REPORT", dict(Kind=int(ChainKind.enumerated), Count=39), 0)
    out = core.handle(FrameIn(0.1, arb, data))
    sent = [codec.decode(a.arbitration_id, a.data).name for a in out if type(a) is SendFrame]
    assert sent == ["ESTOP"]  # no FOLD_CMD, no PROBE_CMD: nothing moved
    assert core._pending_outcome.reason == ("the chain reports 39 links, not the 40 it was "
                                            "said to have (--links)")
    # the right length: the fold starts (link 1 senses the base's component first)
    core = OnlineHostCore(Base(0.18, 0.06), 0.6, OnlineHostConfig(links=40))
    core.handle(Start(0.0))
    arb, data = codec.encode("CHAIN_REPORT", dict(Kind=int(ChainKind.enumerated), Count=40), 0)
    out = core.handle(FrameIn(0.1, arb, data))
    assert [codec.decode(a.arbitration_id, a.data).name for a in out
            if type(a) is SendFrame] == ["PROBE_CMD"]


def _cmd(*args):
    return [sys.executable, "-m", "chainfold.cli", *args]


@pytest.mark.slow
def test_online_fleet_and_host_as_processes_fold_over_remote(tmp_path):
    """Three processes, real time: the fleet's world has the square under the sensors, the
    host is told the base and l only; it folds the chain the in-process online fold folds."""
    pytest.importorskip("can_remote")
    from bus.pcan import RemoteServer
    from chainfold.sim.online import parse_base, simulate_online

    want = simulate_online(wkt.loads(SQUARE), parse_base(BASE), 0.6, links=40)
    assert want["ok"], want["reason"]
    key = tmp_path / "site.key"
    key.write_text(os.urandom(32).hex() + "\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with RemoteServer() as srv:
        bus = ["-i", "remote", "-c", srv.url, "--key-file", str(key)]
        fleet = subprocess.Popen(
            _cmd("fleet", "--online", "--shape", SQUARE, "-l", "0.6", "--links", "40",
                 "--base", BASE, "--exit-when-done", "--report", str(tmp_path / "fleet.json"),
                 *bus),
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            first = fleet.stdout.readline()
            assert first.startswith("fleet: 40 links"), first
            hint = fleet.stdout.readline()
            assert hint.split() == ["online:", "give", "the", "host", "--base", BASE, "-l",
                                    "0.6"], hint
            host = subprocess.run(
                _cmd("host", "--online", "-l", "0.6", "--base", BASE, "--links", "40",
                     "--report", str(tmp_path / "host.json"), "--timeout", "120", *bus),
                cwd=ROOT, env=env, capture_output=True, text=True, timeout=150)
            fleet_out, _ = fleet.communicate(timeout=30)
        finally:
            if fleet.poll() is None:
                fleet.kill()
                fleet.wait()
    assert host.returncode == 0, host.stdout + host.stderr
    assert host.stderr == ""
    rep = json.loads((tmp_path / "host.json").read_text())
    assert rep["ok"] and rep["outcome"] == "folded" and rep["online"]
    assert rep["chain_links"] == 40 and rep["links"] == want["links"] == 21
    assert rep["chain"] == [list(v) for v in want["_chain"]]
    assert rep["probes"] == want["probes"]
    assert len(rep["reported"]["angles_deg"]) == 21
    # the fleet's world (another process) is the host's chain, vertex for vertex
    assert fleet.returncode == 0, fleet_out
    s = json.loads((tmp_path / "fleet.json").read_text())["structure"]
    assert s["faults"] == [] and s["laid"] == 21
    assert np.allclose(s["vertices"], rep["vertices"], atol=1e-9)

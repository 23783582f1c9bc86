"""chainfold replay --reinject: the host frames of a simulated run's log, fed to a fresh fleet,
replay frame-identically; any change is reported at its first differing frame."""
from __future__ import annotations

import json

import pytest

from bus.logs import SIM_LOG_EPOCH
from chainfold import cmd_replay
from chainfold.replay.reinject import reinject
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("reinject")
    plan = strip_plan(3)
    pf = d / "plan.json"
    plan.save(pf)
    log = d / "run.log"
    r = simulate(plan, log=str(log))
    assert r["ok"]
    return log, pf, r


def test_simulated_run_replays_identically(run_log):
    log, pf, r = run_log
    res = reinject(str(log), plan_json=json.loads(pf.read_text()))
    assert res.identical, res.text()
    assert res.compared == r["log_frames"] == res.log_frames
    assert res.n_links == 13
    assert res.host_frames > 0
    assert res.max_dt < 2e-6


def test_cli_identical_and_changed(run_log, tmp_path, capsys):
    log, pf, _ = run_log
    assert cmd_replay.main([str(log), "--reinject", "--plan", str(pf), "--no-summary"]) == 0
    assert "identical:" in capsys.readouterr().out
    lines = log.read_text().splitlines()
    k = next(i for i, l in enumerate(lines) if " 03000004#" in l)  # FOLD_DONE of link 4
    head, data = lines[k].rsplit("#", 1)
    lines[k] = head + "#" + data[:-2] + ("01" if data[-2:] != "01" else "02")
    bad = tmp_path / "changed.log"
    bad.write_text("\n".join(lines) + "\n")
    assert cmd_replay.main([str(bad), "--reinject", "--plan", str(pf), "--no-summary"]) == 1
    out = capsys.readouterr().out
    assert f"first difference at frame {k} (log line {k + 1})" in out
    assert "expected (log):" in out and "got (sim):" in out
    # a log cut short: the simulation's next frame has no counterpart... not compared past
    # the log's end, so the prefix is identical
    cut = tmp_path / "cut.log"
    cut.write_text("\n".join(log.read_text().splitlines()[:20]) + "\n")
    res = reinject(str(cut), plan_json=json.loads(pf.read_text()))
    assert res.identical and res.compared == 20


def test_lossy_run_differs_from_a_clean_fleet_but_not_with_its_faults(tmp_path):
    plan = strip_plan(3)
    log = tmp_path / "lossy.log"
    spec = "loss=0.3/fn=FOLD_DONE"
    simulate(plan, log=str(log), faults=spec, seed=3)
    pj = plan.to_json()
    clean = reinject(str(log), plan_json=pj)
    assert not clean.identical and clean.first_diff["index"] is not None
    same = reinject(str(log), plan_json=pj, faults=spec, seed=3)
    assert same.identical, same.text()


def test_wall_clock_stamps(run_log, tmp_path):
    log, pf, _ = run_log
    out = []
    for line in log.read_text().splitlines():  # the run's log, moved from its epoch to another
        ts, rest = line[1:].split(")", 1)
        out.append(f"({float(ts) - SIM_LOG_EPOCH + 1700000000.0:.6f}){rest}")
    shifted = tmp_path / "epoch.log"
    shifted.write_text("\n".join(out) + "\n")
    pj = json.loads(pf.read_text())
    res = reinject(str(shifted), plan_json=pj, time_offset=1700000000.0)
    assert res.identical and res.max_dt < 2e-6
    auto = reinject(str(shifted), plan_json=pj)
    assert auto.identical and "wall-clock" in auto.notes[0]


@pytest.mark.parametrize("lines, note", [
    (["(5.000000) can0 0060000D#010D0000000000", "(4.000000) can0 0060000D#010D0000000000"],
     "timestamps go back at line 2: cannot re-inject out of time order"),
    (["(0.000000) can0 0060000D#010D0000000000", "(2000000.000000) can0 0060000D#010D0000000000"],
     "the log spans 2000000 s (more than 1000000 s): not re-injected"),
    (["(1.000000) can0 00100000#0400000001000000"],
     "no link frame in the log: nothing to re-inject into"),
])
def test_a_log_that_cannot_be_reinjected_says_why_and_runs_nothing(tmp_path, lines, note):
    log = tmp_path / "x.log"
    log.write_text("\n".join(lines) + "\n")
    res = reinject(str(log))
    assert res.notes == [note]
    assert (res.n_links, res.compared, res.identical) == (0, 0, False)

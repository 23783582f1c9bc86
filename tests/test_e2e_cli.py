"""``chainfold run`` and ``chainfold host`` from the command line (in-process)."""
import json

import numpy as np
import pytest

from chainfold import cli
from chainfold.sim.plans import strip_plan

FIELDS = ["ok", "outcome", "links", "vertices", "frames", "frames_per_link", "bus_load_mean",
          "bus_load_max", "sim_time_s", "actuation_bound_s", "wall_time_s", "faults"]


def test_run_a_plan_writes_report_and_png(tmp_path, capsys):
    plan = strip_plan(4)
    p = tmp_path / "plan.json"
    plan.save(p)
    rep, png, log = tmp_path / "r.json", tmp_path / "r.png", tmp_path / "r.log"
    rc = cli.main(["run", "--plan", str(p), "--report", str(rep), "--png", str(png),
                   "--log", str(log), "--seed", "4"])
    assert rc == 0
    r = json.loads(rep.read_text())
    for f in FIELDS:
        assert f in r, f
    assert r["ok"] is True and r["outcome"] == "folded" and r["links"] == 17
    assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert len(log.read_text().splitlines()) == r["frames"]
    out = capsys.readouterr().out
    assert out.startswith("folded: 17 links folded as planned")


def test_run_halted_exit_1(tmp_path, capsys):
    p = tmp_path / "plan.json"
    strip_plan(3).save(p)
    rep = tmp_path / "r.json"
    rc = cli.main(["run", "--plan", str(p), "--report", str(rep), "-q",
                   "--faults", "node=5:stuck"])
    assert rc == 1
    r = json.loads(rep.read_text())
    assert r["outcome"] == "halted" and r["culprit"] == 5 and "link 5" in r["reason"]


@pytest.mark.parametrize("argv,msg", [
    (["run", "--plan", "/nonexistent/plan.json"], "cannot read plan"),
    (["run", "no-such-shape-anywhere"], "no-such-shape-anywhere"),
    (["run", "--plan", "PLAN", "-l", "0.5"], "-l applies"),
    (["run", "--plan", "PLAN", "--links", "3"], "the plan needs 9 links"),
    (["run", "--plan", "PLAN", "--faults", "bogus=1"], "--faults"),
    (["host", "--plan", "/nonexistent/plan.json"], "cannot read plan"),
])
def test_bad_input_one_line_exit_2(tmp_path, capsys, argv, msg):
    p = tmp_path / "plan.json"
    strip_plan(2).save(p)
    argv = [str(p) if a == "PLAN" else a for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and msg in err and err.startswith("chainfold ")


def test_default_shape_run(tmp_path):
    pytest.importorskip("host_planner.fold")
    rep = tmp_path / "r.json"
    rc = cli.main(["run", "--report", str(rep), "-q"])
    r = json.loads(rep.read_text())
    assert rc == 0 and r["ok"], r["reason"]
    assert 200 <= r["links"] <= 2000
    assert r["frames_per_link"] <= 1.5 and r["sim_time_s"] / r["actuation_bound_s"] <= 1.05

"""chainfold plan / verify through main() and one real subprocess: outputs, exit codes, refusals."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from chainfold.cli import main
from host_planner.plan import Plan
from test_planner_shape_io import BAD

ROOT = Path(__file__).resolve().parent.parent


def run_cli(capsys, *argv):
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse usage errors
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


def test_plan_default_then_verify(tmp_path, capsys):
    plan = tmp_path / "p.json"
    png, svg = tmp_path / "p.png", tmp_path / "p.svg"
    rc, out, err = run_cli(capsys, "plan", "-o", str(plan), "--png", str(png), "--svg", str(svg),
                           "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert s["shape"] == "default" and s["l_over_r"] == pytest.approx(0.25)
    assert 200 <= s["links"] <= 2000  # a few hundred links at the default l
    p = Plan.load(plan)
    assert p.n_links == s["links"] and len(p.labels) == p.n_links and p.r == pytest.approx(s["r"])
    assert png.stat().st_size > 10_000 and svg.read_text().startswith("<?xml")
    rc, out, err = run_cli(capsys, "verify", str(plan), "default", "--json")
    rep = json.loads(out)
    assert rc == 0 and rep["ok"], rep["failures"]
    assert rep["max_nonrigid"] <= 1 and rep["final_nonrigid"] == 0
    assert rep["coverage_in"] <= 3 and rep["coverage_out"] <= 3


def test_plan_options_and_builtins(tmp_path, capsys):
    rc, out, err = run_cli(capsys, "plan", "disc", "-l", "2.0", "--angle", "20", "--json",
                           "--verify")
    assert rc == 0, err
    s = json.loads(out)
    assert s["link_length"] == 2.0 and s["angle_deg"] == 20 and s["verify"]["ok"]
    assert s["lattice"]["angle_deg"] == 20
    rc, out, err = run_cli(capsys, "plan", "POLYGON ((0 0, 10 0, 10 6, 0 6, 0 0))", "-l", "1")
    assert rc == 0 and "links" in out


@pytest.mark.parametrize("name,text,needle", BAD, ids=[b[0] for b in BAD])
def test_plan_refusals_exit_2_one_line(tmp_path, capsys, name, text, needle):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    rc, out, err = run_cli(capsys, "plan", str(path))
    assert rc == 2
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err
    assert out == ""


def test_plan_cannot_fold_refusals(tmp_path, capsys):
    from shapely.geometry import Point, box

    db = Point(0, 0).buffer(3).union(Point(20, 0).buffer(3)).union(box(0, 0.3, 20, 0.32))
    f = tmp_path / "db.wkt"
    f.write_text(db.wkt)
    rc, _, err = run_cli(capsys, "plan", str(f), "-l", "1")
    assert rc == 2 and "falls apart into 2 pieces" in err
    rc, _, err = run_cli(capsys, "plan", "disc", "-l", "1000")
    assert rc == 2 and "too thin" in err
    rc, _, err = run_cli(capsys, "plan", "disc", "-l", "-1")
    assert rc == 2 and "positive" in err
    rc, _, err = run_cli(capsys, "plan", "no-such-shape")
    assert rc == 2 and "no such file" in err and "built-ins" in err
    rc, _, err = run_cli(capsys, "plan", "disc", "-l", "abc")
    assert rc == 2  # argparse


def test_verify_exit_codes(tmp_path, capsys):
    good = tmp_path / "g.json"
    V = [[0, 0], [1, 0], [0.5, np.sqrt(3) / 2], [0, 0]]
    good.write_text(json.dumps({"link_length": 1, "vertices": V}))
    rc, out, err = run_cli(capsys, "verify", str(good))
    assert rc == 0 and out.startswith("PASS")
    bad = tmp_path / "b.json"
    bad.write_text(json.dumps({"link_length": 1, "vertices": [[0, 0], [1, 0], [2, 0], [3, 0]]}))
    png = tmp_path / "b.png"
    rc, out, err = run_cli(capsys, "verify", str(bad), "--png", str(png))
    assert rc == 1 and out.startswith("FAIL") and "nonrigid" in out and png.exists()
    for content, needle in [("{", "bad JSON"), ('{"vertices": []}', "link_length"),
                            ('{"link_length": 1, "vertices": [[0, 0, 0], [1, 0, 0]]}', "vertices")]:
        bad.write_text(content)
        rc, out, err = run_cli(capsys, "verify", str(bad))
        assert rc == 2 and needle in err and err.count("\n") == 1
    rc, out, err = run_cli(capsys, "verify", str(tmp_path / "missing.json"))
    assert rc == 2 and "no such file" in err
    rc, out, err = run_cli(capsys, "verify", str(good), str(tmp_path / "missing.geojson"))
    assert rc == 2 and "no such file" in err


def test_subprocess_no_traceback(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("CHAINFOLD_DEBUG", None)
    bad = tmp_path / "bow.wkt"
    bad.write_text("POLYGON ((0 0, 2 2, 2 0, 0 2, 0 0))")
    r = subprocess.run([sys.executable, "-m", "chainfold.cli", "plan", str(bad)],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    assert r.stderr.startswith("chainfold plan: error:") and "Self-intersection" in r.stderr
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1


def test_verify_bad_plans_from_files(tmp_path, capsys):
    """Each check fails on its plan when read from a file (compact, indented, saved by Plan)."""
    from host_planner.lattice import LatticeFrame

    fig1b = [(1, 1), (0, 0), (0, 2), (1, 1), (1, 3), (0, 2), (0, 4), (1, 3), (2, 2), (1, 1)]
    fr = LatticeFrame(1.0, 23.0, (3.0, -1.0))
    good = Plan.from_lattice_chain(fig1b, None, fr)
    W = good.vertices.tolist()
    # length 1, off the lattice
    step = (np.array(W[-1]) + math.sqrt(0.5)).tolist()
    bad_turns = good.turns.tolist()
    bad_turns[3] = -bad_turns[3] or 1
    two_nonrigid = [(0, 0), (0, 2), (0, 4), (1, 3), (2, 2), (1, 1), (0, 0)]
    cases = {
        "good": ({"link_length": 1.0, "vertices": W, "turns": good.turns.tolist()}, []),
        "edge twice": (Plan.from_lattice_chain([*fig1b, (0, 2)], None, fr).to_json(),
                       ["simple"]),
        "two nonrigid": (Plan.from_lattice_chain(two_nonrigid, None, fr).to_json(),
                         ["rigid_steps", "rigid_final"]),
        "off the lattice": ({"link_length": 1.0, "vertices": [*W, step]},
                            ["lattice", "rigid_final"]),
        "length": ({"link_length": 1.001, "vertices": W}, ["lengths", "lattice"]),
        "zero link": ({"link_length": 1.0, "vertices": [*W, W[-1]]}, ["lengths", "simple"]),
        "turns": ({"link_length": 1.0, "vertices": W, "turns": bad_turns}, ["turns"]),
    }
    for name, (d, failing) in cases.items():
        for indent in (None, 2):
            path = tmp_path / "p.json"
            path.write_text(json.dumps(d, indent=indent))
            rc, out, _ = run_cli(capsys, "verify", str(path), "--json")
            rep = json.loads(out)
            failed = sorted(k for k, v in rep["checks"].items() if not v)
            assert failed == sorted(failing), (name, rep["checks"])
            assert rc == (1 if failing else 0) and rep["ok"] == (not failing), name
    good.save(tmp_path / "saved.json")
    rc, out, _ = run_cli(capsys, "verify", str(tmp_path / "saved.json"))
    assert rc == 0 and out.startswith("PASS: 9 links")


def test_verify_bad_files_one_line_in_a_subprocess(tmp_path):
    """Truncated files and wrong types: exit 2, one line naming the problem, no traceback."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("CHAINFOLD_DEBUG", None)
    V = [[0.0, 0.0], [1.0, 0.0], [0.5, 0.8660254037844386], [0.0, 0.0]] * 300
    full = json.dumps({"link_length": 1, "vertices": V, "turns": [2] * (len(V) - 2)})
    for name, content, needle in [
        ("cut.json", full[: len(full) // 2], "bad JSON"),
        ("cut-number.json", full[: full.index("0.866") + 3], "bad JSON"),
        ("x.json", '{"vertices": "x"}', "at least 'link_length' and 'vertices'"),
        ("y.json", '{"link_length": 1, "vertices": "x"}', "'vertices' a list of [x, y]"),
        ("z.json", '{"link_length": "1m", "vertices": [[0, 0], [1, 0]]}',
         "'link_length' must be a number"),
        # null reads as NaN
        ("w.json", '{"link_length": 1, "vertices": [[0, 0], [1, null]]}', "non-finite"),
        ("v.json", '{"link_length": 1, "vertices": [[0, 0], [1, 0, 0]]}',
         "'vertices' a list of [x, y]"),
        ("n.json", '{"link_length": 1, "vertices": [[0, 0], [1e999, 0]]}', "non-finite"),
        ("l.json", "[1, 2]", "not a JSON object"),
    ]:
        (tmp_path / name).write_text(content)
        r = subprocess.run([sys.executable, "-m", "chainfold.cli", "verify", name],
                           capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert r.stderr.startswith("chainfold verify: error:"), (name, r.stderr)
        assert needle in r.stderr, (name, r.stderr)
        assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1 and not r.stdout, name


def test_plan_refuses_absurd_link_counts(capsys):
    rc, _, err = run_cli(capsys, "plan", "disc", "-l", "0.001")
    assert rc == 2 and "would need about" in err and "give a larger" in err

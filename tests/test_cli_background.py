"""chainfold plan -l does not estimate r unless --feature-size asks; then, on a large plan, in a
forked worker process (chainfold.background): the same r as inline, the worker's errors raised
here, the plan and summary carry r."""
from __future__ import annotations

import json

import pytest

import chainfold.cmd_plan as cmd_plan
from chainfold.background import FeatureSizeJob, spare_core
from chainfold.cli import main
from host_planner.feature_size import estimate_feature_size
from host_planner.plan import Plan
from host_planner.shape_io import ShapeError, builtin_shape

needs_fork = pytest.mark.skipif(not spare_core(), reason="needs two cores and fork")


@needs_fork
@pytest.mark.parametrize("name", ["default", "annulus", "crescent"])
def test_background_estimate_equals_inline(name):
    poly = builtin_shape(name)
    job = FeatureSizeJob(poly, refine=False, background=True)
    assert job.in_background
    fs, seconds = job.result()
    ref = estimate_feature_size(poly, refine=False)
    assert (fs.r, fs.argmin, fs.spacing) == (ref.r, ref.argmin, ref.spacing) and seconds > 0
    assert not job.in_background  # the worker is gone once its result is in


@needs_fork
def test_the_parent_imports_no_scipy(tmp_path):
    """The worker's answer unpickles without the feature size module: a large plan with -l
    never imports scipy in the planning process (the point of the worker)."""
    import subprocess
    import sys

    code = ("import sys; from chainfold.cli import main; import chainfold.cmd_plan as c; "
            "c.BACKGROUND_COMPONENTS = 0; "
            "rc = main(['plan', 'annulus', '-l', '0.5', '--feature-size', '-o', sys.argv[1]]); "
            "print(sorted(m for m in sys.modules "
            "if m.split('.')[0] == 'scipy' or m.endswith('feature_size'))); "
            "sys.exit(rc)")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "p.json")],
                         capture_output=True, text=True, check=True).stdout
    assert "beside the plan" in out and out.strip().splitlines()[-1] == "[]"


@needs_fork
def test_worker_error_is_raised_here(monkeypatch):
    import host_planner.feature_size as fsmod

    def broken(polygon, refine=True, **kw):
        raise ShapeError("cannot estimate the local feature size: no medial axis found")

    monkeypatch.setattr(fsmod, "estimate_feature_size", broken)  # the forked worker inherits it
    job = FeatureSizeJob(builtin_shape("default"), refine=False, background=True)
    assert job.in_background
    with pytest.raises(ShapeError, match="no medial axis"):
        job.result()


def test_inline_when_not_in_background():
    job = FeatureSizeJob(builtin_shape("disc"), refine=True, background=False)
    assert not job.in_background
    fs, _ = job.result()
    assert fs.r == estimate_feature_size(builtin_shape("disc")).r


@needs_fork
def test_cli_plan_reports_the_same_r_beside_the_plan(tmp_path, capsys, monkeypatch):
    out = {}
    for bg in (False, True):
        monkeypatch.setattr(cmd_plan, "BACKGROUND_COMPONENTS", 0 if bg else 10**12)
        path = tmp_path / f"plan{bg}.json"
        assert main(["plan", "annulus", "-l", "0.5", "--feature-size", "-o", str(path),
                     "--json"]) == 0
        out[bg] = (json.loads(capsys.readouterr().out), Plan.load(path))
    (s0, p0), (s1, p1) = out[False], out[True]
    assert s1["r"] == s0["r"] and s1["r_at"] == s0["r_at"] and s1["links"] == s0["links"]
    assert p1.r == p0.r == s0["r"]
    assert p1 == p0
    main(["plan", "annulus", "-l", "0.5", "--feature-size"])
    assert "beside the plan" in capsys.readouterr().out


def test_with_l_r_is_not_estimated(tmp_path, capsys):
    """-l makes r unnecessary: not estimated (scipy and the feature size module never load, nor
    do matplotlib, cantools, python-can or rich on this path), not in the plan, null in the
    summary, and the text says so and how to get it; the plan is otherwise the one
    --feature-size makes, byte for byte but for its "r"."""
    import subprocess
    import sys

    code = ("import sys; from chainfold.cli import main; "
            "rc = main(['plan', 'annulus', '-l', '0.5', '-o', sys.argv[1]]); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('scipy', 'matplotlib', 'cantools', 'can', 'rich', 'multiprocessing') "
            "or m.endswith('feature_size'))); "
            "sys.exit(rc)")
    path = tmp_path / "p.json"
    out = subprocess.run([sys.executable, "-c", code, str(path)],
                         capture_output=True, text=True, check=True).stdout
    assert "r not estimated: -l was given; --feature-size estimates it" in out
    assert "feature size" not in out.replace("--feature-size", "")
    assert out.strip().splitlines()[-1] == "[]"
    plain = json.loads(path.read_bytes())
    assert "r" not in plain and Plan.load(path).r is None
    assert main(["plan", "annulus", "-l", "0.5", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["r"], s["r_at"], s["l_over_r"], s["r_estimated"]) == (None, None, None, False)
    assert s["time_s"]["feature_size"] is None
    with_r = tmp_path / "r.json"
    assert main(["plan", "annulus", "-l", "0.5", "--feature-size", "-o", str(with_r),
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    ref = estimate_feature_size(builtin_shape("annulus"), refine=False, link_length=0.5)
    assert s["r"] == ref.r and s["r_at"] == list(ref.argmin) and s["r_estimated"]
    assert s["l_over_r"] == 0.5 / ref.r
    full = json.loads(with_r.read_bytes())
    assert full.pop("r") == ref.r and full == plain
    assert with_r.read_bytes().replace(f',"r":{ref.r!r}'.encode(), b"") == path.read_bytes()


def test_without_l_r_is_estimated_and_gives_l(capsys):
    assert main(["plan", "disc", "--feature-size", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["r_estimated"] and s["l_over_r"] == pytest.approx(0.25)


def test_refused_link_count_names_the_smallest_feature(capsys):
    """-l too small for MAX_COMPONENTS: r is estimated after all, to name the feature."""
    assert main(["plan", "annulus", "-l", "0.004"]) == 2
    err = capsys.readouterr().err
    assert "would need about" in err and "smallest feature r = 3" in err

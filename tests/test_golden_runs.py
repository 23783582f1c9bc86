"""Refactors keep behaviour: seeded runs give the same frames, reports and plans as recorded.

Each case runs the CLI as a user would and reduces its outputs to digests: the log's frames
(time from the first frame, to 1 us; arbitration ID; data), the report without wall-clock
fields, and the plan's JSON.  ``tests/data/golden_runs.json`` holds the digests recorded on
the tree before a refactor.  A change that is meant to alter the frames (a new protocol
field, a new default) re-records them on purpose, and says so in its commit:

    CHAINFOLD_GOLDEN_UPDATE=1 python -m pytest tests/test_golden_runs.py
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from chainfold.cli import main

GOLDEN = Path(__file__).parent / "data" / "golden_runs.json"
UPDATE = os.environ.get("CHAINFOLD_GOLDEN_UPDATE") == "1"

# report fields that depend on the machine or the paths, not on the run ("key": which key
# file the environment provides; the frames, the MACs included, are pinned)
VOLATILE = {"wall_time_s", "log", "report", "png", "key"}

CASES = {
    "disc_clean": ["run", "disc", "-l", "1.5", "--seed", "3"],
    "disc_faulted": ["run", "disc", "-l", "1.5", "--seed", "5",
                     "--faults", "loss=0.08,dup=0.03,reorder=0.03:2,node=40:cut@60+20"],
    "crescent_online": ["run", "crescent", "-l", "1.2", "--seed", "2", "--online"],
    "annulus_clean": ["run", "annulus", "--seed", "1"],
}
PLANS = {
    "plan_default": ["plan"],
    "plan_annulus": ["plan", "annulus"],
    "plan_ell_angle": ["plan", "ell", "--angle", "23"],
}


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def _log_frames(path: Path) -> list:
    frames, t0 = [], None
    for line in path.read_text().splitlines():
        ts, _iface, body = line.split()
        t = float(ts.strip("()"))
        t0 = t if t0 is None else t0
        ident, _, data = body.partition("#")
        frames.append([round(t - t0, 6), ident, data])
    return frames


def _strip(report):
    if isinstance(report, dict):
        return {k: _strip(v) for k, v in report.items() if k not in VOLATILE}
    if isinstance(report, list):
        return [_strip(v) for v in report]
    return report


def _record(name: str, got: dict) -> None:
    data = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
    data[name] = got
    GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def _check(name: str, got: dict) -> None:
    if UPDATE:
        _record(name, got)
        return
    want = json.loads(GOLDEN.read_text())[name]
    assert got == want, f"{name}: behaviour changed (see this module's docstring)"


@pytest.mark.parametrize("name", sorted(CASES))
def test_seeded_run_is_unchanged(name, tmp_path):
    log, rep = tmp_path / "run.log", tmp_path / "report.json"
    rc = main([*CASES[name], "-q", "--log", str(log), "--report", str(rep)])
    report = json.loads(rep.read_text())
    for seg in report.get("network", {}).get("per_segment", []):
        # the segment load target (bench/network_rows.py): every segment, faults or not
        assert seg["load_max"] < 0.30, (name, seg)
    frames = _log_frames(log)
    got = {"rc": rc, "frames": len(frames), "log": _digest(frames),
           "outcome": report.get("outcome"), "report": _digest(_strip(report))}
    _check(name, got)


@pytest.mark.parametrize("name", sorted(PLANS))
def test_plan_is_unchanged(name, tmp_path):
    out = tmp_path / "plan.json"
    rc = main([*PLANS[name], "-o", str(out)])
    plan = json.loads(out.read_text())
    got = {"rc": rc, "links": len(plan["vertices"]) - 1, "plan": _digest(plan)}
    _check(name, got)

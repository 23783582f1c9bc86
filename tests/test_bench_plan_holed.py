"""bench/plan.py's holed part: the shapes, the WKT the CLI reads, refusals printed (not crashes)."""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import types

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_plan",
                                                  os.path.join(ROOT, "bench", "plan.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_holed_shapes(bench):
    for name, holes in (("annulus", 1), ("disc3", 3)):
        poly = bench.holed_shape(name)
        assert poly.is_valid and len(poly.interiors) == holes
        # links ~ 1/l^2 from the measured reference
        want = pytest.approx(bench.HOLED[name][1] / 2)
        assert bench.holed_l(name, 4 * bench.HOLED[name][2]) == want


def test_wkt_is_the_same_shape(bench, tmp_path):
    from host_planner.shape_io import load_shape

    for name in bench.HOLED:
        p = tmp_path / f"{name}.wkt"
        bench._write_wkt(name, str(p))
        assert load_shape(p).equals_exact(bench.holed_shape(name), 0.0)


def test_refusal_is_reported(bench, monkeypatch):
    from host_planner import planner
    from host_planner.fold import FoldError

    def refuse(*a, **k):
        raise FoldError("the fold walk failed at 36 lattice offsets\n(one line)")

    monkeypatch.setattr(planner, "plan_shape", refuse)
    d = bench.one_holed("annulus", 1e3, 0.0)
    assert d["refused"] == "FoldError: the fold walk failed at 36 lattice offsets (one line)"
    assert "links" not in d


def test_refusal_printed_by_the_table(bench, monkeypatch, capsys):
    refused = {"shape": "disc3", "target": 1e3, "l": 1.0, "angle": 0.0, "shape_holes": 3,
               "plan_s": 0.01, "refused": "LatticeError: hole 2 is too close to the outside"}

    def fake(argv, check=False):
        return subprocess.CompletedProcess(argv, 0, json.dumps(refused) + "\n", "")

    monkeypatch.setattr(bench, "_bench", fake)
    args = types.SimpleNamespace(holed=["disc3"], holed_sizes=[1e3], angle=0.0, png_sizes=[])
    bench.holed(args)
    out = capsys.readouterr().out
    assert "refused after 0.01 s: LatticeError: hole 2 is too close to the outside" in out

"""mypy's configuration covers every package, and no override leaves a module out.

CI runs ``mypy`` as ``pyproject.toml`` configures it (docs/design.md, "Static checks"): a new
top-level package left out of ``packages``, or an override that ignores a module's errors,
would silently shrink what is checked.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _mypy() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]


def test_every_package_is_checked():
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    assert {"bus", "link_spec", "link_firmware", "host_planner", "chainfold"} <= packages
    assert sorted(_mypy()["packages"]) == sorted(packages - {"tests", "bench"})


def test_no_module_is_left_out_by_an_override():
    # an override (ignore_errors, or a per-module relaxation) would leave part of a module
    # unchecked: none is left, and a new one must come with a reason and change this test
    assert "overrides" not in _mypy()
    assert "[[tool.mypy.overrides]]" not in (ROOT / "pyproject.toml").read_text()
    assert _mypy()["warn_unused_ignores"] is True

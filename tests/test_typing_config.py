"""mypy's configuration covers every package, and its overrides name real modules.

CI runs ``mypy`` as ``pyproject.toml`` configures it (docs/design.md, "Static checks"): a new
top-level package left out of ``packages``, or an override naming a module that was renamed,
would silently shrink what is checked.
"""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _mypy() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]


def _module_exists(name: str) -> bool:
    parts = name.split(".")
    if parts[-1] == "*":
        return (ROOT.joinpath(*parts[:-1]) / "__init__.py").is_file()
    path = ROOT.joinpath(*parts)
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def test_every_package_is_checked():
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    assert {"bus", "link_spec", "link_firmware", "host_planner", "chainfold"} <= packages
    assert sorted(_mypy()["packages"]) == sorted(packages - {"tests", "bench"})


def test_overrides_name_existing_modules_and_say_why():
    blocks = (ROOT / "pyproject.toml").read_text().split("[[tool.mypy.overrides]]")[1:]
    overrides = _mypy().get("overrides", [])
    assert len(blocks) == len(overrides)
    for o, block in zip(overrides, blocks, strict=True):
        mods = o["module"] if isinstance(o["module"], list) else [o["module"]]
        for m in mods:
            assert _module_exists(m), m
        if o.get("ignore_errors"):  # left unchecked: says so, with its count
            assert re.search(r"not typed yet: \d+ errors", block.split("\n[")[0]), mods

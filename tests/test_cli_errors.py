"""Bad input on the command line: one line on stderr, exit 2, no traceback."""
from __future__ import annotations

import pytest

from chainfold.cli import main


@pytest.mark.parametrize(
    "argv, expect",
    [
        (["fleet", "--links", "-3"], "--links -3: must be at least 1"),
        (["fleet", "--links", "3"], "cannot open the CAN bus"),
        (["host", "--plan", "/nonexistent/plan.json"], "cannot read plan"),
        (["plan", "default", "--angle", "nan"], "lattice angle must be a finite number"),
        (["plan", "default", "-l", "0"], "link length must be a positive number"),
    ],
)
def test_one_line_error_exit_2(argv, expect, capsys, monkeypatch):
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", "/nonexistent")  # no ~/.canrc
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expect in err[0], err
    assert "Traceback" not in err[0]

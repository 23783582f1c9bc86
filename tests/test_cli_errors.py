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
        (["plan", "default", "--angle", "nan"], "--angle nan: must be a number of degrees"),
        (["plan", "default", "-l", "0"], "link length must be a positive number"),
    ],
)
def test_one_line_error_exit_2(argv, expect, capsys, monkeypatch, tmp_path):
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    # an empty home: no ~/.canrc (a path that does not exist would be created by matplotlib
    # when the tests run as root)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expect in err[0], err
    assert "Traceback" not in err[0]


def test_one_subcommand_parsed_alone(tmp_path, capsys):
    """``chainfold verify`` builds only its own parser (no python-can/cantools imports: the
    fleet/host/run arguments come from python-can); help and unknown commands as before."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    plan = tmp_path / "p.json"
    plan.write_text('{"link_length": 1, '
                    '"vertices": [[0, 0], [1, 0], [0.5, 0.8660254037844386], [0, 0]]}')
    code = ("import sys; from chainfold.cli import main; rc = main(['verify', sys.argv[1]]); "
            "print(sorted(m for m in ('bus.pcan', 'can', 'cantools') if m in sys.modules)); "
            "sys.exit(rc)")
    r = subprocess.run([sys.executable, "-c", code, str(plan)], capture_output=True, text=True,
                       cwd=root, env=dict(os.environ, PYTHONPATH=str(root)), timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("PASS") and r.stdout.strip().endswith("[]"), r
    with pytest.raises(SystemExit):
        main(["-h"])
    out = capsys.readouterr().out
    assert all(c in out for c in ("plan", "verify", "run", "fleet", "host", "replay"))
    with pytest.raises(SystemExit):
        main(["verify", "-h"])
    assert capsys.readouterr().out.startswith("usage: chainfold verify")
    with pytest.raises(SystemExit):
        main(["nosuch"])
    assert "invalid choice: 'nosuch'" in capsys.readouterr().err

"""The CLI's progress line: shown on a terminal once a phase has taken a second, never elsewhere."""
from __future__ import annotations

import time

import chainfold.progress as progress_mod
from chainfold.progress import Progress


def test_progress_shows_a_phase_after_its_delay_and_clears(monkeypatch):
    monkeypatch.setattr(progress_mod, "DELAY_S", 3600.0)
    with Progress(enabled=True) as p:
        p.phase("planning")
        assert p._status is None and p._timer is not None  # not before the delay
    assert p._status is None and p._timer is None  # closed before the delay: never shown
    monkeypatch.setattr(progress_mod, "DELAY_S", 0.01)
    with Progress(enabled=True) as p:
        p.phase("planning")
        timer = p._timer
        assert timer is not None
        timer.join(60)  # the delay's timer has run (no fixed sleep: the machine may be loaded)
        assert not timer.is_alive() and p._status is not None
        p.phase("writing the plan")
        assert "writing the plan" in str(p._status.status)
    assert p._status is None and p._timer is None


def test_progress_off_when_stderr_is_not_a_terminal(capsys, monkeypatch):
    monkeypatch.setattr(progress_mod, "DELAY_S", 0.0)
    with Progress() as p:  # pytest captures stderr: not a terminal
        p.phase("planning")
        time.sleep(0.05)
        assert not p.enabled and p._status is None
    assert capsys.readouterr().err == ""


def test_rich_is_not_imported_where_stderr_cannot_be_a_terminal():
    """A pipe (the benchmarks, scripts): Progress is off without importing rich; with
    FORCE_COLOR rich decides, as before."""
    import os
    import subprocess
    import sys

    code = ("import sys; from chainfold.progress import Progress; p = Progress(); "
            "print(p.enabled, 'rich' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "TTY_COMPATIBLE")}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True)
    assert run.stdout.split() == ["False", "False"]
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**env, "FORCE_COLOR": "1"}, check=True)
    assert run.stdout.split() == ["True", "True"]

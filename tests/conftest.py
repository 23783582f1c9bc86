"""Suite-wide settings: the ``slow`` marker and the hypothesis profiles.

* ``@pytest.mark.slow`` marks a test that takes more than about 5 s on its own (a 2-core
  machine shared with other jobs).  The whole suite runs them; ``pytest -m "not slow"`` is the
  quick loop while working.
* Hypothesis runs under the profile named by ``CHAINFOLD_HYPOTHESIS`` (default ``ci``):
  ``ci`` is deterministic (derandomized: the same examples on every run and machine, no
  example database), ``dev`` draws new examples on every run and keeps failures in
  ``.hypothesis/``.  Neither has a per-example deadline: a deadline is a timed assertion, and
  the machines the suite runs on are noisy (speed belongs to ``bench/``).  A test's own
  ``@settings`` override the profile.
"""
from __future__ import annotations

import os

import pytest
from hypothesis import settings

PROFILES = {
    "ci": settings(derandomize=True, database=None, deadline=None, print_blob=True),
    "dev": settings(deadline=None),
}
for _name, _profile in PROFILES.items():
    settings.register_profile(_name, _profile)


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: takes more than about 5 s on its own; deselect with -m 'not slow'")
    name = os.environ.get("CHAINFOLD_HYPOTHESIS", "ci")
    if name not in PROFILES:
        raise pytest.UsageError(f"CHAINFOLD_HYPOTHESIS={name!r}: the hypothesis profiles are "
                                f"{', '.join(PROFILES)}")
    settings.load_profile(name)

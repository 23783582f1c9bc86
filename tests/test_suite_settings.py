"""The suite's own settings (tests/conftest.py): the hypothesis profile and the slow marker."""
import os

from hypothesis import settings


def test_the_hypothesis_profile_is_the_one_asked_for():
    name = os.environ.get("CHAINFOLD_HYPOTHESIS", "ci")
    s = settings()  # a test's settings start from the loaded profile
    assert settings.get_current_profile_name() == name
    if name == "ci":  # the same examples on every run and machine, nothing kept between runs
        assert s.derandomize and s.database is None and s.deadline is None


def test_slow_is_a_registered_marker(pytestconfig):
    assert any(m.startswith("slow:") for m in pytestconfig.getini("markers"))

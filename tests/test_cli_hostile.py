"""Every command refuses bad input the same way: one line, the documented exit code, no traceback.

The corpus (tests/hostile_corpus.py, one case per class of bad input in docs/errors.md) runs
through ``chainfold.cli.main`` in process and a sample of it in fresh interpreters (their
real stderr: no warnings either).  The exit code table of
docs/errors.md is checked against ``chainfold.boundary``, and its table of bad input against
the corpus, so the two cannot drift apart.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from chainfold import boundary
from chainfold.cli import main
from hostile_corpus import CASES, write_files

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "errors.md"


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    write_files(d)
    return d


@pytest.fixture
def clean_env(monkeypatch, corpus_dir):
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG", "CHAINFOLD_DEBUG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(corpus_dir / "home"))  # no ~/.canrc
    monkeypatch.chdir(corpus_dir)
    return corpus_dir


def _main(argv):
    try:
        return main(argv)
    except SystemExit as e:  # argparse: usage errors
        return e.code


@pytest.mark.parametrize("case", sorted(CASES))
def test_refused_in_one_line(case, clean_env, capsys):
    argv, code, needle = CASES[case]
    rc = _main(list(argv))
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert rc == code, (case, rc, err)
    assert len(lines) == 1 and needle in lines[0], (case, err)
    assert lines[0].startswith(f"chainfold {argv[0]}: error: "), lines[0]
    assert "Traceback" not in err and "internal error" not in err
    assert out == ""  # refused before anything ran


SUBPROCESS_SAMPLE = ["plan-fold-back", "run-l-0.01", "fleet-duration-nan", "log-nan-strict",
                     "shape-nan", "verify-deep", "argparse-int"]


def test_sample_in_fresh_interpreters(corpus_dir):
    """What a user sees: the real stderr of a new process (warnings, interpreter output)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG", "CHAINFOLD_DEBUG")}
    env.update(PYTHONPATH=str(ROOT), HOME=str(corpus_dir / "home"))
    procs = {case: subprocess.Popen([sys.executable, "-m", "chainfold.cli", *CASES[case][0]],
                                    cwd=corpus_dir, env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
             for case in SUBPROCESS_SAMPLE}
    # a report, not a refusal: the verifier's overflow warnings on 1e308 must not reach stderr
    procs["verify-huge"] = subprocess.Popen(
        [sys.executable, "-m", "chainfold.cli", "verify", "huge-plan.json"], cwd=corpus_dir,
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for case, p in procs.items():
        out, err = p.communicate(timeout=300)
        if case == "verify-huge":
            assert p.returncode == 1 and out.startswith("FAIL: 3 links") and err == "", err
            continue
        _argv, code, needle = CASES[case]
        assert p.returncode == code, (case, p.returncode, err)
        assert err.count("\n") == 1 and needle in err and "Traceback" not in err, (case, err)
        assert out == "", case


def test_lenient_log_skips_the_nan_line_and_says_so(clean_env, capsys):
    rc = _main(["replay", "nan.log", "--summary"])
    out, err = capsys.readouterr()
    assert rc == 0
    assert err.splitlines() == ["chainfold replay: nan.log: skipped line 1: timestamp is not a "
                                "finite number: '(nan) can0 03000001#00'"]
    assert "frames: 1 " in out and "malformed lines skipped: 1" in out


def test_no_verify_folds_loudly(clean_env, capsys):
    rc = _main(["run", "--plan", "collinear.json", "-q", "--no-verify", "--report", "r.json"])
    err = capsys.readouterr().err.splitlines()
    assert err == ["chainfold run: warning: --no-verify: collinear.json is folded without the "
                   "structural checks (chainfold verify collinear.json runs them)"]
    r = json.loads(Path("r.json").read_text())
    assert rc == 0 and r["plan_verified"] is False and r["links"] == 19


def test_fault_rules_that_did_nothing_are_reported(clean_env, capsys):
    spec = "loss=0.1/fn=PROBE_CMD,loss=0,node=5:cut@99999,dup=0.05"
    rc = _main(["run", "--plan", "strip.json", "-q", "--faults", spec, "--report", "r.json"])
    err = capsys.readouterr().err.splitlines()
    r = json.loads(Path("r.json").read_text())
    assert rc == 0 and r["ok"]
    assert r["fault_warnings"] == [
        "fault item 'loss=0' has probability 0: it injects nothing",
        "fault item 'loss=0.1/fn=PROBE_CMD' matched no frame in this run",
        "fault item 'node=5:cut@99999' never fired (the run ended before t = 99999 s)"]
    assert err == [f"chainfold run: warning: --faults: {w}" for w in r["fault_warnings"]]


def test_documented_node_event_forms_run(clean_env, capsys):
    """node=5:cut+1.5 (cut from the start for 1.5 s) parsed as an event called 'cut+1.5'."""
    rc = _main(["run", "--plan", "strip.json", "-q", "--faults", "node=5:cut+1.5",
                "--report", "r.json"])
    r = json.loads(Path("r.json").read_text())
    assert rc == 0 and r["faults"]["injected_by_kind"]["cut"] == 1 and "fault_warnings" not in r


def test_internal_error_exit_3_and_interrupt_130(capsys, monkeypatch):
    monkeypatch.delenv("CHAINFOLD_DEBUG", raising=False)

    def bug(args):
        raise KeyError("oops")

    assert boundary.guarded("run", bug, None) == boundary.EXIT_INTERNAL == 3
    err = capsys.readouterr().err
    assert err == ("chainfold run: internal error: KeyError: 'oops' "
                   "(set CHAINFOLD_DEBUG=1 for a traceback)\n")

    def interrupted(args):
        raise KeyboardInterrupt

    assert boundary.guarded("host", interrupted, None) == 130
    assert capsys.readouterr().err == "chainfold host: interrupted\n"
    monkeypatch.setenv("CHAINFOLD_DEBUG", "1")
    with pytest.raises(KeyError):
        boundary.guarded("run", bug, None)


def _table(title: str) -> list[list[str]]:
    """The rows of the markdown table under the heading ``title`` in docs/errors.md."""
    text = DOC.read_text()
    part = text.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]
    rows = [r.strip().strip("|").split("|") for r in part.splitlines() if r.startswith("|")]
    return [[c.strip() for c in r] for r in rows[2:]]  # past the header and its rule


def test_exit_code_table_is_the_boundary_s():
    codes = {int(r[0]): r[1] for r in _table("Exit codes")}
    consts = {v: k for k, v in vars(boundary).items() if k.startswith("EXIT_")}
    assert sorted(codes) == sorted(consts)
    for code, name in consts.items():
        assert f"`{name}`" in codes[code], (code, codes[code])


def test_every_corpus_case_is_in_the_table_and_back():
    """docs/errors.md names, per class of bad input, the corpus cases (``corpus:ID``) and the
    tests (``tests/FILE.py::NAME``) that cover it: every case is named, every name exists."""
    named, tests = set(), set()
    rows = _table("Bad input and hostile frames, and the tests that cover them")
    assert len(rows) >= 30
    for row in rows:
        cases = set(re.findall(r"corpus:([a-z0-9.\-]+)", row[-1]))
        these = set(re.findall(r"(tests/[a-z0-9_]+\.py)::([a-z0-9_]+)", row[-1]))
        # every row is covered, in exactly these words: nothing else in the tests column
        assert cases or these, row
        rest = re.sub(r"corpus:[a-z0-9.\-]+|tests/[a-z0-9_]+\.py::[a-z0-9_]+", "", row[-1])
        assert not rest.strip(), (row[0], rest)
        assert row[1], row
        named |= cases
        tests |= these
    assert named == set(CASES), sorted(set(CASES) ^ named)
    for path, name in sorted(tests):
        assert re.search(rf"^(async )?def {name}\(", (ROOT / path).read_text(), re.M), (path, name)


def _defined_tests() -> dict[str, set[str]]:
    """test function name -> the test files that define it."""
    out: dict[str, set[str]] = {}
    for f in (ROOT / "tests").glob("test_*.py"):
        for name in re.findall(r"^(?:async )?def (test_[a-z0-9_]+)\(", f.read_text(), re.M):
            out.setdefault(name, set()).add(f"tests/{f.name}")
    return out


def test_every_test_docs_security_names_exists():
    """docs/security.md names its tests as ``tests/FILE.py::NAME``, ``tests/FILE.py`` or, in
    its tables, ``NAME`` alone: each exists (where a file is given, in that file)."""
    text = (ROOT / "docs" / "security.md").read_text()
    defined = _defined_tests()
    qualified = re.findall(r"(tests/[a-z0-9_]+\.py)::\s*([a-z0-9_]+)", text)
    bare = set(re.findall(r"`(test_[a-z0-9_]+)`", text))
    files = set(re.findall(r"`(tests/[a-z0-9_]+\.py)`", text))
    assert len(qualified) + len(bare) >= 10 and files
    for path, name in qualified:
        assert path in defined.get(name, ()), (path, name)
    for name in sorted(bare):
        assert name in defined, name
    for path in sorted(files):
        assert (ROOT / path).is_file(), path

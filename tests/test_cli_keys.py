"""--key-file: the key the host and the links share, checked like any input (docs/security.md).

The refusals of bad key files given by flag are corpus cases (tests/hostile_corpus.py); here:
the same checks on ``$CHAINFOLD_KEY_FILE``, an unreadable file, the key given being the key
the frames are signed with (their MACs checked against it, off the log), and the demo key's
warning on a real bus.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from bus.codec import default_codec
from bus.logs import read_log
from bus.protocol import Fn, NmtCommand
from bus.secoc import DEMO_KEY, mac
from chainfold.cli import main
from hostile_corpus import write_files

C = default_codec()
KEY = bytes(range(100, 132))  # 32 bytes


@pytest.fixture
def here(tmp_path, monkeypatch):
    write_files(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("CHAINFOLD_KEY_FILE", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    return tmp_path


def _main(argv):
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


def _first_open_session_mac(log: Path):
    """(NMT open_session frame, its AUTH's Fv and Mac) from a log."""
    frames = list(read_log(str(log)))
    for i, f in enumerate(frames):
        d = C.decode(f.arbitration_id, bytes(f.data))
        if d.fn == Fn.NMT and d.signals["Command"] == NmtCommand.open_session:
            for g in frames[i + 1:]:
                a = C.decode(g.arbitration_id, bytes(g.data))
                if a.fn == Fn.AUTH:
                    return f, d.signals["Param"], a.signals["Fv"], a.signals["Mac"]
    raise AssertionError("no open_session with an AUTH in the log")


@pytest.mark.parametrize("form", ["hex", "raw"])
def test_the_frames_are_signed_with_the_key_given(here, capsys, form):
    k = here / "site.key"
    if form == "hex":
        k.write_text(KEY.hex() + "\n")
    else:
        k.write_bytes(KEY)
    rc = _main(["run", "--plan", "strip.json", "-q", "--key-file", str(k), "--log", "r.log",
                "--report", "r.json"])
    r = json.loads(Path("r.json").read_text())
    assert rc == 0 and r["ok"] and r["key"] == "--key-file"
    assert capsys.readouterr().err == ""          # a simulated run: no warning
    f, epoch, fv, m = _first_open_session_mac(here / "r.log")
    assert m == mac(KEY, epoch, f.arbitration_id, bytes(f.data), fv)
    assert m != mac(DEMO_KEY, epoch, f.arbitration_id, bytes(f.data), fv)


def test_the_demo_key_is_named_in_the_report(here):
    assert _main(["run", "--plan", "strip.json", "-q", "--log", "r.log",
                  "--report", "r.json"]) == 0
    assert json.loads(Path("r.json").read_text())["key"] == "demo"
    f, epoch, fv, m = _first_open_session_mac(here / "r.log")
    assert m == mac(DEMO_KEY, epoch, f.arbitration_id, bytes(f.data), fv)


@pytest.mark.parametrize("content, needle", [
    (None, "$CHAINFOLD_KEY_FILE no-such.key: no such file"),
    ("abcd", "$CHAINFOLD_KEY_FILE k: a key is 16 to 64 bytes, raw or as hex text (this file "
             "holds 2)"),
])
def test_a_bad_key_file_in_the_environment_is_refused(here, monkeypatch, capsys, content,
                                                       needle):
    name = "no-such.key" if content is None else "k"
    if content is not None:
        Path(name).write_text(content)
    monkeypatch.setenv("CHAINFOLD_KEY_FILE", name)
    assert _main(["run", "--plan", "strip.json", "-q", "--report", "r.json"]) == 2
    out, err = capsys.readouterr()
    assert err == f"chainfold run: error: {needle}\n" and out == ""
    assert not Path("r.json").exists()


def test_the_flag_wins_over_the_environment(here, monkeypatch):
    Path("bad.key").write_text("abcd")
    Path("good.key").write_text(KEY.hex())
    monkeypatch.setenv("CHAINFOLD_KEY_FILE", "bad.key")
    assert _main(["run", "--plan", "strip.json", "-q", "--key-file", "good.key",
                  "--report", "r.json"]) == 0


def test_an_unreadable_key_file_is_refused(here, monkeypatch, capsys):
    Path("k").write_text(KEY.hex())

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))
    monkeypatch.setattr(Path, "read_bytes", denied)   # (the tests may run as root)
    assert _main(["fleet", "--key-file", "k", "-i", "virtual", "-c", "keys"]) == 2
    assert capsys.readouterr().err == ("chainfold fleet: error: --key-file k: cannot read it: "
                                       "Permission denied\n")


def test_the_demo_key_on_a_real_bus_is_a_warning_and_a_key_file_is_not(here, capsys):
    argv = ["host", "--plan", "strip.json", "-i", "virtual", "-c", "keys-demo", "-q",
            "--wait", "0.2", "--timeout", "0.5", "--report", "h.json"]
    assert _main(argv) == 1                       # nobody answers: halted
    err = capsys.readouterr().err.splitlines()
    assert err[0] == ("chainfold host: warning: no --key-file (nor $CHAINFOLD_KEY_FILE): the "
                      "links and the host use the public demo key, with which anyone on the "
                      "bus can command the chain")
    assert json.loads(Path("h.json").read_text())["key"] == "demo"
    Path("k").write_text(KEY.hex())
    assert _main([*argv, "--key-file", "k"]) == 1
    assert "warning" not in capsys.readouterr().err
    assert json.loads(Path("h.json").read_text())["key"] == "--key-file"

"""chainfold replay on logs made by independent tools: can-utils log2asc / asc2log round trips
(the .asc read back through python-can's reader, the re-made .log through ours), and .blf
written by python-can."""
from __future__ import annotations

import shutil
import subprocess

import pytest

from bus.codec import frame as mkframe
from bus.codec import plan_frames
from bus.frame import Frame
from bus.logs import format_candump, open_writer
from chainfold import cmd_replay
from chainfold.replay import Decoder, LogSource

CAN_UTILS = shutil.which("log2asc") and shutil.which("asc2log")
needs_can_utils = pytest.mark.skipif(not CAN_UTILS, reason="can-utils (log2asc/asc2log) missing")


def sample_frames():
    fr = []
    fr += plan_frames([1, -1, 0, 2, -2, 1, 1], 4)
    fr.append(mkframe("NMT", Command=1, Session=4))
    for k in range(1, 9):
        fr.append(mkframe("FOLD_DONE", node=k, Session=4, Angle=60.0 * ((k % 5) - 2),
                          Turn=(k % 5) - 2, Latch=2 if k == 5 else 0, Contact=int(k == 5)))
    fr.append(mkframe("FOLD_CMD", node=6, Session=4, Seq=3, Turn=-1))
    fr.append(mkframe("ACK", node=6, Function=0x20, Session=4, Seq=3))
    fr.append(mkframe("HEARTBEAT", node=2, State=8, Session=4, Uptime=12))
    fr.append(Frame(0x123, b"\x11\x22", is_extended=False))       # not ours, 11-bit
    fr.append(Frame(0x05000003, bytes(2), is_remote=True))        # remote
    fr.append(Frame(0x03000007, bytes(12), is_fd=True))           # FD
    for i, f in enumerate(fr):
        f.timestamp = 1700000000.0 + 0.000250 * (i + 1)
    return fr


def keys(path):
    dec = Decoder()
    out = []
    for _, f in LogSource(str(path), strict=True):
        it = dec.classify(f)
        out.append((f.arbitration_id, f.data, f.is_extended, f.is_remote, f.is_fd, it.kind,
                    it.name, it.node, it.reason))
    return out


def write_log(path, frames):
    path.write_text("\n".join(format_candump(f) for f in frames) + "\n")


@needs_can_utils
def test_log2asc_then_python_can_reads_the_same(tmp_path):
    fr = sample_frames()
    log = tmp_path / "run.log"
    write_log(log, fr)
    asc = tmp_path / "run.asc"
    subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "can0"], check=True)
    assert keys(asc) == keys(log)
    assert len(keys(log)) == len(fr)
    # timestamps: python-can's ASC reader gives them relative to the first frame
    ts_log = [f.timestamp for _, f in LogSource(str(log))]
    ts_asc = [f.timestamp for _, f in LogSource(str(asc))]
    assert all(abs((a - ts_log[0]) - b) < 2e-6 for a, b in zip(ts_log, ts_asc, strict=True))


@needs_can_utils
def test_log2asc_asc2log_round_trip(tmp_path):
    fr = sample_frames()
    log = tmp_path / "run.log"
    write_log(log, fr)
    asc = tmp_path / "run.asc"
    back = tmp_path / "back.log"
    subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "can0"], check=True)
    subprocess.run(["asc2log", "-I", str(asc), "-O", str(back)], check=True,
                   stderr=subprocess.DEVNULL)
    assert keys(back) == keys(log)  # asc2log adds direction flags: read as well


@needs_can_utils
def test_error_frames_through_asc(tmp_path):
    # log2asc writes every error frame as "ErrorFrame" (the class is lost), asc2log reads it
    # back as a bus-error class frame; both still count as error frames in the summary
    log = tmp_path / "err.log"
    log.write_text("(1700000000.000100) can0 20000040#0000000000000000\n"
                   "(1700000000.000200) can0 03000001#0300000000\n"
                   "(1700000000.000300) can0 20000004#0004000000000000\n")
    asc = tmp_path / "err.asc"
    back = tmp_path / "err2.log"
    subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "can0"], check=True)
    subprocess.run(["asc2log", "-I", str(asc), "-O", str(back)], check=True,
                   stderr=subprocess.DEVNULL)
    for p in (log, asc, back):
        k = [x[5] for x in keys(p)]
        assert k == ["error", "msg", "error"], p


def test_blf_written_by_python_can(tmp_path):
    fr = [f for f in sample_frames() if not f.is_fd]
    blf = tmp_path / "run.blf"
    w = open_writer(str(blf))
    for f in fr:
        w.write(f)
    w.close()
    log = tmp_path / "run.log"
    write_log(log, fr)
    assert keys(blf) == keys(log)


def test_cli_on_asc(tmp_path, capsys):
    if not CAN_UTILS:
        pytest.skip("can-utils missing")
    log = tmp_path / "run.log"
    write_log(log, sample_frames())
    asc = tmp_path / "run.asc"
    subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "can0"], check=True)
    assert cmd_replay.main([str(asc), "--summary"]) == 0
    out = capsys.readouterr().out
    assert "FOLD_DONE        8" in out and "not ours: 3" in out


def test_broken_asc_is_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.blf"
    bad.write_bytes(b"not a blf file at all")
    assert cmd_replay.main([str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.blf" in err[0]

"""Logs: record a bus, read back frame for frame; can-utils log2asc/asc2log; hand-written lines."""
import asyncio
import shutil
import subprocess

import can
import pytest

from bus.clock import run_virtual
from bus.frame import Frame
from bus.logs import (
    CandumpReader,
    LogFormatError,
    LogRecorder,
    format_candump,
    frames_from_text,
    read_log,
)
from bus.protocol import Fn, make_id
from bus.simbus import SimBus

EPOCH = 1_700_000_000.0


def _traffic():
    fs = [Frame(make_id(Fn.PLAN_CHUNK, k), bytes([k, 1, 2, 3, 4, 5, 6, 7])) for k in range(5)]
    fs += [Frame(make_id(Fn.FOLD_DONE, 3), b"\x01\x70\x17\x01\x00"),
           Frame(make_id(Fn.ESTOP), bytes(4)), Frame(0x123, b"\xaa", is_extended=False),
           Frame(make_id(Fn.STATUS_REQ, 2), b"", is_remote=True),
           Frame(make_id(Fn.HEARTBEAT, 1), b"")]
    return fs


def _record(path):
    async def main():
        bus = SimBus(seed=1)
        a, b = bus.attach("a"), bus.attach("b")
        rec = LogRecorder(bus, path, time_offset=EPOCH)
        sent = _traffic()
        for f in sent[:6]:
            a.send(f)
        await asyncio.sleep(0.01)
        for f in sent[6:]:
            b.send(f)
        await bus.wait_idle()
        rec.close()
        return rec.count
    return run_virtual(main())


def _wire_order(sent):
    """The order the bus puts them on the wire: first batch by ID, then the second batch."""
    first = sorted(sent[:6], key=lambda f: f.arbitration_id)
    estop, std, req, hb = sent[6:]
    # arbitration compares the 11-bit base ID first (the top 11 bits of the 29): ESTOP 0x004
    # beats the standard frame 0x123, which beats STATUS_REQ 0x140 and HEARTBEAT 0x1C0
    return [*first, estop, std, req, hb]


def test_candump_round_trip(tmp_path):
    p = tmp_path / "run.log"
    assert _record(p) == 10
    lines = p.read_text().splitlines()
    assert lines[0].startswith("(1700000000.000") and " can0 " in lines[0]
    assert lines[0].split()[2] == f"{make_id(Fn.FOLD_DONE, 3):08X}#0170170100"
    assert lines[6].split()[2] == f"{make_id(Fn.ESTOP):08X}#00000000"
    got = list(read_log(p))
    assert [f.key() for f in got] == [f.key() for f in _wire_order(_traffic())]
    ts = [f.timestamp for f in got]
    assert ts == sorted(ts) and all(t > EPOCH for t in ts)


@pytest.mark.parametrize("ext", ["asc", "blf"])
def test_python_can_formats_round_trip(tmp_path, ext):
    p = tmp_path / f"run.{ext}"
    _record(p)
    got = list(read_log(p))
    want = _wire_order(_traffic())
    assert [(f.arbitration_id, f.data, f.is_extended, f.is_remote) for f in got] == \
        [(f.arbitration_id, f.data, f.is_extended, f.is_remote) for f in want]


@pytest.mark.skipif(shutil.which("log2asc") is None, reason="can-utils not installed")
def test_log2asc_agrees_with_what_was_sent(tmp_path):
    p = tmp_path / "run.log"
    _record(p)
    out = tmp_path / "run.asc"
    subprocess.run(["log2asc", "-I", str(p), "-O", str(out), "can0"], check=True, timeout=30)
    got = [m for m in can.ASCReader(str(out))]  # an independent writer + python-can's reader
    want = _wire_order(_traffic())
    assert len(got) == len(want)
    for m, f in zip(got, want, strict=False):
        assert m.arbitration_id == f.arbitration_id and m.is_extended_id == f.is_extended
        assert m.is_remote_frame == f.is_remote
        if not f.is_remote:
            assert bytes(m.data) == f.data
    # log2asc writes times relative to the first frame
    t0 = next(iter(read_log(p))).timestamp
    for m, f in zip(got, list(read_log(p)), strict=False):
        assert m.timestamp == pytest.approx(f.timestamp - t0, abs=2e-6)
    # and back with asc2log: our reader reads its output (with its trailing direction flags)
    back = subprocess.run(["asc2log", "-I", str(out)], check=True, capture_output=True, text=True,
                          timeout=30).stdout
    frames = frames_from_text(back)
    assert [(f.arbitration_id, f.data, f.is_remote) for f in frames] == \
        [(f.arbitration_id, f.data if not f.is_remote else b"", f.is_remote) for f in want]


def test_error_frames_recorded_and_read(tmp_path):
    from bus.faults import FaultLayer
    p = tmp_path / "err.log"

    async def main():
        bus = SimBus(seed=2, faults=FaultLayer(seed=2).corrupt(1.0))
        a = bus.attach("a")
        with LogRecorder(bus, p):
            a.send(Frame(make_id(Fn.STATUS, 1), bytes(7)))
            await bus.wait_idle()
    run_virtual(main())
    line = p.read_text().splitlines()[0]
    # as SocketCAN reports a CRC error: CAN_ERR_FLAG | CAN_ERR_PROT | CAN_ERR_BUSERROR, data[3]
    # the location (CAN_ERR_PROT_LOC_CRC_SEQ), the type unspecified
    assert line.split()[2] == "20000088#0000000800000000"
    (f,) = list(read_log(p))
    assert f.is_error and f.arbitration_id == 0x88
    # python-can's own candump reader sees an error frame, not a data frame of ID 0x88 (it
    # keeps neither the class bits nor the data of an error frame: ID 0, no data)
    (m,) = list(can.CanutilsLogReader(str(p)))
    assert m.is_error_frame and m.arbitration_id == 0 and m.dlc == 0
    if shutil.which("log2long"):  # can-utils: the flag and the classes in the ID
        out = subprocess.run(["log2long"], input=p.read_text(), capture_output=True,
                             text=True, check=True, timeout=30).stdout
        assert "20000088" in out and "ERRORFRAME" in out


HAND = """\
(1700000000.000001) can0 12345678#0102
(1700000000.000002) can0 123#11.22.33
(1700000000.000003) can0 20000040#0000000000000000
(1700000000.000004) can0 20000004#0004000000000000
(1700000000.000005) can0 1F334455#1122334455667788_E
(1700000000.000006) can0 123##1112233
(1700000000.000007) can0 00000123##0
(1700000000.000008) can0 123#R
(1700000000.000009) can0 123#R5
(1700000000.000010) can0 00000123#

(1700000000.000011) vcan1 7FF#DEADBEEF T
"""


def test_hand_written_lines_of_every_kind():
    fs = frames_from_text(HAND)
    assert len(fs) == 11
    assert fs[0].arbitration_id == 0x12345678 and fs[0].is_extended and fs[0].data == b"\x01\x02"
    assert fs[1].data == b"\x11\x22\x33" and not fs[1].is_extended
    assert fs[2].is_error and fs[2].arbitration_id == 0x40  # bus-off class: python-can misreads
    assert fs[3].is_error and fs[3].arbitration_id == 0x4
    assert fs[4].data == bytes.fromhex("1122334455667788")
    assert fs[5].is_fd and fs[5].data == b"\x11\x22\x33" and not fs[5].is_extended
    assert fs[6].is_fd and fs[6].data == b"" and fs[6].is_extended
    assert fs[7].is_remote and fs[7].data == b""
    assert fs[8].is_remote and len(fs[8].data) == 5
    assert fs[9].is_extended and fs[9].arbitration_id == 0x123 and fs[9].data == b""
    assert fs[10].channel == "vcan1" and fs[10].data == b"\xde\xad\xbe\xef"
    # our writer writes what we read (canonical form)
    for f in fs:
        again = frames_from_text(format_candump(f, f.channel or "can0"))[0]
        assert again.key() == f.key() and again.timestamp == f.timestamp


@pytest.mark.parametrize("line,reason", [
    ("1700000000.1 can0 123#11", "parentheses"),
    ("(x) can0 123#11", "timestamp"),
    ("(1.0) can0 12#11", "3 or 8"),
    ("(1.0) can0 800#11", "standard identifier"),
    ("(1.0) can0 123#1", "data"),
    ("(1.0) can0 123#GG", "data"),
    ("(1.0) can0 123#112233445566778899", "longer than 8"),
    ("(1.0) can0 123#11..22", "separated"),  # (can-utils allows 11.2233: groups of bytes)
    ("(1.0) can0 123#112.233", "separated"),
    ("(1.0) can0 123#11_E", "suffix"),
    ("(1.0) can0 123##", "flags"),
    ("(1.0) can0 123##0112233445566778899", "FD length"),
    ("(1.0) can0 123#R9", "remote"),
    ("(1.0) can0 1234", "'#'"),
    ("(1.0) can0", "expected"),
    ("(1.0) can0 123#11 extra stuff", "trailing"),
])
def test_malformed_lines_name_their_line_number(line, reason):
    text = "(1.0) can0 123#11\n" + line + "\n(2.0) can0 123#22\n"
    with pytest.raises(LogFormatError) as ei:
        frames_from_text(text)
    assert ei.value.lineno == 2 and reason in str(ei.value)
    r = CandumpReader(__import__("io").StringIO(text), strict=False)
    assert [f.data for f in r] == [b"\x11", b"\x22"] and [e.lineno for e in r.errors] == [2]


async def test_record_a_python_can_bus(tmp_path):
    from bus.pcan import PcanBus
    p = tmp_path / "pcan.log"
    with PcanBus(interface="virtual", channel="cf-log-test") as a, \
            PcanBus(interface="virtual", channel="cf-log-test") as b:
        rec_a, rec_b = LogRecorder(a, p), LogRecorder(b, tmp_path / "b.log")
        rx = b.attach("rx")
        tx = a.attach("tx")
        sent = _traffic()
        for f in sent:
            tx.send(f)
        for _ in sent:
            assert await rx.recv(timeout=2) is not None
        rec_a.close()
        rec_b.close()
    assert [f.key() for f in read_log(p)] == [f.key() for f in sent]  # sender side, in order
    assert [f.key() for f in read_log(tmp_path / "b.log")] == [f.key() for f in sent]


async def test_epoch_offset_for_real_time_runs(tmp_path):
    import time as _t
    bus = SimBus()
    a = bus.attach("a")
    with LogRecorder(bus, tmp_path / "e.log", time_offset="epoch"):
        a.send(Frame(0x100, b"\x01"))
        await bus.wait_idle()
    (f,) = list(read_log(tmp_path / "e.log"))
    assert abs(f.timestamp - _t.time()) < 5

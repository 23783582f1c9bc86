"""chainfold replay: reading and decoding hand-written candump lines of every kind, strict vs
lenient, summary figures, bad files, and the CLI."""
from __future__ import annotations

import io
import json
import random

import pytest

from bus.codec import frame as mkframe
from bus.logs import format_candump
from bus.simbus import frame_bits
from chainfold import cmd_replay
from chainfold.replay import Decoder, LogFormatError, LogOpenError, LogSource, scan
from chainfold.replay.bits import classic_bits

# line, expected (kind, name-or-reason, node, signals-subset or error info)
LINES = [
    # classic extended, ours: FOLD_DONE node 7 (Session 3, Latch engaged, Contact, Boundary,
    # 60 deg, +1)
    ("(1700000000.000100) can0 03000007#E370170100",
     ("msg", "FOLD_DONE", 7, {"Session": 3, "Latch": "engaged", "Contact": 1, "Boundary": 1,
                              "Angle": 60.0, "Turn": 1, "Seq": 0})),
    # same bytes with '.' separators
    ("(1700000000.000200) can0 03000008#E3.70.17.01.00",
     ("msg", "FOLD_DONE", 8, {"Session": 3, "Latch": "engaged", "Angle": 60.0, "Turn": 1})),
    # 8-byte frame with a length-code suffix _E (DLC 14 on the wire, 8 bytes)
    ("(1700000000.000300) can0 10000000#0107000078563412_E",
     ("msg", "PLAN_BEGIN", 0, {"Session": 1, "NTurns": 7, "Crc": 0x12345678})),
    # lower-case hex, negative angle (-120.00 deg = 0xD120), turn -2
    ("(1700000000.000400) can0 03000009#1320d1fe00",
     ("msg", "FOLD_DONE", 9, {"Session": 3, "Latch": "engaging", "Angle": -120.0, "Turn": -2})),
    # host command, FOLD_CMD to node 5: session 3, seq 1, turn -1
    ("(1700000000.000500) can0 02000005#0301FF",
     ("msg", "FOLD_CMD", 5, {"Session": 3, "Flags": 0, "Seq": 1, "Turn": -1})),
    # ACK nack from 4: Function=PLAN_END (258 = 0x102), Result nack, Session 2,
    # Reason missing_chunk, Detail 3
    ("(1700000000.000600) can0 04000004#02810200050300",
     ("msg", "ACK", 4, {"Function": "PLAN_END", "Result": "nack", "Session": 2,
                        "Reason": "missing_chunk", "Detail": 3})),
    # standard 11-bit frame: not ours
    ("(1700000000.000700) can0 123#1122", ("foreign", "standard_id", None, None)),
    # 8-digit ID with a small value is extended (candump's rule): unknown function code
    ("(1700000000.000800) can0 00000123#11", ("foreign", "unknown_id", None, None)),
    # wrong length for FOLD_DONE, reserved bit set in FOLD_CMD
    ("(1700000000.000900) can0 03000007#E3701701", ("foreign", "bad_length", None, None)),
    ("(1700000000.001000) can0 02000005#0301FF00", ("foreign", "bad_length", None, None)),
    ("(1700000000.001100) can0 01000000#0100000000000080", ("msg", "NMT", 0,
                                                             {"Command": "start", "Session": 0,
                                                              "Param": 0x80000000})),
    ("(1700000000.001200) can0 05000003#0300", ("msg", "STATUS_REQ", 3, {"Session": 3, "Seq": 0})),
    # CAN FD (##, flags nibble), extended and standard: not ours
    ("(1700000000.001300) can0 03000007##1E370170100", ("foreign", "fd", None, None)),
    ("(1700000000.001400) can0 123##0112233445566778899AABBCC", ("foreign", "fd", None, None)),
    # remote frames, with and without a length
    ("(1700000000.001500) can0 05000003#R", ("foreign", "remote", None, None)),
    ("(1700000000.001600) can0 05000003#R2", ("foreign", "remote", None, None)),
    ("(1700000000.001700) can0 7FF#R8", ("foreign", "remote", None, None)),
    # error frames by CAN_ERR_FLAG, several classes (python-can reads 20000040 as data)
    ("(1700000000.001800) can0 20000040#0000000000000000", ("error", ["bus_off"], None, {})),
    ("(1700000000.001900) can0 20000004#0020000000000000",
     ("error", ["controller"], None, {"controller": ["tx_passive"]})),
    ("(1700000000.002000) can0 20000002#0500000000000000",
     ("error", ["lost_arbitration"], None, {"lost_arbitration_bit": 5})),
    ("(1700000000.002100) can0 20000088#0000040A00000000",
     ("error", ["protocol", "bus_error"], None, {"protocol": ["stuff"], "location": "data"})),
    ("(1700000000.002200) can0 20000020#0000000000000000", ("error", ["no_ack"], None, {})),
    ("(1700000000.002300) can0 20000204#0010000000008060",
     ("error", ["controller", "counters"], None,
      {"controller": ["rx_passive"], "tec": 128, "rec": 96})),
    ("(1700000000.002400) can0 20000100#0000000000000000", ("error", ["restarted"], None, {})),
    # asc2log appends a direction flag
    ("(1700000000.002500) can0 03000007#E370170100 R",
     ("msg", "FOLD_DONE", 7, {"Angle": 60.0})),
]

GARBAGE = [
    "hello world",
    "(abc) can0 123#00",
    "1700000000.1 can0 123#00",
    "(1700000000.002600) can0 12#00",
    "(1700000000.002600) can0 123#0",
    "(1700000000.002600) can0 123#112233445566778899",
    "(1700000000.002600) can0 03000007#E3.7",
    "(1700000000.002600) can0 123#1122_E",
    "(1700000000.002600) can0 123#R9",
    "(1700000000.002600) can0 123#11#22",
    "(1700000000.002600) can0 123##",
    "(1700000000.002600) can0 40000000#00",
    "(1700000000.002600) can0 G23#00",
    "(1700000000.002600) can0 123#00 extra fields",
]


def _check(item, dec, frame, exp):
    kind, what, node, sig = exp
    assert item.kind == kind
    rec = dec.record(1, frame, item)
    if kind == "msg":
        assert item.name == what and item.node == node
        for k, v in sig.items():
            assert rec["signals"][k] == v, (k, rec["signals"])
    elif kind == "foreign":
        assert item.reason == what
    else:
        assert rec["error"]["classes"] == what
        for k, v in sig.items():
            assert rec["error"][k] == v


@pytest.mark.parametrize("line,exp", LINES, ids=[l.split()[2] for l, _ in LINES])
def test_every_kind_decodes_exactly(line, exp):
    dec = Decoder()
    [(lineno, f)] = list(LogSource(_tmp(line)))
    item = dec.classify(f)
    _check(item, dec, f, exp)
    assert dec.human(f, item).startswith(line.split()[0])  # timestamp first
    json.loads(dec.json_line(lineno, f, item))


_TMP: list = []


def _tmp(text):
    import tempfile
    fh = tempfile.NamedTemporaryFile("w", suffix=".log", delete=False)
    fh.write(text + "\n")
    fh.close()
    _TMP.append(fh.name)
    return fh.name


def _mixed(tmp_path):
    rows = []
    g = iter(GARBAGE)
    for i, (line, _) in enumerate(LINES):
        rows.append(line)
        if i % 2 == 1:
            rows.append(next(g, ""))
    rows.extend(g)
    rows.insert(3, "")  # blank lines are not errors
    p = tmp_path / "mixed.log"
    p.write_text("\n".join(rows) + "\n")
    bad_lines = [i + 1 for i, r in enumerate(rows) if r in GARBAGE]
    return p, bad_lines


def test_lenient_counts_and_reports_line_numbers(tmp_path):
    p, bad = _mixed(tmp_path)
    seen = []
    summ, _, src = scan(str(p), on_error=seen.append)
    assert [e.lineno for e in seen] == bad
    assert summ.malformed == len(GARBAGE) == src.n_errors
    assert summ.frames == len(LINES)
    assert summ.per_kind == {"msg": 9, "foreign": 9, "error": 7}
    assert summ.error_frames == 7
    assert summ.error_classes["bus_off"] == 1 and summ.error_classes["controller"] == 2
    assert summ.foreign["fd"] == 2 and summ.foreign["remote"] == 3
    assert summ.foreign["standard_id"] == 1


def test_strict_raises_at_first_bad_line(tmp_path):
    p, bad = _mixed(tmp_path)
    with pytest.raises(LogFormatError) as ei:
        scan(str(p), strict=True)
    assert ei.value.lineno == bad[0]


def test_cli_strict_and_lenient(tmp_path, capsys):
    p, bad = _mixed(tmp_path)
    assert cmd_replay.main([str(p), "--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"line {bad[0]}" in err[0]
    assert cmd_replay.main([str(p)]) == 0
    cap = capsys.readouterr()
    assert len(cap.err.strip().splitlines()) == len(GARBAGE)
    assert f"skipped line {bad[-1]}" in cap.err
    out = cap.out.splitlines()
    assert sum(1 for l in out if l.startswith("(1700000000.")) == len(LINES)
    assert f"malformed lines: {len(GARBAGE)}" in cap.out
    assert "FOLD_DONE      from=7     Session=3 Latch=engaged Contact=1 Boundary=1 " \
           "Angle=60.00deg Turn=+1(+60deg) Seq=0" in cap.out
    assert "ERROR          controller,counters controller=rx_passive tec=128 rec=96" in cap.out


def test_cli_json_one_object_per_line(tmp_path, capsys):
    p, _ = _mixed(tmp_path)
    assert cmd_replay.main([str(p), "--json"]) == 0
    out = capsys.readouterr().out.splitlines()
    objs = [json.loads(l) for l in out]
    assert len(objs) == len(LINES) + 1
    assert objs[0]["msg"] == "FOLD_DONE" and objs[0]["signals"]["Latch"] == "engaged"
    assert objs[0]["line"] == 1
    s = objs[-1]["summary"]
    assert s["malformed_lines"]["total"] == len(GARBAGE)
    assert s["error_frames"]["classes"]["bus_off"] == 1


def test_missing_and_unreadable_files(tmp_path, capsys):
    assert cmd_replay.main([str(tmp_path / "nope.log")]) == 2
    e = capsys.readouterr().err.strip().splitlines()
    assert len(e) == 1 and "no such file" in e[0]
    assert cmd_replay.main([str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    with pytest.raises(LogOpenError, match="no such file"):
        LogSource(str(tmp_path / "nope.log"))


def test_summary_figures(tmp_path):
    frames = []
    t = 10.0
    for k in range(1, 6):
        f = mkframe("FOLD_DONE", node=k, Session=1, Angle=60.0 * (k % 3 - 1), Turn=k % 3 - 1)
        frames.append(f)
    cmd = mkframe("FOLD_CMD", node=3, Session=1, Seq=4, Turn=1)
    seq = [frames[0], frames[1], cmd, cmd, frames[2], frames[3], cmd, frames[4], frames[4]]
    lines = []
    for f in seq:
        t += 0.03
        f = f.copy(timestamp=t)
        lines.append(format_candump(f))
    lines.append(f"({t + 0.01:.6f}) can0 20000040#0000000000000000")
    p = tmp_path / "s.log"
    p.write_text("\n".join(lines) + "\n")
    summ, _, _ = scan(str(p), window=0.1)
    assert summ.per_msg == {"FOLD_DONE": 6, "FOLD_CMD": 3}
    assert summ.per_node == {1: 1, 2: 1, 3: 1, 4: 1, 5: 2}
    assert summ.host_frames == 3
    assert summ.retrans == {"FOLD_CMD": 2, "FOLD_DONE": 1}
    assert summ.back_to_back == 2
    bits = sum(frame_bits(f.arbitration_id, f.data) for f in seq) + 14
    assert summ.bits_total == bits
    series = summ.load_series()
    assert abs(sum(x for _, x in series) * 1e6 * 0.1 - bits) < 1e-6
    assert all(abs(t0 * 10 - round(t0 * 10)) < 1e-9 for t0, _ in series)
    d = summ.to_json()
    assert d["retransmissions"]["total"] == 3 and d["error_frames"]["total"] == 1


def test_classic_bits_equal_frame_bits():
    r = random.Random(7)
    for _ in range(3000):
        ext = r.random() < 0.7
        remote = r.random() < 0.1
        arb = r.getrandbits(29 if ext else 11)
        n = r.randint(0, 8)
        data = bytes(r.choice([0, 255, r.getrandbits(8)]) for _ in range(n))
        assert classic_bits(arb, data, ext, remote) == frame_bits(arb, data, ext, remote)


def test_stdin(monkeypatch, capsys):
    text = "(1.000000) can0 03000007#E370170100\n"
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(text.encode())))
    assert cmd_replay.main(["-", "--json", "--no-summary"]) == 0
    assert json.loads(capsys.readouterr().out)["node"] == 7


def test_fast_line_parser_agrees_with_bus_logs():
    from bus.logs import parse_candump_line
    from chainfold.replay.reader import parse_line
    r = random.Random(3)
    lines = [l for l, _ in LINES] + GARBAGE + ["", "  ", "(1.5) can0 123#", "(1.5) can0 123#\n",
                                                "(1.5)  can0 123#00", " (1.5) can0 123#00",
                                                "(1.5) can0 800#00", "(1.5) can0 1FFFFFFF#00",
                                                "(1.5) can0 20000000#00", "(1e3) can0 123#00",
                                                "(1.5) ca#n0 123#00", "(1.5) can0 123#0g"]
    for _ in range(3000):
        ident = r.choice([f"{r.getrandbits(12):03X}", f"{r.getrandbits(31):08X}",
                          f"{r.getrandbits(29):08x}", f"{r.getrandbits(8):02X}"])
        data = "".join(r.choice("0123456789abcdefABCDEF") for _ in range(r.randint(0, 18)))
        lines.append(f"({r.randint(0, 2**31)}.{r.randint(0, 999999):06d}) can{r.randint(0, 9)} "
                     f"{ident}#{data}" + r.choice(["", "\n", " ", " R\n"]))
    def run(fn, line, i):
        try:
            f = fn(line, i)
        except LogFormatError as e:
            return ("error", e.lineno)
        return None if f is None else (f.key(), f.timestamp, f.channel)

    for i, line in enumerate(lines):
        assert run(parse_line, line, i) == run(parse_candump_line, line, i), line


def test_streams_in_bounded_memory(tmp_path):
    import tracemalloc
    fr = [mkframe("FOLD_DONE", node=k, Session=1, Angle=60.0, Turn=1) for k in range(1, 51)]
    p = tmp_path / "big.log"
    with open(p, "w") as fh:
        for i in range(10_000):
            f = fr[i % 50]
            f.timestamp = 1.0 + i * 1e-4
            fh.write(format_candump(f) + "\n")
    scan(str(p))  # warm the caches (codec, header bits)
    tracemalloc.start()
    summ, _, _ = scan(str(p))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert summ.frames == 10_000
    assert peak < 1_000_000, peak  # 10k frames held as Frame objects would be ~2 MB


def test_cli_log_of_only_malformed_lines_is_an_error(tmp_path, capsys):
    """Every line skipped leaves nothing: exit 2 naming the count, not an empty summary and 0."""
    p = tmp_path / "bad.log"
    p.write_text("".join(g + "\n" for g in GARBAGE))
    assert cmd_replay.main([str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].endswith(f"no readable frame in it, only {len(GARBAGE)} malformed line(s)")
    assert len(err) == len(GARBAGE) + 1  # each skipped line named, then the one error

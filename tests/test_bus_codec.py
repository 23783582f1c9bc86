"""Codec: every message round-trips, boundary values, agreement with cantools, garbage frames."""
import itertools
import random
import subprocess
import sys
import zlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus import codec, protocol
from bus.codec import (
    BadLength,
    BadValue,
    DecodeError,
    EncodeError,
    NotData,
    PlanAssembler,
    UnknownId,
    decode,
    encode,
    pack_chunk,
    plan_crc,
    plan_frames,
    unpack_chunk,
    unpack_plan,
)
from bus.frame import Frame
from bus.protocol import Fn, function_of, make_id, node_of

C = codec.default_codec()
REQUIRED = ["ESTOP", "EMCY", "NMT", "AUTH", "FOLD_CMD", "PROBE_CMD", "FOLD_DONE", "PROBE_RESULT",
            "BOUNDARY_EVENT", "ACK", "STATUS_REQ", "STATUS", "CHAIN_REPORT", "HEARTBEAT",
            "BOOTUP", "PLAN_BEGIN", "PLAN_CHUNK", "PLAN_END"]


def test_message_set_and_function_codes_match_enum():
    names = {m.name for m in C.db.messages}
    assert set(REQUIRED) <= names
    for m in C.db.messages:
        assert m.is_extended_frame
        assert node_of(m.frame_id) == 0
        assert Fn[m.name] == function_of(m.frame_id)
    # priorities as in docs/design.md: lower function code = higher priority
    order = ["ESTOP", "EMCY", "NMT", "AUTH", "FOLD_CMD", "FOLD_DONE", "ACK", "STATUS",
             "CHAIN_REPORT",
             "HEARTBEAT", "PLAN_BEGIN", "PLAN_CHUNK", "PLAN_END"]
    assert [Fn[n] for n in order] == sorted(Fn[n] for n in order)
    assert max(Fn) <= protocol.FUNCTION_MASK


def test_id_layout_nine_function_bits_twenty_node_bits():
    # docs/protocol.md, "ID layout": exact IDs, as a C program or a capture shows them
    assert (protocol.FUNCTION_BITS, protocol.NODE_BITS) == (9, 20)
    assert protocol.MAX_NODE == 1_048_575 == protocol.NODE_MASK
    assert protocol.FUNCTION_ID_MASK == 0x1FF00000
    assert make_id(Fn.FOLD_DONE, 7) == 0x03000007
    assert make_id(Fn.PLAN_CHUNK, 4999) == 0x10101387
    assert make_id(Fn.ESTOP) == 0x00100000
    assert make_id(Fn.PLAN_END, protocol.MAX_NODE) == 0x102FFFFF <= 0x1FFFFFFF
    assert max(Fn) < 1 << protocol.FUNCTION_BITS
    # the function code is the priority whatever the node: every function's highest node
    # still wins over the next function's node 0
    fns = sorted(Fn)
    for hi, lo in itertools.pairwise(fns):
        assert make_id(hi, protocol.MAX_NODE) < make_id(lo, 0)
    with pytest.raises(EncodeError, match=r"out of 0\.\.1048575"):
        encode("FOLD_DONE", {}, node=protocol.MAX_NODE + 1)


def test_value_tables_match_dbc():
    seen = 0
    for m in C.db.messages:
        for s in m.signals:
            if s.choices:
                enum = protocol.VALUE_TABLES[(m.name, s.name)]
                assert {int(k): str(v) for k, v in s.choices.items()} == \
                    {e.value: e.name for e in enum}, (m.name, s.name)
                seen += 1
    assert seen == len(protocol.VALUE_TABLES)
    st_ = C.message("STATUS").signal("State").choices
    assert list(st_.values()) == ["boot", "wait_node", "idle", "holding_plan", "armed", "moving",
                                  "settling", "latching", "folded", "fault", "estopped"]
    for r in ["bad_session", "bad_state", "bad_crc", "missing_chunk", "bad_value", "busy"]:
        assert r in protocol.AckReason.__members__
    # AUTH (bus.secoc): kind, a 24-bit freshness value and a 32-bit MAC fill 8 bytes
    auth = C.message("AUTH")
    assert sorted((s.name, s.shift, s.mask.bit_length()) for s in auth.sigs) == [
        ("Fv", 8, 24), ("Kind", 0, 8), ("Mac", 32, 32)]
    assert C.message("NMT").signal("Command").choices[10] == "open_session"


def _extremes(spec):
    """Signal dicts at min, max and a random point of every signal."""
    lo, hi, mid = {}, {}, {}
    rnd = random.Random(spec.fn)
    for s in spec.sigs:
        vals = sorted(s.allowed) if s.allowed else None
        rlo, rhi = (vals[0], vals[-1]) if vals else (s.lo, s.hi)
        rmid = rnd.choice(vals) if vals else rnd.randint(s.lo, s.hi)
        lo[s.name], hi[s.name], mid[s.name] = (s.to_phys(rlo), s.to_phys(rhi), s.to_phys(rmid))
    return lo, hi, mid


@pytest.mark.parametrize("name", REQUIRED)
@pytest.mark.parametrize("node", [0, 1, 4096, 65535, 65536, 100_001, protocol.MAX_NODE])
def test_round_trip_every_message_boundaries(name, node):
    spec = C.message(name)
    cm = C.db.get_message_by_name(name)
    for sig in _extremes(spec):
        arb, data = encode(name, sig, node=node)
        assert arb == make_id(spec.fn, node) and arb <= 0x1FFFFFFF
        assert (function_of(arb), node_of(arb)) == (spec.fn, node)
        assert len(data) == cm.length
        d = decode(arb, data)
        assert d.name == name and d.node == node and d.fn == spec.fn
        assert d.signals == pytest.approx(sig)
        # bit-exact agreement with cantools (strict encode of the same physical values)
        assert cm.encode(sig, strict=True) == data
        assert cm.decode(data, decode_choices=False) == pytest.approx(d.signals)


def test_angle_scale_and_enum_inputs():
    arb, data = encode("STATUS", {"State": "folded", "Angle": -123.45,
                                  "Latch": protocol.Latch.engaged, "Turn": -2}, node=12)
    d = decode(arb, data)
    assert d.signals["Angle"] == -123.45 and d.signals["State"] == protocol.State.folded
    assert d.signals["Latch"] == 2 and d.signals["Turn"] == -2
    assert decode(arb, data, choices=True).signals["State"] == "folded"
    assert "STATUS node=12 State=folded" in C.describe(arb, data)


@pytest.mark.parametrize("name,sig", [
    ("FOLD_CMD", {"Turn": 3}), ("FOLD_CMD", {"Turn": -3}), ("FOLD_CMD", {"Seq": 256}),
    ("FOLD_DONE", {"Angle": 180.01}), ("STATUS", {"State": 11}), ("STATUS", {"State": "nope"}),
    ("PLAN_BEGIN", {"Session": 0}), ("PLAN_BEGIN", {"Session": 16, "NTurns": 1}),
    ("ACK", {"Nope": 1}), ("ACK", {"Function": 0x41}), ("FOLD_CMD", {"Seq": 1.5}),
])
def test_encode_rejects(name, sig):
    with pytest.raises(EncodeError):
        encode(name, sig, node=1)


def test_encode_rejects_bad_node_and_name():
    with pytest.raises(EncodeError):
        encode("FOLD_CMD", {}, node=-1)
    with pytest.raises(EncodeError):
        encode("FOLD_CMD", {}, node=protocol.MAX_NODE + 1)
    with pytest.raises(EncodeError):
        encode("NOPE", {})


def test_garbage_frames_are_typed_errors():
    arb, data = encode("FOLD_DONE", {"Session": 1}, node=3)
    with pytest.raises(BadLength):
        decode(arb, data[:-1])
    with pytest.raises(BadLength):
        decode(arb, data + b"\0")
    with pytest.raises(UnknownId):
        decode(make_id(0x1FFF, 3), data)
    with pytest.raises(UnknownId):
        decode(0x123, data)
    bad_turn = bytearray(data)
    bad_turn[3] = 3  # Turn = 3
    with pytest.raises(BadValue):
        decode(arb, bytes(bad_turn))
    with pytest.raises(BadValue):  # State 15 is not in the value table
        decode(make_id(Fn.STATUS, 1), bytes([0x0F, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(NotData):
        C.decode_frame(Frame(arb, data, is_error=True))
    with pytest.raises(NotData):
        C.decode_frame(Frame(arb, data, is_extended=False))
    assert issubclass(BadValue, DecodeError) and issubclass(DecodeError, ValueError)


@settings(max_examples=3000, deadline=None)
@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8))
def test_random_frames_never_crash(arb, data):
    try:
        d = decode(arb, data)
    except DecodeError as e:
        assert e.kind in {"unknown_id", "bad_length", "bad_value"}
    else:  # whatever decodes re-encodes to the same bytes
        assert encode(d.name, d.signals, node=d.node) == (arb, data)


def test_frame_decode_is_cached_by_content_and_errors_cached():
    f = C.frame("HEARTBEAT", State="idle", Uptime=100, node=9)
    assert C.decode_frame(f) is C.decode_frame(f)
    assert C.decode_frame(f) is C.decode_frame(f.copy(timestamp=5.0))  # same ID and data
    g = Frame(make_id(0x1FFF, 1), b"")
    with pytest.raises(UnknownId) as first:
        C.decode_frame(g)
    with pytest.raises(UnknownId) as again:
        C.decode_frame(g.copy())
    assert again.value is first.value
    # the frame itself is plain data: nothing of the codec on it
    assert not hasattr(f, "decode") and "_decoded" not in Frame.__slots__
    with pytest.raises(NotData):
        C.decode_frame(f.copy(is_fd=True))


def test_plan_helpers():
    rnd = random.Random(1)
    turns = [rnd.randint(-2, 2) for _ in range(101)]
    assert plan_crc(turns) == zlib.crc32(bytes(t & 7 for t in turns))
    frames = plan_frames(turns, session=5)
    assert len(frames) == 1 + 6 + 1
    b = decode(frames[0].arbitration_id, frames[0].data)
    assert b.name == "PLAN_BEGIN" and b.signals == {"Session": 5, "NTurns": 101,
                                                     "Crc": plan_crc(turns)}
    e = decode(frames[-1].arbitration_id, frames[-1].data)
    assert e.name == "PLAN_END" and e.signals["Count"] == 101
    chunks = {}
    for k, f in enumerate(frames[1:-1]):
        d = decode(f.arbitration_id, f.data)  # the generic decoder agrees with pack_chunk
        assert d.name == "PLAN_CHUNK" and d.node == k
        assert tuple(d.signals[f"Turn{i}"] for i in range(20)) == unpack_chunk(f.data)[1]
        chunks[k] = f.data
    assert unpack_plan(chunks, 101) == turns
    # the arbitration order of the frames is their download order
    assert [f.arbitration_id for f in frames] == sorted(f.arbitration_id for f in frames)
    pa = PlanAssembler(5, 101, plan_crc(turns))
    for k in (0, 1, 2, 4, 5):
        assert pa.add(k, chunks[k])
    assert not pa.add(3, pack_chunk(6, [0]))  # foreign session
    assert pa.missing() == [3] and not pa.crc_ok()
    pa.add(3, chunks[3])
    assert pa.crc_ok() and pa.turns() == turns and pa.turn(67) == turns[67]
    with pytest.raises(BadValue):
        unpack_chunk(bytes([0x01 | (3 << 4), 0, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(BadLength):
        unpack_chunk(b"\x01")


def test_cantools_dump_is_clean():
    exe = [sys.executable, "-m", "cantools", "dump", codec.DBC_PATH]
    r = subprocess.run(exe, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and not r.stderr
    for n in REQUIRED:
        assert f"Name:           {n}" in r.stdout


def test_reserved_bits_must_be_zero():
    arb, data = encode("PLAN_BEGIN", Session=1, NTurns=5, Crc=7)
    bad = bytes([data[0] | 0x10]) + data[1:]
    with pytest.raises(BadValue):
        decode(arb, bad)


@pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="no C compiler")
def test_dbc_generates_compilable_c_for_a_microcontroller(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cantools", "generate_c_source", codec.DBC_PATH,
                        "-o", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    c = subprocess.run(["gcc", "-c", "-Wall", "-Werror", "-o", str(tmp_path / "p.o"),
                        str(tmp_path / "protocol.c")], capture_output=True, text=True, timeout=60)
    assert c.returncode == 0, c.stderr


def test_decode_error_counters_say_bad_once():
    """The counter each cause is counted under (firmware and host): ``bad_`` once, never
    ``bad_bad_length`` (the kinds bad_length and bad_value already start with it)."""
    assert {c.kind: c.counter for c in (DecodeError, UnknownId, BadLength, BadValue, NotData)} \
        == {"decode_error": "bad_decode_error", "unknown_id": "bad_unknown_id",
            "bad_length": "bad_length", "bad_value": "bad_value", "not_data": "bad_not_data"}
    arb, data = encode("FOLD_CMD", {"Session": 1, "Seq": 1, "Turn": 1}, 3)
    for bad, counter in ((data[:2], "bad_length"), (bytes([1, 1, 3]), "bad_value")):
        with pytest.raises(DecodeError) as e:
            decode(arb, bad)
        assert e.value.counter == counter

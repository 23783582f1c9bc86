"""Plan dataclass: from a lattice chain (positions, turns), JSON round trip, malformed files."""
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host_planner.errors import PlanFormatError
from host_planner.lattice import DIRECTIONS, LatticeFrame, direction, turn_code
from host_planner.plan import FORMAT, Plan, parse_label

FIG1B = [(1, 1), (0, 0), (0, 2), (1, 1), (1, 3), (0, 2), (0, 4), (1, 3), (2, 2), (1, 1)]


def test_from_lattice_chain_positions_and_turns():
    fr = LatticeFrame(2.0, 30.0, (1.0, -2.0))
    p = Plan.from_lattice_chain(FIG1B, ["strip:0"] * 9, fr, r=8.0, meta={"shape": "tri"})
    assert p.format == FORMAT and p.n_links == 9 and p.link_length == 2.0
    assert np.allclose(p.vertices, fr.vertices_to_world(FIG1B))
    assert np.allclose(np.hypot(*np.diff(p.vertices, axis=0).T), 2.0)
    dirs = [direction(FIG1B[k], FIG1B[k + 1]) for k in range(9)]
    assert p.turns.tolist() == [turn_code(dirs[k], dirs[k + 1]) for k in range(8)]
    assert p.turns.tolist()[:2] == [-2, -2]  # d->a->b: two right turns of 120 degrees
    assert p.start["p0"] == pytest.approx(list(fr.vertices_to_world([FIG1B[0]])[0]))
    d = p.vertices[1] - p.vertices[0]
    assert p.start["direction_deg"] == pytest.approx(math.degrees(math.atan2(d[1], d[0])))


def test_bad_chains_rejected():
    fr = LatticeFrame(1.0)
    with pytest.raises(ValueError, match="not a lattice edge"):
        Plan.from_lattice_chain([(0, 0), (0, 2), (2, 2)], None, fr)
    with pytest.raises(ValueError, match="folds back"):
        Plan.from_lattice_chain([(0, 0), (0, 2), (0, 0)], None, fr)
    with pytest.raises(ValueError, match="not a lattice vertex"):
        Plan.from_lattice_chain([(0, 1), (0, 3)], None, fr)
    with pytest.raises(ValueError, match="labels"):
        Plan.from_lattice_chain([(0, 0), (0, 2)], ["a", "b"], fr)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(-2, 2), min_size=0, max_size=60),
    st.integers(0, 5),
    st.floats(0.01, 100),
    st.floats(-180, 180),
)
def test_round_trip(tmp_path_factory, turns, d0, l, angle):
    chain = [(0, 0)]
    d = d0
    for t in [0, *turns]:
        d = (d - t) % 6
        di, dy = DIRECTIONS[d]
        chain.append((chain[-1][0] + di, chain[-1][1] + dy))
    fr = LatticeFrame(l, angle, (0.5, 0.25))
    labels = [f"strip:{k % 3}" if k % 2 else "zigzag:1" for k in range(len(chain) - 1)]
    p = Plan.from_lattice_chain(chain, labels, fr, r=4 * l, meta={"k": [1, 2]})
    assert p.turns.tolist() == turns
    path = tmp_path_factory.mktemp("plan") / "p.json"
    p.save(path)
    q = Plan.load(path)
    assert q == p
    assert q.lattice == fr
    assert json.loads(path.read_text())["format"] == FORMAT


def test_labels_become_plain_strings():
    """Labels that are not all ``str`` (numbers, numpy strings) are converted; the walk's own
    list is copied, not kept."""
    fr = LatticeFrame(1.0)
    given = [1, "strip:0,1", np.str_("climb"), 2.5, "zigzag:0|1,0", "climb", "x", "y", "z"]
    p = Plan.from_lattice_chain(FIG1B, given, fr)
    assert p.labels == ["1", "strip:0,1", "climb", "2.5", "zigzag:0|1,0", "climb", "x", "y", "z"]
    assert {type(s) for s in p.labels} == {str}
    plain = [f"strip:0,{k}" for k in range(9)]
    q = Plan.from_lattice_chain(FIG1B, plain, fr)
    assert q.labels == plain and q.labels is not plain


def test_minimal_plan_loads_and_bad_files_refused(tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"link_length": 1, "vertices": [[0, 0], [1, 0]]}))
    p = Plan.load(path)
    assert p.n_links == 1 and p.turns is None and p.labels is None
    for content, needle in [
        ("{", "bad JSON"),
        ("[]", "not a JSON object"),
        (json.dumps({"format": "other/2", "link_length": 1, "vertices": [[0, 0], [1, 0]]}),
         "unknown plan format"),
        (json.dumps({"vertices": [[0, 0], [1, 0]]}), "at least 'link_length' and 'vertices'"),
        (json.dumps({"link_length": -1, "vertices": [[0, 0], [1, 0]]}), "positive"),
        (json.dumps({"link_length": 1, "vertices": [[0, 0]]}), "at least two"),
        (json.dumps({"link_length": 1, "vertices": [[0, 0], [1, 0], [1, 1]], "turns": [5]}),
         "-2..2"),
        (json.dumps({"link_length": 1, "vertices": [[0, 0], [1, 0]], "labels": ["a", "b"]}),
         "labels"),
    ]:
        path.write_text(content)
        with pytest.raises(PlanFormatError, match=needle):
            Plan.load(path)
    with pytest.raises(PlanFormatError, match="no such file"):
        Plan.load(tmp_path / "missing.json")


def test_parse_label():
    assert parse_label("strip:3,0") == ("strip", "3,0")
    assert parse_label("zigzag:2|3,-1") == ("zigzag", "2|3,-1")
    assert parse_label("climb") == ("climb", None)


@settings(max_examples=40, deadline=None)
@given(st.floats(1e-6, 1e6), st.floats(-360, 360), st.floats(-1e9, 1e9), st.floats(-1e9, 1e9))
def test_save_writes_what_json_would(tmp_path_factory, l, angle, ox, oy):
    """Plan.save (msgspec, rows as tuples) writes the document json.dumps writes of to_json():
    the same values, every float exactly, and the file reads back as the same Plan."""
    fr = LatticeFrame(l, angle, (ox, oy))
    p = Plan.from_lattice_chain(FIG1B, [f"strip:0,{k}" for k in range(9)], fr, r=l * 4.1,
                                meta={"fold": {"links": 9}, "angle_deg": angle})
    path = tmp_path_factory.mktemp("s") / "p.json"
    p.save(path)
    text = path.read_bytes()
    assert text.endswith(b"}\n") and b" " not in text.split(b'"labels"')[0]
    assert json.loads(text) == json.loads(json.dumps(p.to_json()))
    assert Plan.load(path) == p
    assert text == p.to_json_bytes() + b"\n"  # written piece by piece, the same bytes


@pytest.mark.parametrize("rows", [0, 1, 2, 3, 1000, (1 << 16) + 5, (1 << 14) * 2])
def test_integer_rows_are_written_as_json_writes_them(rows):
    """Integer pairs are cut out of one flat list's text on the bytes (host_planner.plan._pairs):
    exactly the text of json.dumps, pieces of 2^16 rows joined."""
    import msgspec

    from host_planner.plan import _array_parts
    a = np.random.default_rng(rows).integers(-(1 << 40), 1 << 40, size=(rows, 2))
    a[: rows // 2] //= 1 << 30  # short numbers and long ones, negative ones
    got = b"".join(_array_parts(a, msgspec.json.Encoder()))
    assert got == json.dumps(a.tolist(), separators=(",", ":")).encode()


@pytest.mark.parametrize("rows", [1, 2, 3, 1000, (1 << 16) + 5])
def test_float_rows_are_written_as_rows_of_floats_encode(rows):
    """Float pairs too are cut out of one flat list's text (_pairs): exactly what encoding the
    rows as lists of two floats writes (the writer before), every float's shortest repr, and
    json.loads reads them back bit for bit (negative zero, subnormals, 1e308, integers)."""
    import msgspec

    from host_planner.plan import _array_parts
    g = np.random.default_rng(rows)
    a = g.normal(size=(rows, 2)) * 10.0 ** g.integers(-320, 308, size=(rows, 2))
    special = np.array([-0.0, 5e-324, 1e308, 3.0, -1.0, 0.1, 2.0**60, -2.5e-310])
    flat = a.ravel()  # (a view)
    flat[: len(special)] = special[: len(flat)]
    enc = msgspec.json.Encoder()
    got = b"".join(_array_parts(a, enc))
    assert got == enc.encode(a.tolist())
    back = np.array(json.loads(got), dtype=float).reshape(-1, 2)
    assert np.array_equal(back, a) and np.array_equal(np.signbit(back), np.signbit(a))


# --------------------------------------------------------------------------------------------
# read_plan: the same document as json.loads, big arrays straight into numpy

from host_planner.plan import ARRAY_FIELDS, load_plan_json, read_plan  # noqa: E402


def _same_as_json(got, want):
    """read_plan's value against json.loads': equal, an array field as the array of the JSON."""
    assert isinstance(got, dict) and isinstance(want, dict) and list(got) == list(want)
    for k, v in want.items():
        g = got[k]
        if isinstance(g, np.ndarray):
            kind, width = ARRAY_FIELDS[k]
            ref = np.asarray(v, dtype=np.float64 if kind is float else np.int64)
            assert g.dtype == ref.dtype and g.shape == ref.shape, k
            assert np.array_equal(g, ref) and np.array_equal(np.signbit(g), np.signbit(ref)), k
            assert ref.ndim == (1 if width == 1 else 2)
        else:
            assert type(g) is type(v) and g == v, k


def _check_read(path):
    """read_plan (with and without fields) agrees with load_plan_json, errors included."""
    try:
        want = load_plan_json(path)
    except Exception as e:  # the same refusal, word for word
        with pytest.raises(type(e)) as got:
            read_plan(path)
        assert str(got.value) == str(e)
        return None
    got = read_plan(path)
    if not isinstance(want, dict):
        assert type(got) is type(want) and got == want
        return got
    _same_as_json(got, want)
    some = read_plan(path, fields=("link_length", "vertices", "turns"))
    wanted = ("link_length", "vertices", "turns")
    _same_as_json(some, {k: v for k, v in want.items() if k in wanted})
    return got


V3 = "[[0, 0], [1, 0], [0.5, 0.8660254037844386]]"
READ_CASES = {
    "ints": '{"link_length": 1, "vertices": [[0, 0], [1, 0]]}',
    "pretty": ('{\n  "link_length": 1.0,\n  "vertices": [\n    [0.0, 0.0],'
               '\n\t[ 1.0 ,\r\n 0.0 ]\n  ],\n  "turns": [ ]\n}'),
    "exponents": ('{"link_length": 1, "vertices": [[1e-3, -2.5E+2], [0, -0], [-0.0, 1E2], '
                  '[5e-324, 1.7976931348623157e308]]}'),
    "long digits": '{"link_length": 1, "vertices": [['
    '0.1000000000000000055511151231257827021181583404541015625, '
    "2.2250738585072011e-308], [123456789012345678901234567890, 7e22]]}",
    "turns and lattice": '{"link_length": 1, "vertices": '
    + V3
    + ', "turns": [2], "lattice_vertices": [[0, 0], [0, 2], [1, 1]]}',
    "turns floats": '{"link_length": 1, "vertices": ' + V3 + ', "turns": [2.0]}',
    "turns exponent": '{"link_length": 1, "vertices": ' + V3 + ', "turns": [2e0]}',
    "turns huge": '{"link_length": 1, "vertices": ' + V3 + ', "turns": [99999999999999999999999]}',
    "turns nested": '{"link_length": 1, "vertices": ' + V3 + ', "turns": [[2]]}',
    "turns string": '{"link_length": 1, "vertices": ' + V3 + ', "turns": ["2"]}',
    "lattice floats": '{"link_length": 1, "vertices": '
    + V3
    + ', "lattice_vertices": [[0, 0.0], [0, 2], [1, 1]]}',
    "lattice huge": '{"link_length": 1, "vertices": '
    + V3
    + ', "lattice_vertices": [[0, 0], [0, 2], [1, 10000000000000000000000]]}',
    "three wide": '{"link_length": 1, "vertices": [[0, 0, 0], [1, 0, 0]]}',
    "ragged": '{"link_length": 1, "vertices": [[0, 0], [1]]}',
    "ragged 2": '{"link_length": 1, "vertices": [[0, 0, 1], [1]]}',
    "ragged 3": '{"link_length": 1, "vertices": [[0, 0], [1, 0], [2, 0, 1], [3]]}',
    "deeper": '{"link_length": 1, "vertices": [[[0, 0]], [1, 0]]}',
    "flat": '{"link_length": 1, "vertices": [0, 0, 1, 0]}',
    "one pair": '{"link_length": 1, "vertices": [0, 0]}',
    "empty": '{"link_length": 1, "vertices": []}',
    "empty pairs": '{"link_length": 1, "vertices": [[], []]}',
    "strings": '{"link_length": 1, "vertices": [["0", 0], [1, 0]]}',
    "booleans": '{"link_length": 1, "vertices": [[true, 0], [1, false]]}',
    "nulls": '{"link_length": 1, "vertices": [[null, 0], [1, 0]], "turns": null}',
    "object": '{"link_length": 1, "vertices": {"a": [[0, 0], [1, 0]]}}',
    "string": '{"vertices": "x"}',
    "number": '{"link_length": 1, "vertices": 5}',
    "overflow": '{"link_length": 1, "vertices": [[0, 0], [1e400, 0]]}',
    "nan": '{"link_length": 1, "vertices": [[0, 0], [NaN, 0]]}',
    "nan elsewhere": ('{"link_length": 1, "vertices": [[0, 0], [1, 0]], '
                      '"meta": {"x": Infinity}}'),
    "duplicate key": ('{"link_length": 1, "vertices": [[5, 5], [6, 5]], '
                      '"vertices": [[0, 0], [1, 0]]}'),
    "nested vertices": ('{"meta": {"vertices": [[9, 9], [9, 8]]}, "link_length": 1, '
                        '"vertices": [[0, 0], [1, 0]]}'),
    "in a string": ('{"meta": "\\"vertices\\": [[9, 9], [9, 8]]", "link_length": 1, '
                    '"vertices": [[0, 0], [1, 0]]}'),
    "unicode": ('{"link_length": 1, "vertices": [[0, 0], [1, 0]], '
                '"labels": ["strip:\u00e9\u2603", "\\ud83d\\ude00"]}'),
    "lone surrogate": '{"link_length": 1, "vertices": [[0, 0], [1, 0]], "labels": ["\\ud800"]}',
    "truncated": '{"link_length": 1, "vertices": [[0, 0], [1, 0]',
    "truncated in number": '{"link_length": 1, "vertices": [[0, 0], [1, 0.',
    "open": "{",
    "blank": "",
    "trailing": '{"link_length": 1, "vertices": [[0, 0], [1, 0]]} x',
    "trailing comma": '{"link_length": 1, "vertices": [[0, 0], [1, 0],]}',
    "missing comma": '{"link_length": 1, "vertices": [[0, 0] [1, 0]]}',
    "bad numbers": '{"link_length": 1, "vertices": [[0, 0], [01, 0]]}',
    "bad numbers 2": '{"link_length": 1, "vertices": [[0, 0], [1., 0]]}',
    "bad numbers 3": '{"link_length": 1, "vertices": [[0, 0], [.5, 0]]}',
    "bad numbers 4": '{"link_length": 1, "vertices": [[0, 0], [+1, 0]]}',
    "bad numbers 5": '{"link_length": 1, "vertices": [[0, 0], [1-2, 0]]}',
    "bad numbers 6": '{"link_length": 1, "vertices": [[0, 0], [1e, 0]]}',
    "bad elsewhere": '{"link_length": 1, "vertices": [[0, 0], [1, 0]], "labels": [1,,2]}',
    "bad escape": '{"link_length": 1, "vertices": [[0, 0], [1, 0]], "labels": ["\\x"]}',
    "control char": '{"link_length": 1, "vertices": [[0, 0], [1, 0]], "labels": ["a\tb"]}',
    "list": "[[0, 0], [1, 0]]",
    "top string": '"plan"',
}


@pytest.mark.parametrize("name", sorted(READ_CASES))
def test_read_plan_is_json(tmp_path, name):
    path = tmp_path / "p.json"
    path.write_text(READ_CASES[name], encoding="utf-8")
    _check_read(path)


@pytest.mark.parametrize(
    "content",
    [
        b'\xef\xbb\xbf{"link_length": 1, "vertices": [[0, 0], [1, 0]]}',
        b'{"link_length": 1, "vertices": [[0, 0], [1, 0]], "labels": ["\xff"]}',
    ],
)
def test_read_plan_refuses_what_json_refuses(tmp_path, content):
    path = tmp_path / "p.json"
    path.write_bytes(content)
    with pytest.raises(ValueError):  # a BOM, bytes that are not UTF-8
        load_plan_json(path)
    _check_read(path)
    with pytest.raises(ValueError):
        read_plan(path)


@pytest.mark.slow
def test_read_plan_big_arrays_in_pieces(tmp_path):
    """Arrays of several MB of text (decoded a piece at a time), compact and indented."""
    rng = np.random.default_rng(5)
    n = 120_000
    V = rng.normal(size=(n, 2)) * 10.0 ** rng.integers(-300, 300, size=(n, 2))
    V[::7] = np.round(V[::7], 3)
    V[1::11] = 0.0
    V[2::13] = -0.0
    lv = rng.integers(-(2**62), 2**62, size=(n, 2))
    turns = rng.integers(-2, 3, size=3 * n)
    d = {
        "link_length": 0.5,
        "vertices": V.tolist(),
        "lattice_vertices": lv.tolist(),
        "turns": turns.tolist(),
        "labels": ["strip:0,1"] * n,
        "meta": {"vertices": [[1, 2]]},
    }
    path = tmp_path / "big.json"
    for indent in (None, 1):
        path.write_text(json.dumps(d, indent=indent))
        got = _check_read(path)
        assert got["vertices"].shape == (n, 2) and got["lattice_vertices"].dtype == np.int64
        assert isinstance(got["turns"], np.ndarray) and len(got["turns"]) == 3 * n
    # one bad row among many: as json.loads would take it
    d["vertices"][n // 2] = [1.0, 2.0, 3.0]
    path.write_text(json.dumps(d))
    got = _check_read(path)
    assert isinstance(got["vertices"], list)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=False, allow_infinity=False),
            st.floats(allow_nan=False, allow_infinity=False),
        ),
        min_size=1,
        max_size=40,
    ),
    st.sampled_from(["repr", "e25", "g12", "f"]),
)
def test_read_plan_floats_exact(tmp_path_factory, pts, style):
    """Every float as float() reads it, however it is written (shortest repr, 26 digits, ...)."""
    fmt = {
        "repr": repr,
        "e25": lambda x: f"{x:.25e}",
        "g12": lambda x: f"{x:.12g}",
        "f": lambda x: f"{x:f}",
    }[style]
    txt = "[" + ",".join(f"[{fmt(x)},{fmt(y)}]" for x, y in pts) + "]"
    path = tmp_path_factory.mktemp("f") / "p.json"
    path.write_text('{"link_length": 1, "vertices": ' + txt + "}")
    got = _check_read(path)
    assert isinstance(got["vertices"], np.ndarray)


def test_read_plan_without_msgspec(tmp_path, monkeypatch):
    import sys

    path = tmp_path / "p.json"
    path.write_text(READ_CASES["turns and lattice"])
    monkeypatch.setitem(sys.modules, "msgspec", None)  # import raises ImportError
    assert read_plan(path) == load_plan_json(path)
    path.write_text("{")
    with pytest.raises(PlanFormatError, match="bad JSON"):
        read_plan(path)

"""Plan dataclass: from a lattice chain (positions, turns), JSON round trip, malformed files."""
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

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
    for t in [0] + turns:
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


def test_minimal_plan_loads_and_bad_files_refused(tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"link_length": 1, "vertices": [[0, 0], [1, 0]]}))
    p = Plan.load(path)
    assert p.n_links == 1 and p.turns is None and p.labels is None
    for content, needle in [
        ("{", "bad JSON"),
        ("[]", "not a JSON object"),
        (json.dumps({"format": "other/2", "link_length": 1, "vertices": [[0, 0], [1, 0]]}), "unknown plan format"),
        (json.dumps({"vertices": [[0, 0], [1, 0]]}), "at least 'link_length' and 'vertices'"),
        (json.dumps({"link_length": -1, "vertices": [[0, 0], [1, 0]]}), "positive"),
        (json.dumps({"link_length": 1, "vertices": [[0, 0]]}), "at least two"),
        (json.dumps({"link_length": 1, "vertices": [[0, 0], [1, 0], [1, 1]], "turns": [5]}), "-2..2"),
        (json.dumps({"link_length": 1, "vertices": [[0, 0], [1, 0]], "labels": ["a", "b"]}), "labels"),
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


@pytest.mark.parametrize("hide_orjson", [False, True])
def test_save_with_and_without_orjson(tmp_path, monkeypatch, hide_orjson):
    import sys

    if hide_orjson:
        monkeypatch.setitem(sys.modules, "orjson", None)  # import raises ImportError
    fr = LatticeFrame(0.1, 7.0, (1.0 / 3.0, 2.0 / 7.0))
    p = Plan.from_lattice_chain(FIG1B, [f"strip:0,{k}" for k in range(9)], fr, r=0.4)
    p.save(tmp_path / "p.json")
    assert Plan.load(tmp_path / "p.json") == p

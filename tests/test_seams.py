"""Seams: the unbraced rhombi a walk leaves, and the run that closes the one at the chain's end.

Counts are the verifier's (``unbraced_rhombi``: gaps of two triangles, found from the joint
positions alone); the walk's run (``host_planner.seams.close_at_end``) is compared with the same
walk without it (the function replaced by one that lays nothing).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

import host_planner.fold as fold
from chainfold.holed_shapes import blob, holed
from host_planner.lattice import DIRECTION_OF, DIRECTIONS
from host_planner.planner import plan_shape
from host_planner.seams import BRACE, open_diagonals
from host_planner.shape_io import builtin_shape
from host_planner.verify import verify_plan


def _adj(edges):
    """Direction bitmasks per vertex, as Walk.adj holds them, of lattice edges (u, v)."""
    adj: dict = {}
    for u, v in edges:
        d = DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]
        adj[u] = adj.get(u, 0) | 1 << d
        adj[v] = adj.get(v, 0) | 1 << ((d + 3) % 6)
    return adj


# the rhombus (0,0) (0,2) (1,1) (1,-1): short diagonal (0,0)-(1,1), direction 1
SIDES = [((0, 0), (0, 2)), ((0, 2), (1, 1)), ((1, 1), (1, -1)), ((1, -1), (0, 0))]


def test_open_diagonal_of_one_rhombus():
    adj = _adj(SIDES)
    assert list(open_diagonals(adj, (0, 0))) == [(1, 1)]
    assert list(open_diagonals(adj, (1, 1))) == [(0, 0)]
    # the long diagonal (0,2)-(1,-1) is no lattice edge; the apexes have none
    assert list(open_diagonals(adj, (0, 2))) == [] == list(open_diagonals(adj, (1, -1)))


@pytest.mark.parametrize("k", range(4))
def test_no_open_diagonal_without_every_side(k):
    adj = _adj(SIDES[:k] + SIDES[k + 1 :])
    assert all(list(open_diagonals(adj, v)) == [] for v in adj)


def test_a_laid_diagonal_is_not_open_and_turned_rhombi_are():
    assert list(open_diagonals(_adj([*SIDES, ((0, 0), (1, 1))]), (0, 0))) == []
    for r in range(6):  # the same rhombus turned by r * 60 degrees about (0, 0)

        def turn(v, r=r):
            # a lattice vertex as a sum of direction vectors, each direction code + r
            i, Y = v
            a, b = (Y + i) // 2, (Y - i) // 2  # v = a * D[1] + b * D[5] (D[1]=(1,1), D[5]=(-1,1))
            d1, d5 = DIRECTIONS[(1 + r) % 6], DIRECTIONS[(5 + r) % 6]
            return (a * d1[0] + b * d5[0], a * d1[1] + b * d5[1])

        adj = _adj([(turn(u), turn(v)) for u, v in SIDES])
        assert list(open_diagonals(adj, (0, 0))) == [turn((1, 1))]


def _without_braces(monkeypatch):
    monkeypatch.setattr(fold, "close_at_end", lambda w: 0)


def _rhombi(poly, l=None, angle=None):
    res = plan_shape(poly, l, angle)
    rep = verify_plan(res.plan, poly)
    assert rep.ok, rep.failures
    return res, rep


@pytest.mark.parametrize(
    "name, before, after, braces",
    [("disc", 1, 0, 1), ("default", 1, 1, 0), ("ell", 0, 0, 0), ("crescent", 13, 13, 0)],
)
def test_built_in_shapes_before_and_after(monkeypatch, name, before, after, braces):
    """The rhombi of the built-in plans: the disc's one seam ends at the chain's end and is
    closed by one link; the default shape's (a paired row) does not."""
    poly = builtin_shape(name)
    res, rep = _rhombi(poly)
    assert rep.unbraced_rhombi == after
    assert res.plan.labels.count(BRACE) == braces
    with monkeypatch.context() as m:
        _without_braces(m)
        res0, rep0 = _rhombi(poly)
    assert rep0.unbraced_rhombi == before
    n0 = res0.plan.n_links
    # the same chain, then the braces: each closes one rhombus into two triangles
    assert np.array_equal(res.plan.lattice_vertices[: n0 + 1], res0.plan.lattice_vertices)
    assert res.plan.labels[:n0] == res0.plan.labels and res.plan.labels[n0:] == [BRACE] * braces
    assert (rep.triangles, rep.gaps) == (rep0.triangles + 2 * braces, rep0.gaps - braces)


def test_disc_brace_is_the_missing_diagonal(monkeypatch):
    """The disc at its default l: the chain ends at (5, 17), one end of the short diagonal
    (4, 16)-(5, 17) of strip 2's component at row 8, whose four sides are the last four links;
    the brace is that diagonal."""
    poly = builtin_shape("disc")
    with monkeypatch.context() as m:
        _without_braces(m)
        res0 = plan_shape(poly)
    P0 = [tuple(map(int, v)) for v in res0.plan.lattice_vertices]
    assert P0[-1] == (5, 17) and res0.plan.n_links == 224
    assert {frozenset(e) for e in zip(P0[-5:-1], P0[-4:], strict=True)} == {
        frozenset(((4, 16), (4, 18))), frozenset(((4, 18), (5, 17))),
        frozenset(((5, 17), (5, 15))), frozenset(((5, 15), (4, 16)))}
    res = plan_shape(poly)
    P = [tuple(map(int, v)) for v in res.plan.lattice_vertices]
    assert P == [*P0, (4, 16)] and res.plan.labels[-1] == BRACE


def _cases():
    """Random smooth shapes (chainfold.holed_shapes.blob) at fixed link lengths and angles,
    and two random shapes with holes (pipes)."""
    rng = np.random.default_rng(17)
    out = []
    for i in range(14):
        out.append((f"blob {i}", blob(rng, 6.0), float(rng.uniform(0.5, 0.9)),
                    float(rng.uniform(0, 180))))
    out += [(f"holed {s}", holed(s), 0.6, float(a)) for s, a in ((1, 0), (2, 30))]
    return out


@pytest.mark.parametrize("name, poly, l, angle", _cases(), ids=[c[0] for c in _cases()])
def test_braces_never_add_rhombi_and_the_plan_verifies(monkeypatch, name, poly, l, angle):
    """Over random shapes: with the run at the end the plan verifies, its count is the count
    without it less one per brace link, and nothing else of the chain changes."""
    res, rep = _rhombi(poly, l, angle)
    with monkeypatch.context() as m:
        _without_braces(m)
        res0, rep0 = _rhombi(poly, l, angle)
    braces = res.plan.labels.count(BRACE)
    assert res.plan.n_links == res0.plan.n_links + braces
    assert rep.unbraced_rhombi == rep0.unbraced_rhombi - braces <= rep0.unbraced_rhombi
    assert rep.holes == rep0.holes and rep.max_nonrigid == 1 and rep.final_nonrigid == 0
    # after the run no rhombus is left at the chain's end
    P = [tuple(map(int, v)) for v in res.plan.lattice_vertices]
    from host_planner.seams import _lay

    adj: dict = {}
    for u, v in itertools.pairwise(P):
        _lay(adj, u, v)
    assert list(open_diagonals(adj, P[-1])) == []


def test_verify_reports_the_count_in_text_and_json(tmp_path, capsys):
    """`chainfold verify` says the count on its holes line and in --json, from the joint
    positions alone: a plan file with nothing but link_length and vertices gives the same."""
    import json

    from chainfold.cli import main

    plan = tmp_path / "p.json"
    assert main(["plan", "default", "-o", str(plan)]) == 0
    capsys.readouterr()
    assert main(["verify", str(plan), "default"]) == 0
    assert "(largest 3 triangles, 1 unbraced rhombus)" in capsys.readouterr().out
    assert main(["verify", str(plan), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert (rep["unbraced_rhombi"], rep["gaps"], rep["max_gap"]) == (1, 5, 3)
    d = json.loads(plan.read_text())
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"link_length": d["link_length"], "vertices": d["vertices"]}))
    assert main(["verify", str(bare), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["unbraced_rhombi"] == 1

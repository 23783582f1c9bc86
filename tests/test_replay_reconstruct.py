"""chainfold replay --reconstruct: a synthetic log of FOLD_DONE frames (made with bus.codec) for
known turn sequences gives exactly the expected structure; truncated logs give the partial
structure and the stop point; gaps are filled from the plan in the log."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bus.codec import frame as mkframe
from bus.codec import plan_frames
from bus.logs import format_candump
from chainfold import cmd_replay
from chainfold.replay import BasePose, scan
from host_planner.lattice import LatticeFrame
from host_planner.plan import Plan
from host_planner.verify import verify_plan

# a strip of triangles: directions 0,2,0,4,0,2 -> tips of links 4 and 6 land on p1 and p3
CHAIN = [(0, 0), (0, 2), (1, 1), (1, 3), (0, 2), (0, 4), (1, 3)]
LANDS = {4: 1, 6: 3}


def fold_log(turns, session=2, t0=100.0, dt=0.5, noise=None, lands=None, with_plan=True,
             drop=(), extra=()):
    """candump lines: plan download, NMT start, FOLD_DONE of nodes 1..len(turns)+1."""
    lines = []
    t = t0
    if with_plan:
        for f in plan_frames(list(turns), session):
            t += 0.0002
            lines.append(format_candump(f.copy(timestamp=t)))
    t += 0.01
    lines.append(format_candump(mkframe("NMT", Command=1, Session=session).copy(timestamp=t)))
    angles = [0.0] + [60.0 * x for x in turns]
    for k, a in enumerate(angles, start=1):
        t += dt
        if k in drop:
            continue
        land = lands is not None and k in lands
        meas = a + (noise[k] if noise and k in noise else 0.0)
        f = mkframe("FOLD_DONE", node=k, Session=session, Angle=round(meas, 2),
                    Turn=round(a / 60), Latch=2 if land else 0, Contact=int(land))
        lines.append(format_candump(f.copy(timestamp=t)))
    lines.extend(extra)
    return lines


def write(tmp_path, lines, name="fold.log"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return str(p)


def test_small_triangle_exact_vertices(tmp_path):
    # turns +2, +2 from link 1 along +x: p3 comes back to p0 (node 3 latches onto p0)
    path = write(tmp_path, fold_log([2, 2], lands={3: 0}))
    _, rec, _ = scan(path, reconstruct=True)
    r = rec.result(BasePose(link_length=1.0))
    assert r.n_links == 3 and r.complete and r.stop_text() is None
    c = math.cos(math.radians(120))
    s = math.sin(math.radians(120))
    exp = np.array([[0, 0], [1, 0], [1 + c, s], [0, 0]])
    assert np.allclose(r.vertices, exp, atol=1e-12)
    assert r.turns.tolist() == [2, 2]
    assert r.lattice_vertices.tolist() == [[0, 0], [0, 2], [-1, 1], [0, 0]]
    assert [(x["node"], x["onto_vertex"]) for x in r.latches] == [(3, 0)]
    assert r.anomalies == [] and r.rounding_error == 0.0
    assert r.order == [1, 2, 3]


def test_base_pose_from_plan_and_verify(tmp_path):
    frame = LatticeFrame(2.0, 10.0, (3.0, 4.0))
    plan = Plan.from_lattice_chain(CHAIN, None, frame)
    pf = tmp_path / "plan.json"
    plan.save(pf)
    turns = plan.turns.tolist()
    path = write(tmp_path, fold_log(turns, lands=LANDS))
    out = tmp_path / "structure.json"
    png = tmp_path / "s.png"
    assert cmd_replay.main([path, "--reconstruct", "--plan", str(pf), "-o", str(out),
                            "--png", str(png)]) == 0
    assert png.stat().st_size > 1000
    got = Plan.load(out)
    assert got.n_links == 6
    assert np.allclose(got.vertices, plan.vertices, atol=1e-9)
    assert got.lattice_vertices.tolist() == [list(v) for v in CHAIN]
    assert got.turns.tolist() == turns
    assert got.lattice == frame
    assert got.meta["complete"] is True
    assert [x["node"] for x in got.meta["latches"]] == [4, 6]
    a, b = verify_plan(got), verify_plan(plan)
    assert a.checks == b.checks and a.triangles == b.triangles == 2


def test_measured_angles_rounded_with_max_error(tmp_path, capsys):
    turns = [-2, 2, 2, -2, -2]
    noise = {2: 0.4, 4: -0.73, 5: 0.2}
    path = write(tmp_path, fold_log(turns, noise=noise, lands=LANDS))
    _, rec, _ = scan(path, reconstruct=True)
    r = rec.result(BasePose(link_length=1.0))
    assert r.turns.tolist() == turns
    assert r.rounding_error == pytest.approx(0.73) and r.rounding_node == 4
    # vertices: forward kinematics of the measured angles
    ang = np.array([0.0] + [60.0 * t for t in turns]) + np.array(
        [noise.get(k, 0.0) for k in range(1, 7)])
    th = np.radians(np.cumsum(ang))
    exp = np.vstack([[0, 0], np.cumsum(np.stack([np.cos(th), np.sin(th)], -1), 0)])
    assert np.allclose(r.vertices, exp, atol=1e-12)
    # --snap: vertices of the rounded turns (exactly on the lattice)
    rs = rec.result(BasePose(link_length=1.0), snap=True)
    assert np.allclose(rs.vertices, LatticeFrame(1.0, -90.0).vertices_to_world(
        np.array(CHAIN)), atol=1e-12)
    out = tmp_path / "s.json"
    assert cmd_replay.main([path, "--reconstruct", "--snap", "--no-summary", "-o", str(out),
                            "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["reconstruct"]
    assert d["max_rounding_error_deg"] == pytest.approx(0.73)
    assert verify_plan(Plan.load(out)).checks["lattice"]


def test_truncated_log_gives_partial_structure_and_stop(tmp_path, capsys):
    turns = [-2, 2, 2, -2, -2]
    lines = fold_log(turns, lands=LANDS)
    cut = lines[:-2]  # nodes 5 and 6 never reported
    cut.append(cut[-1][:30])  # and the last line cut in the middle
    path = write(tmp_path, cut)
    out = tmp_path / "partial.json"
    assert cmd_replay.main([path, "--reconstruct", "--link-length", "2", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "links folded: 4 of 6" in text
    assert "last node folded 4 at t=102.010600" in text
    assert "node 5 never reported FOLD_DONE" in text
    assert "malformed lines: 1" in text
    p = Plan.load(out)
    assert p.n_links == 4 and p.link_length == 2.0
    assert p.meta["complete"] is False and p.meta["last_node"] == 4
    assert p.lattice_vertices.tolist() == [list(v) for v in CHAIN[:5]]
    assert "last node folded 4" in p.meta["stopped"]
    # strict: the cut line is fatal
    assert cmd_replay.main([path, "--reconstruct", "--strict"]) == 2


def test_gap_filled_from_the_plan_in_the_log(tmp_path):
    turns = [-2, 2, 2, -2, -2]
    path = write(tmp_path, fold_log(turns, lands=LANDS, drop={3}))
    _, rec, _ = scan(path, reconstruct=True)
    r = rec.result(BasePose())
    assert r.inferred == [3] and r.n_links == 6 and r.complete
    assert r.lattice_vertices.tolist() == [list(v) for v in CHAIN]
    # without the plan in the log the structure stops before the gap
    path2 = write(tmp_path, fold_log(turns, lands=LANDS, drop={3}, with_plan=False), "b.log")
    _, rec2, _ = scan(path2, reconstruct=True)
    r2 = rec2.result(BasePose())
    assert r2.n_links == 2 and r2.beyond_gap == [4, 5, 6]
    assert "node 3 has no FOLD_DONE" in r2.stop_text()


def test_plan_mismatch_latch_anomaly_and_duplicates(tmp_path):
    turns = [-2, 2, 2, -2, -2]
    lines = fold_log(turns, lands={4: 1})  # node 6 lands on p3 but its latch stays open
    lines.append(lines[-1].replace("(103.0106", "(103.1106"))  # a duplicated FOLD_DONE
    path = write(tmp_path, lines)
    summ, rec, _ = scan(path, reconstruct=True)
    r = rec.result(BasePose())
    assert summ.retrans["FOLD_DONE"] == 1
    assert r.folds[5].reports == 2
    assert any("node 6: tip on p3 but latch open" in a for a in r.anomalies)
    assert r.plan_mismatch == []
    # a plan file whose turns differ
    frame = LatticeFrame(1.0, -90.0)
    other = Plan.from_lattice_chain([(0, 0), (0, 2), (1, 1), (1, 3), (0, 2), (0, 4), (0, 6)],
                                    None, frame)
    base = BasePose.from_plan(other)
    path2 = write(tmp_path, fold_log(turns, with_plan=False), "np.log")
    _, rec2, _ = scan(path2, reconstruct=True)
    r2 = rec2.result(base)
    assert r2.plan_mismatch == [{"node": 6, "folded": -2, "planned": 0}]


def test_sessions_and_nothing_folded(tmp_path, capsys):
    a = fold_log([2, 2], session=1, lands={3: 0})
    b = fold_log([-2, 2, 2], session=2, t0=200.0)
    path = write(tmp_path, a + b)
    _, rec, _ = scan(path, reconstruct=True)
    assert rec.result(BasePose()).n_links == 4  # the last session
    assert rec.result(BasePose(), session=1).n_links == 3
    empty = write(tmp_path, ["(1.000000) can0 07000003#0200000000000000"], "e.log")
    assert cmd_replay.main([empty, "--reconstruct", "-o", str(tmp_path / "x.json")]) == 1
    assert "no link folded" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def status_line(node, t, angle, session=2, state=8, latch=0, contact=0, turn=None, plan_ok=1):
    f = mkframe("STATUS", node=node, State=state, Session=session, Angle=angle, Latch=latch,
                Contact=contact, Boundary=0, PlanOk=plan_ok,
                Turn=round(angle / 60) if turn is None else turn, Seq=7, FaultCode=0)
    return format_candump(f.copy(timestamp=t))


def test_a_lost_fold_done_is_taken_from_the_links_status_reply(tmp_path):
    """Node 3's FOLD_DONE is lost; the host asked it and its STATUS said where it is. The
    reconstruction uses that, not the plan: here node 3 folded -1 where the plan says +2."""
    turns = [-2, 2, 2, -2, -2]
    extra = [status_line(3, 104.0, -59.6)]
    path = write(tmp_path, fold_log(turns, lands=LANDS, drop={3}, extra=extra))
    _, rec, _ = scan(path, reconstruct=True)
    r = rec.result(BasePose())
    assert r.inferred == [] and r.from_status == [3] and r.n_links == 6
    assert r.folds[2].source == "STATUS" and r.folds[2].angle == -59.6
    assert r.turns_all.tolist() == [0, -2, -1, 2, -2, -2]
    assert r.plan_mismatch[0] == {"node": 3, "folded": -1, "planned": 2}
    assert "from STATUS replies (no FOLD_DONE): nodes [3]" in r.text()
    j = r.to_json()
    assert j["from_status_nodes"] == [3] and j["folds"][2]["source"] == "STATUS"
    # what the links said, the same with the STATUS at the planned angle: no mismatch
    extra = [status_line(3, 104.0, 120.3)]
    path = write(tmp_path, fold_log(turns, lands=LANDS, drop={3}, extra=extra), "b.log")
    r = scan(path, reconstruct=True)[1].result(BasePose())
    assert r.lattice_vertices.tolist() == [list(v) for v in CHAIN] and r.plan_mismatch == []


def test_status_replies_that_are_not_folds_are_not_folds(tmp_path):
    """A STATUS of a link not folded (estopped mid-move, holding its plan), or of no session,
    is no fold report: the gap is inferred from the plan as before."""
    turns = [-2, 2, 2, -2, -2]
    extra = [status_line(3, 104.0, 30.0, state=10), status_line(3, 104.1, 0.0, state=3),
             status_line(3, 104.2, 120.0, session=0)]
    path = write(tmp_path, fold_log(turns, lands=LANDS, drop={3}, extra=extra))
    r = scan(path, reconstruct=True)[1].result(BasePose())
    assert r.inferred == [3] and r.from_status == []


def test_a_later_status_updates_a_fold_done(tmp_path):
    turns = [-2, 2, 2, -2, -2]
    extra = [status_line(5, 104.0, -119.2, latch=0)]
    path = write(tmp_path, fold_log(turns, lands=LANDS, extra=extra))
    r = scan(path, reconstruct=True)[1].result(BasePose())
    f = r.folds[4]
    assert f.source == "FOLD_DONE" and f.reports == 2 and f.angle == -119.2
    assert f.t_first < 104.0 == f.t and r.from_status == []


def test_a_status_says_its_fold_by_its_angle_not_its_plan_turn(tmp_path):
    """A STATUS's Turn is the turn of the plan the link holds (0 once a reboot lost it, the
    link then folded by FOLD_CMD); the fold it reports is its measured angle."""
    turns = [-2, 2, 2, -2, -2]
    extra = [status_line(3, 104.0, 120.0, turn=0, plan_ok=0),  # rebooted, refolded: +2
             status_line(5, 104.0, -119.6, turn=2)]            # holds a plan of +2, at -2
    path = write(tmp_path, fold_log(turns, lands=LANDS, extra=extra))
    r = scan(path, reconstruct=True)[1].result(BasePose())
    assert [r.folds[k].turn for k in (2, 4)] == [2, -2] and r.plan_mismatch == []
    assert r.lattice_vertices.tolist() == [list(v) for v in CHAIN]

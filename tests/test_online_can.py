"""Online folds over the simulated CAN bus: the host gets frames only, the shape is in the world."""
import json

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from chainfold import cli
from chainfold.sim.online import operator_base, run_online
from host_planner.online import compare_chains, fold_online
from host_planner.plan import Plan
from host_planner.verify import verify_plan

DISC = Point(0, 0).buffer(3.0, 32)
L_DISC = 0.75  # r/4 of the disc
# edges off the lattice's rational heights (the lattice origin follows the bounding box): a
# feature point exactly on the boundary is a coin toss for a sensor whose aim is quantised
U = Polygon([(0, 0), (7, 0), (7, 5.03), (5.04, 5.03), (5.04, 2.07), (2.06, 2.07), (2.06, 5.03),
             (0, 5.03)])
FIELDS = ["ok", "outcome", "links", "vertices", "frames", "frames_per_link", "bus_load_mean",
          "bus_load_max", "sim_time_s", "actuation_bound_s", "wall_time_s", "faults", "online",
          "identical_to_offline", "probes", "probes_per_link", "probe_reach_violations",
          "fold_time_vs_offline"]


def _inprocess(poly, l):
    frame = operator_base(poly, l).frame(l)
    shapely.prepare(poly)
    res, log = fold_online(lambda x, y: bool(shapely.contains_xy(poly, x, y)), frame)
    return frame, res, log


@pytest.mark.parametrize("poly,l", [(DISC, L_DISC), (U, 0.5)], ids=["disc", "u-concave"])
def test_online_fold_over_can(poly, l):
    frame, res, log = _inprocess(poly, l)
    rep = run_online(poly, l, links=800, seed=1, offline=False)
    assert rep["ok"] and rep["outcome"] == "folded" and rep["world_ok"], rep["reason"]
    chain = [tuple(v) for v in rep["_chain"]]
    assert chain == [tuple(v) for v in res.chain]  # the same walk as in process
    assert rep["probes"] == len(log)
    # the same feature points in the same order (probe_order, in process as on the bus)
    assert [e[:3] for e in rep["_probe_log"]] == [e[:3] for e in log]
    # every probe within the free link's reach (the station is the distance from the tip)
    assert rep["probe_reach_violations"] == 0 and rep["probe_reach_max"] <= 1.0 + 1e-9
    assert rep["offline_is_prefix"]
    _m, off = rep["_offline"]
    assert rep["identical_to_offline"] == compare_chains(chain, off.chain)["identical"]
    plan = Plan.from_lattice_chain(chain, None, frame)
    assert verify_plan(plan, shape=poly).ok
    # the world's joints are the online chain, spare links still in the spool
    assert np.allclose(rep["vertices"], plan.vertices, atol=0.02 * frame.link_length)
    assert rep["faults"]["world_faults"] == 0 and rep["faults"]["probe_retries"] == 0


def test_lost_probe_answers_are_retried_never_guessed():
    clean = run_online(DISC, L_DISC, links=400, seed=5, offline=False)
    lossy = run_online(DISC, L_DISC, links=400, seed=5, offline=False,
                       faults="loss=0.4/fn=PROBE_RESULT,loss=0.1/fn=FOLD_DONE|ACK")
    assert lossy["ok"], lossy["reason"]
    assert lossy["faults"]["injected_by_kind"].get("loss", 0) > 0
    assert lossy["faults"]["probe_retries"] > 0
    assert [tuple(v) for v in lossy["_chain"]] == [tuple(v) for v in clean["_chain"]]
    assert lossy["probes"] == clean["probes"]
    assert lossy["sim_time_s"] > clean["sim_time_s"]


def test_a_chain_too_short_halts_saying_how_many_more():
    # the host stops as soon as the walk plans beyond the chain (before it folds there); the
    # report adds how many the offline walk from the same placement needs
    rep = run_online(DISC, L_DISC, links=40)
    assert not rep["ok"] and rep["outcome"] == "halted" and rep["culprit"] == 0
    assert rep["reason"].startswith("the chain has only 40 links: the walk needs at least ")
    assert rep["links"] <= 40 and rep["faults"]["moving_at_end"] == 0
    assert rep["offline_links"] == 223


def test_chainfold_run_online_report(tmp_path, capsys):
    rep = tmp_path / "r.json"
    rc = cli.main(["run", "disc", "-l", "1.6", "--online", "--report", str(rep), "--seed", "2",
                   "--links", "700"])
    r = json.loads(rep.read_text())
    assert rc == 0, r.get("reason")
    for f in FIELDS:
        assert f in r, f
    assert r["online"] is True and r["ok"] is True
    assert r["fold_time_vs_offline"] > 1.0
    assert "identical to offline" in capsys.readouterr().out
    assert cli.main(["run", "disc", "--online", "--plan", "x.json"]) == 2


def test_a_stuck_link_halts_the_online_fold_naming_it():
    rep = run_online(DISC, L_DISC, links=400, offline=False, faults="node=30:stuck@5")
    assert not rep["ok"] and rep["outcome"] == "halted"
    assert rep["culprit"] == 30 and "stall" in rep["reason"]
    assert rep["links"] == 29  # what was folded before the stop


def test_mixed_frame_faults_same_fold():
    clean = run_online(DISC, L_DISC, links=400, seed=2, offline=False)
    rep = run_online(DISC, L_DISC, links=400, seed=2, offline=False,
                     faults="loss=0.1,dup=0.05,reorder=0.05,delay=2ms:1ms:0.2,corrupt=0.01:retx")
    assert rep["ok"], rep["reason"]
    assert [tuple(v) for v in rep["_chain"]] == [tuple(v) for v in clean["_chain"]]


def test_run_online_html_without_log_reports_no_deleted_log(tmp_path, capsys):
    # the view's temporary log is gone after the run: neither the summary nor the report may
    # name it (as offline)
    html, rep = tmp_path / "v.html", tmp_path / "r.json"
    rc = cli.main(["run", "disc", "-l", "3", "--online", "--links", "200", "--html", str(html),
                   "--report", str(rep)])
    assert rc == 0 and html.stat().st_size > 0
    out = capsys.readouterr().out
    assert "log:" not in out and "chainfold-view-" not in out
    r = json.loads(rep.read_text())
    assert "log" not in r and "log_frames" not in r


def test_a_burst_of_lost_frames_is_outlasted():
    # bursts of 4 lost frames (6 % of frames start one): with resends at a fixed deadline and
    # 10 retries this seed halted ("link 91 did not answer PROBE_CMD after 10 retries"); the
    # backoff and 16 retries outlast it, and the fold is the fault-free one. (Since a resend
    # carries open_session, bus/secoc.py, the fixed deadline outlasts seeds 1..12 too: a burst
    # that hits a resend takes its open_session pair first.)
    faults = "burst=0.06:4"
    rep = run_online(DISC, L_DISC, links=400, seed=3, offline=False, faults=faults)
    assert rep["ok"], rep["reason"]
    _frame, res, log = _inprocess(DISC, L_DISC)
    assert [tuple(v) for v in rep["_chain"]] == [tuple(v) for v in res.chain]
    assert rep["probes"] == len(log) and rep["faults"]["host_retries"] > 0

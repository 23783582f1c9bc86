"""An online fold (``run --online``) on the segmented network, as offline: the same walk and
the same frames as on one bus, each segment its own interface of the log, its load and the
latency in the report; a gateway that dies mid-fold is named as offline."""
import json

from shapely.geometry import Point

from bus.logs import read_log
from bus.network import Layout
from bus.protocol import Fn, function_of, node_of
from chainfold import cli
from chainfold.sim.online import run_online

DISC = Point(0, 0).buffer(3.0, 32)
L = 1.2
LINKS = 110     # the walk takes 103: segments 1..31, 32..62, 63..93, 94..110


def test_an_online_fold_across_gateways_is_the_flat_ones(tmp_path):
    log = tmp_path / "on.log"
    flat = run_online(DISC, L, links=LINKS, seed=3, offline=False)
    r = run_online(DISC, L, links=LINKS, seed=3, offline=False, log=str(log),
                   layout=Layout(LINKS, 32), link_metres=0.05)
    assert flat["ok"] and r["ok"] and r["world_ok"], r["reason"]
    assert [tuple(v) for v in r["_chain"]] == [tuple(v) for v in flat["_chain"]]
    assert r["probes"] == flat["probes"] and r["frames"] == flat["frames"]
    net = r["network"]
    assert net["mode"] == "segmented" and net["segments"] == 4
    assert net["gateways"] == [31, 62, 93]
    assert flat["network"]["mode"] == "flat"
    names = ["can0", "can1", "can2", "can3"]
    assert [s["interface"] for s in net["per_segment"]] == names
    assert sorted({f.channel for f in read_log(log)}) == names
    assert net["wire_frames"] == r["frames"] + net["gateway_totals"]["forwarded"]
    assert net["per_segment"][0]["frames"] == r["frames"]  # every report reaches the host
    for s in net["per_segment"]:
        assert 0 < s["load_mean"] <= s["load_max"] < 0.3
    lat = net["latency"]
    assert lat["host_to_far_end"]["frames"] > 0 and lat["far_end_to_host"]["frames"] > 0
    # the host waits for each fold's FOLD_DONE: across 3 gateways a little longer than flat
    assert flat["sim_time_s"] < r["sim_time_s"] < 1.01 * flat["sim_time_s"]


def test_chainfold_run_online_is_segmented_by_default(tmp_path, capsys):
    rep = tmp_path / "r.json"
    assert cli.main(["run", "disc", "-l", "4", "--online", "--links", "120", "--seed", "1",
                     "--report", str(rep)]) == 0
    out = capsys.readouterr()
    assert "not applied" not in out.err
    assert "network: 4 segments of up to 32 nodes" in out.out
    r = json.loads(rep.read_text())
    assert r["network"]["segments"] == 4 and r["network"]["cable_m_max"] == 1.55
    assert cli.main(["run", "disc", "-l", "4", "--online", "--links", "120", "--seed", "1",
                     "--flat", "--report", str(rep)]) == 0
    assert json.loads(rep.read_text())["network"]["mode"] == "flat"


def test_a_gateway_dead_mid_fold_halts_naming_it_and_nothing_moves_after_the_estop(tmp_path,
                                                                                   capsys):
    """Gateway 31 dies at t = 60 s, when the fold is at link 62 (beyond it): the host hears
    nothing more, stops what it reaches, asks gateway 31 (silent) and link 1 (answers) and
    names the dead gateway, with the offline host's words and report."""
    rep, log = tmp_path / "r.json", tmp_path / "on.log"
    assert cli.main(["run", "disc", "-l", "4", "--online", "--links", "120", "--seed", "1",
                     "--faults", "node=31:gateway_dead@60", "--report", str(rep),
                     "--log", str(log)]) == 1
    reason = ("gateway link 31 does not answer: the gateway is dead and the chain is split "
              "there; links 32..120 are cut off behind it (the ESTOP cannot reach them); link "
              "62 did not answer FOLD_CMD after 16 retries")
    assert f"halted: {reason}" in capsys.readouterr().out
    r = json.loads(rep.read_text())
    assert not r["ok"] and r["outcome"] == "halted" and r["culprit"] == 31
    assert r["reason"] == reason
    assert r["host"]["split"] == {"cause": "gateway_dead", "culprit": 31, "cut_off": [32, 120],
                                  "asked": [[31, False], [1, True]]}
    assert r["network"]["gateway_totals"]["dead"] == [31]
    assert r["links"] == 61 and r["faults"]["moving_at_end"] == 0
    frames = list(read_log(log))
    first = next(i for i, f in enumerate(frames) if function_of(f.arbitration_id) == Fn.ESTOP)
    after = [(f.channel, Fn(function_of(f.arbitration_id)).name, node_of(f.arbitration_id))
             for f in frames[first:]]
    # after the first ESTOP: the search and the halt's ESTOPs on the host's segment, and no
    # command, no FOLD_DONE, no probe from anyone
    assert after == [("can0", "ESTOP", 0)] + [("can0", "STATUS_REQ", 31)] * 3 + [
        ("can0", "STATUS_REQ", 1), ("can0", "STATUS", 1), ("can0", "ESTOP", 0),
        ("can0", "ESTOP", 0)]

"""One candump log for a segmented network, each segment its own interface (can0, can1, ...
as ``candump -l any`` writes): what can-utils and python-can read of it, and what ``chainfold
replay`` makes of it (summary per interface, reconstruction, re-injection)."""
import json
import shutil
import subprocess
from collections import Counter

import can
import pytest

from bus.logs import read_log
from bus.network import Layout
from chainfold import cmd_replay
from chainfold.replay.reinject import reinject
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan

needs_can_utils = pytest.mark.skipif(shutil.which("log2asc") is None,
                                     reason="can-utils not installed")


@pytest.fixture(scope="module")
def seg_log(tmp_path_factory):
    """49 links on segments of 20 nodes: links 1..19, 20..38, 39..49 on can0, can1, can2."""
    d = tmp_path_factory.mktemp("netlog")
    plan = strip_plan(12)
    pf = d / "plan.json"
    plan.save(pf)
    log = d / "run.log"
    r = simulate(plan, log=str(log), layout=Layout(plan.n_links, 20), seed=4)
    assert r["ok"] and r["network"]["segments"] == 3
    flat_log = d / "flat.log"
    flat = simulate(plan, log=str(flat_log), seed=4)
    return log, pf, r, flat_log, flat


def test_every_line_names_its_segment_and_matches_the_report(seg_log):
    log, _, r, _, _ = seg_log
    per = Counter(line.split()[1] for line in log.read_text().splitlines())
    assert per == {s["interface"]: s["frames"] for s in r["network"]["per_segment"]}
    assert sorted(per) == ["can0", "can1", "can2"]
    assert sum(per.values()) == r["log_frames"] == r["network"]["wire_frames"]


def test_python_can_reads_every_frame_with_its_interface(seg_log):
    log, *_ = seg_log
    ours = list(read_log(log))
    theirs = list(can.CanutilsLogReader(str(log)))
    assert len(theirs) == len(ours)
    for m, f in zip(theirs, ours, strict=True):
        assert (m.channel, m.arbitration_id, bytes(m.data), m.is_extended_id) == \
            (f.channel, f.arbitration_id, f.data, True)
        assert abs(m.timestamp - f.timestamp) < 1e-6


@needs_can_utils
def test_can_utils_map_each_interface_to_its_own_channel(seg_log, tmp_path):
    """log2asc numbers the interfaces it is given (can0 -> 1, ...); python-can's ASC reader
    reads them back; log2long keeps the names."""
    log, *_ = seg_log
    ours = list(read_log(log))
    asc = tmp_path / "run.asc"
    subprocess.run(["log2asc", "-I", str(log), "-O", str(asc), "can0", "can1", "can2"],
                   check=True, timeout=30)
    got = list(can.ASCReader(str(asc)))
    assert len(got) == len(ours)
    for m, f in zip(got, ours, strict=True):
        assert m.channel == int(f.channel[3:])   # python-can: ASC channel n is index n - 1
        assert (m.arbitration_id, bytes(m.data)) == (f.arbitration_id, f.data)
    long = subprocess.run(["log2long"], stdin=log.open(), capture_output=True, text=True,
                          check=True, timeout=30).stdout.splitlines()
    assert [line.split()[1] for line in long] == [f.channel for f in ours]


def test_replay_counts_each_frame_once_and_each_interface(seg_log):
    log, _, r, flat_log, flat = seg_log
    from chainfold.replay import scan
    s, _, _ = scan(str(log))
    d = s.to_json(series=False)
    # every frame reaches the host's segment once: the chain sent what it sends on one bus
    assert d["frames"] == r["network"]["per_segment"][0]["frames"] == r["frames"]
    assert r["frames_by_message"] == flat["frames_by_message"]
    assert d["forwarded_copies"] == r["log_frames"] - r["frames"]
    assert [x["interface"] for x in d["segments"]] == ["can0", "can1", "can2"]
    assert [x["frames"] for x in d["segments"]] == [s["frames"] for s in
                                                    r["network"]["per_segment"]]
    fs, _, _ = scan(str(flat_log))
    fd = fs.to_json(series=False)
    assert d["per_message"] == fd["per_message"] and fd["frames"] == d["frames"]


def test_reconstruction_from_a_segmented_log_is_the_flat_runs(seg_log, tmp_path):
    log, pf, _, flat_log, _ = seg_log
    a, b = tmp_path / "seg.json", tmp_path / "flat.json"
    for src, out in ((log, a), (flat_log, b)):
        assert cmd_replay.main([str(src), "--reconstruct", "--plan", str(pf), "-o", str(out),
                                "--no-summary"]) == 0
    ja, jb = json.loads(a.read_text()), json.loads(b.read_text())
    assert ja["vertices"] == jb["vertices"] and ja["turns"] == jb["turns"]


def test_reinjecting_a_segmented_log_is_frame_identical(seg_log):
    log, pf, r, _, _ = seg_log
    res = reinject(str(log), plan_json=json.loads(pf.read_text()))
    assert res.identical, res.text()
    assert res.compared == r["log_frames"]


def test_a_summary_forwarding_log_still_holds_every_frame_once(seg_log, tmp_path):
    """The gateways forward summaries: the host's segment lacks most FOLD_DONEs, but every
    one is on its own segment's interface, so replay counts what the chain sent and
    --reconstruct gives the flat run's structure."""
    from bus.gateway import GatewayConfig
    from chainfold.replay import scan
    _, pf, _, flat_log, _ = seg_log
    plan = strip_plan(12)
    log = tmp_path / "summary.log"
    r = simulate(plan, log=str(log), layout=Layout(plan.n_links, 20), seed=4,
                 gateway=GatewayConfig(summary=True))
    assert r["ok"] and r["network"]["gateway_totals"]["summarised"] == 18 + 10
    d = scan(str(log))[0].to_json(series=False)
    fd = scan(str(flat_log))[0].to_json(series=False)
    assert d["per_message"] == fd["per_message"] and d["frames"] == fd["frames"] == r["frames"]
    a, b = tmp_path / "seg.json", tmp_path / "flat.json"
    for src, out in ((log, a), (flat_log, b)):
        assert cmd_replay.main([str(src), "--reconstruct", "--plan", str(pf), "-o", str(out),
                                "--no-summary"]) == 0
    ja, jb = json.loads(a.read_text()), json.loads(b.read_text())
    assert ja["vertices"] == jb["vertices"] and ja["turns"] == jb["turns"]

"""The network as configured (bus.network): segments and gateways, cable length against the
bit rate; and the options of ``chainfold run`` that set it."""
import json
import random

import pytest

from bus.network import CABLE_LIMITS, Layout, cable_limits, check_cable
from chainfold.cli import main


def test_layout_of_the_default_segments():
    lay = Layout(1000)
    assert lay.segment_size == 32 and lay.links_per_segment == 31
    assert lay.segments[:2] == ((1, 31), (32, 62)) and lay.segments[-1] == (993, 1000)
    assert lay.n_segments == 33 and lay.gateways[:3] == (31, 62, 93) and len(lay.gateways) == 32
    assert lay.segment_of(31) == 0 and lay.segment_of(32) == 1 and lay.hops(1000) == 32
    assert lay.nodes_on(0) == 32 and lay.nodes_on(32) == 9   # 8 links and their feed
    assert lay.gateway_into(0) is None and lay.gateway_into(1) == 31
    flat = Layout.flat(1000)
    assert flat.mode == "flat" and flat.segments == ((1, 1000),) and flat.gateways == ()


def test_layouts_partition_the_chain_over_random_sizes():
    rng = random.Random(3)
    for _ in range(300):
        n, size = rng.randint(1, 5000), rng.choice([0, 2, 3, rng.randint(2, 200)])
        lay = Layout(n, size)
        covered = [k for a, b in lay.segments for k in range(a, b + 1)]
        assert covered == list(range(1, n + 1))
        assert all(lay.nodes_on(j) <= (size or n + 1) for j in range(lay.n_segments))
        assert lay.gateways == tuple(b for _, b in lay.segments[:-1])
        for k in (1, n, rng.randint(1, n)):
            a, b = lay.segments[lay.segment_of(k)]
            assert a <= k <= b


@pytest.mark.parametrize("bad", [(0, 32), (10, 1), (10, -3)])
def test_a_layout_that_cannot_exist_is_refused(bad):
    with pytest.raises(ValueError):
        Layout(*bad)


def test_cable_limits_per_bit_rate():
    assert cable_limits(1_000_000) == (25.0, 40.0)
    assert cable_limits(500_000) == (100.0, 100.0)
    assert cable_limits(250_000) == (250.0, 250.0)
    assert cable_limits(125_000) == (500.0, 500.0)
    assert cable_limits(600_000) == (50.0, 50.0)   # between rows: the faster row's (shorter)
    lengths = [m for _, _, m in CABLE_LIMITS]
    assert lengths == sorted(lengths)
    for rate in (2_000_000, 5_000):
        with pytest.raises(ValueError):
            cable_limits(rate)


def test_a_segment_too_long_is_refused_one_within_iso_is_warned():
    ok = check_cable(Layout(1000, 32), 0.05, 1_000_000)   # 31 links x 5 cm = 1.55 m
    assert ok.ok and ok.warnings == [] and max(ok.cable_m) == pytest.approx(1.55)
    seg = check_cable(Layout(600), 0.05, 1_000_000)     # the same chain on segments
    assert seg.ok and not seg.warnings and len(seg.cable_m) == 20
    flat = check_cable(Layout.flat(600), 0.05, 1_000_000)   # 30 m on one bus at 1 Mbit/s
    assert flat.ok and flat.warnings == [
        "the flat bus is 30 m of cable: beyond the 25 m recommended at 1 Mbit/s (CiA), within "
        "ISO 11898-2's 40 m"]
    far = check_cable(Layout(2000, 110), 0.5, 1_000_000)   # 109 links x 0.5 m = 54.5 m
    assert far.refused == [
        "segment 0 (109 links) is 54.5 m of cable at 0.5 m per link: 1 Mbit/s allows at most "
        "40 m; use a smaller --segment-size, a lower bit rate (-b) or shorter modules "
        "(--link-metres)"]
    assert check_cable(Layout(2000, 110), 0.5, 500_000).ok   # 100 m at 500 kbit/s


def _run(capsys, *args):
    rc = main(["run", "disc", "-l", "1.5", "-q", *args])
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("args, msg", [
    (["--segment-size", "1"], "--segment-size 1: a segment carries at least 2 nodes"),
    (["--flat", "--segment-size", "8"], "--flat and --segment-size 8: choose one"),
    (["--link-metres", "0"], "--link-metres 0: must be a positive number of metres"),
    (["--link-metres", "nan"], "--link-metres nan: must be a positive number of metres"),
    (["--flat", "--link-metres", "0.1"], "the flat bus is 53.2 m of cable at 0.1 m per link: "
                                        "1 Mbit/s allows at most 40 m"),
    (["--segment-size", "110", "--link-metres", "0.5"], "segment 0 (109 links) is 54.5 m"),
    (["--faults", "node=12:gateway_dead@1"], "link 12 is not a gateway (the gateways are "
                                             "links 31, 62"),
    (["--flat", "--summary-reports"], "--summary-reports and a flat bus: summaries are what "
                                      "gateways forward"),
    (["--online", "--summary-reports"], "--online needs every FOLD_DONE at the host"),
])
def test_run_refuses_a_network_that_cannot_work_in_one_line(capsys, args, msg):
    rc, err = _run(capsys, *args)
    assert rc == 2 and msg in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_segment_stats_in_constant_memory_agree_with_the_bus_stats():
    """A segment's statistics keep only the current and the busiest window; over random
    frames (in time order, as a wire has them) they give BusStats' mean, busiest window and
    frames per function exactly."""
    from bus.protocol import Fn, make_id
    from bus.segments import SegmentStats, busiest
    from bus.stats import BusStats
    rng = random.Random(7)
    for _ in range(50):
        a, b = BusStats(0.1), SegmentStats(0.1)
        t = rng.uniform(0, 5)
        for _ in range(rng.randint(1, 400)):
            t += rng.expovariate(1 / rng.choice([1e-4, 3e-3, 0.05]))
            d = rng.choice([107e-6, 131e-6, 160e-6, 0.07])   # up to a frame over a window edge
            arb = make_id(rng.choice(list(Fn)), rng.randint(0, 65535))
            for st in (a, b):
                st._busy(t, t + d)
                st.per_id[arb] += 1
            t += d
        assert b.load_mean() == pytest.approx(a.load_mean(), rel=1e-12)
        assert busiest(b)[0] == pytest.approx(busiest(a)[0], rel=1e-9)
        assert busiest(b)[1] == pytest.approx(busiest(a)[1], abs=1e-9)
        assert b.per_function() == a.per_function()


def test_the_summary_names_a_single_segment_without_gateways():
    from chainfold.cmd_run import network_lines
    seg = {"segment": 0, "interface": "can0", "load_mean": 0.0002, "load_max": 0.07}
    one = {"mode": "segmented", "segments": 1, "nodes_max": 687, "gateways": [],
           "per_segment": [seg]}
    assert network_lines(one)[0].startswith(
        "  network: 1 segment of up to 687 nodes, no gateway; busiest segment 0 (can0)")
    many = dict(one, segments=23, nodes_max=32, gateways=[31, 62, 93, 124, 155])
    assert network_lines(many)[0].startswith(
        "  network: 23 segments of up to 32 nodes, gateways at links 31, 62, 93, 124, ...;")


def test_run_with_summary_reports_says_what_the_host_checked(tmp_path, capsys):
    rep = tmp_path / "r.json"
    assert main(["run", "disc", "-l", "4", "--summary-reports", "--report", str(rep)]) == 0
    r = json.loads(rep.read_text())
    n, kept = r["links"], r["network"]["gateway_totals"]["summarised"]
    gw = r["network"]["gateways"]
    assert kept == n - gw[0] - len(gw) > 0   # all but segment 0's, the gateways and the tail
    assert r["reason"] == (f"{n} links folded as planned ({kept} of them reported by their "
                           f"segment's last link: summary forwarding)")
    assert r["frames_by_message"]["FOLD_DONE"] == n - kept

"""A chain on segments joined by gateway links, in one process on virtual time: the frames each
segment carries, a whole fold across segments, dead gateways, ESTOP, AUTH, recovery."""
import itertools
import math
from collections import defaultdict

import numpy as np
import pytest

from bus.gateway import GatewayConfig
from bus.logs import read_log
from bus.network import Layout
from bus.protocol import Fn, State, function_of, make_id, node_of
from bus.wire import frame_bits
from chainfold.replay.network import ForwardedCopies
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan

HOST = {int(f) for f in (Fn.ESTOP, Fn.NMT, Fn.AUTH, Fn.FOLD_CMD, Fn.PROBE_CMD, Fn.STATUS_REQ,
                         Fn.PLAN_BEGIN, Fn.PLAN_CHUNK, Fn.PLAN_END)}


def run(rows, size, tmp_path=None, **kw):
    plan = strip_plan(rows)
    log = None if tmp_path is None else str(tmp_path / "run.log")
    r = simulate(plan, seed=kw.pop("seed", 1), layout=Layout(plan.n_links, size), log=log, **kw)
    return plan, r, log


def copies_by_frame(log):
    """[(original frame, [interfaces it was on, in order])] for every frame of the log."""
    seen = ForwardedCopies()
    out = []
    last = {}
    for f in read_log(log):
        if seen.is_copy(f):
            out[last[(f.arbitration_id, f.data)]][1].append(f)
            continue
        last[(f.arbitration_id, f.data)] = len(out)
        out.append((f, [f]))
    return out


def test_frames_across_one_gateway_exactly(tmp_path):
    """9 links, segments of 6 nodes: links 1..5 on can0 (5 is the gateway), 6..9 on can1.
    Every frame is on exactly the segments the routing rules say, and a copy comes one
    processing latency plus its own frame time after its original on a quiet segment."""
    _, r, log = run(2, 6, tmp_path)
    assert r["ok"] and r["network"]["gateways"] == [5] and r["network"]["segments"] == 2
    frames = copies_by_frame(log)
    assert sum(len(c) for _, c in frames) == r["log_frames"] == r["network"]["wire_frames"]
    for f, copies in frames:
        fn, node = function_of(f.arbitration_id), node_of(f.arbitration_id)
        where = [c.channel for c in copies]
        if fn in HOST:
            want = ["can0", "can1"] if fn == Fn.PLAN_CHUNK or node in (0, 6, 7, 8, 9) \
                else ["can0"]
        elif node <= 5:
            want = ["can0", "can1"] if (fn, node) == (Fn.FOLD_DONE, 5) else ["can0"]
        else:
            want = ["can1", "can0"]
        assert where == want, (f, where)
        if (fn, node) == (Fn.FOLD_DONE, 5):
            # the gateway's own link: both controllers send it at once (both wires idle)
            assert copies[0].timestamp == copies[1].timestamp
            continue
        for a, b in itertools.pairwise(copies):
            floor = 20e-6 + frame_bits(b.arbitration_id, b.data) * 1e-6
            assert b.timestamp - a.timestamp >= floor - 1.5e-6
    # the host's first frame (NMT open_session): its copy on can1 exactly one hop later
    nmt = next(c for f, c in frames if function_of(f.arbitration_id) == Fn.NMT)
    hop = 20e-6 + frame_bits(nmt[1].arbitration_id, nmt[1].data) * 1e-6
    assert nmt[1].timestamp - nmt[0].timestamp == pytest.approx(hop, abs=1.5e-6)
    # the pipelined trigger crosses: link 6 folds on link 5's FOLD_DONE, forwarded to can1
    fd = {node_of(f.arbitration_id): c for f, c in frames
          if function_of(f.arbitration_id) == Fn.FOLD_DONE}
    assert sorted(fd) == list(range(1, 10)) and [c.channel for c in fd[5]] == ["can0", "can1"]
    assert r["host"]["counters"].get("tx_FOLD_CMD", 0) == 0  # no help from the host
    seg = r["network"]["per_segment"]
    assert [s["links"] for s in seg] == [[1, 5], [6, 9]]
    assert [s["nodes"] for s in seg] == [6, 5]
    assert [s["frames"] for s in seg] == [sum(1 for _, c in frames for x in c
                                               if x.channel == ch) for ch in ("can0", "can1")]


def test_three_segments_fold_the_same_frames_as_one_bus():
    plan = strip_plan(16)                       # 65 links: 1..31, 32..62, 63..65
    flat = simulate(plan, seed=2)
    r = simulate(plan, seed=2, layout=Layout(plan.n_links, 32))
    assert flat["ok"] and r["ok"] and r["world_ok"]
    assert r["network"]["gateways"] == [31, 62]
    assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)
    # the protocol is unchanged across gateways: the very frames of the flat bus
    assert r["frames_by_message"] == flat["frames_by_message"]
    assert r["frames"] == flat["frames"] == r["network"]["per_segment"][0]["frames"]
    net = r["network"]
    gt = net["gateway_totals"]
    assert net["wire_frames"] == r["frames"] + gt["forwarded"]
    assert gt["dropped"] == gt["suspicious"] == 0 and gt["dead"] == []
    for s in net["per_segment"]:
        assert 0 < s["load_mean"] <= s["load_max"] < 0.3
    # each segment carries its own links' reports and everything beyond it: fewer downstream
    fr = [s["frames"] for s in net["per_segment"]]
    assert fr[0] > fr[1] > fr[2]
    lat = net["latency"]
    hop = GatewayConfig().hop_bound_s(1e6)
    assert lat["host_to_far_end"]["frames"] >= 10
    assert 2 * 20e-6 < lat["host_to_far_end"]["max_s"] <= 2 * hop
    assert 2 * 20e-6 < lat["far_end_to_host"]["max_s"] <= 2 * hop
    # slower by a few round trips at most: the enumeration, the plan-ready report, the two
    # crossings of the pipeline, the tail's report and the host's last listening window
    assert 0 < r["sim_time_s"] - flat["sim_time_s"] < 6 * 2 * 2 * hop


def test_shared_downloads_per_segment_change_nothing_on_the_wires(tmp_path):
    """The fleet shares the chunk state of the links of each segment (each segment hears a
    chunk at its own time): the same log, byte for byte, and the same report as every link
    taking every chunk alone; without it a segmented fold of N links costs N^2 / 20 chunk
    calls."""
    from chainfold.sim import public_report

    def one(shared):
        log = tmp_path / f"{shared}.log"
        r = public_report(simulate(strip_plan(16), seed=2, layout=Layout(65, 11),
                                   log=str(log), shared_chunks=shared))
        for k in ("wall_time_s", "log"):
            r.pop(k)
        return log.read_bytes(), r
    alone, shared = one(False), one(True)
    assert alone[1]["ok"] and alone[1]["network"]["segments"] == 7
    assert shared == alone


def test_plan_download_goes_down_segment_by_segment_never_up(tmp_path):
    plan, _, log = run(16, 32, tmp_path)
    per = defaultdict(lambda: defaultdict(int))
    for f in read_log(log):
        fn = function_of(f.arbitration_id)
        if fn in (Fn.PLAN_BEGIN, Fn.PLAN_CHUNK, Fn.PLAN_END):
            per[f.channel][f.arbitration_id] += 1
    chunks = math.ceil((plan.n_links - 1) / 20)
    assert sorted(per) == ["can0", "can1", "can2"]
    for ch in per:  # every segment: every plan frame exactly once
        assert len(per[ch]) == chunks + 2 and set(per[ch].values()) == {1}
    # and nothing from downstream ever reached an upstream segment but link reports
    for f, copies in copies_by_frame(log):
        chans = [int(c.channel[3:]) for c in copies]
        if function_of(f.arbitration_id) in HOST:
            assert chans == sorted(chans)
        else:
            assert chans[1:] == sorted(chans[1:], reverse=True)


def test_a_dead_gateway_ahead_of_the_fold_halts_naming_it():
    _, r, _ = run(16, 32, faults="node=31:gateway_dead@5")
    assert not r["ok"] and r["outcome"] == "halted" and r["culprit"] == 31
    assert r["reason"] == ("gateway link 31 does not answer: the gateway is dead and the chain "
                           "is split there; links 32..65 are cut off behind it (the ESTOP "
                           "cannot reach them)")
    assert r["host"]["split"] == {"cause": "gateway_dead", "culprit": 31, "cut_off": [32, 65],
                                  "asked": [[1, True]]}
    assert r["network"]["gateway_totals"]["dead"] == [31]
    assert r["faults"]["moving_at_end"] == 0
    # links 1..30 folded and stopped; nothing behind the dead gateway ever moved
    assert len(r["vertices"]) - 1 == 30
    assert r["faults"]["injected_by_kind"].get("gateway_dead") == 1


def test_a_dead_gateway_behind_the_fold_is_found_by_bisection():
    """The fold front is beyond the gateway when it dies: the host hears nothing more, stops
    what it reaches and asks the gateways (bisection) until it can name the dead one."""
    _, r, _ = run(16, 32, faults="node=31:gateway_dead@40")
    assert not r["ok"] and r["culprit"] == 31 and r["outcome"] == "halted"
    assert r["reason"].startswith("gateway link 31 does not answer: the gateway is dead")
    assert "links 32..65 are cut off behind it" in r["reason"]
    split = r["host"]["split"]
    assert split["asked"] == [[31, False], [1, True]] and split["cut_off"] == [32, 65]


def test_a_dead_second_gateway_is_named_not_the_first():
    _, r, _ = run(16, 32, faults="node=62:gateway_dead@40")
    assert r["culprit"] == 62 and r["host"]["split"]["cut_off"] == [63, 65]
    assert r["host"]["split"]["asked"] == [[31, True], [32, True]]
    assert r["faults"]["moving_at_end"] == 0


def test_gateway_dead_names_a_gateway_or_is_refused():
    from bus.faults import FaultSpecError
    with pytest.raises(FaultSpecError, match=r"link 12 is not a gateway \(the gateways: 31, "
                                             r"62\)"):
        run(16, 32, faults="node=12:gateway_dead@5")
    with pytest.raises(FaultSpecError, match="a flat bus has none"):
        simulate(strip_plan(2), faults="node=3:gateway_dead@1")


def test_estop_reaches_every_segment_through_full_queues(tmp_path):
    """An ESTOP sent while the plan's chunks fill every gateway's mailboxes reaches the far
    end of 20 segments within a hop bound per gateway: it overtakes every queued chunk."""
    sent = []

    def setup(ctx):
        def stop():
            ctx.shell.port.send_msg("ESTOP", {"Reason": 6})
            sent.append(ctx.loop.time())
        ctx.at(0.0078, stop)  # the download is under way (chunks queued in the gateways)
    _, r, log = run(50, 11, tmp_path, setup=setup)   # 201 links, 20 segments
    assert r["network"]["segments"] == 21
    first = {}
    queued = 0
    for f in read_log(log):
        if function_of(f.arbitration_id) == Fn.ESTOP and f.channel not in first:
            first[f.channel] = f.timestamp
        if function_of(f.arbitration_id) == Fn.PLAN_CHUNK and first and f.channel in first:
            queued += 1
    assert len(first) == 21  # every segment heard it
    hop = GatewayConfig().hop_bound_s(1e6)
    t = sorted(first.values())
    assert t == [first[f"can{j}"] for j in range(21)]  # in chain order
    assert max(b - a for a, b in itertools.pairwise(t)) <= hop
    lat = r["network"]["latency"]["estop_to_far_end"]
    assert lat["frames"] >= 1 and lat["max_s"] <= 20 * hop
    assert queued > 0  # chunks were still on their way behind it
    assert r["faults"]["moving_at_end"] == 0


def test_auth_freshness_survives_forwarding_and_duplicates(tmp_path):
    """Duplicated AUTH frames on the host's segment (a late error makes a sender repeat a
    frame), 12 seeds: the gateways forward both copies to every segment, every link that
    hears a copy refuses it and counts it once (a broadcast one: all 65), no copy waits in a
    pairing slot or takes a genuine frame, and the links verify exactly what they verify
    without the copies: the fold completes as planned."""
    plan, clean, _ = run(16, 32)
    want = clean["faults"]["link_auth"]
    assert want == {"verified": 5 * 65, "refused": 0, "waiting": 0}
    copied = 0
    for seed in range(12):
        _, r, log = run(16, 32, tmp_path, faults=f"dup=0.3/fn=AUTH,seed={seed}")
        assert r["ok"], (seed, r["reason"])
        assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)
        # the copies, as each segment carried them: the same on all three
        on = defaultdict(lambda: defaultdict(int))
        for f in read_log(log):
            if function_of(f.arbitration_id) == Fn.AUTH:
                on[f.channel][(f.arbitration_id, bytes(f.data))] += 1
        extra = {ch: {k: n - 1 for k, n in c.items() if n > 1} for ch, c in on.items()}
        assert sorted(on) == ["can0", "can1", "can2"] and \
            extra["can0"] == extra["can1"] == extra["can2"], seed
        dups = r["faults"]["injected_by_kind"].get("dup", 0)
        assert sum(extra["can0"].values()) == dups, seed
        # each copy, to the links its node field names (0: all of them)
        hearers = sum(n * (65 if node_of(arb) == 0 else 1)
                      for (arb, _), n in extra["can0"].items())
        assert r["faults"]["link_auth"] == {"verified": want["verified"], "refused": hearers,
                                            "waiting": 0}, seed
        copied += dups
    assert copied >= 12  # (21 copies over these 12 seeds, at 10 of them)


@pytest.mark.parametrize("spec", ["loss=0.03,seed=3", "node=40:reboot@38", "node=45:cut@44+3"])
def test_recovery_across_gateways(spec):
    """Lost frames, a reboot and a link cut off behind a gateway: the host's retries and
    direct commands cross the gateways and the fold completes as planned."""
    plan, r, _ = run(16, 32, faults=spec)
    assert r["ok"], r["reason"]
    assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)
    assert r["faults"]["injected"] >= 1


def test_heartbeats_cross_the_gateways():
    from host_planner.host import HostConfig
    _, r, _ = run(16, 32, config=HostConfig(heartbeat_idle_s=5.0))
    assert r["ok"]
    assert r["host"]["counters"]["heartbeats"] > 0
    assert r["frames_by_message"]["HEARTBEAT"] == r["host"]["counters"]["heartbeats"]


def test_link_states_after_a_split_ahead_of_the_fold():
    """Links before the dead gateway are stopped; the ones behind it never moved and are
    still armed, waiting for a predecessor's FOLD_DONE that cannot come."""
    got = {}

    def setup(ctx):
        got["fleet"] = ctx.fleet
    _, r, _ = run(16, 32, faults="node=31:gateway_dead@5", setup=setup)
    assert r["outcome"] == "halted"
    fw = got["fleet"].firmware
    assert {fw(k).state for k in range(1, 31)} == {State.estopped}
    assert {fw(k).state for k in range(32, 66)} == {State.armed}


def _forge_on(segment, when, frames):
    """A port without the key on ``segment``: sends ``frames`` ((name, node, signals)) once
    the frame with ID ``when`` first goes on that segment's wire."""
    from bus.codec import default_codec
    from bus.frame import Frame
    codec = default_codec()

    def setup(ctx):
        bus = ctx.fleet.network.buses[segment]
        port = bus.attach("rogue")
        done = []

        def tap(f):
            if f.arbitration_id == when and not done:
                done.append(1)
                for name, node, sig in frames:
                    port.send(Frame(*codec.encode(name, sig, node)))
        bus.add_tap(tap)
    return setup


def test_a_host_frame_forged_behind_two_gateways_reaches_the_host():
    """On one bus the host hears every host frame it did not send and halts on it; behind
    gateways too: a forged release_latch on segment 2 goes up to the host, which names it."""
    forged = [("NMT", 0, {"Command": 8, "Session": 1, "Param": 0, "Param2": 0})]
    _, r, _ = run(16, 32, setup=_forge_on(2, make_id(Fn.FOLD_DONE, 63), forged))
    assert not r["ok"] and r["outcome"] == "halted"
    assert "this host did not send" in r["reason"] and "NMT" in r["reason"]
    assert r["network"]["gateway_totals"]["suspicious"] == 2   # once per gateway crossed
    assert r["faults"]["moving_at_end"] == 0


def test_a_link_frame_forged_upstream_reaches_the_link_it_impersonates(tmp_path):
    """A forged STATUS with link 40's ID on segment 0 (links 1..31): gateway 31 takes it down
    to segment 1, where link 40 hears its own ID and reports the conflict (EMCY bus_error,
    Detail the function), as it would on one bus; the report goes up to the host."""
    from bus.codec import default_codec
    from bus.protocol import FaultCode
    got = {}

    def setup(ctx):
        got["fleet"] = ctx.fleet
        _forge_on(0, make_id(Fn.FOLD_DONE, 3), [
            ("STATUS", 40, {"State": 8, "Session": 1, "Angle": 0.0, "Latch": 0, "Contact": 0,
                            "Boundary": 0, "PlanOk": 1, "Turn": 0, "Seq": 0,
                            "FaultCode": 0})])(ctx)
    _, r, log = run(16, 32, tmp_path, setup=setup)
    fw = got["fleet"].firmware(40)
    assert fw.counters["own_id_conflict"] == 1 and fw.counters["own_id_reported"] == 1
    assert r["network"]["gateway_totals"]["suspicious"] == 1
    codec = default_codec()
    status40 = [f.channel for f in read_log(log) if f.arbitration_id == make_id(Fn.STATUS, 40)]
    assert status40 == ["can0", "can1"]   # forged on can0, taken down to its owner
    emcy = [(f.channel, codec.decode(f.arbitration_id, f.data).signals) for f in read_log(log)
            if f.arbitration_id == make_id(Fn.EMCY, 40)]
    assert [c for c, _ in emcy] == ["can1", "can0"]
    assert emcy[0][1]["FaultCode"] == FaultCode.bus_error and emcy[0][1]["Detail"] == Fn.STATUS


def test_a_fault_rule_acts_once_per_frame_not_once_per_segment(tmp_path):
    """loss=0.1 means what it means on one bus: a host broadcast lost on can0 is lost for
    every link (the gateway missed it too), one that reached can1 reaches the far end (the
    gateways' copies meet no new loss), so a far link misses 10 %, not 1 - 0.9^3."""
    _, r, log = run(16, 32, tmp_path, faults="loss=0.1,seed=2")
    assert r["ok"], r["reason"]
    lost = full = 0
    for f, copies in copies_by_frame(log):
        fn, node = function_of(f.arbitration_id), node_of(f.arbitration_id)
        if fn not in HOST or not (fn == Fn.PLAN_CHUNK or node == 0) or f.channel != "can0":
            continue
        where = [c.channel for c in copies]
        assert where in (["can0"], ["can0", "can1", "can2"]), (f, where)
        lost += where == ["can0"]
        full += len(where) == 3
    assert lost > 0 and full > lost
    assert r["faults"]["injected_by_kind"]["loss"] >= lost


# -- summary forwarding (docs/segments.md, "Summary forwarding") ---------------------------------
SUMMARY = GatewayConfig(summary=True)


def test_summary_forwarding_folds_with_the_very_frames_and_fewer_crossings(tmp_path):
    """The chain sends the same frames; the gateways pass up only each segment's last link's
    FOLD_DONE; the host counts the others folded (unchecked) and says so."""
    plan, every, _ = run(16, 32, seed=2)
    _, r, log = run(16, 32, tmp_path, seed=2, gateway=SUMMARY)
    assert r["ok"] and r["world_ok"], r["reason"]
    assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)
    # the host's segment carries 31 + 2 FOLD_DONEs instead of 65, nothing else changes
    assert r["frames_by_message"] == {**every["frames_by_message"], "FOLD_DONE": 33}
    assert r["frames"] == every["frames"] and r["sim_time_s"] == every["sim_time_s"]
    # kept: FOLD_DONE 32..61 by gateway 31 (30), 63..64 by gateway 62 (2); the crossings of
    # 32..61 are one hop each, 63..64 two: 30 + 2 * 2 copies fewer on the wires
    gt = r["network"]["gateway_totals"]
    assert gt["summarised"] == 32 and "summarised" not in every["network"]["gateway_totals"]
    assert every["network"]["wire_frames"] - r["network"]["wire_frames"] == 30 + 2 * 2
    assert r["host"]["counters"]["summarised"] == 32
    assert r["reason"] == ("65 links folded as planned (32 of them reported by their "
                           "segment's last link: summary forwarding)")
    heard = {node_of(f.arbitration_id) for f in read_log(log)
             if function_of(f.arbitration_id) == Fn.FOLD_DONE and f.channel == "can0"}
    assert heard == {*range(1, 32), 62, 65}
    # every FOLD_DONE is still on its own segment's interface of the log
    on_wire = {node_of(f.arbitration_id) for f in read_log(log)
               if function_of(f.arbitration_id) == Fn.FOLD_DONE}
    assert on_wire == set(range(1, 66))


@pytest.mark.parametrize("spec,culprit,cut_off,asked", [
    ("node=31:gateway_dead@5", 31, [32, 65], [[1, True]]),
    ("node=31:gateway_dead@40", 31, [32, 65], [[31, False], [1, True]]),
    ("node=62:gateway_dead@40", 62, [63, 65], [[31, True], [32, True]]),
])
def test_summary_forwarding_still_names_a_dead_gateway_and_halts_safely(spec, culprit, cut_off,
                                                                     asked):
    _, r, _ = run(16, 32, faults=spec, gateway=SUMMARY)
    assert not r["ok"] and r["outcome"] == "halted" and r["culprit"] == culprit
    assert r["reason"].startswith(f"gateway link {culprit} does not answer: the gateway is "
                                  f"dead and the chain is split there; links "
                                  f"{cut_off[0]}..{cut_off[1]} are cut off behind it")
    assert r["host"]["split"]["cause"] == "gateway_dead"
    assert r["host"]["split"]["cut_off"] == cut_off and r["host"]["split"]["asked"] == asked
    assert r["faults"]["moving_at_end"] == 0


@pytest.mark.parametrize("spec", ["loss=0.03,seed=3", "node=40:reboot@38", "node=45:cut@44+3"])
def test_summary_forwarding_recovers_by_following_a_stalled_segment(spec):
    """A segment whose last link does not report in time, and has not started: the host
    follows that segment link by link (status requests, direct commands) as on one bus."""
    plan, r, _ = run(16, 32, faults=spec, gateway=SUMMARY)
    assert r["ok"], r["reason"]
    assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)
    c = r["host"]["counters"]
    assert c["segments_drilled"] == 1 and c["summarised"] < 32


def test_summary_forwarding_with_a_chain_longer_than_the_plan():
    """The plan's last link (65) is inside segment 2 (63..80) of an 80-link chain: no gateway
    passes its FOLD_DONE up, so the host follows that last part link by link."""
    plan = strip_plan(16)
    r = simulate(plan, seed=1, links=80, layout=Layout(80, 32), gateway=SUMMARY)
    assert r["ok"], r["reason"]
    assert np.allclose(r["vertices"][:66], plan.vertices, atol=1e-9)
    c = r["host"]["counters"]
    assert c["summarised"] == 30 and "segments_drilled" not in c   # 32..61 by link 62

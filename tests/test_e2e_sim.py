"""End to end in one process: simulated bus + fleet + world + host, on virtual time."""
import json
import math

import numpy as np
import pytest

from bus.codec import default_codec
from bus.protocol import EstopReason, Fn, function_of, make_id
from chainfold.sim import public_report, simulate
from chainfold.sim.harness import plan_actuation_bound
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation
from link_spec import move_time

C = default_codec()
REPORT_FIELDS = {"ok", "outcome", "links", "vertices", "frames", "frames_per_link",
                 "bus_load_mean", "bus_load_max", "sim_time_s", "actuation_bound_s",
                 "wall_time_s", "faults"}


def expected_frames(n: int) -> dict:
    """Every frame of a fault-free fold of an n-link plan on an n-link chain."""
    return {
        "BOOTUP": 1,              # the head powers on with its number (base line)
        "CHAIN_REPORT": 3,        # power-on enumeration, host's enumeration, plan-ready
        "NMT": 4,                 # enumerate, start, and open_session before enumerate and
                                  # before PLAN_BEGIN (bus.secoc: a late link learns the epoch)
        "AUTH": 6,                # one after each NMT, PLAN_BEGIN and PLAN_END
        "PLAN_BEGIN": 1, "PLAN_CHUNK": math.ceil((n - 1) / 20), "PLAN_END": 1,
        "FOLD_DONE": n,           # one per link: the pipeline, nothing else
    }


@pytest.mark.parametrize("rows", [1, 5, 12])
def test_small_fold_exact_figures(rows):
    plan = strip_plan(rows)
    n = 4 * rows + 1
    assert plan.n_links == n
    r = simulate(plan, seed=3)
    assert REPORT_FIELDS <= set(r)
    assert r["ok"] is True and r["outcome"] == "folded" and r["world_ok"]
    assert r["links"] == n
    assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)
    want = expected_frames(n)
    assert r["frames_by_message"] == want
    assert r["frames"] == sum(want.values()) == n + math.ceil((n - 1) / 20) + 16
    assert r["frames_per_link"] == r["frames"] / n
    # the actuation bound from the hardware parameters, by hand: node 1 settles in place,
    # every other node turns +-120 deg (0.917 s) and settles; contacts latch (80 ms)
    x = Expectation.from_plan(plan)
    by_hand = sum(move_time(60 * t, 180, 720) + 0.05 for t in x.node_turns()) + \
        0.08 * sum(x.contacts)
    assert r["actuation_bound_s"] == pytest.approx(by_hand, abs=1e-9)
    assert sum(x.contacts) == 2 * rows  # every other link lands on an existing vertex
    # sim time: the bound + enumeration + download + one FOLD_DONE on the wire per hop
    assert by_hand < r["sim_time_s"] < by_hand + 0.005 + n * 250e-6
    assert r["faults"]["link_faults"] == r["faults"]["world_faults"] == 0
    assert r["faults"]["host_retries"] == 0 and r["faults"]["injected"] == 0
    # world latch contacts are exactly the plan's
    assert [k for k, _ in r["_structure"].latches] == [k for k, _ in x.expected_latches()]


def test_targets_for_a_small_plan():
    plan = strip_plan(25)  # 101 links
    r = simulate(plan)
    assert r["ok"]
    assert r["frames_per_link"] <= 1.5
    assert r["sim_time_s"] / r["actuation_bound_s"] <= 1.05
    assert r["bus_load_mean"] < 0.30 and r["bus_load_max"] < 0.30


def test_report_is_json_and_deterministic(tmp_path):
    plan = strip_plan(6)
    runs = []
    for i in range(2):
        log = tmp_path / f"run{i}.log"
        r = public_report(simulate(plan, seed=11, log=str(log), faults="loss=0.1,dup=0.02"))
        r.pop("wall_time_s")
        r.pop("log")
        runs.append((json.dumps(r, sort_keys=True), log.read_bytes()))
    assert runs[0] == runs[1]
    rep = json.loads(runs[0][0])
    assert rep["ok"] and rep["faults"]["injected"] > 0  # recovered from the faults
    other = public_report(simulate(plan, seed=12, faults="loss=0.1,dup=0.02"))
    assert other["frames"] != rep["frames"] or other["sim_time_s"] != rep["sim_time_s"]


def _estops(r, log):
    from bus.logs import read_log
    return [C.decode(f.arbitration_id, f.data) for f in read_log(log)
            if not f.is_error and function_of(f.arbitration_id) == Fn.ESTOP]


def test_stuck_actuator_halts_naming_the_link(tmp_path):
    plan = strip_plan(4)
    log = str(tmp_path / "run.log")
    r = simulate(plan, log=log, setup=lambda ctx: ctx.fleet.jam(7))
    assert r["ok"] is False and r["outcome"] == "halted"
    assert r["culprit"] == 7 and r["reason"].startswith("link 7: fault stall")
    es = _estops(r, log)
    assert es and all(e.signals["Culprit"] == 7 and
                      e.signals["Reason"] == EstopReason.link_fault for e in es)
    assert r["faults"]["link_faults"] == 1 and r["link_faults"] == [[7, "stall"]]
    # everything holds: the structure stops at link 6 (link 7 never left the spool)
    assert r["_structure"].laid == 6 and len(r["vertices"]) == 7
    assert np.allclose(r["vertices"], plan.vertices[:7], atol=1e-9)


def test_failed_latch_halts_naming_the_link():
    plan = strip_plan(3)
    x = Expectation.from_plan(plan)
    k = [i for i, c in enumerate(x.contacts, start=1) if c][1]
    r = simulate(plan, setup=lambda ctx: ctx.fleet.fail_latch(k))
    assert r["outcome"] == "halted" and r["culprit"] == k
    assert r["reason"].startswith(f"link {k}: fault latch_timeout")


def test_silent_link_halts_naming_it():
    plan = strip_plan(3)
    r = simulate(plan, faults="node=link9:cut@FOLD_DONE:7")
    assert r["outcome"] == "halted" and r["culprit"] == 9
    assert "link 9 is silent" in r["reason"]
    assert r["faults"]["status_requests"] >= 10


def test_lost_fold_done_is_recovered():
    plan = strip_plan(3)
    # node 5's FOLD_DONE never reaches anyone: node 6 does not fold by itself
    r = simulate(plan, faults="loss=1/fn=FOLD_DONE/node=5")
    assert r["ok"] and r["world_ok"]
    assert r["faults"]["status_requests"] >= 1 and r["faults"]["fold_commands"] >= 1
    assert r["host"]["counters"]["reports_from_status"] == 1
    assert np.allclose(r["vertices"], plan.vertices, atol=1e-9)


def test_lost_chunks_are_resent():
    plan = strip_plan(12)  # 49 links: 3 chunks
    r = simulate(plan, faults="loss=1/id=0x10100001")  # chunk 1 is lost the first time...
    # ... and every time: the download fails, bounded, naming the link that misses it
    assert r["outcome"] == "halted" and r["host"]["counters"]["chunk_resends"] >= 10
    assert "misses plan chunks" in r["reason"]
    r = simulate(plan, faults="rxloss=0.5/fn=PLAN_CHUNK", seed=2)
    assert r["ok"] and r["host"]["counters"]["chunk_resends"] >= 1


def test_reboot_mid_fold_is_recovered():
    plan = strip_plan(3)

    def setup(ctx):
        def tap(frame):
            if frame.arbitration_id == make_id(Fn.FOLD_DONE, 4):
                ctx.loop.call_later(0.2, ctx.fleet.reboot, 5)  # link 5 is mid-swing
        ctx.bus.add_tap(tap)
    r = simulate(plan, setup=setup)
    assert r["ok"] and r["world_ok"] and r["faults"]["reboots"] == 1
    assert r["faults"]["fold_commands"] >= 1


def test_chain_shorter_than_the_plan():
    plan = strip_plan(3)
    r = simulate(plan, links=10)
    assert r["outcome"] == "halted" and "the chain has 10 links, the plan needs 13" in r["reason"]
    assert r["_structure"].laid == 0


def test_longer_chain_folds_the_plan_only():
    plan = strip_plan(2)
    r = simulate(plan, links=15)
    assert r["ok"] and r["links"] == 9 and len(r["vertices"]) == 10


def test_actuation_bound_helper_matches_hardware_defaults():
    plan = strip_plan(2)
    x = Expectation.from_plan(plan)
    assert plan_actuation_bound(x) == pytest.approx(
        sum(move_time(60 * t, 180, 720) + 0.05 for t in x.node_turns()) + 0.08 * 4)

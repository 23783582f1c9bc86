"""The fault guarantee (issue 8), as a seeded matrix that runs in seconds.

With any frame-level faults up to 30 % loss a fold either completes with exactly the plan's
structure (``ok``, world vertices == plan vertices) or halts safely (``halted``, no link moving
at the end, the reason names the link and the cause); never a different structure with
``ok: true``. Reboots are recovered; hardware faults halt naming the link.
``bench/faults.py`` is the big campaign (>= 500 runs) over the same classification
(``chainfold.sim.outcome.classify``).
"""
import functools

import pytest
from shapely.geometry import Point

from chainfold.sim import simulate
from chainfold.sim.outcome import classify
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation
from host_planner.planner import plan_shape


@functools.cache
def plan_of(name: str):
    if name.startswith("strip"):
        return strip_plan(int(name[5:]))
    return plan_shape(Point(0, 0).buffer(1.0, 64), float(name[4:])).plan  # "disc0.4": 91 links


def run(name, spec, seed=0, **kw):
    plan = plan_of(name)
    r = simulate(plan, seed=seed, faults=spec, **kw)
    return classify(r, plan), r


FRAME_MIXES = [
    "loss=0.1", "loss=0.3", "rxloss=0.3", "burst=0.08:4", "loss=0.15,dup=0.1,reorder=0.1:3",
    "loss=0.2,delay=2ms:3ms", "jitter=5ms,loss=0.1", "corrupt=0.3", "corrupt=0.2:retx,dup=0.05",
    "loss=0.3/fn=FOLD_DONE", "loss=0.3/fn=ACK|STATUS|CHAIN_REPORT",
    "loss=0.3/fn=ESTOP|NMT|FOLD_CMD|STATUS_REQ", "rxloss=0.3/fn=PLAN_CHUNK|PLAN_END|PLAN_BEGIN",
    "loss=0.1,rxloss=0.1,dup=0.05,reorder=0.05:2,delay=1ms:2ms:0.3,corrupt=0.05",
    "loss=0.3,delay=50ms:200ms:0.5",      # delays beyond the host's status timeout
    "loss=0.1,reorder=0.3:20,dup=0.2",
]


@pytest.mark.parametrize("name", ["strip4", "strip12",
                                  pytest.param("disc0.4", marks=pytest.mark.slow)])
def test_frame_faults_never_fold_wrong(name):
    plan = plan_of(name)
    got = {"correct": 0, "halted": 0, "wrong": 0}
    for i, spec in enumerate(FRAME_MIXES):
        for seed in (1, 2):
            cls, r = run(name, spec, seed=100 * i + seed)
            got[cls] += 1
            assert cls != "wrong", (spec, seed, r["reason"], r["world_check"])
            if cls == "halted":
                assert (r["culprit"] > 0 and f"link {r['culprit']}" in r["reason"]) or \
                    "chain" in r["reason"], r["reason"]
    # up to 30 % loss the retries nearly always get through
    assert got["correct"] >= 0.9 * sum(got.values()), got
    assert plan.n_links >= 17


def test_late_nacks_do_not_exhaust_the_download():
    # delayed (reordered) frames: the nacks of an earlier PLAN_END arrive after the resend;
    # they used to trigger resends of resends until the retries ran out in 0.1 s
    cls, r = run("disc0.4", "loss=0.2,delay=2ms:3ms", seed=2)
    assert cls == "correct", r["reason"]
    # (seed 3: a run where late nacks are held; at seed 2 none came late once the nacks
    # named each run twice and resent chunks went twice)
    cls, r = run("strip50", "loss=0.3,delay=2ms:3ms", seed=3)
    assert cls == "correct", r["reason"]
    assert r["host"]["counters"].get("plan_nacks_held", 0) > 0


@pytest.mark.parametrize("spec", [
    "node=7:reboot@FOLD_DONE:6+0.05",          # just as it starts its swing
    "node=7:reboot@FOLD_DONE:7",               # just after its fold: the brake holds it
    "node=12:reboot@0.02",                     # during the download
    "node=3:reboot@5+0.5,node=9:reboot@12",    # two of them, one long
    "loss=0.2,node=10:reboot@FOLD_DONE:9+0.1",
    "loss=0.1,dup=0.05,node=5:reboot@FOLD_DONE:5,node=6:reboot@FOLD_DONE:5",
])
def test_reboots_are_recovered(spec):
    cls, r = run("strip4", spec, seed=3)
    assert cls == "correct", (r["reason"], r["world_check"])
    assert r["faults"]["reboots"] >= 1


@pytest.mark.parametrize("spec,seed", [
    ("node=9:stuck@FOLD_DONE:8", 1), ("loss=0.3,node=9:stuck@FOLD_DONE:8", 2),
    ("node=9:stuck@2.0", 3), ("rxloss=0.2,dup=0.05,node=9:stuck", 4),
])
def test_stuck_actuator_halts_naming_the_link(spec, seed):
    cls, r = run("strip4", spec, seed=seed)
    assert cls == "halted" and r["culprit"] == 9, r["reason"]
    assert r["reason"].startswith("link 9:") and "stall" in r["reason"]
    assert r["_structure"].laid <= 9


@pytest.mark.parametrize("loss", [0.0, 0.3])
def test_failed_latch_halts_naming_the_link(loss):
    x = Expectation.from_plan(plan_of("strip4"))
    k = [i for i, c in enumerate(x.contacts, start=1) if c][2]
    cls, r = run("strip4", f"loss={loss},node={k}:latch_fail", seed=5)
    assert cls == "halted" and r["culprit"] == k, r["reason"]
    assert "latch" in r["reason"]


@pytest.mark.parametrize("spec,recovered", [
    ("node=8:cut@FOLD_DONE:7+0.3", True),       # back before the host gives up
    ("node=8:busoff@FOLD_DONE:6+0.2", True),
    ("node=8:cut@FOLD_DONE:7", False),          # for good: silent
    ("loss=0.2,node=8:cut@FOLD_DONE:7+30", False),
])
def test_cut_off_links(spec, recovered):
    cls, r = run("strip4", spec, seed=6)
    if recovered:
        assert cls == "correct", r["reason"]
    else:
        assert cls == "halted" and r["culprit"] == 8 and "link 8 is silent" in r["reason"]


def test_lying_boundary_sensor_does_not_change_a_plan_driven_fold():
    # the plan-driven fold does not steer by the boundary sensor: the fold is the plan's
    cls, _ = run("strip4", "node=6:sensor_lie", seed=7)
    assert cls == "correct"


def test_hardware_fault_under_heavy_faults_never_wrong():
    kinds = ["stuck", "latch_fail", "reboot", "cut"]
    x = Expectation.from_plan(plan_of("strip12"))
    latches = [i for i, c in enumerate(x.contacts, start=1) if c]
    for i in range(24):
        kind = kinds[i % 4]
        k = latches[i % len(latches)] if kind == "latch_fail" else 3 + (7 * i) % 44
        ev = f"node={k}:{kind}@FOLD_DONE:{k - 1}" + ("+0.4" if kind == "cut" else "")
        spec = f"loss={0.05 * (i % 7):.2f},dup=0.03,reorder=0.03:2,{ev}"
        cls, r = run("strip12", spec, seed=i)
        assert cls != "wrong", (spec, r["reason"])
        if kind in ("stuck", "latch_fail"):
            assert cls == "halted" and r["culprit"] == k, (spec, r["reason"])


def test_a_late_status_answer_to_an_earlier_request_counts():
    # delays longer than the status timeout: the answer to attempt 1 arrives after attempt 2
    # went out; it used to be dropped (seq mismatch) until the link was declared silent
    from bus.codec import default_codec, plan_crc
    from bus.protocol import ChainKind, Latch, State
    from host_planner.host import HostConfig, HostCore
    from host_planner.host.core import FrameIn, SendFrame, SetTimer, Start, TimerFired
    C = default_codec()
    plan = plan_of("strip2")
    x = Expectation.from_plan(plan)
    core = HostCore(x, HostConfig())
    timers = {}

    def feed(ev):
        out = core.handle(ev)
        for a in out:
            if isinstance(a, SetTimer):
                timers[a.name] = a.at
        return [C.decode(a.arbitration_id, a.data) for a in out if isinstance(a, SendFrame)]

    def frame(t, name, node, **sig):
        return feed(FrameIn(t, *C.encode(name, sig, node)))
    feed(Start(0.0))
    frame(0.0, "CHAIN_REPORT", 9, Kind=int(ChainKind.enumerated), Session=0, Count=9, Crc=0)
    while "plan_tx" in timers:
        feed(TimerFired(timers.pop("plan_tx"), "plan_tx"))
    frame(0.1, "CHAIN_REPORT", 9, Kind=int(ChainKind.plan_ready), Session=1, Count=9,
          Crc=plan_crc(x.turns))
    t = x.node_turn(1)
    frame(0.2, "FOLD_DONE", 1, Session=1, Latch=0, Contact=0, Boundary=0, Angle=0.0, Turn=t,
          Seq=0)
    (req1,) = feed(TimerFired(timers["fold"], "fold"))
    (req2,) = feed(TimerFired(timers["q2"], "q2"))
    assert req1.name == req2.name == "STATUS_REQ" and req1.signals["Seq"] != req2.signals["Seq"]
    c = x.contacts[1]
    out = frame(timers["q2"] - 0.01, "STATUS", 2, State=int(State.folded), Session=1,
                Angle=60.0 * x.node_turn(2), Latch=int(Latch.engaged if c else Latch.open),
                Contact=int(c), Boundary=0, PlanOk=1, Turn=x.node_turn(2),
                Seq=req1.signals["Seq"], FaultCode=0)
    assert core.counters["late_status"] == 1 and 2 in core.reports
    assert [d.name for d in out] == ["FOLD_CMD"] and out[0].node == 3

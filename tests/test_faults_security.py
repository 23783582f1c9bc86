"""Security (docs/security.md): what holds on a CAN bus without authentication.

* links act only on host function codes for their own number (or broadcast) and on their
  predecessor's FOLD_DONE, only for the current session; earlier sessions' plans and commands
  are rejected; replayed chunks of the current session change nothing;
* an ESTOP is always honoured;
* a rogue node on the bus sending forged FOLD_DONE / FOLD_CMD / PLAN_CHUNK / ESTOP frames during
  a fold cannot make the chain fold wrongly without the host noticing: the host halts (it hears
  host frames it did not send; links report frames carrying their own number; reported angles
  and latches are checked against the plan), and the world never differs from the plan with
  ``ok: true``.
"""
import random

import numpy as np
import pytest

from bus.codec import default_codec, plan_crc, plan_frames
from bus.frame import Frame
from bus.protocol import AckReason, FaultCode, Fn, Latch, NmtCommand, State
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation, HostConfig
from link_firmware.events import EngageLatch, HoldActuator, SetActuatorTarget
from link_firmware.firmware import LINK_FUNCTIONS, link_filters
from link_firmware.testing import boot, download, frame, holding, moves, sent

C = default_codec()
PLAN = strip_plan(4)       # 17 links
X = Expectation.from_plan(PLAN)
TURNS = [1, -1, 2, 0, 1, -2, 1]


def classify(r):
    if r["ok"]:
        assert np.allclose(r["vertices"], PLAN.vertices, atol=0.02 * PLAN.link_length)
        return "correct"
    assert r["outcome"] == "halted", r["reason"]          # never folded on a wrong world
    assert r["faults"]["moving_at_end"] == 0              # every link holds still
    return "halted"


def with_rogue(when, frames, delay=0.0):
    """A setup hook: a rogue port on the bus sends ``frames`` (``(name, node, signals)`` or
    raw ``(id, data)``) when the frame ``when`` (an arbitration ID) first goes on the wire."""
    def setup(ctx):
        rogue = ctx.bus.attach("rogue")
        fired = []

        def fire():
            for f in frames:
                if isinstance(f[0], str):
                    name, node, sig = f
                    rogue.send(C.encode(name, sig, node))
                else:
                    rogue.send(Frame(*f))

        def tap(fr):
            if not fired and fr.arbitration_id == when:
                fired.append(1)
                ctx.loop.call_later(delay, fire)
        ctx.bus.add_tap(tap)
    return setup


def fd(k):
    return (int(Fn.FOLD_DONE) << 16) | k


def good_done(k, **over):
    t = X.node_turn(k)
    c = X.contacts[k - 1]
    sig = dict(Session=1, Latch=int(Latch.engaged if c else Latch.open), Contact=int(c),
               Boundary=0, Angle=60.0 * t, Turn=t, Seq=0)
    sig.update(over)
    return ("FOLD_DONE", k, sig)


# --------------------------------------------------------------------------------------------
# a rogue node during a fold
# --------------------------------------------------------------------------------------------
def test_forged_fold_done_of_the_moving_link_is_reported_by_that_link():
    # link 8 is swinging; the rogue claims it is done (with the plan's values) so that link 9
    # starts early: link 8 hears a FOLD_DONE with its own number and reports it
    r = simulate(PLAN, setup=with_rogue(fd(7), [good_done(8)], delay=0.3))
    assert classify(r) == "halted" and r["culprit"] == 8
    assert "link 8: another node sends FOLD_DONE frames with its ID" in r["reason"]


def test_forged_fold_done_with_a_wrong_angle():
    r = simulate(PLAN, setup=with_rogue(fd(7), [good_done(8, Angle=0.0, Turn=0)], delay=0.3))
    assert classify(r) == "halted" and r["culprit"] == 8


@pytest.mark.parametrize("name,node,sig", [
    ("FOLD_CMD", 9, dict(Session=1, Flags=0, Seq=77, Turn=-X.node_turn(9))),  # a wrong turn
    ("FOLD_CMD", 12, dict(Session=1, Flags=0, Seq=1, Turn=X.node_turn(12))),  # out of order
    ("PLAN_CHUNK", 0, None),                                          # a chunk of another plan
    ("PLAN_BEGIN", 0, dict(Session=2, NTurns=16, Crc=1234)),          # a newer session
    ("ESTOP", 0, dict(Reason=0, Session=0, Culprit=0)),
    ("NMT", 0, dict(Command=int(NmtCommand.reset), Session=0, Param=0, Param2=0)),
    ("STATUS_REQ", 3, dict(Session=1, Seq=5)),
])
def test_forged_host_frames_halt_the_fold(name, node, sig):
    if name == "PLAN_CHUNK":
        f = plan_frames([2] * 16, 1)[1]
        frames = [(f.arbitration_id, f.data)]
    else:
        frames = [(name, node, sig)]
    r = simulate(PLAN, setup=with_rogue(fd(7), frames, delay=0.1))
    assert classify(r) == "halted"
    assert r["host"]["counters"]["forged_host_frames"] >= 1
    assert "this host did not send" in r["reason"] and name in r["reason"]


# the second layer: a host that does not halt on foreign host frames still never ends with a
# structure different from the plan and ok
LAYER2 = [
    [("FOLD_CMD", 9, dict(Session=1, Flags=0, Seq=77, Turn=-X.node_turn(9)))],  # wrong turn
    [("FOLD_CMD", 8, dict(Session=1, Flags=0, Seq=77, Turn=0))],      # busy: nack, no effect
    [("FOLD_CMD", 12, dict(Session=1, Flags=0, Seq=9, Turn=X.node_turn(12)))],
    [("ESTOP", 0, dict(Reason=0, Session=0, Culprit=0))],
    [(f.arbitration_id, f.data) for f in plan_frames([1] * 16, 2)],   # a whole newer plan
    [(f.arbitration_id, f.data) for f in plan_frames([1] * 16, 1)[1:2]],  # a wrong chunk
    [("NMT", 0, dict(Command=int(NmtCommand.start), Session=1, Param=0, Param2=0))],
]


@pytest.mark.parametrize("i,want", list(enumerate(["halted", "correct", "halted", "halted",
                                                    "halted", "correct", "correct"])))
def test_without_the_host_frame_check_the_plan_checks_still_catch_it(i, want):
    # 0: link 9 folds the wrong way when commanded: its FOLD_DONE is a deviation; 1: busy link,
    # refused; 2: out of order, link 12 cannot swing from the spool; 3: links estopped; 4: a
    # newer plan replaces the held one, the host's commands of session 1 are refused as stale;
    # 5: a wrong chunk of the held session is ignored; 6: a repeated start changes nothing
    cfg = HostConfig(halt_on_foreign_host_frames=False)
    r = simulate(PLAN, config=cfg, setup=with_rogue(fd(7), LAYER2[i], delay=0.1))
    assert classify(r) == want, r["reason"]
    assert r["host"]["counters"]["forged_host_frames"] >= 1


def test_replayed_earlier_session_is_rejected_and_the_fold_goes_on():
    # the chain held a plan of session 2 (older than the host's 3); it is replayed mid-fold
    old = plan_frames([-1] * 16, 2)
    cfg = HostConfig(session=3, halt_on_foreign_host_frames=False)

    def setup(ctx):
        with_rogue(fd(6), [(f.arbitration_id, f.data) for f in old], delay=0.05)(ctx)
    r = simulate(PLAN, config=cfg, setup=setup)
    assert classify(r) == "correct", r["reason"]


def test_rogue_spam_with_losses_never_folds_wrong():
    rng = random.Random(5)
    outcomes = set()
    for i in range(12):
        frames = []
        for _ in range(6):
            kind = rng.choice(["FOLD_DONE", "FOLD_CMD", "PLAN_CHUNK", "ESTOP", "STATUS"])
            k = rng.randint(1, 17)
            if kind == "FOLD_DONE":
                frames.append(good_done(k, Angle=rng.choice([0.0, 60.0 * X.node_turn(k)])))
            elif kind == "FOLD_CMD":
                frames.append(("FOLD_CMD", k, dict(Session=rng.choice([1, 2]), Flags=0,
                                                   Seq=rng.randint(0, 255),
                                                   Turn=rng.randint(-2, 2))))
            elif kind == "PLAN_CHUNK":
                f = plan_frames([rng.randint(-2, 2) for _ in range(16)], rng.choice([1, 2]))[1]
                frames.append((f.arbitration_id, f.data))
            elif kind == "ESTOP":
                frames.append(("ESTOP", 0, dict(Reason=6, Session=0, Culprit=0)))
            else:
                frames.append(("STATUS", k, dict(State=int(State.folded), Session=1,
                                                 Angle=60.0 * X.node_turn(k), Latch=0, Contact=0,
                                                 Boundary=0, PlanOk=1, Turn=X.node_turn(k),
                                                 Seq=rng.randint(0, 255), FaultCode=0)))
        cfg = HostConfig(halt_on_foreign_host_frames=bool(i % 2))
        r = simulate(PLAN, seed=i, faults=f"loss={0.05 * (i % 4)}", config=cfg,
                     setup=with_rogue(fd(rng.randint(1, 15)), frames, delay=rng.random()))
        outcomes.add(classify(r))
    assert "halted" in outcomes


def test_host_echo_of_its_own_frames_is_not_forgery():
    # loopback interfaces hand the host its own frames back: not a rogue
    from host_planner.host.core import FrameIn, HostCore, SendFrame, Start
    core = HostCore(X, HostConfig())
    out = core.handle(Start(0.0))
    nmt = [a for a in out if isinstance(a, SendFrame)][0]
    assert core.handle(FrameIn(0.001, nmt.arbitration_id, nmt.data)) == []
    assert core.counters["host_frames_echoed"] == 1 and core.outcome is None
    arb, data = C.encode("FOLD_CMD", dict(Session=1, Flags=0, Seq=3, Turn=1), 4)
    out = core.handle(FrameIn(0.002, arb, data))
    assert core.counters["forged_host_frames"] == 1
    assert [C.decode(a.arbitration_id, a.data).name for a in out
            if isinstance(a, SendFrame)] == ["ESTOP"]


# --------------------------------------------------------------------------------------------
# firmware: host IDs, sessions, replays, ESTOP
# --------------------------------------------------------------------------------------------
def test_links_listen_to_their_own_link_ids_and_report_forgeries():
    f = link_filters(7)
    for fn in LINK_FUNCTIONS:
        assert ((int(fn) << 16) | 7, 0x1FFFFFFF) in f
    fw, _ = holding(3, TURNS)
    for fn_name in ("STATUS", "ACK", "BOOTUP", "HEARTBEAT", "FOLD_DONE"):
        spec = C.by_name[fn_name]
        out = fw.handle(frame(fn_name, 3, **{s.name: min(s.allowed) if s.allowed else 0
                                             for s in spec.sigs}))
        assert not moves(out) and fw.state == State.holding_plan
    em = [d for d in sent(out) if d.name == "EMCY"]
    assert fw.counters["own_id_conflict"] == 5 and fw.counters["own_id_reported"] == 4
    assert em == []  # at most 4 reports: a forger cannot make the link flood the bus
    fw, _ = holding(3, TURNS)
    (d,) = sent(fw.handle(frame("STATUS", 3, State=8, Session=1, Angle=0.0, Latch=0, Contact=0,
                                Boundary=0, PlanOk=1, Turn=0, Seq=0, FaultCode=0)))
    assert d.name == "EMCY" and d.signals["FaultCode"] == FaultCode.bus_error
    assert d.signals["Detail"] == Fn.STATUS


def test_links_ignore_link_frames_and_other_nodes_commands():
    fw, _ = holding(3, TURNS)
    for k in (1, 4, 9, 0xFFFF):
        for fn_name in ("FOLD_CMD", "PROBE_CMD"):
            out = fw.handle(frame(fn_name, k, Session=1, Flags=0, Seq=1, Turn=1))
            assert not moves(out) and not sent(out)
        assert not moves(fw.handle(frame("FOLD_DONE", k, Session=1, Latch=0, Contact=0,
                                         Boundary=0, Angle=60.0, Turn=1, Seq=0)))
    assert fw.state == State.holding_plan


def test_commands_of_an_earlier_session_are_rejected():
    fw, _ = holding(3, TURNS, session=5)
    for sess, why in ((4, AckReason.stale_session), (1, AckReason.stale_session),
                      (6, AckReason.bad_session), (0, AckReason.stale_session)):
        out = fw.handle(frame("FOLD_CMD", 3, Session=sess, Flags=0, Seq=sess + 10, Turn=1))
        (a,) = sent(out)
        assert not moves(out) and a.name == "ACK" and a.signals["Reason"] == why, sess
    # NMT start of another session does not arm it; FOLD_DONE of the old session does nothing
    fw.handle(frame("NMT", 0, Command=int(NmtCommand.start), Session=4, Param=0, Param2=0))
    assert fw.state == State.holding_plan
    assert not moves(fw.handle(frame("FOLD_DONE", 2, Session=4, Latch=0, Contact=0, Boundary=0,
                                     Angle=0.0, Turn=0, Seq=0)))


def test_stale_and_replayed_plans_are_rejected():
    fw, _ = holding(3, TURNS, session=5)
    crc = fw.plan_crc
    # an earlier session's whole download: nacked stale_session, the plan held is kept
    out = download(fw, [2] * 7, session=3)
    assert any(d.name == "ACK" and d.signals["Reason"] == AckReason.stale_session
               for d in sent(out))
    assert fw.session == 5 and fw.plan_crc == crc and fw.own_turn == TURNS[1]
    # replayed chunks and ends of the current session: nothing changes, no frames
    out = download(fw, TURNS, session=5)
    assert not sent(out) and fw.plan_crc == crc and fw.state == State.holding_plan
    # a forged chunk of the current session with other turns: ignored while the plan is held
    f = plan_frames([-2] * 7, 5)[1]
    from link_firmware.events import FrameReceived
    out = fw.handle(FrameReceived(f.arbitration_id, f.data))
    assert not sent(out) and fw.own_turn == TURNS[1] and fw.plan_crc == crc
    # a newer session with a bad CRC never replaces the plan held
    pf = plan_frames([-2] * 7, 6)
    out = fw.handle(FrameReceived(*C.encode("PLAN_BEGIN", dict(Session=6, NTurns=7,
                                                               Crc=plan_crc(TURNS)), 0)))
    for fr in pf[1:-1]:
        out += fw.handle(FrameReceived(fr.arbitration_id, fr.data))
    from link_firmware.events import TimerExpired
    out += fw.handle(TimerExpired("nack"))  # plan nacks wait for the link's slot
    assert any(d.name == "ACK" and d.signals["Reason"] == AckReason.bad_crc for d in sent(out))
    assert fw.session == 5 and fw.own_turn == TURNS[1] and fw.plan_crc == crc


@pytest.mark.parametrize("setup", ["idle", "holding", "moving", "latching", "folded", "fault",
                                   "probing", "unnumbered"])
def test_estop_is_always_honoured(setup):
    if setup == "unnumbered":
        fw, _ = boot(None)
    elif setup == "idle":
        fw, _ = boot(3)
    else:
        fw, _ = holding(3, TURNS)
        fw.handle(frame("NMT", 0, Command=int(NmtCommand.start), Session=1, Param=0, Param2=0))
        if setup != "holding":
            fw.handle(frame("FOLD_DONE", 2, Session=1, Latch=0, Contact=0, Boundary=0,
                            Angle=0.0, Turn=0, Seq=0))
        if setup in ("latching", "folded", "fault"):
            from link_firmware.events import ActuatorArrived, ActuatorSettled, LatchContact
            fw.handle(ActuatorArrived(-60.0))
            if setup == "latching":
                fw.handle(LatchContact(True))
            fw.handle(ActuatorSettled(-60.0))
            if setup == "fault":
                from link_firmware.events import TimerExpired
                fw.handle(LatchContact(True))
                fw.state = State.latching
                fw.handle(TimerExpired("latch"))
        if setup == "probing":
            fw, _ = holding(3, TURNS)
            fw.handle(frame("PROBE_CMD", 3, Session=1, Flags=1, Seq=4, Turn=1))
    for sess in (0, 1, 9):
        out = fw.handle(frame("ESTOP", 0, Reason=0, Session=sess, Culprit=0))
        assert any(isinstance(a, HoldActuator) for a in out)
        assert not moves(out) and not any(isinstance(a, EngageLatch) for a in out)
    if setup != "unnumbered":
        assert fw.state == State.estopped
    # nothing moves it afterwards but a clear or a reset
    out = fw.handle(frame("FOLD_CMD", 3, Session=1, Flags=0, Seq=200, Turn=1))
    out += fw.handle(frame("FOLD_DONE", 2, Session=1, Latch=0, Contact=0, Boundary=0,
                           Angle=0.0, Turn=0, Seq=0))
    assert not any(isinstance(a, SetActuatorTarget) for a in out)

"""The online host's sans-IO core, driven by hand: frames and timer expiries in, actions out.

The walk is scripted (questions and an end, as :class:`host_planner.online.OnlineFolder`
hands them out), so every frame the core sends can be asserted exactly.
"""
import pytest

from bus.protocol import (
    FLAG_PROBE_AIM,
    FLAG_PROBE_HOLD,
    AckReason,
    ChainKind,
    EstopReason,
    FaultCode,
    Fn,
    Latch,
    State,
)
from host_planner.fold import FoldError
from host_planner.host.online import OnlineHostConfig, OnlineHostCore
from host_planner.host.timing import fold_time
from host_planner.lattice import LatticeFrame, direction, turn_code
from host_planner.online import Base, NeedMembership, OnlineResult, fresh_chain, station_aims
from link_spec import LinkParams
from support.host_driver import CoreDriver

FRAME = LatticeFrame(1.0)
CHAIN = fresh_chain(0, 0, 2)   # one strip of 3 rows: 14 vertices, 13 links
M = LinkParams()


def turns_and_contacts(chain):
    """Per node k (1-based): the turn it folds to and whether its tip lands on p(j), j<=k-2."""
    out = []
    for k in range(1, len(chain)):
        t = 0 if k == 1 else turn_code(direction(chain[k - 2], chain[k - 1]),
                                       direction(chain[k - 1], chain[k]))
        out.append((t, chain[k] in chain[:k - 1]))
    return out


def question(c, j, chain):
    q = NeedMembership(c, j)
    q.chain = list(chain)
    return q


class ScriptedWalk:
    def __init__(self, *steps):
        self.steps = list(steps)
        self.answers = []

    def step(self):
        s = self.steps.pop(0)
        if isinstance(s, FoldError):
            raise s
        return s

    def answer(self, c, j, inside, at=None):
        self.answers.append((c, j, inside, at))


class Driver(CoreDriver):
    def __init__(self, walk, **cfg):
        super().__init__(OnlineHostCore(Base(0.0, 0.0), 1.0, OnlineHostConfig(**cfg), walk=walk))

    def halted(self, estop):
        """After the first ESTOP of a halt: the second 20 ms later, then the outcome."""
        assert estop.name == "ESTOP" and self.outcome is None
        again = only(self.fire("estop"), "ESTOP")
        assert again.signals == estop.signals and self.outcome.outcome == "halted"
        return self.outcome

    def powered_on(self, count=20):
        return self.frame("CHAIN_REPORT", count, Kind=int(ChainKind.enumerated), Session=0,
                          Count=count, Crc=0)

    def fold_done(self, cmd, angle=None, latch=None, contact=None):
        """The link's answer to FOLD_CMD ``cmd`` (a decoded frame): as commanded unless told."""
        k, t = cmd.node, cmd.signals["Turn"]
        c = turns_and_contacts(CHAIN)[k - 1][1] if contact is None else contact
        return self.frame("FOLD_DONE", k, Session=1, Seq=cmd.signals["Seq"], Turn=t,
                          Angle=60.0 * t if angle is None else angle, Contact=int(c),
                          Latch=int(Latch.engaged if (c if latch is None else latch)
                                    else Latch.open), Boundary=0)


def only(frames, name=None):
    assert len(frames) == 1, frames
    if name is not None:
        assert frames[0].name == name, frames[0]
    return frames[0]


def fold_until_probe(d, first):
    """Answer every FOLD_CMD as commanded, from ``first``; return the first other frame (None:
    nothing more was sent)."""
    f = first
    while f is not None and f.name == "FOLD_CMD":
        out = d.fold_done(f)
        f = only(out) if out else None
    return f


# --------------------------------------------------------------------------------------------
def test_start_folds_link_1_with_an_acknowledged_command_and_its_deadline():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN[:3], [], {})))
    assert d.powered_on() == []
    f = only(d.start(), "FOLD_CMD")
    assert (f.node, f.signals["Turn"], f.signals["Seq"], f.signals["Session"],
            f.signals["Flags"]) == (1, 0, 1, 1, 0)
    assert d.timers["cmd"] == pytest.approx(1.5 * fold_time(0, False, M) + 0.1)


def test_a_whole_fold_questions_probes_and_answers():
    walk = ScriptedWalk(question(3, 1, CHAIN[:5]), OnlineResult(CHAIN, ["climb"] * 13, {}))
    d = Driver(walk, lazy=False)   # sense from the last vertex handed out: p4, node 5 probes
    d.powered_on()
    p = fold_until_probe(d, only(d.start()))
    assert d.core.folded == 5
    aims = station_aims(FRAME, CHAIN[:5], 4, 3, 1)
    assert sorted(a.feature for a in aims) == [0, 1, 2]
    assert [a.station for a in aims] == sorted(a.station for a in aims)  # nearest first
    seen = []
    held = 0.0                          # link 5 starts straight; each probe holds its aim
    for i, a in enumerate(aims):
        assert p.name == "PROBE_CMD" and p.node == 5
        s = p.signals
        assert s["Flags"] == FLAG_PROBE_AIM | FLAG_PROBE_HOLD
        assert s["Turn"] == max(-2, min(2, round(a.aim_deg / 60)))
        assert s["Aim"] == pytest.approx(round(a.aim_deg, 2), abs=0.006)
        assert s["Station"] == pytest.approx(round(a.station, 4), abs=6e-5)
        swing = M.actuator.move_time(round(a.aim_deg, 2) - held)  # one way, from the last aim
        assert d.timers["cmd"] == pytest.approx(
            d.t + 1.5 * (swing + M.sensor.read_time_s) + 0.1)  # read on arrival
        held = round(a.aim_deg, 2)
        seen.append(a.feature)
        inside = i == 1                 # the second-nearest feature point is inside
        out = d.frame("PROBE_RESULT", 5, Session=1, Seq=s["Seq"], Outcome=0, Contact=0,
                      Boundary=int(inside), Angle=s["Aim"], Turn=s["Turn"])
        if inside:
            break
        p = only(out)
    # in at the first point inside: the third is never probed; the answer is dated: 5 laid
    assert seen == [a.feature for a in aims[:2]]
    assert walk.answers == [(3, 1, True, 5)]
    f = only(out, "FOLD_CMD")
    assert f.node == 5  # its fold starts where its last probe held it: the deadline says so
    t5, c5 = turns_and_contacts(CHAIN)[4]
    assert d.timers["cmd"] == pytest.approx(d.t + 1.5 * fold_time(t5, c5, M, held) + 0.1)
    assert fold_time(t5, c5, M, held) != fold_time(t5, c5, M)
    assert fold_until_probe(d, f) is None
    # "folded" once the bus has stayed quiet of contradictions for 16 frame times
    assert d.outcome is None and d.timers["settle"] == pytest.approx(d.t + 16 * 160e-6)
    assert d.fire("settle") == []
    assert d.outcome.ok and d.outcome.reason == "13 links folded online, 2 probes"
    assert d.core.result.chain == CHAIN and d.core.folded == 14


def _ack(d, cmd, result=0, reason=0):
    return d.frame("ACK", cmd.node, Function=int(Fn[cmd.name]), Result=result, Session=1,
                   Seq=cmd.signals["Seq"], Reason=reason, Detail=0)


def _result(d, cmd, inside=False):
    s = cmd.signals
    return d.frame("PROBE_RESULT", cmd.node, Session=1, Seq=s["Seq"], Outcome=0, Contact=0,
                   Boundary=int(inside), Angle=s["Aim"], Turn=s["Turn"])


def _fold_to_the_sensing_vertex(d):
    """Fold links 1..4 (each acknowledged); the ACK of FOLD_CMD 4 brings the pre-swing."""
    f = only(d.start(), "FOLD_CMD")
    while f.node < 4:
        assert _ack(d, f) == []             # no pre-swing: link f+1 does not probe next
        f = only(d.fold_done(f), "FOLD_CMD")
    pre = only(_ack(d, f), "PROBE_CMD")     # link 4 moves: link 5 swings to its first aim
    return f, pre


@pytest.mark.parametrize("order", ["swung first", "fold first", "lost"])
def test_the_probing_link_swings_to_its_first_aim_while_the_fold_before_it_moves(order):
    """PROBE_CMD (hold) to link 5 when FOLD_CMD 4 is acknowledged; its reading is not used.
    The probe proper (another seq, same aim) then only reads: its deadline is a read's. It
    waits for the pre-swing's answer (timer "pre"); without one it is timed from straight."""
    walk = ScriptedWalk(question(3, 1, CHAIN[:5]), OnlineResult(CHAIN, ["climb"] * 13, {}))
    d = Driver(walk, lazy=False)
    d.powered_on()
    f4, pre = _fold_to_the_sensing_vertex(d)
    a = station_aims(FRAME, CHAIN[:5], 4, 3, 1)[0]
    assert pre.node == 5 and pre.signals["Flags"] == FLAG_PROBE_AIM | FLAG_PROBE_HOLD
    assert pre.signals["Aim"] == pytest.approx(round(a.aim_deg, 2), abs=0.006)
    assert pre.signals["Seq"] == f4.signals["Seq"] + 1 and d.core.counters["pre_swings"] == 1
    assert _ack(d, pre) == []
    assert _ack(d, f4) == [] and d.core.counters["pre_swings"] == 1  # a repeated ACK: once
    if order == "swung first":
        assert _result(d, pre, inside=True) == []   # too early to mean anything: not an answer
        probe = only(d.fold_done(f4), "PROBE_CMD")
    else:
        assert d.fold_done(f4) == [] and "pre" in d.timers and "cmd" not in d.timers
        probe = only(_result(d, pre) if order == "fold first" else d.fire("pre"), "PROBE_CMD")
        assert "pre" not in d.timers
    assert walk.answers == [] and d.core.probe_log == []
    assert probe.node == 5 and probe.signals["Seq"] == pre.signals["Seq"] + 1
    assert (probe.signals["Aim"], probe.signals["Station"]) == \
        (pre.signals["Aim"], pre.signals["Station"])
    swing = 0.0 if order != "lost" else M.actuator.move_time(probe.signals["Aim"])
    assert d.timers["cmd"] == pytest.approx(d.t + 1.5 * (swing + M.sensor.read_time_s) + 0.1)
    assert d.core.counters["pre_swung_probes"] == (order != "lost")
    assert d.core.counters["pre_swing_lost"] == (order == "lost")
    _result(d, probe, inside=True)
    assert walk.answers == [(3, 1, True, 5)]


def test_a_refused_pre_swing_does_not_halt_the_probe_does():
    walk = ScriptedWalk(question(3, 1, CHAIN[:5]), OnlineResult(CHAIN, ["climb"] * 13, {}))
    d = Driver(walk, lazy=False)
    d.powered_on()
    f4, pre = _fold_to_the_sensing_vertex(d)
    assert _ack(d, pre, result=1, reason=int(AckReason.bad_state)) == []
    assert d.core.counters["pre_swing_refused"] == 1 and d.outcome is None
    probe = only(d.fold_done(f4), "PROBE_CMD")   # no wait: timed from straight
    assert d.timers["cmd"] == pytest.approx(
        d.t + 1.5 * (M.actuator.move_time(probe.signals["Aim"]) + M.sensor.read_time_s) + 0.1)
    (est,) = _ack(d, probe, result=1, reason=int(AckReason.bad_state))
    assert d.halted(est).reason == f"link 5 refused PROBE_CMD (nack reason " \
                                   f"{int(AckReason.bad_state)})"


def test_no_pre_swing_when_told_not_to():
    walk = ScriptedWalk(question(3, 1, CHAIN[:5]), OnlineResult(CHAIN, ["climb"] * 13, {}))
    d = Driver(walk, lazy=False, pre_swing=False)
    d.powered_on()
    f = only(d.start(), "FOLD_CMD")
    while f.name == "FOLD_CMD":
        assert _ack(d, f) == []
        f = only(d.fold_done(f))
    assert f.name == "PROBE_CMD" and d.core.counters["pre_swings"] == 0


def test_every_fold_done_is_checked_against_the_chain():
    # link 3 lays p3 = p0: it must latch; link 2 turns +2
    tc = turns_and_contacts(CHAIN)
    assert tc[1] == (2, False) and tc[2][1]
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    f = only(d.fold_done(only(d.start())))
    (est,) = d.fold_done(f, angle=0.0)
    assert est.name == "ESTOP" and est.signals["Culprit"] == 2
    assert est.signals["Reason"] == EstopReason.host_abort
    oc = d.halted(est)
    assert oc.reason == "link 2 folded to 0.0 deg, not 120" and oc.culprit == 2
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    f = only(d.fold_done(only(d.fold_done(only(d.start())))))
    (est,) = d.fold_done(f, latch=False)
    oc = d.halted(est)
    assert oc.culprit == 3 and oc.reason == "link 3: latch not engaged, the walk expects a contact"


def test_a_lost_answer_is_asked_again_with_the_same_seq_never_guessed():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})), retries=3)
    d.powered_on()
    first = only(d.start())
    for i in range(3):
        again = only(d.fire("cmd"))
        assert again == first, i                     # the same frame: same seq, same turn
    assert d.core.counters["retries_FOLD_CMD"] == 3
    (est,) = d.fire("cmd")
    assert est.signals["Culprit"] == 1
    assert d.halted(est).reason == "link 1 did not answer FOLD_CMD after 3 retries"


def test_resends_back_off_to_outlast_a_burst():
    # each resend waits 1.5x longer than the one before, at most 4 s more than the first
    # deadline, so that a burst of lost frames or a link cut off for a while is outlasted
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})), retries=12)
    d.powered_on()
    d.start()
    base = d.timers["cmd"] - d.t  # the command's own deadline
    assert base == pytest.approx(1.5 * fold_time(0, CHAIN[1] in CHAIN[:0], M) + 0.1, rel=0.2)
    waits = []
    for _ in range(12):
        only(d.fire("cmd"), "FOLD_CMD")
        waits.append(d.timers["cmd"] - d.t)
    want = [base + min(4.0, base * (1.5 ** n - 1.0)) for n in range(1, 13)]
    assert waits == pytest.approx(want)
    assert waits[0] > base and waits[-1] == pytest.approx(base + 4.0)


def test_busy_is_asked_again_and_answers_during_the_wait_are_not_taken():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    first = only(d.start())
    assert d.frame("ACK", 1, Function=int(Fn.FOLD_CMD), Result=1, Session=1,
                   Seq=first.signals["Seq"], Reason=int(AckReason.busy), Detail=0) == []
    assert "cmd" not in d.timers and d.timers["busy"] == pytest.approx(0.05)
    assert d.fold_done(first) == [] and d.core.folded == 1   # not waiting for it now
    assert only(d.fire("busy")) == first
    assert only(d.fold_done(first)).node == 2 and d.core.folded == 2


def test_a_refusal_halts_naming_the_link():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    first = only(d.start())
    (est,) = d.frame("ACK", 1, Function=int(Fn.FOLD_CMD), Result=1, Session=1,
                     Seq=first.signals["Seq"], Reason=int(AckReason.bad_state), Detail=0)
    oc = d.halted(est)
    assert oc.culprit == 1
    assert oc.reason == f"link 1 refused FOLD_CMD (nack reason {int(AckReason.bad_state)})"


def test_repeats_of_an_answer_do_nothing_and_a_differing_repeat_halts():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    first = only(d.start())
    second = only(d.fold_done(first))
    assert d.fold_done(first) == [] and d.core.folded == 2   # a duplicate: nothing
    (est,) = d.fold_done(first, angle=30.0)
    assert d.halted(est).reason == ("link 1 reported its fold again, differently (angle "
                                    "0.00 -> 30.00 deg, latch open -> open)")
    assert second.node == 2


@pytest.mark.parametrize("node,seq_off,fn", [(2, 0, "FOLD_DONE"), (1, 1, "FOLD_DONE"),
                                              (1, 1, "PROBE_RESULT"), (3, 0, "ACK")])
def test_a_link_answering_a_command_this_host_never_sent_halts(node, seq_off, fn):
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    seq = only(d.start()).signals["Seq"] + seq_off
    sig = dict(FOLD_DONE=dict(Session=1, Seq=seq, Turn=0, Angle=0.0, Contact=0, Latch=0,
                              Boundary=0),
               PROBE_RESULT=dict(Session=1, Seq=seq, Outcome=0, Contact=0, Boundary=0,
                                 Angle=60.0, Turn=1),
               ACK=dict(Function=int(Fn.PROBE_CMD), Result=0, Session=1, Seq=seq, Reason=0,
                        Detail=0))[fn]
    (est,) = d.frame(fn, node, **sig)
    oc = d.halted(est)
    assert oc.culprit == node and oc.cause == "forged" and "never" in oc.reason
    assert d.core.counters["foreign_motion"] == 1


def test_an_authenticator_this_host_did_not_send_is_a_foreign_host_frame():
    # AUTH frames are the host's (its bus adapter adds them, bus.secoc, and keeps their
    # echoes from the core): one heard comes from another sender, as the offline host says
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    only(d.start())
    (est,) = d.frame("AUTH", 4, Kind=2, Fv=7, Mac=0xDEADBEEF)
    oc = d.halted(est)
    assert oc.cause == "forged" and oc.culprit == 4
    assert "a frame this host did not send is on the bus: AUTH to link 4 (Kind=2, Fv=7, " \
           "Mac=3735928559)" in oc.reason
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})), halt_on_foreign_host_frames=False)
    d.powered_on()
    only(d.start())
    assert d.frame("AUTH", 0, Kind=1, Fv=3, Mac=1) == [] and d.outcome is None
    assert d.core.counters["forged_host_frames"] == 1 and d.core.guard.tainted


def test_a_tainted_fold_whose_link_stays_silent_through_the_sweep_halts_naming_it():
    cfg = OnlineHostConfig(halt_on_foreign_host_frames=False)
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})), halt_on_foreign_host_frames=False)
    d.powered_on()
    first = only(d.start())
    assert d.frame("AUTH", 0, Kind=1, Fv=3, Mac=1) == []   # foreign: the fold is tainted
    assert fold_until_probe(d, first) is None
    req = only(d.fire("settle"), "STATUS_REQ")
    assert (req.node, d.core.phase) == (0, "verify")
    for k, (t, c) in enumerate(turns_and_contacts(CHAIN), 1):
        if k != 6:
            assert d.frame("STATUS", k, State=int(State.folded), Session=1, Angle=60.0 * t,
                           Latch=int(Latch.engaged if c else Latch.open), Contact=int(c),
                           Boundary=0, PlanOk=1, Turn=t, Seq=req.signals["Seq"],
                           FaultCode=0) == []
    for _ in range(cfg.status_retries):
        assert [(f.name, f.node) for f in d.fire("verify")] == [("STATUS_REQ", 6)]
    (est,) = d.fire("verify")
    assert (est.signals["Culprit"], est.signals["Reason"]) == (6, EstopReason.host_abort)
    oc = d.halted(est)
    assert (oc.cause, oc.culprit) == ("silent", 6)
    assert oc.reason.startswith(f"link 6 is silent: no answer to {cfg.status_retries + 1} "
                                f"status requests after the fold (1 links did not answer)")


def test_a_fault_report_halts_with_a_link_fault_estop():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on()
    only(d.start())
    (est,) = d.frame("EMCY", 1, FaultCode=int(FaultCode.stall), Session=1, State=9, Detail=0,
                     Angle=12.0)
    assert est.signals["Reason"] == EstopReason.link_fault and est.signals["Culprit"] == 1
    assert d.halted(est).reason == "link 1 reported a fault: stall"
    # after the halt a link that still reports motion missed the ESTOP: it gets another
    again = d.frame("FOLD_DONE", 1, Session=1, Seq=1, Turn=0, Angle=0.0, Contact=0, Latch=0,
                    Boundary=0)
    assert only(again, "ESTOP").signals == est.signals
    assert d.powered_on() == []   # anything else: nothing


def test_enumeration_when_the_power_on_report_was_missed():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN[:2], [], {})), retries=2)
    assert d.start() == [] and d.timers["enum"] == pytest.approx(0.5)
    nmt = only(d.fire("enum"), "NMT")
    assert (nmt.signals["Command"], nmt.signals["Param"]) == (4, 1)
    f = only(d.powered_on(), "FOLD_CMD")
    assert f.node == 1 and "enum" not in d.timers
    d = Driver(ScriptedWalk(), retries=2)
    d.start()
    assert only(d.fire("enum")).name == only(d.fire("enum")).name == "NMT"
    (est,) = d.fire("enum")
    assert d.halted(est).reason == "the chain did not report its length"


def test_a_chain_shorter_than_the_walk_halts_before_it_moves_saying_how_many_more():
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})))
    d.powered_on(count=2)
    (est,) = d.start()  # nothing folded: the chain cannot hold what the walk planned
    oc = d.halted(est)
    assert oc.reason == ("the chain has only 2 links: the walk needs at least 13 (11 more) to "
                         "fold what it planned, and likely more after that")
    assert oc.cause == "chain_short" and d.core.folded == 1


def test_a_probe_beyond_the_last_link_halts_before_it():
    # the question is sensed from vertex 4 (A(1), within l of every feature point of (0, 1)):
    # the 4 links planned fit, but the free link to probe with would be link 5
    d = Driver(ScriptedWalk(question(0, 1, CHAIN[:5])))
    d.powered_on(count=4)
    (est,) = d.start()
    assert d.halted(est).reason == ("the chain has only 4 links: the walk needs at least 5 (1 "
                                    "more) to probe component (0, 1) with link 5, and likely "
                                    "more after that")


def test_a_failing_walk_halts():
    d = Driver(ScriptedWalk(FoldError("climbed too far")))
    d.powered_on()
    (est,) = d.start()
    assert est.signals["Culprit"] == 0
    assert d.halted(est).reason == "the walk: climbed too far"

"""The host's sans-IO core, driven by hand: frames and timer expiries in, actions out."""
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus.codec import plan_crc
from bus.protocol import AckReason, ChainKind, EstopReason, FaultCode, Fn, Latch, NmtCommand, State
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation, HostConfig, HostCore
from host_planner.host.core import FrameIn
from support.host_driver import CoreDriver

PLAN = strip_plan(2)          # 9 links
X = Expectation.from_plan(PLAN)
N = X.n_links


class Driver(CoreDriver):
    def __init__(self, config=None, expect=X):
        super().__init__(HostCore(expect, config or HostConfig()))

    def names(self, frames):
        return [d.name for d in frames]

    # -- whole phases -------------------------------------------------------------------
    def to_fold(self):
        self.start()
        self.frame("CHAIN_REPORT", N, Kind=int(ChainKind.enumerated), Session=0, Count=N, Crc=0)
        while "plan_tx" in self.timers:
            self.fire("plan_tx")
        return self.frame("CHAIN_REPORT", N, Kind=int(ChainKind.plan_ready), Session=1,
                          Count=N, Crc=plan_crc(X.turns))

    def done(self, k, angle=None, latch=None, contact=None, seq=0, session=1, turn=None):
        t = X.node_turn(k) if turn is None else turn
        c = X.contacts[k - 1]
        return self.frame("FOLD_DONE", k, Session=session,
                          Latch=int(Latch.engaged if c else Latch.open) if latch is None else latch,
                          Contact=int(c) if contact is None else contact, Boundary=0,
                          Angle=60.0 * t if angle is None else angle, Turn=t, Seq=seq)


def test_enumerate_then_download_then_start():
    d = Driver()
    out = d.start()
    assert d.names(out) == ["NMT"] and out[0].signals["Command"] == NmtCommand.enumerate
    assert "enum" in d.timers
    out = d.frame("CHAIN_REPORT", N, Kind=int(ChainKind.enumerated), Session=0, Count=N, Crc=0)
    assert d.names(out) == ["PLAN_BEGIN", "PLAN_CHUNK", "PLAN_END"]
    assert out[0].signals["NTurns"] == N - 1 and out[0].signals["Crc"] == plan_crc(X.turns)
    # a plan-ready of another CRC is not ours
    assert d.frame("CHAIN_REPORT", N, Kind=int(ChainKind.plan_ready), Session=1, Count=N,
                   Crc=123) == []
    out = d.frame("CHAIN_REPORT", N, Kind=int(ChainKind.plan_ready), Session=1, Count=N,
                  Crc=plan_crc(X.turns))
    assert d.names(out) == ["NMT"] and out[0].signals["Command"] == NmtCommand.start
    assert d.core.phase == "fold" and "fold" in d.timers


def test_enumeration_retried_then_probes_the_last_link():
    d = Driver(HostConfig(enum_retries=2))
    d.start()
    assert d.names(d.fire("enum")) == ["NMT"]
    assert d.names(d.fire("enum")) == ["NMT"]
    out = d.fire("enum")
    assert d.names(out) == ["STATUS_REQ"] and out[0].node == N
    assert d.core.summary()["enumeration"] is None
    assert d.core.counters["enum_unconfirmed"] == 1
    for _ in range(HostConfig().status_retries - 1):
        d.fire(f"q{N}")
    assert d.names(d.fire(f"q{N}")) == ["ESTOP"]
    d.fire("estop")
    assert d.outcome.outcome == "halted" and d.outcome.cause == "no_chain"
    assert f"link {N} does not answer" in d.outcome.reason


def test_never_confirmed_falls_back_on_the_power_on_count_by_name():
    d = Driver(HostConfig(enum_retries=1))
    d.frame("CHAIN_REPORT", N, Kind=int(ChainKind.enumerated), Session=0, Count=N, Crc=0)
    d.start()  # the power-on report came before: remembered, not taken as confirmation
    assert d.core.summary()["enumeration"] is None
    assert d.names(d.fire("enum")) == ["NMT"]
    out = d.fire("enum")
    assert d.names(out) == ["PLAN_BEGIN", "PLAN_CHUNK", "PLAN_END"]
    s = d.core.summary()
    assert (s["enumeration"], s["chain_links"], s["counters"]["enum_unconfirmed"],
            s["counters"]["enum_retries"]) == ("power_on_count", N, 1, 1)


def test_never_confirmed_then_the_last_link_answers_by_name():
    d = Driver(HostConfig(enum_retries=0))
    d.start()
    out = d.fire("enum")
    assert d.names(out) == ["STATUS_REQ"] and out[0].node == N
    out = status(d, N, out[0].signals["Seq"], State=int(State.idle))
    assert d.names(out) == ["PLAN_BEGIN", "PLAN_CHUNK", "PLAN_END"]
    assert (d.core.summary()["enumeration"], d.core.chain_count) == ("last_link_status", None)


def test_confirmed_enumeration_is_named():
    d = Driver()
    d.to_fold()
    assert d.core.summary()["enumeration"] == "confirmed"


def test_short_chain_halts():
    d = Driver()
    d.start()
    out = d.frame("CHAIN_REPORT", 5, Kind=int(ChainKind.enumerated), Session=0, Count=5, Crc=0)
    assert d.names(out)[0] == "ESTOP"
    assert d.outcome is None  # the ESTOP is repeated before the outcome
    d.fire("estop")
    assert d.outcome.outcome == "halted" and d.outcome.culprit == 5
    assert d.outcome.reason == f"the chain has 5 links, the plan needs {N}"
    assert [x.name for x in d.sent].count("ESTOP") == 2


#: each nacked chunk resent once (the tests of what is resent, not how often)
ONE = HostConfig(resend_copies=1)


def test_missing_chunk_nacks_are_merged_and_resent():
    plan = strip_plan(12)  # 49 links, 3 chunks
    x = Expectation.from_plan(plan)
    d = Driver(ONE, expect=x)
    d.start()
    d.frame("CHAIN_REPORT", 49, Kind=int(ChainKind.enumerated), Session=0, Count=49, Crc=0)
    for k in (3, 4, 9):
        d.frame("ACK", k, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
                Reason=int(AckReason.missing_chunk), Detail=1)
    d.frame("ACK", 20, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
            Reason=int(AckReason.missing_chunk), Detail=2)
    out = d.fire("nack")
    assert [(f.name, f.node) for f in out] == [("PLAN_CHUNK", 1), ("PLAN_CHUNK", 2),
                                               ("PLAN_END", 0)]
    assert d.core.counters["chunk_resends"] == 2
    # no answer at all: PLAN_END again (the tail re-reports, links still missing nack)
    out = d.fire("plan")
    assert d.names(out) == ["PLAN_END"]


def test_a_nack_names_a_run_and_exactly_the_named_chunks_are_resent():
    plan = strip_plan(60)  # 241 links, 12 chunks
    d = Driver(ONE, expect=Expectation.from_plan(plan))
    d.start()
    d.frame("CHAIN_REPORT", 241, Kind=int(ChainKind.enumerated), Session=0, Count=241, Crc=0)
    d.t += 0.05  # past the hold-off of the first transmission
    for k, run in ((2, 3), (9, 0), (11, 0)):  # link 5: chunks 2..5, 9 and 11 missing
        d.frame("ACK", 5, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
                Reason=int(AckReason.missing_chunk), Detail=k, Run=run)
    d.frame("ACK", 40, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
            Reason=int(AckReason.missing_chunk), Detail=3, Run=1)  # overlaps: merged
    out = d.fire("nack")
    while "plan_tx" in d.timers:  # paced: 16 frames at a time
        out += d.fire("plan_tx")
    assert [(f.name, f.node) for f in out] == [("PLAN_CHUNK", k) for k in (2, 3, 4, 5, 9, 11)] + [
        ("PLAN_END", 0)]
    assert d.core.counters["chunk_resends"] == 6


def _downloaded(config, x):
    """A host that has sent the whole plan of ``x`` once."""
    d = Driver(config, expect=x)
    d.start()
    d.frame("CHAIN_REPORT", x.n_links, Kind=int(ChainKind.enumerated), Session=0,
            Count=x.n_links, Crc=0)
    while "plan_tx" in d.timers:
        d.fire("plan_tx")
    return d


def _resend_round(d, missing, run=0):
    """Link 1 nacks the chunks ``missing`` (one nack each); the frames of the resend."""
    d.t += 0.05  # past the hold-off of the last transmission
    for k in missing:
        d.frame("ACK", 1, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
                Reason=int(AckReason.missing_chunk), Detail=k, Run=run)
    out = d.fire("nack")
    while "plan_tx" in d.timers:  # paced: 16 frames at a time
        out += d.fire("plan_tx")
    assert out[-1].name == "PLAN_END"
    return [f.node for f in out[:-1]]


def test_one_resend_answers_a_whole_burst_of_nacks():
    # link 1's 49 nacks of a round take 6.5 ms on a 1 Mbit/s bus, longer than the gathering
    # window: the window runs from the last nack heard, so one resend (one PLAN_END) answers
    # them all; then a nack heard later gets its own
    x = Expectation.from_plan(strip_plan(2500))  # 10,001 links, 500 chunks
    d = _downloaded(ONE, x)
    d.t += 0.05
    lost = list(range(3, 500, 10))[:49]
    gather = HostConfig().nack_gather_s
    for k in lost:
        d.frame("ACK", 1, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
                Reason=int(AckReason.missing_chunk), Detail=k, Run=0)
        assert d.timers["nack"] == pytest.approx(d.t + gather)
        d.t += 133e-6
    out = d.fire("nack")
    while "plan_tx" in d.timers:
        out += d.fire("plan_tx")
    assert [f.node for f in out if f.name == "PLAN_CHUNK"] == lost
    assert [f.name for f in out].count("PLAN_END") == 1 and "nack" not in d.timers
    assert _resend_round(d, [lost[4]]) == [lost[4]]
    # nacks that never stop (a forger's, every 4 ms) delay the resend by at most 30 ms
    d.t += 0.05
    t0 = d.t
    for _ in range(10):
        d.frame("ACK", 1, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
                Reason=int(AckReason.missing_chunk), Detail=lost[5], Run=0)
        d.t += 0.004
    assert d.timers["nack"] == pytest.approx(t0 + HostConfig().nack_gather_max_s)


COPIES = HostConfig(resend_copies=3)


@pytest.mark.parametrize("config, step, first, second", [
    (COPIES, 12, 2, 1),   # 42 of 500 lost (8 %): twice (42 x 0.084^2 = 0.3 expected to miss again)
    (COPIES, 5, 3, 1),    # 100 lost (20 %): three times (0.8), the most
    (COPIES, 100, 1, 1),  # 5 lost (1 %): once (0.05)
    (None, 12, 2, 1),     # by default up to twice
])
def test_a_resend_sends_as_many_copies_as_the_loss_seen_needs(config, step, first, second):
    x = Expectation.from_plan(strip_plan(2500))  # 10,001 links, 500 chunks
    d = _downloaded(config, x)
    lost = list(range(3, 500, step))
    assert _resend_round(d, lost) == lost * first
    # of those, one missed again (every copy of it): the loss per copy is 1/len ** (1/copies)
    assert _resend_round(d, [lost[1]]) == [lost[1]] * second


def test_a_clean_fold_and_the_final_check():
    d = Driver()
    d.to_fold()
    for k in range(1, N + 1):
        assert d.outcome is None
        d.done(k)
    # the last report stands when the bus stays quiet of contradictions for 16 frame times
    assert d.outcome is None and d.timers["settle"] == pytest.approx(d.t + 16 * 160e-6)
    assert d.fire("settle") == []
    assert d.outcome.ok and d.outcome.outcome == "folded"
    assert d.core.check_structure() == []
    rep = d.core.reported_structure()
    assert rep["latched_nodes"] == [k for k, c in enumerate(X.contacts, 1) if c]
    import numpy as np
    assert np.allclose(rep["vertices"], PLAN.vertices, atol=1e-9)
    assert [x.name for x in d.sent].count("STATUS_REQ") == 0


@pytest.mark.parametrize("bad,cause", [
    (dict(angle=119.0 + 3), "reports angle"),
    (dict(turn=1), "folded to turn"),
    (dict(latch=int(Latch.open), contact=0), "missing latch contact"),
])
def test_deviations_stop_everything(bad, cause):
    d = Driver()
    d.to_fold()
    for k in (1, 2):
        d.done(k)
    k = 3 if "latch" in cause else 2 + 1
    assert X.contacts[2]  # node 3 closes the first triangle
    out = d.done(k, **bad)
    assert out[0].name == "ESTOP" and out[0].signals["Reason"] == EstopReason.deviation
    assert out[0].signals["Culprit"] == k
    d.fire("estop")
    assert d.outcome.outcome == "halted" and d.outcome.culprit == k
    assert d.outcome.reason.startswith(f"link {k}") and cause in d.outcome.reason


def test_unexpected_latch_is_a_deviation():
    d = Driver()
    d.to_fold()
    assert not X.contacts[1]
    d.done(1)
    out = d.done(2, latch=int(Latch.engaged), contact=1)
    assert out[0].name == "ESTOP"
    d.fire("estop")
    assert "unexpected latch contact" in d.outcome.reason


def test_late_fold_done_status_then_direct_command():
    d = Driver()
    d.to_fold()
    d.done(1)
    out = d.fire("fold")  # node 2 is late
    assert [(f.name, f.node) for f in out] == [("STATUS_REQ", 2)]
    seq = out[0].signals["Seq"]
    out = d.frame("STATUS", 2, State=int(State.holding_plan), Session=1, Angle=0.0, Latch=0,
                  Contact=0, Boundary=0, PlanOk=1, Turn=X.node_turn(2), Seq=seq, FaultCode=0)
    assert [(f.name, f.node) for f in out] == [("FOLD_CMD", 2)]
    cmd = out[0].signals
    assert cmd["Turn"] == X.node_turn(2) and cmd["Flags"] == 0
    # the ack is lost: the command is repeated with the same seq and the retry flag
    out = d.fire("q2")
    assert out[0].name == "FOLD_CMD" and out[0].signals["Seq"] == cmd["Seq"]
    assert out[0].signals["Flags"] == 2
    d.frame("ACK", 2, Function=int(Fn.FOLD_CMD), Result=0, Session=1, Seq=cmd["Seq"], Reason=0,
            Detail=0)
    d.done(2, seq=cmd["Seq"])
    assert 2 in d.core.reports and d.core.nxt == 3


def test_lost_fold_done_reported_by_status_commands_the_successor():
    d = Driver()
    d.to_fold()
    out = d.fire("fold")
    seq = out[0].signals["Seq"]
    out = d.frame("STATUS", 1, State=int(State.folded), Session=1, Angle=0.0, Latch=0,
                  Contact=0, Boundary=0, PlanOk=1, Turn=0, Seq=seq, FaultCode=0)
    assert [(f.name, f.node) for f in out] == [("FOLD_CMD", 2)]
    assert d.core.reports[1].source == "status"


def test_overtaking_fold_done_asks_for_the_missing_one():
    d = Driver()
    d.to_fold()
    d.done(1)
    out = d.done(3)
    assert [(f.name, f.node) for f in out] == [("STATUS_REQ", 2)]
    assert d.core.nxt == 2
    d.done(2)
    assert d.core.nxt == 4


def test_silent_link_halts_after_bounded_retries():
    cfg = HostConfig(status_retries=3)
    d = Driver(cfg)
    d.to_fold()
    d.done(1)
    d.fire("fold")
    d.fire("q2")
    d.fire("q2")
    out = d.fire("q2")
    assert out[0].name == "ESTOP" and out[0].signals["Reason"] == EstopReason.timeout
    d.fire("estop")
    assert d.outcome.culprit == 2 and "link 2 is silent" in d.outcome.reason
    assert [x.name for x in d.sent].count("STATUS_REQ") == 3


def test_emcy_halts_naming_the_link_and_fault():
    d = Driver()
    d.to_fold()
    d.done(1)
    out = d.frame("EMCY", 2, FaultCode=int(FaultCode.stall), Session=1, State=int(State.fault),
                  Detail=0, Angle=12.5)
    assert out[0].name == "ESTOP" and out[0].signals["Culprit"] == 2
    assert out[0].signals["Reason"] == EstopReason.link_fault
    d.fire("estop")
    assert d.outcome.reason == "link 2: fault stall (state fault, angle 12.50 deg, detail 0)"


def test_reboot_of_the_folding_link_gets_a_direct_command():
    d = Driver()
    d.to_fold()
    d.done(1)
    out = d.frame("BOOTUP", 2, State=int(State.idle), Session=0, Reason=2, Latch=0, Contact=0,
                  Boundary=0, Angle=33.0)
    assert [(f.name, f.node) for f in out] == [("FOLD_CMD", 2)]
    # a folded link that reboots must still be where it was
    out = d.frame("BOOTUP", 1, State=int(State.idle), Session=0, Reason=2, Latch=0, Contact=0,
                  Boundary=0, Angle=0.0)
    assert out == [] and d.outcome is None
    out = d.frame("BOOTUP", 1, State=int(State.idle), Session=0, Reason=2, Latch=0, Contact=0,
                  Boundary=0, Angle=20.0)
    assert out[0].name == "ESTOP"


def test_other_sessions_and_duplicates_are_ignored():
    d = Driver()
    d.to_fold()
    assert d.done(1, session=2) == [] and d.core.counters["foreign_session"] == 1
    d.done(1)
    assert d.done(1) == [] and d.core.counters["dup_fold_done"] == 1


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8)), max_size=40))
def test_random_frames_never_crash_the_core(frames):
    d = Driver()
    d.to_fold()
    for arb, data in frames:
        d.apply(d.core.handle(FrameIn(d.t, arb, data)))
    assert d.core.counters["rx"] + d.core.counters["bad_frames"] >= len(frames) - 0


def test_after_a_halt_a_link_still_moving_is_stopped_again():
    d = Driver()
    d.to_fold()
    d.done(1)
    d.frame("EMCY", 2, FaultCode=int(FaultCode.stall), Session=1, State=int(State.fault),
            Detail=0, Angle=0.0)
    d.fire("estop")
    assert d.outcome.outcome == "halted"
    n0 = [x.name for x in d.sent].count("ESTOP")
    out = d.done(3)  # link 3 missed both ESTOPs and finished a fold
    assert [f.name for f in out] == ["ESTOP"] and out[0].signals["Culprit"] == 2
    for _ in range(40):
        d.done(3)
    assert [x.name for x in d.sent].count("ESTOP") == n0 + HostConfig().estop_extra


def test_a_second_different_report_is_a_deviation():
    d = Driver()
    d.to_fold()
    d.done(1)
    d.done(2)
    assert d.done(2) == []  # the same again: a duplicate
    out = d.done(2, angle=60.0 * X.node_turn(2) - 30)
    assert out[0].name == "ESTOP"
    d.fire("estop")
    assert "reported its fold again, differently" in d.outcome.reason


# --------------------------------------------------------------------------------------------
# what the host trusts (docs/host.md): foreign host frames, links acting on them
# --------------------------------------------------------------------------------------------
def status(d, k, seq, **over):
    t = X.node_turn(k)
    c = X.contacts[k - 1]
    sig = dict(State=int(State.folded), Session=1, Angle=60.0 * t,
               Latch=int(Latch.engaged if c else Latch.open), Contact=int(c), Boundary=0,
               PlanOk=1, Turn=t, Seq=seq, FaultCode=0)
    return d.frame("STATUS", k, **(sig | over))


def tainted_fold(d):
    """A fold with the check off and a foreign NMT start heard mid-fold, up to the sweep."""
    d.to_fold()
    d.done(1)
    assert d.frame("NMT", 0, Command=int(NmtCommand.identify), Session=1, Param=0,
                   Param2=0) == []
    assert d.core.counters["forged_host_frames"] == 1 and d.outcome is None
    for k in range(2, N + 1):
        d.done(k)
    (req,) = d.fire("settle")
    assert (req.name, req.node, d.core.phase) == ("STATUS_REQ", 0, "verify")
    return req.signals["Seq"]


def test_a_tainted_fold_asks_every_link_again_before_folded():
    d = Driver(HostConfig(halt_on_foreign_host_frames=False))
    seq = tainted_fold(d)
    for k in range(1, N - 1):
        assert status(d, k, seq) == []
    # two did not answer: asked again one by one with the same seq, then folded
    out = d.fire("verify")
    assert [(f.name, f.node, f.signals["Seq"]) for f in out] == [("STATUS_REQ", N - 1, seq),
                                                                 ("STATUS_REQ", N, seq)]
    status(d, N, seq)
    assert d.outcome is None
    status(d, N - 1, seq)
    assert d.outcome.ok and "confirmed by STATUS" in d.outcome.reason
    assert "NMT identify (broadcast)" in d.outcome.reason


@pytest.mark.parametrize("over,why", [
    (dict(Latch=int(Latch.open), Contact=0), "link 3: latch open, the plan latches its tip "
                                             "onto p0"),
    (dict(Angle=0.0), "link 3: joint at 0.00 deg, the plan says 120 deg"),
    (dict(State=int(State.estopped)), "link 3 is estopped, no longer folded"),
])
def test_a_link_whose_state_changed_after_its_report_halts_the_sweep(over, why):
    assert X.contacts[2] and X.node_turn(3) == 2
    d = Driver(HostConfig(halt_on_foreign_host_frames=False))
    seq = tainted_fold(d)
    status(d, 1, seq)
    status(d, 2, seq)
    (est,) = status(d, 3, seq, **over)
    assert est.name == "ESTOP" and est.signals["Culprit"] == 3
    assert est.signals["Reason"] == EstopReason.deviation
    d.fire("estop")
    assert d.outcome.reason.startswith(why) and d.outcome.cause == "verify"


def test_a_link_silent_through_the_sweep_halts_with_a_timeout_estop_naming_it():
    cfg = HostConfig(halt_on_foreign_host_frames=False)
    d = Driver(cfg)
    seq = tainted_fold(d)
    for k in range(1, N + 1):
        if k != 4:
            status(d, k, seq)
    for _ in range(cfg.status_retries):
        assert [(f.name, f.node) for f in d.fire("verify")] == [("STATUS_REQ", 4)]
    (est,) = d.fire("verify")
    assert (est.name, est.signals["Culprit"], est.signals["Reason"]) == (
        "ESTOP", 4, EstopReason.timeout)
    d.fire("estop")
    assert (d.outcome.cause, d.outcome.culprit) == ("silent", 4)
    assert d.outcome.reason.startswith(f"link 4 is silent: no answer to "
                                       f"{cfg.status_retries + 1} status requests")


def test_a_foreign_frame_during_the_sweep_starts_it_again_bounded():
    cfg = HostConfig(halt_on_foreign_host_frames=False)
    d = Driver(cfg)
    seq = tainted_fold(d)
    seqs = {seq}
    for _ in range(cfg.verify_rounds - 1):
        (req,) = d.frame("NMT", 0, Command=int(NmtCommand.identify), Session=1, Param=0,
                         Param2=0)
        assert req.name == "STATUS_REQ" and req.node == 0 and req.signals["Seq"] not in seqs
        seqs.add(req.signals["Seq"])
        assert status(d, 1, seq) == []  # an answer to the old round: not counted
    (est,) = d.frame("NMT", 0, Command=int(NmtCommand.identify), Session=1, Param=0, Param2=0)
    assert est.name == "ESTOP"
    d.fire("estop")
    assert "keeps carrying host frames" in d.outcome.reason


def test_a_link_that_acted_on_a_command_this_host_never_sent_halts():
    for fn, sig in (("ACK", dict(Function=int(Fn.PROBE_CMD), Result=0, Session=1, Seq=9,
                                 Reason=0, Detail=0)),
                    ("ACK", dict(Function=int(Fn.FOLD_CMD), Result=0, Session=1, Seq=200,
                                 Reason=0, Detail=0)),
                    ("ACK", dict(Function=int(Fn.NMT), Result=0, Session=1, Seq=0, Reason=0,
                                 Detail=0)),
                    ("PROBE_RESULT", dict(Session=1, Outcome=0, Contact=0, Boundary=0,
                                          Angle=60.0, Turn=1, Seq=9))):
        d = Driver(HostConfig(halt_on_foreign_host_frames=False))
        d.to_fold()
        d.done(1)
        (est,) = d.frame(fn, 2, **sig)
        assert est.name == "ESTOP" and est.signals["Culprit"] == 2, fn
        d.fire("estop")
        assert d.outcome.cause == "forged" and "never" in d.outcome.reason


def test_a_resend_is_paced_at_half_the_first_pass_load():
    # the first pass: 16 chunk frames, then a gap for 25 % of the bus; a repair round follows
    # a burst of nacks (up to 18 ms of the bus): its 16-frame windows leave 12.5 %
    x = Expectation.from_plan(strip_plan(2500))  # 10,001 links, 500 chunks
    d = Driver(ONE, expect=x)
    d.start()
    d.frame("CHAIN_REPORT", x.n_links, Kind=int(ChainKind.enumerated), Session=0,
            Count=x.n_links, Crc=0)
    window = 16 * 160.0 / HostConfig().bitrate
    assert d.timers["plan_tx"] == pytest.approx(d.t + window / 0.25)
    while "plan_tx" in d.timers:
        d.fire("plan_tx")
    d.t += 0.05
    for k in range(3, 500, 12):
        d.frame("ACK", 1, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
                Reason=int(AckReason.missing_chunk), Detail=k, Run=0)
    out = d.fire("nack")
    assert [f.node for f in out] == list(range(3, 500, 12))[:16]
    assert d.timers["plan_tx"] == pytest.approx(d.t + window / 0.125)
    # a bad CRC: the whole plan again, at the first pass's pace
    d.frame("ACK", 1, Function=int(Fn.PLAN_END), Result=1, Session=1, Seq=0,
            Reason=int(AckReason.bad_crc), Detail=0, Run=0)
    d.fire("nack")
    assert d.timers["plan_tx"] == pytest.approx(d.t + window / 0.25)

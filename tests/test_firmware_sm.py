"""Firmware state machine: every transition and every bad-frame case, without an event loop."""
import pytest

from bus.codec import default_codec, plan_crc, plan_frames
from bus.frame import Frame
from bus.protocol import (
    FLAG_PROBE_AIM,
    FLAG_PROBE_HOLD,
    AckReason,
    ChainKind,
    FaultCode,
    Fn,
    Latch,
    NmtCommand,
    ProbeOutcome,
    State,
    make_id,
)
from link_firmware.events import (
    ActuatorArrived,
    ActuatorSettled,
    ActuatorStalled,
    BoundaryChanged,
    BoundaryRead,
    ChainLineIn,
    ChunkReceived,
    EngageLatch,
    FrameReceived,
    HardwareState,
    HoldActuator,
    LatchContact,
    LatchEngaged,
    LineValue,
    PowerOn,
    ReadBoundaryAt,
    Reboot,
    ReleaseLatch,
    RequestReboot,
    SetAcceptanceFilters,
    SetActuatorTarget,
    SetChainLineOut,
    SetTimer,
    SwingAbove,
    TimerExpired,
)
from link_firmware.firmware import Firmware, link_filters, session_newer
from link_firmware.states import Motion
from link_firmware.testing import boot, download, frame, holding, hw, moves, names, of, sent
from link_spec import ActuatorParams, LinkParams, SensorParams

C = default_codec()
TURNS = [1, -1, 2, 0, 1]  # node k folds to TURNS[k-2]


def nmt(cmd, node=0, session=0, param=0, param2=0):
    return frame("NMT", node, Command=int(cmd), Session=session, Param=param, Param2=param2)


def fold_done(node, session=1, turn=0, seq=0):
    return frame("FOLD_DONE", node, Session=session, Angle=60.0 * turn, Turn=turn, Seq=seq)


def fold_cmd(node, session=1, seq=1, turn=1, flags=0):
    return frame("FOLD_CMD", node, Session=session, Seq=seq, Turn=turn, Flags=flags)


def probe_cmd(node, session=1, seq=1, turn=1, ret=True):
    return frame("PROBE_CMD", node, Session=session, Seq=seq, Turn=turn, Flags=1 if ret else 0)


def folded(node=3, contact=False, **kw):
    """A link that folded (pipelined) with or without a latch contact."""
    fw, _ = holding(node, TURNS, **kw)
    fw.handle(fold_done(node - 1))
    target = 60.0 * TURNS[node - 2]
    if contact:
        fw.handle(LatchContact(True))
    fw.handle(ActuatorArrived(target))
    out = fw.handle(ActuatorSettled(target))
    if contact:
        out = fw.handle(LatchEngaged(True))
    assert fw.state == State.folded
    return fw, out


def ack_of(out):
    acks = [d for d in sent(out) if d.name == "ACK"]
    assert len(acks) == 1, sent(out)
    return acks[0].signals


# ------------------------------------------------------------------------------------------
# boot, enumeration
# ------------------------------------------------------------------------------------------
def test_cold_power_on_without_number_waits():
    fw, out = boot(None)
    assert fw.state == State.wait_node and fw.node is None
    assert of(out, HoldActuator) and not sent(out) and not moves(out)
    f = of(out, SetAcceptanceFilters)[0].filters
    assert f == link_filters(None)
    fw.check()


def test_head_power_on_takes_number_1_and_boots():
    fw, out = boot(1)
    assert fw.node == 1 and fw.state == State.idle and fw.is_head
    assert names(out) == ["BOOTUP"]
    assert of(out, SetChainLineOut)[0].value == LineValue(2, None)


def test_enumeration_via_chain_line_and_tail_report():
    fw, _ = boot(None, tail=True)
    out = fw.handle(ChainLineIn(LineValue(7)))
    assert fw.node == 7 and fw.state == State.idle
    assert of(out, SetChainLineOut)[0].value == LineValue(8)
    (rep,) = sent(out)
    assert rep.name == "CHAIN_REPORT" and rep.node == 7
    assert rep.signals["Kind"] == ChainKind.enumerated and rep.signals["Count"] == 7
    assert of(out, SetAcceptanceFilters)[0].filters == link_filters(7)


def test_non_tail_enumeration_is_silent():
    fw, _ = boot(None)
    out = fw.handle(ChainLineIn(LineValue(4)))
    assert sent(out) == [] and fw.node == 4


def test_chain_line_none_keeps_number():
    fw, _ = boot(4)
    fw.handle(ChainLineIn(None))
    assert fw.node == 4


def test_chain_line_bad_value_counted():
    fw, _ = boot(None)
    fw.handle(ChainLineIn(LineValue(0)))
    assert fw.node is None and fw.counters["chain_bad_value"] == 1


def test_renumber_in_idle_but_not_when_folded():
    fw, _ = boot(4)
    fw.handle(ChainLineIn(LineValue(9)))
    assert fw.node == 9
    fw2, _ = folded(3)
    fw2.handle(ChainLineIn(LineValue(5)))
    assert fw2.node == 3 and fw2.counters["chain_number_mismatch"] == 1


def test_renumber_drops_plan():
    fw, _ = holding(3, TURNS)
    fw.handle(ChainLineIn(LineValue(4)))
    assert fw.node == 4 and not fw.plan_ok and fw.state == State.idle


def test_nmt_enumerate_cascade():
    head, _ = boot(1)
    out = head.handle(nmt(NmtCommand.enumerate, param=1))
    assert of(out, SetChainLineOut)[0].value == LineValue(2, None, 1)  # round 1 starts
    tail, _ = boot(5, tail=True)
    out = tail.handle(nmt(NmtCommand.enumerate, param=1))
    assert sent(out) == []  # waits for the new round on the chain line
    out = tail.handle(ChainLineIn(LineValue(5, None, 1)))
    assert [d.signals["Kind"] for d in sent(out)] == [ChainKind.enumerated]
    assert of(out, SetChainLineOut)[0].value == LineValue(6, None, 1)
    # head with another first number renumbers, in a new round
    out = head.handle(nmt(NmtCommand.enumerate, param=10))
    assert head.node == 10 and of(out, SetChainLineOut)[0].value == LineValue(11, None, 2)


def test_enumerate_round_reaches_a_link_that_missed_the_nmt():
    """The cascade needs the NMT at the head only: a link that never heard it (lost by its
    receiver, or still on its way through a gateway) passes the new round on all the same."""
    mid, _ = boot(3)
    out = mid.handle(ChainLineIn(LineValue(3, None, 1)))
    assert of(out, SetChainLineOut)[0].value == LineValue(4, None, 1) and sent(out) == []
    tail, _ = boot(5, tail=True)
    out = tail.handle(ChainLineIn(LineValue(5, None, 1)))
    assert [(d.name, d.signals["Count"]) for d in sent(out)] == [("CHAIN_REPORT", 5)]
    # the NMT heard after the cascade came by changes nothing
    assert tail.handle(nmt(NmtCommand.enumerate, param=1)) == []


def test_enumerate_confirms_only_a_new_round():
    """A re-drive of the round the link already passed on (a predecessor's reboot, a plan-ready
    change, an old value) never confirms enumeration, NMT heard or not."""
    tail, _ = boot(5, tail=True)
    assert names(tail.handle(ChainLineIn(LineValue(5, None, 4)))) == ["CHAIN_REPORT"]
    assert sent(tail.handle(ChainLineIn(LineValue(5, None, 4)))) == []
    tail.handle(nmt(NmtCommand.enumerate, param=1))
    assert sent(tail.handle(ChainLineIn(LineValue(5, None, 4)))) == []
    assert sent(tail.handle(ChainLineIn(LineValue(5, (1, 7), 4)))) == []  # plan-ready only
    # a wrong number with a new round is refused where renumbering is not allowed
    fw, _ = folded(3)
    out = fw.handle(ChainLineIn(LineValue(5, None, 9)))
    assert fw.node == 3 and sent(out) == []
    assert [a.value.round for a in of(out, SetChainLineOut)] in ([], [0])  # round not passed on
    assert fw.counters["chain_number_mismatch"] == 1


def test_reboot_takes_the_round_of_the_line_and_reports_nothing():
    """A link rebooted mid-cascade passes on the round its input carries (the cascade goes
    on); one rebooted after it re-drives the old round, which its successors ignore."""
    fw, _ = boot(6)
    out = fw.handle(Reboot(hw(6, round=3), now=1.0, reason=2))
    assert names(out) == ["BOOTUP"] and of(out, SetChainLineOut)[0].value == LineValue(7, None, 3)
    assert sent(fw.handle(ChainLineIn(LineValue(6, None, 3)))) == []


def test_head_starts_a_round_only_on_an_accepted_enumerate():
    """The round changes only at the head and only for an NMT enumerate it acts on: a stale
    session's enumerate, or an addressed one for another node, starts none."""
    head, _ = boot(1)
    head.handle(nmt(NmtCommand.enumerate, param=1))
    out = head.handle(ChainLineIn(LineValue(1, None, 0)))  # the base's line: no round
    assert not of(out, SetChainLineOut)
    out = head.handle(nmt(NmtCommand.enumerate, node=7, param=1))
    assert not of(out, SetChainLineOut)
    out = head.handle(nmt(NmtCommand.enumerate, param=1))
    assert of(out, SetChainLineOut)[0].value == LineValue(2, None, 2)
    for _ in range(254):
        head.handle(nmt(NmtCommand.enumerate, param=1))
    out = head.handle(nmt(NmtCommand.enumerate, param=1))
    assert of(out, SetChainLineOut)[0].value.round == 2  # 1..255, never 0 again


def test_a_keyed_head_starts_a_round_only_for_an_authenticated_fresh_enumerate():
    """With a key, the round (the only thing on CAN that moves the cascade) starts only for an
    NMT enumerate whose AUTH verifies and is new: a forged one, one without its AUTH, or the
    genuine pair replayed, starts none (docs/security.md)."""
    from bus.protocol import Fn, function_of
    from bus.secoc import Authenticator
    from link_firmware.testing import KEY, feed, signed

    h, rogue = Authenticator(KEY, 1), Authenticator(bytes(16), 1)
    head, _ = boot(1, key=KEY)

    def enum(who):
        return signed(who, "NMT", 0, Command=int(NmtCommand.enumerate), Session=0, Param=1)

    genuine = enum(h)
    out = feed(head, genuine)
    assert [a.value for a in of(out, SetChainLineOut)] == [LineValue(2, None, 1)]
    for evs in (enum(rogue), [e for e in enum(h) if function_of(e.arbitration_id) != Fn.AUTH],
                genuine[-2:]):
        assert not of(feed(head, evs), SetChainLineOut)
    assert head.counters["auth_replayed"] == 1
    assert [a.value for a in of(feed(head, enum(h)), SetChainLineOut)] == [LineValue(2, None, 2)]


def test_head_is_also_tail_reports_on_enumerate():
    fw, _ = boot(1, tail=True)
    out = fw.handle(nmt(NmtCommand.enumerate, param=1))
    assert [d.name for d in sent(out)] == ["CHAIN_REPORT"]


def test_wait_node_ignores_addressed_frames():
    fw, _ = boot(None)
    for ev in (fold_cmd(3), probe_cmd(3), frame("STATUS_REQ", 3, Seq=1), fold_done(2)):
        assert fw.handle(ev) == [] or not sent(fw.handle(ev))
    assert fw.counters["not_enumerated"] >= 4 and fw.state == State.wait_node


def test_reboot_reports_hardware_and_never_moves():
    fw, out = boot(5, reboot=True, encoder=37.5, latch=True, contact=True, boundary=True)
    assert fw.state == State.idle and not moves(out) and of(out, HoldActuator)
    (b,) = sent(out)
    assert b.name == "BOOTUP" and b.node == 5
    assert b.signals["Angle"] == 37.5 and b.signals["Latch"] == Latch.engaged
    assert b.signals["Contact"] == 1 and b.signals["Boundary"] == 1 and b.signals["Reason"] == 2
    assert b.signals["Session"] == 0
    # a pipeline frame does nothing without a plan
    assert moves(fw.handle(fold_done(4))) == []


def test_reboot_keeps_number_when_line_undriven():
    fw, _ = boot(6)
    out = fw.handle(Reboot(hw(None), now=1.0, reason=2))
    assert fw.node == 6 and names(out) == ["BOOTUP"]


# ------------------------------------------------------------------------------------------
# plan download
# ------------------------------------------------------------------------------------------
def test_download_holds_plan_and_own_turn():
    for node in (2, 3, 6):
        fw, out = holding(node, TURNS)
        assert fw.state == State.holding_plan and fw.plan_ok
        assert fw.own_turn == TURNS[node - 2] and fw.session == 1
        assert not any(d.name == "ACK" for d in sent(out))  # a good download is silent
    head, _ = holding(1, TURNS)
    assert head.own_turn is None and head.plan_ok


def test_long_plan_many_chunks():
    turns = [((i * 7) % 5) - 2 for i in range(1000)]
    fw, _ = holding(777, turns)
    assert fw.own_turn == turns[775] and fw.plan_n == 1000 and fw.plan_crc == plan_crc(turns)
    assert fw.dl is None


def test_node_beyond_plan_holds_but_never_folds():
    fw, _ = holding(8, TURNS)  # 5 turns: nodes 2..6 fold
    assert fw.plan_ok and fw.own_turn is None
    assert moves(fw.handle(fold_done(7))) == [] and fw.counters["beyond_plan"] == 1


def test_missing_chunk_nack_then_resend():
    turns = list(range(-2, 3)) * 10  # 50 turns: 3 chunks
    fs = plan_frames(turns, 2)
    fw, _ = boot(30)
    out = []
    for f in fs:
        if f.arbitration_id == make_id(Fn.PLAN_CHUNK, 1):
            continue
        out += fw.handle(FrameReceived(f.arbitration_id, f.data))
    out += fw.handle(TimerExpired("nack"))  # plan nacks wait for the link's slot
    a = ack_of(out)
    assert a["Function"] == Fn.PLAN_END and a["Result"] == 1
    assert a["Reason"] == AckReason.missing_chunk and a["Detail"] == 1
    assert fw.state == State.idle and not fw.plan_ok
    out = fw.handle(FrameReceived(fs[2].arbitration_id, fs[2].data))
    assert fw.state == State.holding_plan and fw.own_turn == turns[28]
    assert sent(out) == []


def test_bad_crc_nack():
    turns = [1, 1, 0]
    fw, _ = boot(3)
    fs = plan_frames(turns, 1)
    bad_begin = C.encode("PLAN_BEGIN", {"Session": 1, "NTurns": 3, "Crc": 1234}, 0)
    bad_end = C.encode("PLAN_END", {"Session": 1, "Count": 3, "Crc": 1234}, 0)
    out = fw.handle(FrameReceived(*bad_begin))
    out += fw.handle(FrameReceived(fs[1].arbitration_id, fs[1].data))
    out += fw.handle(FrameReceived(*bad_end))
    out += fw.handle(TimerExpired("nack"))  # plan nacks wait for the link's slot
    reasons = [d.signals["Reason"] for d in sent(out) if d.name == "ACK"]
    assert AckReason.bad_crc in reasons and not fw.plan_ok
    assert fw.counters["bad_crc"] >= 1


def test_lost_begin_recovered_from_end():
    fw, _ = boot(3)
    for f in plan_frames(TURNS, 4)[1:]:
        fw.handle(FrameReceived(f.arbitration_id, f.data))
    assert fw.plan_ok and fw.session == 4 and fw.own_turn == TURNS[1]


def test_lost_end_completes_at_last_chunk():
    fw, _ = boot(3)
    for f in plan_frames(TURNS, 4)[:-1]:
        fw.handle(FrameReceived(f.arbitration_id, f.data))
    assert fw.plan_ok


def test_out_of_order_chunks():
    turns = [((i * 3) % 5) - 2 for i in range(95)]  # 5 chunks
    fs = plan_frames(turns, 3)
    order = [fs[0], fs[3], fs[5], fs[1], fs[4], fs[2], fs[6]]
    fw, _ = boot(50)
    for f in order:
        fw.handle(FrameReceived(f.arbitration_id, f.data))
    assert fw.plan_ok and fw.own_turn == turns[48]
    assert fw.counters["chunk_out_of_order"] >= 2


def test_duplicates_are_ignored_and_repeated_end_reasks_tail():
    fs = plan_frames(TURNS, 1)
    fw, _ = boot(4, tail=True)
    fw.handle(ChainLineIn(LineValue(4, (1, plan_crc(TURNS)))))
    out = []
    for f in fs + fs[1:2]:
        out += fw.handle(FrameReceived(f.arbitration_id, f.data))
    reports = [d for d in sent(out) if d.name == "CHAIN_REPORT"]
    assert len(reports) == 1 and reports[0].signals["Kind"] == ChainKind.plan_ready
    assert reports[0].signals["Crc"] == plan_crc(TURNS) and reports[0].signals["Count"] == 4
    out = fw.handle(FrameReceived(fs[0].arbitration_id, fs[0].data))  # BEGIN again
    assert sent(out) == [] and fw.plan_ok
    out = fw.handle(FrameReceived(fs[-1].arbitration_id, fs[-1].data))  # END again
    assert [d.name for d in sent(out)] == ["CHAIN_REPORT"]
    assert fw.counters["dup_plan"] >= 2


def test_ready_and_chain():
    fw, out = holding(3, TURNS, ready=False)
    assert of(out, SetChainLineOut)[-1].value.ready is None
    tok = (1, plan_crc(TURNS))
    out = fw.handle(ChainLineIn(LineValue(3, (1, 999))))  # predecessor ready for another plan
    assert not of(out, SetChainLineOut)
    out = fw.handle(ChainLineIn(LineValue(3, tok)))
    assert of(out, SetChainLineOut)[0].value == LineValue(4, tok)
    out = fw.handle(ChainLineIn(LineValue(3, None)))  # predecessor rebooted
    assert of(out, SetChainLineOut)[0].value == LineValue(4, None)


def test_head_ready_without_predecessor():
    _fw, out = holding(1, TURNS)
    assert of(out, SetChainLineOut)[-1].value == LineValue(2, (1, plan_crc(TURNS)))


def test_stale_session_rejected_newer_accepted():
    fw, _ = holding(3, TURNS, session=5)
    out = download(fw, [2, 2, 2], session=3)  # older
    assert fw.session == 5 and fw.plan_ok and fw.own_turn == TURNS[1]
    assert AckReason.stale_session in [d.signals["Reason"] for d in sent(out) if d.name == "ACK"]
    out = download(fw, [2, 2, 2], session=6)  # newer
    assert fw.session == 6 and fw.own_turn == 2
    assert session_newer(1, 15) and not session_newer(15, 1) and session_newer(3, 0)


def test_stale_chunks_ignored():
    fw, _ = holding(3, TURNS, session=5)
    f = plan_frames([2, 2, 2], 2)[1]
    fw.handle(FrameReceived(f.arbitration_id, f.data))
    assert fw.counters["stale_session"] == 1 and fw.plan_ok and fw.session == 5


def test_plan_frames_not_from_host_are_foreign():
    fw, _ = boot(3)
    arb, data = C.encode("PLAN_BEGIN", {"Session": 1, "NTurns": 3, "Crc": 0}, 9)
    fw.handle(FrameReceived(arb, data))
    arb, data = C.encode("PLAN_END", {"Session": 1, "Count": 3, "Crc": 0}, 9)
    fw.handle(FrameReceived(arb, data))
    assert fw.counters["foreign"] == 2 and fw.dl is None


def test_plan_refused_while_moving():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    assert fw.state == State.moving
    download(fw, [0, 0, 0], session=2)
    assert fw.session == 1 and fw.counters["plan_busy"] >= 1


def test_new_plan_while_folded_keeps_folded():
    fw, _ = folded(3)
    download(fw, TURNS, session=2)
    assert fw.state == State.folded and fw.plan_ok and fw.session == 2


def test_drop_plan():
    fw, _ = holding(3, TURNS)
    # it carries the session held: 0 ("any") or another one is refused, the plan kept
    for sess, why in ((0, AckReason.stale_session), (2, AckReason.bad_session)):
        out = fw.handle(nmt(NmtCommand.drop_plan, node=3, session=sess))
        assert ack_of(out)["Reason"] == why and fw.plan_ok, sess
    assert not fw.handle(nmt(NmtCommand.drop_plan, session=0)) and fw.plan_ok  # broadcast
    out = fw.handle(nmt(NmtCommand.drop_plan, node=3, session=1))
    assert fw.state == State.idle and not fw.plan_ok and ack_of(out)["Result"] == 0


def test_zero_turn_plan_for_online_mode():
    fw, _ = holding(2, [])
    assert fw.plan_ok and fw.own_turn is None and fw.plan_n == 0


# ------------------------------------------------------------------------------------------
# pipelined folding
# ------------------------------------------------------------------------------------------
def test_start_arms_and_head_folds_to_zero():
    fw, _ = holding(3, TURNS)
    fw.handle(nmt(NmtCommand.start, session=1))
    assert fw.state == State.armed
    head, _ = holding(1, TURNS)
    out = head.handle(nmt(NmtCommand.start, session=1))
    assert moves(out) == [0.0] and head.state == State.moving
    assert of(out, SetTimer)[0].name in ("motion", "hb")


def test_start_of_other_session_or_without_plan_ignored():
    fw, _ = holding(3, TURNS)
    fw.handle(nmt(NmtCommand.start, session=2))
    assert fw.state == State.holding_plan
    fw2, _ = boot(1)
    assert moves(fw2.handle(nmt(NmtCommand.start, session=1))) == []
    out = fw2.handle(nmt(NmtCommand.start, node=1, session=1))
    assert ack_of(out)["Reason"] == AckReason.no_plan


def test_pipeline_fold_no_contact():
    fw, _ = holding(3, TURNS)
    fw.handle(nmt(NmtCommand.start, session=1))
    out = fw.handle(fold_done(2, turn=1))
    assert moves(out) == [-60.0] and fw.state == State.moving
    assert "motion" in [a.name for a in of(out, SetTimer)]
    out = fw.handle(ActuatorArrived(-60.0))
    assert fw.state == State.settling and not sent(out)
    out = fw.handle(ActuatorSettled(-60.02))
    assert fw.state == State.folded
    (d,) = sent(out)
    assert d.name == "FOLD_DONE" and d.node == 3
    assert d.signals == {"Seq": 0, "Turn": -1, "Angle": -60.02, "Boundary": 0, "Contact": 0,
                         "Latch": Latch.open, "Session": 1}


def test_pipeline_without_start_still_folds():
    fw, _ = holding(3, TURNS)  # NMT start lost
    assert moves(fw.handle(fold_done(2))) == [-60.0]


def test_pipeline_fold_with_contact_latches():
    fw, _ = holding(4, TURNS)
    fw.handle(fold_done(3))
    fw.handle(LatchContact(True))
    fw.handle(ActuatorArrived(120.0))
    out = fw.handle(ActuatorSettled(120.0))
    assert fw.state == State.latching and of(out, EngageLatch) and not sent(out)
    assert [a.after for a in of(out, SetTimer) if a.name == "latch"] == [0.25]
    out = fw.handle(LatchEngaged(True))
    assert fw.state == State.folded
    (d,) = sent(out)
    assert d.signals["Latch"] == Latch.engaged and d.signals["Contact"] == 1


def test_boundary_reported_in_fold_done():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    out = fw.handle(BoundaryChanged(True, -60.0))
    assert sent(out) == []  # no BOUNDARY_EVENT while folding
    fw.handle(ActuatorArrived(-60.0))
    (d,) = sent(fw.handle(ActuatorSettled(-60.0)))
    assert d.signals["Boundary"] == 1


def test_pipeline_frames_ignored():
    fw, _ = holding(3, TURNS)
    assert moves(fw.handle(fold_done(2, session=2))) == []  # other session
    assert moves(fw.handle(fold_done(1))) == []  # not my predecessor
    assert moves(fw.handle(fold_done(3))) == []  # my own id: someone impersonates me
    assert fw.counters["own_id_conflict"] == 1 and fw.counters["foreign"] == 1
    assert fw.counters["stale_session"] == 1
    assert fw.state == State.holding_plan
    fw.handle(fold_done(2))
    assert moves(fw.handle(fold_done(2))) == []  # duplicate while moving
    fw.handle(ActuatorArrived(-60.0))
    fw.handle(ActuatorSettled(-60.0))
    assert moves(fw.handle(fold_done(2))) == [] and fw.counters["dup_fold_done"] == 2


def test_refold_in_new_session_when_folded():
    fw, _ = folded(3)
    download(fw, TURNS, session=2)
    out = fw.handle(fold_done(2, session=2))
    assert moves(out) == [-60.0]


def test_latch_deadline_is_fault():
    fw, _ = holding(4, TURNS)
    fw.handle(fold_done(3))
    fw.handle(LatchContact(True))
    fw.handle(ActuatorArrived(120.0))
    fw.handle(ActuatorSettled(120.0))
    out = fw.handle(TimerExpired("latch"))
    assert fw.state == State.fault and fw.fault_code == FaultCode.latch_timeout
    (e,) = sent(out)
    assert e.name == "EMCY" and e.signals["FaultCode"] == FaultCode.latch_timeout
    assert e.signals["State"] == State.fault and e.signals["Detail"] == 250
    assert of(out, HoldActuator) and fw.latch == Latch.failed


def test_stall_is_fault():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    out = fw.handle(ActuatorStalled(-12.5))
    assert fw.state == State.fault and of(out, HoldActuator)
    (e,) = sent(out)
    assert e.signals["FaultCode"] == FaultCode.stall and e.signals["Angle"] == -12.5


def test_motion_deadline_is_fault():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    out = fw.handle(TimerExpired("motion"))
    assert fw.fault_code == FaultCode.deadline and names(out) == ["EMCY"]


def test_settled_off_target_is_encoder_fault():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    fw.handle(ActuatorArrived(-50.0))
    out = fw.handle(ActuatorSettled(-50.0))
    assert fw.fault_code == FaultCode.encoder and names(out) == ["EMCY"]


def test_latch_lost_when_folded_is_fault_release_is_not():
    fw, _ = folded(4, contact=True)
    out = fw.handle(LatchEngaged(False))
    assert fw.fault_code == FaultCode.latch_lost and names(out) == ["EMCY"]
    fw2, _ = folded(4, contact=True)
    assert not of(fw2.handle(nmt(NmtCommand.release_latch, node=4)), ReleaseLatch)  # session 0
    out = fw2.handle(nmt(NmtCommand.release_latch, node=4, session=1))
    assert of(out, ReleaseLatch)
    fw2.handle(LatchEngaged(False))
    assert fw2.state == State.folded and fw2.latch == Latch.open


def test_stale_timers_and_late_hw_events_do_nothing():
    fw, _ = folded(3)
    for ev in (TimerExpired("motion"), TimerExpired("latch"), TimerExpired("nope"),
               ActuatorArrived(1.0), ActuatorSettled(1.0), ActuatorStalled(1.0)):
        out = fw.handle(ev)
        assert not sent(out) and not moves(out)
    assert fw.state == State.folded
    assert fw.counters["stale_timer"] == 2 and fw.counters["unknown_timer"] == 1


# ------------------------------------------------------------------------------------------
# direct fold commands
# ------------------------------------------------------------------------------------------
def test_fold_cmd_acked_and_done_carries_seq():
    fw, _ = holding(3, TURNS)
    out = fw.handle(fold_cmd(3, seq=9, turn=-1))
    a = ack_of(out)
    assert a["Result"] == 0 and a["Function"] == Fn.FOLD_CMD and a["Seq"] == 9
    assert moves(out) == [-60.0]
    fw.handle(ActuatorArrived(-60.0))
    (d,) = sent(fw.handle(ActuatorSettled(-60.0)))
    assert d.signals["Seq"] == 9


def test_fold_cmd_duplicate_is_idempotent():
    fw, _ = holding(3, TURNS)
    first = fw.handle(fold_cmd(3, seq=9, turn=-1))
    again = fw.handle(fold_cmd(3, seq=9, turn=-1))
    assert moves(again) == [] and sent(again) == sent(first)[:1]
    fw.handle(ActuatorArrived(-60.0))
    done = sent(fw.handle(ActuatorSettled(-60.0)))
    again = fw.handle(fold_cmd(3, seq=9, turn=-1))
    assert moves(again) == [] and [d.name for d in sent(again)] == ["ACK", "FOLD_DONE"]
    assert sent(again)[1] == done[0]


def test_fold_cmd_new_seq_same_turn_when_folded_reports_again():
    fw, _ = folded(3)
    out = fw.handle(fold_cmd(3, seq=4, turn=-1))
    assert moves(out) == [] and names(out) == ["ACK", "FOLD_DONE"]
    assert sent(out)[1].signals["Seq"] == 4


def test_fold_cmd_takes_over_pipelined_fold():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    out = fw.handle(fold_cmd(3, seq=5, turn=-1))
    assert moves(out) == [] and ack_of(out)["Result"] == 0
    fw.handle(ActuatorArrived(-60.0))
    (d,) = sent(fw.handle(ActuatorSettled(-60.0)))
    assert d.signals["Seq"] == 5


def test_fold_cmd_busy_with_other_turn():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    assert ack_of(fw.handle(fold_cmd(3, seq=5, turn=2)))["Reason"] == AckReason.busy


def test_fold_cmd_sessions():
    fw, _ = holding(3, TURNS, session=5)
    assert ack_of(fw.handle(fold_cmd(3, session=3)))["Reason"] == AckReason.stale_session
    assert ack_of(fw.handle(fold_cmd(3, session=7, seq=2)))["Reason"] == AckReason.bad_session
    assert fw.state == State.holding_plan


def test_rebooted_link_adopts_session_of_fold_cmd():
    fw, _ = boot(5, reboot=True, encoder=20.0)
    out = fw.handle(fold_cmd(5, session=0, seq=1))
    assert ack_of(out)["Reason"] == AckReason.bad_session
    out = fw.handle(fold_cmd(5, session=3, seq=2, turn=2))
    assert ack_of(out)["Result"] == 0 and moves(out) == [120.0] and fw.session == 3


def test_fold_cmd_refused_in_fault_estop_and_latched():
    fw, _ = holding(3, TURNS)
    fw.handle(fold_done(2))
    fw.handle(ActuatorStalled(0.0))
    assert ack_of(fw.handle(fold_cmd(3)))["Reason"] == AckReason.fault
    fw2, _ = holding(3, TURNS)
    fw2.handle(frame("ESTOP", Reason=0))
    assert ack_of(fw2.handle(fold_cmd(3)))["Reason"] == AckReason.estopped
    fw3, _ = folded(4, contact=True)
    assert ack_of(fw3.handle(fold_cmd(4, turn=0)))["Reason"] == AckReason.bad_state
    assert fw3.state == State.folded


def test_fold_cmd_for_other_node_ignored():
    fw, _ = holding(3, TURNS)
    assert fw.handle(fold_cmd(4)) == [] or not sent(fw.handle(fold_cmd(4)))
    assert fw.counters["foreign"] >= 1 and fw.state == State.holding_plan


def test_fold_cmd_overrides_plan_turn():
    fw, _ = holding(3, TURNS)
    out = fw.handle(fold_cmd(3, turn=2))
    assert moves(out) == [120.0] and fw.counters["cmd_overrides_plan"] == 1


# ------------------------------------------------------------------------------------------
# probes
# ------------------------------------------------------------------------------------------
def test_probe_with_return():
    fw, _ = holding(3, TURNS)
    out = fw.handle(probe_cmd(3, seq=3, turn=1, ret=True))
    assert ack_of(out)["Function"] == Fn.PROBE_CMD and moves(out) == [60.0]
    out = fw.handle(BoundaryChanged(True, 30.0))
    (ev,) = sent(out)
    assert ev.name == "BOUNDARY_EVENT" and ev.signals["Edge"] == 1 and ev.signals["Count"] == 1
    fw.handle(ActuatorArrived(60.0))
    out = fw.handle(ActuatorSettled(60.0))
    (r,) = sent(out)
    assert r.name == "PROBE_RESULT" and r.signals["Boundary"] == 1
    assert r.signals["Outcome"] == ProbeOutcome.ok and r.signals["Seq"] == 3
    assert moves(out) == [0.0] and fw.state == State.moving
    fw.handle(ActuatorArrived(0.0))
    out = fw.handle(ActuatorSettled(0.0))
    assert fw.state == State.holding_plan and not sent(out) and not of(out, EngageLatch)


def test_probe_hold_and_duplicate():
    fw, _ = boot(6, reboot=True)
    fw.handle(probe_cmd(6, session=2, seq=8, turn=-2, ret=False))
    assert fw.session == 2
    fw.handle(LatchContact(True))
    fw.handle(ActuatorArrived(-120.0))
    out = fw.handle(ActuatorSettled(-120.0))
    assert names(out) == ["PROBE_RESULT"] and fw.state == State.idle and not of(out, EngageLatch)
    assert sent(out)[0].signals["Contact"] == 1
    again = fw.handle(probe_cmd(6, session=2, seq=8, turn=-2, ret=False))
    assert names(again) == ["ACK", "PROBE_RESULT"] and not moves(again)


def test_probe_blocked_is_an_answer_not_a_fault():
    fw, _ = holding(3, TURNS)
    fw.handle(probe_cmd(3, turn=2))
    out = fw.handle(ActuatorStalled(0.0))
    (r,) = sent(out)
    assert r.signals["Outcome"] == ProbeOutcome.blocked and fw.state == State.holding_plan


def test_probe_refusals():
    fw, _ = folded(4, contact=True)
    assert ack_of(fw.handle(probe_cmd(4)))["Reason"] == AckReason.bad_state
    fw2, _ = holding(3, TURNS)
    fw2.handle(fold_done(2))
    assert ack_of(fw2.handle(probe_cmd(3)))["Reason"] == AckReason.busy


def test_pipeline_during_probe_waits_for_probe():
    fw, _ = holding(3, TURNS)
    fw.handle(probe_cmd(3, turn=1, ret=True))
    assert moves(fw.handle(fold_done(2))) == [] and fw.pending_pipeline
    fw.handle(ActuatorArrived(60.0))
    fw.handle(ActuatorSettled(60.0))
    fw.handle(ActuatorArrived(0.0))
    out = fw.handle(ActuatorSettled(0.0))
    assert moves(out) == [-60.0] and fw.op is Motion.fold


def test_probe_deadline():
    fw, _ = holding(3, TURNS)
    fw.handle(probe_cmd(3))
    out = fw.handle(TimerExpired("motion"))
    assert names(out) == ["PROBE_RESULT", "EMCY"]
    assert sent(out)[0].signals["Outcome"] == ProbeOutcome.timeout


# ------------------------------------------------------------------------------------------
# station probes (PROBE_CMD Flags.aim, online folding): the reading is an action and an event
# ------------------------------------------------------------------------------------------
def aim_cmd(node, session=1, seq=9, turn=-2, aim=-150.0, station=0.5774):
    return frame("PROBE_CMD", node, Session=session, Seq=seq, Turn=turn, Flags=FLAG_PROBE_AIM,
                 Aim=aim, Station=station)


def test_station_probe_asks_the_hardware_and_answers_its_reading():
    fw, _ = boot(3)
    out = fw.handle(aim_cmd(3))
    assert names(out) == ["ACK"] and ack_of(out)["Reason"] == AckReason.none
    assert not moves(out) and fw.state == State.idle and fw.session == 1  # adopted
    # swing out to -150 and back (trapezoid: 150/180 + 0.25 s each way) + 50 ms settle
    (t,) = of(out, SetTimer)
    assert t.name == "probe_aim" and t.after == pytest.approx(2 * (150 / 180 + 0.25) + 0.05)
    out = fw.handle(TimerExpired("probe_aim", 2.2))
    assert out == [ReadBoundaryAt(-150.0, 0.5774)]       # the firmware never reads the world
    out = fw.handle(BoundaryRead(True))
    (r,) = sent(out)
    assert r.name == "PROBE_RESULT" and r.signals == {
        "Session": 1, "Outcome": ProbeOutcome.ok, "Contact": 0, "Boundary": 1, "Angle": -150.0,
        "Turn": -2, "Seq": 9}
    assert fw.aim is None and fw.state == State.idle
    again = fw.handle(aim_cmd(3))                        # a repeat: answered as before
    assert names(again) == ["ACK", "PROBE_RESULT"] and sent(again)[1] == r
    assert not of(again, SetTimer) and not of(again, ReadBoundaryAt)


def test_station_probe_swing_is_timed_from_the_limits_given_at_boot():
    slow = LinkParams(ActuatorParams(max_speed_dps=90.0, accel_dps2=180.0, settle_time_s=0.2))
    fw = Firmware()
    fw.handle(PowerOn(HardwareState(chain_in=LineValue(3), params=slow)))
    (t,) = of(fw.handle(aim_cmd(3, aim=60.0)), SetTimer)
    assert t.after == pytest.approx(2 * slow.actuator.move_time(60.0) + 0.2)
    assert t.after == pytest.approx(2 * (60 / 90 + 90 / 180) + 0.2)
    # held: one swing, then the strip's read time from the same boot parameters, no settle
    slow = LinkParams(slow.actuator, sensor=SensorParams(read_time_s=0.03))
    fw = Firmware()
    fw.handle(PowerOn(HardwareState(chain_in=LineValue(3), params=slow)))
    (t,) = of(fw.handle(frame("PROBE_CMD", 3, Session=1, Seq=4, Turn=1, Aim=60.0,
                              Station=0.5, Flags=FLAG_PROBE_AIM | FLAG_PROBE_HOLD)), SetTimer)
    assert t.after == pytest.approx(60 / 90 + 90 / 180 + 0.03)


def test_held_station_probe_swings_one_way_and_the_next_motion_starts_from_its_aim():
    """Flags.hold: the free link swings out to the aim only (lifted above the folded layer:
    SwingAbove) and stays, reading the strip on arrival (the sensor's read time, no settle
    window); the next probe swings from there, the fold too (its deadline says so), and a
    repeat of the command swings nothing."""
    a = LinkParams().actuator
    read = LinkParams().sensor.read_time_s
    assert read == 0.002
    fw, _ = boot(3)
    out = fw.handle(frame("PROBE_CMD", 3, Session=1, Seq=9, Turn=-2, Aim=-150.0,
                          Station=0.5774, Flags=FLAG_PROBE_AIM | FLAG_PROBE_HOLD))
    assert names(out) == ["ACK"] and of(out, SwingAbove) == [SwingAbove(-150.0)]
    (t,) = of(out, SetTimer)
    assert t.name == "probe_aim" and t.after == pytest.approx(a.move_time(150.0) + read)
    assert fw.angle == -150.0 and not moves(out)          # no move in the lattice plane
    assert fw.handle(TimerExpired("probe_aim")) == [ReadBoundaryAt(-150.0, 0.5774)]
    (r,) = sent(fw.handle(BoundaryRead(False)))
    assert r.signals["Angle"] == -150.0 and fw.state == State.idle
    # the next held probe, 90 degrees on: timed from -150, not from straight
    out = fw.handle(frame("PROBE_CMD", 3, Session=1, Seq=10, Turn=-1, Aim=-60.0,
                          Station=0.5774, Flags=FLAG_PROBE_AIM | FLAG_PROBE_HOLD))
    (t,) = of(out, SetTimer)
    assert t.after == pytest.approx(a.move_time(90.0) + read)
    assert of(out, SwingAbove) == [SwingAbove(-60.0)]
    fw.handle(TimerExpired("probe_aim"))
    fw.handle(BoundaryRead(True))
    again = fw.handle(frame("PROBE_CMD", 3, Session=1, Seq=10, Turn=-1, Aim=-60.0,
                            Station=0.5774, Flags=FLAG_PROBE_AIM | FLAG_PROBE_HOLD))
    assert names(again) == ["ACK", "PROBE_RESULT"] and not of(again, SwingAbove)
    # the fold to +60 moves 120 degrees from the held aim: its motion deadline says so
    out = fw.handle(fold_cmd(3, seq=11, turn=1))
    assert of(out, SetActuatorTarget) == [SetActuatorTarget(60.0)]
    (t,) = [x for x in of(out, SetTimer) if x.name == "motion"]
    assert t.after == pytest.approx(1.5 * a.move_time(120.0) + 0.05 + 0.25)
    # without hold the link swings back: no SwingAbove, two swings timed
    fw, _ = boot(3)
    out = fw.handle(aim_cmd(3, aim=-60.0))
    assert not of(out, SwingAbove) and fw.angle == 0.0


def test_station_probe_busy_refusals_and_late_readings():
    fw, _ = boot(3)
    fw.handle(aim_cmd(3, seq=1))
    # while it swings: another probe, a fold are busy; a reading nobody asked for is ignored
    assert ack_of(fw.handle(aim_cmd(3, seq=2)))["Reason"] == AckReason.busy
    assert ack_of(fw.handle(fold_cmd(3, seq=3)))["Reason"] == AckReason.busy
    assert fw.handle(BoundaryRead(True)) == [] and fw.counters["late_hw_event"] == 1
    fw.handle(TimerExpired("probe_aim"))
    assert fw.handle(TimerExpired("probe_aim")) == [] and fw.counters["stale_timer"] == 1
    assert names(fw.handle(BoundaryRead(False))) == ["PROBE_RESULT"]
    assert fw.handle(BoundaryRead(False)) == [] and fw.counters["late_hw_event"] == 2
    # a latched link cannot swing
    fw2, _ = folded(4, contact=True)
    assert ack_of(fw2.handle(aim_cmd(4)))["Reason"] == AckReason.bad_state


# ------------------------------------------------------------------------------------------
# ESTOP, NMT, status
# ------------------------------------------------------------------------------------------
def _in_state(st):
    if st == State.wait_node:
        return boot(None)[0]
    if st == State.idle:
        return boot(3)[0]
    if st == State.holding_plan:
        return holding(3, TURNS)[0]
    if st == State.armed:
        fw = holding(3, TURNS)[0]
        fw.handle(nmt(NmtCommand.start, session=1))
        return fw
    fw = holding(4, TURNS)[0]
    fw.handle(fold_done(3))
    if st == State.moving:
        return fw
    fw.handle(LatchContact(True))
    fw.handle(ActuatorArrived(120.0))
    if st == State.settling:
        return fw
    fw.handle(ActuatorSettled(120.0))
    if st == State.latching:
        return fw
    if st == State.folded:
        fw.handle(LatchEngaged(True))
        return fw
    if st == State.fault:
        fw.handle(TimerExpired("latch"))
        return fw
    raise AssertionError(st)


ALL = [State.wait_node, State.idle, State.holding_plan, State.armed, State.moving,
       State.settling, State.latching, State.folded, State.fault]


@pytest.mark.parametrize("st", ALL)
def test_estop_from_every_state_holds(st):
    fw = _in_state(st)
    assert fw.state == st
    out = fw.handle(frame("ESTOP", Reason=2, Culprit=7, Session=9))
    assert fw.state == State.estopped and of(out, HoldActuator) and not moves(out)
    assert not sent(out)
    out = fw.handle(frame("ESTOP", Reason=0))
    assert of(out, HoldActuator) and fw.counters["estop_repeat"] == 1
    fw.check()
    # nothing moves it until cleared
    for ev in (fold_done(3), fold_cmd(4), probe_cmd(4), nmt(NmtCommand.start, session=1)):
        assert not moves(fw.handle(ev))
    assert fw.state == State.estopped


def test_estop_with_node_field_still_honoured():
    fw = _in_state(State.moving)
    arb, data = C.encode("ESTOP", {"Reason": 0}, 0)
    fw.handle(FrameReceived(arb | 77, data))
    assert fw.state == State.estopped


def test_clear_fault_and_estop():
    fw = _in_state(State.fault)
    out = fw.handle(nmt(NmtCommand.clear_fault, node=4, session=1))
    (e,) = sent(out)
    assert e.name == "EMCY" and e.signals["FaultCode"] == FaultCode.none
    assert fw.state == State.holding_plan and fw.fault_code == FaultCode.none
    # without a key, an ESTOP is lifted only by a clear_fault addressed to the link, of the
    # session it held when stopped (docs/security.md: session-bound recovery)
    fw2 = _in_state(State.folded)
    fw2.handle(frame("ESTOP", Reason=0))
    for ev in (nmt(NmtCommand.clear_fault), nmt(NmtCommand.clear_fault, session=1),
               nmt(NmtCommand.clear_fault, node=4), nmt(NmtCommand.clear_fault, node=4,
                                                           session=3)):
        fw2.handle(ev)
        assert fw2.state == State.estopped and fw2.estop_latched
    out = fw2.handle(nmt(NmtCommand.clear_fault, node=4, session=1))
    assert fw2.state == State.folded and not fw2.estop_latched and ack_of(out)["Reason"] == 0
    fw3 = _in_state(State.moving)
    fw3.handle(frame("ESTOP", Reason=0))
    out = fw3.handle(nmt(NmtCommand.clear_fault, node=4, session=1))
    assert fw3.state == State.holding_plan and not moves(out)


def test_nmt_stop_holds_motion():
    fw = _in_state(State.moving)
    out = fw.handle(nmt(NmtCommand.stop))
    assert of(out, HoldActuator) and fw.state == State.holding_plan
    fw2 = _in_state(State.armed)
    fw2.handle(nmt(NmtCommand.stop))
    assert fw2.state == State.holding_plan


@pytest.mark.parametrize("st", [State.armed, State.moving, State.settling, State.latching])
def test_without_a_key_recovery_commands_are_refused_while_folding(st):
    fw = _in_state(st)
    node = fw.node
    for cmd in (NmtCommand.release_latch, NmtCommand.clear_fault, NmtCommand.reset):
        out = fw.handle(nmt(cmd, node=node, session=1))
        assert not of(out, RequestReboot) and not of(out, ReleaseLatch) and not moves(out)
        assert ack_of(out)["Reason"] == AckReason.busy, cmd
        assert not fw.handle(nmt(cmd, session=1))   # broadcast: no answer, no effect
    assert fw.state == st and fw.counters["recovery_refused"] == 6


def test_without_a_key_nmt_carries_the_session():
    fw = _in_state(State.armed)
    for sess in (0, 2):  # start of session 0 no longer means "any"
        fw2 = _in_state(State.holding_plan)
        fw2.handle(nmt(NmtCommand.start, session=sess))
        assert fw2.state == State.holding_plan, sess
    # set_heartbeat and enumerate come before a session: 0 is fine; another session is not
    fw.handle(nmt(NmtCommand.set_heartbeat, session=0, param=5000, param2=1000))
    assert fw.hb_idle_s == 5.0
    fw.handle(nmt(NmtCommand.set_heartbeat, session=6, param=7000, param2=1000))
    assert fw.hb_idle_s == 5.0 and fw.counters["nmt_bad_session"] == 1


def test_nmt_reset_requests_reboot():
    fw = _in_state(State.folded)
    assert not of(fw.handle(nmt(NmtCommand.reset, node=4)), RequestReboot)   # session 0
    out = fw.handle(nmt(NmtCommand.reset, node=4, session=1))
    assert of(out, RequestReboot) and of(out, HoldActuator)


def test_nmt_addressing_and_unknown():
    fw = _in_state(State.idle)
    assert not fw.handle(nmt(NmtCommand.identify, node=9))
    assert fw.counters["foreign"] == 1
    out = fw.handle(nmt(NmtCommand.identify, node=3))
    assert names(out) == ["STATUS"]
    # a command outside the value table does not decode: counted, never answered
    arb, data = C.encode("NMT", {"Command": 9}, 3)
    _assert_no_effect(fw, FrameReceived(arb, bytes([200]) + data[1:]), "bad_value")


def test_heartbeat_config_and_timer():
    fw = _in_state(State.holding_plan)
    out = fw.handle(nmt(NmtCommand.set_heartbeat, param=60000, param2=500))
    assert [a.after for a in of(out, SetTimer) if a.name == "hb"] == [60.0]
    out = fw.handle(TimerExpired("hb", now=61.0))
    (h,) = sent(out)
    assert h.name == "HEARTBEAT" and h.signals["State"] == State.holding_plan
    assert h.signals["Uptime"] == 61
    assert [a.after for a in of(out, SetTimer)] == [60.0]
    out = fw.handle(fold_done(2))
    assert [a.after for a in of(out, SetTimer) if a.name == "hb"] == [0.5]  # active period


def test_idle_heartbeat_off_by_default():
    fw = _in_state(State.holding_plan)
    assert fw.hb_idle_s == 0
    assert sent(fw.handle(TimerExpired("hb"))) == []  # no hb mode armed in idle: nothing


def test_status_request():
    fw = _in_state(State.folded)
    out = fw.handle(frame("STATUS_REQ", 4, Seq=42, Session=1))
    (s,) = sent(out)
    assert s.signals["Seq"] == 42 and s.signals["State"] == State.folded
    assert s.signals["PlanOk"] == 1 and s.signals["Turn"] == 2 and s.signals["Latch"] == 2
    assert names(fw.handle(frame("STATUS_REQ", 0, Seq=1))) == ["STATUS"]
    assert not fw.handle(frame("STATUS_REQ", 5, Seq=1))


# ------------------------------------------------------------------------------------------
# bad frames
# ------------------------------------------------------------------------------------------
def _assert_no_effect(fw, ev, counter):
    before = (fw.state, fw.session, fw.plan_ok, fw.node, fw.op)
    out = fw.handle(ev)
    assert not sent(out) and not moves(out), out
    assert (fw.state, fw.session, fw.plan_ok, fw.node, fw.op) == before
    assert fw.counters[counter] >= 1, dict(fw.counters)
    fw.check()


@pytest.mark.parametrize("st", [State.wait_node, State.holding_plan, State.moving, State.folded])
def test_bad_frames_counted_never_acted_on(st):
    fw = _in_state(st)
    node = fw.node or 3
    arb_fc, data_fc = C.encode("FOLD_CMD", {"Session": 1, "Seq": 1, "Turn": 1}, node)
    cases = [
        (FrameReceived(make_id(0x1FF, node), b"\x00" * 8), "bad_unknown_id"),  # unknown function
        (FrameReceived(0x7FF, b""), "bad_unknown_id"),                       # 11-bit-looking id
        (FrameReceived(arb_fc, data_fc[:2]), "bad_length"),             # short
        (FrameReceived(arb_fc, data_fc + b"\x00"), "bad_length"),       # long
        (FrameReceived(arb_fc, bytes([0x01, 0x01, 0x03])), "bad_value"),  # Turn = 3
        (FrameReceived(arb_fc, bytes([0x01, 0x01, 0xFE])), "bad_value"),  # Turn = -2? no: 254
        (FrameReceived(-5, b"\x00"), "bad_unknown_id"),
        (FrameReceived(1 << 40, b"\x00"), "bad_unknown_id"),
    ]
    for ev, counter in cases:
        if ev.data == bytes([0x01, 0x01, 0xFE]):
            continue  # -2 is a valid turn
        _assert_no_effect(fw, ev, counter)
    # error / remote / 11-bit frames through a bus Frame
    for f in (Frame(arb_fc, data_fc, is_error=True), Frame(arb_fc, data_fc, is_remote=True),
              Frame(arb_fc & 0x7FF, data_fc, is_extended=False)):
        _assert_no_effect(fw, FrameReceived(f.arbitration_id, f.data, frame=f), "bad_not_data")
    # a bad plan chunk (raw turn 4 is not -2..2)
    bad_chunk = (0x01 | (4 << 4)).to_bytes(8, "little")
    _assert_no_effect(fw, FrameReceived(make_id(Fn.PLAN_CHUNK, 0), bad_chunk), "bad_frames")
    assert fw.counters["bad_frames"] >= 9


def test_other_links_traffic_ignored():
    fw = _in_state(State.holding_plan)
    for name, sig in (("STATUS", {"State": 2}), ("HEARTBEAT", {"State": 2}),
                      ("BOOTUP", {"State": 2}), ("ACK", {"Function": 32}),
                      ("EMCY", {"FaultCode": 1}), ("CHAIN_REPORT", {"Kind": 1}),
                      ("PROBE_RESULT", {}), ("BOUNDARY_EVENT", {})):
        _assert_no_effect(fw, frame(name, 2, **sig), "link_traffic")


def test_garbage_chunk_session_zero():
    fw = _in_state(State.idle)
    data = (0).to_bytes(8, "little")  # session 0: does not decode
    _assert_no_effect(fw, FrameReceived(make_id(Fn.PLAN_CHUNK, 3), data), "bad_frames")
    out = fw.handle(ChunkReceived(3, data))  # the shell's chunk event too
    assert out == [] and fw.dl is None


def test_chunk_index_beyond_plan_ignored():
    fw, _ = boot(3)
    fs = plan_frames(TURNS, 1)
    fw.handle(FrameReceived(fs[0].arbitration_id, fs[0].data))
    fw.handle(FrameReceived(make_id(Fn.PLAN_CHUNK, 5), fs[1].data))
    assert fw.counters["chunk_out_of_range"] == 1
    for f in fs[1:]:
        fw.handle(FrameReceived(f.arbitration_id, f.data))
    assert fw.plan_ok


def test_unknown_event_counted():
    fw = _in_state(State.idle)
    state = fw.state
    assert fw.handle(object()) == []  # no action, no state change, only counted
    assert fw.state == state
    assert fw.counters["unknown_event"] == 1


def test_latched_link_in_position_reports_folded_without_moving():
    fw, _ = folded(4, contact=True)
    download(fw, TURNS, session=2)
    fw.handle(nmt(NmtCommand.stop))
    out = fw.handle(fold_done(3, session=2))
    assert moves(out) == [] and names(out) == ["FOLD_DONE"] and fw.state == State.folded
    assert sent(out)[0].signals["Session"] == 2

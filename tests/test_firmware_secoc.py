"""A link with a key acts only on host frames whose AUTH verifies with a fresh freshness value.

Event in, action out, as tests/test_firmware_sm.py: the host is a ``bus.secoc.Authenticator``
(the frames it sends), the rogue is this file (frames without the key, and replays of the
host's own frames). docs/security.md has the scheme; the rule tables are in docs/firmware.md.
"""
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus.codec import plan_crc, plan_frames
from bus.protocol import AckReason, Fn, Latch, NmtCommand, State, function_of, node_of
from bus.secoc import Authenticator
from link_firmware.events import (
    ActuatorArrived,
    ActuatorSettled,
    BoundaryRead,
    CancelTimer,
    EngageLatch,
    FrameReceived,
    LatchContact,
    LatchEngaged,
    ReadBoundaryAt,
    Reboot,
    ReleaseLatch,
    RequestReboot,
    SendFrame,
    SetActuatorTarget,
    SetTimer,
    SwingAbove,
    TimerExpired,
)
from link_firmware.firmware import FirmwareConfig
from link_firmware.testing import (
    KEY,
    boot,
    download,
    feed,
    frame,
    holding,
    hw,
    moves,
    names,
    of,
    sent,
    signed,
)

TURNS = [1, -1, 2, 0, 1]
# two 12-turn plans with the same CRC-32 (found by a birthday search): a CRC is no signature
CRC_TWIN_A = [2, -2, 0, 1, -1, 0, -2, -1, 0, -2, -2, -2]
CRC_TWIN_B = [-1, 2, 0, 2, -1, 0, 2, 0, 0, -2, 1, -1]


def host(epoch=1, key=KEY):
    return Authenticator(key, epoch)


def fold_cmd(h, node=3, seq=1, turn=1, session=1):
    return signed(h, "FOLD_CMD", node, Session=session, Flags=0, Seq=seq, Turn=turn)


def nmt(h, cmd, node=0, session=1, **kw):
    return signed(h, "NMT", node, Command=int(cmd), Session=session, **kw)


def raw(events):
    """The frames of ``events`` without their AUTH (what a forger without the key can send)."""
    return [e for e in events if function_of(e.arbitration_id) != Fn.AUTH]


def rebooted(fw):
    return fw.handle(Reboot(hw(fw.node), now=1.0, reason=2))


# ------------------------------------------------------------------------------------------
# commands
# ------------------------------------------------------------------------------------------
def test_a_command_acts_only_once_its_auth_verifies_in_either_order():
    h = host()
    fw, _ = boot(3, key=KEY)
    evs = fold_cmd(h, turn=2)
    assert [function_of(e.arbitration_id) for e in evs] == [Fn.NMT, Fn.AUTH, Fn.FOLD_CMD, Fn.AUTH]
    assert feed(fw, evs[:2]) == [] and fw.auth.epoch == 1           # the epoch opens
    assert fw.handle(evs[2]) == [] and fw.state == State.idle       # FOLD_CMD alone: waits
    out = fw.handle(evs[3])
    assert moves(out) == [120.0] and names(out) == ["ACK"] and fw.state == State.moving
    # the AUTH first (a controller sends a node's frames by priority), the frame after
    fw2, _ = boot(3, key=KEY)
    feed(fw2, evs[:2])
    assert fw2.handle(evs[3]) == []
    assert moves(fw2.handle(evs[2])) == [120.0]


def test_frames_without_a_valid_auth_never_act():
    h, rogue = host(), host(key=bytes(16))              # the rogue's key is not the links'
    fw, _ = holding(3, TURNS, host=h)
    attempts = [
        raw(fold_cmd(h, seq=2, turn=2)),                # no AUTH at all
        fold_cmd(rogue, seq=3, turn=2),                 # an AUTH made with another key
        nmt(rogue, NmtCommand.reset, node=3),
        nmt(rogue, NmtCommand.drop_plan, node=3),
        signed(rogue, "PROBE_CMD", 3, Session=1, Seq=4, Turn=1, Flags=1),
    ]
    # a genuine AUTH, its frame changed in one bit (the turn): the MAC covers ID and data
    good = fold_cmd(h, seq=5, turn=-1)
    arb, data = good[0].arbitration_id, bytearray(good[0].data)
    data[2] ^= 0x02
    attempts.append([FrameReceived(arb, bytes(data)), good[1]])
    for evs in attempts:
        out = feed(fw, evs)
        assert not moves(out) and not sent(out) and not of(out, RequestReboot), evs
    assert fw.state == State.holding_plan and fw.plan_ok and fw.counters["auth_bad_mac"] == 0
    assert fw.counters["authenticated"] == 2  # the host's PLAN_BEGIN and PLAN_END
    assert fw.auth.unmatched() >= 1             # forged frames just wait, bounded, never act


def test_a_replayed_pair_of_an_earlier_moment_is_refused():
    h = host()
    fw, _ = boot(3, key=KEY)
    first = fold_cmd(h, seq=1, turn=1)
    feed(fw, first)
    feed(fw, [ActuatorArrived(60.0), ActuatorSettled(60.0)])
    assert fw.state == State.folded
    feed(fw, nmt(h, NmtCommand.release_latch, node=3))       # (nothing latched)
    # the rogue recorded the FOLD_CMD and its AUTH; after a later command it replays them
    feed(fw, fold_cmd(h, seq=2, turn=0))
    feed(fw, [ActuatorArrived(0.0), ActuatorSettled(0.0)])
    out = feed(fw, first[-2:])
    assert not moves(out) and not sent(out) and fw.counters["auth_replayed"] == 1
    # a genuine retry (same frame, a new AUTH) is answered as a repeat, never moves again
    again = fold_cmd(h, seq=2, turn=0)
    out = feed(fw, again)
    assert names(out) == ["ACK", "FOLD_DONE"] and not moves(out)


def test_freshness_survives_a_reboot_and_epochs_only_grow():
    h = host(epoch=7)
    fw, _ = boot(3, key=KEY)
    cmd = fold_cmd(h, seq=1, turn=1)
    feed(fw, cmd)
    rebooted(fw)  # RAM is lost; the epoch and the window are not (non-volatile)
    assert fw.state == State.idle and fw.auth.epoch == 7
    assert not moves(feed(fw, cmd[-2:]))                    # the replay after the reboot
    assert moves(feed(fw, fold_cmd(h, seq=2, turn=2))) == [120.0]
    # an older epoch never opens again, not even with the right key; a newer one does, and
    # every frame of the old epoch is dead from then on
    h = host(epoch=7)
    fw2, _ = boot(3, key=KEY)
    feed(fw2, fold_cmd(h, seq=1, turn=1))
    old = host(epoch=3)
    assert not moves(feed(fw2, fold_cmd(old, seq=9, turn=-1)))
    assert fw2.counters["auth_stale_epoch"] == 1 and fw2.auth.epoch == 7
    new = host(epoch=8)
    feed(fw2, nmt(new, NmtCommand.identify))
    assert fw2.auth.epoch == 8
    late = fold_cmd(h, seq=5, turn=2)                       # made in epoch 7, sent now
    assert not moves(feed(fw2, late[-2:]))


def test_the_window_takes_reordered_values_once():
    h = host()
    fw, _ = boot(3, key=KEY)
    a = fold_cmd(h, seq=1, turn=1)      # fv 2 (fv 1 is the open_session)
    b = signed(h, "STATUS_REQ", 3, Session=1, Seq=2)                  # not authenticated
    c = nmt(h, NmtCommand.set_heartbeat, node=3, session=1, Param=1000, Param2=2000)  # fv 3
    assert len(b) == 1
    out = feed(fw, [a[0], a[1], c[0], c[1]])   # open_session, its AUTH, set_heartbeat + AUTH
    assert fw.hb_idle_s == 1.0 and names(out) == ["ACK"]
    out = feed(fw, a[2:])                      # the FOLD_CMD, fv 2, after fv 3: still fresh
    assert moves(out) == [60.0]
    assert not feed(fw, a[2:])                 # but only once


# ------------------------------------------------------------------------------------------
# duplicated AUTH frames (a sender's retransmission after a late error, a gateway's copies)
# ------------------------------------------------------------------------------------------
def _session_events(h):
    """A plan download, an addressed NMT, a FOLD_CMD and the host's resend of it (the same
    frame, a new AUTH): every kind of pairing, plan AUTH frames included."""
    evs = []
    for f in plan_frames(TURNS, 1):
        evs += [FrameReceived(a, d) for a, d in h.protect(f.arbitration_id, f.data)]
    evs += nmt(h, NmtCommand.set_heartbeat, node=3, session=1, Param=1000, Param2=2000)
    evs += fold_cmd(h, seq=1, turn=2) + fold_cmd(h, seq=1, turn=2)
    return evs


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_every_copy_of_an_auth_is_refused_and_counted_once_and_changes_nothing(data):
    """Each AUTH frame heard 1 to 3 times, the copies anywhere after it: the link does exactly
    what it does without them, and counts every copy once as a replay (none waits)."""
    h = host()
    evs = _session_events(h)
    clean, _ = boot(3, key=KEY)
    want = [feed(clean, [e]) for e in evs]
    auths = [i for i, e in enumerate(evs) if function_of(e.arbitration_id) == Fn.AUTH]
    copies = {i: data.draw(st.lists(st.integers(i, len(evs) - 1), max_size=2), label=str(i))
              for i in auths}
    fw, _ = boot(3, key=KEY)
    got = []
    for i, e in enumerate(evs):
        got.append(feed(fw, [e]))
        for j, ks in copies.items():
            for k in ks:
                if k == i:
                    assert feed(fw, [evs[j]]) == []
    assert got == want
    assert fw.counters["auth_replayed"] == sum(len(ks) for ks in copies.values())
    assert fw.auth.unmatched() == clean.auth.unmatched() == 0
    assert fw.counters["authenticated"] == clean.counters["authenticated"]


def test_a_copy_of_an_auth_never_takes_the_resend_of_its_frame():
    """Before: a copy of a command's AUTH waited for a frame; the host's resend of the
    command (the same frame) paired with it, was refused as a replay, and its own AUTH then
    waited for nothing. After a reboot (the AUTH frames heard are RAM) the copy waits again,
    is refused when the resend comes, and the resend pairs with its own AUTH."""
    h = host()
    fw, _ = boot(3, key=KEY)
    first = fold_cmd(h, seq=1, turn=1)
    feed(fw, [*first, ActuatorArrived(60.0), ActuatorSettled(60.0)])
    assert fw.state == State.folded
    assert feed(fw, first[-1:]) == [] and fw.counters["auth_replayed"] == 1
    assert fw.auth.unmatched() == 0
    again = fold_cmd(h, seq=1, turn=1)
    assert names(feed(fw, again)) == ["ACK", "FOLD_DONE"]    # answered as a repeat
    # RAM lost: the copy waits in its slot; the resend's frame is refused with it, kept for
    # its own AUTH
    fw.auth.forget_pending()
    assert feed(fw, first[-1:]) == [] and fw.auth.unmatched() == 1
    third = fold_cmd(h, seq=1, turn=1)
    assert feed(fw, third[:1]) == [] and fw.counters["auth_replayed"] == 2
    assert names(feed(fw, third[1:])) == ["ACK", "FOLD_DONE"] and fw.auth.unmatched() == 0


# ------------------------------------------------------------------------------------------
# plans
# ------------------------------------------------------------------------------------------
def test_an_authenticated_plan_needs_a_signed_begin_or_end():
    h = host()
    frames = plan_frames(TURNS, 1)
    evs = []
    for f in frames:
        evs += [FrameReceived(a, d) for a, d in h.protect(f.arbitration_id, f.data)]
    kinds = [(function_of(e.arbitration_id), node_of(e.arbitration_id)) for e in evs]
    assert kinds[:4] == [(Fn.NMT, 0), (Fn.AUTH, 0), (Fn.PLAN_BEGIN, 0), (Fn.PLAN_CHUNK, 0)]
    begin_auth, end_auth = evs[4], evs[6]                 # after the chunk; after PLAN_END
    assert kinds[4:] == [(Fn.AUTH, 0), (Fn.PLAN_END, 0), (Fn.AUTH, 0)]
    for signature in (begin_auth, end_auth):
        fw, _ = boot(3, key=KEY)
        feed(fw, [e for e in evs if e is not begin_auth and e is not end_auth])
        assert not fw.plan_ok                          # neither signed: it waits
        fw.handle(signature)                              # either one signs the plan
        assert fw.plan_ok and fw.own_turn == TURNS[1] and fw.state == State.holding_plan


def test_a_forged_chunk_with_the_same_crc_is_caught_by_the_digest():
    assert plan_crc(CRC_TWIN_A) == plan_crc(CRC_TWIN_B) and CRC_TWIN_A != CRC_TWIN_B
    forged = plan_frames(CRC_TWIN_B, 1)[1]           # the rogue's chunk 0, in first
    # without a key the CRC-32 is all a link can check: it takes the rogue's turns
    fw0, _ = boot(2)
    fw0.handle(FrameReceived(forged.arbitration_id, forged.data))
    download(fw0, CRC_TWIN_A)
    assert fw0.plan_ok and fw0.own_turn == CRC_TWIN_B[0] != CRC_TWIN_A[0]
    # with a key, the host's PLAN_END covers the digest: the plan is refused and asked again
    h = host()
    fw, _ = boot(2, key=KEY)
    fw.handle(FrameReceived(forged.arbitration_id, forged.data))
    out = download(fw, CRC_TWIN_A, host=h)
    out += fw.handle(TimerExpired("nack"))
    assert not fw.plan_ok and fw.counters["plan_digest_mismatch"] == 1
    assert any(d.name == "ACK" and d.signals["Reason"] == AckReason.bad_crc for d in sent(out))
    download(fw, CRC_TWIN_A, host=h)                 # the host sends it again
    assert fw.plan_ok and fw.own_turn == CRC_TWIN_A[0]


def test_a_replayed_plan_of_an_earlier_epoch_is_refused():
    old = host(epoch=1)
    fw, _ = boot(3, key=KEY)
    recorded = []
    for f in plan_frames([2] * 5, 2):
        recorded += [FrameReceived(a, d) for a, d in old.protect(f.arbitration_id, f.data)]
    new = host(epoch=2)
    download(fw, TURNS, session=1, host=new)
    assert fw.plan_ok and fw.session == 1
    feed(fw, recorded)                   # session 2 is "newer" than 1: only the epoch says no
    assert fw.session == 1 and fw.own_turn == TURNS[1] and fw.counters["plans"] == 1


# ------------------------------------------------------------------------------------------
# emergency stop and recovery
# ------------------------------------------------------------------------------------------
def test_an_estop_holds_until_an_authenticated_clear_even_across_reboots():
    h = host()
    fw, _ = holding(4, TURNS, host=h)
    feed(fw, nmt(h, NmtCommand.start))
    feed(fw, [frame("FOLD_DONE", 3, Session=1, Angle=0.0, Turn=0, Seq=0)])
    assert fw.state == State.moving
    out = fw.handle(frame("ESTOP", Reason=0))             # ESTOP: never authenticated
    assert fw.state == State.estopped and fw.estop_latched and not moves(out)
    clear = nmt(h, NmtCommand.clear_fault, node=4)
    forgeries = [raw(clear), nmt(host(key=bytes(16)), NmtCommand.clear_fault, node=4),
                 raw(nmt(h, NmtCommand.reset, node=4)), raw(nmt(h, NmtCommand.release_latch))]
    for evs in forgeries:
        feed(fw, evs)
        assert fw.state == State.estopped
    out = rebooted(fw)                                    # a watchdog reboot: still stopped
    assert fw.state == State.estopped and sent(out)[0].signals["State"] == State.estopped
    assert not moves(feed(fw, fold_cmd(h, node=4, turn=2)))   # (authentic, but estopped)
    out = feed(fw, clear)
    assert fw.state == State.idle and not fw.estop_latched and names(out) == ["ACK"]
    fw.handle(frame("ESTOP", Reason=0))
    feed(fw, clear[-2:])                                  # that clear, replayed: refused
    assert fw.state == State.estopped


def test_authenticated_recovery_commands_work_while_folding():
    h = host()
    fw, _ = holding(3, TURNS, host=h)
    feed(fw, nmt(h, NmtCommand.start))
    feed(fw, [frame("FOLD_DONE", 2, Session=1, Angle=0.0, Turn=0, Seq=0)])
    assert fw.state == State.moving
    assert not of(feed(fw, raw(nmt(h, NmtCommand.reset, node=3))), RequestReboot)
    assert of(feed(fw, nmt(h, NmtCommand.reset, node=3)), RequestReboot)
    # the session is checked too: the host of this epoch with another session is refused
    fw2, _ = holding(3, TURNS, host=h)
    out = feed(fw2, nmt(h, NmtCommand.reset, node=3, session=4))
    assert not of(out, RequestReboot) and sent(out)[0].signals["Reason"] == AckReason.bad_session


def test_release_latch_needs_the_session_and_a_valid_auth():
    h = host()
    fw, _ = boot(3, key=KEY)
    feed(fw, fold_cmd(h, turn=1))
    feed(fw, [LatchContact(True), ActuatorArrived(60.0), ActuatorSettled(60.0),
              LatchEngaged(True)])
    assert fw.state == State.folded and fw.latch == Latch.engaged
    assert not of(feed(fw, raw(nmt(h, NmtCommand.release_latch, node=3))), ReleaseLatch)
    assert not of(feed(fw, nmt(h, NmtCommand.release_latch, node=3, session=0)), ReleaseLatch)
    assert of(feed(fw, nmt(h, NmtCommand.release_latch, node=3)), ReleaseLatch)


@pytest.mark.parametrize("key", [None, KEY])
def test_estop_cancels_a_station_probe_in_flight(key):
    h = host()
    fw, _ = boot(3, key=key)
    cmd = signed(h, "PROBE_CMD", 3, Session=1, Seq=9, Turn=-2, Flags=2, Aim=-150.0,
                 Station=0.5)
    feed(fw, cmd if key else raw(cmd))
    assert fw.aim is not None
    out = fw.handle(frame("ESTOP", Reason=0))
    assert CancelTimer("probe_aim") in out and fw.aim is None
    assert fw.handle(TimerExpired("probe_aim")) == []        # a timer already on its way
    assert fw.handle(BoundaryRead(True)) == []               # a reading already on its way
    assert not of(out, ReadBoundaryAt) and "PROBE_RESULT" not in names(out)
    assert fw.counters["probe_cancelled"] == 1


# ------------------------------------------------------------------------------------------
# property: a rogue's frames, mixed into the host's, change nothing the link does
# ------------------------------------------------------------------------------------------
MOTION = (SetActuatorTarget, ReleaseLatch, RequestReboot, EngageLatch, ReadBoundaryAt,
          SwingAbove)


def _script(h):
    """A genuine life of link 3: download, start, the pipeline, a re-fold, a latch, its
    release, a station probe, a reset."""
    evs = download_events(h, TURNS)
    evs += nmt(h, NmtCommand.start)
    evs += [frame("FOLD_DONE", 2, Session=1, Angle=0.0, Turn=0, Seq=0),
            ActuatorArrived(-60.0), ActuatorSettled(-60.0)]
    evs += fold_cmd(h, seq=3, turn=1)
    evs += [LatchContact(True), ActuatorArrived(60.0), ActuatorSettled(60.0), LatchEngaged(True)]
    evs += nmt(h, NmtCommand.release_latch, node=3)
    evs += [LatchEngaged(False)]
    evs += signed(h, "PROBE_CMD", 3, Session=1, Seq=4, Turn=0, Flags=2, Aim=30.0, Station=0.5)
    evs += [TimerExpired("probe_aim"), BoundaryRead(True)]
    evs += nmt(h, NmtCommand.reset, node=3)
    return evs


def download_events(h, turns, session=1):
    out = []
    for f in plan_frames(turns, session):
        out += [FrameReceived(a, d) for a, d in h.protect(f.arbitration_id, f.data)]
    return out


ROGUE_KEY = bytes(range(16, 32))


def _rogue_events(draw_kind, genuine_so_far, rogue):
    """One rogue burst: forged frames (no AUTH, or another key's), or replays."""
    k = draw_kind
    if k == 0:
        return raw(fold_cmd(rogue, seq=99, turn=-2))
    if k == 1:
        return fold_cmd(rogue, seq=98, turn=2)
    if k == 2:
        return nmt(rogue, NmtCommand.reset, node=3)
    if k == 3:
        return raw(nmt(rogue, NmtCommand.clear_fault, node=3))
    if k == 4:
        return signed(rogue, "PROBE_CMD", 3, Session=1, Seq=97, Turn=1, Flags=1)
    host_frames = [e for e in genuine_so_far if isinstance(e, FrameReceived)]
    return host_frames[-6:]  # a replay of the host's last frames, AUTH frames included


@settings(max_examples=int(os.environ.get("FW_PROP_EXAMPLES", "200")) // 2, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), st.integers(0, 5)), max_size=8,
                unique_by=lambda b: b[0]))
def test_a_rogue_mixed_into_the_host_changes_nothing_the_link_does(bursts):
    # one burst per gap: a frame waits for its AUTH with at most 3 others of its kind (4 in
    # all); more forged frames in one gap push it out, a denial of service (docs/security.md)
    genuine = _script(host())
    a, _ = boot(3, key=KEY)
    want = [x for ev in genuine for x in a.handle(ev) if isinstance(x, MOTION)]
    assert len(want) >= 6
    b, _ = boot(3, key=KEY)
    rogue = host(key=ROGUE_KEY)
    at = {}
    for pos, kind in bursts:
        at.setdefault(min(pos, len(genuine)), []).append(kind)
    got = []
    for i in range(len(genuine) + 1):
        for kind in at.get(i, []):
            for ev in _rogue_events(kind, genuine[:i], rogue):
                got += [x for x in b.handle(ev) if isinstance(x, MOTION)]
        if i < len(genuine):
            got += [x for x in b.handle(genuine[i]) if isinstance(x, MOTION)]
        b.check()
    assert got == want


def test_a_command_waiting_when_the_epoch_opens_acts_then():
    """open_session lost here; its AUTH, the FOLD_CMD and its AUTH came: they wait. The
    host's resend of open_session loses its AUTH: its frame pairs with the first AUTH, the
    epoch opens, and the FOLD_CMD waiting acts at once (once: its retry is a duplicate)."""
    h = host()
    evs = fold_cmd(h, node=5, seq=1, turn=1)       # open_session + AUTH, FOLD_CMD + AUTH
    fw, _ = boot(5, key=KEY)
    assert not moves(feed(fw, evs[1:])) and fw.auth.epoch == 0
    reopen = [FrameReceived(a, d) for a, d in h.open_session()]
    assert moves(feed(fw, reopen[:1])) == [60.0]
    assert fw.auth.epoch == 1
    assert moves(feed(fw, [reopen[1], *fold_cmd(h, node=5, seq=1, turn=1)])) == []
    assert fw.counters["epochs_opened"] == 1    # the FOLD_CMD and its retry: 2 verified
    assert fw.counters["authenticated"] == 2


@settings(max_examples=300, deadline=None)
@given(st.permutations(range(8)), st.lists(st.booleans(), min_size=8, max_size=8))
def test_any_half_of_either_pair_lost_or_late_the_command_acts_once_iff_both_pairs_came(
        order, kept):
    """The host's first try (open_session pair, FOLD_CMD pair) and its resend (both pairs
    again, fresh freshness values), any of the 8 frames lost, the rest in any order: the link
    folds exactly once if one open_session frame, one open_session AUTH, one FOLD_CMD and one
    of its AUTH frames came, else not at all."""
    h = host()
    first = fold_cmd(h, node=5, seq=1, turn=1)
    again = [FrameReceived(a, d) for a, d in h.open_session()] + \
        fold_cmd(h, node=5, seq=1, turn=1)
    evs = first + again                            # 0 open, 1 AUTH, 2 FOLD_CMD, 3 AUTH, ...
    fw, _ = boot(5, key=KEY)
    came = [i for i in order if kept[i]]
    got = moves(feed(fw, [evs[i] for i in came]))
    opened = {i % 4 for i in came} >= {0, 1}
    commanded = {i % 4 for i in came} >= {2, 3}
    assert got == ([60.0] if opened and commanded else [])
    assert fw.auth.epoch == (1 if opened else 0)


def test_a_link_without_the_epoch_keeps_asking_at_the_pace_of_the_hosts_resends():
    """16 no_epoch nacks in a row at most (a forger's AUTH flood), then one a second: a link
    that stopped asking for good would never get the epoch if the host's open_sessions after
    its nacks were lost."""
    bcast = nmt(host(), NmtCommand.start)[3]        # the AUTH of a broadcast NMT start
    fw, _ = boot(7, key=KEY)

    def ask(t):
        fw.handle(FrameReceived(bcast.arbitration_id, bcast.data, timestamp=t))
        return names(fw.handle(TimerExpired("epoch_nack", t + 0.01)))
    assert sum(len(ask(1.0)) for _ in range(40)) == 16
    assert ask(1.5) == []                           # half a second: no credit yet
    assert ask(2.6) == ["ACK"]
    assert ask(2.7) == []
    # the host's resends, seconds apart, each get their nack: 30 more after the 16
    assert [len(ask(10.0 + 6 * i)) for i in range(30)] == [1] * 30
    assert fw.counters["nack_no_epoch"] == 16 + 1 + 30


@pytest.mark.parametrize("node, plan_slot, epoch_slot", [
    (1, 1, 1), (31, 31, 31), (32, 32, 0), (33, 33, 1), (64, 32, 0), (95, 63, 31),
    (511, 63, 31), (512, 32, 32), (1023, 63, 63), (8000, 32, 15 * 32),
    (70_000, 48, 16 + 31 * 32)])
def test_plan_nacks_and_no_epoch_nacks_wait_their_own_slots(node, plan_slot, epoch_slot):
    # plan nacks: nodes 1..31 a slot each, the rest behind them (32 + node % 32), so that
    # node 1's nacks silence thousands of links; no_epoch nacks: node % 32, many links asking
    # early (one rule for both left 9 links asking instead of 40+ in
    # test_faults_auth_loss.py, and enumeration under rxloss=0.1 needed a retry in 3 of 7 seeds
    # instead of 1 of 5, tests/test_enumeration_runs.py: the host reopens per nack heard);
    # beyond node 511 a class's links wait a round of 32 slots per 16 (at most 31 rounds)
    slot = FirmwareConfig().nack_slot_s
    bcast = nmt(host(), NmtCommand.start)[3]        # an AUTH, and no epoch here
    fw, _ = boot(node, key=KEY)
    (t,) = [a for a in fw.handle(bcast) if isinstance(a, SetTimer) and a.name == "epoch_nack"]
    assert t.after == pytest.approx(epoch_slot * slot)
    plain, _ = boot(node)                           # no key: its plan nack's slot
    missing = plan_frames([1] * 60, 2)              # 3 chunks; the second one lost
    out = [a for f in missing if f.arbitration_id != missing[2].arbitration_id
           for a in plain.handle(FrameReceived(f.arbitration_id, f.data))]
    assert [a.after for a in out if isinstance(a, SetTimer) and a.name == "nack"] == \
        [pytest.approx(plan_slot * slot)]


def _epoch_nack_timer_of(fw, ev):
    (t,) = [a for a in fw.handle(ev) if isinstance(a, SetTimer) and a.name == "epoch_nack"]
    return t.after


def test_a_chain_of_400_links_asks_for_the_epoch_in_32_slots_all_of_a_class_at_once():
    """Up to 511 links the no_epoch slot is node % 32: the 12-13 links of a class nack at once,
    so that many are heard early (the adapter reopens per nack it hears, 20 ms apart)."""
    slot = FirmwareConfig().nack_slot_s
    bcast = nmt(host(), NmtCommand.start)[3]
    for node in range(1, 402):
        fw, _ = boot(node, key=KEY)
        assert _epoch_nack_timer_of(fw, bcast) == pytest.approx(node % 32 * slot)


def test_one_class_of_a_10k_chain_asks_16_at_once_then_only_links_still_without_it():
    """The 313 links of class 1 (node % 32 == 1) of a 10^4-link chain lose open_session: the
    16 of the first round nack in slot 1 (the exact frames below), where all 313 did before
    any heard another's. A later round is not silenced by an earlier round's nack (the
    open_session it draws may be lost there too): its links ask in their own slot if they
    still lack the epoch, and a link's nack silences the rest of its round."""
    slot = FirmwareConfig().nack_slot_s
    h = host()
    bcast = nmt(h, NmtCommand.start)[3]            # an AUTH, and no epoch at these links
    nodes = list(range(1, 10_001, 32))
    fws = {}
    after = {}
    for node in nodes:
        fws[node], _ = boot(node, key=KEY)
        after[node] = _epoch_nack_timer_of(fws[node], bcast)
    assert len(nodes) == 313
    assert [round(after[k] / slot) for k in nodes[::16]] == [1 + 32 * r for r in range(20)]
    first = [k for k in nodes if after[k] == min(after.values())]
    assert first == nodes[:16]

    def nack(k):
        return frame("ACK", k, Function=int(Fn.AUTH), Result=1, Session=0, Seq=0,
                     Reason=int(AckReason.no_epoch), Detail=0)

    def fire(ks):
        return [(a.arbitration_id, bytes(a.data)) for k in ks
                for a in fws[k].handle(TimerExpired("epoch_nack")) if isinstance(a, SendFrame)]
    assert fire(first) == [(nack(k).arbitration_id, nack(k).data) for k in first]
    later = nodes[16:]
    for k in later:                                # an earlier round's nack: kept
        assert fws[k].handle(nack(first[0])) == []
    # the adapter's open_session reaches all but two links of round 1 and one of round 5
    lost = {nodes[16], nodes[17], nodes[80]}
    reopen = [FrameReceived(a, d) for a, d in h.open_session()]
    for k in later:
        if k not in lost:
            feed(fws[k], reopen)
    assert fire(later) == [(nack(k).arbitration_id, nack(k).data) for k in sorted(lost)]
    assert sum(fw.counters["nack_no_epoch"] for fw in fws.values()) == 16 + 3
    assert sum(fw.counters["epoch_nack_kept"] for fw in fws.values()) == 313 - 16
    # within a round a link's nack silences the others, as in a chain of 400
    a, b = boot(nodes[20], key=KEY)[0], boot(nodes[21], key=KEY)[0]
    a.handle(bcast)
    assert CancelTimer("epoch_nack") in a.handle(nack(nodes[16]))
    b.handle(bcast)                                # with the epoch: any nack silences
    feed(b, reopen)
    assert CancelTimer("epoch_nack") in b.handle(nack(first[0]))


def test_a_link_that_lost_open_session_asks_for_it_once_per_slot():
    h = host()
    evs = fold_cmd(h, node=5, seq=1, turn=1)        # open_session + AUTH, FOLD_CMD + AUTH
    fw, _ = boot(5, key=KEY)
    out = feed(fw, evs[2:])                         # the open_session pair was lost here
    assert not moves(out) and fw.auth.epoch == 0
    (t,) = [a for a in out if isinstance(a, SetTimer) and a.name == "epoch_nack"]
    assert t.after == pytest.approx(5 * 0.0002)     # its slot: node % 32
    (n,) = sent(fw.handle(TimerExpired("epoch_nack")))
    assert n.name == "ACK" and n.signals["Function"] == Fn.AUTH
    assert n.signals["Reason"] == AckReason.no_epoch and n.signals["Result"] == 1
    # the host opens it again: the command waiting acts then, its retry is a duplicate
    assert moves(feed(fw, [FrameReceived(a, d) for a, d in h.open_session()])) == [60.0]
    assert fw.auth.epoch == 1
    assert moves(feed(fw, fold_cmd(h, node=5, seq=1, turn=1))) == []
    # another link's nack first: this one is dropped; and never more than 16 in a row
    bcast = nmt(host(), NmtCommand.start)[3]        # the AUTH of a broadcast NMT start
    fw2, _ = boot(7, key=KEY)
    fw2.handle(bcast)
    other = frame("ACK", 6, Function=int(Fn.AUTH), Result=1, Session=0, Seq=0,
                  Reason=int(AckReason.no_epoch), Detail=0)
    assert CancelTimer("epoch_nack") in fw2.handle(other)
    assert fw2.handle(TimerExpired("epoch_nack")) == []
    for _ in range(40):
        fw2.handle(bcast)
        fw2.handle(TimerExpired("epoch_nack"))
    assert fw2.counters["nack_no_epoch"] == 16

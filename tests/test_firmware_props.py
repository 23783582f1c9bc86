"""Property tests: random frame and event sequences never crash the firmware, never corrupt its
state, and never move the joint without a valid command."""
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus.codec import default_codec, plan_frames
from bus.protocol import FUNCTION_SHIFT, MAX_NODE, Fn, NmtCommand, State
from link_firmware.events import (
    ActuatorArrived,
    ActuatorSettled,
    ActuatorStalled,
    BoundaryChanged,
    ChainLineIn,
    FrameReceived,
    LatchContact,
    LatchEngaged,
    LineValue,
    PowerOn,
    Reboot,
    SendFrame,
    SetActuatorTarget,
    TimerExpired,
)
from link_firmware.firmware import Firmware
from link_firmware.states import Motion
from link_firmware.testing import boot, holding, hw

C = default_codec()
SPECS = list(C.by_name.values())
LINK_FNS = {int(f) for f in (Fn.EMCY, Fn.FOLD_DONE, Fn.PROBE_RESULT, Fn.BOUNDARY_EVENT, Fn.ACK,
                             Fn.STATUS, Fn.CHAIN_REPORT, Fn.HEARTBEAT, Fn.BOOTUP)}
N_EXAMPLES = int(os.environ.get("FW_PROP_EXAMPLES", "200"))
TURNS = [1, -1, 2, 0, 1, -2, 1]


@st.composite
def wellformed(draw, nodes=(0, 1, 2, 3, 4, 9), any_node=True, specs=SPECS):
    """A frame that decodes (random signal values within their ranges / value tables)."""
    spec = draw(st.sampled_from(specs))
    node = draw(st.sampled_from(nodes) | st.integers(0, MAX_NODE) if any_node
                else st.sampled_from(nodes))
    v = 0
    for s in spec.sigs:
        if s.allowed is not None:
            r = draw(st.sampled_from(sorted(s.allowed)))
        elif s.name == "Session":
            r = draw(st.sampled_from([0, 1, 1, 1, 2, 5, 15]) | st.integers(max(s.lo, 0), s.hi))
        else:
            r = draw(st.integers(s.lo, s.hi) if s.hi - s.lo < 64 else
                     st.sampled_from([s.lo, 0 if s.lo <= 0 <= s.hi else s.lo, s.hi]) |
                     st.integers(s.lo, s.hi))
        v |= (r & s.mask) << s.shift
    data = v.to_bytes(spec.length, "little")
    if draw(st.integers(0, 9)) == 0:  # sometimes corrupt a byte
        i = draw(st.integers(0, spec.length - 1))
        data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1:]
    return FrameReceived((spec.fn << FUNCTION_SHIFT) | node, data)


garbage = st.builds(FrameReceived, st.integers(-10, 1 << 30), st.binary(max_size=9))
plan_frame = st.sampled_from([FrameReceived(f.arbitration_id, f.data)
                              for s in (1, 2) for f in plan_frames(TURNS, s)])
angles = st.floats(-200, 200, allow_nan=False)
hw_event = st.one_of(
    st.builds(ActuatorArrived, angles), st.builds(ActuatorSettled, angles),
    st.builds(ActuatorStalled, angles), st.builds(LatchContact, st.booleans()),
    st.builds(LatchEngaged, st.booleans()), st.builds(BoundaryChanged, st.booleans(), angles),
    st.builds(TimerExpired, st.sampled_from(["hb", "motion", "latch", "other"])))
chain_event = st.builds(ChainLineIn, st.none() | st.builds(
    LineValue, st.integers(-1, 12), st.none() | st.tuples(st.integers(0, 15),
                                                           st.integers(0, 2**32 - 1))))
boot_event = st.builds(lambda r, n, e, l: (Reboot if r else PowerOn)(hw(n, encoder=e, latch=l)),
                       st.booleans(), st.sampled_from([None, 1, 3]), angles, st.booleans())

NO_ESTOP = [m for m in SPECS if m.name != "ESTOP"]
turn = st.integers(-2, 2)
seq = st.integers(0, 255)
# commands that are valid for the links the sequences start from (nodes 1, 3, 4; session 1)
targeted = st.one_of(
    st.builds(lambda n, q, t, fl: frame_("FOLD_CMD", n, Session=1, Seq=q, Turn=t, Flags=fl),
              st.sampled_from([1, 3, 4]), seq, turn, st.integers(0, 3)),
    st.builds(lambda n, q, t, fl: frame_("PROBE_CMD", n, Session=1, Seq=q, Turn=t, Flags=fl),
              st.sampled_from([1, 3, 4]), seq, turn, st.integers(0, 1)),
    st.builds(lambda n, t: frame_("FOLD_DONE", n, Session=1, Turn=t, Angle=60.0 * t),
              st.sampled_from([2, 3]), turn),
    st.builds(lambda c, n: frame_("NMT", n, Command=c, Session=1),
              st.sampled_from([1, 1, 2, 5, 6, 7, 8, 9]), st.sampled_from([0, 3])),
    st.builds(lambda n, q: frame_("STATUS_REQ", n, Seq=q), st.sampled_from([0, 3]), seq))
on_target = st.one_of(st.builds(ActuatorArrived, turn.map(lambda t: 60.0 * t)),
                      st.builds(ActuatorSettled, turn.map(lambda t: 60.0 * t)),
                      st.builds(LatchEngaged, st.just(True)),
                      st.builds(LatchContact, st.booleans()))
estop = st.integers(0, 3).map(lambda i: frame_("ESTOP", 0, Reason=0) if i == 0 else
                               frame_("STATUS_REQ", 3, Seq=i))

any_event = st.one_of(targeted, targeted, targeted, targeted, on_target, on_target, on_target,
                      on_target, on_target,
                      wellformed(specs=NO_ESTOP), wellformed(specs=NO_ESTOP), garbage, plan_frame,
                      hw_event, chain_event, boot_event, estop)


def frame_(name, node, **sig):
    arb, data = C.encode(name, sig, node)
    return FrameReceived(arb, data)


def start(kind: int) -> Firmware:
    if kind == 0:
        return boot(None)[0]
    if kind == 1:
        return boot(3)[0]
    if kind == 2:
        return holding(3, TURNS)[0]
    if kind == 3:
        return holding(1, TURNS)[0]
    return holding(4, TURNS, tail=True)[0]


def decoded(ev):
    if not isinstance(ev, FrameReceived):
        return None
    try:
        return C.decode(ev.arbitration_id, ev.data)
    except Exception:
        return None


def allows_move(pre, ev, d) -> bool:
    """Oracle: may this event (given the state before it) legitimately start a motion?"""
    node, session, plan_ok, op, head, state, _probe = pre
    if state in (State.estopped, State.fault, State.boot, State.wait_node):
        return False
    if isinstance(ev, (ActuatorSettled, ActuatorStalled)):
        # a probe's return swing, or a pipeline fold held back during the probe
        return op in (Motion.probe, Motion.probe_return)
    if d is None or node is None:
        return False
    s = d.signals
    if d.fn in (Fn.FOLD_CMD, Fn.PROBE_CMD):
        return d.node == node and s["Session"] != 0 and (session in (0, s["Session"]))
    if d.fn == Fn.FOLD_DONE:
        return d.node == node - 1 and plan_ok and s["Session"] == session
    if d.fn == Fn.NMT:
        return (s["Command"] == NmtCommand.start and head and plan_ok and d.node in (0, node)
                and s["Session"] in (0, session))
    return False


def check_step(fw, ev, out, pre, counts=None):
    fw.check()
    d = decoded(ev)
    if counts is not None and isinstance(ev, FrameReceived):
        # every frame is counted exactly once: received (decoded) or bad
        rx, bad = counts
        assert (fw.counters["rx"] - rx, fw.counters["bad_frames"] - bad) == (
            (1, 0) if d is not None else (0, 1)), (ev, d, dict(fw.counters))
    for a in out:
        if isinstance(a, SendFrame):
            m = C.decode(a.arbitration_id, a.data)  # everything we send decodes
            assert m.node == fw.node and m.fn in LINK_FNS, m
        if isinstance(a, SetActuatorTarget):
            assert allows_move(pre, ev, d), (pre, ev, d)
            assert -180.0 <= a.angle_deg <= 180.0


def snapshot(fw):
    return (fw.node, fw.session, fw.plan_ok, fw.op, fw.is_head, fw.state, fw.probe)


def counts(fw):
    return fw.counters["rx"], fw.counters["bad_frames"]


def follow(fw):
    """The hardware doing what it was told: the next physically consistent event."""
    if fw.state == State.moving:
        return ActuatorArrived(fw.target)
    if fw.state == State.settling:
        return ActuatorSettled(fw.target + 0.01)
    if fw.state == State.latching:
        return LatchEngaged(True)
    return TimerExpired("hb")


@pytest.mark.slow
@settings(max_examples=N_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.integers(0, 4), st.data())
def test_random_sequences_never_crash_or_move_without_command(kind, data):
    fw = start(kind)
    n = data.draw(st.integers(0, 80), label="length")
    for _ in range(n):
        ev = data.draw(st.one_of(any_event, st.just("follow"), st.just("follow")), label="event")
        if ev == "follow":
            ev = follow(fw)
        pre = snapshot(fw)
        c = counts(fw) if not isinstance(ev, (PowerOn, Reboot)) else None
        out = fw.handle(ev)
        check_step(fw, ev, out, pre, c)


invalid_frame = st.one_of(garbage, wellformed(nodes=(0, 5, 7, 100, 65535, MAX_NODE),
                                              any_node=False))


@settings(max_examples=N_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.integers(2, 4), st.lists(invalid_frame, max_size=80))
def test_foreign_frames_never_move_a_holding_link(kind, frames):
    """Frames addressed to other nodes, garbage and other sessions: a link holding its plan
    (node 3 or 4, head is node 1) never moves and keeps its plan."""
    fw = start(kind)
    node, session, crc = fw.node, fw.session, fw.plan_crc
    for ev in frames:
        d = decoded(ev)
        if d is not None and d.fn in (Fn.NMT, Fn.PLAN_BEGIN, Fn.PLAN_END, Fn.PLAN_CHUNK,
                                      Fn.ESTOP) and d.node == 0:
            continue  # broadcasts are for everyone: not foreign
        pre = snapshot(fw)
        c = counts(fw)
        out = fw.handle(ev)
        check_step(fw, ev, out, pre, c)
        assert not any(isinstance(a, SetActuatorTarget) for a in out)
    assert (fw.node, fw.session, fw.plan_crc) == (node, session, crc)
    assert fw.state in (State.holding_plan, State.estopped)  # an ESTOP is always honoured

"""Bad frames (issue 8): the firmware and the host are fed random and malformed frames.

No crash, no state corruption, every frame counted. ``FAULT_FUZZ_EXAMPLES`` sets the number of
hypothesis examples per test (CI default 150; ``python bench/faults.py --fuzz 10000`` runs
10^4). Frames: random IDs and payloads of 0..8 bytes (and longer), known messages with a wrong
length, reserved bits set or values outside their tables, and well-formed frames of the
functions only links send, from other nodes.
"""
import os

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus.codec import DecodeError, default_codec
from bus.protocol import FUNCTION_SHIFT, MAX_NODE, Fn, Latch, State, make_id, node_of
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation, HostConfig, HostCore
from host_planner.host.core import FrameIn, SendFrame
from link_firmware.events import (
    ActuatorArrived,
    ActuatorSettled,
    FrameReceived,
    LatchContact,
    SetActuatorTarget,
)
from link_firmware.testing import boot, frame, holding

C = default_codec()
N_EXAMPLES = int(os.environ.get("FAULT_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=N_EXAMPLES, deadline=None, derandomize=N_EXAMPLES <= 1000,
                suppress_health_check=list(HealthCheck))
SPECS = list(C.by_name.values())
LINK_SPECS = [m for m in SPECS if m.name in ("EMCY", "FOLD_DONE", "PROBE_RESULT",
                                              "BOUNDARY_EVENT", "ACK", "STATUS", "CHAIN_REPORT",
                                              "HEARTBEAT", "BOOTUP")]
TURNS = [1, -1, 2, 0, 1, -2, 1]


def decodes(arb, data) -> bool:
    try:
        C.decode(arb, data)
        return True
    except DecodeError:
        return False


@st.composite
def malformed(draw):
    """A frame that does not decode: random, wrong length, reserved bits, bad values."""
    kind = draw(st.integers(0, 3))
    spec = draw(st.sampled_from(SPECS))
    node = draw(st.integers(0, MAX_NODE))
    arb = (spec.fn << FUNCTION_SHIFT) | node
    if kind == 0:
        arb = draw(st.integers(0, 0x1FFFFFFF) | st.integers(-5, 1 << 32))
        data = draw(st.binary(max_size=8) | st.binary(min_size=9, max_size=64))
    elif kind == 1:
        n = draw(st.integers(0, 8).filter(lambda n: n != spec.length) |
                 st.integers(9, 64))
        data = draw(st.binary(min_size=n, max_size=n))
    elif kind == 2:
        v = draw(st.integers(0, (1 << (8 * spec.length)) - 1)) | (spec.reserved or 0)
        data = v.to_bytes(spec.length, "little")
    else:
        data = draw(st.binary(min_size=spec.length, max_size=spec.length))
    if decodes(arb, data):  # a random payload that happens to be valid: make it too long
        data = bytes(data) + b"\0" * (9 - len(data))
    return arb, bytes(data)


@st.composite
def link_frame(draw, not_node=None):
    """A well-formed frame of a function only links send, from some node (not ``not_node``)."""
    spec = draw(st.sampled_from(LINK_SPECS))
    node = draw(st.integers(0, MAX_NODE).filter(lambda k: k != not_node))
    v = 0
    for s in spec.sigs:
        if s.allowed is not None:
            r = draw(st.sampled_from(sorted(s.allowed)))
        else:
            r = draw(st.integers(s.lo, s.hi))
        v |= (r & s.mask) << s.shift
    return (spec.fn << FUNCTION_SHIFT) | node, v.to_bytes(spec.length, "little")


def fw_snapshot(fw):
    return (fw.state, fw.node, fw.session, fw.plan_ok, fw.own_turn, fw.plan_crc, fw.angle,
            fw.latch, fw.op, fw.folded_turn, fw.fault_code, fw.target)


def fw_in_state(which: str):
    fw, _ = holding(3, TURNS)
    if which == "idle":
        fw, _ = boot(3)
    elif which == "unnumbered":
        fw, _ = boot(None)
    elif which in ("moving", "latching", "folded"):
        fw.handle(frame("FOLD_DONE", 2, Session=1, Latch=0, Contact=0, Boundary=0, Angle=0.0,
                        Turn=0, Seq=0))
        if which != "moving":
            fw.handle(ActuatorArrived(60.0 * TURNS[1]))
            if which == "latching":
                fw.handle(LatchContact(True))
            fw.handle(ActuatorSettled(60.0 * TURNS[1]))
    elif which == "estopped":
        fw.handle(frame("ESTOP", 0, Reason=0, Session=0, Culprit=0))
    return fw


STATES = ["unnumbered", "idle", "holding", "moving", "latching", "folded", "estopped"]


@FUZZ
@given(st.sampled_from(STATES), st.lists(malformed(), min_size=1, max_size=30))
def test_firmware_malformed_frames_change_nothing_and_are_counted(which, frames):
    fw = fw_in_state(which)
    before = fw_snapshot(fw)
    bad0, rx0 = fw.counters["bad_frames"], fw.counters["rx"]
    estops = 0
    for arb, data in frames:
        out = fw.handle(FrameReceived(arb, data))
        assert not any(isinstance(a, SetActuatorTarget) for a in out)
        fw.check()
        estops += 0 <= arb <= 0x1FFFFFFF and (arb >> FUNCTION_SHIFT) == Fn.ESTOP
    assert fw.counters["bad_frames"] - bad0 == len(frames)   # each one counted, once
    assert fw.counters["rx"] == rx0
    if estops:
        # fail-safe: the ESTOP ID stops the link whatever its payload
        assert fw.state == State.estopped
    else:
        assert fw_snapshot(fw) == before


@FUZZ
@given(st.sampled_from(STATES), st.lists(link_frame(not_node=3), min_size=1, max_size=30))
def test_firmware_ignores_other_links_frames(which, frames):
    fw = fw_in_state(which)
    before = fw_snapshot(fw)
    for arb, data in frames:
        out = fw.handle(FrameReceived(arb, data))
        assert not any(isinstance(a, SetActuatorTarget) for a in out)
        if (arb >> FUNCTION_SHIFT) == Fn.FOLD_DONE and node_of(arb) == 2:
            return  # its predecessor's FOLD_DONE: the pipeline (tested elsewhere)
        fw.check()
    assert fw_snapshot(fw) == before
    assert fw.counters["rx"] >= len(frames)


@FUZZ
@given(st.sampled_from(STATES), st.lists(st.one_of(malformed(), link_frame()), max_size=40))
def test_firmware_any_frames_keep_it_consistent(which, frames):
    fw = fw_in_state(which)
    for arb, data in frames:
        fw.handle(FrameReceived(arb, data))
        fw.check()


# --------------------------------------------------------------------------------------------
# the host
# --------------------------------------------------------------------------------------------
PLAN = strip_plan(2)          # 9 links
X = Expectation.from_plan(PLAN)


def host_mid_fold():
    from bus.codec import plan_crc
    from bus.protocol import ChainKind
    core = HostCore(X, HostConfig())
    t = 0.0
    core.handle(__import__("host_planner.host.core", fromlist=["Start"]).Start(t))

    def feed(name, node, **sig):
        arb, data = C.encode(name, sig, node)
        return core.handle(FrameIn(t, arb, data))
    feed("CHAIN_REPORT", 9, Kind=int(ChainKind.enumerated), Session=0, Count=9, Crc=0)
    feed("CHAIN_REPORT", 9, Kind=int(ChainKind.plan_ready), Session=1, Count=9,
         Crc=plan_crc(X.turns))
    return core, feed


def done(feed, k):
    t = X.node_turn(k)
    c = X.contacts[k - 1]
    return feed("FOLD_DONE", k, Session=1, Latch=int(Latch.engaged if c else Latch.open),
                Contact=int(c), Boundary=0, Angle=60.0 * t, Turn=t, Seq=0)


def host_snapshot(core):
    return (core.phase, core.nxt, sorted(core.reports), sorted(core.pending), core.outcome)


@FUZZ
@given(st.lists(malformed(), min_size=1, max_size=30), st.integers(1, 8))
def test_host_malformed_frames_change_nothing_and_are_counted(frames, split):
    core, feed = host_mid_fold()
    for k in range(1, split + 1):
        done(feed, k)
    before = host_snapshot(core)
    bad0 = core.counters["bad_frames"]
    estop = False
    for arb, data in frames:
        out = core.handle(FrameIn(0.0, arb, data))
        estop |= 0 <= arb <= 0x1FFFFFFF and (arb >> FUNCTION_SHIFT) == Fn.ESTOP
        if not estop:
            assert out == []
    assert core.counters["bad_frames"] - bad0 == len(frames)
    if estop:
        # a malformed ESTOP ID stops the links (fail-safe): the host halts as well
        assert core.phase == "halting" and core.counters["forged_host_frames"] >= 1
        return
    assert host_snapshot(core) == before
    for k in range(split + 1, 10):
        done(feed, k)
    from host_planner.host.events import TimerFired
    core.handle(TimerFired(1.0, "settle"))  # "folded" after a quiet window
    assert core.outcome is not None and core.outcome.ok, core.outcome


@FUZZ
@given(st.lists(st.one_of(malformed(), link_frame()), max_size=40))
def test_host_any_frames_never_crash_and_never_fold_on_a_wrong_report(frames):
    core, feed = host_mid_fold()
    done(feed, 1)
    for arb, data in frames:
        out = core.handle(FrameIn(0.0, arb, data))
        for a in out:
            assert type(a).__name__ in ("SendFrame", "SetTimer", "CancelTimer", "Finished")
            if isinstance(a, SendFrame):
                C.decode(a.arbitration_id, a.data)  # the host only ever sends valid frames
    if core.outcome is not None and core.outcome.ok:
        assert core.check_structure() == []
    if core.outcome is not None and not core.outcome.ok:
        assert core.outcome.reason


def test_malformed_frames_on_the_bus_during_a_fold_are_counted_and_harmless():
    # a rogue sends frames that do not decode (wrong lengths, reserved bits) during a fold
    import random
    rng = random.Random(3)
    junk = []
    for _ in range(40):
        spec = rng.choice([m for m in SPECS if m.name != "ESTOP"])
        n = rng.choice([i for i in range(9) if i != spec.length])
        junk.append(((spec.fn << FUNCTION_SHIFT) | rng.randint(0, 40), rng.randbytes(n)))

    def setup(ctx):
        rogue = ctx.bus.attach("rogue")

        def tap(fr):
            if fr.arbitration_id == make_id(Fn.FOLD_DONE, 4):
                from bus.frame import Frame
                for arb, data in junk:
                    rogue.send(Frame(arb, data))
        ctx.bus.add_tap(tap)
    r = simulate(PLAN, setup=setup)
    assert r["ok"], r["reason"]
    assert r["faults"]["bad_frames"] == len(junk)  # the host hears all of them
    assert r["host"]["counters"].get("forged_host_frames", 0) == 0

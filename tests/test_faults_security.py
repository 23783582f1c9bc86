"""Security (docs/security.md): a rogue node on the simulated bus, whole runs and one link.

The rogue has no key. It sends forged host frames (NMT reset / clear_fault / release_latch /
start / drop_plan, FOLD_CMD, PROBE_CMD, PLAN_BEGIN / CHUNK / END) and replays the host's own
frames (with their AUTH frames, recorded off the bus) at chosen moments: mid-download, mid-fold,
after a safe halt, after an ESTOP. The host's own check of foreign host frames is off unless a
test says otherwise, so what holds here holds in the links. Every run is classified:

* nothing moves that the plan does not move: every joint ends at 0, at its plan angle, or held
  on its way between the two (an ESTOP holds a swing where it is);
* ``ok`` only with the plan's structure; a halt names its cause; nobody moves at the end.
"""
import random

import pytest

from bus.codec import default_codec, plan_crc, plan_frames
from bus.frame import Frame
from bus.protocol import MAX_NODE, AckReason, FaultCode, Fn, NmtCommand, State, function_of, make_id
from chainfold.sim import simulate
from chainfold.sim.outcome import classify as outcome_of
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation, HostConfig
from link_firmware.events import EngageLatch, HoldActuator, SetActuatorTarget
from link_firmware.firmware import LINK_FUNCTIONS, link_filters
from link_firmware.testing import boot, download, frame, holding, moves, sent

C = default_codec()
PLAN = strip_plan(4)       # 17 links
X = Expectation.from_plan(PLAN)
TURNS = [1, -1, 2, 0, 1, -2, 1]
QUIET = HostConfig(halt_on_foreign_host_frames=False)   # what the links do on their own


def plan_moves_only(r) -> None:
    """Every joint at 0, at its plan angle, or between the two."""
    s = r["_structure"]
    for k, a in enumerate(s.angles_deg, start=1):
        t = 60.0 * X.node_turn(k)
        assert min(0.0, t) - 1.0 <= a <= max(0.0, t) + 1.0, (k, a, t)
    assert not s.faults, s.faults


def classify(r):
    """'correct' or 'halted' (chainfold.sim.outcome: never 'wrong'), nothing moved off plan."""
    plan_moves_only(r)
    outcome = outcome_of(r, PLAN)
    assert outcome != "wrong", (r["outcome"], r["reason"], r["faults"]["moving_at_end"])
    return outcome


class Rogue:
    """A port without the key. It records every frame on the bus; ``at(when, frames)`` sends
    ``frames`` -- ``(name, node, signals)`` to forge, ``("replay", fn)`` to replay every
    recorded frame of function ``fn`` and the AUTH frames recorded with them -- once the frame
    ``when`` (an arbitration ID) first goes on the wire, ``delay`` seconds later."""

    def __init__(self):
        self.plans: list = []
        self.sent = 0
        self.snapshot = None

    def __call__(self, ctx):
        self.ctx = ctx
        self.port = ctx.bus.attach("rogue")
        self.log: list = []
        ctx.bus.add_tap(self._tap)
        return None

    def at(self, when, frames, delay=0.0, snapshot=False):
        self.plans.append((when, frames, delay, snapshot))
        return self

    def _tap(self, fr):
        self.log.append((fr.arbitration_id, bytes(fr.data)))
        for p in list(self.plans):
            if fr.arbitration_id == p[0]:
                self.plans.remove(p)
                self.ctx.loop.call_later(p[2], self._fire, p[1], p[3])

    def _fire(self, frames, snapshot):
        if snapshot:  # the world as it was when the rogue began
            self.snapshot = self.ctx.fleet.structure()
        for f in frames:
            if f[0] == "replay":
                wanted = {int(f[1]), int(Fn.AUTH)}
                out = [x for x in self.log if function_of(x[0]) in wanted]
            elif isinstance(f[0], str):
                name, node, sig = f
                out = [C.encode(name, sig, node)]
            else:
                out = [f]
            for arb, data in out:
                self.port.send(Frame(arb, data))
                self.sent += 1


def fd(k):
    return make_id(Fn.FOLD_DONE, k)


ESTOP_ID = make_id(Fn.ESTOP)
CHUNK_0 = make_id(Fn.PLAN_CHUNK)


def nmt(cmd, node=0, session=1, param=0):
    return ("NMT", node, dict(Command=int(cmd), Session=session, Param=param, Param2=0))


FORGED = {
    "reset": [nmt(NmtCommand.reset), nmt(NmtCommand.reset, node=6)],
    "clear_fault": [nmt(NmtCommand.clear_fault), nmt(NmtCommand.clear_fault, node=6)],
    "release_latch": [nmt(NmtCommand.release_latch), nmt(NmtCommand.release_latch, node=6)],
    "drop_plan": [nmt(NmtCommand.drop_plan)],
    "start_newer": [nmt(NmtCommand.start, session=2)],
    "fold_cmd": [("FOLD_CMD", 6, dict(Session=1, Flags=0, Seq=77, Turn=-X.node_turn(6))),
                 ("FOLD_CMD", 12, dict(Session=1, Flags=0, Seq=78, Turn=X.node_turn(12)))],
    "probe_cmd": [("PROBE_CMD", 3, dict(Session=1, Flags=1, Seq=79, Turn=2)),
                  ("PROBE_CMD", 14, dict(Session=1, Flags=2, Seq=80, Turn=1, Aim=40.0,
                                         Station=1.0))],
    "plan": [(f.arbitration_id, f.data) for f in plan_frames([1] * 16, 2)],
    "chunk": [(f.arbitration_id, f.data) for f in plan_frames([2] * 16, 1)[1:2]],
}
REPLAYED = {"nmt": [("replay", Fn.NMT)], "plan": [("replay", Fn.PLAN_BEGIN),
                                                  ("replay", Fn.PLAN_CHUNK),
                                                  ("replay", Fn.PLAN_END)]}


# --------------------------------------------------------------------------------------------
# whole runs: the moments
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("what", sorted(FORGED))
def test_forged_host_frames_mid_fold_move_nothing(what):
    rogue = Rogue().at(fd(5), FORGED[what], delay=0.2)
    r = simulate(PLAN, config=QUIET, setup=rogue)
    assert classify(r) == "correct", r["reason"]
    assert r["host"]["counters"]["forged_host_frames"] >= 1      # (the host heard them)
    if what != "chunk":  # (a chunk is not authenticated alone: it is a duplicate here)
        assert r["faults"]["link_auth"]["waiting"] >= 1           # the links never acted


@pytest.mark.parametrize("what", ["chunk", "plan", "drop_plan", "reset"])
def test_forged_frames_mid_download_cost_at_most_a_resend(what):
    rogue = Rogue().at(CHUNK_0, FORGED[what])
    r = simulate(PLAN, config=QUIET, setup=rogue)
    assert classify(r) == "correct", r["reason"]


def test_replayed_host_frames_mid_fold_are_refused():
    # the host's open_session, enumerate, start (with AUTH) and its whole download (with AUTH)
    rogue = Rogue().at(fd(8), REPLAYED["nmt"] + REPLAYED["plan"], delay=0.1)
    r = simulate(PLAN, config=QUIET, setup=rogue)
    assert classify(r) == "correct", r["reason"]
    assert r["faults"]["link_auth"]["refused"] >= 17 * 4          # every link, every frame


@pytest.mark.parametrize("what", ["reset", "clear_fault", "release_latch", "fold_cmd",
                                  "probe_cmd", "start_newer", "plan", "replay"])
def test_after_a_safe_halt_nothing_moves(what):
    # link 9's actuator sticks: the host halts the fold (ESTOP); half a second later the rogue
    # tries to un-stop the chain and move it
    frames = REPLAYED["nmt"] + REPLAYED["plan"] if what == "replay" else FORGED[what]
    rogue = Rogue().at(ESTOP_ID, frames, delay=0.5, snapshot=True)

    def setup(ctx):
        rogue(ctx)
        ctx.fleet.jam(9)
    r = simulate(PLAN, config=QUIET, setup=setup)
    assert classify(r) == "halted" and r["culprit"] == 9 and "stall" in r["reason"]
    assert rogue.sent >= 1 and rogue.snapshot is not None
    after = r["_structure"]
    assert after.angles_deg == rogue.snapshot.angles_deg and after.laid == rogue.snapshot.laid
    assert {sh.fw.state for sh in rogue.ctx.fleet} == {State.estopped}


def test_after_a_rogue_estop_only_the_host_can_recover():
    # the rogue stops the chain itself (an ESTOP is always honoured), then tries every
    # recovery and a replay of the host's frames: the links stay stopped
    frames = [("ESTOP", 0, dict(Reason=0, Session=0, Culprit=0))]
    rogue = Rogue().at(fd(4), frames, delay=0.05)
    attempts = [*FORGED["clear_fault"], *FORGED["reset"], *FORGED["release_latch"],
                *REPLAYED["nmt"]]
    rogue.at(fd(4), attempts, delay=0.6, snapshot=True)
    r = simulate(PLAN, config=QUIET, setup=rogue)
    assert classify(r) == "halted"
    after = r["_structure"]
    assert after.angles_deg == rogue.snapshot.angles_deg
    assert {sh.fw.state for sh in rogue.ctx.fleet} == {State.estopped}


def test_with_its_check_on_the_host_names_the_forgery():
    rogue = Rogue().at(fd(5), FORGED["release_latch"], delay=0.2)
    r = simulate(PLAN, setup=rogue)
    assert classify(r) == "halted"
    assert "this host did not send" in r["reason"] and "NMT" in r["reason"]


def test_rogue_spam_with_losses_never_moves_off_plan():
    rng = random.Random(5)
    outcomes = set()
    kinds = [*sorted(FORGED), "replay"]
    for i in range(8):
        frames = []
        for _ in range(4):
            k = rng.choice(kinds)
            frames += REPLAYED["nmt"] if k == "replay" else FORGED[k]
        cfg = HostConfig(halt_on_foreign_host_frames=bool(i % 2))
        rogue = Rogue().at(fd(rng.randint(1, 15)), frames, delay=rng.random())
        r = simulate(PLAN, seed=i, faults=f"loss={0.05 * (i % 3)}", config=cfg, setup=rogue)
        outcomes.add(classify(r))
        if not cfg.halt_on_foreign_host_frames:
            assert r["ok"], r["reason"]
    assert outcomes == {"correct", "halted"}


# --------------------------------------------------------------------------------------------
# links without a key: what the session rules alone hold
# --------------------------------------------------------------------------------------------
def test_links_listen_to_their_own_link_ids_and_report_forgeries():
    f = link_filters(7)
    for fn in LINK_FUNCTIONS:
        assert (make_id(fn, 7), 0x1FFFFFFF) in f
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
    for k in (1, 4, 9, 0xFFFF, MAX_NODE):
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
    from link_firmware.events import FrameReceived, TimerExpired
    out = fw.handle(FrameReceived(f.arbitration_id, f.data))
    assert not sent(out) and fw.own_turn == TURNS[1] and fw.plan_crc == crc
    # a newer session with a bad CRC never replaces the plan held
    pf = plan_frames([-2] * 7, 6)
    out = fw.handle(FrameReceived(*C.encode("PLAN_BEGIN", dict(Session=6, NTurns=7,
                                                               Crc=plan_crc(TURNS)), 0)))
    for fr in pf[1:-1]:
        out += fw.handle(FrameReceived(fr.arbitration_id, fr.data))
    out += fw.handle(TimerExpired("nack"))  # plan nacks wait for the link's slot
    assert any(d.name == "ACK" and d.signals["Reason"] == AckReason.bad_crc for d in sent(out))
    assert fw.session == 5 and fw.own_turn == TURNS[1] and fw.plan_crc == crc


def _folding(setup: str):
    """A link (node 3) in the state ``setup`` names, driven there by its events."""
    from link_firmware.events import (
        ActuatorArrived,
        ActuatorSettled,
        LatchContact,
        TimerExpired,
    )
    if setup == "unnumbered":
        return boot(None)[0]
    if setup == "idle":
        return boot(3)[0]
    fw, _ = holding(3, TURNS)
    if setup == "probing":
        fw.handle(frame("PROBE_CMD", 3, Session=1, Flags=1, Seq=4, Turn=1))
        return fw
    fw.handle(frame("NMT", 0, Command=int(NmtCommand.start), Session=1, Param=0, Param2=0))
    if setup == "holding":
        return fw
    fw.handle(frame("FOLD_DONE", 2, Session=1, Latch=0, Contact=0, Boundary=0, Angle=0.0,
                    Turn=0, Seq=0))
    if setup == "moving":
        return fw
    if setup in ("latching", "fault"):
        fw.handle(LatchContact(True))
    fw.handle(ActuatorArrived(-60.0))
    fw.handle(ActuatorSettled(-60.0))
    if setup == "fault":
        fw.handle(TimerExpired("latch"))  # the latch never seats
    assert fw.state == {"latching": State.latching, "folded": State.folded,
                        "fault": State.fault}[setup]
    return fw


@pytest.mark.parametrize("setup", ["idle", "holding", "moving", "latching", "folded", "fault",
                                   "probing", "unnumbered"])
def test_estop_is_always_honoured(setup):
    fw = _folding(setup)
    for sess in (0, 1, 9):
        out = fw.handle(frame("ESTOP", 0, Reason=0, Session=sess, Culprit=0))
        assert any(isinstance(a, HoldActuator) for a in out)
        assert not moves(out) and not any(isinstance(a, EngageLatch) for a in out)
    assert fw.state == State.estopped and fw.estop_latched
    # nothing moves it afterwards but the recovery of docs/security.md
    out = fw.handle(frame("FOLD_CMD", 3, Session=1, Flags=0, Seq=200, Turn=1))
    out += fw.handle(frame("FOLD_DONE", 2, Session=1, Latch=0, Contact=0, Boundary=0,
                           Angle=0.0, Turn=0, Seq=0))
    for cmd in (NmtCommand.clear_fault, NmtCommand.reset, NmtCommand.release_latch,
                NmtCommand.start):
        out += fw.handle(frame("NMT", 0, Command=int(cmd), Session=1, Param=0, Param2=0))
    assert not any(isinstance(a, SetActuatorTarget) for a in out)
    assert fw.state == State.estopped


def test_host_echo_of_its_own_frames_is_not_forgery():
    # loopback interfaces hand the host its own frames back: not a rogue
    from host_planner.host.core import FrameIn, HostCore, SendFrame, Start
    core = HostCore(X, HostConfig())
    out = core.handle(Start(0.0))
    nmt_ = next(a for a in out if isinstance(a, SendFrame))
    assert core.handle(FrameIn(0.001, nmt_.arbitration_id, nmt_.data)) == []
    assert core.counters["host_frames_echoed"] == 1 and core.outcome is None
    arb, data = C.encode("FOLD_CMD", dict(Session=1, Flags=0, Seq=3, Turn=1), 4)
    out = core.handle(FrameIn(0.002, arb, data))
    assert core.counters["forged_host_frames"] == 1
    assert [C.decode(a.arbitration_id, a.data).name for a in out
            if isinstance(a, SendFrame)] == ["ESTOP"]

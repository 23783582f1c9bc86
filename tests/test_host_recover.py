"""Recovery of a stopped chain (``chainfold host --recover``, host_planner/host/recover.py).

A chain of 17 simulated links halts (link 9's actuator sticks: the host stops everything); a
rogue without the key tries to lift the stop, forged and replayed; then the recovery host of a
newer epoch does. Whole runs on the simulated bus, virtual time; the CLI end to end over a
python-can virtual bus is tests/test_cli_recover.py.
"""
from __future__ import annotations

import asyncio
from collections import Counter

import pytest

from bus.clock import run_virtual
from bus.codec import default_codec
from bus.frame import Frame
from bus.protocol import Fn, NmtCommand, State, function_of, make_id
from bus.secoc import Authenticator, SecureBus
from chainfold.sim.plans import strip_plan
from chainfold.sim.rig import SimRig
from host_planner.host import Expectation, HostConfig, HostCore, HostShell
from host_planner.host.recover import RecoveryConfig, RecoveryCore
from link_firmware.sim import World

C = default_codec()
PLAN = strip_plan(4)       # 17 links
N = PLAN.n_links
EXPECT = Expectation.from_plan(PLAN)


def nmt(cmd, node=0, session=1):
    return Frame(*C.encode("NMT", dict(Command=int(cmd), Session=session, Param=0, Param2=0),
                           node))


class Tape:
    """Every frame on the bus, to replay (the rogue's recorder)."""

    def __init__(self, bus):
        self.frames: list[tuple[int, bytes]] = []
        bus.add_tap(lambda f: self.frames.append((f.arbitration_id, bytes(f.data))))

    def mark(self) -> int:
        return len(self.frames)

    def host_frames(self, since: int = 0) -> list[Frame]:
        return [Frame(a, d) for a, d in self.frames[since:]
                if function_of(a) in (Fn.NMT, Fn.AUTH)]


def states(rig) -> set:
    return {State(sh.fw.state).name for sh in rig.fleet}


async def halted(rig):
    """Fold the plan with link 9 jammed: the host halts it; every link estopped."""
    host = HostCore(EXPECT, HostConfig())
    shell = HostShell(host, rig.secure_bus(epoch=1))
    shell.attach()
    await rig.power_on()
    rig.fleet.jam(9)
    oc = await shell.run(600.0)
    await rig.linger(False)
    shell.close()                                 # the host that halted has gone
    assert not oc.ok and oc.culprit == 9 and "stall" in oc.reason
    assert states(rig) == {"estopped"}
    return rig.fleet.structure()


async def recover(rig, epoch: int, key: bytes | None = None, **cfg):
    core = RecoveryCore(RecoveryConfig(links=N, **cfg))
    bus = SecureBus(rig.bus, Authenticator(key or rig.key, epoch=epoch))
    shell = HostShell(core, bus, name=f"recover-{epoch}")
    try:
        return await shell.run(), core
    finally:
        shell.close()


def scenario(body):
    async def main():
        world = World.from_plan(PLAN, n_links=N)
        async with SimRig(N, world, seed=4) as rig:
            return await body(rig)
    return run_virtual(main())


def test_forged_and_replayed_recoveries_are_refused_the_real_one_is_not():
    async def body(rig):
        at_halt = await halted(rig)
        tape = Tape(rig.bus)
        rogue = rig.bus.attach("rogue")
        # forged: broadcast and addressed clear_fault, reset, release_latch of the session
        for cmd in (NmtCommand.clear_fault, NmtCommand.reset, NmtCommand.release_latch):
            rogue.send(nmt(cmd))
            for k in (1, 9, 17):
                rogue.send(nmt(cmd, node=k))
        await asyncio.sleep(1.0)
        assert states(rig) == {"estopped"}
        # the host's own frames of the fold (open_session, enumerate, start with AUTH)
        # replayed from an earlier tape: refused too
        oc, core = await recover(rig, epoch=2)
        assert oc.ok and oc.outcome == "recovered", oc.reason
        assert oc.reason == f"{N} of {N} links were stopped and are out of the stop " \
                            f"(1 clear_fault round)"
        s = core.summary()
        assert s["before"] == {"estopped": N} and s["still_stopped"] == []
        assert s["recovered"] == list(range(1, N + 1)) and s["silent"] == []
        assert states(rig) <= {"folded", "holding_plan"}
        after = rig.fleet.structure()
        assert after.angles_deg == at_halt.angles_deg     # a recovery moves nothing
        recovery = tape.host_frames(0)
        kinds = [(function_of(a.arbitration_id), C.decode(a.arbitration_id, bytes(a.data)).signals
                  .get("Command")) for a in recovery]
        assert (int(Fn.NMT), int(NmtCommand.open_session)) in kinds
        assert (int(Fn.NMT), int(NmtCommand.clear_fault)) in kinds
        # stopped again (anyone may stop it), then the recovery's frames replayed
        mark = tape.mark()
        rogue.send(Frame(*C.encode("ESTOP", dict(Reason=0, Session=0, Culprit=0), 0)))
        await asyncio.sleep(0.2)
        assert states(rig) == {"estopped"}
        for f in recovery:
            rogue.send(f)
        await asyncio.sleep(1.0)
        assert states(rig) == {"estopped"}
        assert tape.mark() > mark
        refused = rig.fleet.auth_summary()["refused"]
        assert refused >= N            # every link refused the replayed pair
        # a host with another key: nothing
        oc, core = await recover(rig, epoch=3, key=bytes(range(16)))
        assert not oc.ok and oc.cause == "still_stopped"
        assert oc.reason.startswith(f"links 1, 2, 3, 4, 5, 6, 7, 8 and {N - 8} more still "
                                    f"estopped after 3 clear_fault rounds")
        assert states(rig) == {"estopped"}
        # the real host again, a newer epoch: out of the stop
        oc, core = await recover(rig, epoch=4)
        assert oc.ok, oc.reason
        assert states(rig) <= {"folded", "holding_plan"}
    scenario(body)


def test_an_older_epoch_is_refused():
    async def body(rig):
        await halted(rig)
        oc, _core = await recover(rig, epoch=1, rounds=1)   # the halted host's own epoch
        assert not oc.ok and oc.cause == "still_stopped" and states(rig) == {"estopped"}
        oc, _core = await recover(rig, epoch=5)
        assert oc.ok
    scenario(body)


@pytest.mark.parametrize("rebooted", [[3, 9, 12], list(range(1, N + 1))])
def test_links_rebooted_while_stopped_stay_stopped_and_are_recovered(rebooted):
    async def body(rig):
        await halted(rig)
        for k in rebooted:
            rig.fleet.reboot(k)                  # a watchdog, a power cycle
        await asyncio.sleep(2.0)
        assert states(rig) == {"estopped"}       # the stop is in non-volatile memory
        assert {rig.fleet.firmware(k).session for k in rebooted} == {0}
        oc, core = await recover(rig, epoch=2)
        assert oc.ok, oc.reason
        assert core.round == 1 and core.counters["tx_NMT"] == 1   # session 1, from STATUS
        assert {sess for _st, sess, _f in core.before.values()} == {1}
        assert core.summary()["recovered"] == list(range(1, N + 1))
    scenario(body)


def test_a_lost_broadcast_is_cleared_link_by_link():
    async def body(rig):
        await halted(rig)

        dropped = []

        def drop(f):  # link 6 loses the first broadcast clear_fault (and the AUTH frames)
            if f.arbitration_id == make_id(Fn.NMT) and not dropped and \
                    f.data[0] == NmtCommand.clear_fault:
                dropped.append(f)
                rig.fleet.cut_off(6, duration=0.01)
        rig.bus.add_tap(drop)
        oc, core = await recover(rig, epoch=2)
        assert oc.ok, oc.reason
        assert oc.reason.endswith("(2 clear_fault rounds)")
        assert core.counters["tx_NMT"] == 3   # the broadcast; again and one to link 6
        assert core.summary()["recovered"] == list(range(1, N + 1))
    scenario(body)


@pytest.mark.parametrize("silent", [[17], [5, 6]])
def test_links_that_do_not_answer_are_named(silent):
    async def body(rig):
        await halted(rig)
        for k in silent:
            rig.fleet.cut_off(k)
        oc, core = await recover(rig, epoch=2)
        assert not oc.ok and oc.cause == "silent" and oc.culprit == silent[0]
        who = f"link {silent[0]}" if len(silent) == 1 else "links 5, 6"
        assert oc.reason == f"{who} of {N} did not answer STATUS_REQ; the others are out " \
                            f"of the stop"
        assert core.summary()["silent"] == silent
    scenario(body)


def test_nothing_to_recover_and_nobody_there():
    async def body(rig):
        await rig.power_on()
        oc, _ = await recover(rig, epoch=2)
        assert oc.ok and oc.reason == f"nothing to recover: {N} links answered, none stopped"
        for k in range(1, N + 1):
            rig.fleet.cut_off(k)
        oc, core = await recover(rig, epoch=3)
        assert not oc.ok and oc.cause == "silent" and core.counters["tx_STATUS_REQ"] == 3
        assert oc.reason == "no link answered STATUS_REQ (3 asked, 0.5 s each): is the chain " \
                            "powered and on this bus?"
    scenario(body)


def test_a_forged_status_is_reported_by_the_link_it_impersonates():
    async def body(rig):
        await halted(rig)
        rogue = rig.bus.attach("rogue")

        def forge(f):  # the rogue answers every STATUS_REQ for link 9: "holding_plan"
            if function_of(f.arbitration_id) == Fn.STATUS_REQ:
                rogue.send(Frame(*C.encode("STATUS", dict(
                    State=int(State.holding_plan), Session=1, Angle=0.0, Latch=0, Contact=0,
                    Boundary=0, PlanOk=1, Turn=0, Seq=f.data[0], FaultCode=0), 9)))
        rig.bus.add_tap(forge)
        oc, core = await recover(rig, epoch=2)
        assert not oc.ok and oc.cause == "forged" and oc.culprit == 9
        assert oc.reason.startswith("link 9: another node sends STATUS frames with its ID")
        assert core.summary()["impersonated"] == [9]
    scenario(body)


def test_any_frames_at_the_recovery_core_never_crash_and_never_command_more():
    """Random frames (any ID, any length, any bytes) with the timers: the core sends only
    STATUS_REQ and NMT clear_fault, never raises, and ends with an outcome."""
    import random

    from host_planner.host.events import FrameIn, SendFrame, SetTimer, Start, TimerFired
    rng = random.Random(15)
    seen = Counter()
    for _case in range(200):
        core = RecoveryCore(RecoveryConfig(links=rng.choice([None, 2, 3])))
        now, timers, sent = 0.0, {}, []

        def run(acts, sent=sent, timers=timers):
            for a in acts:
                if type(a) is SendFrame:
                    sent.append(a)
                elif type(a) is SetTimer:
                    timers[a.name] = a.at
        run(core.handle(Start(now)))
        for _ in range(rng.randrange(1, 60)):
            now += rng.random() * 0.1
            if rng.random() < 0.2 and timers:
                name = min(timers, key=timers.get)
                now = max(now, timers.pop(name))
                run(core.handle(TimerFired(now, name)))
                continue
            if rng.random() < 0.5:   # a well-formed STATUS of a random node and state
                arb, data = C.encode("STATUS", dict(
                    State=rng.choice([8, 8, 3, 10, 9, rng.randrange(11)]),
                    Session=rng.randrange(16), Angle=0.0, Latch=rng.randrange(4), Contact=0,
                    Boundary=0, PlanOk=1, Turn=0, Seq=1, FaultCode=rng.randrange(14)),
                    rng.randrange(1, (core.cfg.links or 4) + 1))
            else:
                arb = rng.randrange(1 << 29)
                data = bytes(rng.randrange(256) for _ in range(rng.randrange(9)))
            run(core.handle(FrameIn(now, arb, data)))
        while core.outcome is None and timers:
            name = min(timers, key=timers.get)
            now = max(now, timers.pop(name))
            run(core.handle(TimerFired(now, name)))
        assert core.outcome is not None and core.outcome.outcome in ("recovered",
                                                                      "not_recovered")
        for a in sent:
            fn = function_of(a.arbitration_id)
            assert fn in (Fn.STATUS_REQ, Fn.NMT), a
            if fn == Fn.NMT:
                assert C.decode(a.arbitration_id, a.data).signals["Command"] == \
                    NmtCommand.clear_fault
        assert core.counters["tx_STATUS_REQ"] <= 2 * core.cfg.rounds + 1
        core.summary()
        seen[core.outcome.outcome] += 1
        seen["cleared"] += bool(core.counters["tx_NMT"])
    assert min(seen["recovered"], seen["not_recovered"], seen["cleared"]) >= 10, seen

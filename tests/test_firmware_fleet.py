"""A fleet of link emulators on the simulated bus, in virtual time, driven by a tiny host
(tests/support/fleet.py)."""
import asyncio
import math

import numpy as np
import pytest
import shapely

from bus.protocol import (
    FLAG_PROBE_AIM,
    FLAG_PROBE_HOLD,
    ChainKind,
    FaultCode,
    Latch,
    NmtCommand,
    ProbeOutcome,
    State,
)
from link_firmware.sim import World, turns_to_angles
from link_spec import move_time
from support.fleet import on_fleet

# a hexagon (6 links, closes on p0), a spoke to the centre, a spoke out to p2 (contact), then
# out and back onto p3 (contact): contacts at nodes 6, 8 and 10
HEX = [1, 1, 1, 1, 1, 2, -1, 1, 2]


def test_fleet_folds_hand_made_plan_in_order():
    async def body(bus, host, fleet):
        await host.wait(lambda: host.frames("CHAIN_REPORT"), 1.0)
        (rep,) = host.frames("CHAIN_REPORT")
        assert rep.signals["Kind"] == ChainKind.enumerated and rep.signals["Count"] == 10
        assert [fw.node for fw in (sh.fw for sh in fleet)] == list(range(1, 11))
        await host.download(HEX)
        assert fleet.states() == {"holding_plan": 10}
        t0 = asyncio.get_running_loop().time()
        host.send("NMT", Command=int(NmtCommand.start), Session=1)
        await host.wait(lambda: host.frames("FOLD_DONE", 10), 60.0)
        t1 = asyncio.get_running_loop().time()
        done = host.frames("FOLD_DONE")
        assert [d.node for d in done] == list(range(1, 11))
        assert [d.signals["Turn"] for d in done] == [0, *HEX]
        assert [d.node for d in done if d.signals["Latch"] == Latch.engaged] == [6, 8, 10]
        assert all(d.signals["Session"] == 1 and d.signals["Seq"] == 0 for d in done)
        # the world: exactly the plan's forward kinematics, latches at the contacts
        s = fleet.structure()
        w = World(10)
        assert np.allclose(s.vertices, w.fk(turns_to_angles(HEX)), atol=1e-9)
        assert np.allclose(s.vertices[6], s.vertices[0]) and s.latches == [(6, 0), (8, 2), (10, 3)]
        assert s.faults == [] and fleet.states() == {"folded": 10}
        # time: the actuation bound (moves + settle + latches) plus bus latency only
        bound = sum(move_time(60 * t, 180, 720) + 0.05 for t in [0, *HEX]) + 3 * 0.08
        assert bound <= t1 - t0 <= bound + 10 * 0.002
        # sparse: one FOLD_DONE per link, nothing else from the links during the fold
        link_frames = [d for t, d in host.log if t > t0 and d.node != 0]
        assert len(link_frames) == 10
    on_fleet(10, body)


def test_reboot_mid_fold_reports_and_waits_for_command():
    async def body(bus, host, fleet):
        await host.download(HEX)
        host.send("NMT", Command=int(NmtCommand.start), Session=1)
        await host.wait(lambda: host.frames("FOLD_DONE", 4), 30.0)
        await asyncio.sleep(0.2)  # link 5 is half-way through its 60 deg move
        assert fleet.firmware(5).state == State.moving
        fleet.reboot(5)
        await host.wait(lambda: host.frames("BOOTUP", 5), 1.0)
        (b,) = host.frames("BOOTUP", 5)
        angle = fleet.world.joint_angle(5)
        assert 0 < b.signals["Angle"] < 60 and math.isclose(b.signals["Angle"], angle, abs_tol=0.01)
        assert b.signals["State"] == State.idle and b.signals["Session"] == 0
        await asyncio.sleep(5.0)
        assert fleet.world.joint_angle(5) == angle  # never moves without a command
        assert not host.frames("FOLD_DONE", 5) and fleet.firmware(6).state == State.armed
        host.send("FOLD_CMD", 5, Session=1, Seq=7, Turn=HEX[3])
        await host.wait(lambda: host.frames("FOLD_DONE", 10), 30.0)
        (ack,) = host.frames("ACK", 5)
        assert ack.signals["Result"] == 0 and ack.signals["Seq"] == 7
        (d5,) = host.frames("FOLD_DONE", 5)
        assert d5.signals["Seq"] == 7 and d5.signals["Session"] == 1
        s = fleet.structure()
        assert np.allclose(s.vertices, World(10).fk(turns_to_angles(HEX)), atol=1e-9)
        assert s.latches == [(6, 0), (8, 2), (10, 3)]
        # a duplicate of the command is answered, never executed again
        host.send("FOLD_CMD", 5, Session=1, Seq=7, Turn=HEX[3])
        await asyncio.sleep(0.1)
        assert len(host.frames("ACK", 5)) == 2 and len(host.frames("FOLD_DONE", 5)) == 2
        assert fleet.hardware(5).actuator.moves == 2  # the interrupted move and the commanded one
    on_fleet(10, body)


def test_stall_fault_then_estop_holds_everything():
    async def body(bus, host, fleet):
        await host.download(HEX)
        fleet.jam(4)
        host.send("NMT", Command=int(NmtCommand.start), Session=1)
        await host.wait(lambda: host.frames("EMCY"), 30.0)
        (e,) = host.frames("EMCY")
        assert e.node == 4 and e.signals["FaultCode"] == FaultCode.stall
        host.send("ESTOP", Reason=2, Culprit=4)
        await asyncio.sleep(1.0)
        st = fleet.states()
        assert st["estopped"] == 10
        angles = [fleet.world.joint_angle(i) for i in range(1, 11)]
        await asyncio.sleep(5.0)
        assert [fleet.world.joint_angle(i) for i in range(1, 11)] == angles
        host.send("STATUS_REQ", 4, Seq=3)
        await host.wait(lambda: host.frames("STATUS", 4), 1.0)
        s = host.frames("STATUS", 4)[0].signals
        assert s["State"] == State.estopped and s["FaultCode"] == FaultCode.stall
    on_fleet(10, body)


def test_latch_failure_is_reported_fault():
    async def body(bus, host, fleet):
        await host.download(HEX)
        fleet.fail_latch(6)
        host.send("NMT", Command=int(NmtCommand.start), Session=1)
        await host.wait(lambda: host.frames("EMCY"), 30.0)
        (e,) = host.frames("EMCY")
        assert e.node == 6 and e.signals["FaultCode"] == FaultCode.latch_timeout
        assert [d.node for d in host.frames("FOLD_DONE")] == [1, 2, 3, 4, 5]
    on_fleet(10, body)


def test_collision_is_blocked_and_reported():
    async def body(bus, host, fleet):
        # a triangle, then link 4 turns onto link 1 (the same edge twice)
        await host.download([2, 2, 2])
        host.send("NMT", Command=int(NmtCommand.start), Session=1)
        await host.wait(lambda: host.frames("EMCY"), 30.0)
        (e,) = host.frames("EMCY")
        assert e.node == 4 and e.signals["FaultCode"] == FaultCode.stall
        kinds = [(f.kind, f.node, f.other) for f in fleet.world.faults]
        assert ("overlap", 4, 1) in kinds
        assert fleet.world.joint_angle(4) == 0.0  # never accepted: stopped short
        assert [d.node for d in host.frames("FOLD_DONE")] == [1, 2, 3]
    on_fleet(4, body)


def test_probe_reads_boundary_sensor():
    region = shapely.box(-0.2, -0.2, 1.2, 1.2)

    async def body(bus, host, fleet):
        host.send("FOLD_CMD", 1, Session=2, Seq=1, Turn=0)  # online: no plan, direct commands
        await host.wait(lambda: host.frames("FOLD_DONE", 1), 5.0)
        assert host.frames("FOLD_DONE", 1)[0].signals["Boundary"] == 1  # p1 = (1, 0)
        # link 2: straight on leaves the region, +120 deg comes back in (p2 = (0.5, 0.87))
        host.send("PROBE_CMD", 2, Session=2, Seq=2, Turn=0, Flags=1)
        await host.wait(lambda: host.frames("PROBE_RESULT", 2), 5.0)
        host.send("PROBE_CMD", 2, Session=2, Seq=3, Turn=2, Flags=1)
        await host.wait(lambda: len(host.frames("PROBE_RESULT", 2)) == 2, 5.0)
        r0, r2 = (d.signals for d in host.frames("PROBE_RESULT", 2))
        assert r0["Boundary"] == 0 and r2["Boundary"] == 1 and r2["Outcome"] == ProbeOutcome.ok
        await asyncio.sleep(2.0)
        assert abs(fleet.world.joint_angle(2)) < 1e-9  # returned
        assert fleet.firmware(2).state == State.idle
        assert host.frames("BOUNDARY_EVENT", 2)
    on_fleet(3, body, target=region)


def test_held_station_probe_leaves_the_world_alone_and_the_fold_starts_from_the_aim():
    """PROBE_CMD aim + hold over the folded link 1: the free link 2 swings lifted (nothing
    collides, the world's joint stays straight), and its fold to -60 runs the 120 degrees
    from the held +60."""
    region = shapely.box(-0.2, -0.2, 1.2, 1.2)

    async def body(bus, host, fleet):
        loop = asyncio.get_running_loop()
        host.send("FOLD_CMD", 1, Session=2, Seq=1, Turn=0)
        await host.wait(lambda: host.frames("FOLD_DONE", 1), 5.0)
        host.send("PROBE_CMD", 2, Session=2, Seq=2, Turn=1, Aim=60.0, Station=0.3,
                  Flags=FLAG_PROBE_AIM | FLAG_PROBE_HOLD)
        await host.wait(lambda: host.frames("PROBE_RESULT", 2), 5.0)
        (r,) = (d.signals for d in host.frames("PROBE_RESULT", 2))
        assert r["Boundary"] == 1 and r["Angle"] == 60.0  # (1.15, 0.26): inside the box
        assert fleet.world.joint_angle(2) == 0.0 and fleet.world.faults == []
        t0 = loop.time()
        host.send("FOLD_CMD", 2, Session=2, Seq=3, Turn=-1)
        await host.wait(lambda: host.frames("FOLD_DONE", 2), 5.0)
        took = loop.time() - t0
        want = move_time(120.0, 180, 720) + 0.05
        assert want <= took <= want + 0.01
        assert abs(fleet.world.joint_angle(2) + 60.0) < 1e-9 and fleet.world.faults == []
        assert np.allclose(fleet.structure().vertices[2], (1.5, -math.sqrt(3) / 2), atol=1e-9)
    on_fleet(3, body, target=region)


def test_heartbeats_sparse_and_configurable():
    async def body(bus, host, fleet):
        await asyncio.sleep(30.0)
        assert host.frames("HEARTBEAT") == []  # idle heartbeats are off until configured
        host.send("NMT", Command=int(NmtCommand.set_heartbeat), Param=10_000, Param2=200)
        await asyncio.sleep(25.0)
        hb = host.frames("HEARTBEAT")
        assert len(hb) == 40  # 20 links x 2 periods of 10 s
        assert {d.signals["State"] for d in hb} == {State.idle}
    on_fleet(20, body)


@pytest.mark.parametrize("shared", [False, True])
def test_larger_fleet_pipelined(shared):
    n = 200
    turns = [2 if i % 2 == 0 else -2 for i in range(n - 1)]

    async def body(bus, host, fleet):
        await host.download(turns)
        host.send("NMT", Command=int(NmtCommand.start), Session=1)
        await host.wait(lambda: host.frames("FOLD_DONE", n), 2000.0)
        assert [d.node for d in host.frames("FOLD_DONE")] == list(range(1, n + 1))
        s = fleet.structure()
        assert np.allclose(s.vertices, World(n).fk(turns_to_angles(turns)), atol=1e-9)
        per_link = bus.stats.frames / n
        # 216 frames without authentication (1.08 / link); opening the epoch and the AUTH
        # frames of PLAN_BEGIN, PLAN_END and NMT start add 5
        assert bus.stats.per_function()["AUTH"] == 4 and per_link < 1.11, per_link
    on_fleet(n, body, shared_chunks=shared)


def test_cut_off_link_misses_its_predecessor_then_host_recovers():
    async def body(bus, host, fleet):
        await host.download(HEX)
        host.send("NMT", Command=int(NmtCommand.start), Session=1)
        await host.wait(lambda: host.frames("FOLD_DONE", 3), 30.0)
        fleet.cut_off(5, duration=2.0)  # misses FOLD_DONE(4)
        await host.wait(lambda: host.frames("FOLD_DONE", 4), 30.0)
        await asyncio.sleep(3.0)
        assert fleet.firmware(5).state == State.armed and not host.frames("FOLD_DONE", 5)
        host.send("FOLD_CMD", 5, Session=1, Seq=1, Turn=HEX[3])  # the host intervenes
        await host.wait(lambda: host.frames("FOLD_DONE", 10), 30.0)
        assert [d.node for d in host.frames("FOLD_DONE")] == list(range(1, 11))
        assert fleet.structure().latches == [(6, 0), (8, 2), (10, 3)]
    on_fleet(10, body)

"""The simulation rig: what every simulation is built on and torn down with."""
import asyncio

from bus.clock import run_virtual
from bus.codec import default_codec
from bus.protocol import ChainKind, Fn, State
from bus.simbus import SimBus
from chainfold.sim.rig import SimRig
from link_firmware.sim import World

C = default_codec()


def test_power_on_numbers_the_chain_and_the_rig_closes_what_it_opened(tmp_path):
    log = tmp_path / "rig.log"
    heard = []

    class Shell:  # a stand-in host: attached before power-on, closed with the rig
        closed = False

        def __init__(self, bus):
            self.bus = bus

        def attach(self):
            self.port = self.bus.attach("host", callback=heard.append)

        def close(self):
            Shell.closed = True

    async def main():
        async with SimRig(7, World(7, 1.0), log=str(log)) as r:
            r.attach_host(Shell(r.bus))
            await r.power_on()
            t0, frames = r.t0, r.bus.stats.frames
            states = [sh.fw.state for sh in r.fleet]
            nodes = [sh.fw.node for sh in r.fleet]
        return r, t0, frames, states, nodes

    r, t0, frames, states, nodes = run_virtual(main())
    # the chain powered on by itself: the head's BOOTUP, the tail's enumeration report
    d = [C.decode(f.arbitration_id, f.data) for f in heard]
    assert [(x.fn, x.node) for x in d] == [(Fn.BOOTUP, 1), (Fn.CHAIN_REPORT, 7)]
    assert d[1].signals["Kind"] == ChainKind.enumerated and d[1].signals["Count"] == 7
    assert frames == 2 and t0 > 0.01
    assert nodes == list(range(1, 8)) and set(states) == {State.idle}
    assert Shell.closed and r.bus.ports == []        # its own SimBus: every port closed
    assert r.log_fields() == {"log": str(log), "log_frames": 2}
    assert len(log.read_text().splitlines()) == 2


def test_a_given_bus_stays_open_and_node_events_fire_at_bus_time():
    async def main():
        bus = SimBus(500_000)
        other = bus.attach("someone else")
        async with SimRig(5, World(5, 1.0), bus=bus, faults="node=3:reboot@0.5") as r:
            await r.power_on()
            await asyncio.sleep(1.0)
            reboots = r.fleet.shell(3).reboots
            injected = dict(bus.stats.faults)
        return bus, other, reboots, injected, r

    bus, other, reboots, injected, r = run_virtual(main())
    assert reboots == 1 and injected.get("reboot") == 1
    assert r.bitrate == 500_000
    assert bus.ports == [other]   # the fleet's ports are gone, the caller's bus and port stay


def test_the_rig_leaves_its_fleet_out_of_the_collector_and_restores_it():
    import gc
    import weakref

    before = gc.get_threshold()

    class Node:  # cyclic garbage made during the fold
        pass

    async def main():
        async with SimRig(5, World(5, 1.0)) as r:
            during = gc.get_threshold()
            await r.power_on()
            frozen = gc.get_freeze_count()
            a, b = Node(), Node()
            a.other, b.other = b, a
            ref = weakref.ref(a)
            del a, b
            gc.collect()  # a cycle made after the freeze is still collected
            collected = ref() is None
        return during, frozen, collected

    during, frozen, collected = run_virtual(main())
    assert during[0] >= 50_000 and during[1:] == before[1:]
    assert frozen > 0 and collected
    assert gc.get_threshold() == before and gc.get_freeze_count() == 0


def test_overlapping_rigs_restore_the_collector_when_the_last_one_leaves():
    import gc

    before = gc.get_threshold()

    async def main():
        a = SimRig(3, World(3, 1.0))
        b = SimRig(3, World(3, 1.0))
        await a.__aenter__()
        await b.__aenter__()
        await a.power_on()
        await a.__aexit__(None, None, None)  # the first one in leaves first
        still = gc.get_threshold(), gc.get_freeze_count() > 0
        await b.__aexit__(None, None, None)
        return still

    (during, frozen) = run_virtual(main())
    assert during[0] >= 50_000 and frozen  # b still runs: still quiet
    assert gc.get_threshold() == before and gc.get_freeze_count() == 0

"""Fault layer: exact outcomes for fixed seeds, every fault counted, spec parser."""
import asyncio
import random

import pytest

from bus.clock import run_virtual
from bus.faults import FaultLayer, FaultSpecError, parse_fault_spec
from bus.frame import Frame
from bus.protocol import Fn, function_of, make_id
from bus.simbus import ERROR_FRAME_BITS, SimBus, frame_bits

FULL = 0x1FFFFFFF


def _run(faults, frames, receivers=("r1", "r2"), gap=0.0, seed=0, until=None):
    """Send frames from port 'tx' (gap seconds apart, 0 = all at once); return what each
    receiver got, the wire trace and the stats."""
    async def main():
        bus = SimBus(seed=seed, faults=faults)
        tx = bus.attach("tx", node=100)
        rx = {name: [] for name in receivers}
        for i, name in enumerate(receivers):
            bus.attach(name, node=i + 1, callback=rx[name].append, receive_errors=True)
        wire = []
        bus.add_tap(wire.append)
        for f in frames:
            tx.send(f)
            if gap:
                await asyncio.sleep(gap)
        await bus.wait_idle()
        await asyncio.sleep(until or 0.05)
        return rx, wire, bus.stats
    return run_virtual(main())


def _frames(n, fn=Fn.STATUS):
    return [Frame(make_id(fn, 1), i.to_bytes(7, "little")) for i in range(n)]


def _idx(frames):
    return [int.from_bytes(f.data, "little") for f in frames if not f.is_error]


def test_loss_for_all_receivers_exact():
    rx, _, st = _run(FaultLayer(seed=7).loss(0.3), _frames(1000))
    r = random.Random(7)
    expect = [i for i in range(1000) if not r.random() < 0.3]
    assert _idx(rx["r1"]) == expect and _idx(rx["r2"]) == expect
    assert st.faults["loss"] == 1000 - len(expect) and st.frames == 1000  # on the wire anyway


def test_loss_for_one_receiver_only():
    rx, _, st = _run(FaultLayer(seed=3).loss(0.5, rx="r2"), _frames(200))
    r = random.Random(3)
    expect = [i for i in range(200) if not r.random() < 0.5]
    assert _idx(rx["r1"]) == list(range(200))
    assert _idx(rx["r2"]) == expect
    assert st.faults["loss_rx"] == 200 - len(expect) == st.rx_dropped


def test_rx_selector_by_node_tag():
    rx, _, _ = _run(FaultLayer(seed=1).loss(1.0, rx=1), _frames(10))
    assert rx["r1"] == [] and len(rx["r2"]) == 10


def test_burst_loss_exact():
    rx, _, st = _run(FaultLayer(seed=11).burst(0.05, 4), _frames(500))
    r = random.Random(11)
    left, expect, bursts = 0, [], 0
    for i in range(500):
        if left > 0:
            left -= 1
            continue
        if r.random() < 0.05:
            left, bursts = 3, bursts + 1
            continue
        expect.append(i)
    assert _idx(rx["r1"]) == expect and st.faults["burst"] == 500 - len(expect)
    assert bursts >= 10


def test_targeting_by_function_and_node():
    frames = _frames(50, Fn.STATUS) + [Frame(make_id(Fn.FOLD_DONE, k), bytes(5))
                                       for k in range(1, 11)]
    rx, _, st = _run(FaultLayer(seed=0).loss(1.0, fn="FOLD_DONE", node=[3, 4]), frames)
    got = [f.arbitration_id for f in rx["r1"]]
    assert make_id(Fn.FOLD_DONE, 3) not in got and make_id(Fn.FOLD_DONE, 4) not in got
    assert len(got) == 58 and st.faults["loss"] == 2
    rx, _, st = _run(FaultLayer(seed=0).loss(1.0, sender="nobody"), frames)
    assert len(rx["r1"]) == 60


def test_duplication_seen_twice_and_on_the_wire_twice():
    rx, wire, st = _run(FaultLayer(seed=5).dup(1.0), _frames(20))
    assert _idx(rx["r1"]) == [i for i in range(20) for _ in (0, 1)]
    assert st.faults["dup"] == 20 and st.frames == 40 and len(wire) == 40


def test_reorder_swaps_with_next_frame():
    frames = _frames(5)
    rx, _, st = _run(FaultLayer(seed=0).reorder(1.0, depth=2, sender="tx", node=1),
                     frames[:1])
    # a lone held frame is released by the max_hold timeout
    assert _idx(rx["r1"]) == [0]

    async def main():
        layer = FaultLayer(seed=0)
        bus = SimBus(faults=layer)
        tx = bus.attach("tx")
        got = []
        bus.attach("r", callback=got.append)
        held = Frame(make_id(Fn.FOLD_DONE, 1), bytes(5))
        layer.reorder(1.0, depth=2, id=held.arbitration_id)
        tx.send(held)
        for f in _frames(3):
            tx.send(f)
        await bus.wait_idle()
        return got, bus.stats
    got, st = run_virtual(main())
    assert [function_of(f.arbitration_id) for f in got] == [Fn.STATUS, Fn.STATUS, Fn.FOLD_DONE,
                                                            Fn.STATUS]
    assert st.faults["reorder"] == 1


def test_delay_and_jitter_exact():
    rx, wire, st = _run(FaultLayer(seed=9).delay(0.002, jitter=0.001), _frames(30), gap=0.01)
    r = random.Random(9)
    for w, f in zip(wire, rx["r1"], strict=True):
        r.random()  # every rule draws once per matching frame for its probability
        assert f.timestamp == pytest.approx(w.timestamp + 0.002 + r.random() * 0.001, abs=1e-12)
    assert st.faults["delay"] == 30


def test_corruption_error_frame_and_lost_frame_timing():
    frames = _frames(3)
    rx, wire, st = _run(FaultLayer(seed=0).corrupt(1.0), frames[:1])
    assert [f.is_error for f in rx["r1"]] == [True] and st.error_frames == 1
    assert st.frames == 0 and st.faults["corrupt"] == 1
    n = frame_bits(frames[0].arbitration_id, frames[0].data) + ERROR_FRAME_BITS
    assert st.bits == n and wire[0].timestamp == pytest.approx(n * 1e-6)
    # with retransmission (as a controller does) the frame arrives after the error frame
    rx, wire, st = _run(FaultLayer(seed=4).corrupt(0.5, retransmit=True), frames)
    assert _idx(rx["r1"]) == [0, 1, 2]
    assert st.error_frames == st.faults["corrupt"] >= 1
    assert sum(f.is_error for f in rx["r1"]) == st.error_frames


def test_node_cut_off_for_an_interval():
    async def main():
        layer = FaultLayer(seed=0).cut(5, at=0.010, duration=0.020)
        bus = SimBus(faults=layer)
        host = bus.attach("host", node=0)
        got5, got_host = [], []
        link5 = bus.attach("link5", node=5, callback=got5.append)
        bus.attach("mon", callback=got_host.append)
        for k in range(8):  # one frame each way every 5 ms
            host.send(Frame(make_id(Fn.STATUS_REQ, 5), bytes([k, 0])))
            link5.send(Frame(make_id(Fn.HEARTBEAT, 5), bytes([k]) + bytes(6)))
            await asyncio.sleep(0.005)
        await bus.wait_idle()
        return got5, got_host, bus.stats, link5
    got5, mon, st, link5 = run_virtual(main())
    assert [f.data[0] for f in got5] == [0, 1, 6, 7]  # cut during [10 ms, 30 ms)
    assert [f.data[0] for f in mon
            if function_of(f.arbitration_id) == Fn.HEARTBEAT] == [0, 1, 6, 7]
    assert st.faults["cut"] == 1 and st.faults["offline_tx"] == 4 and link5.rx_missed == 4


def test_bus_off_flushes_queue_and_recovers():
    async def main():
        layer = FaultLayer(seed=0).bus_off("link7", at="FOLD_DONE:6", duration=0.01)
        bus = SimBus(faults=layer)
        link6, link7 = bus.attach("link6", node=6), bus.attach("link7", node=7)
        got = []
        bus.attach("mon", callback=got.append)
        link6.send(Frame(make_id(Fn.FOLD_DONE, 6), bytes(5)))  # lower ID: wins, fires the event
        for k in range(3):
            link7.send(Frame(make_id(Fn.HEARTBEAT, 7), bytes([k]) + bytes(6)))
        await asyncio.sleep(0.001)
        flag = link7.bus_off
        await asyncio.sleep(0.02)
        link7.send(Frame(make_id(Fn.BOOTUP, 7), bytes(4)))
        await bus.wait_idle()
        return got, bus.stats, flag, link7
    got, st, flag, link7 = run_virtual(main())
    assert flag is True and link7.bus_off is False
    assert [function_of(f.arbitration_id) for f in got] == [Fn.FOLD_DONE, Fn.BOOTUP]
    assert st.faults["bus_off"] == 1 and st.tx_dropped == 3


def test_same_seed_same_outcome_other_seed_other():
    spec = "loss=0.2,dup=0.05,reorder=0.05,delay=1ms:0.5ms,corrupt=0.02"
    a = _run(parse_fault_spec(spec, seed=1), _frames(300), gap=0.001)
    b = _run(parse_fault_spec(spec, seed=1), _frames(300), gap=0.001)
    c = _run(parse_fault_spec(spec, seed=2), _frames(300), gap=0.001)

    def key(res):
        return [(f.timestamp, f.data, f.is_error) for f in res[0]["r1"]]

    assert key(a) == key(b) != key(c)
    assert dict(a[2].faults) == dict(b[2].faults)
    assert all(a[2].faults[k] > 0 for k in ("loss", "dup", "reorder", "delay", "corrupt"))


def test_parse_fault_spec_grammar():
    layer = parse_fault_spec("seed=7,loss=0.1,rxloss=0.05/rx=3|4,burst=0.01:5/fn=PLAN_CHUNK,"
                             "dup=0.01,reorder=0.02:3,delay=2ms:1ms/fn=FOLD_DONE/node=1-3,"
                             "corrupt=0.001:retx,node=5:cut@2.0+1.5,node=9:busoff@FOLD_DONE:8+0.5,"
                             "node=7:reboot@3,node=2:stuck@1.0")
    assert layer.seed == 7
    kinds = [r.kind for r in layer.rules]
    assert kinds == ["loss", "loss", "burst", "dup", "reorder", "delay", "corrupt"]
    assert layer.rules[1].rx == frozenset({"3", "4"})
    assert layer.rules[2].length == 5 and layer.rules[2].match.fns == {Fn.PLAN_CHUNK}
    assert layer.rules[4].depth == 3
    d = layer.rules[5]
    assert d.delay == pytest.approx(0.002) and d.jitter == pytest.approx(0.001)
    assert d.match.nodes == {1, 2, 3} and d.match.fns == {Fn.FOLD_DONE}
    assert layer.rules[6].retransmit
    ev = [(e.kind, e.node, e.at, e.duration) for e in layer.events]
    assert ev == [("cut", "5", 2.0, 1.5), ("bus_off", "9", "FOLD_DONE:8", 0.5)]
    assert [(e.kind, e.node, e.at) for e in layer.extra] == [("reboot", "7", 3.0),
                                                             ("stuck", "2", 1.0)]
    for bad in ["loss", "loss=2", "nope=1", "loss=0.1/bogus=1", "node=5", "burst=x:3"]:
        with pytest.raises(FaultSpecError):
            parse_fault_spec(bad)
    assert parse_fault_spec("").rules == []

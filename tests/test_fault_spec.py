"""Fault specs (bus/fault_spec.py): exact layers from text, every refusal, random text fuzzed.

The fuzz draws specs from the grammar's own alphabet (keys, selectors, separators, numbers
including nan/inf/-1/1e400, names, ranges): whatever the text, parse_fault_spec returns a layer
whose every value is in range, or raises FaultSpecError with one line; an accepted layer checks
against a chain without any other exception and runs on a simulated bus.
"""
from __future__ import annotations

import asyncio
import math
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bus.clock import run_virtual
from bus.fault_spec import (
    HARDWARE_EVENTS,
    FaultSpecError,
    check_fault_layer,
    idle_rules,
    parse_fault_spec,
)
from bus.frame import Frame
from bus.protocol import MAX_NODE, Fn, function_of, make_id
from bus.simbus import SimBus

N_EXAMPLES = int(os.environ.get("FAULT_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=N_EXAMPLES, deadline=None, derandomize=N_EXAMPLES <= 1000,
                suppress_health_check=list(HealthCheck))


def test_every_form_of_the_grammar_parses_to_exact_values():
    layer = parse_fault_spec(
        "seed=7,loss=0.1,rxloss=0.05/rx=3|link4,burst=0.01:5/fn=PLAN_CHUNK,dup=0.01/sender=host,"
        "reorder=0.02:3,delay=2ms:1ms:0.5/fn=FOLD_DONE|0x40/node=1-3,jitter=500us,"
        "corrupt=0.001:retx,loss=1/id=0x3000004,node=5:cut@2.0+1.5,node=9:busoff@FOLD_DONE:8+0.5,"
        "node=5:cut+1.5,node=link6:bus-off@1e+1,node=7:reboot@3+0,node=2-3:stuck@1.0,"
        "node=4:latch_fail,node=3:sensor_lie@STATUS:02+2s")
    assert layer.seed == 7
    got = [(r.kind, r.p, r.rx, r.length, r.depth, r.delay, r.jitter, r.retransmit)
           for r in layer.rules]
    assert got == [
        ("loss", 0.1, None, 1, 1, 0.0, 0.0, False),
        ("loss", 0.05, frozenset({"3", "link4"}), 1, 1, 0.0, 0.0, False),
        ("burst", 0.01, None, 5, 1, 0.0, 0.0, False),
        ("dup", 0.01, None, 1, 1, 0.0, 0.0, False),
        ("reorder", 0.02, None, 1, 3, 0.0, 0.0, False),
        ("delay", 0.5, None, 1, 1, 0.002, 0.001, False),
        ("delay", 1.0, None, 1, 1, 0.0, 0.0005, False),
        ("corrupt", 0.001, None, 1, 1, 0.0, 0.0, True),
        ("loss", 1.0, None, 1, 1, 0.0, 0.0, False),
    ]
    d = layer.rules[5].match
    assert d.fns == {Fn.FOLD_DONE, Fn.ACK} and d.nodes == {1, 2, 3}
    assert layer.rules[2].match.fns == {Fn.PLAN_CHUNK} and layer.rules[3].match.senders == {"host"}
    assert layer.rules[8].match.ids == {0x3000004}
    assert [r.source for r in layer.rules][:2] == ["loss=0.1", "rxloss=0.05/rx=3|link4"]
    assert [(e.kind, e.node, e.at, e.duration) for e in layer.events] == [
        ("cut", "5", 2.0, 1.5), ("bus_off", "9", "FOLD_DONE:8", 0.5), ("cut", "5", 0.0, 1.5),
        ("bus_off", "link6", 10.0, None)]
    assert [(e.kind, e.node, e.at, e.duration) for e in layer.extra] == [
        ("reboot", "7", 3.0, 0.0), ("stuck", "2", 1.0, None), ("stuck", "3", 1.0, None),
        ("latch_fail", "4", 0.0, None), ("sensor_lie", "3", "STATUS:2", 2.0)]
    assert check_fault_layer(layer, links=9) == []
    assert parse_fault_spec("").rules == [] and parse_fault_spec(" , ,").events == []


@pytest.mark.parametrize("spec, needle", [
    ("loss", "expected key=value"), ("loss=", "expected key=value"),
    ("loss=2", "probability 2 not in 0..1"), ("loss=nan", "'nan' is not a finite number"),
    ("loss=1e400", "is not a finite number"), ("loss=x", "'x' is not a number"),
    ("burst=0.1:x", "burst length 'x' is not a whole number"), ("burst=0.1:2.5", "whole number"),
    ("reorder=0.1:0", "reorder depth 0 must be >= 1"), ("delay=inf", "not a finite number"),
    ("delay=-2ms", "'-2ms' is negative"), ("delay=1:-1", "jitter '-1' is negative"),
    ("delay=1:0:2", "probability 2"), ("delay=0:0", "delays nothing"),
    ("jitter=0", "jitter of 0 delays nothing"), ("corrupt=0.1:retx:1", "at most 2 value"),
    ("corrupt=0.1:RETX", "unknown corrupt mode 'RETX'"), ("nope=1", "unknown fault 'nope'"),
    ("loss=0.1/bogus=1", "bad selector 'bogus=1'"), ("loss=0.1/fn", "bad selector 'fn'"),
    ("loss=0.1/fn=", "empty value in fn="), ("loss=0.1/fn=ACK||NMT", "empty value"),
    ("loss=0.1/fn=0x999", "function code 0x999 is no message"),
    ("loss=0.1/node=1100000", "node 1100000 out of range 0..1048575"),
    ("loss=0.1/node=9-2", "empty range '9-2' (9 > 2)"),
    ("loss=0.1/id=0x99990001", "not a 29-bit arbitration ID"),
    ("loss=0.1/id=0x12300001", "function code 0x123 is no message"),
    ("loss=0.1/id=x", "id 'x' is not a number"), ("loss=0.1/id=0-2000000", "more than 1048576"),
    ("loss=0.1/node=1000-1048576", "node range '1000-1048576' out of range 0..1048575"),
    ("rxloss=0.1/rx=0-9", "node range '0-9' out of range 1..1048575"),
    ("loss=0.1/sender=a b", "'a b' is no port name or node number"),
    ("loss=0.1/fn=ACK/fn=NMT", "selector fn= given twice"),
    ("reorder=0.1/rx=3", "rx= applies to loss, rxloss, burst, delay and jitter, not reorder"),
    ("node=5", "expected node=N:event"), ("node=:cut", "expected node=N:event"),
    ("node=5:", "expected node=N:event"), ("node=5:cut/fn=ACK", "take no selectors"),
    ("node=5:warp", "unknown node event 'warp'"), ("node=5:cut@", "'@' needs a time"),
    ("node=5:cut@-3", "time '-3' is negative"), ("node=5:cut@soon", "neither seconds nor"),
    ("node=5:cut@ACK:x", "trigger node 'x'"), ("node=5:cut@WHAT:3", "unknown message 'WHAT'"),
    ("node=5:cut@1+nan", "is not a finite number"), ("node=5:stuck+0", "a stuck of 0 s"),
    ("node=*:cut", "needs a node, not '*'"), ("node=host:jam", "jam is an event of a link"),
    ("node=0:reboot", "node 0 out of range 1..1048575"), ("seed=1.5", "not a whole number"),
    ("seed=1/fn=ACK", "seed '1/fn=ACK' is not a whole number"),
])
def test_refusals_name_the_item(spec, needle):
    with pytest.raises(FaultSpecError) as e:
        parse_fault_spec(f"loss=0.1,{spec}")
    msg = str(e.value)
    assert msg.startswith(f"bad fault item {spec!r}: ") and needle in msg and "\n" not in msg


@pytest.mark.parametrize("spec, needle", [
    ("loss=0.1/node=10", "node=10: IDs carry node 0 (host, broadcast) or 1..9"),
    ("loss=0.1/id=0x300000a", f"id={0x300000a} is for no node of this chain"),
    ("loss=0.1/sender=link10", "sender=link10: no such port"),
    ("loss=0.1/sender=nobody", "sender=nobody: no such port"),
    ("rxloss=0.1/rx=10", "rx=10: no such port"),
    ("node=10:reboot", "node 10: no such link"), ("node=link10:cut", "node link10: no such port"),
    ("node=host:cut@FOLD_DONE:10", "its trigger FOLD_DONE:10 names node 10"),
])
def test_rules_that_can_never_match_a_chain_of_9(spec, needle):
    layer = parse_fault_spec(spec)
    with pytest.raises(FaultSpecError) as e:
        check_fault_layer(layer, links=9)
    assert str(e.value) == f"fault item {spec!r} can never match anything: " \
        f"{str(e.value).split(': ', 1)[1]}" and needle in str(e.value)
    assert check_fault_layer(layer, links=10, ports=("host", "nobody")) == []


def test_ranges_reach_every_node_of_the_longest_chain():
    # chains go to MAX_NODE links (20-bit node numbers): a range past node 65,536 is a
    # range like any other, one past MAX_NODE a one-line refusal (test_refusals_name_the_item)
    layer = parse_fault_spec("loss=0.1/node=69990-70010,rxloss=0.2/rx=65000-70000|link3,"
                             "node=70000-70002:reboot@FOLD_DONE:69999")
    assert layer.rules[0].match.nodes == set(range(69990, 70011))
    assert layer.rules[1].rx == {str(k) for k in range(65000, 70001)} | {"link3"}
    assert [e.node for e in layer.extra] == ["70000", "70001", "70002"]
    assert check_fault_layer(layer, links=70010) == []
    with pytest.raises(FaultSpecError, match=r"node=70010: IDs carry node 0 .* 1\.\.70009"):
        check_fault_layer(layer, links=70009)
    whole = parse_fault_spec(f"loss=0.1/node=0-{MAX_NODE}")
    assert len(whole.rules[0].match.nodes) == MAX_NODE + 1
    assert check_fault_layer(whole, links=MAX_NODE) == []


def test_the_harness_applies_exactly_the_hardware_events():
    """The parser's list of hardware events is the harness's (its module may move)."""
    import importlib
    import importlib.util

    mods = [importlib.import_module(m) for m in ("chainfold.sim.harness", "chainfold.sim.rig")
            if importlib.util.find_spec(m)]
    lists = [m.NODE_EVENTS for m in mods if hasattr(m, "NODE_EVENTS")]
    assert lists and all(set(x) == set(HARDWARE_EVENTS) for x in lists)


def _run(layer, n_frames=40):
    """Frames from a host port to two link ports (nodes 1, 2) and back, on a SimBus."""
    async def main():
        bus = SimBus(seed=1, faults=layer)
        wire = []
        bus.add_tap(wire.append)
        host = bus.attach("host")
        links = [bus.attach(f"link{k}", node=k) for k in (1, 2)]
        for i in range(n_frames):
            k = 1 + i % 2
            (host if i % 3 else links[k - 1]).send(
                Frame(make_id(Fn.STATUS_REQ if i % 3 else Fn.STATUS, k), bytes(8)))
            await asyncio.sleep(0.001)
        await bus.wait_idle()
        await asyncio.sleep(0.05)
        return bus.stats, wire
    return run_virtual(main())


def test_idle_rules_name_what_did_nothing():
    layer = parse_fault_spec("loss=0.5/fn=STATUS,loss=1/fn=PLAN_END,dup=0.000001,"
                             "node=2:cut@ACK:1+0.1,node=1:cut@0.01+0.01", seed=3)
    stats, wire = _run(layer)
    status = sum(function_of(f.arbitration_id) == Fn.STATUS for f in wire)
    assert status == 12 and layer.rules[0].matched == status  # two sent while link 1 was cut
    assert 0 < layer.rules[0].fired < status and stats.faults["loss"] == layer.rules[0].fired
    assert layer.events[1].fired and stats.faults["cut"] == 1
    assert idle_rules(layer) == [
        "fault item 'loss=1/fn=PLAN_END' matched no frame in this run",
        f"fault item 'dup=0.000001' matched {len(wire)} frame(s) but injected nothing",
        "fault item 'node=2:cut@ACK:1+0.1' never fired (its trigger ACK:1 was not seen)"]


# -- fuzz ---------------------------------------------------------------------------------------
NUMBERS = st.sampled_from(["0", "1", "0.5", "1e-3", "2ms", "500us", "1s", "-1", "nan", "inf",
                           "-inf", "1e400", "1e+3", "0x10", "07", "", " 2 ", "1_0", "x", "3.5"])
NAMES = st.sampled_from(["FOLD_DONE", "ACK", "plan_chunk", "NOPE", "host", "link3", "*", "a b",
                         "0x30", "0x999", "5", "0", "99999", "5-1", "1-3", "1-70000", ""])
KEYS = st.sampled_from(["loss", "rxloss", "burst", "dup", "reorder", "delay", "jitter",
                        "corrupt", "seed", "node", "bogus", ""])
EVENTS = st.sampled_from(["cut", "busoff", "bus-off", "reboot", "stuck", "jam", "latch_fail",
                          "sensor_lie", "warp", ""])


@st.composite
def spec_item(draw):
    key = draw(KEYS)
    if key == "node" and draw(st.booleans()):
        val = f"{draw(NAMES)}:{draw(EVENTS)}"
        if draw(st.booleans()):
            val += "@" + draw(st.one_of(NUMBERS, st.builds(lambda a, b: f"{a}:{b}", NAMES,
                                                           NUMBERS)))
        if draw(st.booleans()):
            val += "+" + draw(NUMBERS)
        return f"node={val}"
    vals = draw(st.lists(st.one_of(NUMBERS, st.just("retx")), min_size=0, max_size=4))
    item = f"{key}={':'.join(vals)}" if draw(st.integers(0, 9)) else key
    for _ in range(draw(st.integers(0, 3))):
        sel = draw(st.sampled_from(["fn", "node", "id", "sender", "rx", "nope"]))
        vs = draw(st.lists(NAMES, min_size=1, max_size=3))
        item += f"/{sel}={'|'.join(vs)}"
    return item


SPECS = st.one_of(
    st.lists(spec_item(), min_size=0, max_size=5).map(",".join),
    st.text(alphabet="loss=rxnde:@+/|,0123456789.-abcfmu*_ ", max_size=40),
)


@FUZZ
@given(SPECS, st.integers(1, 12))
def test_fuzzed_specs_parse_cleanly_or_refuse_in_one_line(spec, links):
    try:
        layer = parse_fault_spec(spec, seed=1)
    except FaultSpecError as e:
        assert str(e).startswith("bad fault item ") and "\n" not in str(e)
        return
    for r in layer.rules:
        assert 0.0 <= r.p <= 1.0 and r.length >= 1 and r.depth >= 1
        assert math.isfinite(r.delay) and math.isfinite(r.jitter) and r.delay >= 0
        assert r.jitter >= 0 and (r.kind != "delay" or r.delay + r.jitter > 0)
        assert all(isinstance(v, int) for v in (r.match.nodes or ()))
        assert all(f in Fn._value2member_map_ for f in (r.match.fns or ()))
    for ev in [*layer.events, *layer.extra]:
        assert ev.kind in ("cut", "bus_off", *HARDWARE_EVENTS)
        assert ev.duration is None or (math.isfinite(ev.duration) and ev.duration >= 0)
        assert isinstance(ev.at, str) or (math.isfinite(ev.at) and ev.at >= 0)
    try:
        check_fault_layer(layer, links=links)
    except FaultSpecError as e:
        assert str(e).startswith("fault item ") and "can never match anything" in str(e)
        return
    if not layer.extra:  # hardware events need the harness's fleet; the bus runs the rest
        _run(layer, n_frames=6)
        idle_rules(layer)

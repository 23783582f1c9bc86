"""Fault specs as text: the grammar of docs/faults.md parsed into a :class:`FaultLayer`, checked.

    layer = parse_fault_spec("loss=0.1,delay=2ms:1ms/fn=FOLD_DONE,node=5:cut@2.0+1.5", seed=7)
    warnings = check_fault_layer(layer, links=161)   # FaultSpecError: a rule that matches nothing
    ...                                              # run the bus
    warnings += idle_rules(layer)                    # rules that matched or injected nothing

Trust nothing: every value is checked where it is read (probabilities in 0..1, finite
non-negative delays and jitters, whole lengths and depths >= 1, known message names and
function codes, node and ID numbers in range, ranges ``a-b`` with ``a <= b``, known node events
and trigger frames, fields a fault does not take), and a malformed item raises
:class:`FaultSpecError` with one line naming it.  What cannot be known from the text alone (how
many links the chain has, which ports the bus has) is :func:`check_fault_layer`'s: a selector
that no frame or port of that bus can ever match is an error, a rule of probability 0 a
warning.  After a run :func:`idle_rules` names the rules that matched no frame or injected no
fault, and the bus events that never fired: a campaign that tested nothing says so.
"""
from __future__ import annotations

import math
import re
from collections.abc import Collection
from typing import Any

from .faults import FaultLayer, FaultSpecError, NodeEvent
from .protocol import FUNCTION_MASK, FUNCTION_SHIFT, ID_MASK, MAX_NODE, NODE_MASK, Fn

__all__ = [
    "HARDWARE_EVENTS",
    "FaultSpecError",
    "check_fault_layer",
    "idle_rules",
    "parse_fault_spec",
]

#: node events beyond the bus's own (cut, bus_off) that the simulation harness applies
#: (``chainfold.sim.harness.NODE_EVENTS``; the tests keep the two lists equal)
HARDWARE_EVENTS = ("reboot", "stuck", "jam", "latch_fail", "sensor_lie", "gateway_dead")
#: the most values one range ``a-b`` may hold: every node number of the longest chain
MAX_RANGE = MAX_NODE + 1
#: the values a node or port range may span (an ID range's IDs are checked one by one)
_SPAN = {"node": (0, MAX_NODE), "port": (1, MAX_NODE)}
#: fields (after the value) each effect takes, and whether it takes ``rx=``
EFFECTS = {"loss": (1, True), "rxloss": (1, True), "burst": (2, True), "dup": (1, False),
           "reorder": (2, False), "delay": (3, True), "jitter": (1, True), "corrupt": (2, False)}
SELECTORS = ("fn", "node", "id", "sender", "rx")
_UNITS = (("us", 1e-6), ("ms", 1e-3), ("s", 1.0))
_RANGE = re.compile(r"(\d+)\s*-\s*(\d+)")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")
_LINK_PORT = re.compile(r"(?:link)?(\d+)")


class _Bad(Exception):
    """A problem inside one item; parse_fault_spec adds the item to the message."""


# -- values ----------------------------------------------------------------------------------
def _number(s: str, what: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise _Bad(f"{what} {s.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise _Bad(f"{what} {s.strip()!r} is not a finite number")
    return v


def _probability(s: str) -> float:
    p = _number(s, "probability")
    if not 0.0 <= p <= 1.0:
        raise _Bad(f"probability {p:g} not in 0..1")
    return p


def _seconds(s: str, what: str) -> float:
    t = s.strip()
    scale = 1.0
    for unit, k in _UNITS:
        if t.endswith(unit):
            t, scale = t[: -len(unit)], k
            break
    v = _number(t, what) * scale
    if v < 0:
        raise _Bad(f"{what} {s.strip()!r} is negative")
    return v


def _int(s: str) -> int:
    """A decimal (leading zeros allowed) or 0x/0o/0b integer; ValueError otherwise."""
    t = s.strip()
    try:
        return int(t, 10)
    except ValueError:
        return int(t, 0)


def _whole(s: str, what: str, lo: int = 1) -> int:
    try:
        v = _int(s)
    except ValueError:
        raise _Bad(f"{what} {s.strip()!r} is not a whole number") from None
    if v < lo:
        raise _Bad(f"{what} {v} must be >= {lo}")
    return v


def _fn_code(s: str) -> int:
    t = s.strip()
    if t.upper() in Fn.__members__:
        return int(Fn[t.upper()])
    try:
        code = _int(t)
    except ValueError:
        raise _Bad(f"unknown message {t!r} (have: {', '.join(Fn.__members__)})") from None
    if code not in Fn._value2member_map_:
        raise _Bad(f"function code {code:#x} is no message of the protocol")
    return code


def _values(s: str, kind: str, label: str = "node") -> list:
    """VALUE ("|" VALUE)*: ints, ranges a-b, names; checked for ``kind`` (fn, node, id, port);
    ``label`` names the field in messages."""
    out: list = []
    for part in s.split("|"):
        part = part.strip()
        if not part:
            raise _Bad(f"empty value in {label}={s.strip()}")
        m = _RANGE.fullmatch(part)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if a > b:
                raise _Bad(f"empty range {part!r} ({a} > {b})")
            span = _SPAN.get(kind)
            if span is not None and not span[0] <= a <= b <= span[1]:
                raise _Bad(f"node range {part!r} out of range {span[0]}..{span[1]}")
            if b - a + 1 > MAX_RANGE:
                raise _Bad(f"range {part!r} holds more than {MAX_RANGE} values")
            out.extend(range(a, b + 1) if span is not None else ())
            if span is not None:
                continue  # every value checked by its bounds
            vals: list = list(range(a, b + 1))
        elif kind == "fn":
            vals = [_fn_code(part)]
        else:
            try:
                vals = [_int(part)]
            except ValueError:
                if kind in ("node", "id"):
                    raise _Bad(f"{kind} {part!r} is not a number") from None
                vals = [part]
        if isinstance(vals[0], str) and vals[0] != "*" and not _NAME.fullmatch(vals[0]):
            raise _Bad(f"{part!r} is no port name or node number")
        for v in vals:
            if kind == "fn" and isinstance(v, int) and v not in Fn._value2member_map_:
                raise _Bad(f"function code {v:#x} is no message of the protocol")
            if kind == "node" and not 0 <= v <= MAX_NODE:
                raise _Bad(f"node {v} out of range 0..{MAX_NODE}")
            if kind == "id":
                if not 0 <= v <= ID_MASK:
                    raise _Bad(f"id {v:#x} is not a 29-bit arbitration ID")
                if (v >> FUNCTION_SHIFT) & FUNCTION_MASK not in Fn._value2member_map_:
                    raise _Bad(f"id {v:#x}: function code {v >> FUNCTION_SHIFT:#x} is no "
                               f"message of the protocol")
            if kind == "port" and isinstance(v, int) and not 1 <= v <= MAX_NODE:
                raise _Bad(f"node {v} out of range 1..{MAX_NODE}")
        out.extend(vals)
    return out


def _trigger(s: str) -> str:
    """``FN:NODE`` (the moment that frame first goes on the wire), checked; returned as
    ``NAME:node`` (the form the fault layer and the harness read)."""
    fn_s, sep, node_s = s.partition(":")
    if not sep:
        raise _Bad(f"time {s!r} is neither seconds nor FN:NODE")
    code = _fn_code(fn_s)
    node = _whole(node_s, "trigger node", 0)
    if node > MAX_NODE:
        raise _Bad(f"trigger node {node} out of range 0..{MAX_NODE}")
    return f"{Fn(code).name}:{node}"


def _when(s: str) -> float | str:
    if ":" in s:
        return _trigger(s)
    try:
        return _seconds(s, "time")
    except _Bad as e:
        if "not a number" in str(e):
            raise _Bad(f"time {s.strip()!r} is neither seconds nor FN:NODE") from None
        raise


def _when_and_duration(rest: str) -> tuple[float | str, float | None]:
    """``WHEN ["+" DURATION]``: the first split at a '+' where both halves parse ('+' may
    also sit in a number's exponent, 1e+3)."""
    try:
        return _when(rest), None
    except _Bad as e:
        err = e
    for i, c in enumerate(rest):
        if c == "+":
            try:
                at = _when(rest[:i])
            except _Bad:
                continue
            try:
                return at, _seconds(rest[i + 1:], "duration")
            except _Bad as e:
                err = e  # the time parses: the duration is what is wrong
    raise err


# -- items -----------------------------------------------------------------------------------
def _node_event(layer: FaultLayer, val: str, events: Collection[str] | None) -> None:
    nodes_s, sep, ev = val.partition(":")
    if not sep or not nodes_s.strip() or not ev.strip():
        raise _Bad("expected node=N:event[@WHEN][+DURATION]")
    if "@" in ev:
        kind_s, _, rest = ev.partition("@")
        if not rest.strip():
            raise _Bad("'@' needs a time (seconds, or FN:NODE)")
        at, dur = _when_and_duration(rest)
    else:
        kind_s, plus, dur_s = ev.partition("+")
        at, dur = 0.0, (_seconds(dur_s, "duration") if plus else None)
    kind = kind_s.strip().lower().replace("-", "_")
    if kind == "busoff":
        kind = "bus_off"
    hardware = kind not in FaultLayer.BUS_EVENTS
    if hardware and events is not None and kind not in events:
        raise _Bad(f"unknown node event {kind_s.strip()!r} (have: cut, busoff, "
                   f"{', '.join(events)})")
    if not _NAME.fullmatch(kind):
        raise _Bad(f"bad node event {kind_s.strip()!r}")
    if dur is not None and dur <= 0 and kind != "reboot":
        raise _Bad(f"a {kind} of {dur:g} s does nothing (no '+': for good)")
    if dur is not None and kind == "gateway_dead":
        raise _Bad("a dead gateway stays dead (no '+DURATION'; one that comes back: "
                   "node=N:cut@WHEN+DURATION)")
    nodes = _values(nodes_s, "port")
    if "*" in nodes:
        raise _Bad("a node event needs a node, not '*'")
    for n in nodes:
        if hardware and isinstance(n, str) and not re.fullmatch(r"link\d+", n):
            raise _Bad(f"{kind} is an event of a link: node {n!r} is not one (a number or linkN)")
        e = NodeEvent(kind, str(n), at, dur, source=f"node={val}")
        (layer.extra if hardware else layer.events).append(e)


def _effect(layer: FaultLayer, key: str, val: str, sels: list[str]) -> None:
    if key not in EFFECTS:
        raise _Bad(f"unknown fault {key!r} (have: {', '.join(EFFECTS)}, node, seed)")
    n_fields, takes_rx = EFFECTS[key]
    parts = val.split(":")
    if len(parts) > n_fields:
        raise _Bad(f"{key} takes at most {n_fields} value(s) separated by ':'")
    kw: dict[str, Any] = {}
    for sel in sels:
        k, eq, v = sel.partition("=")
        k = k.strip().lower()
        if not eq or k not in SELECTORS:
            raise _Bad(f"bad selector {sel!r} (have: {', '.join(SELECTORS)})")
        if k in kw:
            raise _Bad(f"selector {k}= given twice")
        if k == "rx" and not takes_rx:
            raise _Bad(f"rx= applies to loss, rxloss, burst, delay and jitter, not {key}")
        kw[k] = _values(v, {"fn": "fn", "node": "node", "id": "id"}.get(k, "port"), k)
    if key == "loss":
        layer.loss(_probability(parts[0]), **kw)
    elif key == "rxloss":
        kw.setdefault("rx", ["*"])
        layer.loss(_probability(parts[0]), **kw)
    elif key == "burst":
        layer.burst(_probability(parts[0]),
                    _whole(parts[1], "burst length") if len(parts) > 1 else 3, **kw)
    elif key == "dup":
        layer.dup(_probability(parts[0]), **kw)
    elif key == "reorder":
        layer.reorder(_probability(parts[0]),
                      _whole(parts[1], "reorder depth") if len(parts) > 1 else 1, **kw)
    elif key == "delay":
        t = _seconds(parts[0], "delay")
        j = _seconds(parts[1], "jitter") if len(parts) > 1 else 0.0
        if t == 0 and j == 0:
            raise _Bad("a delay of 0 with no jitter delays nothing")
        layer.delay(t, j, _probability(parts[2]) if len(parts) > 2 else 1.0, **kw)
    elif key == "jitter":
        j = _seconds(parts[0], "jitter")
        if j == 0:
            raise _Bad("a jitter of 0 delays nothing")
        layer.delay(0.0, j, **kw)
    else:  # corrupt
        if len(parts) > 1 and parts[1].strip() != "retx":
            raise _Bad(f"unknown corrupt mode {parts[1].strip()!r} (have: retx)")
        layer.corrupt(_probability(parts[0]), retransmit=len(parts) > 1, **kw)


def parse_fault_spec(spec: str | None, seed: int | None = None, max_hold: float = 0.01, *,
                     events: Collection[str] | None = HARDWARE_EVENTS) -> FaultLayer:
    """A :class:`FaultLayer` from text (grammar in docs/faults.md); FaultSpecError naming the
    first bad item.  Node events other than ``cut`` and ``busoff`` go to ``layer.extra`` for
    the harness; ``events`` are the ones it knows (None: any name)."""
    items = [x.strip() for x in spec.split(",") if x.strip()] if spec else []
    s = seed
    for it in items:
        key, eq, val = it.partition("=")
        if key.strip().lower() == "seed":
            try:
                s = int(val.strip())
            except ValueError:
                raise FaultSpecError(f"bad fault item {it!r}: seed {val.strip()!r} is not a "
                                     f"whole number") from None
    layer = FaultLayer(seed=0 if s is None else s, max_hold=max_hold)
    for it in items:
        n_rules = len(layer.rules)
        try:
            head, *sels = it.split("/")
            key, eq, val = head.partition("=")
            key = key.strip().lower()
            if not eq or not val.strip():
                raise _Bad("expected key=value")
            if key == "seed":
                if sels:
                    raise _Bad("seed takes no selectors")
                continue
            if key == "node":
                if sels:
                    raise _Bad("node events take no selectors")
                _node_event(layer, val.strip(), events)
            else:
                _effect(layer, key, val, sels)
        except (_Bad, FaultSpecError) as e:
            raise FaultSpecError(f"bad fault item {it!r}: {e}") from None
        for r in layer.rules[n_rules:]:
            r.source = it
    return layer


# -- against a bus ---------------------------------------------------------------------------
def _port_ok(name: str, links: int, ports: Collection[str]) -> bool:
    if name in ports or name == "*":
        return True
    m = _LINK_PORT.fullmatch(name)
    return m is not None and 1 <= int(m.group(1)) <= links


def _first(values: Collection | None, bad) -> Any:
    """The first value (in text order, as ``str``) for which ``bad(v)``; None: none."""
    found = [v for v in values or () if bad(v)]
    return min(found, key=str) if found else None


def check_fault_layer(layer: FaultLayer, *, links: int,
                      ports: Collection[str] = ("host",)) -> list[str]:
    """Check a layer against the bus it will run on: a chain of ``links`` link ports (named
    ``linkK``, tagged ``K``) and the ``ports`` named besides.  FaultSpecError for a selector
    that no frame or port of that bus can match; returns warnings (a rule of probability 0)."""
    warnings: list[str] = []

    def fail(src: str, why: str) -> None:
        raise FaultSpecError(f"fault item {src!r} can never match anything: {why}")

    where = f"the chain has {links} links"
    for r in layer.rules:
        src = r.source or r.kind
        m = r.match
        # the first bad value in text order; O(values), not a sort: a range may name 10^6
        bad = _first(m.nodes, lambda v: not isinstance(v, int) or not 0 <= v <= links)
        if bad is not None:
            fail(src, f"node={bad}: IDs carry node 0 (host, broadcast) or 1..{links} ({where})")
        bad = _first(m.ids, lambda v: not isinstance(v, int) or v & NODE_MASK > links)
        if bad is not None:
            fail(src, f"id={bad} is for no node of this chain ({where})")
        bad = _first(m.senders, lambda v: not _port_ok(v, links, ports))
        if bad is not None:
            fail(src, f"sender={bad}: no such port ({where}, besides: {', '.join(ports)})")
        bad = _first(r.rx, lambda v: not _port_ok(v, links, ports))
        if bad is not None:
            fail(src, f"rx={bad}: no such port ({where}, besides: {', '.join(ports)})")
        if r.p == 0:
            warnings.append(f"fault item {src!r} has probability 0: it injects nothing")
    for ev in [*layer.events, *layer.extra]:
        src = ev.source or f"node={ev.node}:{ev.kind}"
        hardware = ev.kind not in FaultLayer.BUS_EVENTS
        if not _port_ok(ev.node, links, () if hardware else ports):
            fail(src, f"node {ev.node}: no such {'link' if hardware else 'port'} ({where})")
        if isinstance(ev.at, str) and int(ev.at.partition(":")[2]) > links:
            fail(src, f"its trigger {ev.at} names node {ev.at.partition(':')[2]} ({where})")
    return warnings


def idle_rules(layer: FaultLayer) -> list[str]:
    """After a run: the rules that matched no frame or injected no fault, and the bus events
    (cut, busoff) that never fired, as warnings naming their spec items."""
    out = []
    for r in layer.rules:
        src = r.source or r.kind
        if r.p == 0:
            continue  # said before the run
        if r.matched == 0:
            out.append(f"fault item {src!r} matched no frame in this run")
        elif r.fired == 0:
            out.append(f"fault item {src!r} matched {r.matched} frame(s) but injected nothing")
    for ev in layer.events:
        if not ev.fired:
            when = f"its trigger {ev.at} was not seen" if isinstance(ev.at, str) else \
                f"the run ended before t = {ev.at:g} s"
            out.append(f"fault item {ev.source or ev.kind!r} never fired ({when})")
    return out

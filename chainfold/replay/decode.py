"""Frames as protocol messages: one human-readable line or one JSON object per frame.

Every frame falls in one of three kinds:

* ``msg``: a chainfold message (29-bit data frame whose function code is in ``bus/protocol.dbc``
  and whose length and values check out), decoded by :mod:`bus.codec`;
* ``error``: an error frame (CAN_ERR_FLAG), its classes and details decoded as in Linux
  ``include/uapi/linux/can/error.h``;
* ``foreign``: anything else, "not ours", with the reason: ``standard_id`` (11-bit), ``remote``,
  ``fd``, or the :class:`bus.codec.DecodeError` kind (``unknown_id``, ``bad_length``,
  ``bad_value``).

Human lines look like::

    (1.000125) 00300007 FOLD_DONE      from=7     Session=3 Latch=engaged Contact=1 ...
    (1.000300) 20000040 ERROR          bus_off
    (1.000400) 123      (not ours)     standard_id 11 22 33
"""
from __future__ import annotations

import json
from typing import Literal, NamedTuple

from bus.codec import DecodeError, default_codec
from bus.errors import describe_error
from bus.protocol import FUNCTION_MASK, FUNCTION_SHIFT, NODE_MASK, Fn


# -- error frames: decoded as in linux/can/error.h (bus.errors) ---------------------------------
def _error_text(info: dict) -> str:
    parts = [",".join(info["classes"])]
    for k in ("controller", "protocol"):
        if k in info:
            parts.append(f"{k}={','.join(info[k])}")
    for k in ("location", "lost_arbitration_bit", "transceiver", "tec", "rec"):
        if k in info:
            parts.append(f"{k}={info[k]}")
    return " ".join(parts)


# -- messages ----------------------------------------------------------------------------------
class Message(NamedTuple):
    """A frame of ours decoded: name, node, signals (raw ints for enumerated signals, physical
    values otherwise), fn."""

    kind: Literal["msg"]
    name: str
    node: int
    signals: dict
    fn: int
    reason: None = None


class NotOurs(NamedTuple):
    """An error frame (``kind`` "error") or a frame not of ours ("foreign", and why)."""

    kind: Literal["error", "foreign"]
    name: None = None
    node: None = None
    signals: None = None
    fn: None = None
    reason: str | None = None


#: one classified frame: ``item.kind == "msg"`` tells a :class:`Message`
Item = Message | NotOurs

_ERROR = NotOurs("error")
_REMOTE = NotOurs("foreign", reason="remote")
_FD = NotOurs("foreign", reason="fd")
_STD = NotOurs("foreign", reason="standard_id")


def ident_str(frame) -> str:
    if frame.is_error:
        return f"{(frame.arbitration_id & 0x1FFFFFFF) | 0x20000000:08X}"
    return f"{frame.arbitration_id:08X}" if frame.is_extended else f"{frame.arbitration_id:03X}"


def _fmt_value(sig, unit: str | None):
    """value -> text for one signal (choices by name, units, 0.01 scaled values with 2 digits)."""
    choices = sig.choices
    if choices:
        return lambda v: choices.get(v, str(v))
    if unit == "60deg":
        return lambda v: f"{v:+d}({60 * v:+d}deg)"
    if sig.name == "Crc":
        return lambda v: f"0x{v:08X}"
    if not sig.is_int:
        digits = max(0, len(repr(sig.scale).split(".")[-1])) if sig.scale < 1 else 0
        suffix = unit or ""
        return lambda v, d=digits, s=suffix: f"{v:.{d}f}{s}"
    if unit:
        return lambda v, s=unit: f"{v}{s}"
    return str


def _compile_human(spec, units: dict, host: bool):
    """``f(ts, arb, node, sig) -> line`` for one message: a single generated f-string."""
    env: dict = {}
    parts = []
    for i, sg in enumerate(spec.sigs):
        unit = units.get(sg.name)
        v = f"s[{sg.name!r}]"
        if sg.choices:
            env[f"C{i}"] = sg.choices
            parts.append(f"{sg.name}={{C{i}.get({v}, {v})}}")
        elif unit == "60deg":
            parts.append(f"{sg.name}={{{v}:+d}}({{60 * {v}:+d}}deg)")
        elif sg.name == "Crc":
            parts.append(f"{sg.name}=0x{{{v}:08X}}")
        elif not sg.is_int:
            digits = len(repr(sg.scale).split(".")[-1]) if sg.scale < 1 else 0
            parts.append(f"{sg.name}={{{v}:.{digits}f}}{unit or ''}")
        else:
            parts.append(f"{sg.name}={{{v}}}{unit or ''}")
    if spec.fn == Fn.PLAN_CHUNK:
        turns = ",".join(f"{{s['Turn{i}']:+d}}" for i in range(20))
        body = (f"{spec.name:<14} chunk={{node:<5}} Session={{s['Session']}} "
                f"Turns[{{20 * node}}..{{20 * node + 19}}]={turns}")
    else:
        who = "{('to=all' if node == 0 else 'to=' + str(node)):<10}" if host else \
            "{'from=' + str(node):<10}"
        body = f"{spec.name:<14} {who} " + " ".join(parts)
    src = f"def _h(ts, arb, node, s):\n    return f\"({{ts:.6f}}) {{arb:08X}} {body}\"\n"
    exec(src, env)
    return env["_h"]


def _compile_json(spec, host: bool):
    """``f(ts, lineno, arb, node, sig, chan) -> JSON text`` for one message (names and choice
    strings are identifiers, values numbers: nothing to escape; floats by repr as json)."""
    env: dict = {"_r": float.__repr__}
    parts = []
    lines = ["def _j(ts, lineno, arb, node, s, chan):"]
    for i, sg in enumerate(spec.sigs):
        lines.append(f"    v{i} = s[{sg.name!r}]")
        if sg.choices:
            env[f"C{i}"] = {k: '"' + n + '"' for k, n in sg.choices.items()}
            parts.append(f'"{sg.name}":{{C{i}.get(v{i}, v{i})}}')
        elif sg.is_int:
            parts.append(f'"{sg.name}":{{v{i}}}')
        else:
            parts.append(f'"{sg.name}":{{_r(v{i})}}')
    sig = ",".join(parts)
    who = "host" if host else "link"
    text = ('{{"t":{_r(ts)},"line":{lineno},"id":"{arb:08X}","kind":"msg",'
            f'"dlc":{spec.length},{{chan}}"msg":"{spec.name}","fn":{spec.fn},"node":{{node}},'
            f'"from":"{who}","signals":{{{{{sig}}}}}}}}}')
    lines.append(f"    return f\'\'\'{text}\'\'\'")
    exec("\n".join(lines), env)
    return env["_j"]


class Decoder:
    """Classify and format frames. ``choices`` in JSON: value-table names instead of ints."""

    def __init__(self, codec=None):
        self.codec = codec or default_codec()
        self.host_fns = frozenset(fn for fn, s in self.codec.by_fn.items()
                                  if "HOST" in [x.upper() for x in s.senders])
        self._fmt: dict[int, list] = {}
        self._choice_sigs: dict[int, list] = {}
        for fn, spec in self.codec.by_fn.items():
            units = {s.name: s.unit for s in spec.cantools.signals}
            self._fmt[fn] = [(s.name, _fmt_value(s, units.get(s.name))) for s in spec.sigs]
            self._choice_sigs[fn] = [(s.name, s.choices) for s in spec.sigs if s.choices]
        self._decode = self.codec.decode
        self._by_fn = dict(self.codec.by_fn)
        self._human_fast = {}
        self._json_fast = {}
        for fn, spec in self.codec.by_fn.items():
            units = {sg.name: sg.unit for sg in spec.cantools.signals}
            self._human_fast[fn] = _compile_human(spec, units, fn in self.host_fns)
            self._json_fast[fn] = _compile_json(spec, fn in self.host_fns)
        self._chan_cache: dict = {}

    def classify(self, frame) -> Item:
        if frame.is_error:
            return _ERROR
        if frame.is_remote:
            return _REMOTE
        if frame.is_fd:
            return _FD
        if not frame.is_extended:
            return _STD
        arb = frame.arbitration_id
        data = frame.data
        # the codec's own fast path, inlined (same checks; anything odd goes to codec.decode)
        spec = self._by_fn.get(arb >> FUNCTION_SHIFT)
        if spec is not None and len(data) == spec.length:
            v = int.from_bytes(data, "little")
            if not v & spec.reserved:
                sig = spec.fast_decode(v)
                if sig is not None:
                    return Message("msg", spec.name, arb & NODE_MASK, sig, spec.fn)
        try:
            d = self._decode(arb, data)
        except DecodeError as e:
            return NotOurs("foreign", reason=e.kind)
        return Message("msg", d.name, d.node, d.signals, d.fn)

    def is_host(self, fn: int) -> bool:
        return fn in self.host_fns

    # -- human -------------------------------------------------------------------------------
    def human(self, frame, item: Item) -> str:
        if item.kind == "msg":
            return self._human_fast[item.fn](frame.timestamp, frame.arbitration_id, item.node,
                                             item.signals)
        return self.human_slow(frame, item)

    def json_line(self, lineno: int, frame, item: Item) -> str:
        if item.kind == "msg":
            ch = frame.channel
            c = self._chan_cache.get(ch)
            if c is None:
                c = "" if ch is None else f'"channel":{json.dumps(ch)},'
                if len(self._chan_cache) < 1000:
                    self._chan_cache[ch] = c
            return self._json_fast[item.fn](frame.timestamp, lineno, frame.arbitration_id,
                                            item.node, item.signals, c)
        return json.dumps(self.record(lineno, frame, item), separators=(",", ":"))

    def human_slow(self, frame, item: Item) -> str:
        head = f"({frame.timestamp:.6f}) {ident_str(frame):<8} "
        if item.kind == "msg":
            fn = item.fn
            if fn == Fn.PLAN_CHUNK:
                sig = item.signals
                turns = ",".join(f"{sig[f'Turn{i}']:+d}" for i in range(20))
                base = 20 * item.node
                return (f"{head}{item.name:<14} chunk={item.node:<5} Session={sig['Session']} "
                        f"Turns[{base}..{base + 19}]={turns}")
            who = ("to=" + ("all" if item.node == 0 else str(item.node))) if fn in self.host_fns \
                else f"from={item.node}"
            sig = item.signals
            text = " ".join(f"{name}={f(sig[name])}" for name, f in self._fmt[fn])
            return f"{head}{item.name:<14} {who:<10} {text}"
        if item.kind == "error":
            info = describe_error(frame.arbitration_id, frame.data)
            return f"{head}{'ERROR':<14} {_error_text(info)}"
        data = ("R" + str(len(frame.data))) if frame.is_remote else frame.data.hex(" ").upper()
        return f"{head}{'(not ours)':<14} {item.reason:<10} {data}"

    # -- JSON --------------------------------------------------------------------------------
    def record(self, lineno: int, frame, item: Item) -> dict:
        r = {"t": frame.timestamp, "line": lineno, "id": ident_str(frame),
             "kind": item.kind, "dlc": len(frame.data)}
        if frame.channel is not None:
            r["channel"] = frame.channel
        if item.kind == "msg":
            sig = dict(item.signals)
            for name, ch in self._choice_sigs[item.fn]:
                sig[name] = ch.get(sig[name], sig[name])
            r["msg"] = item.name
            r["fn"] = item.fn
            r["node"] = item.node
            r["from"] = "host" if item.fn in self.host_fns else "link"
            r["signals"] = sig
        elif item.kind == "error":
            r["error"] = describe_error(frame.arbitration_id, frame.data)
            r["data"] = frame.data.hex().upper()
        else:
            r["reason"] = item.reason
            r["extended"] = frame.is_extended
            if frame.is_remote:
                r["remote"] = True
            else:
                r["data"] = frame.data.hex().upper()
            if frame.is_fd:
                r["fd"] = True
        return r

    def json_line_slow(self, lineno: int, frame, item: Item) -> str:
        return json.dumps(self.record(lineno, frame, item), separators=(",", ":"))


def function_of(arb: int) -> int:
    return (arb >> FUNCTION_SHIFT) & FUNCTION_MASK


def node_of(arb: int) -> int:
    return arb & NODE_MASK

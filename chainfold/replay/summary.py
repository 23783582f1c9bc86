"""Streaming statistics of a log: memory grows with distinct IDs and time windows, not frames.

* frames per message and per node (link frames by sender; host frames under ``host``);
* bus load per window of ``window`` seconds, from exact frame bits (:mod:`.bits`) at
  ``bitrate``; each frame's bits are counted in the window of its timestamp (the end of the
  frame on the wire, as candump stamps it);
* retransmissions, of chainfold messages only: a message with the same ID and data as the
  previous frame of that ID (a FOLD_CMD retry, a re-sent PLAN_CHUNK, a duplicated FOLD_DONE);
  ``back_to_back`` counts those immediately following their original on the bus (controller
  retransmissions after an end-of-frame error). Frames that are not ours are never counted:
  other protocols send periodic frames whose data often does not change (a vehicle capture
  of 82,558 frames would have shown 20,299 "retransmissions");
* error frames by class, frames that are not ours by reason and by ID, malformed lines;
* for a log of several interfaces (a segmented network, :mod:`.network`), every interface's
  frames and load (``segments``), and the gateways' copies that the figures above leave out
  (``copies``): they count each frame once, where it started.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import TYPE_CHECKING, Any

from bus.errors import error_classes

from .bits import wire_bits
from .decode import Item, ident_str

if TYPE_CHECKING:
    from .network import SegmentLoads

EXAMPLES = 10


class Summary:
    def __init__(self, bitrate: int = 1_000_000, window: float = 0.1):
        self.bitrate = int(bitrate)
        self.window = float(window)
        self.frames = 0
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.t_min = math.inf
        self.t_max = -math.inf
        self.backwards = 0  # timestamps going back
        self.per_msg: Counter = Counter()
        self.per_node: Counter = Counter()  # link node -> frames it sent
        self.host_frames = 0
        self.per_kind: Counter = Counter()
        self.bits_total = 0
        self.windows: Counter = Counter()  # window index -> bits
        self._last_data: dict[int, bytes] = {}
        self._prev_key: tuple | None = None
        self.retrans: Counter = Counter()  # message name (or id) -> repeats
        self.back_to_back = 0
        self.retrans_examples: list[dict] = []
        self.error_frames = 0
        self.error_classes: Counter = Counter()
        self.foreign: Counter = Counter()  # reason -> frames
        self.foreign_ids: Counter = Counter()
        self.malformed = 0
        self.malformed_examples: list[dict] = []
        self._wus = max(1, round(self.window * 1e6))
        self.segments: SegmentLoads | None = None   # set by replay.scan
        self.copies = 0        # frames a gateway forwarded (left out of the figures above)

    def add(self, frame, item: Item, host_fns: frozenset) -> None:
        self.frames += 1
        ts = frame.timestamp
        if self.t_first is None:
            self.t_first = ts
        elif ts < self.t_last:
            self.backwards += 1
        self.t_last = ts
        if ts < self.t_min:
            self.t_min = ts
        if ts > self.t_max:
            self.t_max = ts
        kind = item.kind
        self.per_kind[kind] += 1
        nb = wire_bits(frame)
        self.bits_total += nb
        self.windows[round(ts * 1e6) // self._wus] += nb  # candump stamps are microseconds
        if kind == "msg":
            self.per_msg[item.name] += 1
            if item.fn in host_fns:
                self.host_frames += 1
            else:
                self.per_node[item.node] += 1
        elif kind == "error":
            self.error_frames += 1
            for c in error_classes(frame.arbitration_id):
                self.error_classes[c] += 1
            self._prev_key = None
            return
        else:
            self.foreign[item.reason] += 1
            self.foreign_ids[ident_str(frame)] += 1
            self._prev_key = None  # the retransmission heuristic is our protocol's only
            return
        arb = frame.arbitration_id
        data = frame.data
        key = (arb, data)
        if self._last_data.get(arb) == data:
            name = item.name
            self.retrans[name] += 1
            b2b = self._prev_key == key
            if b2b:
                self.back_to_back += 1
            if len(self.retrans_examples) < EXAMPLES:
                self.retrans_examples.append({"t": ts, "id": ident_str(frame), "msg": name,
                                              "back_to_back": b2b})
        else:
            self._last_data[arb] = data
        self._prev_key = key

    def add_malformed(self, err) -> None:
        self.malformed += 1
        if len(self.malformed_examples) < EXAMPLES:
            self.malformed_examples.append({"line": err.lineno, "reason": err.reason})

    # -- results -----------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        return 0.0 if self.t_first is None else max(0.0, self.t_max - self.t_min)

    def load_series(self) -> list[tuple[float, float]]:
        """(window start time, load 0..1) for every window from the first to the last frame."""
        if not self.windows:
            return []
        cap = self.bitrate * self.window
        lo, hi = min(self.windows), max(self.windows)
        keys = range(lo, hi + 1) if hi - lo < 200_000 else sorted(self.windows)  # gaps: sparse
        return [(k * self._wus / 1e6, self.windows.get(k, 0) / cap) for k in keys]

    def load_mean(self) -> float:
        if not self.windows:
            return 0.0
        lo, hi = min(self.windows), max(self.windows)
        return self.bits_total / (self.bitrate * self.window * (hi - lo + 1))

    def load_max(self) -> tuple[float, float]:
        """(load, window start) of the busiest window."""
        if not self.windows:
            return 0.0, 0.0
        k, b = max(self.windows.items(), key=lambda kv: (kv[1], -kv[0]))
        return b / (self.bitrate * self.window), k * self._wus / 1e6

    def to_json(self, series: bool = True) -> dict:
        lmax, tmax = self.load_max()
        d: dict[str, Any] = {
            "frames": self.frames,
            "t_first": self.t_first, "t_last": self.t_last, "duration": self.duration,
            "timestamps_backwards": self.backwards,
            "kinds": dict(self.per_kind),
            "per_message": dict(self.per_msg.most_common()),
            "host_frames": self.host_frames,
            "per_node": {str(k): v for k, v in sorted(self.per_node.items())},
            "load": {"bitrate": self.bitrate, "window": self.window, "bits": self.bits_total,
                     "mean": self.load_mean(), "max": lmax, "max_at": tmax},
            "retransmissions": {"scope": "chainfold messages only",
                                "total": sum(self.retrans.values()),
                                "back_to_back": self.back_to_back,
                                "per_message": dict(self.retrans.most_common()),
                                "examples": self.retrans_examples},
            "error_frames": {"total": self.error_frames, "classes": dict(self.error_classes)},
            "not_ours": {"total": sum(self.foreign.values()), "reasons": dict(self.foreign),
                         "top_ids": dict(self.foreign_ids.most_common(EXAMPLES))},
            "malformed_lines": {"total": self.malformed, "examples": self.malformed_examples},
        }
        if self.segments is not None and self.segments.segmented:
            d["forwarded_copies"] = self.copies
            d["segments"] = self.segments.rows()
        if series:
            d["load"]["series"] = [[round(t, 9), round(x, 6)] for t, x in self.load_series()]
        return d

    def text(self, rows: int = 20) -> str:
        out: list[str] = []
        self._text_frames(out)
        self._text_messages_and_nodes(out, rows)
        self._text_load(out, rows)
        self._text_retransmissions(out, rows)
        self._text_trouble(out)
        return "\n".join(out)

    def _text_frames(self, out: list[str]) -> None:
        """The frame count and span, and what kind of frames they are."""
        add = out.append
        add("== summary ==")
        if self.t_first is None:
            add("frames: 0")
        else:
            add(f"frames: {self.frames} over {self.duration:.6f} s "
                f"({self.t_min:.6f} .. {self.t_max:.6f})"
                + (f", timestamps going back {self.backwards} times" if self.backwards else ""))
        k = self.per_kind
        add(f"  ours: {k.get('msg', 0)}, error frames: {self.error_frames}, "
            f"not ours: {k.get('foreign', 0)}, malformed lines skipped: {self.malformed}")

    def _text_messages_and_nodes(self, out: list[str], rows: int) -> None:
        """Frames per message, and per node (at most ``rows`` nodes listed)."""
        add = out.append
        if self.per_msg:
            add("per message:")
            for name, n in self.per_msg.most_common():
                add(f"  {name:<16} {n}")
        if self.per_msg:
            nodes = self.per_node
            add(f"per node: host {self.host_frames} frames; {len(nodes)} link nodes sent frames")
            if nodes:
                vals = list(nodes.values())
                add(f"  frames per link node: min {min(vals)}, mean {sum(vals) / len(vals):.2f}, "
                    f"max {max(vals)}")
                if len(nodes) <= rows:
                    for node, n in sorted(nodes.items()):
                        add(f"  node {node:<6} {n}")
                else:
                    add("  busiest: " + ", ".join(f"{nd}: {n}" for nd, n in nodes.most_common(10)))

    def _text_load(self, out: list[str], rows: int) -> None:
        """Bus load (or each segment's), with a bar per stretch of time."""
        add = out.append
        lmax, tmax = self.load_max()
        segs = self.segments
        seg = segs is not None and segs.segmented
        if segs is not None and seg:
            add(f"a segmented network: {len(segs.per)} interfaces; every frame "
                f"counted once, where it started ({self.copies} copies forwarded by gateways "
                f"left out)")
            out.extend(segs.text(rows))
        else:
            add(f"bus load at {self.bitrate} bit/s, windows of {self.window:g} s: mean "
                f"{100 * self.load_mean():.2f} %, max {100 * lmax:.2f} % (window at "
                f"{tmax:.6f})")
        series = [] if seg else self.load_series()
        if series:
            step = max(1, math.ceil(len(series) / rows))
            for i in range(0, len(series), step):
                chunk = series[i:i + step]
                t0 = chunk[0][0]
                peak = max(x for _, x in chunk)
                bar = "#" * min(50, round(peak * 50))
                add(f"  {t0:>16.6f} {100 * peak:6.2f} % {bar}")

    def _text_retransmissions(self, out: list[str], rows: int) -> None:
        """Frames sent again (same ID and data)."""
        add = out.append
        rt = sum(self.retrans.values())
        add(f"retransmissions of chainfold messages (same ID + data again; frames not ours "
            f"are not counted): {rt}"
            + (f", back to back {self.back_to_back}" if rt else ""))
        for name, n in self.retrans.most_common(rows):
            add(f"  {name:<16} {n}")
        for ex in self.retrans_examples[:5]:
            add(f"  e.g. ({ex['t']:.6f}) {ex['id']} {ex['msg']}"
                + (" back to back" if ex["back_to_back"] else ""))

    def _text_trouble(self, out: list[str]) -> None:
        """Error frames, frames not ours, malformed lines."""
        add = out.append
        add(f"error frames: {self.error_frames}"
            + ("" if not self.error_classes else " (" + ", ".join(
                f"{c} {n}" for c, n in self.error_classes.most_common()) + ")"))
        nf = sum(self.foreign.values())
        add(f"not ours: {nf}" + ("" if not nf else " (" + ", ".join(
            f"{r} {n}" for r, n in self.foreign.most_common()) + "); IDs: " + ", ".join(
            f"{i} x{n}" for i, n in self.foreign_ids.most_common(5))))
        add(f"malformed lines: {self.malformed}"
            + ("" if not self.malformed else " (first: " + ", ".join(
                f"line {e['line']}: {e['reason']}" for e in self.malformed_examples[:5]) + ")"))

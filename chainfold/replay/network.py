"""Logs of a segmented network: one log, each segment as its own interface (``candump -l any``).

A frame a gateway forwarded is on the log once per segment it crossed: a FOLD_DONE of link 100
on ``can3``, then ``can2``, ``can1``, ``can0``; a host broadcast the other way. What the chain
did is each frame once, where it started; what each segment carried is every copy on it.

* :class:`ForwardedCopies` tells the copies apart, streaming: a chainfold message with the ID,
  data and flags of one seen on another interface shortly before, which no copy on this
  interface has answered yet, is a copy of it (first in first out, so a chunk the host sends
  again is a new frame, and its copies are matched to it). Error frames and frames that are
  not ours are never copies (a capture of two unrelated buses stays whole).
* :class:`SegmentLoads` is the load of every interface (mean and busiest window), in constant
  memory per interface.
"""
from __future__ import annotations

import math
import re
from collections import deque

from .bits import wire_bits

__all__ = ["ForwardedCopies", "SegmentLoads", "interface_order"]

#: how long after a frame its copies may come (a chain of 3,000 gateways forwards in < 1 s)
COPY_WINDOW_S = 5.0


class ForwardedCopies:
    def __init__(self, window: float = COPY_WINDOW_S):
        self.window = window
        self._recent: dict[tuple, deque] = {}
        self.copies = 0
        self.interfaces: set = set()
        self._seen = 0

    def is_copy(self, frame) -> bool:
        """Is this (our, data) frame a forwarded copy of one logged before? Records it
        otherwise."""
        ch = frame.channel
        self.interfaces.add(ch)
        if len(self.interfaces) < 2:
            return False
        key = (frame.arbitration_id, frame.data, frame.is_extended, frame.is_remote,
               frame.is_fd)
        t = frame.timestamp
        occ = self._recent.get(key)
        if occ is not None:
            while occ and t - occ[0][0] > self.window:
                occ.popleft()
            for o in occ:
                if o[1] != ch and ch not in o[2]:
                    o[2].add(ch)
                    self.copies += 1
                    return True
        else:
            occ = self._recent[key] = deque()
        occ.append((t, ch, set()))
        self._seen += 1
        if self._seen % 100_000 == 0:
            self._prune(t)
        return False

    def _prune(self, now: float) -> None:
        old = [k for k, q in self._recent.items() if not q or now - q[-1][0] > self.window]
        for k in old:
            del self._recent[k]


class _Load:
    __slots__ = ("bits", "cur", "cur_bits", "frames", "max_bits", "max_i", "t_first", "t_last")

    def __init__(self) -> None:
        self.frames = 0
        self.bits = 0
        self.t_first = math.inf
        self.t_last = -math.inf
        self.cur = None
        self.cur_bits = 0
        self.max_bits = 0
        self.max_i = 0


class SegmentLoads:
    """Frames and load per interface, each frame's bits in the window of its timestamp (as
    :class:`~chainfold.replay.summary.Summary` counts them)."""

    def __init__(self, bitrate: int = 1_000_000, window: float = 0.1):
        self.bitrate = int(bitrate)
        self.window = float(window)
        self._wus = max(1, round(self.window * 1e6))
        self.per: dict = {}

    def add(self, frame) -> None:
        ld = self.per.get(frame.channel)
        if ld is None:
            ld = self.per[frame.channel] = _Load()
        ts = frame.timestamp
        nb = wire_bits(frame)
        ld.frames += 1
        ld.bits += nb
        ld.t_first = min(ld.t_first, ts)
        ld.t_last = max(ld.t_last, ts)
        i = round(ts * 1e6) // self._wus
        if i != ld.cur:
            ld.cur = i
            ld.cur_bits = 0
        ld.cur_bits += nb
        if ld.cur_bits > ld.max_bits:
            ld.max_bits, ld.max_i = ld.cur_bits, i

    @property
    def segmented(self) -> bool:
        return len(self.per) > 1

    def rows(self) -> list[dict]:
        cap = self.bitrate * self.window
        out = []
        for ch in interface_order(self.per):
            ld = self.per[ch]
            span = (ld.t_last - ld.t_first) if ld.frames > 1 else 0.0
            windows = max(1, math.ceil(span / self.window + 1e-9))
            out.append({"interface": ch, "frames": ld.frames,
                        "load_mean": ld.bits / (cap * windows),
                        "load_max": ld.max_bits / cap,
                        "load_max_at": ld.max_i * self._wus / 1e6})
        return out

    def text(self, rows: int = 12) -> list[str]:
        r = self.rows()
        out = [f"per interface (segment) at {self.bitrate} bit/s, windows of {self.window:g} s: "
               f"{len(r)} interfaces"]
        show = r if len(r) <= rows else r[:rows // 2] + sorted(
            r[rows // 2:], key=lambda d: -d["load_max"])[:rows // 2]
        for d in show:
            out.append(f"  {d['interface']!s:<10} frames {d['frames']:>9}   load mean "
                       f"{100 * d['load_mean']:6.3f} %, max {100 * d['load_max']:6.2f} % "
                       f"(window at {d['load_max_at']:.6f})")
        if len(r) > rows:
            out.append(f"  ... {len(r) - len(show)} more interfaces (--json has them all)")
        return out


def interface_order(names) -> list:
    """Interfaces in segment order: ``can2`` before ``can10`` (natural order)."""
    def key(x):
        s = "" if x is None else str(x)
        return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]
    return sorted(names, key=key)

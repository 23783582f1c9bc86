"""Bus statistics: frames, bits, busy time and load per window, per ID and per sender."""
from __future__ import annotations

from collections import Counter


class BusStats:
    """Per-bus statistics. Times are loop times (seconds)."""

    def __init__(self, window: float):
        self.window = window
        self.t0: float | None = None
        self.frames = 0
        self.bits = 0
        self.busy_time = 0.0
        self.error_frames = 0
        self.id_collisions = 0
        self.rx_dropped = 0  # per-receiver drops by faults
        self.tx_dropped = 0  # tx overflow, cut-off or bus-off flushes
        self.per_id: Counter = Counter()
        self.per_node: Counter = Counter()  # by sender port name
        self.faults: Counter = Counter()
        self.windows: dict[int, float] = {}
        self.latency_sum = 0.0
        self.latency_max = 0.0
        self.last_time = 0.0

    def _busy(self, start: float, end: float) -> None:
        if self.t0 is None:
            self.t0 = start
        w = self.window
        self.busy_time += end - start
        self.last_time = end
        a = start - self.t0
        b = end - self.t0
        i = int(a // w)
        add = self._add
        while True:
            edge = (i + 1) * w
            if b <= edge:
                add(i, b - a)
                return
            add(i, edge - a)
            a = edge
            i += 1

    def _add(self, i: int, x: float) -> None:
        """``x`` seconds of busy time in window ``i`` (a subclass may keep less)."""
        wins = self.windows
        wins[i] = wins.get(i, 0.0) + x

    def load_series(self) -> list[tuple[float, float]]:
        """``[(window start time, load 0..1), ...]`` over every window since the first frame."""
        if self.t0 is None:
            return []
        last = max(self.windows) if self.windows else -1
        return [(self.t0 + i * self.window, self.windows.get(i, 0.0) / self.window)
                for i in range(last + 1)]

    def load_mean(self, now: float | None = None) -> float:
        """Busy time over the span from the first frame to ``now`` (the last frame's end), and
        over one window at least: a few frames close together never show a mean above the
        busiest window's load."""
        if self.t0 is None:
            return 0.0
        span = (now if now is not None else self.last_time) - self.t0
        return self.busy_time / max(span, self.window) if span > 0 else 0.0

    def load_max(self) -> float:
        return max((v for v in self.windows.values()), default=0.0) / self.window

    def load_max_at(self) -> float:
        """The start time of the busiest window (the earliest of equals)."""
        if not self.windows:
            return self.t0 or 0.0
        i, _v = max(self.windows.items(), key=lambda kv: (kv[1], -kv[0]))
        return (self.t0 or 0.0) + i * self.window

    def per_function(self) -> Counter:
        """Frames per message name (function code in hex for codes not in the protocol)."""
        from .protocol import Fn, function_of
        out: Counter = Counter()
        for arb, n in self.per_id.items():
            fn = function_of(arb)
            try:
                out[Fn(fn).name] += n
            except ValueError:
                out[f"0x{fn:03X}"] += n
        return out

    def as_dict(self) -> dict:
        return {"frames": self.frames, "bits": self.bits, "busy_time_s": self.busy_time,
                "load_mean": self.load_mean(), "load_max": self.load_max(),
                "error_frames": self.error_frames, "id_collisions": self.id_collisions,
                "rx_dropped": self.rx_dropped, "tx_dropped": self.tx_dropped,
                "faults": dict(self.faults), "latency_max_s": self.latency_max,
                "latency_mean_s": self.latency_sum / self.frames if self.frames else 0.0}

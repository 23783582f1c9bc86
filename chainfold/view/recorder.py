"""The faults a simulated bus injects, each with its time, for the view of the run just done.

A log shows what crossed the bus, not what the fault layer did to it (a lost frame is on the wire
and in the log; only its receivers missed it). Every injected fault is counted in
``bus.stats.faults`` (docs/faults.md); :class:`InjectedFaults` swaps that counter, when the bus
is made, for one that also notes the loop time of every count, and taps the bus once to tie the
loop's clock to the log's (the log may carry an epoch). Counts and totals stay the same.

    rec = InjectedFaults()
    layer = rec.layer("loss=0.05,node=7:reboot@3", seed=1)   # pass as faults= to the harness
    ...                                                      # after the run, with its log:
    rec.in_log_clock(log_times)                              # [(t, kind), ...]
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable

__all__ = ["InjectedFaults"]


class _TimedCounter(Counter):
    """A Counter that reports every increment (key, amount) to ``on_add``."""

    def __init__(self, base: Counter, on_add: Callable[[str, int], None]):
        super().__init__()
        self._on_add = None
        self.update(base)
        self._on_add = on_add

    def __setitem__(self, key, value):
        d = value - self.get(key, 0)
        super().__setitem__(key, value)
        if d > 0 and self._on_add is not None:
            self._on_add(key, d)


class InjectedFaults:
    def __init__(self):
        self.events: list[tuple[float, str]] = []  # (loop time, kind)
        self.anchor: tuple[int, float] | None = None  # (frame index on the bus, its loop time)

    def layer(self, spec, seed: int = 0):
        """The fault layer of ``spec`` (a spec string, parsed as the harness would, or a layer
        already parsed), recording."""
        if isinstance(spec, str):
            from bus.faults import parse_fault_spec
            layer = parse_fault_spec(spec, seed=seed)
        else:
            layer = spec
        self._wrap(layer)
        return layer

    def _wrap(self, layer) -> None:
        attach = layer.attach

        def attach_and_record(bus):
            attach(bus)
            self.install(bus)
        layer.attach = attach_and_record
        # a segmented network gives every segment a copy of the layer (bus.segments.clone_faults)
        layer.on_clone = self._wrap

    def install(self, bus) -> None:
        """Record ``bus``'s injected faults from now on (a SimBus: anything else is left be)."""
        import asyncio
        stats = getattr(bus, "stats", None)
        if stats is None or not isinstance(getattr(stats, "faults", None), Counter):
            return
        loop = asyncio.get_running_loop()
        events = self.events

        def on_add(kind: str, n: int) -> None:
            t = loop.time()
            events.extend([(t, str(kind))] * n)
        stats.faults = _TimedCounter(stats.faults, on_add)

        def tap(frame) -> None:
            if self.anchor is None:
                # the tap runs after the bus counted the frame: its index among all frames (the
                # first of a network's segments to carry one: the log's first frame)
                self.anchor = (stats.frames + stats.error_frames - 1, float(frame.timestamp))
            loop.call_soon(_remove_tap, bus, tap)
        bus.add_tap(tap)

    def in_log_clock(self, log_times) -> list[tuple[float, str]]:
        """The events with the log's timestamps (``log_times[i]``: the i-th logged frame's)."""
        off = 0.0
        if self.anchor is not None and 0 <= self.anchor[0] < len(log_times):
            off = float(log_times[self.anchor[0]]) - self.anchor[1]
        return [(t + off, k) for t, k in self.events]


def _remove_tap(bus, tap) -> None:
    try:
        bus.remove_tap(tap)
    except ValueError:
        pass

"""Python's cyclic garbage collector during a simulation.

A fleet of 10^4-10^5 emulated links is millions of long-lived objects (ports and their filters,
firmware and hardware state, the world's arrays) built once, and a fault-free fold makes almost
no cyclic garbage: its events, frames and timer handles are freed by reference counting as soon
as they are handled. With the collector's default thresholds its full collections traverse the
whole fleet again and again, about a quarter of a fold's CPU time (docs/host.md, "Where the time
goes"). While a :class:`QuietCollector` is entered the young generation is collected less often;
:meth:`QuietCollector.freeze` (once the fleet is built) moves everything alive into the
permanent generation, which no collection traverses. When the last rig inside one leaves,
the thresholds are restored and everything is unfrozen: the process collects as before.
Cycles made during the fold (an exception's traceback, a cancelled task) are still collected.

Simulation only: the firmware, the host and the bus never touch the collector.
"""
from __future__ import annotations

import gc

#: allocations (net, of container objects) between collections of the young generation
YOUNG_THRESHOLD = 50_000


#: rigs inside a QuietCollector now, and the thresholds the first one found (rigs may
#: overlap, e.g. two in one loop: the last one out restores)
_active = 0
_saved: tuple[int, ...] | None = None


class QuietCollector:
    def __init__(self, young: int = YOUNG_THRESHOLD):
        self.young = young
        self._entered = False

    def __enter__(self) -> QuietCollector:
        global _active, _saved
        if not self._entered:
            self._entered = True
            if _active == 0:
                _saved = gc.get_threshold()
                gc.set_threshold(max(self.young, _saved[0]), *_saved[1:])
            _active += 1
        return self

    def freeze(self) -> None:
        """Everything alive now (the fleet, built) is left out of every later collection."""
        gc.freeze()

    def __exit__(self, *exc) -> None:
        global _active, _saved
        if not self._entered:
            return
        self._entered = False
        _active -= 1
        if _active == 0:
            gc.unfreeze()
            if _saved is not None:
                gc.set_threshold(*_saved)
                _saved = None

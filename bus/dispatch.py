"""Indexed acceptance-filter dispatch, shared by the simulated bus and the python-can adapter.

Filters with a full mask go in a dict by exact ID; filters that fix the whole function code go
in a dict by function code; others (accept-all, odd masks) in a short list. A frame is offered
only to the ports in its ID bucket, its function bucket and that list, so delivery costs O(1)
per interested receiver. A port matched by several of its filters receives the frame once.
"""
from __future__ import annotations

from .port import FULL_MASK
from .protocol import FUNCTION_ID_MASK, FUNCTION_MASK, FUNCTION_SHIFT


class Dispatcher:
    def __init__(self):
        self.exact: dict[int, list] = {}
        self.by_fn: dict[int, list[tuple]] = {}
        self.general: list[tuple] = []
        self._seq = 0

    def add(self, p) -> None:
        for can_id, mask in (p.filters or [(0, 0)]):
            if mask == FULL_MASK:
                self.exact.setdefault(can_id & mask, []).append(p)
            elif mask & FUNCTION_ID_MASK == FUNCTION_ID_MASK:
                fn = (can_id >> FUNCTION_SHIFT) & FUNCTION_MASK
                self.by_fn.setdefault(fn, []).append((p, can_id & mask, mask))
            else:
                self.general.append((p, can_id & mask, mask))

    def remove(self, p) -> None:
        for k in list(self.exact):
            lst = [q for q in self.exact[k] if q is not p]
            if lst:
                self.exact[k] = lst
            else:
                del self.exact[k]
        for k in list(self.by_fn):
            lst = [e for e in self.by_fn[k] if e[0] is not p]
            if lst:
                self.by_fn[k] = lst
            else:
                del self.by_fn[k]
        self.general = [e for e in self.general if e[0] is not p]

    def receivers(self, arb: int, sender=None) -> list:
        """Online ports whose filters accept ``arb``, each once; the sender only if it asked
        for its own frames."""
        self._seq += 1
        seq = self._seq
        out = []
        for p in self.exact.get(arb, ()):
            if p._seen != seq:
                p._seen = seq
                out.append(p)
        for p, cid, mask in self.by_fn.get((arb >> FUNCTION_SHIFT) & FUNCTION_MASK, ()):
            if p._seen != seq and arb & mask == cid:
                p._seen = seq
                out.append(p)
        for p, cid, mask in self.general:
            if p._seen != seq and arb & mask == cid:
                p._seen = seq
                out.append(p)
        return [p for p in out if (p is not sender or p.receive_own) and p.online]

    def dispatch(self, frame, sender=None) -> int:
        """Deliver ``frame`` to every interested port; returns how many got it."""
        arb = frame.arbitration_id
        self._seq += 1
        seq = self._seq
        n = 0
        for p in self.exact.get(arb, ()):
            if p._seen != seq:
                p._seen = seq
                if p is not sender or p.receive_own:
                    if p.online:
                        p._deliver(frame)
                        n += 1
                    else:
                        p.rx_missed += 1
        for p, cid, mask in self.by_fn.get((arb >> FUNCTION_SHIFT) & FUNCTION_MASK, ()):
            if p._seen != seq and arb & mask == cid:
                p._seen = seq
                if p is not sender or p.receive_own:
                    if p.online:
                        p._deliver(frame)
                        n += 1
                    else:
                        p.rx_missed += 1
        for p, cid, mask in self.general:
            if p._seen != seq and arb & mask == cid:
                p._seen = seq
                if p is not sender or p.receive_own:
                    if p.online:
                        p._deliver(frame)
                        n += 1
                    else:
                        p.rx_missed += 1
        return n

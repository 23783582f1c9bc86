"""Indexed acceptance-filter dispatch, shared by the simulated bus and the python-can adapter.

Filters with a full mask go in a dict by exact ID (the one port that takes an ID, or a bucket of
them when several do); filters that fix the whole function code go in a dict by function code;
others (accept-all, odd masks) in a short list. A frame is offered
only to the ports in its ID bucket, its function bucket and that list, so delivery costs O(1)
per interested receiver. A port matched by several of its filters receives the frame once.
"""
from __future__ import annotations

import asyncio
from typing import Any

from .port import FULL_MASK
from .protocol import FUNCTION_ID_MASK, FUNCTION_MASK, FUNCTION_SHIFT

_ACCEPT_ALL = ((0, 0),)


class Dispatcher:
    """Buckets are insertion-ordered dicts (deterministic order, O(1) removal), so ports can
    change filters cheaply even with 10^4 of them in one function bucket."""

    def __init__(self):
        self.exact: dict[int, Any] = {}  # ID -> its one port, or {port: port}
        self.by_fn: dict[int, dict] = {}
        self.general: dict = {}
        self._seq = 0
        self.callback_errors = 0
        self.last_errors: list[tuple[str, object, BaseException]] = []  # the first 100

    def error(self, p, frame, exc: BaseException) -> None:
        """A receiver's callback raised: count it, report it to the loop, go on delivering
        (one broken node must not stop the bus)."""
        self.callback_errors += 1
        if len(self.last_errors) < 100:
            self.last_errors.append((p.name, frame, exc))
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            return
        loop.call_exception_handler({"message": f"bus receiver {p.name!r} raised",
                                     "exception": exc, "frame": frame})

    def deliver(self, p, frame) -> None:
        """Deliver to one port, containing a raising callback."""
        try:
            p._deliver(frame)
        except Exception as e:
            self.error(p, frame, e)

    def add(self, p) -> None:
        filters = p.filters or _ACCEPT_ALL
        self._add(p, filters)
        p._dfilters = filters  # what remove() takes out again (the filters as indexed)

    def _add(self, p, filters) -> None:
        exact, by_fn = self.exact, self.by_fn
        for can_id, mask in filters:
            if mask == FULL_MASK:
                # most exact IDs have one receiver (a link's own frames): the port itself,
                # no bucket; a second receiver makes it a bucket {port: port} (ports hash
                # by identity)
                b = exact.get(can_id)
                if b is None:
                    exact[can_id] = p
                elif isinstance(b, dict):
                    b[p] = p
                elif b is not p:
                    exact[can_id] = {b: b, p: p}
            elif mask & FUNCTION_ID_MASK == FUNCTION_ID_MASK:
                fn = (can_id >> FUNCTION_SHIFT) & FUNCTION_MASK
                b = by_fn.get(fn)
                if b is None:
                    b = by_fn[fn] = {}
                e = (p, can_id & mask, mask)  # its own key
                b[e] = e
            else:
                e = (p, can_id & mask, mask)
                self.general[e] = e

    def remove(self, p) -> None:
        self._remove(p, getattr(p, "_dfilters", ()))
        p._dfilters = ()

    def refilter(self, p) -> None:
        """``p.filters`` changed: index the filters that came, drop those that went. A port
        keeps its place in the buckets of the filters it kept (a link that starts or stops
        hearing the other links' nacks changes one filter of its 23)."""
        old = getattr(p, "_dfilters", ())
        new = p.filters or _ACCEPT_ALL
        if old == new:
            return
        n, o = len(new), len(old)
        gone: list[tuple[int, int]]
        came: list[tuple[int, int]]
        if n == o + 1 and new[:o] == old:      # one filter more (the fast path, no sets)
            gone, came = [], list(new[o:])
        elif o == n + 1 and old[:n] == new:    # one filter less
            gone, came = list(old[n:]), []
        else:
            gone = [f for f in old if f not in new]
            came = [f for f in new if f not in old]
        # a bucket holds a filter by its key (can_id & mask, mask): one spelt two ways is
        # indexed once, and stays while one spelling is kept
        if gone:
            keep = {(c & m, m) for c, m in new}
            gone = [(c, m) for c, m in gone if (c & m, m) not in keep]
        self._remove(p, gone)
        self._add(p, came)
        p._dfilters = new

    def _remove(self, p, filters) -> None:
        exact, by_fn = self.exact, self.by_fn
        for can_id, mask in filters:
            if mask == FULL_MASK:
                b = exact.get(can_id)
                if b is p:
                    del exact[can_id]
                elif isinstance(b, dict):
                    b.pop(p, None)
                    if not b:
                        del exact[can_id]
                continue
            k = (p, can_id & mask, mask)
            if mask & FUNCTION_ID_MASK == FUNCTION_ID_MASK:
                fn = (can_id >> FUNCTION_SHIFT) & FUNCTION_MASK
                b = by_fn.get(fn)
                if b is not None:
                    b.pop(k, None)
                    if not b:
                        del by_fn[fn]
            else:
                self.general.pop(k, None)

    def exact_receivers(self, arb: int) -> list:
        """The ports whose filters take exactly ``arb`` (full mask), in the order they came."""
        b = self.exact.get(arb)
        if b is None:
            return []
        return list(b.values()) if isinstance(b, dict) else [b]

    def _candidates(self, arb: int) -> tuple[tuple, tuple]:
        """The ports of the exact-ID bucket of ``arb`` (they accept it), and (port, id, mask)
        of every other filter that may accept it: the function-code bucket, the general list
        (a snapshot: filters changed meanwhile apply from the next frame)."""
        b = self.exact.get(arb)
        ex = () if b is None else tuple(b.values()) if isinstance(b, dict) else (b,)
        fb = self.by_fn.get((arb >> FUNCTION_SHIFT) & FUNCTION_MASK)
        gen = self.general
        if fb is None:
            return ex, tuple(gen.values()) if gen else ()
        return ex, (*fb.values(), *gen.values())

    def receivers(self, arb: int, sender=None) -> list:
        """Online ports whose filters accept ``arb``, each once; the sender only if it asked
        for its own frames."""
        self._seq += 1
        seq = self._seq
        out = []
        ex, masked = self._candidates(arb)
        for p in ex:
            if p._seen != seq:
                p._seen = seq
                out.append(p)
        for p, cid, mask in masked:
            if p._seen != seq and arb & mask == cid:
                p._seen = seq
                out.append(p)
        return [p for p in out if (p is not sender or p.receive_own) and p.online]

    def dispatch(self, frame, sender=None) -> int:
        """Deliver ``frame`` to every interested port; returns how many got it. The receivers
        are those of the filters when the frame ends: a port that changes its filters (or a
        port that attaches) while the frame is delivered takes effect from the next frame."""
        arb = frame.arbitration_id
        self._seq += 1
        seq = self._seq
        n = 0
        ex, masked = self._candidates(arb)
        for p in ex:
            if p._seen != seq:
                p._seen = seq
                if p is not sender or p.receive_own:
                    if p.online:
                        try:
                            p._deliver(frame)
                        except Exception as e:
                            self.error(p, frame, e)
                        n += 1
                    else:
                        p.rx_missed += 1
        for p, cid, mask in masked:
            if p._seen != seq and arb & mask == cid:
                p._seen = seq
                if p is not sender or p.receive_own:
                    if p.online:
                        try:
                            p._deliver(frame)
                        except Exception as e:
                            self.error(p, frame, e)
                        n += 1
                    else:
                        p.rx_missed += 1
        return n

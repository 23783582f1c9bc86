"""Indexed acceptance-filter dispatch, shared by the simulated bus and the python-can adapter.

Filters with a full mask are indexed by exact ID (the one port that takes an ID, or a tuple
of them when several do), in a table by node number per function code or, for broadcast IDs,
in a dict; filters that fix the whole function code go in a dict by function code;
others (accept-all, odd masks) in a short list. A frame is offered
only to the ports in its ID bucket, its function bucket and that list, so delivery costs O(1)
per interested receiver. A port matched by several of its filters receives the frame once.
"""
from __future__ import annotations

import asyncio
from typing import Any

from .port import FULL_MASK
from .protocol import FUNCTION_ID_MASK, FUNCTION_MASK, FUNCTION_SHIFT, NODE_MASK

_ACCEPT_ALL = ((0, 0),)


class Dispatcher:
    """Function buckets are insertion-ordered dicts (deterministic order, O(1) removal), so
    ports can change filters cheaply even with 10^4 of them in one function bucket. An exact
    ID maps to its one port, or to a tuple of its ports in the order they came (an ID has
    one or two receivers: a link's own frames, and its FOLD_DONE that its successor hears); an
    ID with more than ``SMALL`` receivers (a broadcast one) maps to a dict ``{port: port}``."""

    SMALL = 4
    #: a node table grows to a new node number while it stays within twice its length plus
    #: this (numbers 1..N attached in any order); a number far beyond goes in the dict
    TABLE_SLACK = 1024

    def __init__(self):
        # exact ID -> its one port, (port, ...) or {port: port}: by node number in a table
        # per function code (``nodes[id >> FUNCTION_SHIFT][id & NODE_MASK]``, 8 bytes a
        # slot: 15 own IDs of each of 10^5 links took ~840 bytes a link as dict entries),
        # node 0 (broadcast) and far-off numbers in ``exact``
        self.nodes: dict[int, list] = {}
        self.exact: dict[int, Any] = {}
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

    # -- the exact-ID index: node tables and the dict ---------------------------------------
    def _exact_get(self, arb: int):
        """The bucket of exact ID ``arb``: None, a port, a tuple or a dict of ports."""
        lst = self.nodes.get(arb >> FUNCTION_SHIFT)
        if lst is not None:
            node = arb & NODE_MASK
            if node < len(lst):
                b = lst[node]
                if b is not None:
                    return b
        return self.exact.get(arb)

    def _exact_set(self, arb: int, b) -> None:
        """Make ``b`` (None: no receiver) the bucket of ``arb``, where it is kept: a node
        table's slot, or the dict (node 0, a number far beyond the table, or an ID the dict
        already holds)."""
        node = arb & NODE_MASK
        if node and arb not in self.exact:
            fn = arb >> FUNCTION_SHIFT
            lst = self.nodes.get(fn)
            if lst is None:
                if b is None:
                    return
                lst = self.nodes[fn] = []
            if node < len(lst):
                lst[node] = b
                return
            if b is None:
                return  # beyond the table: not there
            n = len(lst)
            if node <= 2 * n + self.TABLE_SLACK:
                # ahead by an eighth (numbers 1..N come in order: the next ones find their
                # slot, the fast path of _add)
                lst.extend([None] * (node + 1 - n + (n >> 3)))
                lst[node] = b
                return
        if b is None:
            self.exact.pop(arb, None)
        else:
            self.exact[arb] = b

    def _exact_add(self, arb: int, p) -> None:
        # most exact IDs have one receiver (a link's own frames): the port itself, no
        # bucket; a few receivers make it a tuple of them (56 bytes for two; a dict takes
        # 232), more a dict (ports hash by identity)
        node = arb & NODE_MASK
        lst = self.nodes.get(arb >> FUNCTION_SHIFT)
        if lst is not None and 0 < node < len(lst) and lst[node] is None and \
                arb not in self.exact:
            lst[node] = p  # the common case: a link's own ID, first taken
            return
        b = self._exact_get(arb)
        if b is None:
            self._exact_set(arb, p)
        elif type(b) is tuple:
            if p not in b:
                self._exact_set(arb, (*b, p) if len(b) < self.SMALL else
                                {**{q: q for q in b}, p: p})
        elif isinstance(b, dict):
            b[p] = p
        elif b is not p:
            self._exact_set(arb, (b, p))

    def _exact_remove(self, arb: int, p) -> None:
        lst = self.nodes.get(arb >> FUNCTION_SHIFT)
        if lst is not None:
            node = arb & NODE_MASK
            if node < len(lst) and lst[node] is p:
                lst[node] = None  # the common case: its one port
                return
        b = self._exact_get(arb)
        if b is p:
            self._exact_set(arb, None)
        elif type(b) is tuple:
            if p in b:
                rest = tuple(q for q in b if q is not p)
                self._exact_set(arb, rest if len(rest) > 1 else rest[0])
        elif isinstance(b, dict):
            b.pop(p, None)
            if not b:
                self._exact_set(arb, None)

    # -- ports ------------------------------------------------------------------------------
    def add(self, p) -> None:
        filters = p.filters or _ACCEPT_ALL
        self._add(p, filters)
        p._dfilters = filters  # what remove() takes out again (the filters as indexed)

    def _add(self, p, filters) -> None:
        by_fn = self.by_fn
        nodes, exact = self.nodes, self.exact
        for can_id, mask in filters:
            if mask == FULL_MASK:
                # the common case inlined: a link's own ID, first taken, in its table
                node = can_id & NODE_MASK
                lst = nodes.get(can_id >> FUNCTION_SHIFT)
                if lst is not None and 0 < node < len(lst) and lst[node] is None and \
                        can_id not in exact:
                    lst[node] = p
                elif node == 0 and type(b := exact.get(can_id)) is dict:
                    b[p] = p  # a broadcast ID (5 of a link's filters): its dict of ports
                else:
                    self._exact_add(can_id, p)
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
        by_fn = self.by_fn
        nodes, exact = self.nodes, self.exact
        for can_id, mask in filters:
            if mask == FULL_MASK:
                lst = nodes.get(can_id >> FUNCTION_SHIFT)
                node = can_id & NODE_MASK
                if lst is not None and node < len(lst) and lst[node] is p:
                    lst[node] = None  # the common case inlined: its one port
                elif node == 0 and type(b := exact.get(can_id)) is dict and len(b) > 1:
                    b.pop(p, None)  # a broadcast ID: its dict of ports stays
                else:
                    self._exact_remove(can_id, p)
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
        b = self._exact_get(arb)
        if b is None:
            return []
        if type(b) is tuple:
            return list(b)
        return list(b.values()) if isinstance(b, dict) else [b]

    def _candidates(self, arb: int) -> tuple[tuple, tuple]:
        """The ports of the exact-ID bucket of ``arb`` (they accept it), and (port, id, mask)
        of every other filter that may accept it: the function-code bucket, the general list
        (a snapshot: filters changed meanwhile apply from the next frame)."""
        b = self._exact_get(arb)
        if b is None:
            ex = ()
        elif type(b) is tuple:
            ex = b
        else:
            ex = tuple(b.values()) if isinstance(b, dict) else (b,)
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

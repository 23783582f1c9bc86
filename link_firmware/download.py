"""A link's copy of one plan download (sans-IO data; the protocol is in the firmware).

:class:`PlanDownload` accumulates the PLAN_CHUNK turn codes of one session in O(1) memory when
they arrive in order: the CRC-32 runs over the chunks, and the most recent in-order chunk is held
back (``held``) because the last one is cut to the plan length, which may only be known from
PLAN_END. Out-of-order chunks are buffered until the gap fills. It keeps only this link's own
turn code (``own``). With authentication (``secure``), a SHA-256 of the same bytes runs beside
the CRC: the plan digest that PLAN_END's MAC covers (``bus.secoc``), and the PLAN_END
candidates waiting for it (``end_auth``).

:class:`ChunkTurns` turns a chunk's 8 bytes into its 20 three-bit turn codes, memoised by
content: every link of a chain decodes the same chunks, so a fleet of emulated links shares one
(``Firmware(chunk_turns=...)``); a single link has its own.
"""
from __future__ import annotations

import hashlib
import zlib
from collections import Counter

from bus.codec import unpack_chunk
from bus.protocol import TURNS_PER_CHUNK

__all__ = ["MAX_BUFFERED_CHUNKS", "ChunkStreams", "ChunkTurns", "PlanDownload"]

#: out-of-order chunks a link buffers at most
MAX_BUFFERED_CHUNKS = 4096


class ChunkTurns:
    """``turns(data) -> bytes``: the 20 turn codes of a PLAN_CHUNK payload, ``t & 7`` each.

    Raises ``bus.codec.DecodeError`` for a payload that does not unpack. ``memo`` (content ->
    codes, at most ``limit`` entries, then cleared) is public so that the firmware's in-order
    path reads it without a call.
    """

    __slots__ = ("limit", "memo")

    def __init__(self, limit: int = 65536):
        self.limit = limit
        self.memo: dict[bytes, bytes] = {}

    def turns(self, data: bytes) -> bytes:
        b = self.memo.get(data)
        if b is None:
            b = bytes(t & 7 for t in unpack_chunk(data)[1])
            if len(self.memo) > self.limit:
                self.memo.clear()
            self.memo[data] = b
        return b


class _Chunks:
    """The chunk state of a download: what only the chunks heard so far decide (the CRC and
    SHA-256 run, the held chunk, the out-of-order buffer). Links that started the same download
    at the same point and hear the same chunks share one (:class:`ChunkStreams`)."""

    __slots__ = ("ahead", "buf", "counts", "held", "next", "own_at", "plans", "pool", "riders",
                 "run", "sha")

    def __init__(self, secure: bool, pool: ChunkStreams | None = None):
        self.next = 0                      # the next chunk index expected in order
        self.run = 0                       # CRC-32 of the chunks before ``held``
        self.held: bytes | None = None     # the last in-order chunk's turn codes
        self.buf: dict[int, bytes] = {}    # out-of-order chunks
        self.sha = hashlib.sha256() if secure else None   # of the chunks before ``held``
        self.pool = pool                   # shared: the pool that hands it out, else None
        self.riders: dict[PlanDownload, int] = {}             # rider -> its own chunk
        self.own_at: dict[int, dict[PlanDownload, int]] = {}   # chunk -> {rider: position}
        #: (count, CRC) -> riders that know the plan so (None, None: not yet): the riders of
        #: an implicit download learn it from PLAN_END one by one
        self.plans: Counter = Counter()
        #: what each rider's firmware would have counted (dup_chunk, chunk_out_of_order, ...):
        #: added to its counters when it leaves
        self.counts: Counter = Counter()
        #: (index, turns, the state after them): what taking chunk ``index`` (then the
        #: buffered chunks after it) makes of this state, worked out once when that chunk
        #: completes a shared download (:meth:`ChunkStreams.deliver`); its riders' private
        #: copies adopt it (:meth:`PlanDownload.append`) instead of each running the CRC and
        #: SHA-256 over the chunks buffered behind the last gap
        self.ahead: tuple[int, bytes, _Chunks] | None = None

    def pristine(self) -> bool:
        return self.next == 0 and self.held is None and not self.buf and not self.counts

    def copy(self) -> _Chunks:
        """A private copy of the chunk state (no riders: what a shared state keeps for them
        is not made, 10^4 links take one each when their download completes)."""
        c = _Chunks.__new__(_Chunks)
        c.next, c.run, c.held, c.buf = self.next, self.run, self.held, dict(self.buf)
        c.sha = None if self.sha is None else self.sha.copy()
        c.pool = None
        c.ahead = self.ahead
        return c

    def advanced(self, turns: bytes) -> _Chunks:
        """A private copy of this state after chunk ``next`` (``turns``) and the buffered
        chunks that follow it in order."""
        c = self.copy()
        c.ahead = None
        c.take_in_order(turns)
        return c

    def adopt(self, a: _Chunks) -> None:
        """Become (a private copy of) state ``a``."""
        self.next, self.run, self.held, self.buf = a.next, a.run, a.held, dict(a.buf)
        self.sha = None if a.sha is None else a.sha.copy()
        self.ahead = None

    def take(self, turns: bytes) -> None:
        held = self.held
        if held is not None:
            self.run = zlib.crc32(held, self.run)
            if self.sha is not None:
                self.sha.update(held)
        self.held = turns

    def take_in_order(self, turns: bytes) -> None:
        """Chunk ``next`` (``turns``), then the buffered chunks that follow it in order."""
        self.take(turns)
        nxt = self.next = self.next + 1
        buf = self.buf
        while buf and nxt in buf:
            self.take(buf.pop(nxt))
            nxt = self.next = nxt + 1


class PlanDownload:
    """One session's plan download as one link receives it.

    The chunk state (``next``, ``run``, ``held``, ``buf``, ``sha``) may be shared with other
    links of a simulated fleet (:class:`ChunkStreams`): it is copied before this link changes
    it on its own (copy on write), so that sharing never changes what a link does.
    """

    __slots__ = ("authentic", "c", "crc", "end_auth", "end_seen", "n", "n_ch", "own", "owner",
                 "session")

    def __init__(self, session: int, n: int | None = None, crc: int | None = None,
                 secure: bool = False, streams: ChunkStreams | None = None, owner=None,
                 own: tuple[int, int] = (-1, 0)):
        self.session = session
        self.n: int | None = None
        self.crc: int | None = None
        self.n_ch: int | None = None
        self.set_plan(n, crc)
        self.own: int | None = None        # this link's turn code, once its chunk came
        self.end_seen = False
        self.authentic = False             # an authenticated PLAN_END covers these chunks
        self.end_auth: list = []           # PLAN_END pairs waiting for the digest (Verified)
        self.owner = owner
        if streams is not None:
            self.c = streams.join(self, secure, own)
        else:
            self.c = _Chunks(secure)

    # the chunk state, read through; every change goes through _mine()
    @property
    def next(self) -> int:
        return self.c.next

    @property
    def run(self) -> int:
        return self.c.run

    @property
    def held(self) -> bytes | None:
        return self.c.held

    @property
    def buf(self) -> dict[int, bytes]:
        """Out-of-order chunks (read only: :meth:`buffer` adds one)."""
        return self.c.buf

    @property
    def shared(self) -> bool:
        return self.c.pool is not None

    def _mine(self) -> _Chunks:
        c = self.c
        if c.pool is not None:
            self.unshare()
            c = self.c
        return c

    def unshare(self) -> None:
        """Leave the shared chunk state (a private copy from now on)."""
        c = self.c
        if c.pool is not None:
            self.c = c.copy()
            if c.counts and self.owner is not None:
                self.owner.counters.update(c.counts)
            c.pool.leave(c, self)

    def set_plan(self, n: int | None, crc: int | None) -> None:
        """The plan's length and CRC (from PLAN_BEGIN, or PLAN_END when BEGIN was lost)."""
        c = getattr(self, "c", None)
        if c is not None and c.pool is not None and (n, crc) != (self.n, self.crc):
            # the chunk state does not depend on the plan's length: the stream only shares
            # chunks while its riders agree on it (ChunkStreams.deliver)
            c.pool.replan(c, (self.n, self.crc), (n, crc))
        self.n = n
        self.crc = crc
        self.n_ch = None if n is None else (n + TURNS_PER_CHUNK - 1) // TURNS_PER_CHUNK

    def complete(self) -> bool:
        return self.n_ch is not None and self.crc is not None and self.c.next >= self.n_ch

    def crc_ok(self) -> bool:
        n_ch = self.n_ch
        c = self.c
        if n_ch is None or self.n is None or c.next != n_ch:
            return False
        run = c.run
        if c.held is not None:
            last = self.n - TURNS_PER_CHUNK * (n_ch - 1)
            run = zlib.crc32(c.held[:last], run)
        return run == self.crc

    def append(self, turns: bytes) -> None:
        """The next chunk in order (``next`` moves on), then any buffered successors."""
        c = self._mine()
        a = c.ahead
        if a is not None:
            c.ahead = None
            if a[0] == c.next and a[1] == turns:
                c.adopt(a[2])  # worked out once for every rider of the shared state
                return
        c.take_in_order(turns)

    def buffer(self, index: int, turns: bytes) -> None:
        """An out-of-order chunk, kept until the gap before it fills."""
        c = self._mine()
        c.ahead = None
        c.buf[index] = turns

    def digest_for(self, n: int) -> bytes | None:
        """The plan digest if this download holds exactly the chunks of an ``n``-turn plan."""
        c = self.c
        if c.sha is None:
            return None
        n_ch = (n + TURNS_PER_CHUNK - 1) // TURNS_PER_CHUNK
        if n == 0 and c.next == 0:
            return hashlib.sha256().digest()
        if n < 1 or c.next != n_ch or c.held is None:
            return None
        h = c.sha.copy()
        h.update(c.held[:n - TURNS_PER_CHUNK * (n_ch - 1)])
        return h.digest()

    def reset_chunks(self) -> None:
        c = self._mine()
        c.ahead = None
        c.next = 0
        c.run = 0
        c.held = None
        c.buf.clear()
        if c.sha is not None:
            c.sha = hashlib.sha256()
        self.authentic = False


class ChunkStreams:
    """Shared chunk state for the links of one simulated fleet (never on a real link).

    Every link hears every PLAN_CHUNK and runs the same CRC over the same chunks: N links x
    N/20 chunks of identical work. The links that open the same download (session, count, CRC,
    authentication) before any chunk came share one chunk state, and :meth:`deliver` advances
    it once for all of them, keeping each one's own turn code. A download whose PLAN_BEGIN was
    lost is opened by its first chunk, count and CRC unknown: the fleet opens those first
    (``Firmware.open_download_for``), so that they share one state too, and its riders go on
    sharing it after each has learnt count and CRC from PLAN_END (the state does not depend on
    them; chunks are shared only while the riders agree, :meth:`replan`). A link that has to
    do anything else with it (the chunk that completes the download, a reset, a reboot, a
    plan other than the others') first takes a private copy (:meth:`PlanDownload.unshare`),
    so every link still does exactly what it would do alone. ``listener(download, riding)``
    hears every link that joins or leaves.
    """

    def __init__(self, listener=None):
        self.open: dict[tuple, _Chunks] = {}     # per download: the state new links may join
        self.live: dict[_Chunks, None] = {}      # every state with riders, oldest first
        self.listener = listener

    def join(self, dl: PlanDownload, secure: bool, own: tuple[int, int]) -> _Chunks:
        key = (dl.session, dl.n, dl.crc, secure)
        c = self.open.get(key)
        if c is None or not c.pristine():
            c = self.open[key] = _Chunks(secure, self)
        chunk, pos = own
        c.riders[dl] = chunk
        c.plans[(dl.n, dl.crc)] += 1
        self.live[c] = None
        if chunk >= 0:
            c.own_at.setdefault(chunk, {})[dl] = pos
        if self.listener is not None:
            self.listener(dl, True)
        return c

    def leave(self, c: _Chunks, dl: PlanDownload) -> None:
        chunk = c.riders.pop(dl, -1)
        self.replan(c, (dl.n, dl.crc), None)
        at = c.own_at.get(chunk)
        if at is not None:
            at.pop(dl, None)   # O(1): N links leave at the end of a download
        if not c.riders:
            self.live.pop(c, None)
            for k, v in list(self.open.items()):
                if v is c:
                    del self.open[k]
        if self.listener is not None:
            self.listener(dl, False)

    @staticmethod
    def replan(c: _Chunks, old: tuple, new: tuple | None) -> None:
        """A rider of ``c`` learnt the plan as ``new`` (None: it left)."""
        left = c.plans[old] - 1
        if left > 0:
            c.plans[old] = left
        else:
            del c.plans[old]
        if new is not None:
            c.plans[new] += 1

    def streams(self) -> list[_Chunks]:
        """Every chunk state that links ride now (a link that joins a download later than the
        others rides a state of its own: theirs has moved on)."""
        return list(self.live)

    def deliver(self, c: _Chunks, index: int, session: int, turns: bytes) -> bool:
        """Chunk ``index`` of ``session`` (its turn codes ``turns``) for every rider of ``c``:
        what each rider's firmware would do with it alone (``Firmware._on_chunk``: the next
        chunk in order, one out of order buffered, a duplicate or one beyond the plan
        counted; the plan's length may be unknown yet: its PLAN_BEGIN was lost), done once,
        as long as no action follows (it does not complete the download) and the riders
        agree on the plan. False (nothing done) otherwise: the caller gives it to each link."""
        c.ahead = None   # (worked out for the state as it was)
        if not c.riders or len(c.plans) != 1:
            return False
        dl = next(iter(c.riders))   # the riders agree on session (join's key) and plan
        n_ch = dl.n_ch
        if dl.session != session:
            return False
        if n_ch is not None and index >= n_ch:
            c.counts["chunk_out_of_range"] += 1
            return True
        if index < c.next or index in c.buf:
            c.counts["dup_chunk"] += 1
            return True
        if index != c.next:
            self._own(c, index, turns)
            if len(c.buf) >= MAX_BUFFERED_CHUNKS:
                c.counts["chunk_buffer_full"] += 1
                return True
            c.buf[index] = turns
            c.counts["chunk_out_of_order"] += 1
            return True
        nxt = index + 1
        while nxt in c.buf:
            nxt += 1
        if n_ch is not None and dl.crc is not None and nxt >= n_ch:
            # it completes the download: every link checks and acts on its own, from its
            # private copy of the state, which takes the chunk as worked out here once
            c.ahead = (index, turns, c.advanced(turns))
            return False
        self._own(c, index, turns)
        c.take(turns)
        nxt = c.next = index + 1
        buf = c.buf
        while buf and nxt in buf:
            c.take(buf.pop(nxt))
            nxt = c.next = nxt + 1
        return True

    @staticmethod
    def _own(c: _Chunks, index: int, turns: bytes) -> None:
        at = c.own_at.get(index)
        if at:
            for r, pos in at.items():
                t = turns[pos]
                r.own = t - 8 if t > 3 else t

    def pending_counts(self) -> Counter:
        """The counts of the riders still riding, as their firmware would hold them."""
        out: Counter = Counter()
        for c in self.live:
            for _ in c.riders:
                out.update(c.counts)
        return out

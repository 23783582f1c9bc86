"""Secure onboard communication for classic CAN, SecOC-style: truncated MACs with freshness.

Classic CAN carries no sender and no authentication. With a key provisioned in the host and in
every link, each authenticated host frame (NMT, FOLD_CMD, PROBE_CMD, PLAN_BEGIN, PLAN_END) is
followed by an AUTH frame (same node field) carrying::

    Kind (which frame) | Fv (24-bit freshness value) | Mac (32 bits)
    Mac = HMAC-SHA256(key, "chainfold-secoc-1" | epoch | ID | DLC | data | Fv [| digest])[:4]

(``digest``: for PLAN_BEGIN and PLAN_END, the plan digest.)

``epoch`` (32 bits) is opened by the host with NMT open_session (Param = epoch, itself
authenticated with that epoch): a link accepts an epoch only if it is greater than every epoch
it accepted before (kept in non-volatile memory), so nothing recorded in an earlier epoch is
ever accepted again. ``Fv`` counts the host's authenticated frames in the epoch; a link accepts
each value once, within a window (:class:`FreshnessWindow`, as IPsec's anti-replay window), so
a replay of an earlier moment is refused and reordering by a few frames is not. PLAN_CHUNKs are
not authenticated one by one: the Mac of PLAN_BEGIN and of PLAN_END also covers the SHA-256 of
the whole plan (:func:`plan_digest`), which every link computes as the chunks come in, so a plan
is accepted only if every turn code is the host's (PLAN_BEGIN's AUTH follows the last chunk).
ESTOP and STATUS_REQ are never authenticated (a stop must always work; a status request
changes nothing), nor are the links' own frames.

This module is the mechanism, for both sides; it knows nothing of folding. The host side is
:class:`Authenticator` (sans-IO) and :class:`SecureBus` (a bus adapter that adds the AUTH frames
to what a host sends); the link side is in ``link_firmware.firmware``. docs/security.md says
what it defends and what it costs.

The key: :func:`provisioned_key` reads ``$CHAINFOLD_KEY_FILE`` (16 to 64 bytes, raw or hex;
the CLI's ``--key-file`` is checked by ``chainfold.keys``);
without it, :data:`DEMO_KEY`, which is public: a simulated chain demonstrates and tests the
mechanism with it, a deployment provisions its own.
"""
from __future__ import annotations

import asyncio
import hashlib
import hmac
import os
from collections.abc import Callable, Iterable
from typing import Any

from .codec import default_codec, unpack_chunk
from .frame import Frame
from .port import as_frame
from .protocol import (
    FUNCTION_SHIFT,
    NODE_MASK,
    TURNS_PER_CHUNK,
    AckReason,
    AuthKind,
    Fn,
    NmtCommand,
)

__all__ = ["DEMO_KEY", "KEY_BYTES", "KIND_OF", "MAC_BYTES", "SECURED", "WINDOW", "Authenticator",
           "FreshnessWindow", "SecureBus", "mac", "parse_key", "plan_digest", "provisioned_key"]

MAC_BYTES = 4
FV_MAX = (1 << 24) - 1
WINDOW = 64
_LABEL = b"chainfold-secoc-1"
#: the key of simulated chains (public: anyone can read it here)
DEMO_KEY = hashlib.sha256(b"chainfold demo key: simulation only, not a secret").digest()[:16]

#: authenticated host functions -> AUTH.Kind
KIND_OF = {Fn.NMT: AuthKind.NMT, Fn.FOLD_CMD: AuthKind.FOLD_CMD,
           Fn.PROBE_CMD: AuthKind.PROBE_CMD, Fn.PLAN_BEGIN: AuthKind.PLAN_BEGIN,
           Fn.PLAN_END: AuthKind.PLAN_END}
SECURED = frozenset(int(f) for f in KIND_OF)
FN_OF = {int(k): int(f) for f, k in KIND_OF.items()}


#: a key is 16..64 bytes (HMAC-SHA256 takes up to its 64-byte block as it is); a key file
#: larger than this is not a key file (hex text of 64 bytes, whitespace and a newline)
KEY_BYTES = (16, 64)
KEY_FILE_MAX = 1024


def parse_key(raw: bytes, where: str) -> bytes:
    """The key in a key file's bytes: hex text (whitespace around it ignored), else the raw
    bytes as they are. Raises ValueError, naming ``where``, unless 16..64 bytes of key."""
    try:
        text = raw.decode("ascii").strip()
        key = bytes.fromhex(text) if text else raw
    except (UnicodeDecodeError, ValueError):
        key = raw  # raw bytes, as they are
    lo, hi = KEY_BYTES
    if not lo <= len(key) <= hi:
        raise ValueError(f"{where}: a key is {lo} to {hi} bytes, raw or as hex text (this "
                         f"file holds {len(key)})")
    return key


def provisioned_key() -> bytes:
    """The key in ``$CHAINFOLD_KEY_FILE`` (raw bytes, or hex text), else :data:`DEMO_KEY`.

    Raises ValueError for a file that does not hold 16 to 64 bytes of key."""
    path = os.environ.get("CHAINFOLD_KEY_FILE")
    if not path:
        return DEMO_KEY
    with open(path, "rb") as f:
        raw = f.read(KEY_FILE_MAX + 1)
    return parse_key(raw, path)


def mac(key: bytes, epoch: int, arbitration_id: int, data: bytes, fv: int,
        extra: bytes = b"") -> int:
    """The truncated MAC of a frame (``extra``: PLAN_END's plan digest), as AUTH.Mac."""
    msg = b"".join((_LABEL, epoch.to_bytes(4, "big"), arbitration_id.to_bytes(4, "big"),
                    bytes((len(data),)), bytes(data), fv.to_bytes(3, "big"), extra))
    return int.from_bytes(hmac.digest(key, msg, "sha256")[:MAC_BYTES], "big")


def plan_digest(turns: Iterable[int]) -> bytes:
    """SHA-256 of a plan's turn codes, over the bytes its CRC-32 covers (``t & 7`` each)."""
    return hashlib.sha256(bytes(t & 7 for t in turns)).digest()


class FreshnessWindow:
    """Which freshness values were accepted: each once, none ``WINDOW`` or more below the
    highest. ``accept(fv)`` records it and says whether it was fresh."""

    __slots__ = ("bits", "top")

    def __init__(self) -> None:
        self.top = 0        # highest value accepted (0: none yet; values start at 1)
        self.bits = 0       # bit i: top - i was accepted

    def fresh(self, fv: int) -> bool:
        if fv > self.top:
            return True
        d = self.top - fv
        return d < WINDOW and not (self.bits >> d) & 1 and fv > 0

    def accept(self, fv: int) -> bool:
        if not self.fresh(fv):
            return False
        if fv > self.top:
            shift = fv - self.top
            self.bits = ((self.bits << shift) | 1) & ((1 << WINDOW) - 1) if shift < WINDOW else 1
            self.top = fv
        else:
            self.bits |= 1 << (self.top - fv)
        return True


class Authenticator:
    """The host's side (sans-IO): ``protect(arbitration_id, data)`` -> the frames to send.

    A secured frame gets its AUTH frame after it; the first one, every NMT enumerate, every
    broadcast NMT clear_fault (a recovery: links hold an earlier host's epoch) and every
    PLAN_BEGIN get an NMT open_session of ``epoch`` before them (a link that joins late learns
    the epoch there; one that has it counts a repeat as nothing). PLAN_CHUNKs pass unchanged
    and are remembered: the AUTH of PLAN_BEGIN and of PLAN_END covers the plan digest, so
    PLAN_BEGIN's goes out after the plan's last chunk (either signs the plan: a link that lost
    one pair has the other).
    """

    def __init__(self, key: bytes, epoch: int):
        if not 1 <= epoch <= 0xFFFFFFFF:
            raise ValueError(f"epoch {epoch} out of 1..2^32-1")
        self.key = key
        self.epoch = epoch
        self.fv = 0
        self.opened = False
        self.codec = default_codec()
        self._plans: dict[int, _PlanSeen] = {}   # session -> its plan frames

    def _auth(self, arb: int, data: bytes, extra: bytes = b"") -> tuple[int, bytes]:
        if self.fv >= FV_MAX:
            raise RuntimeError("freshness counter exhausted: open a new epoch")
        self.fv += 1
        fn = arb >> FUNCTION_SHIFT
        return self.codec.encode("AUTH", {"Kind": int(KIND_OF[Fn(fn)]), "Fv": self.fv,
                                          "Mac": mac(self.key, self.epoch, arb, data, self.fv,
                                                     extra)}, arb & NODE_MASK)

    def open_session(self, node: int = 0) -> list[tuple[int, bytes]]:
        """NMT open_session of the epoch and its AUTH, broadcast or (``node``) to one link."""
        self.opened = True
        arb, data = self.codec.encode("NMT", {"Command": int(NmtCommand.open_session),
                                              "Session": 0, "Param": self.epoch}, node)
        return [(arb, data), self._auth(arb, data)]

    def protect(self, arb: int, data: bytes) -> list[tuple[int, bytes]]:
        fn = arb >> FUNCTION_SHIFT
        data = bytes(data)
        if fn == Fn.PLAN_CHUNK:
            try:
                session, turns = unpack_chunk(data)
            except ValueError:
                return [(arb, data)]
            plan = self._plans.setdefault(session, _PlanSeen(None, None))
            plan.chunks[arb & NODE_MASK] = turns
            return [(arb, data), *self._begin_auth(plan)]
        if fn not in SECURED:
            return [(arb, data)]
        try:
            d = self.codec.decode(arb, data)
        except ValueError:
            return [(arb, data)]  # not ours to fix: the links count it as a bad frame
        out: list[tuple[int, bytes]] = []
        if not self.opened or fn == Fn.PLAN_BEGIN or (fn == Fn.NMT and (
                d.signals["Command"] == NmtCommand.enumerate or (
                    d.signals["Command"] == NmtCommand.clear_fault and not arb & NODE_MASK))):
            out += self.open_session()
        s = d.signals
        if fn == Fn.PLAN_BEGIN:
            seen = self._plans.get(s["Session"])
            if seen is None or (seen.n, seen.crc) not in ((s["NTurns"], s["Crc"]), (None, None)):
                seen = self._plans[s["Session"]] = _PlanSeen(s["NTurns"], s["Crc"])
            seen.n, seen.crc, seen.begin = s["NTurns"], s["Crc"], (arb, data)
            return [*out, (arb, data), *self._begin_auth(seen)]
        extra = b""
        if fn == Fn.PLAN_END:
            plan = self._plans.get(s["Session"]) or _PlanSeen(None, None)
            extra = plan.digest(s["Count"])
        return [*out, (arb, data), self._auth(arb, data, extra)]

    def _begin_auth(self, plan: _PlanSeen) -> list[tuple[int, bytes]]:
        """PLAN_BEGIN's AUTH covers the plan digest too: it goes out once every chunk has."""
        if plan.begin is None or plan.n is None or not plan.complete():
            return []
        arb, data = plan.begin
        plan.begin = None
        return [self._auth(arb, data, plan.digest(plan.n))]


class _PlanSeen:
    """The plan frames of one session as the host sent them (for the plan digest)."""

    __slots__ = ("begin", "chunks", "crc", "n")

    def __init__(self, n: int | None, crc: int | None):
        self.n, self.crc = n, crc
        self.begin: tuple[int, bytes] | None = None   # a PLAN_BEGIN whose AUTH is to come
        self.chunks: dict[int, tuple[int, ...]] = {}

    def complete(self) -> bool:
        return self.n is not None and all(
            k in self.chunks for k in range((self.n + TURNS_PER_CHUNK - 1) // TURNS_PER_CHUNK))

    def digest(self, n: int) -> bytes:
        turns: list[int] = []
        for k in range((n + TURNS_PER_CHUNK - 1) // TURNS_PER_CHUNK):
            turns += self.chunks.get(k, ())
        return plan_digest(turns[:n])


class SecureBus:
    """A bus whose ports authenticate what they send (:class:`Authenticator`).

    ``SecureBus(bus, Authenticator(key, epoch))`` is used wherever ``bus`` was (``attach``
    returns a port with the same ``send``); everything else is the bus's own. A port does not
    pass on the echo of an AUTH frame it sent (loopback interfaces hand a node its own frames),
    and answers a link's nack ``no_epoch`` (it lost open_session) by sending open_session again
    (at most every ``reopen_gap_s``) instead of passing it on.
    """

    def __init__(self, bus: Any, auth: Authenticator):
        self._bus = bus
        self.auth = auth

    def attach(self, name: str | None = None, filters=None, *, callback=None, **kw):
        port = _SecurePort(self.auth)
        cb = None if callback is None else port._receiver(callback)
        port._port = self._bus.attach(name, filters, callback=cb, **kw)
        return port

    def __getattr__(self, name: str):
        return getattr(self._bus, name)


class _SecurePort:
    #: a frame heard within this many seconds of sending the same one is its echo
    echo_window_s = 0.5

    def __init__(self, auth: Authenticator):
        self.auth = auth
        self._port: Any = None
        self._sent: dict[tuple[int, bytes], float] = {}   # frames this port added -> when
        self._reopened = -1e9
        self.reopens = 0
        self._secured: dict[tuple[int, bytes], None] = {}   # secured frames sent (in order)
        self.resend_reopens = 0
        #: functions of broadcast secured frames that a link's ACK named since one was sent
        self._answered: set[int] = set()

    @staticmethod
    def _now() -> float:
        try:
            return asyncio.get_running_loop().time()
        except RuntimeError:
            return 0.0

    #: open_session is sent again at most this often for links that lost it
    reopen_gap_s = 0.02
    #: the last secured frames sent, to know a resend (one that comes again gets open_session)
    resends_remembered = 4096

    def _receiver(self, callback: Callable) -> Callable:
        def receive(frame):
            key = (frame.arbitration_id, bytes(frame.data))
            t = self._sent.pop(key, None)
            if t is not None and self._now() - t <= self.echo_window_s:
                return  # a frame this port added (AUTH, open_session), looped back
            if frame.arbitration_id >> FUNCTION_SHIFT == Fn.ACK and self._no_epoch(frame):
                return  # the adapter's own business: the host never asked for it
            callback(frame)
        return receive

    def _no_epoch(self, frame) -> bool:
        """A link says it has no epoch (it lost open_session): send it again. Any other ACK
        answers the frames of its function (``_answered``)."""
        try:
            s = default_codec().decode(frame.arbitration_id, frame.data).signals
        except ValueError:
            return False
        if s["Function"] != Fn.AUTH or s["Reason"] != AckReason.no_epoch:
            self._answered.add(s["Function"])
            return False
        now = self._now()
        if now - self._reopened >= self.reopen_gap_s:
            self._reopened = now
            self.reopens += 1
            for arb, data in self.auth.open_session():
                self._sent[(arb, data)] = now
                self._port.send(Frame(arb, data))
        return True

    def send(self, frame) -> None:
        f = as_frame(frame)
        own = (f.arbitration_id, bytes(f.data))
        now = self._now()
        if len(self._sent) > 4096:
            self._sent = {k: t for k, t in self._sent.items() if now - t <= self.echo_window_s}
        out = self.auth.protect(*own)
        fn = own[0] >> FUNCTION_SHIFT
        if fn in SECURED:
            node = own[0] & NODE_MASK
            # a broadcast frame sent again after links answered the last one (the PLAN_END
            # of a repair round, after the nacks it drew) is not a resend for want of an
            # answer: every link would handle an open_session for nothing
            answered = not node and fn in self._answered
            self._answered.discard(fn)
            if own in self._secured and len(out) == 2 and not answered and (
                    node or now - self._reopened >= self.reopen_gap_s):
                # the host sends this frame again: its answer did not come. The link may lack
                # the epoch, and its no_epoch nack or our open_session after it may be lost
                # too: the resend carries open_session, to the link it is for (a link that has
                # one half of an open_session pair pairs it with this one's)
                # (protected again after it, so that its freshness value comes first; the one
                # the first protect took is never sent: a gap, which the window allows)
                if not node:
                    self._reopened = now
                self.resend_reopens += 1
                out = [*self.auth.open_session(node), *self.auth.protect(*own)]
            self._secured[own] = None
            if len(self._secured) > self.resends_remembered:
                del self._secured[next(iter(self._secured))]
        for arb, data in out:
            if (arb, data) != own:
                self._sent[(arb, data)] = now
            self._port.send(Frame(arb, data))

    def send_msg(self, name, signals=None, node: int = 0, **kw) -> None:
        self.send(default_codec().encode(name, signals, node, **kw))

    def __getattr__(self, name: str):
        return getattr(self._port, name)

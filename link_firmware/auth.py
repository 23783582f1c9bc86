"""The link's side of frame authentication (SecOC-style, ``bus.secoc``): sans-IO data.

With a key provisioned (``FirmwareConfig.key``), the firmware hands every authenticated host
frame (NMT, FOLD_CMD, PROBE_CMD, PLAN_BEGIN, PLAN_END) and every AUTH frame to an
:class:`AuthReceiver`; it gets back only the frames whose AUTH verified with a fresh freshness
value, in the order their pairs completed, and acts on those alone.

* Pairing: a frame and its AUTH (same function, same node field) may arrive in either order (a
  CAN controller sends a node's queued frames by priority, not in the order they were queued):
  each waits for the other, at most :data:`PENDING` of each per (function, node field); a MAC is
  tried against every waiting partner, so a forged frame or AUTH in between costs nothing but
  itself.
* Epochs: NMT open_session (Param = epoch) opens an epoch greater than any accepted before; its
  AUTH is computed with that epoch. Frames of a smaller epoch never verify. The pairs waiting
  when an epoch opens are tried again under it: a command whose AUTH came while this link had
  lost open_session acts once the host's resend of open_session arrives (an AUTH of an earlier
  epoch never verifies under it: it waits, as a forged one does, until newer ones push it out).
* Freshness: each freshness value once, within ``bus.secoc.WINDOW`` of the highest, checked only
  after the MAC verified (a forger cannot burn values). A copy of an AUTH frame heard before
  (the last :data:`HEARD`; a retransmission, a gateway's copy, a replay) is refused on arrival,
  before it could wait for a frame: in a slot it would pair with the host's resend of that
  frame and leave the resend's own AUTH nothing to pair. A pair that verifies but is not fresh
  refuses the AUTH alone: the frame waits for its own.
* The MAC of PLAN_BEGIN and of PLAN_END also covers the plan digest, which the firmware
  computes as the chunks come in: the receiver hands every such pair over unverified
  (``Verified.deferred``) and the firmware verifies it with :meth:`AuthReceiver.verify` once it
  knows the digest.

The epoch and the window are what a module keeps in non-volatile memory: they survive reboots
(the firmware keeps this object across them), so nothing recorded before is accepted after.
"""
from __future__ import annotations

import hmac
from collections import Counter
from typing import Any, NamedTuple

from bus.protocol import Fn, NmtCommand
from bus.secoc import FN_OF, WINDOW, FreshnessWindow, mac

__all__ = ["HEARD", "PENDING", "AuthReceiver", "Verified"]

#: frames (and AUTH frames) waiting for their partner, per (function, node field)
PENDING = 4
#: AUTH frames remembered to refuse their copies (as many as the freshness window spans)
HEARD = WINDOW


class Verified(NamedTuple):
    """An authenticated frame to act on (``deferred``: PLAN_BEGIN / PLAN_END, whose MAC waits
    for the plan digest: ``fv`` and ``tag`` are what :meth:`AuthReceiver.verify` needs; with
    ``decoded`` None, the AUTH alone, whose frame the firmware rebuilds from its download).

    Immutable; a named tuple rather than a frozen dataclass, whose ``__init__`` sets each
    field through ``object.__setattr__`` (10^4 links make several each per broadcast pair)."""

    arbitration_id: int
    data: bytes
    decoded: Any
    fv: int
    tag: int
    deferred: bool = False
    fn: int = 0


class AuthReceiver:
    """``memo``: MACs already computed, shared by a fleet of emulated links (each verifies
    the same broadcast frames: the MAC is a pure function of key and frame, computed once)."""

    def __init__(self, key: bytes, counters: Counter, memo: dict | None = None):
        self.key = key
        self.counters = counters
        self.memo = memo
        self.epoch = 0                    # 0: none opened yet
        self.window = FreshnessWindow()
        self._frames: dict[tuple[int, int], list] = {}
        self._auths: dict[tuple[int, int], list] = {}
        #: the AUTH frames heard, Fv -> Mac (the host counts Fv: one AUTH per value, the small
        #: ints and the fleet's decoded Mac shared by every link), the last HEARD of them, but
        #: for the ones pushed out of their pairing slot unpaired: a copy of one is refused
        self._heard: dict[int, int] = {}

    def forget_pending(self) -> None:
        """A reboot: RAM is lost (the epoch and the window are not)."""
        self._frames.clear()
        self._auths.clear()
        self._heard.clear()

    def forget_plan_frames(self) -> None:
        """A plan is held: the PLAN_BEGIN / PLAN_END frames waiting for an AUTH are done with
        (a later AUTH of that plan is matched to the frame the plan implies)."""
        for fn in _SIGNS_PLAN:
            self._frames.pop((fn, 0), None)

    # -- inputs ---------------------------------------------------------------------------
    def frame(self, arb: int, data: bytes, d) -> list[Verified]:
        """An authenticated host frame ``d`` (decoded) arrived."""
        key = (d.fn, d.node)
        _push(self._frames.setdefault(key, []), (arb, bytes(data), d))
        if not self._auths.get(key):
            return []  # the common case: it waits for its AUTH (nothing to match)
        return self._match_and_rematch(key)

    def auth(self, d) -> list[Verified]:
        """An AUTH frame arrived."""
        fn = FN_OF.get(int(d.signals["Kind"]))
        if fn is None:
            self.counters["auth_bad_kind"] += 1
            return []
        key = (fn, d.node)
        fv, tag = int(d.signals["Fv"]), int(d.signals["Mac"])
        heard = self._heard
        if heard.get(fv) == tag:
            # a copy of an AUTH heard before (a sender's retransmission after a late error, a
            # gateway's second copy, a replay): its original is paired, waiting, or refused,
            # and a freshness value is accepted once. Refused here, before it waits in a
            # pairing slot (where it would take the next identical frame, a resend, from its
            # own AUTH)
            self.counters["auth_replayed"] += 1
            return []
        # (a forged AUTH of the same Fv replaces it: a copy of the host's then waits in a slot
        # and is refused when it pairs, its frame kept)
        heard[fv] = tag
        if len(heard) > HEARD:
            del heard[next(iter(heard))]
        if fn in _SIGNS_PLAN:
            # its MAC covers the plan digest, which only the firmware knows: every waiting frame
            # of its kind is a candidate, and so is the frame the firmware's download implies
            # (a link that lost PLAN_END itself still has the plan's signature)
            frames = self._frames.get(key, [])
            return [*(Verified(arb, data, f, fv, tag, True, fn) for arb, data, f in
                      reversed(frames)), Verified(0, b"", None, fv, tag, True, fn)]
        out = _push(self._auths.setdefault(key, []), (fv, tag))
        if out is not None and heard.get(out[0]) == out[1]:
            del heard[out[0]]  # pushed out unpaired: a copy of it may still pair
        if not self._frames.get(key):
            return []  # its frame is still to come (or lost): nothing to match
        return self._match_and_rematch(key)

    def verify(self, v: Verified, digest: bytes) -> bool | None:
        """A deferred pair, now that its download's digest is known: True (act on it),
        None (a genuine pair, but not fresh: a duplicate or a replay), False (its MAC does not
        cover this digest: another frame's AUTH, a forgery, or chunks that are not the host's)."""
        if self.epoch == 0:
            return None  # no epoch open (its open_session was lost): cannot tell yet
        ok = hmac.compare_digest(self._tag(self.epoch, v.arbitration_id, v.data, v.fv,
                                           digest), v.tag.to_bytes(4, "big"))
        if not ok:
            self.counters["auth_bad_mac"] += 1
            return False
        if not self.window.accept(v.fv):
            self.counters["auth_replayed"] += 1
            return None
        self.counters["authenticated"] += 1
        frames = self._frames.get((v.decoded.fn, v.decoded.node), [])
        for i, (arb, data, _d) in enumerate(frames):
            if (arb, data) == (v.arbitration_id, v.data):
                del frames[i]
                break
        return True

    # -- matching -------------------------------------------------------------------------
    def _tag(self, epoch: int, arb: int, data: bytes, fv: int, extra: bytes = b"") -> bytes:
        memo = self.memo
        if memo is None:
            return mac(self.key, epoch, arb, data, fv, extra).to_bytes(4, "big")
        k = (self.key, epoch, arb, data, fv, extra)
        t = memo.get(k)
        if t is None:
            t = mac(self.key, epoch, arb, data, fv, extra).to_bytes(4, "big")
            if len(memo) >= 4096:
                memo.clear()
            memo[k] = t
        return t

    def _match_and_rematch(self, key) -> list[Verified]:
        """The pairs ``key``'s new frame completes; if one opened an epoch, then every pair
        waiting that verifies under it (the open_session first: the firmware acts in order)."""
        epoch = self.epoch
        out = self._match(key)
        if self.epoch != epoch:
            for k in list(self._auths):
                out += self._match(k)
        return out

    def _match(self, key) -> list[Verified]:
        out: list[Verified] = []
        frames, auths = self._frames.get(key, []), self._auths.get(key, [])
        progress = True
        while progress and frames and auths:
            progress = False
            for ai, (fv, tag) in enumerate(auths):
                for fi in range(len(frames) - 1, -1, -1):   # the newest frame first
                    arb, data, d = frames[fi]
                    v = self._check(arb, data, d, fv, tag)
                    if v is None:
                        continue
                    del auths[ai]
                    if v is not _REPLAYED:
                        del frames[fi]
                        out.append(v)
                    # (a replayed AUTH takes nothing with it: the frame waits for its own,
                    # as the host's resend of a command does)
                    progress = True
                    break
                if progress:
                    break
        if not frames:  # no empty list kept per link (the AUTH lists keep their keys:
            self._frames.pop(key, None)  # their order is the order of re-matching)
        return out

    def _check(self, arb, data, d, fv, tag):
        """A verified pair (a Verified, or _REPLAYED when it verified but is not fresh), or
        None when this AUTH is not this frame's."""
        want = tag.to_bytes(4, "big")
        if d.fn == _FN_NMT and d.signals["Command"] == _OPEN_SESSION:
            epoch = int(d.signals["Param"])
            if not hmac.compare_digest(self._tag(epoch, arb, data, fv), want):
                return None
            return self._open(epoch, arb, data, d, fv, tag)
        if self.epoch == 0 or not hmac.compare_digest(self._tag(self.epoch, arb, data, fv),
                                                       want):
            return None
        if not self.window.accept(fv):
            self.counters["auth_replayed"] += 1
            return _REPLAYED
        self.counters["authenticated"] += 1
        return Verified(arb, data, d, fv, tag)

    def _open(self, epoch: int, arb, data, d, fv, tag):
        if epoch > self.epoch:
            self.epoch = epoch
            self.window = FreshnessWindow()
            self.window.accept(fv)
            self.counters["epochs_opened"] += 1
            return Verified(arb, data, d, fv, tag)
        if epoch == self.epoch and self.window.accept(fv):
            self.counters["epoch_repeats"] += 1   # the host's reminder for late joiners
            return Verified(arb, data, d, fv, tag)
        self.counters["auth_replayed" if epoch == self.epoch else "auth_stale_epoch"] += 1
        return _REPLAYED

    def unmatched(self) -> int:
        """Frames and AUTH frames still waiting for their partner (forged, or a lost half)."""
        return sum(len(v) for v in self._frames.values()) + \
            sum(len(v) for v in self._auths.values())


_REPLAYED = Verified(0, b"", None, 0, 0)
#: plain ints (an enum member's lookup costs 4x a global's)
_FN_NMT = int(Fn.NMT)
_OPEN_SESSION = int(NmtCommand.open_session)
#: frames whose MAC covers the plan digest
_SIGNS_PLAN = (Fn.PLAN_BEGIN, Fn.PLAN_END)


def _push(lst: list, item):
    """``item`` appended; the oldest one, pushed out to keep PENDING, returned (else None)."""
    lst.append(item)
    if len(lst) > PENDING:
        return lst.pop(0)
    return None

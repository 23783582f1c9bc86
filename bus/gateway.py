"""A gateway link's forwarding between its two CAN segments, sans-IO: frames in, frames out.

    core = GatewayCore(GatewayConfig())
    core.handle(NodeAssigned(31, now))          # the module's own link is node 31
    core.handle(Received(UP, frame, now))       # -> [DeliverLocal(frame), SetWake(now + 20 us)]
    core.handle(Wake(now))                      # -> [Transmit(DOWN, frame)]
    core.handle(Transmitted(DOWN, True, now))   # that mailbox is free again
    core.handle(LocalSent(frame, now))          # the module's own link sends a frame

A gateway is a link module with two CAN controllers: ``UP`` on the segment toward the host (the
module's own link talks through it), ``DOWN`` on the next segment away from the host. The core
knows arbitration IDs (function code and node field, :mod:`bus.protocol`), nothing of folding;
:class:`bus.gateway_shell.GatewayShell` drives it on two bus ports.

Routing, by ID:

* **ESTOP**, heard on either side: to the other side and to the module's own link. A stop
  reaches every segment, whichever segment it was sent on.
* **host frames** (NMT, AUTH, FOLD_CMD, PROBE_CMD, STATUS_REQ, PLAN_BEGIN, PLAN_CHUNK,
  PLAN_END) heard ``UP``: ``DOWN`` when they are for every link (node 0), for a node beyond this
  gateway (above its own number), or a PLAN_CHUNK (its node field is the chunk index: every
  link needs every chunk to check the plan's CRC); a command for a node at or before the
  gateway stays where it is.
* **link frames** (EMCY, FOLD_DONE, PROBE_RESULT, BOUNDARY_EVENT, ACK, STATUS, CHAIN_REPORT,
  HEARTBEAT, BOOTUP) heard ``DOWN``: ``UP``, toward the host. Heard ``UP``: they stay (they
  are on their way to the host already).
* the module's **own link's frames** go ``UP`` (through the controller it shares); its
  FOLD_DONE also ``DOWN``: the pipelined trigger of its successor, the first link of the next
  segment.
* what only a forger (or a second host) can send is taken toward whoever must see it, as on
  one bus: a link frame heard ``UP`` whose sender is beyond the gateway goes ``DOWN`` to that
  link (which reports a frame with its own ID, docs/security.md); a host frame heard ``DOWN``
  goes ``UP`` to the host (which halts on a host frame it did not send). Both counted
  (``suspicious``); neither happens in a run without them, so nothing downstream ever floods
  the segments above but the links' own reports.
* everything else (error frames, remote, 11-bit, CAN FD frames, function codes the protocol
  does not have) is never forwarded: error frames belong to their own segment.

**Repair nacks** (ACK nack ``missing_chunk``, Function PLAN_END, one run of chunks each):
a link names each missing run twice (against a lost nack), and every link of every segment
beyond sends its own. Heard ``DOWN``, the same run (the same payload, whichever link sent
it) goes ``UP`` at most ``nack_copies`` times until the host's next PLAN_END or PLAN_BEGIN is
heard ``UP`` (the next round): the host resends a run once whoever asked, so the further
copies only loaded the segments toward the host. Counted in ``nack_copies_kept``.

Until the module's link knows its node number, host frames go ``DOWN`` whatever their node
(a superset of the rules above).

Store-and-forward: a frame is taken in when it ends on its wire, is processed for
``latency_s`` (the receive interrupt, the look-up, the copy into a mailbox), then waits for a
transmit mailbox on the other side. Each side has ``mailboxes`` of them (its controller sends
the lowest ID among them first, as bxCAN's three do) and behind them a queue of ``queue_len``
frames in priority order (lowest ID first, first come first served within an ID): an ESTOP
overtakes every frame still in the queue. A full queue drops its lowest-priority frame (the
newcomer, if it is that one), counted in ``dropped``.
"""
from __future__ import annotations

import heapq
from collections import Counter, deque
from dataclasses import dataclass
from enum import IntEnum

from .codec import default_codec
from .frame import Frame
from .protocol import FUNCTION_ID_MASK, AckReason, AckResult, Fn, function_of, make_id, node_of
from .wire import arbitration_key

__all__ = ["DOWN", "HOST_FUNCTIONS", "LINK_FUNCTIONS", "UP", "DeliverLocal", "GatewayConfig",
           "GatewayCore", "LocalSent", "NodeAssigned", "PowerOff", "Received", "SetWake",
           "Side", "Transmit", "Transmitted", "Wake"]


class Side(IntEnum):
    UP = 0      # toward the host
    DOWN = 1    # away from it


UP = Side.UP
DOWN = Side.DOWN

#: functions only the host sends (ESTOP first: the one that goes both ways)
HOST_FUNCTIONS = frozenset(int(f) for f in (
    Fn.ESTOP, Fn.NMT, Fn.AUTH, Fn.FOLD_CMD, Fn.PROBE_CMD, Fn.STATUS_REQ, Fn.PLAN_BEGIN,
    Fn.PLAN_CHUNK, Fn.PLAN_END))
#: functions only links send, each with its sender's node number in the ID
LINK_FUNCTIONS = frozenset(int(f) for f in (
    Fn.EMCY, Fn.FOLD_DONE, Fn.PROBE_RESULT, Fn.BOUNDARY_EVENT, Fn.ACK, Fn.STATUS,
    Fn.CHAIN_REPORT, Fn.HEARTBEAT, Fn.BOOTUP))
_ESTOP = int(Fn.ESTOP)
_CHUNK = int(Fn.PLAN_CHUNK)
_FOLD_DONE = int(Fn.FOLD_DONE)
_ACK = int(Fn.ACK)
_ROUND_FNS = frozenset((int(Fn.PLAN_END), int(Fn.PLAN_BEGIN)))
#: distinct repair nacks a gateway remembers in a round (a 10^5-link plan has 5,000 chunks)
_NACKS_REMEMBERED = 8192


@dataclass(frozen=True, slots=True)
class GatewayConfig:
    """A gateway module's forwarding parameters (docs/segments.md, "Gateways")."""

    latency_s: float = 20e-6    # from the end of a frame on one wire to its mailbox on the other
    queue_len: int = 64         # frames waiting per side behind the mailboxes
    mailboxes: int = 3          # transmit mailboxes per controller
    #: summary forwarding: of the FOLD_DONEs heard DOWN only the one of the segment's last
    #: link goes UP (with those from beyond it); the segment's other links' stay there
    summary: bool = False
    #: copies of one repair nack (the same run) forwarded UP per round (None: all)
    nack_copies: int | None = 2

    def hop_bound_s(self, bitrate: float) -> float:
        """A bound on one hop's delay while the queues hold no more than the mailboxes: the
        processing, the frame on the wire and the mailboxes ahead of it (160 bits each, an
        8-byte frame's worst case with stuff bits)."""
        return self.latency_s + (self.mailboxes + 1) * 160.0 / bitrate


# -- events ---------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Received:
    """Controller ``side`` took in ``frame`` (passed its acceptance filters)."""
    side: Side
    frame: Frame
    now: float


@dataclass(frozen=True, slots=True)
class LocalSent:
    """The module's own link sends ``frame``."""
    frame: Frame
    now: float


@dataclass(frozen=True, slots=True)
class Transmitted:
    """A mailbox of ``side`` is free again: its frame went on the wire (``ok``) or was dropped
    (the controller off the bus)."""
    side: Side
    ok: bool
    now: float


@dataclass(frozen=True, slots=True)
class Wake:
    """The processing timer asked for by :class:`SetWake`."""
    now: float


@dataclass(frozen=True, slots=True)
class NodeAssigned:
    """The module's own link has node number ``node`` (None: none yet)."""
    node: int | None
    now: float


@dataclass(frozen=True, slots=True)
class PowerOff:
    """The module lost power: nothing more is forwarded."""
    now: float


# -- actions --------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Transmit:
    """Put ``frame`` into a free transmit mailbox of ``side``."""
    side: Side
    frame: Frame


@dataclass(frozen=True, slots=True)
class DeliverLocal:
    """Hand ``frame`` to the module's own link (its acceptance filters still apply)."""
    frame: Frame


@dataclass(frozen=True, slots=True)
class SetWake:
    """Call back with :class:`Wake` at ``at`` (absolute, the caller's clock)."""
    at: float


_EPS = 1e-12


class GatewayCore:
    """See the module docstring. ``handle(event) -> list[action]``."""

    def __init__(self, config: GatewayConfig | None = None, down_links: int | None = None):
        self.cfg = config or GatewayConfig()
        self.node: int | None = None
        #: links on the DOWN segment (the module's installation: how many follow it there);
        #: summary forwarding needs it to know that segment's last link, ``node + down_links``
        self.down_links = down_links
        self.dead = False
        self.counters: Counter = Counter()
        self._incoming: deque = deque()        # (ready at, to side, frame), in arrival order
        self._wake_at: float | None = None
        self._queues: tuple[list, list] = ([], [])
        self._busy = [0, 0]                    # mailboxes in use per side
        self._seq = 0
        self.queue_max = [0, 0]
        self.forwarded = [0, 0]                # copies put into a mailbox of each side
        self.local = 0                         # frames of the module's own link sent UP
        self.dropped = [0, 0]                  # frames a full queue of each side dropped
        self._nacks: Counter = Counter()       # repair nack payload -> copies sent UP

    # -- acceptance filters ---------------------------------------------------------------
    @staticmethod
    def filters(side: Side) -> list[tuple[int, int]]:
        """What controller ``side`` must take in for forwarding: every function of the
        protocol (the module's link adds its own filters ``UP``)."""
        return [(make_id(fn), FUNCTION_ID_MASK) for fn in sorted(HOST_FUNCTIONS |
                                                                 LINK_FUNCTIONS)]

    # -- entry point ----------------------------------------------------------------------
    def handle(self, ev) -> list:
        if self.dead:
            return []
        out: list = []
        t = type(ev)
        if t is Received:
            self._received(ev.side, ev.frame, ev.now, out)
        elif t is Transmitted:
            self._transmitted(ev.side, ev.ok, out)
        elif t is Wake:
            self._wake(ev.now, out)
        elif t is LocalSent:
            self._local(ev.frame, out)
        elif t is NodeAssigned:
            self.node = ev.node
        elif t is PowerOff:
            self._power_off()
        else:
            raise TypeError(f"unknown gateway event {ev!r}")
        return out

    @property
    def holding(self) -> int:
        """Frames taken in and not yet in a mailbox (processing or queued)."""
        return len(self._incoming) + len(self._queues[0]) + len(self._queues[1])

    # -- routing --------------------------------------------------------------------------
    def route(self, side: Side, arbitration_id: int) -> Side | None:
        """Where a data frame heard on ``side`` goes (None: nowhere), by its ID alone."""
        fn = function_of(arbitration_id)
        if side == DOWN:
            if fn == _FOLD_DONE and self._summarised(arbitration_id):
                return None
            return UP if fn in HOST_FUNCTIONS or fn in LINK_FUNCTIONS else None
        if fn == _ESTOP:
            return DOWN
        g = self.node
        if fn in HOST_FUNCTIONS:
            node = node_of(arbitration_id)
            if fn == _CHUNK or node == 0 or g is None or node > g:
                return DOWN
            return None
        if fn in LINK_FUNCTIONS and g is not None and node_of(arbitration_id) > g:
            return DOWN  # a frame with the ID of a link beyond: forged; its owner reports it
        return None

    def _summarised(self, arbitration_id: int) -> bool:
        """With summary forwarding: a FOLD_DONE of a link of the DOWN segment but its last
        (the one between this gateway and the segment's last link), kept there."""
        g, d = self.node, self.down_links
        if not self.cfg.summary or g is None or d is None:
            return False
        return g < node_of(arbitration_id) < g + d

    def suspicious(self, side: Side, arbitration_id: int) -> bool:
        """A frame only a forger or a second host can send on this side."""
        fn = function_of(arbitration_id)
        if fn == _ESTOP:
            return False
        if side == DOWN:
            return fn in HOST_FUNCTIONS
        g = self.node
        return fn in LINK_FUNCTIONS and g is not None and node_of(arbitration_id) > g

    def _received(self, side: Side, f: Frame, now: float, out: list) -> None:
        c = self.counters
        if f.is_error or f.is_remote or not f.is_extended or f.is_fd:
            c["error_frames" if f.is_error else "not_ours"] += 1
            return
        arb = f.arbitration_id
        fn = function_of(arb)
        if fn not in HOST_FUNCTIONS and fn not in LINK_FUNCTIONS:
            c["not_ours"] += 1
            return
        if side == UP:
            out.append(DeliverLocal(f))
        elif fn == _ESTOP or (fn in LINK_FUNCTIONS and node_of(arb) == self.node):
            out.append(DeliverLocal(f))  # a stop; or a frame with our link's ID (forged?)
        if self.suspicious(side, arb):
            c["suspicious"] += 1
        to = self.route(side, arb)
        if side == UP and fn in _ROUND_FNS:
            self._nacks.clear()  # a new repair round (or download): its nacks are new
        elif to is UP and fn == _ACK and self._nack_copy_kept(f):
            c["nack_copies_kept"] += 1
            return
        if to is None:
            if fn in HOST_FUNCTIONS:
                c["kept_upstream"] += 1
            elif side == DOWN:
                c["summarised"] += 1
            return
        lat = self.cfg.latency_s
        if lat <= 0:
            self._queue(to, f, out)
            return
        ready = now + lat
        self._incoming.append((ready, to, f))
        if self._wake_at is None:
            self._wake_at = ready
            out.append(SetWake(ready))

    def _nack_copy_kept(self, f: Frame) -> bool:
        """A repair nack heard DOWN whose run already went UP ``nack_copies`` times."""
        cap = self.cfg.nack_copies
        if cap is None:
            return False
        try:
            s = default_codec().decode(f.arbitration_id, f.data).signals
        except ValueError:
            return False  # forwarded as it is: the host counts what does not decode
        if (s["Function"] != Fn.PLAN_END or s["Result"] != AckResult.nack
                or s["Reason"] != AckReason.missing_chunk):
            return False
        key = bytes(f.data)
        n = self._nacks
        sent = n.get(key, 0)
        if sent >= cap:
            return True
        if not sent and len(n) >= _NACKS_REMEMBERED:
            n.clear()  # forged nacks of every run cannot grow it: the cap forgets, and passes
        n[key] = sent + 1
        return False

    def _local(self, f: Frame, out: list) -> None:
        self._queue(UP, f, out, own=True)
        if function_of(f.arbitration_id) == _FOLD_DONE and f.is_extended:
            self._queue(DOWN, f, out)  # the pipelined trigger of the next segment's first link

    def _wake(self, now: float, out: list) -> None:
        self._wake_at = None
        inc = self._incoming
        while inc and inc[0][0] <= now + _EPS:
            _, to, f = inc.popleft()
            self._queue(to, f, out)
        if inc:
            self._wake_at = inc[0][0]
            out.append(SetWake(self._wake_at))

    # -- queues and mailboxes -------------------------------------------------------------
    def _queue(self, side: Side, f: Frame, out: list, own: bool = False) -> None:
        s = int(side)
        if self._busy[s] < self.cfg.mailboxes:
            self._mailbox(side, f, own, out)
            return
        q = self._queues[s]
        self._seq += 1
        heapq.heappush(q, (arbitration_key(f.arbitration_id), self._seq, f, own))
        if len(q) > self.cfg.queue_len:
            worst = max(range(len(q)), key=lambda i: (q[i][0], q[i][1]))
            q[worst] = q[-1]
            q.pop()
            heapq.heapify(q)
            self.dropped[s] += 1
        if len(q) > self.queue_max[s]:
            self.queue_max[s] = len(q)

    def _transmitted(self, side: Side, ok: bool, out: list) -> None:
        s = int(side)
        self._busy[s] = max(0, self._busy[s] - 1)
        if not ok:
            self.counters["tx_failed_" + side.name.lower()] += 1
        q = self._queues[s]
        if q:
            _, _, f, own = heapq.heappop(q)
            self._mailbox(side, f, own, out)

    def _mailbox(self, side: Side, f: Frame, own: bool, out: list) -> None:
        s = int(side)
        self._busy[s] += 1
        if own:
            self.local += 1
        else:
            self.forwarded[s] += 1
        out.append(Transmit(side, f))

    def _power_off(self) -> None:
        self.dead = True
        self._incoming.clear()
        self._queues[0].clear()
        self._queues[1].clear()
        self._nacks.clear()
        self._wake_at = None

    # -- figures --------------------------------------------------------------------------
    def summary(self) -> dict:
        return {"node": self.node, "dead": self.dead,
                "forwarded": {"up": self.forwarded[0], "down": self.forwarded[1]},
                "own_frames": self.local,
                "dropped": {"up": self.dropped[0], "down": self.dropped[1]},
                "queue_max": {"up": self.queue_max[0], "down": self.queue_max[1]},
                "summarised": self.counters.get("summarised", 0),
                "counters": dict(self.counters)}

"""Recovery of a stopped chain as a sans-IO core: ask every link, clear the stopped ones, check.

An emergency stop latches in every link (docs/security.md, "The emergency stop and the
recovery"): the link holds still, refuses every command and keeps the stop across reboots until
the host of a newer epoch sends it an authenticated NMT ``clear_fault`` of the session it held
when it stopped. :class:`RecoveryCore` is that host (``chainfold host --recover``):

1. **survey**: one broadcast STATUS_REQ; every link answers STATUS (state, session). The survey
   ends ``quiet_s`` after the last answer (``first_reply_s`` after the request if nobody
   answers; then asked again, ``rounds`` times, before giving up), and at the latest
   ``survey_max_s`` after the request (answers that never stop are no reason to wait forever).
2. **clear**: for the links that answered ``estopped`` or ``fault``, one broadcast NMT
   ``clear_fault`` per session they hold; from round 2 on also one addressed to each link
   still stopped (a link without a key takes only an addressed clear after a stop). The bus
   adapter (``bus.secoc.SecureBus``) sends NMT open_session of its epoch before every
   broadcast clear_fault (a link that lost it holds an earlier host's epoch and could verify
   nothing) and follows each NMT with its AUTH frame: a forged or replayed clear_fault never
   verifies, so only this host, holding the key, lifts the stop.
3. **check**: ``settle_s`` later, a survey again. Every link out of ``estopped`` and ``fault``:
   ``recovered``. Still stopped after ``rounds`` rounds: ``not_recovered``, naming the links
   (another key, or an epoch they refuse because this host's clock is behind theirs).

The outcome is ok only when every link of the chain answered (``links`` of the chain when
known, else 1 .. the highest node that answered) and none is stopped. A link whose own number
another node uses (its EMCY ``bus_error``: a forged STATUS, say) makes it not ok. Host frames
this host did not send are counted and named (:class:`Guard`), never obeyed or halted on.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from bus.codec import DecodeError, default_codec
from bus.protocol import NODE_MASK, AckReason, AckResult, FaultCode, Fn, NmtCommand, State

from .events import (
    BusLost,
    ControllerState,
    Finished,
    FrameIn,
    Outcome,
    SendFrame,
    SetTimer,
    Start,
    TimerFired,
)
from .guard import HOST_FUNCTIONS, Guard, own_id_text

STOPPED = frozenset((State.estopped, State.fault))


@dataclass
class RecoveryConfig:
    links: int | None = None      # links in the chain, when known (else: the highest heard)
    first_reply_s: float = 0.5    # a survey with no answer ends this long after its request
    quiet_s: float = 0.25         # ... else this long after the last STATUS
    settle_s: float = 0.2          # from a clear_fault to the survey that checks it
    rounds: int = 3               # surveys with no answer, and clear rounds, before giving up
    survey_max_s: float = 10.0    # a survey ends this long after its request at the latest


class RecoveryCore:
    """See the module docstring. Events in, actions out (:mod:`.events`)."""

    def __init__(self, cfg: RecoveryConfig | None = None):
        self.cfg = cfg or RecoveryConfig()
        self.codec = default_codec()
        self.counters: Counter = Counter()
        self.guard = Guard()
        self.outcome: Outcome | None = None
        self.phase = "init"
        self.session = 0
        self.now = 0.0
        self.status: dict[int, tuple[int, int, int]] = {}   # node -> (state, session, fault)
        self.answered: set[int] = set()                     # nodes heard in this survey
        self.before: dict[int, tuple[int, int, int]] = {}   # the first survey's answers
        self.cleared: dict[int, int] = {}                   # node -> session it was cleared in
        self.nacks: dict[int, str] = {}                     # node -> last nack reason
        self.impersonated: dict[int, int] = {}              # node -> function code
        self.round = 0
        self._surveys = 0
        self._survey_end = 0.0
        self._seq = 0

    # -- entry point ------------------------------------------------------------------------
    def handle(self, ev) -> list:
        out: list = []
        self.now = ev.now
        if self.outcome is not None:
            return out
        t = type(ev)
        if t is Start:
            self._survey(out)
        elif t is FrameIn:
            self._on_frame(ev.arbitration_id, ev.data, out)
        elif t is TimerFired:
            if ev.name == "survey" and self.phase in ("survey", "check"):
                self._survey_done(out)
            elif ev.name == "settle" and self.phase == "clear":
                self.phase = "check"
                self._ask(out)
        elif t is BusLost:
            self._finish(out, False, "not_recovered", f"CAN bus lost: {ev.reason}", 0,
                         "bus_lost")
        elif t is ControllerState:
            self.counters["controller_" + ev.state] += 1
        for a in out:
            if type(a) is SendFrame:
                self.guard.sent(a.arbitration_id, a.data, self.now)
        return out

    # -- survey -----------------------------------------------------------------------------
    def _survey(self, out) -> None:
        self.phase = "survey"
        self._ask(out)

    def _ask(self, out) -> None:
        self.answered = set()
        self._surveys += 1
        self._seq = self._seq % 255 + 1
        self._send(out, "STATUS_REQ", 0, Seq=self._seq, Session=0)
        self._survey_end = self.now + self.cfg.survey_max_s
        out.append(SetTimer("survey", self.now + self.cfg.first_reply_s))

    def _on_frame(self, arb: int, data: bytes, out) -> None:
        try:
            d = self.codec.decode(arb, data)
        except (DecodeError, ValueError):
            self.counters["bad_frames"] += 1
            return
        fn, k, s = d.fn, d.node, d.signals
        if fn in HOST_FUNCTIONS:
            if self.guard.host_frame(arb, data, d, self.now) is not None:
                self.counters["forged_host_frames"] += 1
            else:
                self.counters["host_frames_echoed"] += 1
            return
        if not 1 <= k <= NODE_MASK:
            self.counters["foreign"] += 1
            return
        if fn == Fn.STATUS and self.phase in ("survey", "check"):
            self.counters["status"] += 1
            self.status[k] = (int(s["State"]), int(s["Session"]), int(s["FaultCode"]))
            self.answered.add(k)
            out.append(SetTimer("survey", min(self.now + self.cfg.quiet_s, self._survey_end)))
        elif fn == Fn.ACK and s["Function"] == Fn.NMT and s["Result"] == AckResult.nack:
            self.counters["nacks"] += 1
            try:
                self.nacks[k] = AckReason(s["Reason"]).name
            except ValueError:
                self.nacks[k] = str(s["Reason"])
        elif fn == Fn.EMCY and s["FaultCode"] == FaultCode.bus_error:
            self.impersonated.setdefault(k, int(s["Detail"]))
            self.counters["own_id_conflicts"] += 1

    def _survey_done(self, out) -> None:
        if not self.answered:
            if self._surveys < self.cfg.rounds + self.round:
                self._ask(out)
                return
            if not self.status:
                self._finish(out, False, "not_recovered",
                             f"no link answered STATUS_REQ ({self._surveys} asked, "
                             f"{self.cfg.first_reply_s:g} s each): is the chain powered and "
                             f"on this bus?", 0, "silent")
                return
        if self.phase == "survey":
            self.before = dict(self.status)
        stopped = self._stopped()
        if not stopped:
            self._done(out)
        elif self.round >= self.cfg.rounds:
            self._done(out)
        else:
            self._clear(stopped, out)

    def _stopped(self) -> dict[int, int]:
        return {k: sess for k, (st, sess, _f) in self.status.items() if st in STOPPED}

    # -- clear ------------------------------------------------------------------------------
    def _clear(self, stopped: dict[int, int], out) -> None:
        self.round += 1
        self.phase = "clear"
        for sess in sorted(set(stopped.values())):
            self._send(out, "NMT", 0, Command=int(NmtCommand.clear_fault), Session=sess,
                       Param=0, Param2=0)
        if self.round > 1:
            for k, sess in sorted(stopped.items()):
                self._send(out, "NMT", k, Command=int(NmtCommand.clear_fault), Session=sess,
                           Param=0, Param2=0)
        for k, sess in stopped.items():
            self.cleared[k] = sess
        out.append(SetTimer("settle", self.now + self.cfg.settle_s))

    # -- the end ----------------------------------------------------------------------------
    def _done(self, out) -> None:
        n = self.cfg.links or max(self.status)
        silent = [k for k in range(1, n + 1) if k not in self.status]
        stopped = sorted(self._stopped())
        was = sorted(k for k, (st, _s, _f) in self.before.items() if st in STOPPED)
        heard = self.guard.heard_text()
        tail = f"; {heard}" if heard else ""
        if self.impersonated:
            k = min(self.impersonated)
            self._finish(out, False, "not_recovered",
                         f"{own_id_text(k, self.impersonated[k])}: its answers cannot be "
                         f"trusted{tail}", k, "forged")
        elif stopped:
            st = State(self.status[stopped[0]][0]).name
            why = f", last nack {self.nacks[stopped[0]]}" if stopped[0] in self.nacks else ""
            self._finish(out, False, "not_recovered",
                         f"{_nodes(stopped)} still {st} after {self.round} clear_fault rounds"
                         f"{why} (links with another key, or an epoch they refuse: this "
                         f"host's clock behind an earlier host's?){tail}", stopped[0],
                         "still_stopped")
        elif silent:
            self._finish(out, False, "not_recovered",
                         f"{_nodes(silent)} of {n} did not answer STATUS_REQ"
                         f"{'; the others are out of the stop' if was else ''}{tail}",
                         silent[0], "silent")
        elif was:
            self._finish(out, True, "recovered",
                         f"{len(was)} of {n} links were stopped and are out of the stop "
                         f"({self.round} clear_fault round{'s' if self.round > 1 else ''})"
                         f"{tail}", 0, "")
        else:
            self._finish(out, True, "recovered",
                         f"nothing to recover: {n} links answered, none stopped{tail}", 0, "")

    def _finish(self, out, ok: bool, outcome: str, reason: str, culprit: int, cause: str):
        self.phase = "done"
        self.outcome = Outcome(ok, outcome, reason, culprit, cause, self.now)
        out.append(Finished(self.outcome))

    # -- helpers ----------------------------------------------------------------------------
    def _send(self, out, name: str, node: int = 0, **sig) -> None:
        arb, data = self.codec.encode(name, sig, node)
        out.append(SendFrame(arb, data))
        self.counters["tx_" + name] += 1

    def summary(self) -> dict:
        """What the report says beside the outcome."""
        def states(d):
            return dict(sorted(Counter(State(st).name for st, _s, _f in d.values()).items()))
        n = self.cfg.links or (max(self.status) if self.status else 0)
        return {
            "links": n, "answered": len(self.status),
            "before": states(self.before), "after": states(self.status),
            "recovered": sorted(k for k in self.cleared
                                if k in self.status and self.status[k][0] not in STOPPED),
            "still_stopped": sorted(self._stopped()),
            "silent": [k for k in range(1, n + 1) if k not in self.status],
            "rounds": self.round, "nacks": dict(sorted(self.nacks.items())),
            "impersonated": sorted(self.impersonated),
            "forged_host_frames": self.counters["forged_host_frames"],
            "foreign_named": list(self.guard.foreign),
            "counters": dict(sorted(self.counters.items())),
        }


def _nodes(ks: list[int]) -> str:
    """``link 5``, ``links 3, 9``, ``links 3, 9, 12 and 40 more``."""
    if len(ks) == 1:
        return f"link {ks[0]}"
    shown = ", ".join(str(k) for k in ks[:8])
    return f"links {shown}" + (f" and {len(ks) - 8} more" if len(ks) > 8 else "")

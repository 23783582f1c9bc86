"""The online host as a sans-IO state machine: the fold decided by probe answers, over CAN.

    core = OnlineHostCore(Base(x, y, deg), l, OnlineHostConfig())  # the operator's, the hardware's
    actions = core.handle(Start(now))                        # -> [SendFrame(FOLD_CMD 1), SetTimer]
    actions = core.handle(FrameIn(now, arb, data))           # every frame heard on the bus
    actions = core.handle(TimerFired(now, "cmd"))            # a timer it asked for
    core.outcome                                             # None until Finished is emitted

The same events and actions as :class:`~host_planner.host.core.HostCore`
(:mod:`host_planner.host.events`), driven by the same :class:`~host_planner.host.shell.HostShell`.
The core never sees the shape: it is given what an operator and the hardware give, the base's
placement (:class:`host_planner.online.Base`: where, and which way link 1 points) and the link
length; the chain's length comes from the chain itself (CHAIN_REPORT); every decision comes
from CAN frames. The walk is :class:`host_planner.online.OnlineFolder` (pure), used through
:class:`OnlineWalk` only: ``step()`` hands out the next question (the component to sense, with
the chain planned before it) or the end; ``answer()`` gives it the sensed answer.

Phases (docs/online.md):

1. **enumerate**: the chain's power-on CHAIN_REPORT(enumerated) gives its length; if none was
   heard, the core waits ``enum_timeout_s``, then sends NMT enumerate, at most ``retries`` times.
2. **fold**: links are folded one at a time (node k lays chain vertex ``p(k)``) with
   acknowledged FOLD_CMDs, as far along the planned prefix as the next probe needs; every
   FOLD_DONE is checked (angle, and latch against the contact the chain implies).
3. **probe**: the free link (the first one not folded) senses the component's feature points
   nearest first with PROBE_CMD ``Flags.aim`` (swing and sensor-strip station); the component is
   in at the first point inside. The answer goes to the walk, which asks its next question.
   The probing link is swung to the first aim while the fold before it moves (``pre_swing``:
   a held PROBE_CMD sent when that FOLD_CMD is acknowledged, its reading unused), so the
   probe proper only reads.
4. A walk that needs more links than the chain has (its planned chain, or a free link to
   probe with) halts at once, saying how many more it needs so far; a base the walk cannot
   start from (:class:`host_planner.online.PlacementError`) halts after the probe that shows it.
5. When the walk ends, the rest of its chain is folded; after a quiet window (no report
   contradicting it) the outcome is ``folded``. If host frames this host did not send were on
   the bus (and it was told not to halt on them), every link's state is asked once more
   (STATUS) and compared with the chain first.

One command is out at a time. It is resent with the same sequence number after
``timeout_factor`` x its expected motion time + ``timeout_margin_s``, each resend waiting
``backoff`` times longer than the one before (at most ``backoff_max_s`` more; the firmware
answers a repeat idempotently, never with a second motion), asked again ``busy_wait_s`` after a
nack ``busy``, at most ``retries`` times. Any other nack, an EMCY, a fold that deviates, a rebooted
link that did not hold its fold, a chain too short, a walk that fails, a host frame this host
did not send, a link that answers a command this host never sent: an ESTOP (repeated) and a
``halted`` outcome naming the link and the cause. The checks against forged frames are those
of the offline host (:mod:`host_planner.host.guard`, docs/host.md).

On a segmented network (``gateways``, ``hop_s``: docs/segments.md) a command's deadline grows
by two hop bounds per gateway before its link, and a link that stays silent behind a gateway
(or a gateway itself) is handled as offline: one ESTOP (what the host still reaches stops),
then status requests to the gateways by bisection
(:class:`~host_planner.host.split.SplitSearch`, ``locate_retries`` each), then the halt naming
the gateway that is dead or no longer forwards and the links cut off behind it (``split``).
"""
from __future__ import annotations

from bisect import bisect_left
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from bus.codec import DecodeError, default_codec
from bus.protocol import (
    FLAG_PROBE_AIM,
    FLAG_PROBE_HOLD,
    FUNCTION_SHIFT,
    MAX_NODE,
    AckReason,
    ChainKind,
    EstopReason,
    FaultCode,
    Fn,
    Latch,
)
from host_planner.fold import FoldError
from host_planner.lattice import LatticeFrame, Vertex, direction, turn_code
from host_planner.online import (
    Base,
    NeedMembership,
    OnlineFolder,
    OnlineResult,
    PlacementError,
    StationAim,
    fold_cover_s,
    probe_order,
    sensing_index,
    station_aims,
)

from .events import (
    BusLost,
    CancelTimer,
    Finished,
    FrameIn,
    Outcome,
    SendFrame,
    SetTimer,
    Start,
    TimerFired,
)
from .guard import HOST_FUNCTIONS, Guard, Want, own_id_text
from .split import SplitSearch
from .sweep import Stop, SweepDriver, carry_out
from .timing import LinkParams, fold_time


class OnlineWalk(Protocol):
    """What the core needs of the walk (:class:`host_planner.online.OnlineFolder`)."""

    def step(self) -> NeedMembership | OnlineResult: ...

    def answer(self, c: int, j: int, inside: bool, at: int | None = None) -> None: ...


@dataclass
class OnlineHostConfig:
    session: int = 1
    model: LinkParams | None = None  # the links' data sheet, link_spec (None: the defaults)
    timeout_factor: float = 1.5      # deadline = factor * expected motion time + margin
    timeout_margin_s: float = 0.1
    enum_timeout_s: float = 0.5
    retries: int = 16                # per command, then halt (never guess an answer)
    # each resend waits backoff x longer than the one before (a burst of lost frames, a link
    # cut off for a while), at most backoff_max_s more than the first deadline
    backoff: float = 1.5
    backoff_max_s: float = 4.0
    busy_wait_s: float = 0.05
    angle_tol_deg: float = 2.0
    stop: str = "frontier"           # the walk's stopping rule (host_planner.online)
    reach: float = 1.0               # the walk's speculative probes: within reach * l
    lazy: bool = True                # fold only as far as the next probe needs
    # swing the probing link to its first aim while the fold before it moves (PROBE_CMD hold,
    # sent when that FOLD_CMD is acknowledged; its reading is not used): the probe then only
    # reads (docs/online.md, "Where the time goes")
    pre_swing: bool = True
    # the chain's length as the operator knows it (chainfold host --online --links): a chain
    # that reports another length halts before anything moves (None: take the chain's word)
    links: int | None = None
    # after the last FOLD_DONE, "folded" only after this long without a contradicting report
    # (None: 16 frame times at the bit rate)
    settle_after_s: float | None = None
    bitrate: float = 1_000_000.0     # for time estimates only
    # forged frames (docs/host.md, "What the host trusts"): halt on a host frame this host did
    # not send (an echo of its own within echo_window_s is not one); without the halt, such a
    # frame makes the host ask every link its state before it says "folded"
    halt_on_foreign_host_frames: bool = True
    echo_window_s: float = 2.0
    status_timeout_s: float = 0.2
    status_retries: int = 16
    verify_rounds: int = 4
    # stop
    estop_repeats: int = 2
    estop_gap_s: float = 0.02
    estop_extra: int = 16            # re-ESTOPs after a halt when a link still reports motion
    # the network (docs/segments.md): the gateway links in chain order (empty: one bus) and a
    # bound on one hop's delay; a command to link k waits 2 * hops(k) * hop_s more
    gateways: tuple[int, ...] = ()
    hop_s: float = 0.0
    locate_retries: int = 3          # status requests to each node asked where the split is


@dataclass
class _Command:
    """The one command out: resent with the same seq until its reply comes."""

    name: str
    node: int
    seq: int
    reply: Fn            # FOLD_DONE or PROBE_RESULT
    timeout: float
    signals: dict
    sent: int = 0        # attempts so far
    waiting: bool = False  # False while a nack busy waits


@dataclass
class _PreSwing:
    """A held PROBE_CMD that swings the probing link to the first aim while its predecessor
    folds; its answer only says the link is there (the reading is taken too early)."""

    node: int
    seq: int
    aim: float
    due: float             # when its PROBE_RESULT is expected at the latest
    answered: bool = False
    waited: bool = False   # the probe waits for it (timer "pre")


@dataclass
class _Probe:
    """The component being sensed from chain vertex ``at``, one station at a time."""

    c: int
    j: int
    at: int
    aims: list[StationAim] = field(default_factory=list)
    next: int = 0


class OnlineHostCore:
    """Enumerate, then fold and probe as the walk asks. See the module docstring."""

    def __init__(self, base: Base, link_length: float,
                 config: OnlineHostConfig | None = None, *, walk: OnlineWalk | None = None,
                 codec=None):
        self.cfg = cfg = config or OnlineHostConfig()
        self.model = cfg.model if cfg.model is not None else LinkParams()
        self.codec = codec or default_codec()
        self.base = base
        self.frame: LatticeFrame = base.frame(link_length)
        self.walk: OnlineWalk = walk if walk is not None else OnlineFolder(
            self.frame, stop=cfg.stop, reach=cfg.reach)
        self.session = cfg.session
        self.phase = "init"
        self.counters: Counter = Counter()
        self.outcome: Outcome | None = None
        self.chain_count: int | None = None
        self.folded = 1             # chain vertices laid (p0 is the base)
        self.chain: Sequence[Vertex] = []  # the walk's planned chain so far (lattice vertices)
        self.result: OnlineResult | None = None   # the walk's end, once folded
        self.probe_log: list = []   # (c, j, feature index, distance / l, inside, node)
        self.emcy: list = []        # (node, fault code) of every fault report
        self.reports: dict[int, tuple[float, int]] = {}  # node -> (angle, latch) it reported
        self.guard = Guard(cfg.echo_window_s)
        self.now = 0.0
        self.t_start = 0.0
        self._seq = 0
        self._seen: dict = {}       # vertex -> first index, of p0..p(k-2) (node k's contacts)
        self._seen_n = 0
        self._target = 1            # fold until this many vertices are laid
        self._probe: _Probe | None = None
        self._end: OnlineResult | None = None
        self._cmd: _Command | None = None
        self._fold: tuple[int, int, bool] | None = None  # (node, turn, contact) being folded
        self._want: dict[int, Want] = {}                 # node -> what it folded to
        self._enum_tries = 0
        self._early_fault: tuple[str, int] | None = None  # an EMCY heard before Start
        self._pending_outcome: Outcome | None = None
        self._estop_args = (int(EstopReason.host_abort), 0)
        self._estops_left = 0
        self._sweep = SweepDriver(cfg, self.counters, source="the walk's chain")
        self._held: tuple[int, float] = (0, 0.0)  # (node, angle) of the free link held swung
        self._pre: _PreSwing | None = None        # the probing link swung while a fold moves
        self._gw = tuple(sorted(cfg.gateways))
        self._split: SplitSearch | None = None  # set by _silent before phase "locate"
        self._split_args: tuple = ()
        self._asking: tuple[int, int] | None = None  # (node, attempt) asked where the split is
        self.split: dict | None = None   # where the chain was found split (the report's)

    # ------------------------------------------------------------------------------------
    # entry point
    # ------------------------------------------------------------------------------------
    def handle(self, ev) -> list:
        out: list = []
        self.now = ev.now
        t = type(ev)
        if t is BusLost:
            self._on_bus_lost(ev.reason, out)
            return out
        if self.outcome is not None or self._pending_outcome is not None:
            if t is FrameIn and not (self.outcome is not None and self.outcome.ok):
                self._after_halt(ev.arbitration_id, ev.data, out)
            elif t is TimerFired and ev.name == "estop" and self.outcome is None:
                self._estop(out)
        elif t is FrameIn:
            self._on_frame(ev.arbitration_id, ev.data, out)
        elif t is TimerFired:
            self._on_timer(ev.name, out)
        elif t is Start:
            self._start(out)
        for a in out:
            if type(a) is SendFrame:
                self.guard.sent(a.arbitration_id, a.data, self.now)
        return out

    def progress(self) -> dict:
        return {"phase": self.phase, "folded": self.folded - 1, "links": len(self.chain) - 1,
                "chain": self.chain_count}

    def fault_counts(self) -> dict:
        """The host's side of a report's ``faults``: retries, commands sent, frames refused
        (the simulation and a real bus report them alike)."""
        hc = self.counters
        return {"host_retries": sum(v for k, v in hc.items() if k.startswith("retries_"))
                + hc.get("enum_retries", 0),
                "probe_retries": hc.get("retries_PROBE_CMD", 0),
                "fold_commands": hc.get("tx_FOLD_CMD", 0),
                "probe_commands": hc.get("tx_PROBE_CMD", 0),
                "bad_frames": hc.get("bad_frames", 0),
                "forged_host_frames": hc.get("forged_host_frames", 0)}

    # ------------------------------------------------------------------------------------
    # helpers
    # ------------------------------------------------------------------------------------
    def _send(self, out, name: str, node: int, **sig) -> None:
        arb, data = self.codec.encode(name, sig, node)
        out.append(SendFrame(arb, data))
        self.counters["tx_" + name] += 1

    def _next_seq(self) -> int:
        self._seq = self._seq % 255 + 1
        return self._seq

    def _deadline(self, expected_s: float) -> float:
        return self.cfg.timeout_factor * expected_s + self.cfg.timeout_margin_s

    def _halt(self, out, reason: str, culprit: int = 0, cause: str = "") -> None:
        """ESTOP (``estop_repeats`` times, ``estop_gap_s`` apart), then ``halted``."""
        if self.outcome is not None or self._pending_outcome is not None:
            return
        out += [CancelTimer(n) for n in ("cmd", "busy", "enum", "settle", "verify", "locate",
                                         "pre")]
        self._cmd = None
        self._pre = None
        self.phase = "halting"
        estop = EstopReason.link_fault if self.emcy else EstopReason.host_abort
        self._estop_args = (int(estop), max(0, min(MAX_NODE, int(culprit))))
        self._pending_outcome = Outcome(False, "halted", reason, culprit, cause, self.now)
        self._estops_left = max(1, self.cfg.estop_repeats)
        self._estop(out)

    def _estop(self, out) -> None:
        reason, culprit = self._estop_args
        self._send(out, "ESTOP", 0, Reason=reason, Session=self.session, Culprit=culprit)
        self._estops_left -= 1
        if self._estops_left > 0:
            out.append(SetTimer("estop", self.now + self.cfg.estop_gap_s))
        elif self._pending_outcome is None:  # _halt sets it before the first ESTOP
            raise RuntimeError("internal: ESTOP sent with no outcome pending")
        else:
            self._finish(out, self._pending_outcome)

    _MOTION = frozenset(int(f) for f in (Fn.FOLD_DONE, Fn.PROBE_RESULT, Fn.ACK))

    def _after_halt(self, arb: int, data: bytes, out) -> None:
        """A link that still reports motion after the halt (a FOLD_DONE, a PROBE_RESULT, an
        ACK of a command) missed the ESTOP: stop it again, at most ``estop_extra`` times."""
        fn = arb >> FUNCTION_SHIFT
        if fn not in self._MOTION or self.counters["estop_extra"] >= self.cfg.estop_extra:
            return
        if fn == Fn.ACK and (len(data) < 2 or (int.from_bytes(data[:2], "little") & 0x1FFF)
                             not in (Fn.FOLD_CMD, Fn.PROBE_CMD)):
            return
        self.counters["estop_extra"] += 1
        reason, culprit = self._estop_args
        self._send(out, "ESTOP", 0, Reason=reason, Session=self.session, Culprit=culprit)

    def _on_bus_lost(self, reason: str, out) -> None:
        """Nothing can be sent or heard any more: end now, naming the real cause (a halt
        already under way keeps its cause and says the bus went)."""
        self.counters["bus_lost"] += 1
        if self.outcome is not None:
            return
        out += [CancelTimer(n) for n in ("cmd", "busy", "enum", "settle", "verify", "estop",
                                         "locate", "pre")]
        oc = self._pending_outcome
        if oc is not None:
            oc.reason = f"{oc.reason}; then {reason}"
        else:
            oc = Outcome(False, "halted", reason, 0, "bus_lost", self.now)
        self._finish(out, oc)

    def _finish(self, out, oc: Outcome) -> None:
        oc.time = self.now
        self.outcome = oc
        self.phase = oc.outcome
        out.append(Finished(oc))

    # ------------------------------------------------------------------------------------
    # enumeration
    # ------------------------------------------------------------------------------------
    def _start(self, out) -> None:
        self.t_start = self.now
        if self._early_fault is not None:
            self._halt(out, *self._early_fault, "link_fault")
            return
        if self.chain_count is not None:  # the chain reported its length at power-on
            if not self._length_ok(out):
                return
            self.phase = "fold"
            self._advance(out)
            return
        self.phase = "enumerate"
        out.append(SetTimer("enum", self.now + self.cfg.enum_timeout_s))

    def _length_ok(self, out) -> bool:
        """The chain's own count against the operator's (``links``): halt on a mismatch."""
        want = self.cfg.links
        if want is None or self.chain_count == want:
            return True
        self._halt(out, f"the chain reports {self.chain_count} links, not the {want} it was "
                   f"said to have (--links)", 0, "chain_length")
        return False

    def _on_enum_timer(self, out) -> None:
        if self.phase != "enumerate":
            return
        if self._enum_tries >= self.cfg.retries:
            self._halt(out, "the chain did not report its length", 0, "no_chain")
            return
        self._enum_tries += 1
        self._send(out, "NMT", 0, Command=4, Session=0, Param=1)
        self.counters["enum_retries"] += 1
        out.append(SetTimer("enum", self.now + self.cfg.enum_timeout_s))

    def _on_chain_report(self, s: dict, out) -> None:
        if int(s["Kind"]) != ChainKind.enumerated:
            return
        self.chain_count = int(s["Count"])
        if self.phase != "init" and not self._length_ok(out):
            return
        if self.phase == "enumerate":
            out.append(CancelTimer("enum"))
            self.phase = "fold"
            self._advance(out)

    # ------------------------------------------------------------------------------------
    # the walk: what to fold and what to sense next
    # ------------------------------------------------------------------------------------
    def _advance(self, out) -> None:
        """Go on until a command is out (then wait for its answer) or the fold is over."""
        while self.outcome is None and self._pending_outcome is None:
            if self.folded < self._target:
                self._fold_next(out)
                return
            if self._probe is not None:
                self._probe_next(self._probe, out)
                return
            if self._end is not None:
                self._all_folded(out)
                return
            self._ask_walk(out)

    def _ask_walk(self, out) -> None:
        try:
            r = self.walk.step()
        except PlacementError as e:
            self._halt(out, f"the placement of the base: {e}", 0, "placement")
            return
        except FoldError as e:
            self._halt(out, f"the walk: {e}", 0, "walk")
            return
        self.chain = r.chain  # a prefix of the walk's chain (not copied: it only grows)
        if isinstance(r, OnlineResult):
            self._end = r
            self._target = len(self.chain)
            self._enough_links(out, len(self.chain) - 1, "to fold what it planned")
            return
        k = (sensing_index(self.frame, r.c, r.j, self.chain, self.folded) if self.cfg.lazy
             else len(self.chain) - 1)
        self._target = k + 1
        if self._enough_links(out, len(self.chain) - 1, "planned before its next probe") and \
                self._enough_links(out, k + 1, f"to probe component ({r.c}, {r.j}) with link "
                                               f"{k + 1}"):
            act = self.model.actuator
            cover = fold_cover_s(self.chain, k, self._held_at(k), act.move_time,
                                 act.settle_time_s) \
                if self.cfg.pre_swing and self.folded <= k else 0.0
            aims = probe_order(station_aims(self.frame, self.chain, k, r.c, r.j),
                               act.move_time, self._held_at(k + 1), cover)
            self._probe = _Probe(r.c, r.j, k, aims)

    def _enough_links(self, out, need: int, what: str) -> bool:
        """Halt when the chain (as it reported itself) has fewer than ``need`` links: the walk
        cannot go on, and more links would be needed after this too."""
        n = self.chain_count
        if n is None or need <= n:
            return True
        self._halt(out, f"the chain has only {n} links: the walk needs at least {need} "
                   f"({need - n} more) {what}, and likely more after that", 0, "chain_short")
        return False

    # ------------------------------------------------------------------------------------
    # the end: a quiet window, then (after foreign host frames) every link's state again
    # ------------------------------------------------------------------------------------
    def _all_folded(self, out) -> None:
        self.phase = "check"
        settle = self.cfg.settle_after_s
        if settle is None:
            settle = 16 * 160.0 / self.cfg.bitrate
        if settle > 0:
            out.append(SetTimer("settle", self.now + settle))
        else:
            self._final_check(out)

    def _final_check(self, out) -> None:
        if self.guard.tainted:
            self._begin_sweep(out)
        else:
            self._folded_outcome(out)

    def _folded_outcome(self, out) -> None:
        self.result = self._end
        why = f"{len(self.chain) - 1} links folded online, {len(self.probe_log)} probes"
        if self.guard.tainted:
            why += (f"; every link's state confirmed by STATUS afterwards "
                    f"({self.guard.heard_text()})")
        self._finish(out, Outcome(True, "folded", why, 0, "", self.now))

    def _begin_sweep(self, out) -> None:
        n = len(self.chain) - 1
        carry_out(self, self._sweep.begin(lambda: [self._want[k] for k in range(1, n + 1)],
                                          self._next_seq, self.session,
                                          self.guard.heard_text()), out)

    def _on_status(self, k: int, s: dict, out) -> None:
        if self.phase == "verify" and s["Seq"] == self._sweep.seq:
            carry_out(self, self._sweep.on_status(k, s, self.guard.heard_text()), out)

    def _on_sweep_timer(self, out) -> None:
        carry_out(self, self._sweep.on_timer(), out)

    def _sweep_stop(self, out, stop: Stop) -> None:
        """The sweep's halt (:func:`.sweep.carry_out`)."""
        self._halt(out, stop.reason, stop.culprit, stop.cause)

    # ------------------------------------------------------------------------------------
    # commands: one out at a time, resent with the same seq until answered
    # ------------------------------------------------------------------------------------
    def _command(self, out, name: str, node: int, reply: Fn, timeout: float, **sig) -> None:
        timeout += self._rtt(node)  # through the gateways between the host and the node
        c = self._cmd = _Command(name, node, self._next_seq(), reply, timeout, sig)
        self.guard.command(Fn[name], node, c.seq)
        self._attempt(c, out)

    def _rtt(self, node: int) -> float:
        """The round trip's extra time to ``node`` through the gateways before it."""
        return 2.0 * bisect_left(self._gw, node) * self.cfg.hop_s if self._gw else 0.0

    def _attempt(self, c: _Command, out) -> None:
        if c.sent > self.cfg.retries:
            why = f"did not answer {c.name} after {self.cfg.retries} retries"
            self._silent(c.node, out, f"link {c.node} {why}", why)
            return
        if c.sent:
            self.counters["retries_" + c.name] += 1
        c.sent += 1
        self._send(out, c.name, c.node, Session=self.session, Seq=c.seq, **c.signals)
        c.waiting = True
        out.append(SetTimer("cmd", self.now + self._resend_after(c)))

    def _resend_after(self, c: _Command) -> float:
        """The deadline of attempt ``c.sent``: the command's own, then ``backoff`` times longer
        at each resend, at most ``backoff_max_s`` longer than the first."""
        extra = c.timeout * (self.cfg.backoff ** (c.sent - 1) - 1.0)
        return c.timeout + min(self.cfg.backoff_max_s, max(0.0, extra))

    def _answers(self, fn: int, node: int, seq: int) -> _Command | None:
        c = self._cmd
        if c is None or not c.waiting or c.node != node or c.seq != seq:
            return None
        return c if fn == Fn.ACK or fn == c.reply else None

    def _on_nack(self, c: _Command, s: dict, out) -> None:
        reason = int(s["Reason"])
        out.append(CancelTimer("cmd"))
        if reason == AckReason.busy:  # still moving: ask again shortly
            c.waiting = False
            out.append(SetTimer("busy", self.now + self.cfg.busy_wait_s))
            return
        self._halt(out, f"link {c.node} refused {c.name} (nack reason {reason})", c.node,
                   "refused")

    def _on_reply(self, c: _Command, s: dict, out) -> None:
        out.append(CancelTimer("cmd"))
        self._cmd = None
        if c.reply == Fn.FOLD_DONE:
            self._on_fold_done(s, out)
        else:
            self._on_probe_result(c.node, s, out)
        self._advance(out)

    # ------------------------------------------------------------------------------------
    # a silent link on a segmented network: where is the chain split? (as offline)
    # ------------------------------------------------------------------------------------
    def _silent(self, k: int, out, reason: str, why: str) -> None:
        """Link ``k`` stays silent: halt; behind a gateway (or a gateway itself) first stop
        what can be reached (one ESTOP), then find the split by status requests
        (:class:`~host_planner.host.split.SplitSearch`, docs/segments.md, "A gateway dies")."""
        n = self.chain_count or self.cfg.links or k
        search = SplitSearch(k, self._gw, max(n, k), why) if self._gw else None
        if search is None or not search.needed or self.cfg.locate_retries < 1:
            self._halt(out, reason, k, "silent")
            return
        self.counters["split_searches"] += 1
        self._split = search
        self._split_args = (reason, k)
        out += [CancelTimer(n) for n in ("cmd", "busy", "settle", "verify", "pre")]
        self._cmd = None
        self._pre = None
        self.phase = "locate"
        estop = EstopReason.link_fault if self.emcy else EstopReason.host_abort
        self._estop_args = (int(estop), max(0, min(MAX_NODE, k)))
        self._send(out, "ESTOP", 0, Reason=self._estop_args[0], Session=self.session,
                   Culprit=self._estop_args[1])
        self._locate_next(out)

    @property
    def _search(self) -> SplitSearch:
        """The split search of phase "locate" (only _silent enters it, with one)."""
        if self._split is None:
            raise RuntimeError("internal: no split search under way")
        return self._split

    def _locate_next(self, out) -> None:
        node = self._search.probe()
        if node is None:
            self._split_verdict(out)
            return
        self._asking = (node, 1)
        self._ask_status(node, out)

    def _ask_status(self, node: int, out) -> None:
        self.counters["split_probes"] += 1
        self._send(out, "STATUS_REQ", node, Session=self.session, Seq=self._next_seq())
        out.append(SetTimer("locate", self.now + self.cfg.status_timeout_s + self._rtt(node)))

    def _on_locate_timer(self, out) -> None:
        if self.phase != "locate" or self._asking is None:
            return
        node, attempt = self._asking
        if attempt < self.cfg.locate_retries:
            self._asking = (node, attempt + 1)
            self._ask_status(node, out)
            return
        self._asking = None
        self._search.answer(node, False)
        self._locate_next(out)

    def _locate_frame(self, fn: int, node: int, arb: int, data: bytes, out) -> None:
        """While the split is looked for: the asked node's STATUS answers; a link that reports
        motion missed the ESTOP (stop it again); the rest waits for the verdict."""
        if fn == Fn.STATUS and self._asking is not None and node == self._asking[0]:
            self._asking = None
            out.append(CancelTimer("locate"))
            self._search.answer(node, True)
            self._locate_next(out)
        elif fn in self._MOTION:
            self._after_halt(arb, data, out)
        else:
            self.counters["heard_while_locating"] += 1

    def _split_verdict(self, out) -> None:
        v = self._search.verdict()
        reason, k = self._split_args
        self.split = {"cause": v.cause, "culprit": v.culprit,
                      "cut_off": list(v.cut_off) if v.cut_off else None,
                      "asked": [[node, ok] for node, ok in self._search.asked]}
        if v.cause == "silent":  # the link itself (or the host's own segment)
            self._halt(out, f"{reason} ({v.text})" if v.text else reason, k, "silent")
            return
        self._halt(out, v.text, v.culprit, v.cause)

    # ------------------------------------------------------------------------------------
    # folding
    # ------------------------------------------------------------------------------------
    def _fold_next(self, out) -> None:
        k = self.folded  # node k lays chain[k]
        if self.chain_count is not None and k > self.chain_count:
            self._halt(out, f"the chain has only {self.chain_count} links", 0, "chain_short")
            return
        ch = self.chain
        turn = 0 if k == 1 else turn_code(direction(ch[k - 2], ch[k - 1]),
                                          direction(ch[k - 1], ch[k]))
        contact = tuple(ch[k]) in self._seen_before(k)
        self._fold = (k, turn, contact)
        self._command(out, "FOLD_CMD", k, Fn.FOLD_DONE,
                      self._deadline(fold_time(turn, contact, self.model, self._held_at(k))),
                      Turn=turn, Flags=0)

    def _held_at(self, node: int) -> float:
        """Where node's joint is before its next motion: swung to its last probe's aim (the
        probes hold), else straight."""
        k, angle = self._held
        return angle if k == node else 0.0

    def _seen_before(self, k: int) -> dict:
        """Vertices p0..p(k-2) (each with its first index): node k's tip lands on one of them
        exactly when it latches (a link's contact sensor ignores its own base)."""
        while self._seen_n < k - 1:
            self._seen.setdefault(tuple(self.chain[self._seen_n]), self._seen_n)
            self._seen_n += 1
        return self._seen

    def _on_fold_done(self, s: dict, out) -> None:
        if self._fold is None:  # FOLD_DONE answers only the command _fold_next sent
            raise RuntimeError("internal: FOLD_DONE with no fold under way")
        k, turn, contact = self._fold
        self.counters["folds"] += 1
        angle = float(s["Angle"])
        if abs(angle - 60.0 * turn) > self.cfg.angle_tol_deg:
            self._halt(out, f"link {k} folded to {angle:.1f} deg, not {60 * turn}", k,
                       "deviation")
            return
        if contact != (int(s["Latch"]) == Latch.engaged):
            self._halt(out, f"link {k}: latch {'not ' if contact else ''}engaged, the walk "
                       f"{'expects' if contact else 'does not expect'} a contact", k,
                       "deviation")
            return
        self.reports[k] = (angle, int(s["Latch"]))
        self._want[k] = Want(60.0 * turn, contact,
                             self._seen[tuple(self.chain[k])] if contact else None)
        self.folded += 1

    def _on_report_again(self, k: int, s: dict, out) -> None:
        """A FOLD_DONE of a link that has reported (a duplicate, a late repeat): it must say
        the same."""
        angle, latch = self.reports[k]
        if abs(s["Angle"] - angle) > self.cfg.angle_tol_deg or \
                (s["Latch"] == Latch.engaged) != (latch == Latch.engaged):
            self._halt(out, f"link {k} reported its fold again, differently (angle "
                       f"{angle:.2f} -> {s['Angle']:.2f} deg, latch {_latch(latch)} -> "
                       f"{_latch(s['Latch'])})", k, "deviation")

    def _on_bootup(self, k: int, s: dict, out) -> None:
        """A rebooted link that had folded must hold its fold (the brake, the latch pin)."""
        self.counters["reboots"] += 1
        r = self.reports.get(k)
        if r is None or self.phase == "init":
            return  # not folded yet: its command is resent until it answers
        angle, latch = r
        if abs(s["Angle"] - angle) > self.cfg.angle_tol_deg:
            self._halt(out, f"link {k} rebooted and its joint moved ({angle:.2f} -> "
                       f"{s['Angle']:.2f} deg)", k, "deviation")
        elif (s["Latch"] == Latch.engaged) != (latch == Latch.engaged):
            self._halt(out, f"link {k} rebooted and its latch changed ({_latch(latch)} -> "
                       f"{_latch(s['Latch'])})", k, "deviation")

    # ------------------------------------------------------------------------------------
    # probing
    # ------------------------------------------------------------------------------------
    def _probe_next(self, p: _Probe, out) -> None:
        a = p.aims[p.next]
        act = self.model.actuator
        node = p.at + 1
        aim = round(a.aim_deg, 2)
        pre = self._pre
        if pre is not None and pre.node == node and p.next == 0:
            if not pre.answered and self.now < pre.due:
                if not pre.waited:  # still swinging: its answer (or the timer) sends the probe
                    pre.waited = True
                    out.append(SetTimer("pre", pre.due))
                return
            self._pre = None
            if pre.answered and pre.aim == aim:
                self._held = (node, aim)  # swung there while the fold before it moved
                self.counters["pre_swung_probes"] += 1
        swing = act.move_time(aim - self._held_at(node))  # from where the last probe held it
        self._held = (node, aim)  # the link stays there (a resend swings it nowhere else)
        self._command(out, "PROBE_CMD", node, Fn.PROBE_RESULT,
                      self._deadline(swing + self.model.sensor.read_time_s),  # read on arrival
                      Turn=max(-2, min(2, round(a.aim_deg / 60.0))),
                      Flags=FLAG_PROBE_AIM | FLAG_PROBE_HOLD,
                      Aim=aim, Station=min(6.5535, round(a.station, 4)))

    def _pre_swing(self, k: int, out) -> None:
        """FOLD_CMD k is acknowledged (link k moves, so link k+1 is out of the spool): when
        the next probe is sensed from p(k), swing link k+1 to its first aim now, held."""
        p = self._probe
        if not self.cfg.pre_swing or p is None or p.next or p.at != k or \
                self._held[0] == k + 1 or (self._pre is not None and self._pre.node == k + 1):
            return
        a = p.aims[0]
        node, aim = k + 1, round(a.aim_deg, 2)
        seq = self._next_seq()
        self.guard.command(Fn.PROBE_CMD, node, seq)
        self._send(out, "PROBE_CMD", node, Session=self.session, Seq=seq,
                   Turn=max(-2, min(2, round(a.aim_deg / 60.0))),
                   Flags=FLAG_PROBE_AIM | FLAG_PROBE_HOLD, Aim=aim,
                   Station=min(6.5535, round(a.station, 4)))
        act = self.model.actuator
        due = self.now + self._deadline(act.move_time(aim) + self.model.sensor.read_time_s) + \
            self._rtt(node)
        self._pre = _PreSwing(node, seq, aim, due)
        self.counters["pre_swings"] += 1

    def _on_pre_answer(self, pre: _PreSwing, fn: int, s: dict, out) -> None:
        """The pre-swing's ACK or PROBE_RESULT. A refusal is not acted on (the probe itself
        is refused then, and halts the fold); a result says the link stands at the aim."""
        if fn == Fn.ACK:
            if s["Result"]:
                self.counters["pre_swing_refused"] += 1
                pre.due = self.now  # do not wait for it
                if pre.waited:
                    out.append(CancelTimer("pre"))
                    self._advance(out)
            return
        if int(s["Outcome"]) != 0:
            self.counters["pre_swing_refused"] += 1
            pre.due = self.now
        else:
            pre.answered = True
        if pre.waited:
            out.append(CancelTimer("pre"))
            self._advance(out)

    def _on_pre_timer(self, out) -> None:
        pre = self._pre
        if pre is not None and pre.waited and self._cmd is None:
            pre.due = self.now
            self.counters["pre_swing_lost"] += 1
            self._advance(out)

    def _on_probe_result(self, node: int, s: dict, out) -> None:
        p = self._probe
        if p is None:  # PROBE_RESULT answers only the command _probe_next sent
            raise RuntimeError("internal: PROBE_RESULT with no probe under way")
        if int(s["Outcome"]) != 0:
            self._halt(out, f"link {node}: probe outcome {int(s['Outcome'])}", node, "probe")
            return
        a = p.aims[p.next]
        inside = bool(s["Boundary"])
        self.probe_log.append((p.c, p.j, a.feature, a.station, inside, node))
        p.next += 1
        if inside or p.next == len(p.aims):
            self._probe = None
            self.walk.answer(p.c, p.j, inside, at=self.folded)

    # ------------------------------------------------------------------------------------
    # dispatch
    # ------------------------------------------------------------------------------------
    def _on_timer(self, name: str, out) -> None:
        c = self._cmd
        if name == "cmd" and c is not None and c.waiting:
            c.waiting = False
            self._attempt(c, out)
        elif name == "busy" and c is not None and not c.waiting:
            self._attempt(c, out)
        elif name == "enum":
            self._on_enum_timer(out)
        elif name == "settle" and self.phase == "check":
            self._final_check(out)
        elif name == "verify" and self.phase == "verify":
            self._on_sweep_timer(out)
        elif name == "locate":
            self._on_locate_timer(out)
        elif name == "pre":
            self._on_pre_timer(out)

    def _on_frame(self, arb: int, data: bytes, out) -> None:
        try:
            d = self.codec.decode(arb, data)
        except (DecodeError, Exception):
            self.counters["bad_frames"] += 1
            if 0 <= arb <= 0x1FFFFFFF and (arb >> FUNCTION_SHIFT) == Fn.ESTOP:
                # the links stop on the ESTOP ID whatever its payload (fail-safe)
                self._foreign(f"a malformed ESTOP ({len(data)} bytes)", 0, out)
            return
        fn, node, s = d.fn, d.node, d.signals
        if fn in HOST_FUNCTIONS:
            what = self.guard.host_frame(arb, data, d, self.now)
            if what is None:
                self.counters["host_frames_echoed"] += 1
            else:
                self._foreign(what, node if fn != Fn.PLAN_CHUNK else 0, out)
            return
        if self.phase == "locate":
            self._locate_frame(fn, node, arb, data, out)
            return
        if self.phase != "init":
            moved = self.guard.motion_report(d, fold_done_commanded=True)
            if moved is not None:  # a link acted on a command someone else sent
                self.counters["foreign_motion"] += 1
                heard = self.guard.heard_text()
                self._halt(out, moved + (f" ({heard})" if heard else ""), node, "forged")
                return
        pre = self._pre
        if pre is not None and fn in (Fn.ACK, Fn.PROBE_RESULT) and node == pre.node and \
                s["Seq"] == pre.seq and (fn == Fn.PROBE_RESULT or s["Function"] == Fn.PROBE_CMD):
            self._on_pre_answer(pre, fn, s, out)
            return
        if fn in (Fn.FOLD_DONE, Fn.PROBE_RESULT):
            c = self._answers(fn, node, s["Seq"])
            if c is not None:
                self._on_reply(c, s, out)
            elif fn == Fn.FOLD_DONE and node in self.reports:
                self._on_report_again(node, s, out)
        elif fn == Fn.ACK:
            c = self._answers(fn, node, s["Seq"])
            if c is not None and s["Result"]:
                self._on_nack(c, s, out)
            elif c is not None and c.reply == Fn.FOLD_DONE:
                self._pre_swing(c.node, out)  # once: a repeated ACK finds it sent
        elif fn == Fn.STATUS:
            self._on_status(node, s, out)
        elif fn == Fn.CHAIN_REPORT:
            self._on_chain_report(s, out)
        elif fn == Fn.BOOTUP:
            self._on_bootup(node, s, out)
        elif fn == Fn.EMCY:
            self._on_emcy(node, s, out)

    def _foreign(self, what: str, node: int, out) -> None:
        """A host frame this host did not send: halt, or (told not to) remember it and, if
        the final sweep is under way, ask again."""
        self.counters["forged_host_frames"] += 1
        if self.phase == "init":
            return
        if self.cfg.halt_on_foreign_host_frames:
            self._halt(out, f"a frame this host did not send is on the bus: {what}; another "
                       f"node sends host commands (forged, or a second host)", node, "forged")
        elif self.phase == "verify":
            self._begin_sweep(out)

    def _on_emcy(self, node: int, s: dict, out) -> None:
        code = int(s["FaultCode"])
        if code == FaultCode.none:
            return
        self.emcy.append((node, code))
        if code == FaultCode.bus_error and s["Detail"] in _LINK_FN_CODES:
            reason, cause = own_id_text(node, s["Detail"]), "forged"
        else:
            try:
                name = FaultCode(code).name
            except ValueError:
                name = str(code)
            reason, cause = f"link {node} reported a fault: {name}", "link_fault"
        if self.phase == "init":
            if self._early_fault is None:
                self._early_fault = (reason, node)
            return
        self._halt(out, reason, node, cause)


_LINK_FN_CODES = frozenset(int(f) for f in (Fn.EMCY, Fn.FOLD_DONE, Fn.PROBE_RESULT,
                                            Fn.BOUNDARY_EVENT, Fn.ACK, Fn.STATUS,
                                            Fn.CHAIN_REPORT, Fn.HEARTBEAT, Fn.BOOTUP))


def _latch(v) -> str:
    try:
        return Latch(v).name
    except ValueError:
        return str(v)


__all__ = ["OnlineHostConfig", "OnlineHostCore", "OnlineWalk"]

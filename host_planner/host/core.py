"""The host runtime as a sans-IO state machine: events in, actions out.

    core = HostCore(Expectation.from_plan(plan), HostConfig())
    actions = core.handle(Start(now))                      # -> [SendFrame(NMT enumerate), SetTimer]
    actions = core.handle(FrameIn(now, arb, data))         # every frame heard on the bus
    actions = core.handle(TimerFired(now, "fold"))         # a timer it asked for
    core.outcome                                           # None until Finished is emitted

The core has no clock and no I/O: times come in with the events, timers go out as
``SetTimer(name, at)`` (absolute times on the caller's clock), frames as ``SendFrame``; the end
is one ``Finished(outcome)``. :mod:`host_planner.host.shell` drives it on any bus port.

Phases (docs/host.md has the sequence diagrams):

1. **enumerate**: NMT enumerate (broadcast); the tail's CHAIN_REPORT(enumerated, Count) says
   how many links the chain line counted. Fewer than the plan needs: halt. Retried on timeout;
   after ``enum_retries`` never confirmed (``enum_unconfirmed``): the chain's power-on count
   if it was heard and is long enough, else a STATUS_REQ to the plan's last link (numbered:
   go on; silent: halt ``no_chain``). ``summary()["enumeration"]`` names which:
   ``confirmed``, ``power_on_count`` or ``last_link_status``.
2. **download**: PLAN_BEGIN, PLAN_CHUNK x ceil((N-1)/20), PLAN_END (optionally paced in
   windows for real interfaces). Links that miss chunks nack them (missing_chunk, one nack
   per run of missing chunks, Detail..Detail+Run): the nacks of a short gathering window are
   merged and exactly those chunks are resent with a PLAN_END. bad_crc: everything again. No
   CHAIN_REPORT(plan_ready) with our session, count and CRC within the timeout: PLAN_END again
   (the tail re-reports; links still missing something nack). Bounded: then halt naming the
   link that nacked last, or the tail.
3. **fold**: NMT start; node 1 folds, every node k folds when it hears FOLD_DONE(k-1). The host
   listens and checks every FOLD_DONE against the plan (turn, measured angle within
   ``angle_tol_deg``, latch engaged exactly where the plan lands a tip on an existing vertex).
   It keeps one deadline, for the next node in order (computed from the link model: the move,
   the settling, the latch, times ``fold_factor`` plus ``fold_margin_s``). When it passes,
   STATUS_REQ to that node: folded -> its report (the FOLD_DONE was lost), still moving ->
   wait again (bounded), not started -> a direct FOLD_CMD (sequence number, acked, resent with
   the retry flag; the link answers a repeat idempotently). A FOLD_DONE that overtakes a
   missing one makes the host ask for the missing ones. A rebooted link (BOOTUP) gets a direct
   FOLD_CMD when its turn comes; a rebooted link that had already folded must still hold its
   angle. Silence after bounded retries, an EMCY (or a heartbeat or status in fault), a nack
   that refuses, or any deviation from the plan: ESTOP (repeated ``estop_repeats`` times) and
   a ``halted`` outcome naming the link and the cause.
4. **check**: when every node 1..N has reported, the structure as reported over CAN (every
   angle, every latch) is checked against the plan once more as a whole: ``folded``.

Frames of other sessions, foreign IDs and frames that do not decode are counted and ignored.

On a segmented network (``HostConfig.gateways``, docs/segments.md) every timeout of a request
to link k grows by two gateway hops per gateway between the host and k (``hop_s`` each way),
and a link that stays silent behind a gateway is not halted on at once: the host sends an
ESTOP (what it reaches stops), then finds where the chain is split
(:class:`~host_planner.host.split.SplitSearch`: status requests to the gateways, by
bisection) and halts naming the gateway that is dead or no longer forwards, and the links cut
off behind it. With ``HostConfig.summary_reports`` (the gateways forward summaries) the host
hears each further segment's last link's FOLD_DONE only: it stands for the links before it
(counted folded, unchecked; :mod:`~host_planner.host.summary`), one deadline covers the
segment, and a segment whose last link has not started is followed link by link.
"""
from __future__ import annotations

from bisect import bisect_left
from collections import Counter
from dataclasses import dataclass, field

from bus.codec import DecodeError, default_codec, n_chunks, plan_crc, plan_frames
from bus.protocol import (
    FLAG_RETRY,
    FUNCTION_SHIFT,
    MAX_NODE,
    AckReason,
    AckResult,
    ChainKind,
    EstopReason,
    FaultCode,
    Fn,
    Latch,
    NmtCommand,
    State,
)

from .events import (
    BusLost,
    CancelTimer,
    ControllerState,
    Finished,
    FrameIn,
    Outcome,
    SendFrame,
    SetTimer,
    Start,
    TimerFired,
)
from .expect import Expectation
from .guard import Guard, Want, own_id_text
from .split import SplitSearch
from .summary import ReportSpans
from .sweep import Stop, SweepDriver, carry_out
from .timing import LinkParams, fold_time


@dataclass
class HostConfig:
    session: int = 1
    first_node: int = 1
    model: LinkParams = field(default_factory=LinkParams)
    angle_tol_deg: float = 1.5
    # enumeration
    enum_timeout_s: float = 0.5
    enum_retries: int = 3             # then: is link N there? (STATUS_REQ, retried)
    # download
    plan_timeout_s: float = 0.5          # + the download's own bus time
    plan_retries: int = 24
    nack_gather_s: float = 0.005         # resend this long after the last nack heard,
    nack_gather_max_s: float = 0.03      # at most this long after the first (a link's
                                         # burst: 128 nacks, 18 ms of a 1 Mbit/s bus)
    nack_holdoff_s: float = 0.02         # a nack of a chunk resent less than this ago answers
                                         # an older PLAN_END (late, reordered): wait, then resend
    resend_copies: int = 2               # a nacked chunk is resent up to this many times in a
                                         # round: as many as the loss seen needs (_copies);
                                         # 1: once (docs/host.md, "Under loss")
    chunk_window: int | None = 16        # pace the download: this many frames, then wait so
    plan_max_load: float = 0.25          # that it fills at most this share of the bus
    chunk_gap_s: float | None = None     # (None: from plan_max_load and the bitrate)
    resend_max_load: float = 0.125       # a repair round's chunks: it follows a burst of
                                         # nacks (up to 18 ms of the bus)
    bitrate: float = 1_000_000.0         # for time estimates only
    # fold supervision
    fold_factor: float = 1.5
    fold_margin_s: float = 0.75
    status_timeout_s: float = 0.2
    status_retries: int = 16
    cmd_timeout_s: float = 0.2
    cmd_retries: int = 16
    busy_waits: int = 6
    # listen this long after the last FOLD_DONE before "folded" (None: 16 frame times at the
    # bit rate): a link that hears a forged FOLD_DONE with its own ID reports it at once
    settle_after_s: float | None = None
    # stop
    estop_repeats: int = 2
    estop_gap_s: float = 0.02
    estop_extra: int = 16                # re-ESTOPs after a halt when a link still reports motion
    # security (docs/host.md, "What the host trusts"): a host frame (ESTOP, NMT, FOLD_CMD,
    # PROBE_CMD, STATUS_REQ, PLAN_*) that this host did not send is forged (or a second host):
    # halt. A frame equal to one sent within echo_window_s is taken for an echo of ours
    # (loopback interfaces). Without the halt, one such frame makes the host ask every link
    # for its state (STATUS) before it says "folded".
    halt_on_foreign_host_frames: bool = True
    echo_window_s: float = 2.0
    verify_rounds: int = 4               # sweeps restarted by foreign frames, then halt
    heartbeat_idle_s: float | None = None  # NMT set_heartbeat if set (0 = off)
    heartbeat_active_s: float = 2.0
    # the host's own CAN controller: bus-off for this long without recovering -> halt
    bus_off_grace_s: float = 2.0
    # the network (docs/segments.md): the gateway links, in chain order (empty: one bus), and
    # a bound on one gateway hop's delay; a request to link k waits 2 * hops(k) * hop_s more
    gateways: tuple[int, ...] = ()
    hop_s: float = 0.0
    # the gateways forward summaries (bus.gateway.GatewayConfig.summary): beyond segment 0
    # only each segment's last link's FOLD_DONE reaches the host, and stands for its segment
    summary_reports: bool = False
    locate_retries: int = 3              # status requests to each node asked where the split is


@dataclass
class Report:
    """What node k told the host about its fold."""

    angle: float
    latch: int
    contact: int
    turn: int | None   # None when it came from STATUS (a rebooted link's plan turn is 0)
    seq: int
    source: str        # "fold_done" | "status" | "summary" (its segment's last link folded)
    t: float

    @property
    def summarised(self) -> bool:
        return self.source == "summary"


@dataclass
class _Req:
    kind: str          # "status" | "cmd"
    seq: int
    attempts: int = 1
    acked: bool = False
    old: tuple = ()    # seqs of the earlier attempts of a status request: a late answer counts


_FN_NAMES = {int(f): f.name for f in Fn}
_LINK_FN_CODES = frozenset(int(f) for f in (Fn.EMCY, Fn.FOLD_DONE, Fn.PROBE_RESULT,
                                            Fn.BOUNDARY_EVENT, Fn.ACK, Fn.STATUS,
                                            Fn.CHAIN_REPORT, Fn.HEARTBEAT, Fn.BOOTUP))


class HostCore:
    """The host: enumerate, download, fold, supervise, check. See the module docstring."""

    def __init__(self, expect: Expectation, config: HostConfig | None = None, codec=None):
        self.x = expect
        self.cfg = config or HostConfig()
        self.codec = codec or default_codec()
        self.n = expect.n_links
        self.turns = [int(t) for t in expect.turns]
        self.crc = plan_crc(self.turns)
        self.session = self.cfg.session
        self.phase = "init"
        self.counters: Counter = Counter()
        self.outcome: Outcome | None = None
        self.chain_count: int | None = None
        self.seen_count: int | None = None
        #: how enumeration ended (ENUMERATION_ENDS; None while it runs or if it never did)
        self.enumeration: str | None = None
        self.reports: dict[int, Report] = {}
        self.nxt = 1
        self.pending: dict[int, _Req] = {}
        self.need_cmd: set[int] = set()
        self.rebooted: Counter = Counter()
        self.busy_waits: Counter = Counter()
        self.last_heard: dict[int, float] = {}
        self.t_start = 0.0
        self.t_fold_start: float | None = None
        self.t_folded: float | None = None
        self.t_plan_ready: float | None = None
        self._seq = 0
        self._enum_tries = 0
        self._plan_tries = 0
        self._plan_frames = plan_frames(self.turns, self.session, self.codec)
        self._tx_queue: list = []
        self._nacked: dict[int, int] = {}   # chunk -> a node that asked for it
        self._chunk_sent: dict[int, float] = {}  # chunk -> when it was last queued
        self._first_gap: dict[int, int] = {}     # node -> first missing chunk it nacked
        self._round_gap: dict[int, int] = {}     # the same, in the round being gathered
        self._plan_progress = False              # a node's first gap moved on since the last
        self._plan_rounds = 0                    # resend (that round is not a failed retry)
        self._resend_all = False
        self._pass = (0, 1)                      # (chunks, copies of each) of the last pass
        self._last_nack_node = 0
        self._estops_left = 0
        self._pending_outcome: Outcome | None = None
        self._deadline_for: int | None = None
        self.guard = Guard(self.cfg.echo_window_s)
        self._sweep = SweepDriver(self.cfg, self.counters)
        self._split: SplitSearch | None = None
        self._split_args: tuple = ()
        self._probe: tuple[int, int, int] | None = None   # (node, seq, attempt)
        self.split: dict | None = None      # where the chain was found split (the report's)
        self._gw = tuple(sorted(self.cfg.gateways))
        # (the plan's links: gateways beyond them have nothing to report for it)
        self._spans = ReportSpans([g for g in self._gw if g < self.n], self.n) \
            if self.cfg.summary_reports and self._gw else None
        self._drilled: set[int] = set()   # reporters whose segment the host follows link by link
        self.controller_state = "error_active"
        self.now = 0.0

    # ------------------------------------------------------------------------------------
    # entry point
    # ------------------------------------------------------------------------------------
    def handle(self, ev) -> list:
        out: list = []
        self.now = ev.now
        t = type(ev)
        if t is ControllerState:
            self._on_controller(ev.state, out)
            return out
        if t is BusLost:
            self._on_bus_lost(ev.reason, out)
            return out
        if self.outcome is not None and not isinstance(ev, TimerFired):
            if type(ev) is FrameIn and not self.outcome.ok:
                self._after_halt(ev.arbitration_id, out, ev.data)
            return out
        if t is FrameIn:
            self._on_frame(ev.arbitration_id, ev.data, out)
        elif t is TimerFired:
            self._on_timer(ev.name, out)
        elif t is Start:
            self._start(out)
        if out:
            g = self.guard
            for a in out:
                if type(a) is SendFrame:
                    g.sent(a.arbitration_id, a.data, self.now)
        return out

    def _foreign_host_frame(self, arb: int, data: bytes, d, out) -> None:
        """A frame with a host function code: ours echoed, or someone else's (forged)."""
        what = self.guard.host_frame(arb, data, d, self.now)
        if what is None:
            self.counters["host_frames_echoed"] += 1
            return
        self.counters["forged_host_frames"] += 1
        if self.phase == "init":
            return
        if not self.cfg.halt_on_foreign_host_frames:
            if self.phase == "verify":  # the states asked for may predate it: ask again
                self._begin_sweep(out)
            return
        k = d.node if d.fn not in (Fn.PLAN_CHUNK,) and 1 <= d.node <= self.n else 0
        self._halt(out, "forged", f"a frame this host did not send is on the bus: {what}; "
                   f"another node sends host commands (forged, or a second host)", k,
                   EstopReason.deviation)

    # -- progress (for displays) --------------------------------------------------------------
    @property
    def folded(self) -> int:
        return len(self.reports)

    def progress(self) -> dict:
        return {"phase": self.phase, "folded": len(self.reports), "links": self.n,
                "chain": self.chain_count}

    # ------------------------------------------------------------------------------------
    # helpers
    # ------------------------------------------------------------------------------------
    def _send(self, out, name: str, node: int = 0, **sig) -> None:
        arb, data = self.codec.encode(name, sig, node)
        out.append(SendFrame(arb, data))
        self.counters["tx"] += 1
        self.counters["tx_" + name] += 1

    def _next_seq(self) -> int:
        self._seq = self._seq % 255 + 1
        return self._seq

    def _timer(self, out, name: str, after: float) -> None:
        out.append(SetTimer(name, self.now + after))

    def _rtt(self, k: int) -> float:
        """The round trip's extra time to link k through the gateways before it."""
        if not self._gw:
            return 0.0
        return 2.0 * bisect_left(self._gw, k) * self.cfg.hop_s

    def _halt(self, out, cause: str, reason: str, culprit: int = 0,
              estop_reason: int = EstopReason.host_abort) -> None:
        if self.outcome is not None or self._pending_outcome is not None:
            return
        self.counters["halts"] += 1
        if self.controller_state != "error_active" and cause != "bus_off":
            reason += f" (the host's CAN controller is {self.controller_state.replace('_', '-')})"
        oc = Outcome(False, "halted", reason, culprit, cause, self.now)
        self._pending_outcome = oc
        self.phase = "halting"
        for name in ("enum", "plan", "nack", "fold", "plan_tx", "locate"):
            out.append(CancelTimer(name))
        for k in list(self.pending):
            out.append(CancelTimer(f"q{k}"))
        self.pending.clear()
        self._estop_args = (int(estop_reason), culprit)
        self._estops_left = max(1, self.cfg.estop_repeats)
        self._estop(out)

    def _estop(self, out) -> None:
        reason, culprit = self._estop_args
        self._send(out, "ESTOP", 0, Reason=reason, Session=self.session,
                   Culprit=max(0, min(MAX_NODE, culprit)))
        self._estops_left -= 1
        if self._estops_left > 0:
            self._timer(out, "estop", self.cfg.estop_gap_s)
        elif self._pending_outcome is None:  # _halt sets it before the first ESTOP
            raise RuntimeError("internal: ESTOP sent with no outcome pending")
        else:
            self._finish(out, self._pending_outcome)

    _MOTION_REPORTS = frozenset({int(Fn.FOLD_DONE), int(Fn.ACK), int(Fn.PROBE_RESULT),
                                 int(Fn.BOUNDARY_EVENT)})

    def _after_halt(self, arb: int, out, data: bytes | None = None) -> None:
        """After a halt, a link that reports motion (a FOLD_DONE, an ACK of a command) missed
        the ESTOP: stop it again, at most ``estop_extra`` times (the pipeline only goes on
        through FOLD_DONEs, which the host hears too)."""
        fn = arb >> FUNCTION_SHIFT
        if fn not in self._MOTION_REPORTS:
            return
        if fn == Fn.ACK and data is not None and len(data) >= 2 and \
                (int.from_bytes(data[:2], "little") & 0x1FFF) not in (Fn.FOLD_CMD,
                                                                     Fn.PROBE_CMD):
            return  # a late plan nack or an NMT ack: no motion
        if self.counters["estop_extra"] >= self.cfg.estop_extra:
            return
        self.counters["estop_extra"] += 1
        reason, culprit = getattr(self, "_estop_args", (int(EstopReason.host_abort), 0))
        self._send(out, "ESTOP", 0, Reason=reason, Session=self.session,
                   Culprit=max(0, min(MAX_NODE, culprit)))

    def _on_bus_lost(self, reason: str, out) -> None:
        """Nothing can be sent or heard any more: end now, naming the real cause (an ESTOP
        cannot go out; a halt already under way keeps its cause and says the bus went)."""
        self.counters["bus_lost"] += 1
        if self.outcome is not None:
            return
        for name in ("enum", "plan", "nack", "fold", "plan_tx", "estop", "settle", "bus_off",
                     "locate"):
            out.append(CancelTimer(name))
        for k in list(self.pending):
            out.append(CancelTimer(f"q{k}"))
        self.pending.clear()
        oc = self._pending_outcome
        if oc is not None:
            oc.reason = f"{oc.reason}; then {reason}"
        else:
            oc = Outcome(False, "halted", reason, 0, "bus_lost", self.now)
        self._finish(out, oc)

    def _on_controller(self, state: str, out) -> None:
        """Counted; a bus-off that lasts ``bus_off_grace_s`` halts (the host can neither
        supervise nor stop the chain), and halts meanwhile say the controller's state."""
        if state == self.controller_state:
            return
        self.controller_state = state
        self.counters["controller_" + state] += 1
        if state == "bus_off":
            self._timer(out, "bus_off", self.cfg.bus_off_grace_s)
        else:
            out.append(CancelTimer("bus_off"))

    def _finish(self, out, oc: Outcome) -> None:
        oc.time = self.now
        self.outcome = oc
        self.phase = oc.outcome
        out.append(Finished(oc))

    # ------------------------------------------------------------------------------------
    # phase 1: enumeration
    # ------------------------------------------------------------------------------------
    def _start(self, out) -> None:
        self.t_start = self.now
        if not 1 <= self.session <= 15:
            self._finish(out, Outcome(False, "halted", f"bad session {self.session} (1..15)",
                                      0, "config", self.now))
            return
        self.phase = "enumerate"
        if self.cfg.heartbeat_idle_s is not None:
            self._send(out, "NMT", 0, Command=int(NmtCommand.set_heartbeat), Session=0,
                       Param=int(self.cfg.heartbeat_idle_s * 1000),
                       Param2=int(self.cfg.heartbeat_active_s * 1000))
        self._enumerate(out)

    def _enumerate(self, out) -> None:
        self._enum_tries += 1
        self._send(out, "NMT", 0, Command=int(NmtCommand.enumerate), Session=0,
                   Param=self.cfg.first_node, Param2=0)
        self._timer(out, "enum", self.cfg.enum_timeout_s * self._enum_tries + self._rtt(self.n))

    def _on_enumerated(self, count: int, out) -> None:
        if self.phase == "init":
            self.seen_count = count  # the chain's own power-on report
            return
        if self.phase != "enumerate":
            return
        if self.pending:
            out.append(CancelTimer(f"q{self.n}"))
            self.pending.clear()
        out.append(CancelTimer("enum"))
        self.chain_count = count
        self.enumeration = "confirmed"
        if count < self.n:
            self._halt(out, "chain_short",
                       f"the chain has {count} links, the plan needs {self.n}", count)
            return
        self._begin_download(out)

    # ------------------------------------------------------------------------------------
    # phase 2: plan download
    # ------------------------------------------------------------------------------------
    def _download_time(self) -> float:
        t = len(self._plan_frames) * 160.0 / self.cfg.bitrate
        if self.cfg.chunk_window:
            t /= max(1e-3, min(1.0, self.cfg.plan_max_load))
        return t

    def _begin_download(self, out) -> None:
        out.append(CancelTimer("enum"))
        self.phase = "download"
        self._plan_tries = 1
        self._chunk_sent = dict.fromkeys(range(len(self._plan_frames) - 2), self.now)
        self._pass = (len(self._plan_frames) - 2, 1)
        self._pass_full = True
        self._queue_frames(list(self._plan_frames), out)
        self._timer(out, "plan", self.cfg.plan_timeout_s + 2 * self._download_time()
                    + self._rtt(self.n))

    def _queue_frames(self, frames, out) -> None:
        w = self.cfg.chunk_window
        if w is None:
            for f in frames:
                out.append(SendFrame(f.arbitration_id, f.data))
            self.counters["tx"] += len(frames)
            self.counters["tx_plan"] += len(frames)
            return
        self._tx_queue.extend(frames)
        self._pace(out)

    def _pace(self, out) -> None:
        w = self.cfg.chunk_window or len(self._tx_queue)
        batch, self._tx_queue = self._tx_queue[:w], self._tx_queue[w:]
        for f in batch:
            out.append(SendFrame(f.arbitration_id, f.data))
        self.counters["tx"] += len(batch)
        self.counters["tx_plan"] += len(batch)
        if self._tx_queue:
            gap = self.cfg.chunk_gap_s
            if gap is None:
                load = self.cfg.plan_max_load if self._pass_full else self.cfg.resend_max_load
                gap = len(batch) * 160.0 / self.cfg.bitrate / max(1e-3, load)
            self._timer(out, "plan_tx", gap)

    def _on_plan_nack(self, node: int, s: dict, out) -> None:
        reason = s["Reason"]
        self.counters["plan_nacks"] += 1
        self._last_nack_node = node
        if reason == AckReason.missing_chunk:
            k = s["Detail"]
            nch = n_chunks(len(self.turns))
            if k < nch:
                # a nack names the run of chunks k..k+Run; a link sends one per run it misses
                for j in range(k, min(nch, k + s.get("Run", 0) + 1)):
                    self._nacked.setdefault(j, node)
                if k < self._round_gap.get(node, nch):
                    self._round_gap[node] = k
                hold = self._chunk_sent.get(k, -1e9) + self.cfg.nack_holdoff_s
                if hold > self.now and not self._resend_all:
                    # the chunk was just resent: this nack may answer an older PLAN_END
                    # (delayed or reordered frames); gather until the hold-off is over, so that
                    # late nacks do not cascade into resends of resends
                    self.counters["plan_nacks_held"] += 1
                    if not self._gathering or hold > self._gather_until:
                        self._gathering = True
                        self._gather_until = hold
                        out.append(SetTimer("nack", hold))
                    return
        elif reason == AckReason.bad_crc:
            self._resend_all = True
        elif reason == AckReason.stale_session:
            self._halt(out, "stale_session",
                       f"link {node} holds a newer plan session than {self.session}: "
                       f"choose another session", node)
            return
        else:
            self._halt(out, "plan_refused", f"link {node} refused the plan: "
                       f"{_reason(reason)}", node)
            return
        # gather until nack_gather_s after the last nack (at most nack_gather_max_s after the
        # first): a link's nacks of one round (up to 65, 9 ms of a 1 Mbit/s bus) are answered
        # by one resend, not cut in two (each half with its PLAN_END, which every link handles)
        if not self._gathering:
            self._gather_first = self.now
        until = min(self.now + self.cfg.nack_gather_s,
                    self._gather_first + self.cfg.nack_gather_max_s)
        if not self._gathering or until > self._gather_until:
            self._gathering = True
            self._gather_until = until
            out.append(SetTimer("nack", until))

    _gathering = False
    _pass_full = True        # the frames being paced are the whole plan (else a resend)
    _gather_until = 0.0
    _gather_first = 0.0

    def _resend(self, out) -> None:
        self._gathering = False
        self._plan_rounds += 1
        for node, k in self._round_gap.items():
            if k > self._first_gap.get(node, k):
                self._plan_progress = True
            self._first_gap[node] = k
        self._round_gap.clear()
        if self._plan_progress and self._plan_rounds <= 8 * (self.cfg.plan_retries + 1):
            # links are getting further (a first gap moved on): not a failed retry
            self._plan_progress = False
        else:
            self._plan_tries += 1
        if self._plan_tries > self.cfg.plan_retries + 1:
            node = self._last_nack_node
            what = (f"link {node} still misses plan chunks" if node else
                    "the tail never confirmed the plan (no plan-ready on the chain line)")
            why = f"plan download failed after {self.cfg.plan_retries} retries: {what}"
            if node:
                self._halt(out, "download_failed", why, node)
            else:  # the tail is silent: behind a gateway that died?
                self._silent(self.n, out, "download_failed", why, EstopReason.host_abort,
                             "never confirmed the plan")
            return
        self._pass_full = self._resend_all
        if self._resend_all:
            frames = list(self._plan_frames)
            self.counters["plan_resend_all"] += 1
            self._chunk_sent = dict.fromkeys(range(len(frames) - 2), self.now)
            self._pass = (len(frames) - 2, 1)
        else:
            want = sorted(self._nacked)
            copies = self._copies(len(want))
            # all of them, then all again: a burst that loses one copy spares the next
            frames = [self._plan_frames[1 + k] for k in want] * copies
            if want:
                self._pass = (len(want), copies)
            self.counters["chunk_resends"] += len(frames)
            for k in want:
                self._chunk_sent[k] = self.now
            frames.append(self._plan_frames[-1])
        self._nacked.clear()
        self._resend_all = False
        self._queue_frames(frames, out)
        self._timer(out, "plan", self.cfg.plan_timeout_s + 2 * self._download_time()
                    + self._rtt(self.n))

    def _copies(self, missed: int) -> int:
        """How many times to send each of ``missed`` nacked chunks: the fewest (at most
        ``resend_copies``) with which, at the loss rate the last pass saw (the share of its
        chunks nacked, per copy), less than half a chunk is expected to go missing again: a
        few more chunk frames instead of more rounds, each a PLAN_END every link handles."""
        sent, each = self._pass
        if missed <= 0 or sent <= 0:
            return 1
        p = min(0.5, (min(missed, sent) / sent) ** (1.0 / each))
        c = 1
        while c < self.cfg.resend_copies and missed * p ** c > 0.5:
            c += 1
        return c

    def _on_plan_ready(self, s: dict, out) -> None:
        if self.phase != "download":
            return
        if s["Session"] != self.session or s["Crc"] != self.crc:
            self.counters["plan_ready_mismatch"] += 1
            return
        if s["Count"] < self.n:
            self._halt(out, "chain_short", f"plan-ready from link {s['Count']}: the chain "
                       f"has {s['Count']} links, the plan needs {self.n}", s["Count"])
            return
        out.append(CancelTimer("plan"))
        out.append(CancelTimer("nack"))
        self._gathering = False
        self.t_plan_ready = self.now
        self._begin_fold(out)

    # ------------------------------------------------------------------------------------
    # phase 3: fold
    # ------------------------------------------------------------------------------------
    def _expected_time(self, k: int) -> float:
        return fold_time(self.x.node_turn(k), self.x.contacts[k - 1], self.cfg.model)

    def _deadline_after(self, k: int) -> float:
        c = self.cfg
        return c.fold_factor * self._expected_time(k) + c.fold_margin_s + self._rtt(k)

    def _begin_fold(self, out) -> None:
        self.phase = "fold"
        self.t_fold_start = self.now
        if self._spans is not None and self.n not in self._gw and self.chain_count != self.n:
            # the plan ends inside a segment of a longer chain: its last link's FOLD_DONE
            # stays on that segment (it is not the segment's last), so follow it link by link
            self._drilled.add(self.n)
        self._send(out, "NMT", 0, Command=int(NmtCommand.start), Session=self.session,
                   Param=0, Param2=0)
        self._arm_deadline(out)

    def _arm_deadline(self, out) -> None:
        k = self.nxt
        if k > self.n:
            out.append(CancelTimer("fold"))
            return
        s = self._reporter(k)
        if s != k:  # the segment's last link's report stands for k: its whole span's time
            c = self.cfg
            self._deadline_for = s
            self._timer(out, "fold", c.fold_factor * sum(self._expected_time(j) for j in
                                                         range(k, s + 1))
                        + c.fold_margin_s + self._rtt(s))
            return
        self._deadline_for = k
        self._timer(out, "fold", self._deadline_after(k))

    def _reporter(self, k: int) -> int:
        """The link whose FOLD_DONE the host hears for link k (k itself unless the gateways
        forward summaries and k's segment is not followed link by link)."""
        if self._spans is None:
            return k
        s = self._spans.reporter(k)
        return k if s in self._drilled else s

    def _summarise(self, s: int, out) -> None:
        """Reporter ``s`` folded: so did every link of its span (each folds on its
        predecessor's FOLD_DONE); they count as folded, unchecked."""
        if self._spans is None or s in self._drilled:
            return
        for j in self._spans.span(s):
            if j not in self.reports:
                self.reports[j] = Report(float("nan"), 0, 0, None, 0, "summary", self.now)
                self.counters["summarised"] += 1
                if j in self.pending:
                    del self.pending[j]
                    out.append(CancelTimer(f"q{j}"))

    def _drill(self, s: int, out) -> bool:
        """Reporter ``s`` has not started while links of its span have not reported: follow
        that segment link by link from now on (status requests, direct commands) as on one
        bus. False when there is nothing to drill into."""
        if self._spans is None or s in self._drilled or \
                all(j in self.reports for j in self._spans.span(s)):
            return False
        self._drilled.add(s)
        self.counters["segments_drilled"] += 1
        self._arm_deadline(out)
        k = self.nxt
        if k <= self.n and k not in self.pending and k not in self.reports:
            self._status_req(k, out)
        return True

    def _pred_done(self, k: int) -> bool:
        return k == 1 or (k - 1) in self.reports

    def _check_report(self, k: int, r: Report, out) -> bool:
        x = self.x
        want_t = x.node_turn(k)
        want_a = 60.0 * want_t
        if r.turn is not None and r.turn != want_t:
            self._halt(out, "deviation", f"link {k} folded to turn {r.turn:+d}, the plan says "
                       f"{want_t:+d}", k, EstopReason.deviation)
            return False
        if abs(r.angle - want_a) > self.cfg.angle_tol_deg:
            self._halt(out, "deviation", f"link {k} reports angle {r.angle:.2f} deg, the plan "
                       f"says {want_a:.0f} deg", k, EstopReason.deviation)
            return False
        exp = x.contacts[k - 1]
        engaged = r.latch == Latch.engaged
        if exp and not engaged:
            j = x.contact_vertex[k - 1]
            self._halt(out, "deviation", f"link {k}: missing latch contact (its tip should "
                       f"latch onto vertex p{j}; latch {_latch(r.latch)}, contact "
                       f"{r.contact})", k, EstopReason.deviation)
            return False
        if not exp and (engaged or r.contact):
            self._halt(out, "deviation", f"link {k}: unexpected latch contact (latch "
                       f"{_latch(r.latch)}, contact {r.contact}); the plan has no vertex "
                       f"under its tip", k, EstopReason.deviation)
            return False
        return True

    def _accept(self, k: int, r: Report, out) -> None:
        if not self._check_report(k, r, out):
            return
        self.reports[k] = r
        self._summarise(k, out)
        self.need_cmd.discard(k)
        if k in self.pending:
            del self.pending[k]
            out.append(CancelTimer(f"q{k}"))
        if k > self.nxt:
            # overtaken: ask the nodes before it that have not reported (a segment's last
            # link's report stands for the links before it: nothing to ask there)
            for j in range(self.nxt, k):
                if j not in self.reports and j not in self.pending:
                    self.counters["overtaken"] += 1
                    self._status_req(j, out)
        if self.nxt in self.reports:
            self._advance(out)

    def _advance(self, out) -> None:
        while self.nxt in self.reports:
            self.nxt += 1
        if self.nxt > self.n:
            self._all_folded(out)
            return
        self._arm_deadline(out)
        k = self.nxt
        if k in self.need_cmd and k not in self.pending:
            self._fold_cmd(k, out)

    def _status_req(self, k: int, out, attempts: int = 1) -> None:
        seq = self._next_seq()
        prev = self.pending.get(k)
        old = (*prev.old, prev.seq)[-16:] if attempts > 1 and prev is not None and \
            prev.kind == "status" else ()
        self.pending[k] = _Req("status", seq, attempts, old=old)
        self._send(out, "STATUS_REQ", k, Session=self.session, Seq=seq)
        self._timer(out, f"q{k}", self.cfg.status_timeout_s + self._rtt(k))

    def _fold_cmd(self, k: int, out, retry: _Req | None = None) -> None:
        if retry is None:
            req = _Req("cmd", self._next_seq())
            flags = 0
        else:
            req = retry
            req.attempts += 1
            flags = FLAG_RETRY
        self.pending[k] = req
        self.counters["fold_cmds" if retry is None else "fold_cmd_retries"] += 1
        self.guard.command(Fn.FOLD_CMD, k, req.seq)
        self._send(out, "FOLD_CMD", k, Session=self.session, Flags=flags, Seq=req.seq,
                   Turn=self.x.node_turn(k))
        self._timer(out, f"q{k}", self.cfg.cmd_timeout_s + self._rtt(k))

    def _on_deadline(self, out) -> None:
        k = self._deadline_for
        if self.phase != "fold" or k is None or k in self.reports:
            return
        self.counters["deadlines"] += 1
        if k not in self.pending:
            self._status_req(k, out)
        # re-arm: if the request is answered "still moving" it is re-armed anyway
        self._timer(out, "fold", self._deadline_after(k))

    def _on_req_timeout(self, k: int, out) -> None:
        req = self.pending.get(k)
        if req is None or self.phase not in ("fold", "enumerate"):
            return
        if self.phase == "enumerate":
            if req.attempts >= self.cfg.status_retries:
                self._silent(k, out, "no_chain", f"no chain answered enumeration "
                             f"({self._enum_tries} tries) and link {k} does not answer: the "
                             f"chain is not there or shorter than the plan's {self.n} links",
                             EstopReason.host_abort, "does not answer enumeration")
                return
            self.counters["status_retries"] += 1
            self._status_req(k, out, req.attempts + 1)
            return
        if req.kind == "status":
            if req.attempts >= self.cfg.status_retries:
                why = f"is silent: no FOLD_DONE and no answer to {req.attempts} status requests"
                self._silent(k, out, "silent", f"link {k} {why}", EstopReason.timeout, why)
                return
            self.counters["status_retries"] += 1
            self._status_req(k, out, req.attempts + 1)
        else:
            if req.acked:
                # acked but no FOLD_DONE in time: ask where it is
                del self.pending[k]
                self._status_req(k, out)
                return
            if req.attempts >= self.cfg.cmd_retries:
                why = f"is silent: no answer to {req.attempts} fold commands"
                self._silent(k, out, "silent", f"link {k} {why}", EstopReason.timeout, why)
                return
            self._fold_cmd(k, out, retry=req)

    def _on_status(self, k: int, s: dict, out) -> None:
        if self.phase == "verify" and s["Seq"] == self._sweep.seq and 1 <= k <= self.n:
            self._on_sweep_status(k, s, out)
            return
        req = self.pending.get(k)
        st = s["State"]
        if s["FaultCode"] != FaultCode.none or st == State.fault:
            self._halt(out, "link_fault", f"link {k}: fault {_fault(s['FaultCode'])} "
                       f"(state {_state(st)}, angle {s['Angle']:.2f} deg)", k,
                       EstopReason.link_fault)
            return
        if req is None or req.kind != "status" or (s["Seq"] != req.seq and
                                                   s["Seq"] not in req.old):
            self.counters["unsolicited_status"] += 1
            return
        if s["Seq"] != req.seq:
            self.counters["late_status"] += 1  # the answer to an earlier attempt (delayed)
        if self.phase == "enumerate":
            del self.pending[k]
            out.append(CancelTimer(f"q{k}"))
            if st in (State.boot, State.wait_node):
                self._halt(out, "not_ready", f"link {k} is not numbered ({_state(st)})", k)
                return
            self.chain_count = None  # at least n; plan-ready tells the count
            self.enumeration = "last_link_status"
            self._begin_download(out)
            return
        if k in self.reports or self.phase != "fold":
            del self.pending[k]
            out.append(CancelTimer(f"q{k}"))
            return
        del self.pending[k]
        out.append(CancelTimer(f"q{k}"))
        if st == State.folded:
            if s["Session"] != self.session:
                self._halt(out, "deviation", f"link {k} is folded in session {s['Session']}, "
                           f"not {self.session}", k, EstopReason.deviation)
                return
            self.counters["reports_from_status"] += 1
            self._accept(k, Report(s["Angle"], s["Latch"], s["Contact"], None, 0, "status",
                                   self.now), out)
            # its FOLD_DONE was lost for the host, so probably for its successor too: command
            # the successor now (if it did hear it and is moving, the command only takes over)
            # (a successor whose report its segment's last link gives: that report, or the
            # drill when it does not come, tells whether it started)
            j = k + 1
            if self.outcome is None and self._pending_outcome is None and j <= self.n and \
                    j not in self.reports and j not in self.pending and self._pred_done(j) \
                    and self._reporter(j) == j:
                self._fold_cmd(j, out)
        elif st in (State.moving, State.settling, State.latching):
            self.busy_waits[k] += 1
            if self.busy_waits[k] > self.cfg.busy_waits:
                self._halt(out, "timeout", f"link {k} did not finish its fold (still "
                           f"{_state(st)} after {self.busy_waits[k]} checks)", k,
                           EstopReason.timeout)
                return
            if k == self._deadline_for:
                self._timer(out, "fold", self._deadline_after(k))
        elif st in (State.idle, State.holding_plan, State.armed):
            if self._pred_done(k):
                self._fold_cmd(k, out)
            else:
                self.need_cmd.add(k)
                self._drill(k, out)  # a segment's last link waits: something before it
        elif st == State.estopped:
            self._halt(out, "estopped", f"link {k} is emergency-stopped (not by this host)", k)
        else:
            self._halt(out, "not_ready", f"link {k} is in state {_state(st)}", k)

    def _on_fold_done(self, k: int, s: dict, out) -> None:
        if s["Session"] != self.session:
            self.counters["foreign_session"] += 1
            return
        if self.phase not in ("fold", "check", "verify"):
            self._halt(out, "deviation", f"link {k} folded before the fold was started", k,
                       EstopReason.deviation)
            return
        if k > self.n:
            self._halt(out, "deviation", f"link {k} folded beyond the plan's {self.n} links",
                       k, EstopReason.deviation)
            return
        if k < 1:
            self.counters["foreign"] += 1
            return
        if k in self.reports and self.reports[k].summarised:
            # its segment's last link already stood for it (a gateway that forwards all)
            r = Report(s["Angle"], s["Latch"], s["Contact"], s["Turn"], s["Seq"],
                       "fold_done", self.now)
            if self._check_report(k, r, out):
                self.reports[k] = r
                self.counters["summarised"] -= 1
            return
        if k in self.reports:
            self.counters["dup_fold_done"] += 1
            r = self.reports[k]
            if abs(s["Angle"] - r.angle) > self.cfg.angle_tol_deg or \
                    (s["Latch"] == Latch.engaged) != (r.latch == Latch.engaged):
                self._halt(out, "deviation", f"link {k} reported its fold again, differently "
                           f"(angle {r.angle:.2f} -> {s['Angle']:.2f} deg, latch "
                           f"{_latch(r.latch)} -> {_latch(s['Latch'])})", k,
                           EstopReason.deviation)
            return
        self._accept(k, Report(s["Angle"], s["Latch"], s["Contact"], s["Turn"], s["Seq"],
                               "fold_done", self.now), out)

    def _on_ack(self, k: int, s: dict, out) -> None:
        fn = s["Function"]
        nack = s["Result"] == AckResult.nack
        if fn in (Fn.PLAN_END, Fn.PLAN_BEGIN):
            if nack and self.phase == "download" and s["Session"] == self.session:
                self._on_plan_nack(k, s, out)
            elif nack:
                self.counters["late_plan_nack"] += 1
            return
        if fn != Fn.FOLD_CMD:
            if nack:
                self.counters["nack_" + _FN_NAMES.get(fn, str(fn))] += 1
            return
        req = self.pending.get(k)
        if req is None or req.kind != "cmd" or s["Seq"] != req.seq:
            self.counters["stray_ack"] += 1
            return
        if not nack:
            if not req.acked:
                req.acked = True
                self._timer(out, f"q{k}", self._deadline_after(k))
            return
        reason = s["Reason"]
        if reason == AckReason.busy:
            self.busy_waits[k] += 1
            if self.busy_waits[k] > self.cfg.busy_waits:
                self._halt(out, "refused", f"link {k} stays busy and refuses its fold "
                           f"command", k)
                return
            del self.pending[k]
            self._timer(out, f"q{k}", self.cfg.cmd_timeout_s + self._rtt(k))
            self.pending[k] = _Req("status", self._next_seq(), 0)  # ask again after a while
            return
        self._halt(out, "refused", f"link {k} refused its fold command: {_reason(reason)}", k,
                   EstopReason.link_fault if reason in (AckReason.fault, AckReason.estopped)
                   else EstopReason.host_abort)

    def _on_bootup(self, k: int, s: dict, out) -> None:
        if self.phase == "init":
            return  # the chain powering on before the host started: not a reboot
        self.rebooted[k] += 1
        self.counters["reboots"] += 1
        if k > self.n or self.phase == "enumerate":
            return
        if self.phase == "download":
            # its plan is gone: send the whole plan again (links that hold it ignore it)
            self._resend_all = True
            if not self._gathering:
                self._gathering = True
                self._timer(out, "nack", self.cfg.nack_gather_s)
            return
        if self.phase not in ("fold", "check", "verify"):
            return
        r = self.reports.get(k)
        if r is not None:
            # it had folded: the brake must have held it there
            if abs(s["Angle"] - r.angle) > self.cfg.angle_tol_deg:
                self._halt(out, "deviation", f"link {k} rebooted and its joint moved "
                           f"({r.angle:.2f} -> {s['Angle']:.2f} deg)", k, EstopReason.deviation)
            elif (s["Latch"] == Latch.engaged) != (r.latch == Latch.engaged):
                self._halt(out, "deviation", f"link {k} rebooted and its latch changed "
                           f"({_latch(r.latch)} -> {_latch(s['Latch'])})", k,
                           EstopReason.deviation)
            return
        if k in self.pending:
            del self.pending[k]
            out.append(CancelTimer(f"q{k}"))
        if self._pred_done(k):
            self._fold_cmd(k, out)
        else:
            self.need_cmd.add(k)

    def _on_emcy(self, k: int, s: dict, out) -> None:
        code = s["FaultCode"]
        if code == FaultCode.none:
            self.counters["fault_cleared"] += 1
            return
        self.counters["emcy"] += 1
        if code == FaultCode.bus_error and s["Detail"] in _LINK_FN_CODES:
            # the link heard a frame with its own number that it did not send (docs/security.md)
            self.counters["own_id_conflicts"] += 1
            self._halt(out, "forged", own_id_text(k, s["Detail"]), k, EstopReason.deviation)
            return
        self._halt(out, "link_fault", f"link {k}: fault {_fault(code)} (state "
                   f"{_state(s['State'])}, angle {s['Angle']:.2f} deg, detail {s['Detail']})",
                   k, EstopReason.link_fault)

    def _on_heartbeat(self, k: int, s: dict, out) -> None:
        self.counters["heartbeats"] += 1
        st = s["State"]
        if st == State.fault and self.phase in ("download", "fold"):
            self._halt(out, "link_fault", f"link {k}: heartbeat reports state fault", k,
                       EstopReason.link_fault)
        elif st == State.estopped and self.phase == "fold":
            self._halt(out, "estopped", f"link {k} is emergency-stopped (not by this host)", k)

    # ------------------------------------------------------------------------------------
    # phase 4: check
    # ------------------------------------------------------------------------------------
    def _all_folded(self, out) -> None:
        out.append(CancelTimer("fold"))
        self.t_folded = self.now
        self.phase = "check"
        settle = self.cfg.settle_after_s
        if settle is None:
            settle = 16 * 160.0 / self.cfg.bitrate
        if settle > 0 or self._gw:
            settle += self._rtt(self.n)
            self._timer(out, "settle", settle)
        else:
            self._final_check(out)

    def reported_structure(self) -> dict:
        """The structure as the links reported it: node angles, latches, and the vertices
        those angles give (forward kinematics from the base pose)."""
        ks = sorted(k for k, r in self.reports.items() if not r.summarised)
        angles = [self.reports[k].angle for k in ks]
        latches = [k for k in ks if self.reports[k].latch == Latch.engaged]
        verts = self.x.fk(angles).tolist() if ks == list(range(1, len(ks) + 1)) else []
        return {"angles_deg": angles, "latched_nodes": latches, "vertices": verts}

    def check_structure(self) -> list[str]:
        """Differences between the reported structure and the plan (empty: identical)."""
        bad = []
        x = self.x
        for k in range(1, self.n + 1):
            r = self.reports.get(k)
            if r is None:
                bad.append(f"link {k}: no report")
                continue
            if r.summarised:
                continue  # its segment's last link folded after it: no report of its own
            if abs(r.angle - 60.0 * x.node_turn(k)) > self.cfg.angle_tol_deg:
                bad.append(f"link {k}: angle {r.angle:.2f} vs {60 * x.node_turn(k)}")
            if (r.latch == Latch.engaged) != x.contacts[k - 1]:
                bad.append(f"link {k}: latch {_latch(r.latch)}, plan "
                           f"{'contact' if x.contacts[k - 1] else 'none'}")
        if not bad and x.vertices is not None and not self.counters.get("summarised"):
            import numpy as np
            # the lattice turns the reports imply, composed: the same chain as the plan?
            turns = [round(self.reports[k].angle / 60.0) for k in range(1, self.n + 1)]
            v = x.fk([60.0 * t for t in turns])
            err = float(np.max(np.abs(v - x.vertices))) if len(v) == len(x.vertices) else 1e9
            if err > 1e-6 * x.link_length * max(1, self.n):
                bad.append(f"reported chain differs from the plan's vertices by {err:.3g}")
        return bad

    def _final_check(self, out) -> None:
        bad = self.check_structure()
        if bad:
            self._halt(out, "deviation", "structure reported over CAN differs from the plan: "
                       + "; ".join(bad[:3]), 0, EstopReason.deviation)
            return
        if self.guard.tainted:  # the reports may be out of date: ask every link again
            self._begin_sweep(out)
            return
        self._folded_outcome(out)

    def _folded_outcome(self, out) -> None:
        why = f"{self.n} links folded as planned"
        if self.counters.get("summarised"):
            why += (f" ({self.counters['summarised']} of them reported by their segment's "
                    f"last link: summary forwarding)")
        if self.guard.tainted:
            why += (f"; every link's state confirmed by STATUS afterwards "
                    f"({self.guard.heard_text()})")
        self._finish(out, Outcome(True, "folded", why, 0, "", self.now))

    # ------------------------------------------------------------------------------------
    # phase 5 (after foreign host frames only): every link's state once more
    # ------------------------------------------------------------------------------------
    def _begin_sweep(self, out) -> None:
        x = self.x
        carry_out(self, self._sweep.begin(
            lambda: [Want(60.0 * x.node_turn(k), x.contacts[k - 1], x.contact_vertex[k - 1])
                     for k in range(1, self.n + 1)],
            self._next_seq, self.session, self.guard.heard_text(), self._rtt(self.n)), out)

    def _on_sweep_status(self, k: int, s: dict, out) -> None:
        carry_out(self, self._sweep.on_status(k, s, self.guard.heard_text()), out)

    def _on_sweep_timer(self, out) -> None:
        carry_out(self, self._sweep.on_timer(), out)

    def _sweep_stop(self, out, stop: Stop) -> None:
        """The sweep's halt (:func:`.sweep.carry_out`): a silent link times out, any other
        stop is a deviation."""
        self._halt(out, stop.cause, stop.reason, stop.culprit,
                   EstopReason.timeout if stop.cause == "silent" else EstopReason.deviation)

    # ------------------------------------------------------------------------------------
    # a silent link on a segmented network: where is the chain split?
    # ------------------------------------------------------------------------------------
    def _silent(self, k: int, out, cause: str, reason: str, estop_reason: int,
                why: str = "") -> None:
        """Link ``k`` stays silent: halt; behind a gateway (or a gateway itself) first stop
        what can be reached, then find the split (docs/segments.md, "A gateway dies")."""
        search = SplitSearch(k, self._gw, self.n, why) if self._gw else None
        if search is None or not search.needed or self.cfg.locate_retries < 1:
            self._halt(out, cause, reason, k, estop_reason)
            return
        self.counters["split_searches"] += 1
        self._split = search
        self._split_args = (cause, reason, k, estop_reason)
        for name in ("enum", "plan", "nack", "fold", "plan_tx"):
            out.append(CancelTimer(name))
        for j in list(self.pending):
            out.append(CancelTimer(f"q{j}"))
        self.pending.clear()
        self.phase = "locate"
        self._estop_args = (int(estop_reason), k)
        self._send(out, "ESTOP", 0, Reason=int(estop_reason), Session=self.session,
                   Culprit=max(0, min(MAX_NODE, k)))
        self._probe_next(out)

    @property
    def _search(self) -> SplitSearch:
        """The split search of phase "locate" (only _silent enters it, with one)."""
        if self._split is None:
            raise RuntimeError("internal: no split search under way")
        return self._split

    def _probe_next(self, out, attempt: int = 1) -> None:
        node = self._search.probe()
        if node is None:
            self._split_verdict(out)
            return
        seq = self._next_seq()
        self._probe = (node, seq, attempt)
        self.counters["split_probes"] += 1
        self._send(out, "STATUS_REQ", node, Session=self.session, Seq=seq)
        self._timer(out, "locate", self.cfg.status_timeout_s + self._rtt(node))

    def _on_locate_timeout(self, out) -> None:
        if self.phase != "locate" or self._probe is None:
            return
        node, _seq, attempt = self._probe
        if attempt < self.cfg.locate_retries:
            seq = self._next_seq()
            self._probe = (node, seq, attempt + 1)
            self._send(out, "STATUS_REQ", node, Session=self.session, Seq=seq)
            self._timer(out, "locate", self.cfg.status_timeout_s + self._rtt(node))
            return
        self._probe = None
        self._search.answer(node, False)
        self._probe_next(out)

    def _locate_frame(self, fn: int, k: int, s: dict, arb: int, data: bytes, out) -> None:
        """While the split is looked for: a probed node's STATUS answers; a link that reports
        motion missed the ESTOP (stop it again); the rest waits for the verdict."""
        if fn == Fn.STATUS and self._probe is not None and k == self._probe[0]:
            self._probe = None
            out.append(CancelTimer("locate"))
            self._search.answer(k, True)
            self._probe_next(out)
        elif fn in self._MOTION_REPORTS:
            self._after_halt(arb, out, data)
        else:
            self.counters["heard_while_locating"] += 1

    def _split_verdict(self, out) -> None:
        v = self._search.verdict()
        cause, reason, k, estop_reason = self._split_args
        self.split = {"cause": v.cause, "culprit": v.culprit,
                      "cut_off": list(v.cut_off) if v.cut_off else None,
                      "asked": [[node, ok] for node, ok in self._search.asked]}
        if v.cause == "silent":  # the link itself (or the host's own segment)
            self._halt(out, cause, f"{reason} ({v.text})" if v.text else reason, k,
                       estop_reason)
            return
        self._halt(out, v.cause, v.text, v.culprit, estop_reason)

    # ------------------------------------------------------------------------------------
    # dispatch
    # ------------------------------------------------------------------------------------
    def _on_timer(self, name: str, out) -> None:
        if name == "estop":
            if self._pending_outcome is not None and self.outcome is None:
                self._estop(out)
            return
        if self.outcome is not None or self._pending_outcome is not None:
            return
        if name == "bus_off":
            if self.controller_state == "bus_off":
                self._halt(out, "bus_off", "the host's CAN controller went bus-off and did not "
                           f"recover within {self.cfg.bus_off_grace_s:g} s")
            return
        if name == "fold":
            self._on_deadline(out)
        elif name == "locate":
            self._on_locate_timeout(out)
        elif name.startswith("q"):
            self._on_req_timeout(int(name[1:]), out)
        elif name == "enum":
            if self.phase != "enumerate":
                return
            if self._enum_tries > self.cfg.enum_retries:
                # the cascade may break at a link that missed the NMT: the chain numbered
                # itself at power-on, so ask the plan's last link directly (the plan-ready
                # report later confirms the count again)
                self.counters["enum_unconfirmed"] += 1
                if self.seen_count is not None and self.seen_count >= self.n:
                    self.chain_count = self.seen_count
                    self.enumeration = "power_on_count"
                    self._begin_download(out)
                elif self.n not in self.pending:
                    self._status_req(self.n, out)
                return
            self.counters["enum_retries"] += 1
            self._enumerate(out)
        elif name == "nack":
            if self.phase == "download":
                self._resend(out)
        elif name == "plan":
            if self.phase != "download":
                return
            self.counters["plan_timeouts"] += 1
            if not self._nacked and not self._resend_all:
                self._last_nack_node = 0
            self._resend(out)
        elif name == "plan_tx":
            if self._tx_queue:
                self._pace(out)
        elif name == "settle":
            if self.phase == "check":
                self._final_check(out)
        elif name == "verify":
            if self.phase == "verify":
                self._on_sweep_timer(out)

    def _on_frame(self, arb: int, data: bytes, out) -> None:
        try:
            d = self.codec.decode(arb, data)
        except DecodeError as e:
            self.counters["bad_frames"] += 1
            self.counters[e.counter] += 1
            if 0 <= arb <= 0x1FFFFFFF and (arb >> FUNCTION_SHIFT) == Fn.ESTOP and \
                    self.phase != "init" and self.cfg.halt_on_foreign_host_frames:
                # the links stop on the ESTOP ID whatever its payload (fail-safe): so do we
                self.counters["forged_host_frames"] += 1
                self._halt(out, "forged", f"a malformed ESTOP frame that this host did not "
                           f"send is on the bus ({e.kind}, {len(data)} bytes): the links stop "
                           f"on it", 0, EstopReason.deviation)
            return
        except Exception:
            self.counters["bad_frames"] += 1
            return
        fn = d.fn
        k = d.node
        s = d.signals
        self.counters["rx"] += 1
        if (fn < Fn.FOLD_CMD and fn != Fn.EMCY) or fn in (Fn.FOLD_CMD, Fn.PROBE_CMD,
                                                        Fn.STATUS_REQ, Fn.PLAN_BEGIN,
                                                        Fn.PLAN_CHUNK, Fn.PLAN_END):
            self.counters["host_frames_heard"] += 1  # another host? (or a loopback)
            self._foreign_host_frame(arb, data, d, out)
            return
        self.last_heard[k] = self.now
        if self.phase == "locate":
            self._locate_frame(fn, k, s, arb, data, out)
            return
        if self.phase != "init":
            moved = self.guard.motion_report(d, fold_done_commanded=False)
            if moved is not None:  # a link acted on a command someone else sent
                self.counters["foreign_motion"] += 1
                heard = self.guard.heard_text()
                self._halt(out, "forged", moved + (f" ({heard})" if heard else ""), k,
                           EstopReason.deviation)
                return
        if fn == Fn.FOLD_DONE:
            self._on_fold_done(k, s, out)
        elif fn == Fn.EMCY:
            self._on_emcy(k, s, out)
        elif fn == Fn.ACK:
            self._on_ack(k, s, out)
        elif fn == Fn.STATUS:
            self._on_status(k, s, out)
        elif fn == Fn.CHAIN_REPORT:
            kind = s["Kind"]
            if kind == ChainKind.enumerated:
                self._on_enumerated(s["Count"], out)
            elif kind == ChainKind.plan_ready:
                self._on_plan_ready(s, out)
            elif kind == ChainKind.chain_broken:
                self._halt(out, "chain_broken", f"chain line broken after link {s['Count']}",
                           s["Count"])
        elif fn == Fn.BOOTUP:
            self._on_bootup(k, s, out)
        elif fn == Fn.HEARTBEAT:
            self._on_heartbeat(k, s, out)
        else:
            self.counters["other_" + d.name] += 1

    # ------------------------------------------------------------------------------------
    def summary(self) -> dict:
        t0 = self.t_start
        return {
            "phase": self.phase, "session": self.session, "links": self.n,
            "chain_links": self.chain_count, "enumeration": self.enumeration,
            "reported": len(self.reports),
            "t_plan_ready": None if self.t_plan_ready is None else self.t_plan_ready - t0,
            "t_fold_start": None if self.t_fold_start is None else self.t_fold_start - t0,
            "t_folded": None if self.t_folded is None else self.t_folded - t0,
            "reboots": dict(self.rebooted), "counters": dict(self.counters),
            **({"split": self.split} if self.split is not None else {}),
        }


def _name(enum, v) -> str:
    try:
        return enum(v).name
    except ValueError:
        return str(v)


def _reason(v) -> str:
    return _name(AckReason, v)


def _fault(v) -> str:
    return _name(FaultCode, v)


def _state(v) -> str:
    return _name(State, v)


def _latch(v) -> str:
    return _name(Latch, v)


__all__ = [
    "FUNCTION_SHIFT",
    "CancelTimer",
    "Finished",
    "FrameIn",
    "HostConfig",
    "HostCore",
    "Outcome",
    "Report",
    "SendFrame",
    "SetTimer",
    "Start",
    "TimerFired",
]

"""The link firmware: a sans-IO state machine, one per link.

    fw = Firmware()
    actions = fw.handle(PowerOn(hw_state))          # -> [HoldActuator(), SetChainLineOut(...), ...]
    actions = fw.handle(FrameReceived(arb, data))   # -> [SendFrame(...), SetActuatorTarget(...)]

Events and actions are in :mod:`link_firmware.events`; the states, the table of transitions
between them and the sub-states are in :mod:`link_firmware.states`. The firmware has no clock,
no I/O and never reads the world: timers are requested with ``SetTimer(name, after)`` and come
back as ``TimerExpired(name)``; a sensor strip reading is requested with ``ReadBoundaryAt`` and
comes back as ``BoundaryRead``; its motion limits are those its hardware reported at boot
(``HardwareState.params``). Every transition is listed in ``docs/firmware.md``.

Decisions (documented in docs/firmware.md):

* The latch engages on **every** contact at the end of a fold (the link does not know the
  geometry of the plan; the contact sensor is the truth). The host compares the reported latch
  state with what the plan expects. Probe swings never latch.
* Node 1 (the head) is laid by the base: its fold target is 0 deg relative to the base
  direction; it folds on NMT start of the session whose plan it holds.
* Node k >= 2 folds to ``60 * turns[k-2]`` when it hears FOLD_DONE of node k-1 of its session
  (in holding_plan or armed: a lost NMT start does not stall the pipeline), or on FOLD_CMD.
* A direct FOLD_CMD carries the turn; the command wins over the plan (the host is the authority,
  e.g. after a reboot the link has no plan). A rebooted link (no session) adopts the session
  of the first FOLD_CMD / PROBE_CMD it accepts.
* PROBE_CMD swings to a candidate turn and reports the boundary sensor there; with ``Flags.aim``
  (a station probe, online folding) it swings to ``Aim``, reads the sensor strip at ``Station``
  and swings back (with ``Flags.hold`` it stays at ``Aim``, lifted above the folded layer, and
  its next probe or fold starts from there), and the state stays the rest state.
* Sessions are 1..15 in serial-number order: a new plan session is accepted only if it is
  "newer" than the one held ((new - old) mod 15 in 1..7) or if the link holds none;
  an older one is rejected (nack stale_session) so replays of earlier sessions do nothing.
* BOUNDARY_EVENT frames are sent only while probing (FOLD_DONE carries the sensor), to keep a
  fold at ~1 frame per link.
* Nothing after a reboot moves the joint until a valid command: boot holds the brake.
"""
from __future__ import annotations

import functools
from collections import Counter
from dataclasses import dataclass
from typing import Any, ClassVar

from bus.codec import DecodeError, default_codec
from bus.protocol import (
    FLAG_PROBE_AIM,
    FLAG_PROBE_HOLD,
    FLAG_PROBE_RETURN,
    FUNCTION_SHIFT,
    ID_MASK,
    MAX_NODE,
    TURNS_PER_CHUNK,
    AckReason,
    AckResult,
    BootReason,
    ChainKind,
    FaultCode,
    Fn,
    Latch,
    NmtCommand,
    ProbeOutcome,
    State,
)
from bus.secoc import SECURED

from .auth import AuthReceiver, Verified
from .download import MAX_BUFFERED_CHUNKS, ChunkStreams, ChunkTurns, PlanDownload
from .events import (
    ActuatorArrived,
    ActuatorSettled,
    ActuatorStalled,
    BoundaryChanged,
    BoundaryRead,
    CancelTimer,
    ChainLineIn,
    ChunkReceived,
    EngageLatch,
    Event,
    FrameReceived,
    HardwareState,
    HoldActuator,
    LatchContact,
    LatchEngaged,
    LineValue,
    PowerOn,
    ReadBoundaryAt,
    ReadyToken,
    Reboot,
    ReleaseLatch,
    RequestReboot,
    SendFrame,
    SetAcceptanceFilters,
    SetActuatorTarget,
    SetChainLineOut,
    SetTimer,
    SwingAbove,
    TimerExpired,
)
from .filters import LINK_FUNCTIONS, link_filters
from .states import (
    ACTIVE,
    MOTION,
    PLAN_STATES,
    RENUMBER_STATES,
    REST_STATES,
    AimProbe,
    CommandRecord,
    Heartbeat,
    Motion,
    PendingNack,
    ProbeSwing,
    Timer,
    Trigger,
    next_state,
)

__all__ = ["ACTIVE", "LINK_FUNCTIONS", "MOTION", "PLAN_STATES", "Firmware", "FirmwareConfig",
           "link_filters", "session_newer"]

FULL = ID_MASK
_LINK_FN_SET = frozenset(int(f) for f in LINK_FUNCTIONS)
#: EMCY reports of frames with our ID per boot (a forger must not make us flood the bus)
MAX_OWN_ID_REPORTS = 4
_PROBING = (Motion.probe, Motion.probe_return)
T = Trigger
#: the heartbeat of each state once numbered (``_hb_update``)
_HB_MODE = {st: Heartbeat.off if st in (State.boot, State.wait_node) else
            Heartbeat.active if st in ACTIVE else Heartbeat.idle for st in State}
_HB_OFF = Heartbeat.off
#: function codes as plain ints (an enum member's lookup costs 4x a global's; _on_frame
#: runs 13 times per link)
_FN_ACK = int(Fn.ACK)
_FN_AUTH = int(Fn.AUTH)
_FN_ESTOP = int(Fn.ESTOP)
_FN_NMT = int(Fn.NMT)
_FN_PLAN_BEGIN = int(Fn.PLAN_BEGIN)
_FN_PLAN_CHUNK = int(Fn.PLAN_CHUNK)
_FN_PLAN_END = int(Fn.PLAN_END)
_PLAN_FNS = (_FN_PLAN_BEGIN, _FN_PLAN_END)
#: the hardware snapshot before the first PowerOn (immutable: one for every link)
_NO_HARDWARE = HardwareState()


class Counts(Counter):
    """The firmware's counters: a ``Counter`` whose item assignment is the dict's own.
    ``collections.Counter`` defines ``__delitem__`` in Python, which makes every
    ``c[k] += 1`` look ``__setitem__`` up by name (twice the time; a link counts several
    things per frame, 10^4 links per broadcast frame). ``del`` of a missing key raises
    ``KeyError``, as a dict's does (the firmware deletes none)."""

    __slots__ = ()
    __delitem__ = dict.__delitem__


@dataclass
class FirmwareConfig:
    """Firmware parameters (host-configurable ones: the heartbeat periods, by NMT)."""

    hb_active_s: float = 2.0      # while moving/settling/latching (> a normal fold: ~1.05 s)
    hb_idle_s: float = 0.0        # heartbeat period otherwise (0 = off until NMT set_heartbeat)
    motion_factor: float = 1.5    # motion deadline = factor * profile time + settle + margin
    motion_margin_s: float = 0.25
    latch_deadline_s: float = 0.25
    angle_tol_deg: float = 1.0    # settled angle must be within this of the target
    boundary_events_on_fold: bool = False
    # plan nacks (missing_chunk, bad_crc) wait (node % 32) slots and are dropped when another
    # link's nack naming this link's first gap is heard first: one lost chunk costs a few
    # nacks, not one per link (0: at once, no listening)
    nack_slot_s: float = 0.0002
    #: the key provisioned in the module (bus.secoc): with one, host commands count only with
    #: a valid, fresh AUTH frame; without, the session-bound rules alone (docs/security.md)
    key: bytes | None = None


def session_newer(new: int, old: int) -> bool:
    """Serial-number order on sessions 1..15: is ``new`` after ``old``?"""
    if old == 0:
        return True
    d = (new - old) % 15
    return 1 <= d <= 7


@functools.lru_cache(maxsize=64)
def _plan_frame(codec, fn: int, session: int, n: int, crc: int) -> tuple[int, bytes, Any]:
    """The PLAN_BEGIN (``fn``) or PLAN_END frame of a plan, as the host encodes it: (ID, data,
    decoded). A pure function of its arguments, computed once for every link that rebuilds it
    (the decoded signals are shared: read-only)."""
    if fn == Fn.PLAN_BEGIN:
        arb, data = codec.encode("PLAN_BEGIN", {"Session": session, "NTurns": n, "Crc": crc}, 0)
    else:
        arb, data = codec.encode("PLAN_END", {"Session": session, "Count": n, "Crc": crc}, 0)
    return arb, data, codec.decode(arb, data)


def _angle_sig(a: float) -> float:
    a = ((a + 180.0) % 360.0) - 180.0
    return max(-180.0, min(180.0, round(a, 2)))


class Firmware:
    """One link's firmware. ``handle(event) -> list[Action]``; see the module docstring.

    ``chunk_turns``: the PLAN_CHUNK decoder, ``mac_memo``: the MACs computed,
    ``filter_memo``: the acceptance filters of each node number (a fleet of emulated links
    shares one of each: the same tuples, not one copy per link); ``chunk_streams``: the chunk
    state of downloads that a simulated fleet's links share
    (``link_firmware.download.ChunkStreams``; never on a real link).
    """

    # fixed attributes: 10^5 emulated links without an instance dict each
    __slots__ = ("_chunks", "_dl", "_enc", "_epoch_nack", "_epoch_nack_credit", "_epoch_nack_t",
                 "_filter_memo", "_hb_mode", "_node", "_own_chunk", "_own_pos", "_plan_sigs",
                 "_streams", "aim", "angle", "auth", "boot_time", "boundary", "boundary_count",
                 "cfg", "chain_in", "chain_out", "codec", "contact", "counters", "estop_latched",
                 "estop_session", "expect_release", "fault_code", "filters", "first_number",
                 "fold_seq", "fold_turn", "folded_session", "folded_turn", "hb_active_s",
                 "hb_idle_s", "hw", "is_head", "is_tail", "last_cmd", "latch", "line_round",
                 "nack_pending", "now", "op", "own_turn", "pending_pipeline", "plan_crc",
                 "plan_digest", "plan_end_seen", "plan_n", "plan_ok", "probe", "ready_reported",
                 "resume_state", "session", "state", "target")

    def __init__(self, config: FirmwareConfig | None = None, codec=None,
                 chunk_turns: ChunkTurns | None = None, mac_memo: dict | None = None,
                 chunk_streams: ChunkStreams | None = None, filter_memo: dict | None = None):
        self.cfg = config or FirmwareConfig()
        self._filter_memo = filter_memo
        self._streams = chunk_streams
        self._dl: PlanDownload | None = None
        self.codec = codec or default_codec()
        self._enc = self.codec.encode
        self._chunks = chunk_turns if chunk_turns is not None else ChunkTurns()
        self.counters: Counter = Counts()
        self.state: State = State.boot
        self._node: int | None = None
        self._own_chunk = -1
        self._own_pos = 0
        # non-volatile: kept across PowerOn / Reboot (the node number too, see _boot)
        self.auth = AuthReceiver(self.cfg.key, self.counters, mac_memo) if self.cfg.key \
            else None
        self.estop_latched = False     # an ESTOP holds until an authenticated recovery
        self.estop_session = 0         # the session held when it came
        self.line_round = 0            # the enumeration round passed on (LineValue.round)
        self._reset_volatile()

    @property
    def node(self) -> int | None:
        """The node number (None before enumeration)."""
        return self._node

    @property
    def dl(self) -> PlanDownload | None:
        """The download in progress (None: none)."""
        return self._dl

    @dl.setter
    def dl(self, d: PlanDownload | None) -> None:
        old = self._dl
        if old is not None and old is not d:
            old.unshare()  # a download left behind no longer rides a shared chunk state
        self._dl = d

    def unshare_download(self) -> None:
        """Take a private copy of any shared chunk state (the link goes its own way: it
        reboots, or its simulated fleet stops delivering chunks to all links at once)."""
        if self._dl is not None:
            self._dl.unshare()

    def _set_node(self, k: int | None) -> None:
        if k != self._node:
            self.unshare_download()  # its own turn code moves to another chunk
        self._node = k
        if k is not None and k >= 2:
            self._own_chunk, self._own_pos = divmod(k - 2, TURNS_PER_CHUNK)
        else:
            self._own_chunk, self._own_pos = -1, 0

    def acceptance_filters(self) -> tuple:
        """The acceptance filters this link wants now (``link_filters``)."""
        nacks = self.nack_pending is not None or self._epoch_nack
        memo = self._filter_memo
        if memo is None:
            return link_filters(self._node, nacks=nacks)
        key = (self._node, nacks)
        f = memo.get(key)
        if f is None:
            f = memo[key] = link_filters(self._node, nacks=nacks)
        return f

    # ------------------------------------------------------------------------------------
    # volatile state (lost at a reboot)
    # ------------------------------------------------------------------------------------
    def _reset_volatile(self) -> None:
        self.is_head = False
        self.is_tail = False
        self.hw = _NO_HARDWARE
        self.angle = 0.0
        self.latch = Latch.open
        self.contact = False
        self.boundary = False
        self.chain_in: LineValue | None = None
        self.chain_out: LineValue | None = None
        self.first_number = 1
        self.session = 0
        self.plan_ok = False
        self.plan_n = 0
        self.plan_crc = 0
        self.plan_end_seen = False
        self.own_turn: int | None = None
        self.dl: PlanDownload | None = None
        self.op: Motion | None = None        # what the motion is for (moving / settling)
        self.target = 0.0
        self.fold_turn = 0
        self.fold_seq = 0
        self.folded_session = 0
        self.folded_turn: int | None = None
        self.last_cmd: dict[Fn, CommandRecord] = {}
        self.probe: ProbeSwing | None = None
        self.aim: AimProbe | None = None
        self.pending_pipeline = False
        self.resume_state: State | None = None
        self.fault_code = FaultCode.none
        self.expect_release = False
        self.hb_idle_s = self.cfg.hb_idle_s
        self.hb_active_s = self.cfg.hb_active_s
        self._hb_mode: Heartbeat | None = Heartbeat.off   # None: re-arm at the next update
        self.boot_time = 0.0
        self.now = 0.0
        self.boundary_count = 0
        self.ready_reported: ReadyToken | None = None
        self.filters: tuple = ()                 # the filters last programmed
        self.nack_pending: PendingNack | None = None
        self.plan_digest = b""                   # SHA-256 of the plan held (authentication)
        self._plan_sigs: list[Verified] = []     # plan AUTH frames that came before the plan
        self._epoch_nack = False                 # a no_epoch nack waits for its slot
        self._epoch_nack_credit = float(self.MAX_EPOCH_NACKS)   # nacks it may send now
        self._epoch_nack_t = 0.0                 # when the credit was last refilled

    # ------------------------------------------------------------------------------------
    # entry point
    # ------------------------------------------------------------------------------------
    def handle(self, ev: Event | ChunkReceived) -> list:
        """The actions this event calls for (the state changes on the way)."""
        out: list = []
        if type(ev) is ChunkReceived:
            # 10^4 links hear every chunk: the in-order case first. A chunk never changes the
            # heartbeat mode (no motion, no number): no _hb_update
            self._on_chunk(ev.chunk, ev.data, out)
            return out
        if type(ev) is FrameReceived:
            self._on_frame(ev, out)  # the common event (13 broadcast frames per link)
        else:
            h = self._EVENT_HANDLERS.get(type(ev))
            if h is None:
                self.counters["unknown_event"] += 1
            else:
                h(self, ev, out)
        # _hb_update's test inlined: the mode rarely changes
        if (_HB_OFF if self._node is None else _HB_MODE[self.state]) is not self._hb_mode:
            self._hb_update(out)
        return out

    def _go(self, trigger: Trigger, to: State | None = None) -> None:
        """Change state as :data:`link_firmware.states.TRANSITIONS` allows."""
        self.state = next_state(self.state, trigger, to)

    # ------------------------------------------------------------------------------------
    # helpers
    # ------------------------------------------------------------------------------------
    def _send(self, out: list, name: str, **sig) -> SendFrame:
        assert self._node is not None, "a link without a number never sends"
        arb, data = self._enc(name, sig, self._node)
        f = SendFrame(arb, data)
        out.append(f)
        self.counters["tx"] += 1
        return f

    def _ack(self, out, fn: int, seq: int, session: int, reason: int = AckReason.none,
             detail: int = 0, run: int = 0) -> SendFrame:
        result = AckResult.ack if reason == AckReason.none else AckResult.nack
        f = self._send(out, "ACK", Function=int(fn), Result=int(result), Session=session,
                       Seq=seq, Reason=int(reason), Detail=detail, Run=run)
        if reason != AckReason.none:
            self.counters["nack_" + AckReason(reason).name] += 1
        return f

    def _update_filters(self, out) -> None:
        f = self.acceptance_filters()
        if f != self.filters:
            self.filters = f
            out.append(SetAcceptanceFilters(f))

    def _hb_update(self, out) -> None:
        # off before a number and in boot / wait_node, active while moving, settling or
        # latching, idle otherwise (_HB_MODE: one lookup, after every event)
        mode = Heartbeat.off if self._node is None else _HB_MODE[self.state]
        if mode is self._hb_mode:
            return
        self._hb_mode = mode
        period = self._hb_period()
        if period > 0:
            out.append(SetTimer(Timer.hb, period))
        else:
            out.append(CancelTimer(Timer.hb))

    def _hb_period(self) -> float:
        mode = self._hb_mode
        if mode is Heartbeat.active:
            return self.hb_active_s
        return self.hb_idle_s if mode is Heartbeat.idle else 0.0

    def _ready_token(self) -> ReadyToken | None:
        if not self.plan_ok or self._node is None:
            return None
        tok = ReadyToken(self.session, self.plan_crc)
        if self.is_head or (self.chain_in is not None and self.chain_in.ready == tok):
            return tok
        return None

    def _drive_line(self, out, force: bool = False) -> None:
        if self._node is None:
            return
        tok = self._ready_token()
        v = LineValue(self._node + 1, tok, self.line_round)
        if force or v != self.chain_out:
            self.chain_out = v
            out.append(SetChainLineOut(v))
        if self.is_tail:
            if tok is not None and tok != self.ready_reported:
                self.ready_reported = tok
                self._chain_report(out, ChainKind.plan_ready)
            elif tok is None:
                self.ready_reported = None

    def _chain_report(self, out, kind: ChainKind) -> None:
        crc = self.plan_crc if kind == ChainKind.plan_ready else 0
        self._send(out, "CHAIN_REPORT", Kind=int(kind), Session=self.session, Count=self._node,
                   Crc=crc)

    def _rest_state(self) -> State:
        return State.holding_plan if self.plan_ok else State.idle

    # ------------------------------------------------------------------------------------
    # boot and enumeration
    # ------------------------------------------------------------------------------------
    def _boot(self, ev: PowerOn, out) -> None:
        keep_node = self._node
        self._reset_volatile()
        hw = ev.hw
        self.hw = hw
        self.now = self.boot_time = ev.now
        self.angle = hw.encoder_deg
        self.latch = Latch.engaged if hw.latch_engaged else Latch.open
        self.contact = hw.latch_contact
        self.boundary = hw.boundary
        self.chain_in = hw.chain_in
        self.is_head = hw.is_head
        self.is_tail = hw.is_tail
        self._go(T.power_on)
        out.append(HoldActuator())  # never move without a valid command
        node = None
        if self.is_head:
            node = 1
        elif hw.chain_in is not None and hw.chain_in.number >= 1:
            node = hw.chain_in.number
            self.line_round = hw.chain_in.round  # the round is the line's, not a new one
        elif isinstance(ev, Reboot) and keep_node is not None:
            node = keep_node  # number kept in non-volatile memory if the line is not driven
        self._set_node(node if node is not None and 1 <= node <= MAX_NODE else None)
        self._update_filters(out)
        if self.auth is not None:
            self.auth.forget_pending()
        self._go(T.unnumbered if self._node is None else T.numbered)
        if self.estop_latched:  # non-volatile: a reboot does not lift an emergency stop
            self.resume_state = self.state
            self._go(T.estop)
            self.counters["estop_kept_at_boot"] += 1
        if self._node is None:
            return
        self._send(out, "BOOTUP", State=int(self.state), Session=0, Reason=int(ev.reason),
                   Latch=int(self.latch), Contact=int(self.contact),
                   Boundary=int(self.boundary), Angle=_angle_sig(self.angle))
        self._drive_line(out, force=True)

    def _assign(self, number: int, out) -> None:
        changed = number != self._node
        if changed and self.plan_ok:
            self._drop_plan()
        self._set_node(number)
        if self.state == State.wait_node:
            self._go(T.numbered)
        elif changed and self.state == State.holding_plan:
            self._go(T.renumbered)
        self._update_filters(out)
        self._drive_line(out, force=True)
        if self.is_tail:
            self._chain_report(out, ChainKind.enumerated)

    def _on_chain_in(self, ev: ChainLineIn, out) -> None:
        value = ev.value
        self.chain_in = value
        if value is None or self.is_head:
            self._drive_line(out)
            return
        n = value.number
        if not 1 <= n <= MAX_NODE:
            self.counters["chain_bad_value"] += 1
            return
        if self._node is None or (n != self._node and self.state in RENUMBER_STATES):
            self.line_round = value.round
            self._assign(n, out)
            return
        if n != self._node:
            self.counters["chain_number_mismatch"] += 1  # the round stops here too
            self._drive_line(out)
            return
        if value.round != self.line_round:
            # a new enumeration round: pass it on (a link that missed the NMT enumerate, or
            # hears it after the cascade came by, behind a gateway, still does)
            self.line_round = value.round
            self._drive_line(out, force=True)
            if self.is_tail:
                self._chain_report(out, ChainKind.enumerated)
            return
        self._drive_line(out)

    # ------------------------------------------------------------------------------------
    # frames
    # ------------------------------------------------------------------------------------
    def _decode(self, ev: FrameReceived, out):
        """The frame decoded, or None (counted; a malformed ESTOP still stops the link)."""
        try:
            if ev.frame is not None:
                return self.codec.decode_frame(ev.frame)
            return self.codec.decode(ev.arbitration_id, ev.data)
        except DecodeError as e:
            self.counters["bad_frames"] += 1
            self.counters[e.counter] += 1
            if e.kind != "not_data" and 0 <= ev.arbitration_id <= FULL and \
                    (ev.arbitration_id >> FUNCTION_SHIFT) == Fn.ESTOP:
                # fail-safe: the ESTOP ID stops the link whatever its payload
                self.counters["estop_malformed"] += 1
                self._f_estop(0, None, out)
        except Exception:  # anything else a malformed frame could raise
            self.counters["bad_frames"] += 1
            self.counters["bad_other"] += 1
        return None

    def _on_frame(self, ev: FrameReceived, out) -> None:
        if ev.timestamp:
            self.now = ev.timestamp
        d = ev.decoded
        if d is None:
            d = self._decode(ev, out)
            if d is None:
                return
        self.counters["rx"] += 1
        fn = d.fn
        if fn in _LINK_FN_SET and d.node == self._node and self._node is not None:
            self._own_id_heard(fn, out)
            return
        if fn == _FN_PLAN_CHUNK:
            self._on_chunk(d.node, ev.data, out)
            return
        if fn == _FN_AUTH:
            if self.auth is None:
                self.counters["auth_ignored"] += 1   # no key: nothing to check it with
            elif d.node == 0 or d.node == self._node:
                v = self.auth.auth(d)
                if v:
                    self._act_on(v, out)
                if self.auth.epoch == 0 and self._node is not None:
                    self._no_epoch(out)
            else:
                self.counters["foreign"] += 1
            return
        h = self._FRAME_HANDLERS.get(fn)
        if h is None:
            if fn == _FN_ACK and self._epoch_nack and d.signals["Function"] == _FN_AUTH:
                self._other_epoch_nack(d.node, d.signals, out)
                return
            if fn == _FN_ACK and self.nack_pending is not None:
                self._other_nack(d.signals, out)
                return
            self.counters["link_traffic"] += 1  # frames from other links: not for us
            return
        if self._node is None and fn not in (_FN_ESTOP, _FN_NMT):
            self.counters["not_enumerated"] += 1
            return
        if self.auth is not None and fn in SECURED:
            if d.node != 0 and d.node != self._node:
                self.counters["foreign"] += 1
                return
            if fn in _PLAN_FNS:
                # a hint at once (it may open a download or draw a nack, never finish a plan);
                # the plan is held only once an AUTH signs it (_plan_pairs)
                h(self, d.node, d.signals, out)
                s = d.signals
                if self.plan_ok and (s["Session"], s["NTurns" if fn == _FN_PLAN_BEGIN else
                                                    "Count"], s["Crc"]) == (
                        self.session, self.plan_n, self.plan_crc):
                    return  # the plan held: its AUTH is matched to the frame it implies
            # acted on once its AUTH verifies
            v = self.auth.frame(ev.arbitration_id, ev.data, d)
            if v:  # (mostly none: the frame waits for its AUTH)
                self._act_on(v, out)
            return
        h(self, d.node, d.signals, out)

    def _act_on(self, verified: list[Verified], out) -> None:
        """Host frames whose AUTH verified (PLAN_BEGIN / PLAN_END: still to check against the
        plan digest)."""
        plan_pairs = []
        for v in verified:
            d = v.decoded
            if v.deferred:
                plan_pairs.append(v)
            elif self._node is not None or d.fn == _FN_NMT:
                self._FRAME_HANDLERS[d.fn](self, d.node, d.signals, out)
        if plan_pairs:
            self._plan_pairs(plan_pairs, out)

    def _own_id_heard(self, fn: int, out) -> None:
        """A link frame with our own number that we did not send: never acted on; reported
        (EMCY bus_error, Detail = its function code, at most MAX_OWN_ID_REPORTS times) so
        that the host stops the fold. The state does not change."""
        self.counters["own_id_conflict"] += 1
        if self.counters["own_id_reported"] >= MAX_OWN_ID_REPORTS:
            return
        self.counters["own_id_reported"] += 1
        self._send(out, "EMCY", FaultCode=int(FaultCode.bus_error), Session=self.session,
                   State=int(self.state), Detail=int(fn), Angle=_angle_sig(self.angle))

    # -- ESTOP ----------------------------------------------------------------------------
    def _f_estop(self, node, s, out) -> None:
        # honoured whatever the node field, session or state
        out.append(HoldActuator())
        if self.state == State.estopped:
            self.counters["estop_repeat"] += 1
            return
        self.counters["estop"] += 1
        self.estop_latched = True
        self.estop_session = self.session
        self.resume_state = self.state
        self.op = None
        out.append(CancelTimer(Timer.motion))
        out.append(CancelTimer(Timer.latch))
        if self.aim is not None:  # a station probe in flight: no PROBE_RESULT after a stop
            self._cancel_aim(out)
        self.probe = None
        self.pending_pipeline = False
        self._go(T.estop)

    # -- NMT ------------------------------------------------------------------------------
    def _f_nmt(self, node, s, out) -> None:
        addressed = node != 0
        if addressed and node != self._node:
            self.counters["foreign"] += 1
            return
        cmd = s["Command"]
        if self._node is None and cmd not in (NmtCommand.enumerate, NmtCommand.reset,
                                              NmtCommand.open_session):
            self.counters["not_enumerated"] += 1
            return
        h = self._NMT_HANDLERS.get(cmd)
        if h is not None:
            h(self, s, addressed, out)
        elif addressed:
            self._ack(out, Fn.NMT, 0, self.session, AckReason.unknown_command)
        else:
            self.counters["nmt_unknown"] += 1

    def _nmt_session_ok(self, s, addressed: bool, out, *, any_ok: bool = False) -> bool:
        """The session check of a state-changing NMT: the session held (estopped after a
        reboot: the one held when the stop came); 0 ("any") only for ``any_ok`` commands or
        on a link that holds none."""
        held = self.session or (self.estop_session if self.estop_latched else 0)
        sess = s["Session"]
        if held == 0 or sess == held or (sess == 0 and any_ok):
            return True
        self.counters["nmt_bad_session"] += 1
        if addressed:
            self._ack(out, Fn.NMT, 0, sess, AckReason.bad_session if sess and session_newer(
                sess, held) else AckReason.stale_session)
        return False

    def _recovery_ok(self, s, addressed: bool, out) -> bool:
        """reset, clear_fault, release_latch. Authenticated (a key and a verified AUTH): the
        host of this epoch asks, in any state. Without a key (session-bound, docs/security.md):
        refused while folding (armed, moving, settling, latching); after an ESTOP only an
        addressed clear_fault of the stop's session lifts it."""
        if not self._nmt_session_ok(s, addressed, out):
            return False
        if self.auth is not None:
            return True
        st, cmd = self.state, s["Command"]
        if st in ACTIVE or st == State.armed:
            reason = AckReason.busy
        elif st == State.estopped and not (addressed and cmd == NmtCommand.clear_fault):
            reason = AckReason.estopped
        else:
            return True
        self.counters["recovery_refused"] += 1
        if addressed:
            self._ack(out, Fn.NMT, 0, self.session, reason)
        return False

    def _nmt_none(self, s, addressed, out) -> None:
        self.counters["nmt_none"] += 1

    def _nmt_open_session(self, s, addressed, out) -> None:
        # the epoch is opened by the AuthReceiver when its AUTH verifies; a link without a key
        # has nothing to open
        self.counters["epoch_open" if self.auth is not None else "nmt_open_session_ignored"] += 1

    def _nmt_start(self, s, addressed: bool, out) -> None:
        sess = s["Session"]
        if not self.plan_ok or sess != self.session:
            self.counters["start_ignored"] += 1
            if addressed:
                self._ack(out, Fn.NMT, 0, sess, AckReason.no_plan if not self.plan_ok
                          else AckReason.bad_session)
            return
        if self.state == State.holding_plan or (self.state == State.folded and
                                                self.folded_session != self.session):
            self._go(T.start)
        elif self.state != State.armed:
            self.counters["start_ignored"] += 1
            return
        if addressed:
            self._ack(out, Fn.NMT, 0, self.session)
        if self.is_head:
            self._start_fold(0, 0, out)

    def _nmt_stop(self, s, addressed, out) -> None:
        # a stop is always safe: any session
        if self.aim is not None:
            self._cancel_aim(out)
        if self.state == State.armed:
            self._go(T.stop)
        elif self.state in ACTIVE:
            out.append(HoldActuator())
            out.append(CancelTimer(Timer.motion))
            out.append(CancelTimer(Timer.latch))
            self.op = None
            self.probe = None
            self._go(T.stop, self._rest_state())
        self.pending_pipeline = False
        if addressed:
            self._ack(out, Fn.NMT, 0, self.session)

    def _nmt_reset(self, s, addressed, out) -> None:
        if not self._recovery_ok(s, addressed, out):
            return
        out.append(HoldActuator())
        out.append(RequestReboot(int(BootReason.reset_cmd)))

    def _nmt_enumerate(self, s, addressed, out) -> None:
        if not self._nmt_session_ok(s, addressed, out, any_ok=True):
            return
        first = s["Param"]
        if self.is_head:
            first = first if 1 <= first <= MAX_NODE else 1
            self.first_number = first
            self.line_round = self.line_round % 255 + 1  # a new round down the chain line
            if self._node is None or (first != self._node and self.state in RENUMBER_STATES):
                self._assign(first, out)
            else:
                self._drive_line(out, force=True)
                if self.is_tail:
                    self._chain_report(out, ChainKind.enumerated)
            return
        # the others wait for the new round on the chain line (a cascade from the head)

    def _nmt_set_heartbeat(self, s, addressed, out) -> None:
        if not self._nmt_session_ok(s, addressed, out, any_ok=True):
            return
        self.hb_idle_s = s["Param"] / 1000.0
        self.hb_active_s = s["Param2"] / 1000.0
        self._hb_mode = None  # re-arm with the new period
        if addressed:
            self._ack(out, Fn.NMT, 0, self.session)

    def _nmt_clear(self, s, addressed, out) -> None:
        if not self._recovery_ok(s, addressed, out):
            return
        if self.state == State.fault:
            was = self.resume_state
            self.fault_code = FaultCode.none
            self._go(T.cleared, State.folded if was == State.folded else self._rest_state())
            self._send(out, "EMCY", FaultCode=0, Session=self.session, State=int(self.state),
                       Detail=0, Angle=_angle_sig(self.angle))
        elif self.state == State.estopped:
            was = self.resume_state
            self.estop_latched = False
            self.estop_session = 0
            self.counters["estop_cleared"] += 1
            self._go(T.cleared, State.folded if was == State.folded else self._rest_state())
            if addressed:
                self._ack(out, Fn.NMT, 0, self.session)
        elif addressed:
            self._ack(out, Fn.NMT, 0, self.session)
        if self.latch == Latch.failed:
            self.latch = Latch.open
        self.resume_state = None

    def _nmt_drop_plan(self, s, addressed, out) -> None:
        if not self._nmt_session_ok(s, addressed, out):
            return
        if self.state in PLAN_STATES:
            self._drop_plan()
            if self.state in (State.holding_plan, State.armed):
                self._go(T.plan_dropped)
            self._drive_line(out)
            if addressed:
                self._ack(out, Fn.NMT, 0, 0)
        elif addressed:
            self._ack(out, Fn.NMT, 0, self.session, AckReason.bad_state)
        else:
            self.counters["ignored_nmt"] += 1

    def _nmt_release_latch(self, s, addressed, out) -> None:
        if not self._recovery_ok(s, addressed, out):
            return
        if self.state in PLAN_STATES or self.state == State.fault:
            if self.latch in (Latch.engaged, Latch.engaging, Latch.failed):
                self.expect_release = True
                out.append(ReleaseLatch())
            if addressed:
                self._ack(out, Fn.NMT, 0, self.session)
        elif addressed:
            self._ack(out, Fn.NMT, 0, self.session, AckReason.estopped
                      if self.state == State.estopped else AckReason.bad_state)
        else:
            self.counters["ignored_nmt"] += 1

    def _nmt_identify(self, s, addressed, out) -> None:
        self._status(out, 0)

    _NMT_HANDLERS: ClassVar[dict] = {
        NmtCommand.none: _nmt_none, NmtCommand.start: _nmt_start, NmtCommand.stop: _nmt_stop,
        NmtCommand.reset: _nmt_reset, NmtCommand.enumerate: _nmt_enumerate,
        NmtCommand.set_heartbeat: _nmt_set_heartbeat, NmtCommand.clear_fault: _nmt_clear,
        NmtCommand.drop_plan: _nmt_drop_plan, NmtCommand.release_latch: _nmt_release_latch,
        NmtCommand.identify: _nmt_identify, NmtCommand.open_session: _nmt_open_session,
    }

    def _drop_plan(self) -> None:
        self.plan_digest = b""
        self.plan_ok = False
        self.dl = None
        self.own_turn = None
        self.session = 0
        self.plan_n = 0
        self.plan_crc = 0

    # -- plan download --------------------------------------------------------------------
    def _plan_gate(self, sess: int, fn: int, out, nack: bool) -> bool:
        """May a download of session ``sess`` start? (state and session order)."""
        if self.state not in PLAN_STATES:
            self.counters["plan_busy"] += 1
            return False
        cur = self.session
        if cur != 0 and sess != cur and not session_newer(sess, cur):
            self.counters["stale_session"] += 1
            if nack:
                self._ack(out, fn, 0, sess, AckReason.stale_session)
            return False
        return True

    def _f_plan_begin(self, node, s, out, authentic: bool = False) -> None:
        """PLAN_BEGIN (with a key: ``authentic`` once its AUTH verified against the digest)."""
        if node != 0:
            self.counters["foreign"] += 1
            return
        sess, n, crc = s["Session"], s["NTurns"], s["Crc"]
        if self.plan_ok and (sess, n, crc) == (self.session, self.plan_n, self.plan_crc):
            self.counters["dup_plan"] += 1
            return
        dl = self.dl
        if dl is not None and dl.session == sess:
            if dl.n is None:
                dl.set_plan(n, crc)
            elif (dl.n, dl.crc) != (n, crc):
                # the host re-opened the session with another plan: restart it
                self.dl = dl = self._download(sess, n, crc)
            else:
                self.counters["dup_plan"] += 1
        else:
            if not self._plan_gate(sess, Fn.PLAN_BEGIN, out, nack=True):
                return
            dl = self._new_download(sess, n, crc)
        dl.authentic = dl.authentic or authentic
        if dl.complete():
            self._finish_download(out)

    def _download(self, sess: int, n: int | None, crc: int | None) -> PlanDownload:
        streams = self._streams if self._node is not None else None
        return PlanDownload(sess, n, crc, secure=self.auth is not None, streams=streams,
                            owner=self, own=(self._own_chunk, self._own_pos))

    def _new_download(self, sess: int, n: int | None, crc: int | None) -> PlanDownload:
        # the plan held stays valid (and its session current) until the new one is complete
        # and checked: a stray or forged chunk cannot wipe it
        self.dl = dl = self._download(sess, n, crc)
        self.counters["downloads"] += 1
        return dl

    def _on_chunk(self, index: int, data: bytes, out: list) -> None:
        """PLAN_CHUNK ``index`` (``ChunkReceived``, or a decoded ``FrameReceived``)."""
        if self._node is None:
            self.counters["not_enumerated"] += 1
            return
        dl = self.dl
        b0 = data[0] & 0xF if data else 0
        if dl is not None and dl.session == b0 and index == dl.next and \
                (dl.n_ch is None or index < dl.n_ch) and not dl.buf:
            # the common case: the next chunk, in order
            tb = self._chunks.memo.get(data)
            if tb is None:
                try:
                    tb = self._chunks.turns(data)
                except DecodeError:
                    self.counters["bad_frames"] += 1
                    return
            if index == self._own_chunk:
                self._keep_own(dl, tb)
            dl.append(tb)  # nothing is buffered
            if dl.n_ch is not None and index + 1 >= dl.n_ch and dl.crc is not None:
                self._finish_download(out)
            return
        dl = self._download_for_chunk(dl, b0)
        if dl is None:
            return
        if dl.n_ch is not None and index >= dl.n_ch:
            self.counters["chunk_out_of_range"] += 1
            return
        try:
            tb = self._chunks.turns(data)
        except DecodeError:
            self.counters["bad_frames"] += 1
            return
        if index < dl.next or index in dl.buf:
            self.counters["dup_chunk"] += 1
            return
        if index != dl.next:
            if index == self._own_chunk:
                self._keep_own(dl, tb)
            if len(dl.buf) >= MAX_BUFFERED_CHUNKS:
                self.counters["chunk_buffer_full"] += 1
                return
            dl.buffer(index, tb)
            self.counters["chunk_out_of_order"] += 1
            return
        self._take_chunk(dl, index, tb, out)

    def _keep_own(self, dl: PlanDownload, tb: bytes) -> None:
        t = tb[self._own_pos]
        dl.own = t - 8 if t > 3 else t

    def _take_chunk(self, dl: PlanDownload, index: int, tb: bytes, out) -> None:
        """Chunk ``index`` = ``dl.next``: the CRC runs on; complete -> check."""
        if index == self._own_chunk:
            self._keep_own(dl, tb)
        dl.append(tb)
        if dl.n_ch is not None and dl.next >= dl.n_ch and dl.crc is not None:
            self._finish_download(out)

    def _download_for_chunk(self, dl: PlanDownload | None, sess: int) -> PlanDownload | None:
        """The download a chunk of session ``sess`` belongs to (an implicit one when its
        PLAN_BEGIN was lost), or None when the chunk is not for a download (counted)."""
        if dl is not None and dl.session == sess:
            return dl
        refused = self._refuses_chunk(sess)
        if refused is not None:
            self.counters[refused] += 1
            return None
        # PLAN_BEGIN lost: an implicit download; PLAN_END will give count and CRC
        return self._new_download(sess, None, None)

    def _refuses_chunk(self, sess: int) -> str | None:
        """Why a chunk of session ``sess`` opens no download here (the counter), or None."""
        if self.plan_ok and sess == self.session:
            return "dup_chunk"
        if sess == 0 or self.state not in PLAN_STATES:
            return "plan_busy" if sess else "bad_chunk"
        if self.session != 0 and sess != self.session and not session_newer(sess, self.session):
            return "stale_session"
        return None

    def count_dup_chunk(self, sess: int) -> bool:
        """A chunk of session ``sess`` for a link that holds that session's plan and has no
        download: all ``_on_chunk`` would do is count it (``dup_chunk``); done, True. A
        simulated fleet asks this of each link first (the copies of a resent chunk reach
        10^4 links after their download is complete), as cheap as a counter. False: any
        other case, for ``handle``."""
        if self._dl is not None or not self.plan_ok or sess != self.session or \
                self._node is None:
            return False
        self.counters["dup_chunk"] += 1
        return True

    def open_download_for(self, sess: int) -> bool:
        """Open the implicit download that a chunk of session ``sess`` would open (its
        PLAN_BEGIN was lost), without taking the chunk: what ``_on_chunk`` does first, so that
        a simulated fleet can let the links that open the same download share its chunk state
        (``ChunkStreams``) before it hands them the chunk. False: the chunk would open none."""
        dl = self._dl
        if self._node is None or (dl is not None and dl.session == sess) or \
                self._refuses_chunk(sess) is not None:
            return False
        self._new_download(sess, None, None)
        return True

    def _f_plan_end(self, node, s, out, authentic: bool = False) -> None:
        """PLAN_END (with a key: ``authentic`` once its AUTH verified against the digest)."""
        if node != 0:
            self.counters["foreign"] += 1
            return
        sess, n, crc = s["Session"], s["Count"], s["Crc"]
        if self.plan_ok and (sess, n, crc) == (self.session, self.plan_n, self.plan_crc):
            if self.plan_end_seen:
                # a repeated PLAN_END is the host asking again: the tail answers again
                self.counters["dup_plan"] += 1
                if self.is_tail and self._ready_token() is not None:
                    self._chain_report(out, ChainKind.plan_ready)
            self.plan_end_seen = True
            return
        dl = self.dl
        if dl is None or dl.session != sess:
            if not self._plan_gate(sess, Fn.PLAN_END, out, nack=True):
                return
            dl = self._new_download(sess, n, crc)
        elif dl.n is None:
            dl.set_plan(n, crc)
            if dl.n_ch is not None and dl.next > dl.n_ch:
                dl.reset_chunks()  # chunks beyond the plan: cannot be right, start over
        elif (dl.n, dl.crc) != (n, crc):
            self.counters["plan_end_mismatch"] += 1
            self.dl = dl = self._download(sess, n, crc)
        dl.end_seen = True
        dl.authentic = dl.authentic or authentic
        self.plan_end_seen = True
        if dl.complete():
            self._finish_download(out)
        else:
            self._plan_nack(out, sess, AckReason.missing_chunk, dl.next)

    #: distinct runs a link's missing_chunk nacks name per PLAN_END while every one of them
    #: also goes twice (NACK_RUN_COPIES), each run at most RUN_MAX + 1 missing chunks
    #: (ACK.Detail, ACK.Run): 64 (7 ms of a 1 Mbit/s bus) name every gap of a 10^4-link plan
    #: (500 chunks) under 10 % loss in one round; 16 took four rounds there
    MAX_RUN_NACKS = 64
    RUN_MAX = 15
    #: times a burst of missing_chunk nacks names each run: the other links stop listening
    #: at its first nack, so a run whose nack is lost is nacked by nobody and costs another
    #: round (a PLAN_END, its AUTH and a nack for every link); twice, after the first pass
    NACK_RUN_COPIES = 2

    def _missing_runs(self, dl, limit: int) -> list[tuple[int, int]]:
        """The download's missing chunks from the first gap on, as ``(first, run)`` pairs
        (chunks first..first+run), at most ``limit`` of them."""
        buf, end = dl.buf, dl.n_ch
        if end is None:  # no count yet: only the first gap is known
            return [(dl.next, 0)]
        runs: list[tuple[int, int]] = []
        i = dl.next
        while i < end and len(runs) < limit:
            if i in buf:
                i += 1
                continue
            j = i + 1
            while j < end and j - i <= self.RUN_MAX and j not in buf:
                j += 1
            runs.append((i, j - i - 1))
            i = j
        return runs

    def _nack_missing(self, out, sess: int, dl) -> None:
        """A burst of at most MAX_RUN_NACKS * NACK_RUN_COPIES nacks: the first gap twice (it
        is what stops the other links' nacks; under losses that hit every link alike they all
        miss it too, so when the first is lost they hear the second, not the whole burst),
        then every run, then the runs again. With more runs than MAX_RUN_NACKS (a plan of
        thousands of chunks) the burst names more runs once instead of fewer twice: a run
        whose one nack is lost is named next round, which those runs need anyway (the
        rounds, each a PLAN_END every link handles, grew with the chain)."""
        budget = self.MAX_RUN_NACKS * self.NACK_RUN_COPIES
        runs = self._missing_runs(dl, budget - 1)
        if len(runs) > 1:
            burst = [runs[0], *runs]
            rest = runs[1:] * (self.NACK_RUN_COPIES - 1)
            runs = burst + rest[:budget - len(burst)]
        for first, run in runs:
            self._ack(out, Fn.PLAN_END, 0, sess, AckReason.missing_chunk, first, run)

    def _finish_download(self, out) -> None:
        dl = self.dl
        if dl is None or not dl.complete() or dl.n is None or dl.crc is None:
            return
        if not dl.crc_ok():
            self.counters["bad_crc"] += 1
            dl.reset_chunks()
            self._plan_nack(out, dl.session, AckReason.bad_crc, 0)
            return
        digest = b""
        if self.auth is not None:
            digest = dl.digest_for(dl.n) or b""
            if not dl.authentic:
                sigs, self._plan_sigs = self._plan_sigs, []
                cands = dl.end_auth + [w for v in sigs for w in self._rebuilt(v)]
                if not any(self.auth.verify(v, digest) for v in cands):
                    self.counters["plan_waits_for_auth"] += 1  # for a signed BEGIN or END
                    return
        self.plan_digest = digest
        if self.auth is not None:
            self.auth.forget_plan_frames()
        self.session = dl.session
        if self.state == State.armed:
            self._go(T.plan_held)  # a new plan needs a new start
        self.plan_ok = True
        self.plan_end_seen = dl.end_seen
        self.plan_n = dl.n
        self.plan_crc = dl.crc
        k = self._node or 0
        self.own_turn = dl.own if (k >= 2 and k - 2 < dl.n) else None
        self.dl = None
        if self.state == State.idle:
            self._go(T.plan_held)
        self.counters["plans"] += 1
        self._drive_line(out)

    def _digest_of(self, d) -> bytes | None:
        """The plan digest a PLAN_BEGIN / PLAN_END ``d`` must cover (None: not known yet)."""
        s = d.signals
        sess, n = s["Session"], s["NTurns" if d.fn == Fn.PLAN_BEGIN else "Count"]
        if self.plan_ok and (sess, n, s["Crc"]) == (self.session, self.plan_n, self.plan_crc):
            return self.plan_digest
        dl = self.dl
        if dl is None or dl.session != sess:
            return None
        return dl.digest_for(n)

    def _plan_pairs(self, pairs: list[Verified], out) -> None:
        """The candidates of one PLAN_BEGIN / PLAN_END AUTH: acted on as authentic if one
        verifies against its plan digest; kept on the download while the digest is unknown."""
        assert self.auth is not None
        verdicts: list[bool | None] = []
        waiting = []
        candidates: list[Verified] = []
        for p in pairs:
            rebuilt = self._rebuilt(p)
            if p.decoded is None and not rebuilt:
                # an AUTH before anything of its plan (a controller sends the host's queued
                # AUTH frames before its plan frames, by ID priority): kept for later
                self._plan_sigs = [*self._plan_sigs, p][-4:]
            candidates += rebuilt
        for v in candidates:
            digest = self._digest_of(v.decoded)
            if digest is None:
                waiting.append(v)
                continue
            ok = self.auth.verify(v, digest)
            if ok:
                self._FRAME_HANDLERS[v.decoded.fn](self, 0, v.decoded.signals, out, True)
                return
            verdicts.append(ok)
        dl = self.dl
        if None in verdicts or dl is None:
            return  # a duplicate or a replay of a genuine pair: nothing to do
        mine = [v for v in waiting if v.decoded.signals["Session"] == dl.session]
        if mine:
            dl.end_auth = (dl.end_auth + mine)[-4:]  # verified once every chunk is in
        elif verdicts and dl.digest_for(dl.n or 0) is not None and not dl.authentic:
            # every chunk is in, and no authenticated plan frame vouches for them: a forged
            # chunk got in first. Start over, as for a bad CRC
            self.counters["plan_digest_mismatch"] += 1
            dl.reset_chunks()
            self._plan_nack(out, dl.session, AckReason.bad_crc, 0)

    def _rebuilt(self, v: Verified) -> list[Verified]:
        """A plan AUTH without its frame: the frames the download in progress and the plan
        held imply (the host encodes them as this codec does)."""
        if v.decoded is not None:
            return [v]
        out = []
        known = []
        if self.dl is not None and self.dl.n is not None and self.dl.crc is not None:
            known.append((self.dl.session, self.dl.n, self.dl.crc))
        if self.plan_ok:
            known.append((self.session, self.plan_n, self.plan_crc))
        for sess, n, crc in known:
            arb, data, decoded = _plan_frame(self.codec, v.fn, sess, n, crc)
            out.append(Verified(arb, data, decoded, v.fv, v.tag, v.deferred, v.fn))
        return out

    #: no_epoch nacks a link sends in a row at most, then one per EPOCH_NACK_REFILL_S (a
    #: forger's AUTH frames cannot make it flood the bus; the host's resends, seconds apart,
    #: each still get theirs: a link that stopped asking would never get the epoch)
    MAX_EPOCH_NACKS = 16
    EPOCH_NACK_REFILL_S = 1.0

    def _no_epoch(self, out) -> None:
        """An AUTH came and no epoch is open (the host's open_session was lost here): tell the
        host (ACK nack no_epoch, Function AUTH; bus.secoc.SecureBus opens it again), after
        this link's slot unless another link says so first."""
        if self._epoch_nack:
            return
        now = self.now
        if now > self._epoch_nack_t:
            self._epoch_nack_credit = min(
                float(self.MAX_EPOCH_NACKS),
                self._epoch_nack_credit + (now - self._epoch_nack_t) / self.EPOCH_NACK_REFILL_S)
        self._epoch_nack_t = max(now, self._epoch_nack_t)
        if self._epoch_nack_credit < 1.0:
            self.counters["epoch_nack_held"] += 1
            return
        self._epoch_nack = True
        out.append(SetTimer(Timer.epoch_nack, self._epoch_nack_slot()))
        self._update_filters(out)

    #: links of one no_epoch slot class (node % 32) that share its first round of slots
    EPOCH_NACK_CLASS = 16
    #: rounds of 32 slots at most: the links beyond the last round share it
    EPOCH_NACK_ROUNDS = 32

    def _epoch_nack_slot(self) -> float:
        """How long this link waits before a no_epoch nack: node % 32 slots, not the plan
        nacks' slot (_nack_slot), so that in a chain of a few hundred links the others' nacks
        are heard at once by many and the host's adapter sends open_session again several
        times over the first slots (docs/firmware.md); the links of a class beyond its first
        16 wait a round of 32 slots per 16 (nodes 512..1023 the second round, ...), else at
        10^4 links the 313 of a class all nack before any hears another's. Another link's nack
        silences only the links of its round (_other_epoch_nack): the later rounds that still
        lack the epoch ask again, so the adapter still reopens every 20 ms for a while."""
        k = self._node or 0
        return self.cfg.nack_slot_s * (k % 32 + 32 * self._epoch_nack_round(k))

    @classmethod
    def _epoch_nack_round(cls, node: int | None) -> int:
        return min((node or 0) // 32 // cls.EPOCH_NACK_CLASS, cls.EPOCH_NACK_ROUNDS - 1)

    def _other_epoch_nack(self, node: int, s: dict, out) -> None:
        if s["Result"] == AckResult.nack and s["Reason"] == AckReason.no_epoch:
            if (self.auth is not None and self.auth.epoch == 0
                    and self._epoch_nack_round(node) < self._epoch_nack_round(self._node)):
                # a link of an earlier round: the open_session its nack draws may be lost here
                self.counters["epoch_nack_kept"] += 1
                return
            self._epoch_nack = False
            out.append(CancelTimer(Timer.epoch_nack))
            self._update_filters(out)
            self.counters["nack_suppressed"] += 1
        else:
            self.counters["link_traffic"] += 1

    def _epoch_nack_timer(self, out) -> None:
        if not self._epoch_nack:
            self.counters["stale_timer"] += 1
            return
        self._epoch_nack = False
        self._update_filters(out)
        if self.auth is not None and self.auth.epoch == 0:
            self._epoch_nack_credit -= 1.0
            self._ack(out, Fn.AUTH, 0, 0, AckReason.no_epoch)

    def _nack_slot(self) -> float:
        """How long this link waits before a plan nack that other links may send first: nodes
        1..31 have a slot each, the rest wait behind them in 32 slots (with thousands of
        links, node % 32 alone set hundreds nacking in node 1's slot)."""
        k = self._node or 0
        return self.cfg.nack_slot_s * (k if k < 32 else 32 + k % 32)

    def _plan_nack(self, out, sess: int, reason: AckReason, detail: int) -> None:
        """Nack a download, after this link's slot unless another link nacks our first gap."""
        slot = self._nack_slot()
        if slot <= 0:
            self.nack_pending = None
            if reason == AckReason.missing_chunk and self.dl is not None:
                self._nack_missing(out, sess, self.dl)
            else:
                self._ack(out, Fn.PLAN_END, 0, sess, reason, detail)
            return
        pend = self.nack_pending
        if pend is None:
            out.append(SetTimer(Timer.nack, slot))
        elif pend.session == sess and pend.reason == AckReason.bad_crc:
            return  # a bad CRC asks for everything again: it covers any missing chunk
        self.nack_pending = PendingNack(sess, reason, int(detail))
        self._update_filters(out)  # hear the other links' nacks until ours is sent or dropped

    def _other_nack(self, s: dict, out) -> None:
        pend = self.nack_pending
        assert pend is not None
        if s["Function"] == Fn.PLAN_END and s["Result"] == AckResult.nack and \
                s["Session"] == pend.session and s["Reason"] == pend.reason and \
                (pend.reason != AckReason.missing_chunk or
                 s["Detail"] <= pend.detail <= s["Detail"] + s["Run"]):
            # the other link names our first missing chunk: its nacks go on to name the
            # gaps after it (each round resends at least every nacking link's first gap)
            self.nack_pending = None
            out.append(CancelTimer(Timer.nack))
            self._update_filters(out)
            self.counters["nack_suppressed"] += 1
        elif s["Function"] == Fn.PLAN_END and s["Result"] == AckResult.nack and \
                s["Session"] == pend.session and s["Reason"] == pend.reason:
            # another link's nacks of this round, not naming our first gap (yet, or the one
            # that did was lost here): its burst holds the bus; wait our slot after it, so
            # that ours follow only if none of its names our gap (a link's 64 nacks take
            # 8 ms, longer than 40 slots: all those links' nacks were queued behind it)
            out.append(SetTimer(Timer.nack, self._nack_slot()))
            self.counters["nack_deferred"] += 1
        else:
            self.counters["link_traffic"] += 1

    def _nack_timer(self, out) -> None:
        pend, self.nack_pending = self.nack_pending, None
        if pend is None:
            self.counters["stale_timer"] += 1
            return
        self._update_filters(out)
        dl = self.dl
        if pend.reason == AckReason.missing_chunk:
            if dl is None or dl.session != pend.session or dl.complete():
                self.counters["nack_dropped"] += 1  # the gap filled meanwhile
                return
            self._nack_missing(out, pend.session, dl)
        else:
            self._ack(out, Fn.PLAN_END, 0, pend.session, pend.reason, 0)

    # -- folding --------------------------------------------------------------------------
    def _deadline(self, target: float) -> float:
        a = self.hw.params.actuator
        t = a.move_time(target - self.angle)
        return self.cfg.motion_factor * t + a.settle_time_s + self.cfg.motion_margin_s

    def _start_motion(self, target: float, op: Motion, out) -> None:
        if self.aim is not None:
            # a fold (the pipeline, the head's start) supersedes a station probe: no answer
            self._cancel_aim(out)
        self.op = op
        self.target = target
        out.append(SetActuatorTarget(target))
        out.append(SetTimer(Timer.motion, self._deadline(target)))
        self._go(T.move)
        self.counters["moves"] += 1

    def _start_fold(self, turn: int, seq: int, out) -> None:
        self.fold_turn = turn
        self.fold_seq = seq
        self.pending_pipeline = False
        target = 60.0 * turn
        if self.latch == Latch.engaged:
            # the pin holds the tip: already there means folded, anything else is impossible
            if abs(target - self.angle) <= self.cfg.angle_tol_deg:
                self.target = target
                self._folded(out)
            else:
                self.counters["refold_blocked"] += 1
            return
        self._start_motion(target, Motion.fold, out)

    def _f_fold_done(self, node, s, out) -> None:
        k = self._node or 0  # (only numbered links get here)
        if node == k:
            self.counters["own_id_conflict"] += 1  # someone else sends with our ID
            return
        if node != k - 1:
            self.counters["foreign"] += 1
            return
        if s.get("NoPipeline"):
            self.counters["no_pipeline"] += 1
            return
        sess = s["Session"]
        if not self.plan_ok or sess != self.session:
            self.counters["stale_session" if self.plan_ok else "no_plan_pipeline"] += 1
            return
        if self.own_turn is None:
            self.counters["beyond_plan"] += 1
            return
        st = self.state
        if st in (State.holding_plan, State.armed):
            self._start_fold(self.own_turn, 0, out)
        elif st == State.folded and self.folded_session != self.session:
            if self.latch == Latch.engaged and abs(60.0 * self.own_turn - self.angle) > \
                    self.cfg.angle_tol_deg:
                self.counters["refold_blocked"] += 1
                return
            self._start_fold(self.own_turn, 0, out)
        elif st in MOTION and self.op in _PROBING:
            self.pending_pipeline = True
        else:
            self.counters["dup_fold_done"] += 1

    # -- direct commands (FOLD_CMD, PROBE_CMD) --------------------------------------------
    def _cmd_session(self, sess: int, fn, seq, out) -> bool:
        """Session check of a direct command; a link without a session adopts it."""
        if self.session == 0:
            if sess == 0:
                self._ack(out, fn, seq, sess, AckReason.bad_session)
                return False
            self.session = sess
            return True
        if sess == self.session:
            return True
        self._ack(out, fn, seq, sess, AckReason.bad_session if session_newer(sess, self.session)
                  else AckReason.stale_session)
        return False

    def _cmd_dup(self, fn, sess, seq, out) -> bool:
        last = self.last_cmd.get(fn)
        if last is None or last.session != sess or last.seq != seq:
            return False
        self.counters["dup_cmd"] += 1
        out.append(last.ack)
        if last.done is not None:
            out.append(last.done)
        return True

    def _busy_reason(self) -> AckReason | None:
        if self.state == State.fault:
            return AckReason.fault
        if self.state == State.estopped:
            return AckReason.estopped
        return None

    def _cmd_accepted(self, fn, node, s, out, *, turn_checked: bool = True) -> bool:
        """The checks every direct command (FOLD_CMD, PROBE_CMD) starts with: addressed to this
        node, not a repeat (a repeat is answered as before), not in fault / ESTOP, a valid turn.
        False when the command has been answered (or ignored) already."""
        if node != self._node:
            self.counters["foreign"] += 1
            return False
        sess, seq = s["Session"], s["Seq"]
        if self._cmd_dup(fn, sess, seq, out):
            return False
        r = self._busy_reason()
        if r is not None:
            self._ack(out, fn, seq, sess, r)
            return False
        if turn_checked and not -2 <= s["Turn"] <= 2:
            self._ack(out, fn, seq, sess, AckReason.bad_value)
            return False
        return True

    def _accept_cmd(self, fn: Fn, sess: int, seq: int, out) -> None:
        """Ack a direct command of the session held and remember it (repeats: the same)."""
        ack = self._ack(out, fn, seq, self.session)
        self.last_cmd[fn] = CommandRecord(sess, seq, ack)

    def _f_fold_cmd(self, node, s, out) -> None:
        fn = Fn.FOLD_CMD
        if not self._cmd_accepted(fn, node, s, out):
            return
        sess, seq, turn = s["Session"], s["Seq"], s["Turn"]
        st = self.state
        if st in ACTIVE or self.aim is not None:
            if self.op is Motion.fold and turn == self.fold_turn and sess == self.session:
                self.fold_seq = seq  # host took over a pipelined fold in progress
                self._accept_cmd(fn, sess, seq, out)
            else:
                self._ack(out, fn, seq, sess, AckReason.busy)
            return
        if st not in PLAN_STATES:
            self._ack(out, fn, seq, sess, AckReason.bad_state)
            return
        if not self._cmd_session(sess, fn, seq, out):
            return
        if st == State.folded and self.folded_turn == turn and \
                self.folded_session == self.session:
            self._accept_cmd(fn, sess, seq, out)
            done = self._fold_done_frame(seq)
            out.append(done)
            self.last_cmd[fn].done = done
            return
        if self.latch == Latch.engaged and abs(60.0 * turn - self.angle) > self.cfg.angle_tol_deg:
            self._ack(out, fn, seq, sess, AckReason.bad_state)  # the latch holds the tip
            return
        if self.plan_ok and self.own_turn is not None and turn != self.own_turn:
            self.counters["cmd_overrides_plan"] += 1
        self._accept_cmd(fn, sess, seq, out)
        self._start_fold(turn, seq, out)

    def _fold_done_frame(self, seq: int) -> SendFrame:
        return self._send([], "FOLD_DONE", Session=self.session, Latch=int(self.latch),
                          Contact=int(self.contact), Boundary=int(self.boundary),
                          Angle=_angle_sig(self.angle), Seq=seq,
                          Turn=self.folded_turn if self.folded_turn is not None else 0)

    def _folded(self, out) -> None:
        self.folded_turn = self.fold_turn
        self.folded_session = self.session
        self._go(T.folded)
        done = self._fold_done_frame(self.fold_seq)
        out.append(done)
        self.counters["folds"] += 1
        last = self.last_cmd.get(Fn.FOLD_CMD)
        if self.fold_seq and last is not None and last.seq == self.fold_seq:
            last.done = done

    # -- probing --------------------------------------------------------------------------
    def _f_probe_cmd(self, node, s, out) -> None:
        aim = bool(int(s.get("Flags", 0)) & FLAG_PROBE_AIM)
        fn = Fn.PROBE_CMD
        if not self._cmd_accepted(fn, node, s, out, turn_checked=not aim):
            return
        sess, seq, st = s["Session"], s["Seq"], self.state
        if st in ACTIVE or self.aim is not None:
            self._ack(out, fn, seq, sess, AckReason.busy)
            return
        if st not in PLAN_STATES or self.latch == Latch.engaged:
            self._ack(out, fn, seq, sess, AckReason.bad_state)
            return
        if not self._cmd_session(sess, fn, seq, out):
            return
        self._accept_cmd(fn, sess, seq, out)
        if aim:
            self._start_aim(seq, int(s["Turn"]), float(s["Aim"]), float(s["Station"]),
                            bool(int(s["Flags"]) & FLAG_PROBE_HOLD), out)
            return
        self.probe = ProbeSwing(seq, s["Turn"], bool(s["Flags"] & FLAG_PROBE_RETURN),
                                self.angle, st)
        self._start_motion(60.0 * s["Turn"], Motion.probe, out)

    def _probe_result(self, out, seq: int, turn: int, outcome: ProbeOutcome, boundary: bool,
                      angle: float, contact: bool) -> None:
        f = self._send(out, "PROBE_RESULT", Session=self.session, Outcome=int(outcome),
                       Contact=int(contact), Boundary=int(boundary), Angle=angle, Turn=turn,
                       Seq=seq)
        last = self.last_cmd.get(Fn.PROBE_CMD)
        if last is not None and last.seq == seq:
            last.done = f

    def _swing_result(self, out, outcome: ProbeOutcome) -> None:
        p = self.probe
        assert p is not None
        self._probe_result(out, p.seq, p.turn, outcome, self.boundary, _angle_sig(self.angle),
                           self.contact)

    def _end_probe(self, out) -> None:
        prev = self.probe.prev_state if self.probe else self._rest_state()
        self.probe = None
        self.op = None
        if prev not in REST_STATES:
            prev = self._rest_state()
        if prev in (State.holding_plan, State.armed) and not self.plan_ok:
            prev = State.idle
        self._go(T.probe_done, prev)
        if self.pending_pipeline and self.plan_ok and self.own_turn is not None and \
                prev in (State.holding_plan, State.armed):
            self._start_fold(self.own_turn, 0, out)
        self.pending_pipeline = False

    def _start_aim(self, seq: int, turn: int, aim: float, station: float, hold: bool,
                   out) -> None:
        """A station probe: the swing out to ``aim`` and back, then the strip's reading; with
        ``hold`` the swing out only: the link stays at ``aim``, lifted above the folded layer
        (``SwingAbove``), and its next probe or fold starts from there; it reads the strip on
        arrival (``SensorParams``: the station over the point, the encoder at the aim; the
        settle window is a fold's, before its latch)."""
        params = self.hw.params
        a = params.actuator
        swing = a.move_time(abs(aim - self.angle))
        self.aim = AimProbe(seq, turn, aim, station)
        self.counters["station_probes"] += 1
        if hold:
            lim = a.range_deg
            self.angle = min(max(aim, -lim), lim)  # where the joint is from now on
            out.append(SwingAbove(self.angle))
            self.counters["station_probes_held"] += 1
        out.append(SetTimer(Timer.probe_aim, swing + params.sensor.read_time_s if hold
                            else 2 * swing + a.settle_time_s))

    def _cancel_aim(self, out) -> None:
        out.append(CancelTimer(Timer.probe_aim))
        self.aim = None
        self.counters["probe_cancelled"] += 1

    def _aim_timer(self, out) -> None:
        p = self.aim
        if p is None or p.reading:
            self.counters["stale_timer"] += 1
            return
        p.reading = True
        out.append(ReadBoundaryAt(p.aim_deg, p.station))

    def _on_boundary_read(self, ev: BoundaryRead, out) -> None:
        p = self.aim
        if p is None or not p.reading:
            self.counters["late_hw_event"] += 1
            return
        self.aim = None
        self._probe_result(out, p.seq, p.turn, ProbeOutcome.ok, bool(ev.inside),
                           max(-180.0, min(180.0, round(p.aim_deg, 2))), False)

    # -- status ---------------------------------------------------------------------------
    def _f_status_req(self, node, s, out) -> None:
        if node != 0 and node != self._node:
            self.counters["foreign"] += 1
            return
        self._status(out, s["Seq"])

    def _status(self, out, seq: int) -> None:
        # the session held: after a reboot, an estopped link holds the stop's (its recovery
        # is a clear_fault of that session, docs/security.md)
        held = self.session or (self.estop_session if self.estop_latched else 0)
        self._send(out, "STATUS", State=int(self.state), Session=held,
                   Angle=_angle_sig(self.angle), Latch=int(self.latch),
                   Contact=int(self.contact), Boundary=int(self.boundary),
                   PlanOk=int(self.plan_ok), Turn=self.own_turn or 0, Seq=seq,
                   FaultCode=int(self.fault_code))

    _FRAME_HANDLERS: ClassVar[dict] = {
        Fn.ESTOP: _f_estop, Fn.NMT: _f_nmt, Fn.FOLD_CMD: _f_fold_cmd,
        Fn.PROBE_CMD: _f_probe_cmd, Fn.FOLD_DONE: _f_fold_done,
        Fn.STATUS_REQ: _f_status_req, Fn.PLAN_BEGIN: _f_plan_begin, Fn.PLAN_END: _f_plan_end,
    }

    # ------------------------------------------------------------------------------------
    # hardware events and timers
    # ------------------------------------------------------------------------------------
    def _fault(self, code: FaultCode, out, detail: int = 0) -> None:
        out.append(HoldActuator())
        out.append(CancelTimer(Timer.motion))
        out.append(CancelTimer(Timer.latch))
        if self.probe is not None:
            self._swing_result(out, ProbeOutcome.fault)
            self.probe = None
        if self.aim is not None:
            p = self.aim
            self._probe_result(out, p.seq, p.turn, ProbeOutcome.fault, self.boundary,
                               _angle_sig(self.angle), self.contact)
            self._cancel_aim(out)
        self.resume_state = self.state
        self.op = None
        self.pending_pipeline = False
        self.fault_code = code
        self._go(T.fault)
        self.counters["fault_" + FaultCode(code).name] += 1
        self._send(out, "EMCY", FaultCode=int(code), Session=self.session, State=int(self.state),
                   Detail=max(0, min(0xFFFF, int(detail))), Angle=_angle_sig(self.angle))

    def _on_arrived(self, ev: ActuatorArrived, out) -> None:
        self.angle = ev.angle_deg
        if self.state == State.moving:
            self._go(T.arrived)
        else:
            self.counters["late_hw_event"] += 1

    def _on_settled(self, ev: ActuatorSettled, out) -> None:
        angle = self.angle = ev.angle_deg
        if self.state not in MOTION:
            self.counters["late_hw_event"] += 1
            return
        out.append(CancelTimer(Timer.motion))
        if abs(angle - self.target) > self.cfg.angle_tol_deg:
            self._fault(FaultCode.encoder, out, int(abs(angle - self.target) * 100))
            return
        op = self.op
        if op is Motion.fold:
            self.op = None
            if self.contact and self.latch != Latch.engaged:
                self.latch = Latch.engaging
                out.append(EngageLatch())
                out.append(SetTimer(Timer.latch, self.cfg.latch_deadline_s))
                self._go(T.latching)
            else:
                self._folded(out)
        elif op is Motion.probe:
            self._swing_result(out, ProbeOutcome.ok)
            p = self.probe
            assert p is not None
            if p.back and abs(p.prev_angle - angle) > 1e-9:
                self._start_motion(p.prev_angle, Motion.probe_return, out)
            else:
                self._end_probe(out)
        else:  # Motion.probe_return (a motion always has its Motion: check())
            self._end_probe(out)

    def _on_stalled(self, ev: ActuatorStalled, out) -> None:
        self.angle = ev.angle_deg
        if self.state in MOTION:
            if self.op in _PROBING and self.probe is not None:
                # the candidate is blocked (structure in the way): an answer, not a fault
                out.append(HoldActuator())
                out.append(CancelTimer(Timer.motion))
                self._swing_result(out, ProbeOutcome.blocked)
                self._end_probe(out)
                return
            self._fault(FaultCode.stall, out)
        elif self.state in (State.fault, State.estopped):
            self.counters["late_hw_event"] += 1
        else:
            self.counters["stall_at_rest"] += 1

    def _on_contact(self, ev: LatchContact, out) -> None:
        self.contact = bool(ev.contact)

    def _on_latch(self, ev: LatchEngaged, out) -> None:
        if ev.engaged:
            self.latch = Latch.engaged
            if self.state == State.latching:
                out.append(CancelTimer(Timer.latch))
                self._folded(out)
            return
        was = self.latch
        self.latch = Latch.open
        if self.expect_release:
            self.expect_release = False
            return
        if was == Latch.engaged and self.state in (State.folded, State.holding_plan,
                                                   State.armed, State.idle):
            self._fault(FaultCode.latch_lost, out)

    def _on_boundary(self, ev: BoundaryChanged, out) -> None:
        self.boundary = bool(ev.inside)
        if self._node is None:
            return
        if self.state == State.moving and (self.op in _PROBING or
                                           self.cfg.boundary_events_on_fold):
            self.boundary_count = (self.boundary_count + 1) & 0xFF
            self._send(out, "BOUNDARY_EVENT", Session=self.session, Edge=int(self.boundary),
                       Angle=_angle_sig(ev.angle_deg), Count=self.boundary_count)

    def _on_timer_event(self, ev: TimerExpired, out) -> None:
        if ev.now:
            self.now = ev.now
        h = self._TIMER_HANDLERS.get(ev.name)
        if h is None:
            self.counters["unknown_timer"] += 1
        else:
            h(self, out)

    def _hb_timer(self, out) -> None:
        period = self._hb_period()
        if self._node is None or period <= 0:
            self.counters["stale_timer"] += 1
            return
        self._send(out, "HEARTBEAT", State=int(self.state), Session=self.session,
                   Uptime=max(0, min(0xFFFFFF, int(self.now - self.boot_time))),
                   TxErrors=0, RxErrors=0, BadFrames=min(255, self.counters["bad_frames"]))
        out.append(SetTimer(Timer.hb, period))

    def _motion_timer(self, out) -> None:
        if self.state in MOTION:
            if self.probe is not None:
                self._swing_result(out, ProbeOutcome.timeout)
                self.probe = None
            self._fault(FaultCode.deadline, out)
        else:
            self.counters["stale_timer"] += 1

    def _latch_timer(self, out) -> None:
        if self.state == State.latching:
            self.latch = Latch.failed
            self._fault(FaultCode.latch_timeout, out, int(self.cfg.latch_deadline_s * 1000))
        else:
            self.counters["stale_timer"] += 1

    _TIMER_HANDLERS: ClassVar[dict] = {
        Timer.hb: _hb_timer, Timer.nack: _nack_timer, Timer.motion: _motion_timer,
        Timer.latch: _latch_timer, Timer.probe_aim: _aim_timer,
        Timer.epoch_nack: _epoch_nack_timer,
    }

    _EVENT_HANDLERS: ClassVar[dict] = {
        FrameReceived: _on_frame, TimerExpired: _on_timer_event, ActuatorArrived: _on_arrived,
        ActuatorSettled: _on_settled, ActuatorStalled: _on_stalled, LatchContact: _on_contact,
        LatchEngaged: _on_latch, BoundaryChanged: _on_boundary, BoundaryRead: _on_boundary_read,
        ChainLineIn: _on_chain_in, PowerOn: _boot, Reboot: _boot,
    }

    # ------------------------------------------------------------------------------------
    # introspection (tests, fleet)
    # ------------------------------------------------------------------------------------
    def check(self) -> None:
        """Raise AssertionError if the internal state is inconsistent."""
        st = self.state
        assert isinstance(st, State)
        if st in (State.holding_plan, State.armed):
            assert self.plan_ok
        if st in MOTION:
            assert isinstance(self.op, Motion), (st, self.op)
        if self.op in _PROBING:
            assert self.probe is not None
        if self.aim is not None:
            assert st in PLAN_STATES, st
        if self.plan_ok:
            assert 1 <= self.session <= 15
        if st not in (State.boot, State.wait_node, State.estopped):
            assert self._node is not None and 1 <= self._node <= MAX_NODE
        assert 0 <= self.session <= 15
        if st == State.fault:
            assert self.fault_code != FaultCode.none

    def __repr__(self) -> str:
        return (f"Firmware(node={self._node}, state={self.state.name}, session={self.session}, "
                f"plan_ok={self.plan_ok}, turn={self.own_turn})")

"""The firmware's states, the transitions between them, and its sub-states (sans-IO data).

The state a link reports (STATUS, HEARTBEAT, BOOTUP, EMCY) is :class:`bus.protocol.State`.
:data:`TRANSITIONS` is the table of every move between states: ``(state, trigger)`` -> the
states it may lead to. The firmware changes state only through :func:`next_state`, which
raises :class:`InvalidTransition` for a move the table does not list (a firmware bug, never an
answer to a frame), so the table is the firmware's, not a description of it.
``docs/firmware.md`` shows it as a table and a diagram, :func:`table_markdown` and
:func:`mermaid` (a test keeps the page and the code equal).

What a state alone does not say is a sub-state: which motion runs (:class:`Motion`), the probe
swing and the station probe in progress (:class:`ProbeSwing`, :class:`AimProbe`), the last
direct command of each kind (:class:`CommandRecord`), a plan nack waiting for its slot
(:class:`PendingNack`), the heartbeat mode (:class:`Heartbeat`), the named timers
(:class:`Timer`).
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum, StrEnum

from bus.protocol import AckReason, State

from .events import SendFrame

__all__ = ["ACTIVE", "MOTION", "PLAN_STATES", "RENUMBER_STATES", "REST_STATES", "TRANSITIONS",
           "AimProbe", "CommandRecord", "Heartbeat", "InvalidTransition", "Motion",
           "PendingNack", "ProbeSwing", "Timer", "Trigger", "mermaid", "next_state",
           "table_markdown"]

S = State

ACTIVE = frozenset({S.moving, S.settling, S.latching})
MOTION = frozenset({S.moving, S.settling})
#: states at rest with a number: where a plan download, a command or a probe is accepted
PLAN_STATES = frozenset({S.idle, S.holding_plan, S.armed, S.folded})
REST_STATES = PLAN_STATES
#: states where the node number may change (enumeration)
RENUMBER_STATES = frozenset({S.wait_node, S.idle, S.holding_plan})


class Trigger(Enum):
    """Why the state changes (the second key of :data:`TRANSITIONS`)."""

    power_on = "power_on"        # PowerOn / Reboot (NMT reset reboots through RequestReboot)
    unnumbered = "unnumbered"    # booted without a number on the chain line
    numbered = "numbered"        # a number: at boot, from the chain line or NMT enumerate
    renumbered = "renumbered"    # another number while holding a plan: the plan is dropped
    plan_held = "plan_held"      # a download complete with a good CRC
    plan_dropped = "plan_dropped"  # NMT drop_plan
    start = "start"              # NMT start of the plan's session
    stop = "stop"                # NMT stop
    move = "move"                # a fold or probe motion starts
    arrived = "arrived"          # ActuatorArrived
    latching = "latching"        # settled with a tip contact: the latch engages
    folded = "folded"            # settled (and latched): FOLD_DONE
    probe_done = "probe_done"    # a probe swing is over: back where it started
    fault = "fault"              # stall, deadline, off target, latch timeout, latch lost
    estop = "estop"              # ESTOP
    cleared = "cleared"          # NMT clear_fault


T = Trigger
_ALL = frozenset(S) - {S.boot}   # a state in which events are handled (boot lasts one event)
_REST = PLAN_STATES

#: (from states, trigger, to states, what happens): the rows of the table
ROWS: tuple[tuple[frozenset[State], Trigger, frozenset[State], str], ...] = tuple(
    (frozenset(a), t, frozenset(b), why) for a, t, b, why in (
        (frozenset(S), T.power_on, {S.boot}, "PowerOn / Reboot"),
        ({S.boot}, T.unnumbered, {S.wait_node}, "no number on the chain line"),
        ({S.boot, S.wait_node}, T.numbered, {S.idle}, "a number (BOOTUP / CHAIN_REPORT)"),
        ({S.holding_plan}, T.renumbered, {S.idle}, "another number, plan dropped"),
        ({S.idle, S.armed}, T.plan_held, {S.holding_plan}, "download complete, CRC ok"),
        ({S.holding_plan, S.armed}, T.plan_dropped, {S.idle}, "NMT drop_plan"),
        ({S.holding_plan, S.folded}, T.start, {S.armed}, "NMT start of the plan's session"),
        ({S.armed}, T.stop, {S.holding_plan}, "NMT stop"),
        (ACTIVE, T.stop, {S.holding_plan, S.idle}, "NMT stop (HoldActuator)"),
        (_REST, T.move, {S.moving}, "FOLD_DONE of k-1 / FOLD_CMD / PROBE_CMD / head start"),
        (MOTION, T.move, {S.moving}, "probe settled, swing back"),
        ({S.moving}, T.arrived, {S.settling}, "ActuatorArrived"),
        (MOTION, T.latching, {S.latching}, "settled on a contact (EngageLatch)"),
        (ACTIVE, T.folded, {S.folded}, "settled / LatchEngaged (FOLD_DONE)"),
        (_REST, T.folded, {S.folded}, "latched already in place (FOLD_DONE)"),
        (MOTION, T.probe_done, _REST, "PROBE_RESULT, back to where it started"),
        (ACTIVE | _REST, T.fault, {S.fault}, "stall / deadline / off target / latch (EMCY)"),
        (_ALL - {S.estopped}, T.estop, {S.estopped}, "ESTOP (HoldActuator)"),
        ({S.fault, S.estopped}, T.cleared, {S.idle, S.holding_plan, S.folded},
         "NMT clear_fault: back to rest, folded if it was"),
    ))


def _expand(rows: Iterable) -> dict[tuple[State, Trigger], frozenset[State]]:
    table: dict[tuple[State, Trigger], frozenset[State]] = {}
    for froms, trig, tos, _why in rows:
        for a in froms:
            table[a, trig] = table.get((a, trig), frozenset()) | tos
    return table


#: ``(state, trigger)`` -> the states that trigger may lead to from there
TRANSITIONS: dict[tuple[State, Trigger], frozenset[State]] = _expand(ROWS)


class InvalidTransition(RuntimeError):
    """The firmware asked for a move :data:`TRANSITIONS` does not list (a bug)."""


def next_state(state: State, trigger: Trigger, to: State | None = None) -> State:
    """The state ``trigger`` leads to from ``state`` (``to`` chooses among several)."""
    allowed = TRANSITIONS.get((state, trigger))
    if allowed is None:
        raise InvalidTransition(f"{trigger.name} in state {state.name}")
    if to is None:
        if len(allowed) != 1:
            raise InvalidTransition(f"{trigger.name} in state {state.name}: which of "
                                    f"{sorted(s.name for s in allowed)}?")
        (to,) = allowed
    elif to not in allowed:
        raise InvalidTransition(f"{trigger.name} from {state.name} to {to.name}")
    return to


def _names(states: frozenset[State]) -> list[str]:
    order = list(S)
    return [s.name for s in sorted(states, key=order.index)]


def table_markdown() -> str:
    """:data:`ROWS` as the markdown table of docs/firmware.md."""
    lines = ["| from | trigger | to | what happens |", "|---|---|---|---|"]
    for froms, trig, tos, why in ROWS:
        a = "any" if froms == frozenset(S) else ", ".join(_names(froms))
        lines.append(f"| {a} | `{trig.name}` | {', '.join(_names(tos))} | {why} |")
    return "\n".join(lines)


def mermaid() -> str:
    """The table as the ``stateDiagram-v2`` of docs/firmware.md, one arrow per pair of states
    (``power_on``, from every state to boot, is left out of the picture)."""
    lines = ["stateDiagram-v2", "    [*] --> boot"]
    for froms, trig, tos, _why in ROWS:
        if trig is T.power_on:
            continue
        for a in _names(froms):
            for b in _names(tos):
                lines.append(f"    {a} --> {b}: {trig.name}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Sub-states
# --------------------------------------------------------------------------------------------
class Motion(Enum):
    """What a motion (states moving, settling) is for."""

    fold = "fold"
    probe = "probe"                # PROBE_CMD swing to a candidate turn
    probe_return = "probe_return"  # the swing back to where the probe started


class Heartbeat(Enum):
    """Which heartbeat period runs: none (no number yet), the active or the idle one."""

    off = "off"
    idle = "idle"
    active = "active"


class Timer(StrEnum):
    """The firmware's named timers (``SetTimer`` / ``CancelTimer`` / ``TimerExpired``)."""

    hb = "hb"                # heartbeat period
    motion = "motion"        # motion deadline
    latch = "latch"          # latch deadline
    nack = "nack"            # a plan nack's slot
    probe_aim = "probe_aim"  # a station probe's swing out and back
    epoch_nack = "epoch_nack"  # a no_epoch nack's slot


@dataclass(slots=True)
class CommandRecord:
    """The last direct command of one kind (FOLD_CMD, PROBE_CMD) and what it was answered:
    a repeat of (session, seq) gets the same frames again, never a second motion."""

    session: int
    seq: int
    ack: SendFrame
    done: SendFrame | None = None   # its FOLD_DONE / PROBE_RESULT, once sent


@dataclass(frozen=True, slots=True)
class ProbeSwing:
    """A PROBE_CMD swing in progress (states moving / settling with a probe motion)."""

    seq: int
    turn: int
    back: bool               # swing back to ``prev_angle`` after sensing (Flags.return)
    prev_angle: float
    prev_state: State


@dataclass(slots=True)
class AimProbe:
    """A station probe in progress (PROBE_CMD Flags.aim): the free link swings to ``aim_deg``,
    reads its sensor strip at ``station`` and swings back (or, ``Flags.hold``, stays there);
    the state stays the rest state."""

    seq: int
    turn: int
    aim_deg: float
    station: float
    reading: bool = False    # ReadBoundaryAt sent, waiting for BoundaryRead


@dataclass(frozen=True, slots=True)
class PendingNack:
    """A plan nack waiting for this link's slot (dropped if another link sends it first)."""

    session: int
    reason: AckReason
    detail: int

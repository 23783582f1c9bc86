"""Events into and actions out of the link firmware state machine (sans-IO).

The firmware (:mod:`link_firmware.firmware`) is a pure function of its state and one event:
``Firmware.handle(event) -> list[Action]``. The hardware layer (:mod:`link_firmware.hardware`)
produces the hardware events below; the shell (:mod:`link_firmware.shell`) turns frames and timer
expiries into events and executes the actions. Every input is an event: nothing reaches the
firmware any other way.

Nothing here knows about asyncio, the bus or the world.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

from link_spec import LinkParams

if TYPE_CHECKING:  # pragma: no cover
    from bus.codec import Decoded
    from bus.frame import Frame


class ReadyToken(NamedTuple):
    """The plan-ready token of the chain line: the plan held, as ``(session, crc)``."""

    session: int
    crc: int


# --------------------------------------------------------------------------------------------
# Chain line value
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class LineValue:
    """What a link drives on its chain-line output (its successor's chain-line input).

    ``number``: the node number offered to the successor (enumeration: link ``k`` passes ``k+1``).
    ``ready``: the plan-ready AND-chain token, ``(session, crc)`` of the plan that this link and
    every link before it hold, or ``None`` when the chain so far is not ready.
    ``round``: the enumeration round (1..255, 0 = none yet). The head starts a new round at each
    authenticated NMT enumerate it accepts; every link passes on the round of the value it took
    its number from, so a new round cascades to the tail (which then reports the count) whether
    or not the other links heard the NMT. A re-drive of an old round confirms nothing.
    The base (the spool) drives the head link's input with ``LineValue(1)``.
    """

    number: int
    ready: ReadyToken | tuple[int, int] | None = None
    round: int = 0


# --------------------------------------------------------------------------------------------
# Hardware snapshot (what a link reads from its own hardware at power-on / reboot)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class HardwareState:
    encoder_deg: float = 0.0
    latch_engaged: bool = False
    latch_contact: bool = False
    boundary: bool = False
    chain_in: LineValue | None = None
    is_head: bool = False      # the chain-line input comes from the base (this is node 1)
    is_tail: bool = False      # nothing is connected to the chain-line output
    #: the module's physical parameters (its data sheet, kept in its non-volatile memory): the
    #: firmware's deadlines and probe swings are timed with these
    params: LinkParams = field(default_factory=LinkParams)


# --------------------------------------------------------------------------------------------
# Events
# --------------------------------------------------------------------------------------------
class Event:
    __slots__ = ()


@dataclass(frozen=True, slots=True)
class PowerOn(Event):
    """Cold power-on. ``now`` is the loop time (for uptime)."""

    hw: HardwareState = field(default_factory=HardwareState)
    now: float = 0.0
    reason: int = 0  # bus.protocol.BootReason


@dataclass(frozen=True, slots=True)
class Reboot(PowerOn):
    """A reboot (reset command, watchdog, brownout) of a link whose hardware kept its state."""


@dataclass(frozen=True, slots=True)
class FrameReceived(Event):
    arbitration_id: int
    data: bytes
    timestamp: float = 0.0
    frame: Frame | None = None      # optional: the bus.Frame (shares its decode cache)
    decoded: Decoded | None = None  # optional: already decoded (one decode for many links)


class ChunkReceived(NamedTuple):
    """A PLAN_CHUNK frame that the shell recognised by its ID, undecoded: ``chunk`` is the
    chunk index (the ID's low 16 bits), ``data`` its 8 bytes. The same as a
    ``FrameReceived`` of it, without the generic decode: 10^4 links hear every chunk, so it is
    a named tuple (built 3x faster than a frozen dataclass), not an ``Event`` subclass."""

    chunk: int
    data: bytes


@dataclass(frozen=True, slots=True)
class TimerExpired(Event):
    name: str
    now: float = 0.0


@dataclass(frozen=True, slots=True)
class ActuatorArrived(Event):
    angle_deg: float


@dataclass(frozen=True, slots=True)
class ActuatorSettled(Event):
    angle_deg: float


@dataclass(frozen=True, slots=True)
class ActuatorStalled(Event):
    angle_deg: float


@dataclass(frozen=True, slots=True)
class LatchContact(Event):
    contact: bool


@dataclass(frozen=True, slots=True)
class LatchEngaged(Event):
    engaged: bool


@dataclass(frozen=True, slots=True)
class BoundaryChanged(Event):
    inside: bool
    angle_deg: float = 0.0


@dataclass(frozen=True, slots=True)
class BoundaryRead(Event):
    """The answer to ``ReadBoundaryAt``: the sensor strip reads the target region or not."""

    inside: bool


@dataclass(frozen=True, slots=True)
class ChainLineIn(Event):
    value: LineValue | None


# --------------------------------------------------------------------------------------------
# Actions
# --------------------------------------------------------------------------------------------
class Action:
    __slots__ = ()


@dataclass(frozen=True, slots=True)
class SendFrame(Action):
    arbitration_id: int
    data: bytes


@dataclass(frozen=True, slots=True)
class SetTimer(Action):
    """(Re)arm timer ``name`` to expire ``after`` seconds from now (replaces a pending one)."""

    name: str
    after: float


@dataclass(frozen=True, slots=True)
class CancelTimer(Action):
    name: str


@dataclass(frozen=True, slots=True)
class SetActuatorTarget(Action):
    angle_deg: float


@dataclass(frozen=True, slots=True)
class HoldActuator(Action):
    """Brake: the joint stops and holds where it is now."""


@dataclass(frozen=True, slots=True)
class EngageLatch(Action):
    pass


@dataclass(frozen=True, slots=True)
class ReleaseLatch(Action):
    pass


@dataclass(frozen=True, slots=True)
class SwingAbove(Action):
    """Swing the free link, lifted above the folded layer (it touches nothing of the
    structure), to ``angle_deg`` and hold it there: a station probe that stays at its aim.
    The firmware times the swing; the next ``SetActuatorTarget`` starts from this angle."""

    angle_deg: float


@dataclass(frozen=True, slots=True)
class ReadBoundaryAt(Action):
    """Read the boundary sensor strip at ``station`` (link lengths from the hinge) with the
    joint at ``aim_deg``; the hardware answers with ``BoundaryRead``."""

    aim_deg: float
    station: float


@dataclass(frozen=True, slots=True)
class SetChainLineOut(Action):
    value: LineValue | None


@dataclass(frozen=True, slots=True)
class SetAcceptanceFilters(Action):
    """Program the CAN controller's acceptance filters: ``((can_id, mask), ...)``."""

    filters: tuple


@dataclass(frozen=True, slots=True)
class RequestReboot(Action):
    """NMT reset: the shell reboots the link (hardware holds; a Reboot event follows)."""

    reason: int = 1  # BootReason.reset_cmd


HARDWARE_EVENTS = (ActuatorArrived, ActuatorSettled, ActuatorStalled, LatchContact, LatchEngaged,
                   BoundaryChanged, BoundaryRead, ChainLineIn)

"""Events into and actions out of the link firmware state machine (sans-IO).

The firmware (:mod:`link_firmware.firmware`) is a pure function of its state and one event:
``Firmware.handle(event) -> list[Action]``. The hardware layer (:mod:`link_firmware.hardware`)
produces the hardware events below; the shell (:mod:`link_firmware.shell`) and the fleet
(:mod:`link_firmware.fleet`) turn frames and timer expiries into events and execute the actions.

Nothing here knows about asyncio, the bus or the world.
"""
from __future__ import annotations

from dataclasses import dataclass, field


# --------------------------------------------------------------------------------------------
# Chain line value
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class LineValue:
    """What a link drives on its chain-line output (its successor's chain-line input).

    ``number``: the node number offered to the successor (enumeration: link ``k`` passes ``k+1``).
    ``ready``: the plan-ready AND-chain token, ``(session, crc)`` of the plan that this link and
    every link before it hold, or ``None`` when the chain so far is not ready.
    The base (the spool) drives the head link's input with ``LineValue(1)``.
    """

    number: int
    ready: tuple[int, int] | None = None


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
    max_speed_dps: float = 180.0
    accel_dps2: float = 720.0
    settle_time_s: float = 0.050
    latch_engage_s: float = 0.080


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
    frame: object = None  # optional bus.Frame (shares its decode cache); not compared
    decoded: object = None  # optional pre-decoded bus.Decoded (fleet decodes once for all links)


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
                   BoundaryChanged, ChainLineIn)

"""Hardware layer of a link module: what its firmware can command and read (interfaces only).

A link module carries (``docs/hardware.md`` has the parameters and why they are realistic):

* a revolute **actuator** on joint ``k-1`` (node ``k``) with a trapezoidal velocity profile
  (max speed, acceleration), a settle tolerance and time, an absolute encoder and stall detection;
* a **latch** at its tip (engage, release, a contact sensor, an engaged sensor);
* a **boundary sensor** at its tip (is the tip over the target region?), a strip along the link
  that can also be read at any station (:meth:`BoundarySensor.read_at`, docs/online.md);
* the **chain line**: a daisy-chained neighbour line (input from the predecessor, output to the
  successor) used for enumeration and for the plan-ready AND-chain.

Hardware reports changes through a ``notify(event)`` callable with the events of
:mod:`link_firmware.events`; the shell (:mod:`link_firmware.shell`) turns the firmware's actions
into the calls below. The physical parameters are :mod:`link_spec`'s, the same the host plans
with. The simulated implementations, and the world they read, are :mod:`link_firmware.sim`
(the firmware never imports it).
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

from link_spec import ActuatorParams, LatchParams

from .events import Event, HardwareState, LineValue

__all__ = ["Actuator", "BoundarySensor", "ChainLine", "Handle", "Latch", "LinkHardware",
           "Notify", "Scheduler"]

Notify = Callable[[Event], None]


@runtime_checkable
class Handle(Protocol):
    def cancel(self) -> None: ...


@runtime_checkable
class Scheduler(Protocol):
    """The subset of an asyncio event loop the shell and the hardware need."""

    def time(self) -> float: ...

    def call_at(self, when: float, callback: Callable[..., Any], *args: Any) -> Handle: ...


class Actuator(Protocol):
    params: ActuatorParams

    def set_target(self, angle_deg: float) -> None:
        """Start a trapezoidal move to ``angle_deg`` (ActuatorArrived, then ActuatorSettled;
        ActuatorStalled if it cannot get there)."""

    def hold(self) -> None:
        """Brake: stop where the joint is now and hold it (no further events)."""

    def swing_above(self, angle_deg: float) -> None:
        """Swing the free link, lifted above the folded layer, to ``angle_deg`` and hold it
        (no events: the firmware times the swing); the next move starts from there."""

    def reboot(self) -> None:
        """Power loss of the driver: the brake holds the joint where it is."""

    def encoder(self) -> float:
        """Absolute joint angle now, degrees (CCW positive)."""

    @property
    def stalled(self) -> bool: ...

    @property
    def moving(self) -> bool: ...


class Latch(Protocol):
    params: LatchParams

    def engage(self) -> None:
        """Drive the latch pin; LatchEngaged(True) when it seats (only if there is a contact)."""

    def release(self) -> None:
        """Withdraw the pin; LatchEngaged(False) when it is out."""

    @property
    def contact(self) -> bool:
        """Tip contact sensor: the tip touches a vertex."""

    @property
    def engaged(self) -> bool:
        """Engaged sensor: the pin is seated."""


class BoundarySensor(Protocol):
    @property
    def inside(self) -> bool:
        """The tip is over the target region (changes come as BoundaryChanged)."""

    def read_at(self, angle_deg: float, station: float) -> None:
        """Read the sensor strip at ``station`` (link lengths from the hinge) with the joint at
        ``angle_deg``; the answer comes as a ``BoundaryRead(inside)`` event."""


class ChainLine(Protocol):
    @property
    def value_in(self) -> LineValue | None:
        """Level currently driven by the predecessor (the base for the head link)."""

    def set_out(self, value: LineValue | None) -> None:
        """Drive the successor's input (ChainLineIn at the successor after the line delay)."""

    @property
    def is_head(self) -> bool: ...

    @property
    def is_tail(self) -> bool: ...


class LinkHardware(Protocol):
    """Everything the shell drives on one link module."""

    actuator: Actuator
    latch: Latch
    boundary: BoundarySensor
    line: ChainLine

    def snapshot(self) -> HardwareState:
        """What the module reads at power-on / reboot (encoder, latch, sensors, chain line,
        its physical parameters)."""

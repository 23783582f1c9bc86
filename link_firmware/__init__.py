"""link_firmware: the firmware of one link module (sans-IO), its hardware layer, the simulated
world, and a fleet of N emulated links on one bus. Depends on ``bus`` only.

    from link_firmware import Fleet, World
    fleet = Fleet(bus, 100, target=polygon).start()     # inside a running (virtual) loop

See docs/firmware.md and docs/hardware.md.
"""
from .events import (Action, ActuatorArrived, ActuatorSettled, ActuatorStalled, BoundaryChanged,
                     CancelTimer, ChainLineIn, EngageLatch, Event, FrameReceived, HardwareState,
                     HoldActuator, LatchContact, LatchEngaged, LineValue, PowerOn, Reboot,
                     ReleaseLatch, RequestReboot, SendFrame, SetAcceptanceFilters,
                     SetActuatorTarget, SetChainLineOut, SetTimer, TimerExpired)
from .firmware import Firmware, FirmwareConfig, link_filters, session_newer
from .hardware import (ActuatorParams, ChainLineParams, LatchParams, ManualScheduler,
                       SimActuator, SimBoundarySensor, SimChainWiring, SimLatch, SimLink,
                       TrapezoidProfile, move_time)
from .world import Structure, World, WorldFault, segment_conflict, turns_to_angles
from .shell import LinkShell
from .fleet import Fleet

import types as _types

__all__ = sorted(n for n, v in globals().items()
                 if not n.startswith("_") and not isinstance(v, _types.ModuleType))

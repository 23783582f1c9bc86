"""link_spec: the link module's data sheet, shared by the host and the firmware.

What one link module physically is, as both sides must agree on it: the actuator's motion limits
and settle behaviour (:class:`ActuatorParams`), the tip latch's timing (:class:`LatchParams`),
the boundary sensor strip's reading (:class:`SensorParams`), all three together
(:class:`LinkParams`), and the motion law that turns them into time
(:func:`move_time`, a rest-to-rest trapezoidal profile).

* the host plans with it (``host_planner.host``: fold deadlines, the actuation bound, the online
  probe deadlines);
* the firmware times its deadlines with the values its hardware reports at boot
  (``link_firmware.events.HardwareState.params``);
* the simulated hardware (``link_firmware.sim``) moves by it.

``host_planner`` and ``link_firmware`` may not import each other; both may import this package,
as both import ``bus`` for the message set. It imports nothing (docs/design.md, "Layers").
The figures and why they are realistic: docs/hardware.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["ActuatorParams", "LatchParams", "LinkParams", "SensorParams", "move_time"]


def move_time(distance_deg: float, vmax: float, amax: float) -> float:
    """Duration of a rest-to-rest trapezoidal move of ``distance_deg`` degrees (a triangle when
    the move is too short to reach ``vmax``)."""
    d = abs(distance_deg)
    if d <= 0:
        return 0.0
    if d <= vmax * vmax / amax:  # triangle profile
        return 2.0 * math.sqrt(d / amax)
    return d / vmax + vmax / amax


@dataclass(frozen=True)
class ActuatorParams:
    """Revolute joint actuator (a small geared servo with an absolute magnetic encoder).

    Defaults: 180 deg/s no-load speed after gearing, 720 deg/s^2 (reaches full speed in 0.25 s),
    settle tolerance 0.5 deg held for 50 ms, stall = no progress for 100 ms (a driver's
    following-error trip), mechanical range +-170 deg (a fold-back of 180 is impossible).
    ``static_error_deg`` is a positioning bias (must stay well inside the settle tolerance).
    """

    max_speed_dps: float = 180.0
    accel_dps2: float = 720.0
    settle_tol_deg: float = 0.5
    settle_time_s: float = 0.050
    stall_detect_s: float = 0.100
    range_deg: float = 170.0
    static_error_deg: float = 0.0

    def move_time(self, distance_deg: float) -> float:
        """:func:`move_time` with this actuator's limits."""
        return move_time(distance_deg, self.max_speed_dps, self.accel_dps2)


@dataclass(frozen=True)
class LatchParams:
    """Tip latch (solenoid-driven pin into the vertex socket, Hall-effect engaged sensor).

    Defaults: engage 80 ms, release 60 ms. The firmware's latch deadline
    (``FirmwareConfig.latch_deadline_s``, 250 ms) turns a missed latch into a fault.
    """

    engage_time_s: float = 0.080
    release_time_s: float = 0.060


@dataclass(frozen=True)
class SensorParams:
    """Boundary sensor strip (a line of reflective sensors along the link's underside, one
    station read at a time).

    ``read_time_s``: from the request to the debounced reading of one station (sampled at
    1 kHz, two equal samples: 2 ms). A station is read once the joint's encoder is at the
    commanded aim within the actuator's settle tolerance: the end of the swing's profile. The
    reading needs the station over the point, not the joint held still for the settle window
    (that is what a fold needs before its latch), so a held station probe reads on arrival.
    """

    read_time_s: float = 0.002


@dataclass(frozen=True)
class LinkParams:
    """One link module: its actuator, its latch and its boundary sensor strip."""

    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    latch: LatchParams = field(default_factory=LatchParams)
    sensor: SensorParams = field(default_factory=SensorParams)

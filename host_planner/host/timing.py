"""Timing model of the links as the host knows it (a robot model, not the simulation).

The host needs it for two things: the deadline of every fold (when to start asking), and the
*actuation bound* of a plan: the time the actuators and latches alone need to fold it, the
physical limit a pipelined fold can approach. Node ``k`` moves from its laid-out angle (0) to
``60 * turn`` degrees with a rest-to-rest trapezoidal profile, holds it ``settle_s``, then
seats its latch (``latch_s``) when its tip lands on an existing vertex. Folds are sequential
(node k starts when node k-1 is done), so the bound is the sum over the nodes.

The parameters are those of ``docs/hardware.md``; the harness passes the hardware's own
parameters so the figures match the simulation exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence


@dataclass(frozen=True)
class LinkModel:
    """What the host assumes of every link's hardware."""

    max_speed_dps: float = 180.0
    accel_dps2: float = 720.0
    settle_s: float = 0.050
    latch_s: float = 0.080


def move_time(distance_deg: float, vmax: float, amax: float) -> float:
    """Duration of a rest-to-rest trapezoidal move of ``distance_deg`` degrees."""
    d = abs(distance_deg)
    if d <= 0:
        return 0.0
    if d <= vmax * vmax / amax:  # triangle profile
        return 2.0 * math.sqrt(d / amax)
    return d / vmax + vmax / amax


def fold_time(turn: int, contact: bool, model: LinkModel = LinkModel(),
              start_deg: float = 0.0) -> float:
    """Time one node needs to fold to ``turn`` (from ``start_deg``), settle and latch."""
    t = move_time(60.0 * turn - start_deg, model.max_speed_dps, model.accel_dps2) + model.settle_s
    return t + (model.latch_s if contact else 0.0)


def actuation_bound(node_turns: Sequence[int], contacts: Sequence[bool],
                    model: LinkModel = LinkModel()) -> float:
    """Sum of :func:`fold_time` over the nodes (``node_turns[k-1]`` is node k's turn; node 1's
    is 0, laid by the base)."""
    total = 0.0
    for t, c in zip(node_turns, contacts):
        total += fold_time(int(t), bool(c), model)
    return total

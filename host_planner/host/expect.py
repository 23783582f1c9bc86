"""What the host expects of every link, derived from a plan (no geometry beyond the plan's).

Node ``k`` (1-based) carries joint ``k-1``: node 1 is laid by the base (angle 0), node k >= 2
folds to ``60 * turns[k-2]`` degrees. Its tip ``p(k)`` lands on an existing vertex (so its latch
must engage) exactly when ``p(k)`` equals some ``p(j)`` with ``j <= k-2``: the contact sensor
of a link ignores its own base ``p(k-1)``.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Expectation:
    """The plan as the host checks it: per node turn and latch, and the base pose."""

    turns: list[int]                 # plan turns, joints 1..N-1 (what goes over CAN)
    contacts: list[bool]             # node k -> contacts[k-1]: its latch must engage
    link_length: float = 1.0
    p0: tuple[float, float] = (0.0, 0.0)
    direction_deg: float = 0.0
    vertices: np.ndarray | None = None   # plan vertices p0..pN (world), if known
    contact_vertex: list[int | None] = field(default_factory=list)  # vertex index j or None

    @property
    def n_links(self) -> int:
        return len(self.turns) + 1

    def node_turn(self, k: int) -> int:
        """Turn code node k folds to (node 1: 0)."""
        return 0 if k == 1 else int(self.turns[k - 2])

    def node_turns(self) -> list[int]:
        return [0] + [int(t) for t in self.turns]

    def expected_latches(self) -> list[tuple[int, int]]:
        """``[(node, vertex index)]`` of every latch contact the plan implies."""
        return [(k, j) for k, j in enumerate(self.contact_vertex, start=1) if j is not None]

    @classmethod
    def from_vertices(cls, vertices, turns: Sequence[int] | None = None,
                      link_length: float | None = None, keys=None) -> Expectation:
        """From joint positions ``p0..pN`` (world floats; ``keys``: exact integer lattice
        vertices, used to find repeated vertices when given)."""
        V = np.asarray(vertices, dtype=float).reshape(-1, 2)
        n = len(V) - 1
        if n < 1:
            raise ValueError("a plan needs at least one link")
        l = float(link_length) if link_length else float(np.hypot(*(V[1] - V[0])))
        if keys is not None:
            K = [tuple(int(a) for a in v) for v in np.asarray(keys).reshape(-1, 2)]
        else:
            q = 1e4 / l
            K = [tuple(v) for v in np.rint(V * q).astype(np.int64).tolist()]
        if turns is None:
            turns = _turns_from_vertices(V)
        first: dict[tuple, int] = {}
        cv: list[int | None] = []
        for k in range(n + 1):
            if k >= 1:
                j = first.get(K[k])
                cv.append(j if (j is not None and j <= k - 2) else None)
            first.setdefault(K[k], k)
        d = V[1] - V[0]
        return cls(turns=[int(t) for t in turns], contacts=[j is not None for j in cv],
                   link_length=l, p0=(float(V[0][0]), float(V[0][1])),
                   direction_deg=math.degrees(math.atan2(d[1], d[0])), vertices=V,
                   contact_vertex=cv)

    @classmethod
    def from_plan(cls, plan: Any) -> Expectation:
        """From a :class:`host_planner.plan.Plan` (or anything with ``vertices``,
        ``link_length``, optional ``turns`` and ``lattice_vertices``)."""
        return cls.from_vertices(plan.vertices, getattr(plan, "turns", None),
                                 getattr(plan, "link_length", None),
                                 getattr(plan, "lattice_vertices", None))

    def fk(self, angles_deg: Sequence[float]) -> np.ndarray:
        """Joint positions p0..pm from node angles (node 1 relative to the base direction)."""
        a = np.asarray(angles_deg, float)
        th = np.radians(self.direction_deg + np.cumsum(a))
        steps = self.link_length * np.stack([np.cos(th), np.sin(th)], axis=-1)
        return np.vstack([np.asarray(self.p0)[None, :], np.asarray(self.p0) + np.cumsum(steps, 0)])


def _turns_from_vertices(V: np.ndarray) -> list[int]:
    d = np.diff(V, axis=0)
    th = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    dt = (th[1:] - th[:-1] + 180.0) % 360.0 - 180.0
    return np.rint(dt / 60.0).astype(np.int64).tolist()

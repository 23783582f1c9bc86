"""The triangle lattice in the paper's coordinate system (Fig. 6), as integer coordinates.

Conventions (shared by the whole project; see docs/design.md):

* Lattice lines are vertical in lattice coordinates.  Line ``i`` is ``x = i*h`` with
  ``h = l*sqrt(3)/2``.  A vertex is a pair of integers ``(i, Y)`` with ``i % 2 == Y % 2``;
  its height is ``y = Y*l/2``.  So even lines hold points at ``y = j*l`` and odd lines at
  ``y = (j + 1/2)*l``.
* The six neighbours of ``(i, Y)`` are ``(i, Y±2)`` (vertical edges) and ``(i±1, Y±1)``
  (crossing edges).  Direction codes ``0..5`` run clockwise from "up":
  ``0: (0,+2)  1: (+1,+1)  2: (+1,-1)  3: (0,-2)  4: (-1,-1)  5: (-1,+1)``,
  i.e. angles 90, 30, -30, -90, -150, 150 degrees in lattice coordinates.
* Band ``b`` lies between lines ``b`` and ``b+1``.  Strips live in even bands: strip column
  ``c`` uses lines ``2c`` (its left line) and ``2c+1`` (its right line).  Zig-zags live in odd
  bands (lines ``2c+1`` and ``2c+2``).  Every lattice edge belongs to exactly one band
  (a vertical edge on line ``2c`` or ``2c+1`` belongs to strip band ``2c``).
* Parallelogram component ``(c, j)``: column ``c``, row ``j``.  Its vertices are
  ``A(j) = (2c, 2j)``, ``A(j+1) = (2c, 2j+2)`` on the left line and
  ``B(j-1) = (2c+1, 2j-1)``, ``B(j) = (2c+1, 2j+1)`` on the right line: a rhombus with two
  vertical sides, the right side half a link lower, short diagonal ``A(j)B(j)``.  Components
  of one column stack with shared edges ``A(j+1)B(j)``.
* Feature points of component ``(c, j)``: the centroids of its two triangles and the midpoint
  of its short diagonal (three points, all strictly inside the rhombus).
* The lattice sits in the world through a :class:`LatticeFrame`: world = origin + R(angle) @ local.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

SQRT3_2 = math.sqrt(3.0) / 2.0

# direction code -> (di, dY)
DIRECTIONS: tuple[tuple[int, int], ...] = ((0, 2), (1, 1), (1, -1), (0, -2), (-1, -1), (-1, 1))
DIRECTION_OF: dict[tuple[int, int], int] = {d: k for k, d in enumerate(DIRECTIONS)}

Vertex = tuple[int, int]
Edge = tuple[Vertex, Vertex]


def is_vertex(v: Vertex) -> bool:
    return (v[0] - v[1]) % 2 == 0


def edge_key(u: Vertex, v: Vertex) -> Edge:
    """Canonical (sorted) key of an undirected lattice edge."""
    return (u, v) if u <= v else (v, u)


def direction(u: Vertex, v: Vertex) -> int:
    """Direction code of the lattice edge u->v; raises KeyError if u, v are not neighbours."""
    return DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]


def turn_code(d_in: int, d_out: int) -> int:
    """Turn at a joint from direction d_in to d_out, in multiples of 60 degrees.

    Positive is counter-clockwise (left).  Result in -2..3; 3 (a full fold-back) never occurs
    in a valid plan because it would reuse the edge.
    """
    t = (d_in - d_out) % 6  # direction codes run clockwise, so CCW turn = d_in - d_out
    return t - 6 if t > 3 else t


def band_of_edge(u: Vertex, v: Vertex) -> int:
    """The band an edge belongs to (vertical edges belong to the strip band of their line)."""
    if u[0] == v[0]:
        i = u[0]
        return i - (i % 2)
    return min(u[0], v[0])


def component_vertices(c: int, j: int) -> tuple[Vertex, Vertex, Vertex, Vertex]:
    """A(j), A(j+1), B(j-1), B(j) of parallelogram component (c, j)."""
    return (2 * c, 2 * j), (2 * c, 2 * j + 2), (2 * c + 1, 2 * j - 1), (2 * c + 1, 2 * j + 1)


def component_feature_points_local(c: np.ndarray, j: np.ndarray, l: float = 1.0) -> np.ndarray:
    """Feature points of components (vectorised), in local (unrotated) coordinates.

    Returns an array of shape (n, 3, 2).
    """
    c = np.asarray(c, dtype=float)
    j = np.asarray(j, dtype=float)
    h = SQRT3_2 * l
    xa = 2 * c * h
    xb = xa + h
    # triangle A(j) B(j-1) B(j): centroid
    t1 = np.stack([(xa + 2 * xb) / 3, (j * l + (j - 0.5) * l + (j + 0.5) * l) / 3], axis=-1)
    # triangle A(j) A(j+1) B(j)
    t2 = np.stack([(2 * xa + xb) / 3, (j * l + (j + 1) * l + (j + 0.5) * l) / 3], axis=-1)
    mid = np.stack([(xa + xb) / 2, (j * l + (j + 0.5) * l) / 2], axis=-1)
    return np.stack([t1, mid, t2], axis=-2)


@dataclass(frozen=True)
class LatticeFrame:
    """Placement of the lattice in the world: link length, rotation and origin."""

    link_length: float
    angle_deg: float = 0.0
    origin: tuple[float, float] = (0.0, 0.0)

    @property
    def h(self) -> float:
        return SQRT3_2 * self.link_length

    def _rot(self) -> np.ndarray:
        a = math.radians(self.angle_deg)
        return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])

    def local_to_world(self, pts: ArrayLike) -> np.ndarray:
        pts = np.asarray(pts, dtype=float)
        a = math.radians(self.angle_deg)
        c, s = math.cos(a), math.sin(a)
        x, y = pts[..., 0], pts[..., 1]
        return np.stack([c * x - s * y + self.origin[0], s * x + c * y + self.origin[1]], axis=-1)

    def world_to_local(self, pts: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts, dtype=float)
        a = math.radians(self.angle_deg)
        c, s = math.cos(a), math.sin(a)
        x, y = pts[..., 0] - self.origin[0], pts[..., 1] - self.origin[1]
        return np.stack([c * x + s * y, -s * x + c * y], axis=-1)

    def vertices_to_world(self, iy: np.ndarray) -> np.ndarray:
        """Integer lattice vertices (n, 2) -> world points (n, 2)."""
        iy = np.asarray(iy).reshape(-1, 2)
        # local_to_world of (i h, Y l / 2), written into one array (the same arithmetic)
        x = iy[:, 0] * self.h
        y = iy[:, 1] * (self.link_length / 2.0)
        a = math.radians(self.angle_deg)
        c, s = math.cos(a), math.sin(a)
        out = np.empty((len(iy), 2))
        np.subtract(c * x, s * y, out=out[:, 0])
        out[:, 0] += self.origin[0]
        np.add(s * x, c * y, out=out[:, 1])
        out[:, 1] += self.origin[1]
        return out

    def feature_points_world(self, c: np.ndarray, j: np.ndarray) -> np.ndarray:
        fp = component_feature_points_local(c, j, self.link_length)
        shp = fp.shape
        return self.local_to_world(fp.reshape(-1, 2)).reshape(shp)

    def to_json(self) -> dict:
        return {
            "link_length": self.link_length,
            "angle_deg": self.angle_deg,
            "origin": list(self.origin),
            "coordinates": "chainfold.lattice/1",
        }

    @classmethod
    def from_json(cls, d: dict) -> LatticeFrame:
        return cls(float(d["link_length"]), float(d.get("angle_deg", 0.0)),
                   tuple(d.get("origin", (0.0, 0.0))))

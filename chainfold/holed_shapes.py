"""Shapes with holes that the tests and the benchmarks share (shapely polygons, no I/O).

``named()``: the annulus, a disc with two and with three holes, a hole near the boundary, a bar
of five holes, a square ring and ``disc3`` (a disc of radius 10 minus three discs of radius 1.5).
``holed(seed)``: a random smooth blob about 24 across with 1-3 random smooth holes, at least 2.5
inside its boundary and 2 apart (deterministic in ``seed``).
"""
from __future__ import annotations

import numpy as np
from shapely import affinity
from shapely.geometry import Point, Polygon, box

__all__ = ["blob", "disc", "holed", "named"]


def disc(x: float, y: float, r: float, n: int = 64) -> Polygon:
    return Point(x, y).buffer(r, n)


def named() -> dict[str, Polygon]:
    bar = box(0, 0, 40, 6)
    for x in (5, 12, 19, 26, 33):
        bar = bar.difference(disc(x, 3, 1.5, 32))
    disc3 = disc(0, 0, 10, 256)
    for c in ((4.0, 0.0), (-2.0, 3.5), (-2.0, -3.5)):
        disc3 = disc3.difference(disc(*c, 1.5, 128))
    return {
        "annulus": disc(0, 0, 10, 128).difference(disc(0, 0, 4)),
        "two holes": disc(0, 0, 12, 128).difference(disc(-5, 0, 2.5))
        .difference(disc(5, 1, 2.5)),
        "three holes": disc(0, 0, 12, 128).difference(disc(-5, -2, 2.2))
        .difference(disc(5, -2, 2.2)).difference(disc(0, 5, 2.2)),
        "hole near boundary": disc(0, 0, 10, 128).difference(disc(0, -6.5, 2.5)),
        "bar of 5 holes": bar,
        "square ring": box(-10, -10, 10, 10).difference(box(-4, -4, 4, 4)),
        "disc3": disc3,
    }


def blob(rng: np.random.Generator, R: float, k: int = 5, amp: float = 0.3) -> Polygon:
    """A smooth star-shaped blob of mean radius ``R`` (a random low-order Fourier radius)."""
    t = np.linspace(0, 2 * np.pi, 160, endpoint=False)
    r = np.ones_like(t)
    for m in range(2, k + 2):
        r += amp / m * rng.normal() * np.cos(m * t + rng.uniform(0, 6.28))
    return Polygon(np.c_[r * np.cos(t), r * np.sin(t)] * R)


def holed(seed: int) -> Polygon:
    rng = np.random.default_rng(seed)
    poly = blob(rng, 12.0)
    inner = poly.buffer(-2.5)
    for _ in range(int(rng.integers(1, 4))):
        for _try in range(40):
            hole = affinity.translate(blob(rng, rng.uniform(1.2, 2.8), amp=0.2),
                                      rng.uniform(-10, 10), rng.uniform(-10, 10))
            if inner.contains(hole) and all(hole.distance(Polygon(h)) > 2.0
                                            for h in poly.interiors):
                poly = poly.difference(hole)
                break
    return poly

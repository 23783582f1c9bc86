"""Hand-made plans for tests and benchmarks (no planner needed).

* :func:`strip_plan` -- one strip of triangles, ``rows`` components high, folded in the paper's
  fresh-strip order (``4*rows + 1`` links; every other link latches onto an existing vertex).
* :func:`strip_of_links` -- the strip with about ``n`` links.
"""
from __future__ import annotations

from host_planner.lattice import LatticeFrame
from host_planner.plan import Plan


def _A(x: int, k: int):
    return (2 * x, 2 * k)


def _B(x: int, k: int):
    return (2 * x + 1, 2 * k + 1)


def strip_chain(rows: int, x: int = 0, lo: int = 0) -> list[tuple[int, int]]:
    """Lattice vertices of the fresh-strip fold of column ``x``, rows ``lo..lo+rows-1``:
    A(lo), B(lo-1), B(lo), A(lo), then per row A(k+1), B(k), B(k+1), A(k+1), then A(hi+1), B(hi).
    """
    if rows < 1:
        raise ValueError("rows must be >= 1")
    hi = lo + rows - 1
    ch = [_A(x, lo), _B(x, lo - 1), _B(x, lo), _A(x, lo)]
    for k in range(lo, hi):
        ch += [_A(x, k + 1), _B(x, k), _B(x, k + 1), _A(x, k + 1)]
    ch += [_A(x, hi + 1), _B(x, hi)]
    return ch


def strip_plan(rows: int, link_length: float = 1.0, angle_deg: float = 0.0) -> Plan:
    ch = strip_chain(rows)
    labels = ["strip:0,0"] * (len(ch) - 1)
    return Plan.from_lattice_chain(ch, labels, LatticeFrame(link_length, angle_deg),
                                   meta={"source": "chainfold.sim.plans.strip_plan",
                                         "rows": rows})


def strip_of_links(n: int, link_length: float = 1.0) -> Plan:
    """A strip plan with ``4*rows + 1 >= n`` links (the nearest above ``n``)."""
    rows = max(1, -(-(n - 1) // 4))
    return strip_plan(rows, link_length)

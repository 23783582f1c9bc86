"""Picture of a structure as the world has it (matplotlib, no display needed)."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def _planner_pictures() -> Callable[..., None] | None:
    """``host_planner.draw.draw_plan``, or None where the planner's pictures cannot load."""
    try:
        from host_planner.draw import draw_plan
    except ImportError:
        return None
    return draw_plan


def draw_structure(structure: Any, path: str, *, plan: Any = None, region: Any = None,
                   title: str | None = None) -> None:
    """The world's structure drawn with the planner's pictures (``host_planner.draw``) when it
    is there, links where the world differs from the plan highlighted; else a simple picture
    of its own: links in chain order (colour = fold order), latched tips as dots, the region
    and, dashed, the plan where the world differs from it."""
    V = np.asarray(structure.vertices, float).reshape(-1, 2)
    draw_plan = _planner_pictures()
    if draw_plan is not None and len(V) >= 2:
        hl = None
        if plan is not None:
            P = np.asarray(plan.vertices, float)
            m = min(len(P), len(V))
            off = np.zeros(len(V) - 1, bool)
            tol = 0.02 * float(plan.link_length)
            d = np.hypot(*(V[1:m] - P[1:m]).T) > tol
            off[: len(d)] = d
            hl = off if off.any() else None
        try:
            draw_plan(V, path, region, title=title, link_length=getattr(plan, "link_length", None),
                      highlight=hl)
            return
        except TypeError:  # another signature: fall back to the simple picture
            pass
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(8, 8), dpi=120)
    if region is not None:
        polys = getattr(region, "geoms", [region])
        for g in polys:
            x, y = g.exterior.xy
            ax.fill(x, y, color="#dde8f5", zorder=0)
            for h in g.interiors:
                hx, hy = h.xy
                ax.fill(hx, hy, color="white", zorder=0)
    if plan is not None:
        P = np.asarray(plan.vertices, float)
        if len(P) != len(V) or not np.allclose(P, V, atol=1e-6):
            ax.add_collection(LineCollection(list(np.stack([P[:-1], P[1:]], 1)), colors="#bbbbbb",
                                             linewidths=0.6, linestyles="dashed", zorder=1))
    if len(V) >= 2:
        segs = np.stack([V[:-1], V[1:]], axis=1)
        lc = LineCollection(list(segs), cmap="viridis", linewidths=1.2, zorder=2)
        lc.set_array(np.arange(len(segs)))
        ax.add_collection(lc)
        lat = [k for k, _j in structure.latches]
        if lat:
            ax.plot(V[lat, 0], V[lat, 1], "o", ms=2, color="#d62728", zorder=3)
        ax.plot([V[0, 0]], [V[0, 1]], "s", ms=6, color="black", zorder=4)
    for f in getattr(structure, "faults", [])[:20]:
        k = f.node
        if 1 <= k < len(V):
            ax.plot(V[k, 0], V[k, 1], "x", ms=10, color="red", zorder=5)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(title or f"{max(0, len(V) - 1)} links")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)

"""Pictures of a plan: shape filled light, links coloured by fold order, start S and end T.

All links are one ``LineCollection`` (a 10^5-link plan renders in about a second).  For SVG
output of big plans the links are rasterised inside the SVG (the shape and marks stay vector).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["draw_plan"]


def draw_plan(
    vertices: np.ndarray,
    path: str | Path,
    shape=None,
    *,
    title: str | None = None,
    link_length: float | None = None,
    highlight: np.ndarray | None = None,
    dpi: int = 150,
    labels: list[str] | None = None,
) -> None:
    """Draw the chain p0..pN (world coordinates) to ``path`` (.png, .svg or .pdf by extension).

    ``highlight``: optional boolean mask over links drawn thicker in red (e.g. the first link
    where the verifier failed).  ``labels``: per-link labels; when given, connector/climb links
    are drawn dashed so the patterns can be told apart.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, PathPatch
    from matplotlib.path import Path as MPath

    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    N = len(V) - 1
    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 8))
    handles = []
    if shape is not None:
        rings = [np.asarray(shape.exterior.coords)] + [np.asarray(r.coords) for r in shape.interiors]
        verts = np.concatenate(rings)
        codes = np.concatenate(
            [[MPath.MOVETO] + [MPath.LINETO] * (len(r) - 2) + [MPath.CLOSEPOLY] for r in rings]
        )
        ax.add_patch(PathPatch(MPath(verts, codes), facecolor="#dde8f3", edgecolor="#6d8fb3", lw=1.0, zorder=0))
        handles.append(Patch(facecolor="#dde8f3", edgecolor="#6d8fb3", label="shape"))
    if N >= 1:
        segs = np.stack([V[:-1], V[1:]], axis=1)
        lw = float(np.clip(300.0 / np.sqrt(max(N, 1)), 0.3, 2.5))
        rast = path.suffix.lower() in (".svg", ".pdf") and N > 20000
        kind = None
        if labels is not None and len(labels) == N:
            kind = np.array([str(s).split(":", 1)[0] for s in labels])
        main = np.ones(N, bool) if kind is None else ~np.isin(kind, ["connector", "climb"])
        order = np.arange(1, N + 1)
        lc = LineCollection(segs[main], array=order[main], cmap="viridis", linewidths=lw, zorder=2, rasterized=rast)
        lc.set_clim(1, max(N, 2))
        ax.add_collection(lc)
        if (~main).any():
            lc2 = LineCollection(
                segs[~main], array=order[~main], cmap="viridis", linewidths=lw, linestyles=(0, (2, 1.5)),
                zorder=2, rasterized=rast,
            )
            lc2.set_clim(1, max(N, 2))
            ax.add_collection(lc2)
            handles.append(Line2D([], [], color="0.3", lw=1.2, ls=(0, (2, 1.5)), label="connector / climb"))
        cb = fig.colorbar(lc, ax=ax, shrink=0.75, pad=0.02)
        cb.set_label("fold order (link number)")
        handles.append(Line2D([], [], color=plt.get_cmap("viridis")(0.6), lw=2, label=f"links ({N})"))
        if highlight is not None and np.any(highlight):
            hl = LineCollection(segs[np.asarray(highlight, bool)], colors="red", linewidths=lw * 2.5, zorder=3)
            ax.add_collection(hl)
            handles.append(Line2D([], [], color="red", lw=2, label="problem"))
    ms = 9
    ax.plot(*V[0], marker="o", ms=ms, color="#1a9850", mec="k", zorder=4, ls="none")
    ax.annotate("S", V[0], xytext=(6, 6), textcoords="offset points", fontsize=12, weight="bold", color="#1a9850")
    ax.plot(*V[-1], marker="s", ms=ms, color="#d73027", mec="k", zorder=4, ls="none")
    ax.annotate("T", V[-1], xytext=(6, -14), textcoords="offset points", fontsize=12, weight="bold", color="#d73027")
    handles.append(Line2D([], [], marker="o", color="#1a9850", mec="k", ls="none", ms=8, label="S: start (link 1)"))
    handles.append(Line2D([], [], marker="s", color="#d73027", mec="k", ls="none", ms=8, label="T: end (last link)"))
    pts = V
    if shape is not None:
        pts = np.concatenate([V, np.asarray(shape.exterior.coords)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.04 * float(max(hi - lo)) + (link_length or 0.0)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)

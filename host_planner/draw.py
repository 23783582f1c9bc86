"""Pictures of a plan: shape filled light, links coloured by fold order, start S and end T.

All links are one ``LineCollection``, so that big plans draw quickly (``bench/plan.py`` times
the picture; docs/folding.md, "Cost", has the figures).  For SVG output of big plans the links
are rasterised inside the SVG (the shape and marks stay vector).
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["as_segments", "draw_plan"]

SHAPE_FACE, SHAPE_EDGE = "#dde8f3", "#6d8fb3"
START_COLOUR, END_COLOUR = "#1a9850", "#d73027"
DASHED = (0, (2, 1.5))
# above this many links, SVG and PDF output rasterise the links (the files stay small)
RASTER_LINKS = 20000


def as_segments(segs: np.ndarray) -> Sequence[ArrayLike]:
    """An (N, 2, 2) array of link end points as ``LineCollection``'s segments, not copied.
    Matplotlib takes the array as it is ("a list of array-like, or an (N, M, 2) array", its
    docs); its type stubs name only the sequence."""
    return cast("Sequence[ArrayLike]", segs)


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

    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 8))
    handles: list = []
    if shape is not None:
        _draw_shape(ax, shape, handles)
    if len(V) >= 2:
        rasterised = path.suffix.lower() in (".svg", ".pdf") and len(V) - 1 > RASTER_LINKS
        _draw_links(fig, ax, V, labels, highlight, rasterised, handles)
    _draw_ends(ax, V, handles)
    _fit_view(ax, V, shape, link_length)
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _draw_shape(ax, shape, handles: list) -> None:
    """The shape filled, holes cut out (one compound path: its rings, outside first)."""
    from matplotlib.patches import Patch, PathPatch
    from matplotlib.path import Path as MPath

    rings = [np.asarray(shape.exterior.coords)] + [np.asarray(r.coords) for r in shape.interiors]
    verts = np.concatenate(rings)
    codes = np.concatenate(
        [[MPath.MOVETO] + [MPath.LINETO] * (len(r) - 2) + [MPath.CLOSEPOLY] for r in rings]
    )
    ax.add_patch(PathPatch(MPath(verts, codes), facecolor=SHAPE_FACE, edgecolor=SHAPE_EDGE,
                           lw=1.0, zorder=0))
    handles.append(Patch(facecolor=SHAPE_FACE, edgecolor=SHAPE_EDGE, label="shape"))


def _draw_links(fig, ax, V: np.ndarray, labels, highlight, rasterised: bool,
                handles: list) -> None:
    """The links coloured by fold order (connectors and climbs dashed), the colour bar and
    the highlighted links."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    N = len(V) - 1
    segs = np.stack([V[:-1], V[1:]], axis=1)
    lw = float(np.clip(300.0 / np.sqrt(max(N, 1)), 0.3, 2.5))
    kind = None
    if labels is not None and len(labels) == N:
        kind = np.array([str(s).split(":", 1)[0] for s in labels])
    main = np.ones(N, bool) if kind is None else ~np.isin(kind, ["connector", "climb"])
    order = np.arange(1, N + 1)
    lc = LineCollection(as_segments(segs[main]), array=order[main], cmap="viridis",
                        linewidths=lw, zorder=2, rasterized=rasterised)
    lc.set_clim(1, max(N, 2))
    ax.add_collection(lc)
    if (~main).any():
        lc2 = LineCollection(as_segments(segs[~main]), array=order[~main], cmap="viridis",
                             linewidths=lw, linestyles=DASHED, zorder=2, rasterized=rasterised)
        lc2.set_clim(1, max(N, 2))
        ax.add_collection(lc2)
        handles.append(Line2D([], [], color="0.3", lw=1.2, ls=DASHED, label="connector / climb"))
    cb = fig.colorbar(lc, ax=ax, shrink=0.75, pad=0.02)
    cb.set_label("fold order (link number)")
    handles.append(Line2D([], [], color=plt.get_cmap("viridis")(0.6), lw=2, label=f"links ({N})"))
    if highlight is not None and np.any(highlight):
        hl = LineCollection(segs[np.asarray(highlight, bool)], colors="red", linewidths=lw * 2.5,
                            zorder=3)
        ax.add_collection(hl)
        handles.append(Line2D([], [], color="red", lw=2, label="problem"))


def _draw_ends(ax, V: np.ndarray, handles: list) -> None:
    """S at the chain's start p0, T at its end pN."""
    from matplotlib.lines import Line2D

    for p, marker, colour, letter, offset, label in (
        (V[0], "o", START_COLOUR, "S", (6, 6), "S: start (link 1)"),
        (V[-1], "s", END_COLOUR, "T", (6, -14), "T: end (last link)"),
    ):
        ax.plot(*p, marker=marker, ms=9, color=colour, mec="k", zorder=4, ls="none")
        ax.annotate(letter, p, xytext=offset, textcoords="offset points", fontsize=12,
                    weight="bold", color=colour)
        handles.append(Line2D([], [], marker=marker, color=colour, mec="k", ls="none", ms=8,
                              label=label))


def _fit_view(ax, V: np.ndarray, shape, link_length: float | None) -> None:
    """Limits around the chain and the shape, padded by 4 % and a link, equal aspect."""
    pts = V
    if shape is not None:
        pts = np.concatenate([V, np.asarray(shape.exterior.coords)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.04 * float(max(hi - lo)) + (link_length or 0.0)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")

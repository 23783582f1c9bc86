"""The page's animation as a file: matplotlib's animation writers, pillow's GIF or ffmpeg's MP4.

The same drawing as the page (``assets/view.js``): the shape, the plan as a ghost, every link by
its state at the moment (:meth:`LinkTimeline.segments_at`), climbing links and connectors
dashed, latched tips as dots, faulted links crossed; under it the timeline with the markers and
a cursor. Frames are evenly spaced in time over the log, then the end is held.
"""
from __future__ import annotations

import numpy as np

from host_planner.draw import as_segments

from .scan import MARKER_KINDS
from .timeline import FAULTED, LATCHED, STATES, TURNING

__all__ = ["frame_times", "write_animation"]

COLORS = {"waiting": "#c4c9d2", "turning": "#f08c00", "folded": "#3b6fb6", "latched": "#2f9e44",
          "faulted": "#d6336c"}
MARKER_COLORS = {"injected": "#9c36b5", "error": "#e03131", "retry": "#f08c00",
                 "nack": "#e8590c", "host": "#1c7ed6", "reboot": "#0c8599", "emcy": "#d6336c",
                 "estop": "#c92a2a", "halt": "#000000", "folded": "#2f9e44"}


def frame_times(duration: float, frames: int, hold: int) -> np.ndarray:
    """``frames`` times from 0 to ``duration``, then ``hold`` more at the end."""
    ts = np.linspace(0.0, duration, max(2, frames)) if duration > 0 else np.zeros(max(1, frames))
    return np.concatenate([ts, np.full(hold, ts[-1])])


def write_animation(view, path: str, *, kind: str = "gif", frames: int = 120, fps: int = 12,
                    size: float = 6.4, dpi: int = 100, hold_s: float = 1.5) -> int:
    """Write ``view``'s fold to ``path`` (``kind`` gif or mp4); returns the number of frames."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    writer: animation.AbstractMovieWriter
    if kind == "gif":
        writer = animation.PillowWriter(fps=fps)
    elif kind == "mp4":
        writer = animation.FFMpegWriter(fps=fps, codec="libx264",
                                        extra_args=["-pix_fmt", "yuv420p"])
    else:
        raise ValueError(f"unknown animation kind {kind!r} (gif or mp4)")
    times = frame_times(view.duration, frames, round(hold_s * fps))
    scene = _Scene(view, size, dpi)
    try:
        # the writer's own loop (FuncAnimation would draw every frame twice)
        with writer.saving(scene.fig, path, dpi):
            for t in times:
                scene.draw(float(t))
                writer.grab_frame()
    finally:
        plt.close(scene.fig)
    return len(times)


class _Scene:
    """One animation's figure: the fold above, the timeline below; :meth:`draw` sets every
    moving artist to a moment of the log."""

    def __init__(self, view, size: float, dpi: int):
        import matplotlib.pyplot as plt

        self.view = view
        self.tl = view.timeline
        self.fig = plt.figure(figsize=(size, size * 1.125), dpi=dpi)  # even pixels for mp4
        ax = self.fig.add_axes((0.02, 0.14, 0.96, 0.80))
        bar = self.fig.add_axes((0.04, 0.03, 0.92, 0.07))
        self.lw = self._fold_axes(ax, dpi)
        self._links(ax)
        self.cursor = self._timeline(bar)

    def _fold_axes(self, ax, dpi: int) -> float:
        """Limits, the shape filled; returns the link width in points (about 12 % of a link on
        the screen, within 0.4..2.5)."""
        from .page import _bounds, _rings

        view = self.view
        l = float(view.recon.base.link_length)
        x0, y0, x1, y1 = _bounds(view)
        pad = 0.04 * max(x1 - x0, y1 - y0, l)
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(y0 - pad, y1 + pad)
        ax.set_aspect("equal")
        ax.set_axis_off()
        rings = _rings(view.region)
        if rings:
            from matplotlib.patches import PathPatch
            from matplotlib.path import Path as MPath
            verts, codes = [], []
            for ring in rings:
                r = np.asarray(ring, float)
                verts.extend(r.tolist())
                codes.extend([MPath.MOVETO] + [MPath.LINETO] * (len(r) - 2) + [MPath.CLOSEPOLY])
            ax.add_patch(PathPatch(MPath(verts, codes), facecolor="#e7eef8", edgecolor="#9fb4d3",
                                   lw=0.8, zorder=0))
        px_per_unit = self.fig.get_figwidth() * dpi * 0.96 / max(x1 - x0 + 2 * pad, 1e-9)
        return float(np.clip(0.12 * l * px_per_unit * 72 / dpi, 0.4, 2.5))

    def _links(self, ax) -> None:
        """The plan as a ghost; the links (solid, connectors and climbs dashed), latched tips,
        faulted links' crosses and the title, empty until drawn; the base."""
        from matplotlib.collections import LineCollection

        tl, lw = self.tl, self.lw
        if self.view.plan is not None:
            P = np.asarray(self.view.plan.vertices, float)
            ax.add_collection(LineCollection(as_segments(np.stack([P[:-1], P[1:]], 1)),
                                             colors=COLORS["waiting"], linewidths=lw * 0.6,
                                             zorder=1))
        self.dashed_role = np.isin(tl.role, [3, 4])  # ROLES: connector, climb
        self.solid = LineCollection([], linewidths=lw, zorder=2)
        self.dashed = LineCollection([], linewidths=lw, linestyles=(0, (3, 2)), zorder=2)
        ax.add_collection(self.solid)
        ax.add_collection(self.dashed)
        self.tips = ax.scatter([], [], s=max(1.0, lw * 3), c=COLORS["latched"], marker="s",
                               zorder=3, linewidths=0)
        self.crosses = ax.scatter([], [], s=80, c=COLORS["faulted"], marker="x", zorder=4,
                                  linewidths=2)
        if tl.m:
            ax.plot([tl.vertices[0, 0]], [tl.vertices[0, 1]], "s", color="#111", ms=5, zorder=5)
        self.title = ax.set_title("", fontsize=9, loc="left")

    def _timeline(self, bar):
        """Links folded over time, the markers in lanes; returns the cursor."""
        view, tl = self.view, self.tl
        dur = max(view.duration, 1e-9)
        bar.set_xlim(0, dur)
        bar.set_ylim(0, 1)
        bar.set_yticks([])
        bar.tick_params(labelsize=7)
        done = np.sort(tl.done[np.isfinite(tl.done)])
        if len(done):
            bar.fill_between(np.concatenate([[0], done, [dur]]),
                             np.concatenate([[0], np.arange(1, len(done) + 1), [len(done)]]) /
                             max(1, tl.m) * 0.45, step="post", color="#dbe4f0", lw=0)
        mk = view.markers
        present = [k for k in range(len(MARKER_KINDS)) if np.any(mk["kind"] == k)]
        for lane, k in enumerate(present):
            ts = mk["t"][mk["kind"] == k]
            y = 0.5 + 0.5 * lane / max(1, len(present))
            bar.vlines(ts, y, y + 0.45 / max(1, len(present)),
                       colors=MARKER_COLORS[MARKER_KINDS[k]], lw=1)
        return bar.axvline(0, color="#fa5252", lw=1.5)

    def draw(self, t: float) -> None:
        tl, lw, view = self.tl, self.lw, self.view
        seg, st = tl.segments_at(t)
        idx = np.flatnonzero(tl.states_at(t) != 0)
        cols = np.array([COLORS[s] for s in STATES])[st] if len(st) else np.zeros((0,))
        widths = np.where((st == TURNING) | (st == FAULTED), 2 * lw, lw)
        d = self.dashed_role[idx]
        for lines, part in ((self.solid, ~d), (self.dashed, d)):
            lines.set_segments(seg[part])
            lines.set_color(cols[part].tolist() if len(st) else [])
            lines.set_linewidth(widths[part].tolist() if len(st) else [lw])
        lat = seg[st == LATCHED, 1] if len(st) else np.zeros((0, 2))
        self.tips.set_offsets(lat if len(lat) else np.zeros((0, 2)))
        bad = seg[st == FAULTED, 1] if len(st) else np.zeros((0, 2))
        self.crosses.set_offsets(bad if len(bad) else np.zeros((0, 2)))
        folded = int(np.sum((st == LATCHED) | (st == 2)))
        head = f"{view.title}   t = {t:.1f} s   {folded} of {tl.n_structure} links folded"
        if t >= view.duration:
            head += f"\n{view.outcome['outcome']}: {view.outcome['reason'][:90]}"
        self.title.set_text(head)
        self.cursor.set_xdata([t, t])

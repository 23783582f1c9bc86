"""Make the pictures of docs/folding.md with the planner itself.

    python docs/make_pictures.py        # writes docs/img/*.png

Each pattern picture folds a tiny hand-made sub-lattice with ``host_planner.fold.plan_fold`` and
numbers every link in folding order (colour: fold order; dashed: climbing and connectors).
"""
from __future__ import annotations

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from host_planner.fold import plan_fold  # noqa: E402
from host_planner.lattice import LatticeFrame  # noqa: E402
from host_planner.sublattice import SetMembership  # noqa: E402

OUT = os.path.join(ROOT, "docs", "img")


def numbered(comps, name, title):
    res = plan_fold(SetMembership(comps))
    frame = LatticeFrame(1.0)
    V = frame.vertices_to_world(np.asarray(res.chain))
    fig, ax = plt.subplots(figsize=(6, 6))
    # the sub-lattice's components, shaded
    for c, j in comps:
        quad = frame.vertices_to_world(np.array([(2 * c, 2 * j), (2 * c + 1, 2 * j - 1),
                                                 (2 * c + 1, 2 * j + 1), (2 * c, 2 * j + 2)]))
        ax.fill(quad[:, 0], quad[:, 1], color="#dde8f3", zorder=0)
    cmap = plt.get_cmap("viridis")
    n = len(V) - 1
    for k in range(n):
        kind = res.labels[k].split(":")[0]
        col = cmap(k / max(n - 1, 1))
        ls = "--" if kind in ("climb", "connector") else "-"
        ax.plot(V[k : k + 2, 0], V[k : k + 2, 1], ls, color=col, lw=2.2, zorder=2)
        m = (V[k] + V[k + 1]) / 2
        ax.text(m[0], m[1], str(k + 1), fontsize=7, ha="center", va="center", zorder=3,
                bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.8))
    ax.plot(*V[0], "o", color="green", ms=8, zorder=4)
    ax.plot(*V[-1], "s", color="red", ms=8, zorder=4)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(f"{title}\n{n} links (S green, T red; dashed: climbing / connector)", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(OUT, name), dpi=120)
    plt.close(fig)
    print("wrote", os.path.join(OUT, name), n, "links", res.stats["patterns"])


def main() -> int:
    os.makedirs(OUT, exist_ok=True)
    numbered([(0, 0)], "pattern-component.png", "one parallelogram component (Fig. 4a)")
    numbered([(0, j) for j in range(4)], "pattern-strip.png",
             "a fresh strip of 4 components (Fig. 4c)")
    numbered([(0, j) for j in range(3)] + [(1, j) for j in range(3)], "pattern-zigzag.png",
             "climb around the first strip, zig-zag up, strip, down the far line")
    numbered([(0, j) for j in range(2, 5)] + [(1, j) for j in range(0, 7)], "pattern-longer.png",
             "a strip longer than its neighbour: zig-zag+strip, hanging part, stacked part")
    numbered([(0, j) for j in range(3)] + [(1, j) for j in range(4)]
             + [(2, j) for j in range(1, 5)] + [(3, j) for j in range(2, 4)],
             "pattern-walk.png", "left to right, then climbing back over the tops")
    return 0


if __name__ == "__main__":
    sys.exit(main())

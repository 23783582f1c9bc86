"""How long the feature size estimate takes, by shape and by outline size.

    python bench/feature_size.py
    python bench/feature_size.py --sizes 5000 20000 200000 --link-length 0.05

For the shapes with straight edges (a plain triangle, a rectangle, the sliver: collinear,
cocircular samples, qhull's worst case) and for circles of many vertices: r and the time of
``estimate_feature_size``, wall and CPU, without and with the link length given (as
``chainfold plan -l L --feature-size`` asks for it, in its worker), in one process, and the
exponent of the CPU time in the circles' vertex counts.  Beside each straight-edged shape, the time
qhull's Voronoi diagram of the same first-pass samples takes as they are (what the estimate
ran before it moved them), and the ratio.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from bench.environment import describe


def _timed(fn):
    """(fn(), wall seconds, CPU seconds of this process)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[5000, 20000, 200000],
                    help="vertices of the circles (radius 10)")
    ap.add_argument("--link-length", type=float, default=0.05, help="l given (default 0.05)")
    a = ap.parse_args(argv)
    import numpy as np
    from scipy.spatial import Voronoi
    from shapely import wkt
    from shapely.geometry import Polygon

    from host_planner.feature_size import INITIAL_SAMPLES, estimate_feature_size, sample_boundary

    print(describe())
    straight = {
        "triangle": wkt.loads("POLYGON((0 0,10 0,5 8.66,0 0))"),
        "rectangle 10x3": wkt.loads("POLYGON((0 0,10 0,10 3,0 3,0 0))"),
        "sliver": wkt.loads("POLYGON((0 0,24 0,23 2.2,0 0))"),
    }
    circles = {}
    for n in a.sizes:
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        circles[f"circle of {n} vertices"] = Polygon(np.c_[10 * np.cos(t), 10 * np.sin(t)])
    print(f"\n{'shape':26} {'r':>9} {'estimate':>18} {'-l given':>18} {'qhull as is':>11} "
          f"{'ratio':>6}")
    print(f"{'':26} {'':>9} {'wall':>8} {'CPU':>9} {'wall':>8} {'CPU':>9}")
    for name, poly in {**straight, **circles}.items():
        fs, t_r, c_r = _timed(lambda p=poly: estimate_feature_size(p))
        _fl, t_l, c_l = _timed(lambda p=poly: estimate_feature_size(p, link_length=a.link_length))
        row = f"{name:26} {fs.r:9.4f} {t_r:7.2f}s {c_r:8.2f}s {t_l:7.2f}s {c_l:8.2f}s"
        if name in straight:
            pts = sample_boundary(poly, poly.length / INITIAL_SAMPLES).points
            _v, t_q, _c = _timed(lambda q=pts: Voronoi(q, qhull_options="Qbb Qc Qz"))
            row += f" {t_q:10.2f}s {t_q / t_r:5.1f}x"
        print(row, flush=True)
    sizes = [n for n in a.sizes if n > 0]
    if len(sizes) >= 2:  # how the estimate's CPU time grows with the outline's vertices
        c = {n: _timed(lambda n=n: estimate_feature_size(circles[f"circle of {n} vertices"]))[2]
             for n in (min(sizes), max(sizes))}
        k = math.log(c[max(sizes)] / c[min(sizes)]) / math.log(max(sizes) / min(sizes))
        print(f"CPU time exponent in the vertices, {min(sizes)} to {max(sizes)} (again, in this "
              f"run): {k:.2f} (n log n gives about 1.1; the estimate before was about 2)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

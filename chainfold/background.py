"""Work the CLI runs beside the plan, in a forked worker process when a core is free.

``chainfold plan -l L`` does not need r, the shape's minimum local feature size, to plan, and does
not estimate it; ``--feature-size`` asks for it, to be reported and stored in the plan.
Estimating it imports scipy.spatial (about a quarter of a second) and triangulates the boundary
samples; for a large plan that runs in a worker process while this one walks the lattice.  The
result is exactly the inline one (the same function on the same polygon); errors raised in the
worker (a ShapeError) are raised here, and a worker that cannot start or dies is replaced by the
inline computation.
"""
from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from concurrent.futures import Future, ProcessPoolExecutor


class FeatureSizeSummary(NamedTuple):
    """What the CLI reports of a :class:`host_planner.feature_size.FeatureSize`: a plain tuple,
    so that unpickling it here does not import the feature size module (and scipy) after all."""

    r: float
    argmin: tuple[float, float]
    spacing: float


def _feature_size(polygon, refine: bool, link_length: float | None = None,
                  progress=None) -> tuple[FeatureSizeSummary, float]:
    """(the estimate's summary, seconds it took)."""
    from host_planner.feature_size import estimate_feature_size

    t0 = time.perf_counter()
    fs = estimate_feature_size(polygon, refine=refine, link_length=link_length, progress=progress)
    return FeatureSizeSummary(fs.r, fs.argmin, fs.spacing), time.perf_counter() - t0


def spare_core() -> bool:
    """Can a forked worker run on a core of its own?"""
    import multiprocessing

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return cores >= 2 and "fork" in multiprocessing.get_all_start_methods()


class FeatureSizeJob:
    """``estimate_feature_size(polygon, refine=refine, link_length=link_length)``, started now,
    in the background or not (inline, ``progress`` is told of its passes)."""

    def __init__(self, polygon, refine: bool, background: bool, link_length: float | None = None,
                 progress=None):
        self._args = (polygon, refine, link_length)
        self._progress = progress
        # the worker's pool and the future of its answer (None: computed inline)
        self._worker: tuple[ProcessPoolExecutor, Future] | None = None
        if background and spare_core():
            import concurrent.futures
            import multiprocessing

            try:
                pool = concurrent.futures.ProcessPoolExecutor(
                    max_workers=1, mp_context=multiprocessing.get_context("fork"))
                self._worker = (pool, pool.submit(_feature_size, *self._args))
            except OSError:  # no process to spare: compute inline in result()
                self._worker = None

    @property
    def in_background(self) -> bool:
        return self._worker is not None

    def cancel(self) -> None:
        """Stop waiting for the worker (it ends on its own)."""
        if self._worker is not None:
            self._worker[0].shutdown(wait=False, cancel_futures=True)
            self._worker = None

    def result(self):
        """(FeatureSizeSummary, seconds of computing it)."""
        if self._worker is None:
            return _feature_size(*self._args, progress=self._progress)
        from concurrent.futures.process import BrokenProcessPool

        pool, future = self._worker
        try:
            return future.result()
        except BrokenProcessPool:
            return _feature_size(*self._args)
        finally:
            pool.shutdown()
            self._worker = None

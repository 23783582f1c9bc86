"""From a shape to a plan: link length, lattice, sub-lattice, fold walk (pure, no I/O).

``plan_shape`` is what ``chainfold plan`` and ``chainfold run`` call.  The fold walk has corner
configurations it does not fold (see docs/folding.md, "Limits"); when it meets one, the planner
shifts the lattice origin by a fraction of the lattice period and tries again (deterministic
sequence, at most ``attempts`` tries).  A plan that leaves a shape point farther than the
verifier's bound from every link (:func:`host_planner.verify.farthest_uncovered`) is dropped like
a failed walk; when no offset covers, the refusal names the nearest miss.  A plan whose climbing
reaches more than :data:`REACH_WANTED` l outside the shape is kept only when a few more offsets
(at a kept angle: all of them, on the lattice and on the lattice turned) do no better.
Without an angle, other lattice angles are tried (:data:`AUTO_ANGLES`) before refusing.  The
offset and the angle that worked are recorded in the plan.
"""
from __future__ import annotations

import functools
import gc
import math
from dataclasses import dataclass

from .errors import LatticeError
from .fold import FoldError, FoldResult, plan_fold
from .lattice import LatticeFrame
from .pipes import check_holes, pipe_choices
from .plan import Plan
from .sublattice import ShapeMembership, make_frame

__all__ = ["PlanningResult", "UncoveredError", "default_link_length", "lattice_offsets",
           "plan_shape"]

#: With holes: lattice offsets tried, pipe choices per offset, and how many of those on a first
#: pass over all offsets (a failed attempt runs nearly the whole walk: 1.5 s at 10^6 links).
HOLE_OFFSETS, PIPE_CHOICES, PIPE_CHOICES_FIRST = 36, 6, 2

GOLDEN = 0.6180339887498949
SILVER = 0.4142135623730951

#: Lattice angles tried in turn when the caller gives none: 0 first, then spread over the
#: walk's period of 180 degrees (steps of 180 times the golden ratio, rounded to a degree).
AUTO_ANGLES = (0.0, 111.0, 43.0, 154.0, 85.0, 16.0, 128.0, 59.0)

#: Lattice offsets tried at one angle: per angle when the planner chooses it (it has
#: :data:`AUTO_ANGLES` to go on to), and when the caller's angle is kept (nothing else to try:
#: bench/shapes.py's sweep, whose angles are kept, folds more cases with more offsets).
OFFSETS, OFFSETS_KEPT = 12, 36

#: How far outside the shape the climbing may reach (in l) before another offset is tried, and
#: how many more offsets a plan within the verifier's bound but beyond this waits for when the
#: planner chooses the angle (at a kept angle it waits for all of them, on the lattice and on
#: the lattice turned: bench/shapes.py's sweep had 9 of 792 plans past 2.5 l with 4, most of
#: them with offsets within it further on, mostly on the turned lattice).
REACH_WANTED, REACH_TRIES = 2.5, 4
#: walks again, each without one more pair that left a fan the walk was stuck at
#: (:func:`host_planner.fold._pair_fan`), before the walk with pair_on 1: at most this many in
#: one offset search (a walk is stuck at one fan per tooth of a deep comb and lap of a spiral)
FAN_RETRIES = 400


@dataclass
class PlanningResult:
    plan: Plan
    membership: ShapeMembership
    frame: LatticeFrame
    fold: FoldResult
    r: float | None
    attempt: int
    failures: list[str]
    angle: float = 0.0  # the lattice angle used (degrees)
    turned: bool = False  # the lattice frame turned by 180 degrees (the walk from the other end)
    reach: float | None = None  # how far the climbing reaches out (in l), when beyond wanted


def default_link_length(polygon) -> tuple[float, float]:
    """(l, r): the paper's l = r/4 from the estimated minimum local feature size r."""
    from .feature_size import estimate_feature_size

    fs = estimate_feature_size(polygon)
    r = float(fs.r)
    if not (r > 0 and math.isfinite(r)):
        raise LatticeError(
            "could not estimate the shape's local feature size; give -l/--link-length"
        )
    return r / 4.0, r


def lattice_offsets(base: LatticeFrame, n: int):
    """Deterministic origin shifts (fractions of the lattice period) starting with no shift."""
    for k in range(n):
        fx = (k * GOLDEN) % 1.0
        fy = (k * SILVER) % 1.0
        off = base.local_to_world([[-2.0 * base.h * fx, -base.link_length * fy]])[0]
        yield LatticeFrame(base.link_length, base.angle_deg, (float(off[0]), float(off[1])))


COVERAGE_OUT = 3.0  # the verifier's bound, in l: no link point farther outside the shape


def climbing_beyond(plan: Plan, links, polygon, bound: float = COVERAGE_OUT) -> float | None:
    """Does a link of ``links`` (indices k: p[k-1] -> p[k]) of ``plan`` reach farther than
    ``bound`` l outside ``polygon``?  Its points are sampled every l/4, as the verifier samples
    links; returns the distance (in l) of a sampled point beyond the bound, or None when every
    sampled point is within it.

    The planner asks it of the climbing and connector links (:attr:`host_planner.fold.Walk.
    outside_links`), the only ones off the sub-lattice, whose components lie in the shape: each
    lap the walk climbs round the structure adds a layer about 0.87 l further out.  Exact
    distances of the links' ends first; distance is 1-Lipschitz, so a sample at t (t l from one
    end) is within min(t, 1 - t) l of an end's distance, and only links that could reach past
    the bound that way have their inner samples measured.  Distances of points known to be
    outside are taken to the polygon's boundary: the same numbers, without the containment
    test (1.2-2.5 times faster).
    """
    import numpy as np
    import shapely

    k = np.asarray(links, dtype=np.int64)
    if len(k) == 0:
        return None
    l = plan.link_length
    V = plan.vertices
    ends, inv = np.unique(np.concatenate([k - 1, k]), return_inverse=True)
    E = V[ends]
    de = np.zeros(len(ends))
    out = ~shapely.intersects_xy(polygon, E[:, 0], E[:, 1])
    rim = polygon.boundary
    if out.any():
        de[out] = shapely.distance(shapely.points(E[out]), rim) / l
    if de.max() > bound:
        return float(de.max())
    da, db = de[inv[: len(k)]], de[inv[len(k) :]]
    for t in (0.25, 0.5, 0.75):
        maybe = np.minimum(da + t, db + 1.0 - t) > bound
        if maybe.any():
            S = V[k[maybe] - 1] + t * (V[k[maybe]] - V[k[maybe] - 1])
            far = ~shapely.intersects_xy(polygon, S[:, 0], S[:, 1])
            if far.any():
                d = shapely.distance(shapely.points(S[far]), rim) / l
                if d.max() > bound:
                    return float(d.max())
    return None


def climbing_reach(plan: Plan, links, polygon, bound: float) -> float | None:
    """How far (in l) the farthest sampled point of ``links`` lies outside ``polygon``, when it
    is beyond ``bound`` (:func:`climbing_beyond`); None when every point is within it."""
    if climbing_beyond(plan, links, polygon, bound) is None:
        return None
    import numpy as np
    import shapely

    k = np.asarray(links, dtype=np.int64)
    V = plan.vertices
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    S = (V[k - 1][:, None, :] + t[None, :, None] * (V[k] - V[k - 1])[:, None, :]).reshape(-1, 2)
    S = S[~shapely.intersects_xy(polygon, S[:, 0], S[:, 1])]  # (outside: to the boundary)
    return float(shapely.distance(shapely.points(S), polygon.boundary).max()) / plan.link_length


def _without_cyclic_gc(fn):
    """``fn`` with the cyclic garbage collector paused: a walk allocates millions of small tuples
    and no cycles, and every collection would rescan them all (about 5 % of a 10^6-link plan)."""

    @functools.wraps(fn)
    def paused(*args, **kwargs):
        was = gc.isenabled()
        gc.disable()
        try:
            return fn(*args, **kwargs)
        finally:
            if was:
                gc.enable()

    return paused


@_without_cyclic_gc
def plan_shape(
    polygon,
    link_length: float | None = None,
    angle_deg: float | None = None,
    *,
    attempts: int | None = None,
    r: float | None = None,
) -> PlanningResult:
    """Plan the fold of ``polygon``; raises LatticeError / FoldError with a one-line message.

    ``angle_deg``: the lattice angle, kept (refused there when no offset folds); None tries the
    :data:`AUTO_ANGLES` in turn and refuses with the first angle's reason when none folds (the
    result's ``angle`` and ``failures`` say which angle was used and what failed before).
    ``attempts``: lattice offsets per angle (default :data:`OFFSETS`, :data:`OFFSETS_KEPT` for
    a kept angle)."""
    if link_length is None:
        link_length, r = default_link_length(polygon)
    if angle_deg is not None:
        n = OFFSETS_KEPT if attempts is None else attempts
        return _angle(polygon, float(link_length), float(angle_deg), n, r, reach_tries=n)
    attempts = OFFSETS if attempts is None else attempts
    first: Exception | None = None
    tried: list[str] = []
    for angle in AUTO_ANGLES:
        try:
            res = _angle(polygon, float(link_length), angle, attempts, r)
        except FoldError as e:
            first = first or e
            tried.append(f"angle {angle:g}: {str(e).split('; try ')[0]}")
            continue
        res.failures[:0] = tried
        return res
    assert first is not None
    raise FoldError(f"{str(first).split('; try ')[0]}; the other lattice angles "
                    f"({', '.join(f'{a:g}' for a in AUTO_ANGLES[1:])}) failed too; try a smaller "
                    f"link length")


def _angle(polygon, link_length: float, angle: float, attempts: int, r,
           reach_tries: int = REACH_TRIES) -> PlanningResult:
    """The offset search at one lattice angle, and when it fails (or its plan's climbing reaches
    beyond :data:`REACH_WANTED` at every offset), on the same lattice turned by 180 degrees (the
    same lines, so the angle is kept: the walk starts at the other end, the right-upmost strip,
    and meets other corners; it folds about a third of the cases refused at the angle as given
    in bench/shapes.py's sweep).  Raises the first search's refusal, or the turned one's when
    only its plans, or its plans nearer, left a shape point uncovered.  ``reach_tries``: how
    many more offsets a plan beyond :data:`REACH_WANTED` waits for, in each search."""
    def turned() -> PlanningResult:
        res = _OffsetSearch(polygon, make_frame(polygon, link_length, angle + 180.0),
                            attempts, r, reach_tries).run()
        res.turned = True
        return res

    try:
        res = _OffsetSearch(polygon, make_frame(polygon, link_length, angle), attempts, r,
                            reach_tries).run()
    except FoldError as first:
        try:
            res = turned()
        except FoldError as second:  # the structure that came nearest to covering, if any
            raise _nearer_cover(first, second) from None
        res.failures.insert(0, f"lattice not turned: {str(first).split('; try ')[0]}")
    else:
        if res.reach is not None:  # beyond the wanted reach at every offset tried: turned?
            try:
                other = turned()
            except FoldError:
                other = None
            if other is not None and (other.reach or 0.0) < res.reach:
                other.failures[:0] = [*res.failures, f"lattice not turned: the climbing reaches "
                                                     f"{res.reach:.2f} l outside"]
                res = other
    res.angle = angle
    return res


def _shape_point(gap: tuple[float, list[float]]) -> str:
    """'shape point [x, y] is d l' (the verifier's words)."""
    d, at = gap
    return f"shape point [{at[0]:.4g}, {at[1]:.4g}] is {d:.3f} l"


class UncoveredError(FoldError):
    """Walks folded, but no plan covered the shape within the verifier's bound: ``uncovered`` is
    the nearest miss, (distance in l, shape point)."""

    def __init__(self, message: str, uncovered: tuple[float, list[float]]):
        super().__init__(message)
        self.uncovered = uncovered


def _nearer_cover(first: FoldError, second: FoldError) -> FoldError:
    """Of two refusals, the one whose walks folded but left a shape point uncovered, the
    nearer of the two when both did; else the first."""
    if not isinstance(second, UncoveredError):
        return first
    if isinstance(first, UncoveredError) and first.uncovered[0] <= second.uncovered[0]:
        return first
    return second


class _OffsetSearch:
    """The planner's attempts at one lattice angle: lattice offsets (and, with holes, pipe
    choices), in a fixed order, until a walk folds and its plan passes the planner's checks;
    the failures are kept for the refusal."""

    def __init__(self, polygon, base: LatticeFrame, attempts: int, r: float | None,
                 reach_tries: int = REACH_TRIES):
        self.polygon, self.base, self.r = polygon, base, r
        self.reach_tries = reach_tries  # attempts a plan beyond REACH_WANTED waits for
        self.holes = len(polygon.interiors)
        self.n_offsets = max(attempts, HOLE_OFFSETS) if self.holes else attempts
        self.failures: list[str] = []
        self.last: Exception | None = None  # the last walk's failure
        self.refusal: LatticeError | None = None  # a hole too close to another or the outside
        self.n_refused = 0
        self.retry: set[tuple[int, int]] = set()  # (offset, choice) whose walk could pair_past
        self.fallback: tuple[float, PlanningResult] | None = None  # (reach, plan) beyond wanted
        self.uncovered: tuple[float, list[float]] | None = None  # the least uncovered plan's
        self.n_uncovered = 0  # (farthest shape point from its structure, in l, and the point)
        self.waited = 0  # attempts since the fallback was found
        self.fan_walks = FAN_RETRIES  # walks again past a fan left in this search (walk)

    def passes(self) -> list[tuple[int, int | None, bool]]:
        """(first choice, end choice, pair_past) per pass over the offsets.  With holes: two
        pipe choices at every offset, then the others, then (a last resort, see Walk.pair_past)
        again those whose walk met a stacked part past a hole, now paired with the strip
        beside it."""
        if not self.holes:
            return [(0, None, False)]
        return [(0, PIPE_CHOICES_FIRST, False), (PIPE_CHOICES_FIRST, None, False), (0, None, True)]

    def run(self) -> PlanningResult:
        for c0, c1, past in self.passes():
            for k, frame in enumerate(lattice_offsets(self.base, self.n_offsets)):
                if past and not any(kk == k for kk, _ in self.retry):
                    continue
                membership = ShapeMembership(self.polygon, frame)
                choices = self.choices(membership, frame, k, c0, c1, past)
                for i, pipes in choices:
                    got = self.attempt(membership, frame, k, i, pipes, past)
                    if got is not None:
                        return got
                    if self.fallback is not None:
                        self.waited += 1
                        if self.waited > self.reach_tries:
                            return self.fallback[1]
        if self.fallback is not None:
            return self.fallback[1]
        raise self.refuse()

    def choices(self, membership, frame, k: int, c0: int, c1: int | None, past: bool) -> list:
        """The (index, pipes) to try at offset k in this pass; [] when a hole is refused here."""
        if not self.holes:
            # refusals (empty, too thin, falls apart) do not depend on the offset much
            membership.check()
            return [(0, [])]
        first = c0 == 0 and not past
        try:
            # first, so that a hole too close to the outside is named (not "falls apart")
            check_holes(self.polygon, membership, frame)
            membership.check()
            choices = list(enumerate(pipe_choices(self.polygon, membership, frame,
                                                  limit=PIPE_CHOICES)))
        except LatticeError as e:  # a hole too close to another or to the outside, here
            if first:
                self.refusal = self.refusal or e
                self.n_refused += 1
                self.failures.append(str(e))
            return []
        if not choices and first:
            self.fail("the pipes of the holes clash at this lattice offset")
        if past:
            return [(i, p) for i, p in choices if (k, i) in self.retry]
        return choices[c0:c1]

    def fail(self, why: str) -> None:
        self.failures.append(why)
        self.last = FoldError(why)  # (not the walk's own: its traceback keeps the walk alive)

    def attempt(self, membership, frame, k: int, i: int, pipes, past: bool):
        """One walk and the checks of its plan: the PlanningResult, or None (failure kept)."""
        try:
            res = self.walk(membership, frame, pipes, past)
        except FoldError as e:
            self.fail(str(e))
            if getattr(e, "pair_past_chances", 0):
                self.retry.add((k, i))
            return None
        if res.stats.get("pair_past_chances"):
            self.retry.add((k, i))  # (if the checks below drop this plan)
        plan = Plan.from_lattice_chain(
            res.chain, res.labels, frame, r=self.r,
            meta={"fold": res.stats, "lattice_attempt": k, "components": membership.n_components},
        )
        why = self.check(plan, res)
        if why is not None:
            self.fail(why)
            return None
        if self.holes:
            plan.meta["pipes"] = [list(p) for p in pipes]
        got = PlanningResult(plan, membership, frame, res, self.r, k, self.failures)
        reach = climbing_reach(plan, res.outside_links, self.polygon, REACH_WANTED)
        if reach is None:
            return got
        # within the verifier's bound, beyond the wanted reach: another offset may climb less
        self.failures.append(f"a climbing layer reaches {reach:.2f} l outside the shape "
                             f"(wanted {REACH_WANTED:g} l)")
        if self.fallback is None or reach < self.fallback[0]:
            got.reach = reach
            self.fallback = (reach, got)
        return None

    def walk(self, membership, frame, pipes, past: bool) -> FoldResult:
        """The walk at one offset: first with every junction going on beside a neighbour that
        ends below the strip's top (:attr:`host_planner.fold.Walk.pair_on` 2: a concavity is
        climbed about once instead of a lap per staircase of strips); when it is stuck at a
        fan one of its pairs left (:func:`host_planner.fold._pair_fan`), again without that
        pair, and so on (at most :data:`FAN_RETRIES` walks in the search); and when the walk
        meets another dead end after a pair that 1 leaves out, with the pairs that cannot meet
        one (1)."""
        no_pair: set = set()
        avoid = False  # after the first fan: no pair where S goes on one row past N's end
        while True:
            try:
                return plan_fold(membership, frame, pipes=pipes, pair_past=past, pair_on=2,
                                 no_pair=no_pair, avoid_fans=avoid)
            except FoldError as e:
                fan = getattr(e, "fan", None)
                if fan is not None and not avoid:
                    avoid = True  # (855 of the deep comb's 855 fans: Walk.avoid_fans)
                    continue
                if fan is not None and fan not in no_pair and self.fan_walks > 0:
                    self.fan_walks -= 1
                    no_pair.add(fan)  # that pair left a fan the walk was stuck at: not again
                    continue
                if not getattr(e, "pair_beyond", 0):
                    raise  # no pair that 1 leaves out: the walk with 1 is the same walk
                break
        return plan_fold(membership, frame, pipes=pipes, pair_past=past, pair_on=1)

    def check(self, plan: Plan, res: FoldResult) -> str | None:
        """Why the plan is dropped, or None.  How far the climbing reaches out (a walk that
        climbed round the structure more than twice somewhere: its outer layer would be out of
        the verifier's bound; another offset climbs less); with holes, the structure's holes
        (the verifier's own count: the climb round a hole must not close it, nor a pipe leave
        it open); every shape point the verifier samples within its bound of a link (a sharp
        corner the sub-lattice does not reach into, a strip cut off: the sliver's tip).
        Rigidity after every link and each lattice edge used once are enforced by the walk
        itself (Walk.step)."""
        far = climbing_beyond(plan, res.outside_links, self.polygon)
        if far is not None:
            return (f"a climbing layer reaches {far:.2f} l outside the shape "
                    f"(bound {COVERAGE_OUT:g} l)")
        if self.holes:
            from .verify import structure_holes

            got, _gaps = structure_holes(plan.lattice_vertices)
            if got != self.holes:
                return f"the structure has {got} hole(s), the shape {self.holes}"
        from .verify import farthest_uncovered

        gap = farthest_uncovered(self.polygon, plan.link_length, plan.vertices, COVERAGE_OUT)
        if gap is not None:
            self.n_uncovered += 1
            if self.uncovered is None or gap[0] < self.uncovered[0]:
                self.uncovered = gap
            return f"{_shape_point(gap)} from the structure (bound {COVERAGE_OUT:g} l)"
        return None

    def refuse(self) -> Exception:
        """The one-line refusal once every attempt failed.  When some walk folded but its
        structure left a shape point beyond the bound, the refusal names the point of the
        attempt that came nearest (:class:`UncoveredError`)."""
        n = self.n_offsets
        if self.uncovered is not None:
            return UncoveredError(
                f"no lattice offset covers the shape: at best {_shape_point(self.uncovered)} "
                f"from the structure (bound {COVERAGE_OUT:g} l; {self.n_uncovered} plan(s) folded "
                f"at {n} lattice offsets, none covering); try another --angle or a smaller link "
                f"length", self.uncovered)
        if self.refusal is not None:
            if self.last is None:
                return self.refusal
            return LatticeError(f"{self.refusal} (at {self.n_refused} of {n} lattice offsets; at "
                                f"the others the fold walk failed)")
        return FoldError(f"the fold walk failed at {n} lattice offsets "
                         f"(last: {str(self.last).split('; try ')[0]}); "
                         f"try another --angle or a smaller link length")

"""Online folding: the fold walk driven by boundary-sensor probes instead of the shape.

The walk of :mod:`host_planner.fold` asks the shape one question, ``contains(c, j)``: *is
parallelogram component (c, j) in the sub-lattice* (one of its three feature points inside the
shape).  Online nobody knows the shape: :class:`ProbeMembership` answers from probe results
(cached), and a component it has not sensed yet becomes a question to the host.

What the walk is given is what an operator and the hardware give, nothing else:

* **the base** (:class:`Base`): where the operator put it and which way its first link points.
  It defines the lattice frame (:meth:`Base.frame`): the base is the bottom-left corner ``A(0)``
  of component ``(0, 0)``, link 1 runs to ``B(-1)``.  The operator's part is to put it inside
  the shape at its lower left (docs/online.md, "Placing the base"); the walk checks what it can
  from there before it folds far (:class:`PlacementError`);
* **the link length** (hardware);
* the number of links is the host's business (the chain reports it on the bus).

**Suspend and resume.**  :class:`OnlineFolder` runs the walk as a coroutine (a greenlet): the
walk calls ``contains`` as it always does, and for a component not sensed yet the call suspends
the walk where it is and hands the question out of :meth:`OnlineFolder.step` (with the chain
planned so far, a prefix of the final chain whatever the answer); :meth:`OnlineFolder.answer`
gives it the sensed answer and the next ``step()`` resumes the walk inside the same call.
Every link is planned once: the planning cost is linear in the links (it used to re-run the walk
from scratch after every answer, O(links x questions)).

A question asked by a climb step before it laid anything comes with the step's first link
when that link is the same whatever the answers (``NeedMembership.ahead``, found by a dry run
of the step over every answer, :func:`first_links`): the prefix handed out includes it, so the
host may fold it and sense from there.  A hop across a zig-zag band asks about the component
beyond the band, out of the free link's reach from the tip and within it from the hop's apex.

The walk does not know how many components there are; it stops by itself (``stop``):

* ``"frontier"`` (default): every component known to be in is folded and every lattice
  neighbour (``(c, j±1)``, ``(c±1, j)``) of those has been sensed.  The sub-lattice is connected
  through those neighbours (strips are runs of rows, zig-zags join columns that share a row),
  so nothing is left.  Unsensed neighbours within reach of the chain are sensed while the chain
  passes them (speculative probes);
* ``"lap"``: no new component was folded during one full counter-clockwise lap of the climb
  around the structure (accumulated turning of the chain since the last fold); unsafe on
  concave shapes.

``"frontier"`` also stops on a lap of 720 degrees (a bound).  When everything known to be in is
folded and the unsensed neighbours are clearly nearer behind the tip, the walk climbs clockwise
to them (:mod:`host_planner.online_tail`).  See docs/online.md.

**Holes.**  Nobody tells the walk where the holes are: the pipe rule
(:mod:`host_planner.online_pipes`, :meth:`PipeFinder._pipe_rule`) cuts
a hole's pipe (Section VI; mouth at the top) where the walk meets a column again from the east
above a gap it folded below, grows it as the sensors find its rows on the climb down beside
it, and releases it when no gap turns out to be there (docs/online.md, "Shapes with holes").

This module is pure (no I/O, no asyncio) and knows nothing of shapes: it imports neither
shapely nor the planner's shape-side modules (a test checks its imports).  The host runtime,
:class:`host_planner.host.online.OnlineHostCore`, uses the walk through two calls only:
``step()`` and ``answer(c, j, inside, at)``; :func:`station_aims` turns a question into the
free link's swings.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from greenlet import getcurrent, greenlet

from link_spec import LinkParams

from . import fold as _fold
from . import online_tail as _tail
from .fold import A, B, FoldError, Walk, fresh_strip
from .lattice import DIRECTION_OF, LatticeFrame, Vertex, direction, turn_code
from .online_pipes import HoleCoveredError, PipeError, PipeFinder
from .sublattice import Membership

__all__ = [
    "BASE_DEG",
    "SHUT_OUT_DEG",
    "START",
    "Base",
    "ChainView",
    "HoleCoveredError",
    "NeedMembership",
    "OnlineFolder",
    "OnlineResult",
    "PipeError",
    "PlacementError",
    "ProbeMembership",
    "ShutOutError",
    "StationAim",
    "compare_chains",
    "feature_points",
    "first_links",
    "fold_cover_s",
    "fold_online",
    "fresh_chain",
    "probe_component",
    "probe_order",
    "sensing_index",
    "station_aims",
]

#: The component whose bottom-left corner A(0) is the base.
START = (0, 0)
#: Direction of link 1 (world degrees) when the operator gives none: the lattice lines then
#: run straight up (the lattice angle 0 of an offline plan).
BASE_DEG = -30.0


@dataclass(frozen=True)
class Base:
    """The operator's placement of the base: the world point ``(x, y)`` of ``p0`` and the
    direction ``deg`` (world degrees) of link 1 at rest.  Nothing else of the world reaches the
    online host."""

    x: float
    y: float
    deg: float = BASE_DEG

    def __post_init__(self):
        for v in (self.x, self.y, self.deg):
            if not math.isfinite(v):
                raise ValueError(f"the base must be finite numbers (got {self.x}, {self.y}, "
                                 f"{self.deg})")

    def frame(self, link_length: float) -> LatticeFrame:
        """The lattice frame this placement defines: A(0) of component (0, 0) at the base,
        link 1 from it to B(-1) (30 degrees below the lattice lines' normal)."""
        l = float(link_length)
        if not (l > 0 and math.isfinite(l)):
            raise ValueError(f"link length must be a positive number (got {link_length!r})")
        return LatticeFrame(l, self.deg + 30.0, (float(self.x), float(self.y)))

    @classmethod
    def of_frame(cls, frame: LatticeFrame, start: tuple[int, int]) -> Base:
        """The placement whose frame is ``frame`` shifted so that ``start`` is (0, 0): where
        to put the base to fold from component ``start`` of ``frame`` (tests, comparisons)."""
        p = frame.vertices_to_world(np.array([A(*start)]))[0]
        return cls(float(p[0]), float(p[1]), frame.angle_deg - 30.0)

    def text(self) -> str:
        return f"{self.x:.6g},{self.y:.6g},{self.deg:.6g}"


class PlacementError(FoldError):
    """The base is placed where the walk cannot start (found before it folds far)."""


class ShutOutError(FoldError):
    """The walk went round its structure without folding or sensing anything new while
    components sensed in are left, or neighbours unsensed: they lie where the climb round the
    outside of the structure cannot reach (inside a hole of the shape whose pipe the walk did
    not find, :meth:`PipeFinder._pipe_rule`, or a bay the structure shut).  The walk's
    climb is determined by the structure and what was sensed, so with neither changing it
    would only go round again.
    ``left``: the components sensed in and not folded; ``unsensed``: the neighbours never
    sensed."""

    def __init__(self, msg: str, left: list, unsensed: list):
        super().__init__(msg)
        self.left, self.unsensed = left, unsensed


#: turning of the chain (degrees) with nothing folded or sensed after which the walk halts
#: (ShutOutError): two full laps round the structure, plus one for concave partial sums
SHUT_OUT_DEG = 1080.0


class NeedMembership(Exception):
    """The walk asks about component (c, j), which has not been sensed yet."""

    def __init__(self, c: int, j: int, chain: Sequence[Vertex] = (),
                 ahead: Vertex | None = None):
        super().__init__(f"component ({c}, {j}) not sensed yet")
        self.c = int(c)
        self.j = int(j)
        # chain planned before the question, plus the link ahead if any (set by the driver;
        # empty when the question came from a membership with no walk behind it)
        self.chain: Sequence[Vertex] = chain
        # the vertex the climb step lays first whatever the answers it still needs (set by the
        # driver when the question came from a climb step before it laid anything), else None
        self.ahead: Vertex | None = ahead


class ChainView(Sequence):
    """The first ``n`` vertices of the walk's chain (which only grows), then ``extra``: a
    prefix handed out without copying the chain (a copy per question would cost
    O(links x questions) again)."""

    __slots__ = ("_base", "_extra", "_n")

    def __init__(self, base: list, n: int, extra: tuple = ()):
        self._base, self._n, self._extra = base, int(n), tuple(extra)

    def __len__(self) -> int:
        return self._n + len(self._extra)

    def __getitem__(self, k):
        n = len(self)
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(n))]
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise IndexError(k)
        return self._base[k] if k < self._n else self._extra[k - self._n]

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and list(self) == list(other)

    def __repr__(self) -> str:
        return f"ChainView({len(self)} vertices)"


class ProbeMembership(Membership):
    """Membership answered from probe results only: a cache of sensed components.

    ``ask(c, j)`` is called for a component not sensed yet (the driver suspends the walk there
    until the answer is in); without it, :class:`NeedMembership` is raised.  Tracks the
    *frontier*: lattice neighbours of components known to be in that are not sensed yet (for
    the ``"frontier"`` stopping rule).
    """

    def __init__(self, ask: Callable[[int, int], bool] | None = None):
        self.known: dict[tuple[int, int], bool] = {}
        self.n_in = 0
        self.frontier: set[tuple[int, int]] = set()
        self._ask = ask

    def contains(self, c: int, j: int) -> bool:
        r = self.known.get((c, j))
        if r is None:
            if self._ask is None:
                raise NeedMembership(c, j)
            r = self._ask(c, j)
        return r

    def set(self, c: int, j: int, inside: bool) -> None:
        key = (int(c), int(j))
        if key in self.known:
            return
        self.known[key] = bool(inside)
        self.frontier.discard(key)
        if inside:
            self.n_in += 1
            for nb in ((c, j - 1), (c, j + 1), (c - 1, j), (c + 1, j)):
                if nb not in self.known:
                    self.frontier.add(nb)


def fresh_chain(x: int, lo: int, hi: int) -> list[Vertex]:
    """Vertices of the fresh-strip order of strip (x, lo..hi) (as :func:`fold.fresh_strip`)."""
    ch = [A(x, lo), B(x, lo - 1), B(x, lo), A(x, lo)]
    for k in range(lo, hi):
        ch += [A(x, k + 1), B(x, k), B(x, k + 1), A(x, k + 1)]
    ch += [A(x, hi + 1), B(x, hi)]
    return ch


def feature_points(frame: LatticeFrame, c: int, j: int) -> np.ndarray:
    """The three feature points of component (c, j) in world coordinates, shape (3, 2)."""
    return frame.feature_points_world(np.array([c]), np.array([j]))[0]


@dataclass
class OnlineResult:
    chain: list[Vertex]
    labels: list[str]
    stats: dict = field(default_factory=dict)


class OnlineFolder(PipeFinder):
    """The fold walk as a coroutine: suspended at each question, resumed with its answer.

    ``step()`` returns a :class:`NeedMembership` (``.chain``: the prefix planned before the
    question, plus the link ahead when there is one, as a :class:`ChainView`) or the
    :class:`OnlineResult` once the walk has stopped; a :class:`FoldError` (a
    :class:`PlacementError` for a base the walk cannot start from) when the walk fails.
    ``answer(c, j, inside, at=...)`` answers the question ``step()`` handed out; the next
    ``step()`` resumes the walk.  Every link handed out ahead is checked against what the walk
    then lays: the walk never changes a folded link.

    ``frame``: the lattice frame of the base (:meth:`Base.frame`), for the speculative probes
    (None: none).  ``check_placement``: ask first whether the component below the base is in
    (the walk cannot fold a strip below its first one: it fails on coming back there).
    """

    def __init__(self, frame: LatticeFrame | None = None, *, stop: str = "frontier",
                 max_links: int | None = None, lap_deg: float | None = None,
                 reach: float = 1.0, speculate: str = "always", check_placement: bool = True,
                 tail: bool = True, tail_limit: int = 400, tail_frontier: int = 4,
                 find_pipes: bool = True):
        if stop not in ("frontier", "lap"):
            raise ValueError(f"stop must be 'frontier' or 'lap', not {stop!r}")
        if speculate not in ("always", "end"):
            raise ValueError(f"speculate must be 'always' or 'end', not {speculate!r}")
        self.start = START
        self.stop = stop
        self.max_links = max_links
        # a lap by turning: 360 degrees, but partial sums around a concave structure overshoot
        self.lap_deg = lap_deg if lap_deg is not None else (720.0 if stop == "frontier" else 450.0)
        self.frame = frame
        self.reach = float(reach)  # speculative probes: feature points within reach * l of the tip
        # "always": sense unsensed neighbours whenever the tip passes them; "end": only when
        # everything known is folded
        self.speculate = speculate
        self.check_placement = check_placement
        # climb clockwise to unsensed neighbours behind the tip (online_tail); tail_limit:
        # boundary edges looked along each way
        self.tail = tail
        self.tail_limit = int(tail_limit)
        self.tail_frontier = int(tail_frontier)
        self._cw: tuple[Vertex, Vertex] | None = None  # (tip, next ccw) while climbing clockwise
        self._cw_key: tuple | None = None
        self.tails = 0
        self.cw_hops = 0
        self._tail_spent = False
        self.m = ProbeMembership(self._ask)
        self.w = Walk(self.m, max_links=max_links)
        self._init_pipes(find_pipes)  # the pipe rule (online_pipes.PipeFinder)
        self.questions = 0
        self.speculative = 0
        self.ahead_questions = 0  # questions handed with the climb step's certain first link
        self._g: greenlet | None = None
        self._caller: greenlet = getcurrent()  # the host's, set again by each step()
        self._q: NeedMembership | None = None   # the question out
        self._end: OnlineResult | None = None
        self._error: BaseException | None = None
        self._fixed: list | None = None          # the prefix while the first strip is sensed
        self._ctx: tuple | None = None           # (tip, prev, chain length) of the climb step
        self._ahead: tuple[int, Vertex] | None = None  # (index, vertex) of the last link ahead
        self._at = 1                             # vertices folded when the last answer came
        self._spec_from = 0

    # ------------------------------------------------------------------------------------------
    # the two calls of the host
    # ------------------------------------------------------------------------------------------
    def step(self) -> NeedMembership | OnlineResult:
        if self._error is not None:
            raise self._error
        if self._end is not None:
            return self._end
        q = self._q
        if q is not None and (q.c, q.j) not in self.m.known:
            raise RuntimeError(f"component ({q.c}, {q.j}) asked and not answered yet")
        self._q = None
        self._caller = getcurrent()
        if self._g is None:
            self._g = greenlet(self._main)
        self._g.parent = self._caller
        try:
            r = self._g.switch()
        except BaseException as e:
            self._error = e
            raise
        if isinstance(r, OnlineResult):
            self._end = r
        return r

    def answer(self, c: int, j: int, inside: bool, at: int | None = None) -> None:
        """Answer the question out.  ``at``: how many chain vertices were folded when it was
        sensed (default: the whole prefix handed out); never before what was folded at the last
        answer, never beyond the prefix."""
        q = self._q
        if q is None or (int(c), int(j)) != (q.c, q.j):
            asked = "nothing" if q is None else f"({q.c}, {q.j})"
            raise ValueError(f"answer for ({c}, {j}), but the walk asked {asked}")
        if (q.c, q.j) in self.m.known:
            return
        n = len(q.chain) if at is None else int(at)
        if n < self._at or n > len(q.chain):
            raise ValueError(f"sensed with {n} vertices folded: before an earlier answer "
                             f"({self._at}) or beyond the prefix ({len(q.chain)})")
        self.m.set(q.c, q.j, inside)
        self._at = n
        self._spec_from = 0  # the frontier changed: look along the unfolded chain again

    # ------------------------------------------------------------------------------------------
    # inside the coroutine
    # ------------------------------------------------------------------------------------------
    def _ask(self, c: int, j: int) -> bool:
        """Suspend the walk at its question (called by ProbeMembership.contains)."""
        w = self.w
        ahead = None
        if self._fixed is not None:
            chain = ChainView(self._fixed, len(self._fixed))
        else:
            self._check_folded()
            ctx = self._ctx
            if ctx is not None and len(w.chain) == ctx[2]:
                ahead = self._link_ahead(w, ctx[0], ctx[1])
                self.ahead_questions += ahead is not None
                if ahead is not None:
                    self._ahead = (len(w.chain), ahead)
            chain = ChainView(w.chain, len(w.chain), (ahead,) if ahead is not None else ())
        q = NeedMembership(c, j, chain, ahead)
        self._q = q
        self.questions += 1
        self._caller.switch(q)  # step() returns q; the next step() resumes here
        r = self.m.known.get((int(c), int(j)))
        if r is None:
            raise RuntimeError(f"internal: the walk resumed without an answer for ({c}, {j})")
        if self.find_pipes:
            self._pipe_rule(int(c), int(j), r)
        return r

    def _main(self) -> OnlineResult:
        m, w = self.m, self.w
        x, lo = self.start
        self._fixed = [A(x, lo)]
        if not m.contains(x, lo):
            raise PlacementError(
                f"the base is not on the shape: component ({x}, {lo}) at the base is outside it "
                f"(place the base inside the shape, at its lower left)")
        if self.check_placement:
            self._fixed = [A(x, lo), B(x, lo - 1)]
            if m.contains(x, lo - 1):
                raise PlacementError(
                    f"the base is not at the bottom of the shape: component ({x}, {lo - 1}) "
                    f"below it is inside too, and the walk cannot fold a strip below its first "
                    f"one (place the base at the shape's lower left, nothing of it below)")
        hi = lo
        while True:  # the first strip, one row at a time with the tip at A(hi+1)
            self._fixed = fresh_chain(x, lo, hi)[:-1]
            if not w.inside(x, hi + 1):
                break
            hi += 1
        self._fixed = None
        fresh_strip(w, x, lo, hi)
        w.patterns["fresh"] += 1
        tip, prev = B(x, hi), B(x, hi - 1)
        stop_reason = None
        n_fold = len(w.folded) + m.n_in
        turn_from = len(w.chain) - 1  # joints from here on count towards the lap
        turning = 0.0
        steps = 0
        while True:
            if len(w.dropped) != len(self._dropped):
                self._forget_dropped()
            if self._reach_rows and len(self._reach_rows) > len(w.pipes):
                self._check_holes_kept()
            if self._found and w.pipes:
                self._check_fillable()
            # lap bookkeeping: turning of the chain since the last fold or discovery
            if len(w.folded) + m.n_in != n_fold:
                n_fold = len(w.folded) + m.n_in
                turn_from = len(w.chain) - 1
                turning = 0.0
            else:
                ch = w.chain
                while turn_from < len(ch) - 1:
                    k = turn_from
                    if k >= 1:
                        d_in = DIRECTION_OF[(ch[k][0] - ch[k - 1][0], ch[k][1] - ch[k - 1][1])]
                        d_out = DIRECTION_OF[(ch[k + 1][0] - ch[k][0], ch[k + 1][1] - ch[k][1])]
                        turning += 60.0 * turn_code(d_in, d_out)
                    turn_from += 1
            if self.stop == "frontier":
                if not m.frontier and len(w.folded) >= m.n_in:
                    stop_reason = "frontier"
                    break
                if self.find_pipes and len(w.folded) >= m.n_in and w.pending is None \
                        and self._frontier_shut_in(tip, prev):
                    stop_reason = "shut in"  # (holes: what is left unsensed is out of reach)
                    break
                if self.frame is not None and (self.speculate == "always"
                                               or len(w.folded) >= m.n_in):
                    if self._speculate(self.frame):
                        continue
            if turning >= self.lap_deg and len(w.folded) >= m.n_in:
                stop_reason = "lap"
                break
            if turning >= SHUT_OUT_DEG and self.stop == "frontier":
                self._shut_out()
            steps += 1
            if steps > 20 * max(1, len(w.folded)) + 1000:
                raise FoldError(f"the online walk climbed {steps} steps without stopping")
            if self.tail and self.stop == "frontier":
                got = self._tail_step(tip, prev)
                if got is not None:
                    tip, prev = got
                    continue
            self._ctx = (tip, prev, len(w.chain))
            tip, prev = _fold.climb_step(w, tip, prev)
            self._ctx = None
        self._check_folded()
        self._check_holes_covered()
        stats = {
            "links": len(w.chain) - 1,
            "components": len(w.folded),
            "links_by_kind": dict(w.counts),
            "patterns": dict(w.patterns),
            "start_strip": [x, lo, hi],
            "stop": stop_reason,
            "sensed_components": len(m.known),
            "components_in": m.n_in,
            "unsensed_frontier": len(m.frontier),
            "questions": self.questions,
            "speculative_probes": self.speculative,
            "questions_with_link_ahead": self.ahead_questions,
            "clockwise_tails": self.tails,
            "clockwise_hops": self.cw_hops,
        }
        if self._found or self.released:  # (the stats of a fold without holes as they were)
            stats["pipes_found"] = [list(p) for p in self.pipes_found]
            stats["pipes_released"] = self.released
        return OnlineResult(chain=list(w.chain), labels=list(w.labels), stats=stats)

    def _tail_step(self, tip: Vertex, prev: Vertex) -> tuple[Vertex, Vertex] | None:
        """A clockwise climbing hop (:mod:`host_planner.online_tail`) when everything known to
        be in is folded and the unsensed neighbours are nearer behind the tip than ahead of it;
        the new (tip, previous vertex), or None: climb counter-clockwise."""
        w, m = self.w, self.m
        if self._cw is not None:
            ctip, succ = self._cw
            if (ctip, w.tip) == (tip, tip) and len(w.folded) >= m.n_in and m.frontier:
                got = _tail.cw_hop(w, tip, succ, m.known, m.frontier, self._in_reach)
                if got is not None:
                    self._cw = got
                    self.cw_hops += 1
                    return got[0], w.prev_boundary(got[0], got[1])
            self._cw = None
            self._tail_spent = True  # one tail: back and forth would pile climbing layers
            return None
        if self._tail_spent or len(w.folded) < m.n_in or not m.frontier \
                or len(m.frontier) > self.tail_frontier or w.pending is not None:
            return None
        key = self._tail_key()
        if key == self._cw_key:
            return None
        self._cw_key = key
        if _tail.longest_column_run(m.frontier) >= 3:
            return None  # likely the side of a strip the walk is on its way to
        targets = _tail.sensing_vertices(m.frontier)
        lim = self.tail_limit
        ccw = _tail.boundary_steps(w, tip, prev, targets, False, lim)
        cw = _tail.boundary_steps(w, tip, prev, targets, True, lim)
        if cw is None or (ccw is not None and ccw <= 1.5 * cw + 4):
            return None  # ahead, or not clearly nearer behind: the walk goes on as offline
        self._cw = (tip, w.next_boundary(tip, prev))
        self.tails += 1
        return self._tail_step(tip, prev)

    def _shut_out(self) -> None:
        """Raise :class:`ShutOutError`: the walk went round without progress."""
        w, m = self.w, self.m
        left = sorted(k for k, v in m.known.items() if v and k not in w.folded
                      and k not in w.pipe_cells and k not in w.dropped)
        unsensed = sorted(m.frontier)
        what = []
        if left:
            what.append(f"{len(left)} component{'s' * (len(left) != 1)} sensed in and not "
                        f"folded (first {left[0]})")
        if unsensed:
            what.append(f"{len(unsensed)} neighbour{'s' * (len(unsensed) != 1)} not sensed")
        raise ShutOutError(
            f"the online walk went round its structure ({SHUT_OUT_DEG:.0f} degrees) after "
            f"{len(w.chain) - 1} links without folding or sensing anything new, with "
            f"{' and '.join(what)} out of its reach: a hole in the shape whose pipe the "
            f"online walk did not find, or a part the structure shut off", left, unsensed)

    def _in_reach(self, c: int, j: int) -> bool:
        """Are the feature points of (c, j) within the free link's reach from the tip?"""
        if self.frame is None:
            return False
        t = self.frame.vertices_to_world(np.array([self.w.tip]))[0]
        d = np.hypot(*(feature_points(self.frame, c, j) - t).T)
        return float(d.max()) <= (self.reach + 1e-9) * self.frame.link_length

    def _tail_key(self) -> tuple:
        return (len(self.w.folded), len(self.m.known))

    def _speculate(self, frame: LatticeFrame) -> bool:
        """Ask about an unsensed neighbour of the folded part while the tip is near it; True
        when one was asked.

        Every such neighbour has to be sensed before the walk may stop; asking while the chain
        passes within reach costs no more probes than later, and saves climbing back to them.
        Looks along the chain planned since the last answer (the host has folded up to there
        and senses from the first vertex within reach)."""
        fr = self.m.frontier
        if not fr:
            return False
        chain = self.w.chain
        lim = (self.reach + 1e-9) * frame.link_length
        lo = max(1, self._at - 1, self._spec_from)
        self._spec_from = len(chain)  # until the frontier changes, each vertex is looked at once
        for idx in range(lo, len(chain)):
            i, Y = chain[idx]
            c0, j0 = i >> 1, Y >> 1
            near = [(c, j) for c in (c0 - 1, c0, c0 + 1) for j in range(j0 - 2, j0 + 3)
                    if (c, j) in fr]
            if not near:
                continue
            t = frame.vertices_to_world(np.array([chain[idx]]))[0]
            for cj in near:
                pts = feature_points(frame, *cj)
                if float(np.hypot(*(pts - t).T).max()) <= lim:
                    self.speculative += 1
                    self.m.contains(*cj)  # suspends until it is sensed
                    return True
        return False

    def _link_ahead(self, w: Walk, tip: Vertex, prev: Vertex) -> Vertex | None:
        """The vertex the climb step from ``tip`` lays first whatever the answers it still
        needs, else None (see :func:`first_links`)."""
        firsts = first_links(w, tip, prev, self.m.known)
        if not firsts and self._ahead is not None and self._ahead[0] == len(w.chain):
            return self._ahead[1]  # every answer fails the walk: what was handed out stands
        if len(firsts) != 1:
            return None
        (v,) = firsts
        if v is None or (v[0] - tip[0], v[1] - tip[1]) not in DIRECTION_OF or w.is_used(tip, v):
            return None
        return v

    def _check_folded(self) -> None:
        """The walk never changes what the host has folded: a link handed out ahead and folded
        (the last answer sensed beyond it) is the one the walk lays."""
        a = self._ahead
        if a is None:
            return
        i, v = a
        ch = self.w.chain
        laid = len(ch) > i
        if self._at > i and ((not laid and self._ctx is None) or (laid and ch[i] != v)):
            raise FoldError(f"internal: the online walk changed its chain within the "
                            f"{self._at} vertices folded")
        if laid:
            self._ahead = None


class _Assumed(Membership):
    """Sensed answers, then assumed ones; NeedMembership for the rest."""

    def __init__(self, known: dict):
        self.known = known
        self.assume: dict = {}

    def contains(self, c: int, j: int) -> bool:
        r = self.known.get((c, j))
        if r is None:
            r = self.assume.get((c, j))
            if r is None:
                raise NeedMembership(c, j)
        return r


def first_links(w: Walk, tip: Vertex, prev: Vertex, known: dict, limit: int = 64) -> set:
    """The first vertices the climb step from ``tip`` may lay, over every answer to the
    components it asks about that are not in ``known`` yet (None in the set: more than
    ``limit`` branches, or a branch that returns without a link).

    The step is dry-run on assumed answers (:meth:`Walk.first_link`), branching lazily on the
    questions each branch actually asks, each branch stopped at its first link.  A branch that
    fails (FoldError) is left out: on that answer the fold fails whatever was folded before.

    When the set is one vertex, the host may fold that link before sensing: the walk lays it
    whatever the answers.  That is what brings the walk's questions within the free link's
    reach: a climbing hop across a zig-zag band asks about the component beyond the band
    before the hop's first link (tip -> the apex on the band's far line) is laid, and from the
    apex that component is within reach l, from the tip it is not.  A pattern does not always
    start with the apex (a stacked part above a row whose top edge was left out starts
    straight up), so the link has to be the same in every branch, not assumed.
    """
    hyp = _Assumed(known)
    firsts: set = set()
    todo: list[dict] = [{}]
    branches = 0
    while todo and len(firsts) <= 1:
        branches += 1
        if branches > limit:
            firsts.add(None)
            break
        hyp.assume = todo.pop()
        try:
            firsts.add(w.first_link(lambda: _fold.climb_step(w, tip, prev), hyp))
        except NeedMembership as q:
            key = (q.c, q.j)
            todo += [{**hyp.assume, key: False}, {**hyp.assume, key: True}]
        except FoldError:
            pass  # on that answer the fold fails whatever was folded
    return firsts


# ----------------------------------------------------------------------------------------------
# In-process online fold: the oracle senses points directly (no bus); for tests and the bench.
# ----------------------------------------------------------------------------------------------


def probe_component(frame: LatticeFrame, c: int, j: int, tip: Vertex, sense: Callable,
                    log: list | None = None) -> bool:
    """Sense the feature points of (c, j) nearest first from the tip; in as soon as one is."""
    pts = feature_points(frame, c, j)
    t = frame.vertices_to_world(np.array([tip]))[0]
    dist = np.hypot(*(pts - t).T)
    for k in np.argsort(dist, kind="stable"):
        inside = bool(sense(float(pts[k][0]), float(pts[k][1])))
        if log is not None:
            log.append((c, j, int(k), float(dist[k]) / frame.link_length, inside))
        if inside:
            return True
    return False


def sensing_index(frame: LatticeFrame, c: int, j: int, chain: Sequence, folded: int,
                  reach: float = 1.0) -> int:
    """Where to sense (c, j) from: the first vertex of ``chain[folded - 1:]`` (the folded tip
    and the planned prefix after it, including the link ahead) within reach l of all three
    feature points, else the one nearest to them (fewest links folded on ties).  Only the two
    ends of the component's short diagonal, A(j) and B(j), are within l of all three.  Vertex 0
    is the base (link 1 is the free link, at rest along the base's direction)."""
    lo = max(0, folded - 1)
    V = frame.vertices_to_world(np.asarray(chain[lo:], float))
    pts = feature_points(frame, c, j)
    dmax = np.hypot(V[:, None, 0] - pts[None, :, 0], V[:, None, 1] - pts[None, :, 1]).max(axis=1)
    ok = np.flatnonzero(dmax <= frame.link_length * (reach + 1e-9))
    return lo + int(ok[0] if len(ok) else np.argmin(dmax))


def fold_online(sense: Callable[[float, float], bool], frame: LatticeFrame, *,
                stop: str = "frontier", max_links: int | None = None, lazy: bool = True,
                reach: float = 1.0, tail: bool = True, find_pipes: bool = True,
                pre_swing: bool = True, model=None) -> tuple[OnlineResult, list]:
    """Fold online in process from the base of ``frame`` (:meth:`Base.frame`): ``sense(x, y)``
    is the boundary sensor at a world point.

    ``lazy``: fold only as far along the planned prefix as needed to reach the component.
    The feature points are read in :func:`probe_order` as the online host reads them (the
    actuator of ``model``, a ``link_spec.LinkParams``; ``pre_swing`` as the host's), so the
    probe log is the host's.
    Returns the result and the probe log ``[(c, j, feature index, distance from tip / l,
    inside), ...]``; raises FoldError (PlacementError, PipeError, HoleCoveredError) as the walk
    does, with ``links_folded`` (the links the chain had folded when the walk halted) and
    ``links_planned`` set on it.
    """
    act = (model or LinkParams()).actuator
    folder = OnlineFolder(frame, stop=stop, max_links=max_links, reach=reach, tail=tail,
                          find_pipes=find_pipes)
    log: list = []
    folded = 1
    held: tuple[int, float] = (0, 0.0)  # the link held at its last probe's aim, and the aim
    while True:
        try:
            r = folder.step()
        except FoldError as e:
            e.links_folded = folded - 1
            e.links_planned = len(folder.w.chain) - 1
            raise
        if isinstance(r, OnlineResult):
            r.stats["probes"] = len(log)
            r.stats["probe_reach_violations"] = sum(1 for e in log if e[3] > 1.0 + 1e-9)
            r.stats["probe_reach_max"] = max((e[3] for e in log), default=0.0)
            return r, log
        k = sensing_index(frame, r.c, r.j, r.chain, folded) if lazy else len(r.chain) - 1
        node = k + 1
        start = held[1] if held[0] == node else 0.0
        cover = fold_cover_s(r.chain, k, held[1] if held[0] == k else 0.0, act.move_time,
                             act.settle_time_s) if pre_swing and folded <= k else 0.0
        folded = max(folded, k + 1)
        aims = probe_order(station_aims(frame, r.chain, k, r.c, r.j), act.move_time, start,
                           cover)
        inside = False
        for a in aims:
            held = (node, round(a.aim_deg, 2))
            pt = feature_points(frame, r.c, r.j)[a.feature]
            inside = bool(sense(float(pt[0]), float(pt[1])))
            log.append((r.c, r.j, a.feature, a.station, inside))
            if inside:
                break
        folder.answer(r.c, r.j, inside, at=folded)


def compare_chains(online: list, offline: list) -> dict:
    """identical / offline is a prefix of online / extra links."""
    on = [tuple(map(int, v)) for v in online]
    off = [tuple(map(int, v)) for v in offline]
    prefix = len(on) >= len(off) and on[: len(off)] == off
    common = 0
    for a, b in zip(on, off, strict=False):
        if a != b:
            break
        common += 1
    return {"identical": on == off, "offline_is_prefix": prefix,
            "extra_links": len(on) - len(off), "common_prefix_links": max(0, common - 1)}


@dataclass(frozen=True)
class StationAim:
    """One station probe: the free link swings ``aim_deg`` from straight on (relative to the
    link it hangs from) and reads its sensor strip ``station`` link lengths from the hinge."""

    feature: int       # which of the component's three feature points (0..2)
    aim_deg: float     # in (-180, 180]
    station: float     # distance from the hinge / l


def station_aims(frame: LatticeFrame, chain: Sequence, at: int, c: int,
                 j: int) -> list[StationAim]:
    """The probes that sense component (c, j) from chain vertex ``at`` (folded): its feature
    points nearest first, each as the free link's swing and sensor station.  From the base
    (``at`` 0) the swing is relative to the base's direction (link 1 at rest, to B(-1))."""
    pts = feature_points(frame, c, j)
    if at == 0:
        W = frame.vertices_to_world(np.asarray([A(*START), B(START[0], START[1] - 1)], float))
        W = np.array([2 * W[0] - W[1], W[0]])  # (a point behind the base, the base)
    else:
        W = frame.vertices_to_world(np.asarray([chain[at - 1], chain[at]], float))
    tip = W[1]
    base_dir = math.degrees(math.atan2(W[1][1] - W[0][1], W[1][0] - W[0][0]))
    dist = np.hypot(*(pts - tip).T)
    aims = []
    for k in np.argsort(dist, kind="stable"):
        dx, dy = pts[k] - tip
        aim = (math.degrees(math.atan2(dy, dx)) - base_dir + 180.0) % 360.0 - 180.0
        aims.append(StationAim(int(k), aim, float(dist[k]) / frame.link_length))
    return aims


def probe_order(aims: Sequence[StationAim], move_time: Callable[[float], float],
                start_deg: float = 0.0, covered_s: float = 0.0) -> list[StationAim]:
    """The order in which to swing through a component's stations (``aims``, nearest first):
    the one whose swings take least time when every point is out (the component out, all of
    them read), each swing from the last aim (``start_deg`` where the link is held; 0 is
    straight on), the first one counted only beyond ``covered_s`` (the pre-swing runs while
    the fold before it moves: docs/online.md, "Sensor model"); ``move_time(deg)`` is the
    actuator's rest-to-rest move (``link_spec.ActuatorParams.move_time``).  Ties keep nearest
    first.  From a short diagonal's end the three points are 30 degrees apart with the
    midpoint in the middle: nearest first swings to the midpoint, then 30 and 60 degrees; a
    sweep from the end nearer ``start_deg`` swings 30 and 30, and its first swing is longer,
    which the fold before hides."""
    best: tuple[float, int] | None = None
    order = list(aims)
    for n, perm in enumerate(_PERMS[len(aims)]):
        t, at = 0.0, start_deg
        for i, x in enumerate(perm):
            a = round(aims[x].aim_deg, 2)  # as commanded (0.01 degree)
            sw = move_time(a - at)
            t += max(0.0, sw - covered_s) if i == 0 else sw
            at = a
        key = (round(t, 9), n)
        if best is None or key < best:
            best = key
            order = [aims[x] for x in perm]
    return order


_PERMS = {n: list(itertools.permutations(range(n))) for n in range(4)}


def _fold_angle(chain: Sequence[Vertex], k: int) -> float | None:
    """Node ``k``'s fold angle (degrees) when ``chain`` has its vertex ``k``, else None."""
    if k >= len(chain) or k < 1:
        return None
    if k == 1:
        return 0.0
    return 60.0 * turn_code(direction(chain[k - 2], chain[k - 1]),
                            direction(chain[k - 1], chain[k]))


def fold_cover_s(chain: Sequence[Vertex], k: int, start_deg: float,
                 move_time: Callable[[float], float], settle_s: float) -> float:
    """How long node ``k``'s fold moves and settles (from ``start_deg``): the time a pre-swing
    of link ``k + 1`` runs under it (the latch's, where it has one, not counted)."""
    angle = _fold_angle(chain, k)
    return 0.0 if angle is None else move_time(angle - start_deg) + settle_s

"""The fold walk: a single chain that folds the sub-lattice while walking its boundary.

This is Algorithm 1 of the paper, built so that every decision comes from one question asked
through :class:`~host_planner.sublattice.Membership`: *is parallelogram component (c, j) in the
sub-lattice?*  Lattice conventions are those of :mod:`host_planner.lattice`.

How the walk works (docs/folding.md has the pictures)
-----------------------------------------------------
* The chain starts at the left-downmost strip and folds it completely (the *fresh strip* order:
  after every link at most one vertex is nonrigid).
* From then on the free end walks **counter-clockwise around the folded structure** (the
  structure on its left), exactly like the paper's walk along the boundary.  Walking over parts
  that are already folded is *climbing*: each boundary edge ``u -> w`` is climbed by a hop
  ``u -> v -> w`` through the lattice point ``v`` just outside it (one new triangle, the new
  vertex fixed at once).  Climbing never uses an edge that belongs to the sub-lattice.
* When the next hop would use an edge that belongs to an unfolded part of the sub-lattice, the walk
  has *reached* a strip and folds it there, completely as far as it can be reached from the
  folded neighbour, with one of three patterns:

  - **zig-zag then strip** (walking left to right, up the east side of the folded strip P, or,
    rotated by 180 degrees, right to left down the west side): the zig-zag binding P to the new
    strip X is laid going up (placing X's near line), then X's rows beside P are folded going
    down the far line, up it, and down the near line, ending back at the zig-zag's foot.
  - **stacked part** (the part of a strip above a folded part of it, reached when climbing over
    the top): the fresh order continued upwards from the folded part's top edge.
  - **hanging part** (the part below a folded part, reached when climbing under the bottom): the
    fresh order downwards from the folded part's bottom edge.

  The two length cases of the paper (Figs. 9 and 11: the new strip longer than its neighbour in
  the down direction) are the hanging and stacked parts.

Everything after a pattern is again climbing, so the chain always stays on the boundary of what is
folded.  The walk keeps its own incremental rigidity bookkeeping and refuses (``FoldError``) to
emit a link that would leave two vertices nonrigid; :mod:`host_planner.verify` re-checks every plan
independently.

The 180-degree rotation ``R(i, Y) = (1 - i, 1 - Y)`` maps strips onto strips (component
``(c, j)`` onto ``(-c, -j)``), so each pattern is written once, for one orientation.
"""
from __future__ import annotations

import itertools
import operator
from collections import ChainMap
from collections.abc import Callable, Iterable, MutableMapping
from dataclasses import dataclass, field

from .errors import PlannerError
from .lattice import DIRECTION_OF, DIRECTIONS, LatticeFrame, Vertex
from .pockets import in_pocket, outer_side, wedge_link
from .seams import close_at_end

__all__ = ["FoldError", "FoldResult", "Walk", "climb_step", "fold_components", "plan_fold"]

_BIT = tuple(1 << d for d in range(6))
_RBIT = tuple(1 << ((d + 3) % 6) for d in range(6))


class FoldError(PlannerError):
    """The walk cannot continue (a configuration the patterns do not handle at this l)."""

    #: set by :func:`fold_shape` on the way out (the planner's retries read them)
    pair_past_chances: int = 0
    pair_beyond: int = 0
    #: set by :func:`fold_components`: the pair (:attr:`Walk.fans`) whose fan the walk was
    #: stuck at, or None (the planner walks again without that pair)
    fan: tuple[bool, int, int] | None = None
    #: set by the online driver: the links folded and planned when the walk halted
    links_folded: int | None = None
    links_planned: int | None = None


class _FirstLink(Exception):
    """Raised by a dry run's first link (:meth:`Walk.first_link`)."""

    def __init__(self, vertex: Vertex):
        super().__init__(vertex)
        self.vertex = vertex


def _dry_step(v, label=None):
    """``Walk.step`` during a dry run: the first link ends it."""
    raise _FirstLink(tuple(v))


def _dry_run(vs, label=None):
    """``Walk.run`` during a dry run."""
    for v in vs:
        raise _FirstLink(tuple(v))


@dataclass
class FoldResult:
    chain: list[Vertex]  # lattice vertices p0..pN
    labels: list[str]  # one per link
    stats: dict = field(default_factory=dict)
    outside_links: list[int] = field(default_factory=list)  # Walk.outside_links


_OUTSIDE_LABELS = frozenset(("climb", "connector"))


def _ident(v: Vertex) -> Vertex:
    return v


def _rot(v: Vertex) -> Vertex:
    return (1 - v[0], 1 - v[1])


def A(x: int, k: int) -> Vertex:
    """Left-line point of column x at height k (in units of l)."""
    return (2 * x, 2 * k)


def B(x: int, k: int) -> Vertex:
    """Right-line point of column x at height k + 1/2."""
    return (2 * x + 1, 2 * k + 1)


class Walk:
    """State of one fold: the chain, which edges are used, which vertices are rigid."""

    def __init__(self, membership, max_links: int | None = None, pair: bool = False,
                 batch: bool = False, pair_past: bool = False, pair_on: int = 0):
        self.m = membership
        # a junction whose neighbour ends below the strip's top goes on folding both together
        # (_paired_on): 0 never, 1 when the strip ends no later than the neighbour, 2 always
        # (lower climbing, but more walks meet a dead end: the planner walks 2 first, then 1
        # at the same offset).  It asks about the neighbour two rows ahead of the tip, so the
        # online walk, whose questions are probes from the tip, leaves it at 0.
        self.pair_on = pair_on
        self.pair_beyond = 0  # pairs that only pair_on 2 folds (none: 1 would walk the same)
        # pairs that pair_on 2 folds beyond N's end: N's top-right corner -> the pair (rotated,
        # N's column, first row; pattern coordinates); and the pairs not to fold (the
        # planner's walk again after one left a fan the walk was stuck at: _pair_fan)
        self.fans: dict[Vertex, tuple[bool, int, int]] = {}
        self.no_pair: frozenset[tuple[bool, int, int]] = frozenset()
        self.avoid_fans = False  # no pair_on 2 pair where S goes on one row past N's end
        self.fans_avoided = 0  # pairs so not made
        # fold a stacked part that runs on past a hole together with the strip beginning beside
        # it (_paired_past): a last resort of the planner's, which tries every offset and pipe
        # choice without it first (where it is not needed it can lead the walk astray later:
        # the built-in annulus at 10^6 links got 'climbing stuck' with it)
        self.pair_past = pair_past
        self.pair_past_chances = 0  # times it would have applied while off (the planner's retry)
        # lay a junction's rows in bulk (:func:`_junction_rows`): for offline walks only, whose
        # questions need not be asked from where the tip is (an online walk's are probes)
        self.batch = batch
        # fold a stacked part together with the unfolded strip beside it (paired_part); on for
        # shapes with holes only: its question about the strip beside is out of a probe's reach
        # from the tip, and without holes it does not change how often the walk succeeds
        self.pair = pair
        self.chain: list[Vertex] = []
        self.labels: list[str] = []
        self.adj: dict[Vertex, int] = {}  # bitmask of used directions at a vertex
        self.rigid: set[Vertex] = set()
        self.pending: Vertex | None = None
        self.pending_from: Vertex = (0, 0)  # the vertex before pending, read only while it is set
        self.folded: set[tuple[int, int]] = set()
        self.max_links = max_links
        self._cache: MutableMapping[tuple[int, int], bool] = {}  # a dry run's: a ChainMap
        self.patterns = {"fresh": 0, "zigzag+strip": 0, "stacked": 0, "hanging": 0, "paired": 0}
        # pipe id -> (column, lo, hi, mouth), open
        self.pipes: dict[int, tuple[int, int, int, int]] = {}
        # component -> id of the open pipe it is in
        self.pipe_cells: dict[tuple[int, int], int] = {}
        # pipe rows left open (next to a hole, at a mouth)
        self.dropped: set[tuple[int, int]] = set()
        # links k (chain[k-1] -> chain[k]) that may lie outside the sub-lattice: climbing and
        # connector links (always laid by step); the planner measures how far outside they go
        self.outside_links: list[int] = []
        self.slits = 0  # slits whose mouth the walk linked across (_pocket_ahead)
        self.walled_in = 0  # junctions that left their bottom edge out (_foot_walled_in)
        self.apex_junctions = 0  # junctions from outside ending on the apex (_up_from_apex)

    # --- membership ---------------------------------------------------------------------------
    def inside(self, c: int, j: int) -> bool:
        """In the sub-lattice (membership, asked once).  A pipe row left open by
        :func:`close_pipe` is not, from then on: it stays open (``Walk.dropped``), part of the
        hole or of a notch of the outer boundary, and the walk climbs past it (it used to be
        folded later as a strip, counted twice, and the walk stopped one component short)."""
        key = (c, j)
        r = self._cache.get(key)
        if r is None:
            r = bool(self.m.contains(c, j))
            self._cache[key] = r
        return r

    def unfolded(self, c: int, j: int) -> bool:
        key = (c, j)
        return self.inside(c, j) and key not in self.folded and key not in self.pipe_cells

    def live(self, c: int, j: int) -> bool:
        """In the sub-lattice and not in a pipe still open."""
        return self.inside(c, j) and (c, j) not in self.pipe_cells

    def to_fold(self, c: int, j: int) -> bool:
        """In the sub-lattice and not folded, pipe or not (a pipe's diagonals are not climbed)."""
        return self.inside(c, j) and (c, j) not in self.folded

    # --- emitting links -----------------------------------------------------------------------
    def start(self, p0: Vertex) -> None:
        self.chain = [p0]
        self.rigid = {p0}

    @property
    def tip(self) -> Vertex:
        return self.chain[-1]

    def step(self, v: Vertex, label: str) -> None:
        """Lay one link from the tip to lattice vertex v, keeping the rigidity bookkeeping."""
        chain = self.chain
        u = chain[-1]
        d = DIRECTION_OF.get((v[0] - u[0], v[1] - u[1]))
        if d is None:
            raise FoldError(f"internal: {u} -> {v} is not a lattice edge")
        adj = self.adj
        mu = adj.get(u, 0)
        if mu >> d & 1:
            raise FoldError(f"internal: lattice edge {u}-{v} used twice (link {len(chain)})")
        if self.max_links is not None and len(chain) > self.max_links:
            raise FoldError(f"fold exceeds {self.max_links} links")
        adj[u] = mu | _BIT[d]
        adj[v] = adj.get(v, 0) | _RBIT[d]
        rigid = self.rigid
        if v in rigid:
            p = self.pending
            if p is not None:
                if p != u:
                    raise FoldError(f"internal: pending vertex {p} is not the tip")
                a = self.pending_from
                if v[0] - u[0] == u[0] - a[0] and v[1] - u[1] == u[1] - a[1]:
                    raise FoldError(f"internal: straight joint at {u} would leave it nonrigid")
                rigid.add(u)
                self.pending = None
        elif len(chain) == 1:
            rigid.add(v)  # the first link is the initial rigid body
        else:
            if self.pending is not None:
                raise FoldError(
                    f"internal: link {len(chain)} to new vertex {v} while {self.pending} is "
                    "nonrigid"
                )
            self.pending = v
            self.pending_from = u
        chain.append(v)
        self.labels.append(label)
        if label in _OUTSIDE_LABELS:
            self.outside_links.append(len(chain) - 1)

    def run(self, vs, label: str) -> None:
        """``step`` for each vertex of ``vs`` in turn (the same checks, without a call per link)."""
        if label in _OUTSIDE_LABELS:
            for v in vs:
                self.step(v, label)
            return
        chain = self.chain
        if len(vs) > 3:
            if self.pending is not None:  # the first link fixes the tip, the rest may be plain
                self.run(vs[:1], label)
                vs = vs[1:]
            # all but the last, which may be new (a far line's foot B(a-1)): the loop lays it
            if self.pending is None and self._run_line(vs[:-1], label):
                vs = vs[-1:]
        labels = self.labels
        adj = self.adj
        rigid = self.rigid
        dof = DIRECTION_OF
        for v in vs:
            u = chain[-1]
            d = dof.get((v[0] - u[0], v[1] - u[1]))
            mu = adj.get(u, 0)
            if d is None or mu >> d & 1 or len(chain) == 1 or self.max_links is not None:
                self.step(v, label)  # the rare cases, with their messages
                continue
            adj[u] = mu | _BIT[d]
            adj[v] = adj.get(v, 0) | _RBIT[d]
            if v in rigid:
                p = self.pending
                if p is not None:
                    a = self.pending_from
                    if p != u or (v[0] - u[0] == u[0] - a[0] and v[1] - u[1] == u[1] - a[1]):
                        adj[u] = mu
                        chain_len = len(chain)
                        raise FoldError(f"internal: link {chain_len} leaves {p} nonrigid")
                    rigid.add(u)
                    self.pending = None
            else:
                if self.pending is not None:
                    raise FoldError(
                        f"internal: link {len(chain)} to new vertex {v} while {self.pending} is "
                        "nonrigid"
                    )
                self.pending = v
                self.pending_from = u
            chain.append(v)
            labels.append(label)

    def _run_line(self, vs, label: str) -> bool:
        """:meth:`run`'s bulk case, laid at once: ``vs`` a straight line on from the tip (a
        junction's far line coming down), every vertex of it rigid already and nothing pending,
        so every link is plain (each fixes nothing, the joints need no check) once no edge of
        the line is used yet.  ``vs`` is not empty.  Returns False, changing nothing, when
        ``vs`` is not such a line (:meth:`run` then lays it link by link, with its checks and
        messages)."""
        chain = self.chain
        if len(chain) == 1 or self.max_links is not None:
            return False
        u = chain[-1]
        v = vs[0]
        d = DIRECTION_OF.get((v[0] - u[0], v[1] - u[1]))
        if d is None:
            return False
        dx, dy = DIRECTIONS[d]
        n = len(vs)
        xs = range(v[0], v[0] + dx * n, dx) if dx else itertools.repeat(v[0], n)
        ys = range(v[1], v[1] + dy * n, dy) if dy else itertools.repeat(v[1], n)
        line = list(zip(xs, ys, strict=False))
        if line != list(vs) or not self.rigid.issuperset(line):
            return False
        adj = self.adj
        pts = [u, *line]
        old = list(map(adj.get, pts, itertools.repeat(0)))
        if any(map(operator.and_, old[:-1], itertools.repeat(_BIT[d]))):
            return False  # an edge used twice: run's own loop says where
        both = _BIT[d] | _RBIT[d]
        adj[u] = old[0] | _BIT[d]
        adj.update(zip(line, map(operator.or_, old[1:-1], itertools.repeat(both)), strict=False))
        adj[line[-1]] = old[-1] | _RBIT[d]
        chain += line
        self.labels += itertools.repeat(label, n)
        return True

    # --- dry runs ------------------------------------------------------------------------------
    def first_link(self, step: Callable[[], object], membership) -> Vertex | None:
        """Dry run: ``step()`` with ``membership`` answering the walk's questions, stopped at
        its first link.  Returns the vertex it would lay first, or None when it returns without
        laying one; its other exceptions (a question ``membership`` cannot answer, FoldError)
        propagate.  The walk is unchanged afterwards: nothing of a step changes before its first
        link (checked), and the answers read during the dry run are not kept in the memo."""
        before = (
            len(self.chain),
            len(self.folded),
            len(self.rigid),
            len(self.adj),
            self.pending,
            sum(self.patterns.values()),
        )
        m, cache = self.m, self._cache
        self.m, self._cache = membership, ChainMap({}, cache)  # reads fall through, writes stay
        vars(self).update(step=_dry_step, run=_dry_run)  # instance attributes shadow the methods
        try:
            step()
            return None
        except _FirstLink as e:
            return e.vertex
        finally:
            self.m, self._cache = m, cache
            del self.step, self.run
            if (
                len(self.chain),
                len(self.folded),
                len(self.rigid),
                len(self.adj),
                self.pending,
                sum(self.patterns.values()),
            ) != before:
                raise RuntimeError("internal: the dry run of a climb step changed the walk")

    @property
    def counts(self) -> dict:
        from collections import Counter

        out: dict[str, int] = {"strip": 0, "zigzag": 0, "climb": 0, "connector": 0}
        for lab, n in Counter(self.labels).items():
            k = lab.split(":", 1)[0]
            out[k] = out.get(k, 0) + n
        return out

    def path(self, vs: Iterable[Vertex], label: str) -> None:
        for v in vs:
            self.step(v, label)

    def is_used(self, u: Vertex, v: Vertex) -> bool:
        d = DIRECTION_OF.get((v[0] - u[0], v[1] - u[1]))
        return d is not None and bool(self.adj.get(u, 0) >> d & 1)

    # --- which edges belong to the unfolded sub-lattice ----------------------------------------
    def reserved(self, u: Vertex, v: Vertex) -> bool:
        """Does edge u-v belong to a strip or zig-zag that is not folded yet?"""
        if u > v:
            u, v = v, u
        if u[0] == v[0]:  # vertical: belongs to the strip band of its line
            i = u[0]
            c = i >> 1
            k = (u[1] >> 1) if i % 2 == 0 else ((u[1] + 1) >> 1)
            # left line A(k)-A(k+1): lv(k) of comp k; right line B(k-1)-B(k): rv(k) of comp k
            # (a pipe's verticals are free: the walk climbs along them on its way to the hole)
            return self.unfolded(c, k)
        lo = min(u[0], v[0])
        a, b = (u, v) if u[0] == lo else (v, u)  # a on line lo, b on line lo+1
        if lo % 2 == 0:  # strip band of column c = lo/2: a is an A point, b a B point
            c = lo >> 1
            ka = a[1] >> 1
            kb = (b[1] - 1) >> 1
            if kb == ka:  # diag(k)
                return self.to_fold(c, ka)
            # A(k)-B(k-1): bottom of comp k, top of comp k-1
            return self.to_fold(c, ka) or self.to_fold(c, ka - 1)
        # zig-zag band between column c (right line lo = 2c+1) and column c+1 (left line)
        c = (lo - 1) >> 1
        kb = (a[1] - 1) >> 1
        ka = b[1] >> 1
        rows = (kb,) if ka == kb else (kb, kb + 1)
        near = self.chain[-1][0] > lo  # the tip is on column c+1's side: ask about that one first
        for r in rows:
            p, q = ((c + 1, r), (c, r)) if near else ((c, r), (c + 1, r))
            if self.live(*p) and self.live(*q):
                if (c, r) not in self.folded or (c + 1, r) not in self.folded:
                    return True
        return False

    # --- the outer boundary ---------------------------------------------------------------------
    def prev_boundary(self, u: Vertex, nxt: Vertex) -> Vertex:
        """The vertex before u on the outer boundary when nxt follows it (next_boundary
        backwards)."""
        fwd = DIRECTION_OF[(nxt[0] - u[0], nxt[1] - u[1])]
        mask = self.adj.get(u, 0)
        for k in range(1, 6):
            d = (fwd + k) % 6
            if mask >> d & 1:
                dx, dy = DIRECTIONS[d]
                return (u[0] + dx, u[1] + dy)
        return nxt

    def next_boundary(self, u: Vertex, prev: Vertex) -> Vertex:
        """Next vertex after u on the outer boundary walked counter-clockwise (structure on the
        left)."""
        rev = DIRECTION_OF[(prev[0] - u[0], prev[1] - u[1])]
        mask = self.adj.get(u, 0)
        for k in range(1, 6):
            d = (rev - k) % 6
            if mask >> d & 1:
                dx, dy = DIRECTIONS[d]
                return (u[0] + dx, u[1] + dy)
        return prev


# --------------------------------------------------------------------------------------------
# Patterns, each written in one orientation; ``f`` maps pattern coordinates to the lattice.
# --------------------------------------------------------------------------------------------


def fresh_strip(w: Walk, x: int, lo: int, hi: int) -> None:
    """Fold strip (x, lo..hi) from nothing, starting at its bottom-left A(lo); ends at B(hi)."""
    lab = f"strip:{x},{lo}"
    w.start(A(x, lo))
    w.path([B(x, lo - 1), B(x, lo), A(x, lo)], lab)
    for k in range(lo, hi):
        w.path([A(x, k + 1), B(x, k), B(x, k + 1), A(x, k + 1)], lab)
    w.path([A(x, hi + 1), B(x, hi)], lab)
    for k in range(lo, hi + 1):
        w.folded.add((x, k))


def _slabel(f: Callable, x: int, j: int) -> str:
    """Label of strip column x's part starting at row j (pattern coordinates -> the lattice)."""
    c, k = _real(f, x, j)
    return f"strip:{c},{k}"


def _zlabel(f: Callable, x: int, j: int) -> str:
    """Label of the zig-zag between columns x and x+1 starting at row j (pattern coordinates)."""
    if f is _ident:
        return f"zigzag:{x}|{x + 1},{j}"
    return f"zigzag:{-x - 1}|{-x},{-j}"


def junction(
    w: Walk,
    f: Callable,
    unf: Callable,
    fol: Callable,
    mark: Callable,
    x: int,
    a: int,
    outside: bool = False,
):
    """Zig-zag up the east side of column x-1 binding column x, folding the rows they share.

    Pattern coordinates: the tip is at Bp(a-1) = B(x-1, a-1) (or, ``outside``, at A(x, a-1) on a
    climbing layer); column x-1's right line is rigid from row a-1 up.  Going up, each row k adds
    the zig-zag point A(k+1) and the strip point B(k) (``A(k) Bp(k) A(k+1) A(k) B(k) A(k+1)``); the
    question "does the shared part go on at row k+1?" is asked with the tip at A(k+1), next to the
    component.  At the top the far line is closed and the chain comes straight down it, ending at
    A(x, a), the zig-zag's foot.  The top edge A(b+1)B(b) is left to the part above.  When the
    zig-zag's last edge was laid by a neighbouring junction (A(b+1) rigid), the top is A(b+1) B(b).
    Returns (tip, previous boundary vertex).
    """
    zl, sl = _zlabel(f, x - 1, a), _slabel(f, x, a)
    step = w.step
    if f is _ident:
        Z = lambda p: step(p, zl)  # noqa: E731
        S = lambda p: step(p, sl)  # noqa: E731
    else:
        Z = lambda p: step(f(p), zl)  # noqa: E731
        S = lambda p: step(f(p), sl)  # noqa: E731
    used = lambda p, q: w.is_used(f(p), f(q))  # noqa: E731
    u0 = w.tip
    before = w.chain[-2] if len(w.chain) > 1 else u0
    if used(B(x - 1, a), A(x, a + 1)):
        if f(A(x, a + 1)) not in w.rigid:
            raise FoldError(f"internal: zig-zag top at column {x} row {a} used but not rigid")
        if f(B(x, a)) in w.rigid and not used(A(x, a + 1), B(x, a)):
            # one shared row under a folded row: fold it like the top of a hanging part and go on
            # down the rows below it, if any (the row's diagonal and a zig-zag edge stay out)
            if outside:
                w.step(f(A(x, a)), "connector")
            else:
                Z(A(x, a))
            for q in (A(x, a + 1), B(x, a), B(x, a - 1), A(x, a)):
                S(q)
            mark(x, a)
            if unf(x, a - 1):
                lo, end = hanging_part(w, f, unf, x, a - 1, mark)
                w.patterns["hanging"] += 1
                return end or (f(A(x, lo)), f(A(x, lo + 1)))
            return f(A(x, a)), (u0 if outside else f(B(x - 1, a - 1)))
        if outside:
            return None
        Z(A(x, a))
        for q in (A(x, a + 1), B(x, a), A(x, a), B(x, a - 1), B(x, a)):
            S(q)
        mark(x, a)
        return f(B(x, a)), f(B(x, a - 1))
    if outside:
        w.step(f(A(x, a)), "connector")
    else:
        Z(A(x, a))
    k = a
    xl, xr, xp = 2 * x, 2 * x + 1, 2 * x - 1  # the strip's near and far lines, the neighbour's line
    while True:
        if w.batch and k > a:
            k = _junction_rows(w, f is not _ident, x, k, zl, sl)
        if used(B(x - 1, k), A(x, k + 1)):  # the junction above laid the top already
            S(A(x, k + 1))
            S(B(x, k))
            break
        if f is _ident:
            w.run(((xp, 2 * k + 1), (xl, 2 * k + 2)), zl)
        else:
            Z((xp, 2 * k + 1))
            Z((xl, 2 * k + 2))
        if fol(x - 1, k + 1) and unf(x, k + 1):
            if f is _ident:
                w.run(((xl, 2 * k), (xr, 2 * k + 1), (xl, 2 * k + 2)), sl)
            else:
                S((xl, 2 * k))
                S((xr, 2 * k + 1))
                S((xl, 2 * k + 2))
            k += 1
            continue
        if w.pair_on and _pair_on_fits(w, f, unf, x - 1, k + 1):
            # the neighbour ends here but goes on unfolded beside the strip: fold both on
            # together (without it the strip would end at row k, and every junction east of it
            # too: a staircase whose parts above are folded a lap later, climbed over twice)
            S((xl, 2 * k))
            S((xr, 2 * k + 1))
            S((xl, 2 * k + 2))
            first = k + 1
            k = _paired_on(w, f, unf, x - 1, k + 1, mark, (_slabel(f, x - 1, k + 1), sl, zl))
            w.patterns["paired"] += 1
            w.fans[f(B(x - 1, k))] = (f is not _ident, x - 1, first)
            break
        if k == a:
            end = _one_row(w, f, x, a, sl)
            mark(x, a)
            return end if end else (f(A(x, a + 1)), f(B(x, a)))
        S(A(x, k))
        S(B(x, k))
        break
    b = k
    if f is _ident:  # down the far line to B(a-1)
        w.run(list(zip(itertools.repeat(xr), range(2 * b - 1, 2 * a - 3, -2))), sl)
        w.folded.update(zip(itertools.repeat(x), range(a, b + 1)))
    else:
        # _rot((xr, 2j + 1)) for j = b-1 .. a-1
        w.run(list(zip(itertools.repeat(1 - xr), range(2 - 2 * b, 4 - 2 * a, 2))), sl)
        w.folded.update(zip(itertools.repeat(-x), range(-a, -b - 1, -1)))
    if outside:
        if w.is_used(u0, f(B(x, a - 1))):
            return _up_from_apex(w, f(B(x, a - 1)))
        # back to the climbing layer: B(a-1) is fixed by A(a-1), the bottom edge stays out, and
        # the walk goes on from where it came up
        w.step(u0, "connector")
        return u0, before
    out = _foot_walled_in(w, f(B(x, a - 1)), f(A(x, a)))
    if out is not None:
        return out
    S(A(x, a))
    return f(A(x, a)), f(B(x - 1, a - 1))


def _up_from_apex(w: Walk, b: Vertex) -> tuple[Vertex, Vertex]:
    """A junction reached from outside (the tip A(a-1) on a climbing layer) whose far line has
    come down to B(a-1) = ``b``, the climbing apex the walk came over to the tip (the strip's
    column has a one-row gap below its foot: the deep comb at 45 degrees).  Nothing is
    pending; the rhombus A(a-1) B(a-1) B(a) A(a) stays unbraced (its diagonal, the strip's
    bottom edge, is left out), and the walk goes on from ``b`` up the strip's far line, round
    the outside.  Returns (tip, previous boundary vertex)."""
    p = outer_side(w, b)
    if p is None:
        raise FoldError(f"internal: the junction's far line came down to {b}, walled in")
    w.apex_junctions += 1
    return b, p


def _foot_walled_in(w: Walk, b: Vertex, foot: Vertex):
    """The far line has come down to B(a-1) = ``b``, which was on the structure already (a
    climbing apex, nothing pending): would the last link, the strip's bottom edge to the
    zig-zag's ``foot``, be laid inside a pocket (:mod:`host_planner.pockets`)?

    That happens where the strip's end touches a climbing layer that went round a gap of the
    sub-lattice beside it: the far line, reaching the layer, walls the gap in, and the walk,
    going on from the foot, would go round the gap and stand walled in ('climbing stuck': the
    fine gear at r/4, 15 and 105 degrees).  Then the bottom edge stays out (the gap, one face of
    the structure) and the walk goes on from ``b`` round the outside.  Returns (tip, previous
    boundary vertex), or None to lay the bottom edge as usual.
    """
    if w.pending is not None:
        return None  # b is new: the bottom edge fixes it
    if not in_pocket(w, wedge_link(w, b, foot), b):
        return None
    p = outer_side(w, b)
    if p is None:
        return None
    w.walled_in += 1
    return b, p


def _pair_on_fits(w: Walk, f: Callable, unf: Callable, x: int, k: int) -> bool:
    """Can row k of column x (N, folded up to row k-1, unfolded above) be folded together with
    row k of column x+1 (S) beside it (:func:`_paired_on`)?  The tip is at A(x+1, k), pending:
    the zig-zag's last point of a junction up S's west side, whose row k-1 comes next.  Asks
    about N two rows ahead of the tip (offline walks: :attr:`Walk.pair_on`)."""
    if w.pipe_cells or w.tip != f(A(x + 1, k)) or w.pending != w.tip:
        return False
    if w.no_pair and (f is not _ident, x, k) in w.no_pair:
        return False
    if f(B(x + 1, k - 1)) in w.adj or not _pair_row_free(w, f, unf, x, k):
        return False
    # S must not go on beyond N's end: N's last row, paired, would leave a pocket beside S's
    # next row, and left unfolded it would have its bottom edge laid, which no pattern reaching
    # it from the side expects
    j = k + 1
    while unf(x + 1, j):
        if not unf(x, j):
            w.pair_beyond += 1  # (only pair_on 2 pairs here)
            if w.avoid_fans and w.pair_on > 1 and not (unf(x + 1, j + 1) and not unf(x, j + 1)):
                # S goes on one row beyond N's end: such pairs leave the fan of _pair_fan
                # (855 of 855 fans the deep comb's walks were stuck at, at 45 and 60 degrees)
                w.fans_avoided += 1
                return False
            return w.pair_on > 1
        j += 1
    return True


def _pair_row_free(w: Walk, f: Callable, unf: Callable, x: int, k: int) -> bool:
    """:func:`_paired_on`'s row k: N's row k-1 is folded (A_N(k), B_N(k-1) rigid), both go on
    at row k, the four points the row lays are new (so no edge is laid twice), and, when N
    ends at row k while S goes on, the row is left to S alone: N's top would leave a pocket
    one point wide beside S's next row."""
    if f(A(x, k)) not in w.rigid or f(B(x, k - 1)) not in w.rigid:
        return False
    if any(f(p) in w.adj for p in (B(x, k), A(x, k + 1), A(x + 1, k + 1), B(x + 1, k))):
        return False
    if not (unf(x, k) and unf(x + 1, k)):
        return False
    if unf(x, k + 1) or not w.inside(*_real(f, x + 1, k + 1)):
        return True
    w.pair_beyond += 1
    return w.pair_on > 1


def _paired_on(w: Walk, f: Callable, unf: Callable, x: int, k: int, mark: Callable, labels) -> int:
    """A junction up the west side of column x+1 (S) whose neighbour, column x (N), is folded
    only up to row k-1 and goes on unfolded beside S: N's and S's rows are folded together from
    row k up, as :func:`_paired_rows` folds them (N's east-line verticals stay out: one unbraced
    rhombus per row), while :func:`_pair_row_free`.  The tip is at A(x+1, k), S's row k-1 just
    laid; returns the last row c, the tip at B(x+1, c) pending (the junction comes down S's far
    line from there and fixes it).  After a previous helper's paired rows (planner2's stash)."""
    return _pair_rows(w, f, x, k, mark, labels, lambda j: _pair_row_free(w, f, unf, x, j))


def _junction_rows(w: Walk, rotated: bool, x: int, k: int, zl: str, sl: str) -> int:
    """:func:`junction`'s rows k, k+1, ... laid in bulk while they go on; returns the first row
    not laid.

    Row k is ``Bp(k) A(k+1) A(k) B(k) A(k+1)`` with the tip at A(k) (pattern coordinates,
    ``rotated``: the 180-degree frame).  It is laid when the shared part goes on (column x-1
    folded and column x unfolded at row k+1: the questions junction asks, all at once, which an
    offline walk may) and the row is plain: A(k) the rigid tip with nothing pending, Bp(k) rigid
    with its edge to A(k) free, A(k+1) and B(k) new vertices.  Then each new vertex is fixed by
    the next link and no edge is used twice, so no check of :meth:`Walk.run` could fail and the
    bookkeeping is updated directly, with set operations over all the rows.  The first row that
    is not plain is left to junction's own loop, which lays it (or raises) link by link.
    """
    if w.pending is not None or w.max_links is not None:
        return k
    adj, rigid, folded, pipe_cells, dropped = w.adj, w.rigid, w.folded, w.pipe_cells, w.dropped
    # pattern (i, Y) -> (o + s i, o + s Y); d -> d + r
    s, o, r = (-1, 1, 3) if rotated else (1, 0, 0)
    cs, cp = s * x, s * (x - 1)  # the strip's and the neighbour's columns
    # near, far, neighbour's line
    il, ir, ip = o + s * 2 * x, o + s * (2 * x + 1), o + s * (2 * x - 1)
    ak = (il, o + s * 2 * k)
    up = 1 << ((5 + r) % 6)  # A(k) -> Bp(k)
    if w.chain[-1] != ak or ak not in rigid or adj[ak] & up or not w.inside(cs, s * (k + 1)):
        return k
    top = s * w.m.run_end(cs, s * (k + 1), s)  # column x is in the sub-lattice up to row top
    # the rows' components in both columns (real rows s*j, j = k+1..top), made at C speed
    rep = itertools.repeat
    n = max(top - k, 0)
    ys = range(s * (k + 1), s * (k + 1 + n), s)
    keys, nkeys = list(zip(rep(cs, n), ys, strict=False)), list(zip(rep(cp, n), ys, strict=False))
    if not (folded.issuperset(nkeys) and folded.isdisjoint(keys)
            and (not pipe_cells or pipe_cells.keys().isdisjoint(keys))
            and (not dropped or dropped.isdisjoint(keys))):
        # the first row where the neighbour is not folded or the strip is (or in a pipe, or a
        # pipe row left open: out of the walk's sub-lattice); mostly the neighbour's end
        on = list(map(folded.__contains__, nkeys))
        if False in on:
            n = on.index(False)
            del keys[n:]
        for out in (folded, pipe_cells.keys(), dropped):
            if out and not out.isdisjoint(keys):
                n = list(map(out.__contains__, keys)).index(True)
                del keys[n:]
    a1ys = range(o + 2 * s * (k + 1), o + 2 * s * (k + n + 1), 2 * s)
    a1s = list(zip(rep(il, n), a1ys, strict=False))
    bys = range(o + s * (2 * k + 1), o + s * (2 * k + 2 * n + 1), 2 * s)
    bks, bps = list(zip(rep(ir, n), bys, strict=False)), list(zip(rep(ip, n), bys, strict=False))
    if not (adj.keys().isdisjoint(a1s) and adj.keys().isdisjoint(bks) and rigid.issuperset(bps)):
        n = next(t for t in range(n) if a1s[t] in adj or bks[t] in adj or bps[t] not in rigid)
        del a1s[n:], bks[n:], bps[n:]
    if n == 0:
        return k
    bit = [1 << ((d + r) % 6) for d in range(6)]
    adj[ak] |= bit[5] | bit[0] | bit[1]  # to Bp(k), from A(k+1), to B(k)
    at_bp = bit[2] | bit[1]  # from A(k), to A(k+1)
    adj.update(zip(bps, map(operator.or_, map(adj.__getitem__, bps), rep(at_bp)), strict=False))
    at_a1 = bit[4] | bit[3] | bit[2]  # from Bp(k), to A(k), from B(k)
    # and as row k+1's A(k)
    adj.update(zip(a1s, rep(at_a1 | bit[5] | bit[0] | bit[1]), strict=False))
    adj[a1s[-1]] = at_a1
    adj.update(zip(bks, rep(bit[4] | bit[5]), strict=False))  # from A(k), to A(k+1)
    rigid.update(a1s)
    rigid.update(bks)
    w.chain += itertools.chain.from_iterable(zip(bps, a1s, [ak, *a1s[:-1]], bks, a1s, strict=False))
    w.labels += (zl, zl, sl, sl, sl) * n
    return k + n


def _one_row(w: Walk, f: Callable, x: int, a: int, sl: str):
    """A junction one row high: the tip is at A(a+1) (pending), A(a) rigid."""
    S = lambda p: w.step(f(p), sl)  # noqa: E731
    S(A(x, a))  # lv(a): fixes A(a+1)
    below = f(A(x, a - 1))
    if (
        below in w.rigid
        and not w.reserved(f(A(x, a - 1)), f(B(x, a - 1)))
        and not w.is_used(f(A(x, a - 1)), f(B(x, a - 1)))
        and not w.is_used(f(A(x, a - 1)), f(A(x, a)))
        and not w.reserved(f(A(x, a - 1)), f(A(x, a)))
    ):
        # a connector triangle below the row makes the bottom-right corner reachable
        S(B(x, a - 1))  # bottom(a)
        w.step(below, "connector")  # diag(a-1), fixes B(a-1)
        w.step(f(A(x, a)), "connector")  # lv(a-1)
        S(B(x, a))  # diag(a)
        S(B(x, a - 1))  # rv(a), fixes B(a)
        return f(B(x, a - 1)), below
    else:
        # triangle only: A(a) -> B(a) -> A(a+1); B(a-1) and the bottom edge are left out
        S(B(x, a))
        S(A(x, a + 1))
        return None


def stacked_part(
    w: Walk, f: Callable, unf: Callable, x: int, s: int, mark: Callable, from_corner: bool = False
):
    """Fresh order upwards from the folded edge A(s)B(s-1); tip at B(s-1). Ends at B(hi).

    Returns (hi, None), or (hi, (tip, previous boundary vertex)) when the part ended beside a
    pipe it filled on the way (:func:`pipe_row`, :func:`pipe_mouth`): the tip is then at the
    pipe's mouth.

    Whether row k+1 belongs to the part is asked with the tip at A(k+1).  ``from_corner``: B(s)
    was just placed from the east neighbour's corner A(x+1, s) (a connector).
    """
    lab = _slabel(f, x, s)
    S = lambda p: w.step(f(p), lab)  # noqa: E731
    if not from_corner:
        S(B(x, s))
        S(A(x, s))
    elif not w.is_used(f(A(x, s)), f(B(x, s - 1))):
        # B(s) -> B(s-1) -> A(s): uses rv(s) and the part's bottom edge, leaves diag(s) out
        S(B(x, s - 1))
        S(A(x, s))
    else:
        S(A(x, s))
    k = s
    piped = None  # the pipe this part fills, if any
    while True:
        mark(x, k)
        S(A(x, k + 1))
        more = unf(x, k + 1)
        S(B(x, k))
        filled = pipe_row(w, f, x, k) if w.pipe_cells else None
        if filled is not None:
            piped = filled
            if not more:
                end = pipe_mouth(w, f, x, k) or (f(B(x, k)), f(A(x + 1, k + 1)))
                close_pipe(w, piped)
                return k, end
        elif piped is not None and piped in w.pipes:
            close_pipe(w, piped)  # the strip goes on past the pipe's mouth
        if not more:
            return k, None
        if w.pair and piped is None and _can_pair_past(w, f, unf, x, k + 1):
            if w.pair_past:
                return _paired_past(w, f, unf, x, k + 1, mark)
            w.pair_past_chances += 1
        S(B(x, k + 1))
        S(A(x, k + 1))
        k += 1


def can_pair(w: Walk, f: Callable, unf: Callable, x: int, s: int) -> bool:
    """Can the stacked part of column x from row s be folded together with column x+1 beside it?

    The tip is at B(x, s-1), coming up the east side: the last climbing hop left its apex
    A(x+1, s-1) rigid.  Column x+1 must be unfolded at row s and its foot free.
    """
    As0, As1, Bs0 = f(A(x + 1, s - 1)), f(A(x + 1, s)), f(B(x + 1, s - 1))
    if As0 not in w.rigid or As1 in w.rigid or Bs0 in w.rigid:
        return False
    Bn0 = f(B(x, s - 1))
    for p, q in ((Bn0, As1), (As1, As0), (As0, Bs0)):
        if w.is_used(p, q):
            return False
    if not (unf(x, s) and unf(x + 1, s)):
        return False
    return not any(w.reserved(p, q) for p, q in ((Bn0, As1), (As1, As0), (As0, Bs0)))


def paired_part(w: Walk, f: Callable, unf: Callable, x: int, s: int, mark: Callable) -> int:
    """The stacked part of column x (N) and the rows of column x+1 (S) beside it, folded together.

    A stacked part folded alone (:func:`stacked_part`) ends at its top and the walk never comes
    back down its east side, so a strip beside it would be left behind.  Here the tip is at
    B(x, s-1) with the apex A(x+1, s-1) of the last climbing hop rigid (:func:`can_pair`).  A
    connector triangle fixes S's foot A(x+1, s); then, row by row going up, N's row k
    (``A_S(k) B_N(k) A_N(k) A_N(k+1) B_N(k)``) and S's row k (``A_S(k+1) A_S(k) B_S(k)``); the
    question "do both go on at row k+1?" is asked with the tip at B_S(k).  At the top S's far
    line comes straight down to B(x+1, s-1), so the walk goes on up S's east side, and N's east
    line verticals stay out (one unbraced rhombus per row: N's rows are fixed through the
    zig-zag).  Parts of N or S above the last shared row are folded later as stacked parts.
    Found by exhaustive search over Henneberg trails for 1..3 rows (no trail folds these rows
    with fewer left-out edges, and none exists without the climbing apex).  Returns the top row.
    """
    ln, ls, lz = _slabel(f, x, s), _slabel(f, x + 1, s), _zlabel(f, x, s)
    step = w.step
    step(f(A(x + 1, s)), lz)
    step(f(A(x + 1, s - 1)), "connector")
    step(f(B(x + 1, s - 1)), "connector")
    step(f(A(x + 1, s)), ls)
    k = _paired_rows(w, f, unf, x, s, mark, (ln, ls, lz))
    for j in range(k - 1, s - 2, -1):
        step(f(B(x + 1, j)), ls)
    return k


def _paired_rows(
    w: Walk, f: Callable, unf: Callable, x: int, k: int, mark: Callable, labels
) -> int:
    """:func:`paired_part`'s rows from row k up, the tip at A(x+1, k) with S's foot fixed: N's
    row k, then S's row k, while both go on; returns the last row (the tip at B(x+1, k))."""
    return _pair_rows(w, f, x, k, mark, labels, lambda j: unf(x, j) and unf(x + 1, j))


def _pair_rows(w: Walk, f: Callable, x: int, k: int, mark: Callable, labels, goes_on) -> int:
    """N's row k, then S's row k, from row k up while ``goes_on(next row)``; returns the last
    row laid, the tip at B(x+1, k): the rows of :func:`_paired_rows` and :func:`_paired_on`."""
    ln, ls, lz = labels
    step = w.step
    while True:
        step(f(B(x, k)), lz)
        step(f(A(x, k)), ln)
        step(f(A(x, k + 1)), ln)
        step(f(B(x, k)), ln)
        mark(x, k)
        step(f(A(x + 1, k + 1)), lz)
        step(f(A(x + 1, k)), ls)
        step(f(B(x + 1, k)), ls)
        mark(x + 1, k)
        if not goes_on(k + 1):
            return k
        step(f(A(x + 1, k + 1)), ls)
        k += 1


def _can_pair_past(w: Walk, f: Callable, unf: Callable, x: int, t: int) -> bool:
    """Can a stacked part of column x (N), folded up to row t-1 with the tip at B(x, t-1), go on
    together with column x+1 (S) that begins beside it at row t (:func:`_paired_past`)?

    S's rows t-1 and t-2 are out of the sub-lattice (a hole: the part passed it), N and S go on
    together for two rows at least, and the points the pattern lays are new.
    """
    if w.inside(*_real(f, x + 1, t - 1)) or w.inside(*_real(f, x + 1, t - 2)):
        return False  # (first: beside most rows of a stacked part there is a neighbour)
    if w.tip != f(B(x, t - 1)) or w.pending is not None or f(B(x, t - 2)) not in w.rigid:
        return False
    new = (
        A(x + 1, t - 2),
        A(x + 1, t - 1),
        A(x + 1, t),
        A(x + 1, t + 1),
        B(x + 1, t - 2),
        B(x + 1, t - 1),
        B(x + 1, t),
        B(x, t),
        A(x, t + 1),
    )
    if any(f(p) in w.adj for p in new):
        return False
    return unf(x + 1, t) and unf(x, t + 1) and unf(x + 1, t + 1)


def _paired_past(w: Walk, f: Callable, unf: Callable, x: int, t: int, mark: Callable):
    """A stacked part of column x (N) that has passed a hole goes on together with column x+1 (S),
    which begins beside it at row t (its rows t-1, t-2 are in the hole).

    A stacked part folded alone past S's foot would end at its top, and the walk would never come
    back down its east side to S.  :func:`paired_part` needs the apex of a climbing hop at
    A(x+1, t-1) to fix S's foot; beside a stacked part there is none, and no trail folds N's and
    S's row t from the tip B(x, t-1) and its part without going into the hole (exhaustive search
    over Henneberg trails, 12 to 20 links).  The shortest that does, 18 links: five triangles in
    the hole below S's foot (connectors) fix A(x+1, t-1), A(x+1, t) and B(x+1, t-1); N's row t is
    folded with its east vertical, S's row t comes last and ends at A(x+1, t+1), where
    :func:`paired_part`'s rows go on from row t+1.  At the top S's far line comes straight down
    to B(x+1, t) (B(x+1, t-1)B(x+1, t) is laid), so the walk climbs S's east side next.
    Returns (top row of N, (tip, previous boundary vertex)).
    """
    ln, ls, lz = _slabel(f, x, t), _slabel(f, x + 1, t), _zlabel(f, x, t)
    step = w.step
    for p, lab in (
        (A(x + 1, t - 1), "connector"),
        (B(x, t - 2), "connector"),
        (A(x + 1, t - 2), "connector"),
        (A(x + 1, t - 1), "connector"),
        (A(x + 1, t), "connector"),
        (B(x, t - 1), lz),
        (B(x, t), ln),
        (A(x, t), ln),
        (A(x, t + 1), ln),
        (B(x, t), ln),
        (A(x + 1, t + 1), lz),
        (A(x + 1, t), ls),
        (B(x + 1, t - 1), ls),
        (A(x + 1, t - 1), "connector"),
        (B(x + 1, t - 2), "connector"),
        (B(x + 1, t - 1), "connector"),
        (B(x + 1, t), ls),
        (A(x + 1, t + 1), ls),
    ):
        step(f(p), lab)
    mark(x, t)
    mark(x + 1, t)
    k = _paired_rows(w, f, unf, x, t + 1, mark, (ln, ls, lz))
    for j in range(k - 1, t - 1, -1):
        step(f(B(x + 1, j)), ls)
    w.patterns["paired"] += 1
    return k, (f(B(x + 1, t)), f(B(x + 1, t - 1)))


def _real(f: Callable, c: int, j: int) -> tuple[int, int]:
    return (c, j) if f is _ident else (-c, -j)


def pipe_row(w: Walk, f: Callable, x: int, k: int) -> int | None:
    """Fill row k of the pipe east of column x while a stacked part of column x passes it.

    Section VI (Fig. 15): the walk climbed into the hole along the pipe's far wall, so the pipe's
    far line B(x+1, .) is a line of rigid climbing apexes; the walk comes back out folding the
    strip on the pipe's near side (a stacked part here; a hanging part rotated) and fills the pipe
    on the way.  Called with the tip at B(x, k), N's row k just folded; lays
    ``A_P(k) B_P(k) A_P(k+1) B_N(k)``: the two zig-zag edges, the pipe's diagonal and top edge of
    row k (its near-line verticals stay out: one unbraced rhombus per row).  Found by exhaustive
    search over Henneberg trails: no periodic order fills the pipe with fewer edges left out
    when the apexes' verticals may already be used by a second climb.  Returns the pipe's id, or
    None (laying nothing) when row k is not a pipe row that can be filled here.
    """
    key = _real(f, x + 1, k)
    pid = w.pipe_cells.get(key)
    if pid is None or w.tip != f(B(x, k)) or not _pipe_row_fits(w, f, x, k):
        return None
    bn, ap0, bp, ap1 = f(B(x, k)), f(A(x + 1, k)), f(B(x + 1, k)), f(A(x + 1, k + 1))
    lab = f"pipe:{key[0]}"
    for v in (ap0, bp, ap1, bn):
        w.step(v, lab)
    del w.pipe_cells[key]
    w.folded.add(key)
    return pid


def _pipe_row_fits(w: Walk, f: Callable, x: int, k: int) -> bool:
    """The four links of :func:`pipe_row` at row k are free and fix what they place."""
    bn, ap0, bp, ap1 = f(B(x, k)), f(A(x + 1, k)), f(B(x + 1, k)), f(A(x + 1, k + 1))
    if bp not in w.rigid or ap1 in w.rigid:
        return False
    return not any(w.is_used(p, q) for p, q in ((bn, ap0), (ap0, bp), (bp, ap1), (ap1, bn)))


def pipe_mouth(w: Walk, f: Callable, x: int, k: int):
    """Fill the rows of a pipe beyond the last row k of the strip beside it (its mouth).

    Each row m: a connector link up the strip's (empty) line to B(x, m), then the same four links
    as :func:`pipe_row`.  Returns (tip, previous boundary vertex), or None if there is nothing to
    fill.
    """
    m = k + 1
    end = None
    while _real(f, x + 1, m) in w.pipe_cells:
        bn = f(B(x, m))
        if bn in w.rigid or w.is_used(f(B(x, m - 1)), bn) or w.reserved(f(B(x, m - 1)), bn):
            break
        if not _pipe_row_fits(w, f, x, m):
            break  # the rest of the mouth is left open (close_pipe)
        w.step(bn, "connector")
        pipe_row(w, f, x, m)
        end = (bn, f(A(x + 1, m + 1)))
        m += 1
    return end


def close_pipe(w: Walk, pid: int) -> None:
    """Pipe ``pid`` (in column c) is filled in one run of rows: rows beyond it are left open,
    those next to the hole as part of the hole (the strip beside the pipe had not started yet),
    those at the mouth as a notch of the outer boundary, or of the hole it opens into (no
    climbing apex there to fill from).  They are out of the walk's sub-lattice from then on
    (:meth:`Walk.inside`).  Raises FoldError if the filled rows are not one run (the hole would
    stay open)."""
    c, lo, hi, _mouth = w.pipes.pop(pid)
    filled = [k for k in range(lo, hi + 1) if (c, k) in w.folded]  # only pipe_row folds pipe rows
    if not filled or filled[-1] - filled[0] + 1 != len(filled):
        raise FoldError(
            f"the pipe in column {c} (rows {lo}..{hi}) could not be filled in one piece"
        )
    for k in range(lo, hi + 1):
        if w.pipe_cells.get((c, k)) == pid:
            del w.pipe_cells[(c, k)]
            w.dropped.add((c, k))
            w._cache[(c, k)] = False  # out of the walk's sub-lattice from now on (Walk.inside)


def hanging_part(w: Walk, f: Callable, unf: Callable, x: int, t: int, mark: Callable):
    """Fresh order downwards from the folded edge A(t+1)B(t); tip at A(t+1). Ends at A(lo).

    Returns (lo, end) with ``end`` as :func:`stacked_part`'s.

    The 180-degree rotation of :func:`stacked_part` (column x, row t map to column -x, row -t),
    so it also fills a pipe beside it.
    """
    g, ung, _, markg = _frames(w)[1 if f is _ident else 0]
    hi, end = stacked_part(w, g, ung, -x, -t, markg)
    return -hi, end


# --------------------------------------------------------------------------------------------
# The walk
# --------------------------------------------------------------------------------------------


def _frames(w: Walk):
    """(vertex map, component test in pattern coords, mark-folded in pattern coords) per frame."""
    ident = (
        _ident,
        lambda c, j: w.unfolded(c, j),
        lambda c, j: (c, j) in w.folded,
        lambda c, j: w.folded.add((c, j)),
    )
    rot = (
        _rot,
        lambda c, j: w.unfolded(-c, -j),
        lambda c, j: (-c, -j) in w.folded,
        lambda c, j: w.folded.add((-c, -j)),
    )
    return (ident, rot)


def _arrive(w: Walk, u: Vertex):
    """At tip u the climb is blocked by unfolded sub-lattice: fold what is reached.

    Returns (new tip, previous boundary vertex) or None if no pattern applies.
    """
    frames = _frames(w)
    if w.pair:
        # a stacked part (or, rotated, a hanging part) with an unfolded strip beside it
        for f, unf, fol, mark in frames:
            i, Y = f(u)
            if i % 2 == 1:
                xs, s = (i - 1) >> 1, (Y + 1) >> 1
                # the folded structure first, membership last (fewer questions online)
                if fol(xs, s - 1) and f(A(xs, s)) in w.rigid and can_pair(w, f, unf, xs, s):
                    paired_part(w, f, unf, xs, s, mark)
                    w.patterns["paired"] += 1
                    return f(B(xs + 1, s - 1)), f(A(xs + 1, s - 1))
    for f, unf, fol, mark in frames:
        p = f(u)  # f is an involution, so it also maps lattice -> pattern coordinates
        i, Y = p
        # zig-zag + strip: tip on a right line B(x-1, a-1), column x unfolded at row a
        if i % 2 == 1:
            x = (i + 1) >> 1
            a = (Y + 1) >> 1
            if fol(x - 1, a) and unf(x, a) and not w.is_used(f(B(x - 1, a - 1)), f(A(x, a))):
                got = junction(w, f, unf, fol, mark, x, a)
                w.patterns["zigzag+strip"] += 1
                return got
            # stacked: tip at B(x, s-1), rows s.. unfolded above folded row s-1
            xs = (i - 1) >> 1
            s = (Y + 1) >> 1
            if unf(xs, s) and fol(xs, s - 1) and f(A(xs, s)) in w.rigid:
                hi, end = stacked_part(w, f, unf, xs, s, mark)
                w.patterns["stacked"] += 1
                return end or (f(B(xs, hi)), f(B(xs, hi - 1)))
        else:
            # zig-zag + strip reached from outside: tip at A(x, a-1) just below the new strip's
            # foot, on a climbing layer beside the folded column x-1
            x = i >> 1
            a = (Y >> 1) + 1
            if (  # the folded structure first, membership last (fewer questions)
                fol(x - 1, a)
                and f(B(x - 1, a - 1)) in w.rigid
                and f(A(x, a)) not in w.rigid
                and not w.is_used(u, f(A(x, a)))
                # the link back to the climbing layer, or the apex came over (_up_from_apex)
                and (not w.is_used(u, f(B(x, a - 1))) or f(B(x, a - 1)) == w.chain[-2])
                and unf(x, a)
                and not unf(x, a - 1)
                and not w.reserved(u, f(A(x, a)))
            ):
                got = junction(w, f, unf, fol, mark, x, a, outside=True)
                if got is not None:
                    w.patterns["zigzag+strip"] += 1
                    return got
            # stacked, reached from the top-left corner A(xs+1, s) of the east neighbour
            xs = (i >> 1) - 1
            s = Y >> 1
            if (
                fol(xs, s - 1)
                and f(A(xs, s)) in w.rigid
                and not w.is_used(u, f(B(xs, s)))
                and f(B(xs, s)) not in w.rigid
                and unf(xs, s)
            ):
                w.step(f(B(xs, s)), "connector")
                hi, end = stacked_part(w, f, unf, xs, s, mark, from_corner=True)
                w.patterns["stacked"] += 1
                return end or (f(B(xs, hi)), (f(B(xs, hi - 1)) if hi > s else u))
            # hanging: tip at A(x, t+1), rows ..t unfolded below folded row t+1
            x = i >> 1
            t = (Y >> 1) - 1
            if unf(x, t) and fol(x, t + 1) and f(B(x, t)) in w.rigid:
                lo, end = hanging_part(w, f, unf, x, t, mark)
                w.patterns["hanging"] += 1
                return end or (f(A(x, lo)), f(A(x, lo + 1)))
    return None


def fold_components(
    membership,
    start: tuple[int, int, int],
    total: int,
    *,
    max_links: int | None = None,
    pipes=(),
    batch: bool = True,
    pair_past: bool = False,
    pair_on: int = 0,
    no_pair=(),
    avoid_fans: bool = False,
) -> Walk:
    """Run the walk from strip ``start = (c, lo, hi)`` until ``total`` components are folded.

    ``pipes``: (c, lo, hi, mouth) strips cut out of the sub-lattice so that the walk reaches every
    hole (Section VI, :mod:`host_planner.pipes`); each is filled while the strip beside it is
    folded on the way out.  Pipe rows left open count as done (``Walk.dropped``).  ``batch``:
    lay a junction's plain rows in bulk (the same chain, faster; :func:`_junction_rows`).
    """
    w = Walk(
        membership,
        max_links=max_links,
        pair=bool(pipes),
        batch=batch,
        pair_past=pair_past and bool(pipes),
        pair_on=pair_on,
    )
    for c, plo, phi, *mouth in pipes:
        pid = len(w.pipes)
        w.pipes[pid] = (c, plo, phi, mouth[0] if mouth else -1)
        w.pipe_cells.update({(c, k): pid for k in range(plo, phi + 1)})
    x, lo, hi = start
    fresh_strip(w, x, lo, hi)
    w.patterns["fresh"] += 1
    tip, prev = B(x, hi), B(x, hi - 1)
    w.no_pair = frozenset(no_pair)
    w.avoid_fans = avoid_fans
    budget = 20 * total + 1000  # climbing is bounded by the boundary length; this only stops loops
    steps = 0
    try:
        while len(w.folded) + len(w.dropped) < total:
            steps += 1
            if steps > budget:
                raise FoldError(
                    f"the walk did not reach the remaining {total - len(w.folded)} components "
                    f"(climbed {steps} steps); the shape is too intricate for this link length"
                )
            tip, prev = climb_step(w, tip, prev)
    except FoldError as e:
        e.pair_past_chances = w.pair_past_chances  # for the planner: would pair_past change it?
        e.pair_beyond = w.pair_beyond  # would pair_on 1 change it?
        e.fan = _pair_fan(w, tip)
        raise
    return w


def _pair_fan(w: Walk, tip: Vertex) -> tuple[bool, int, int] | None:
    """The walk stopped with its tip at ``tip``: is it a fan left by a pair beyond N's end?

    A junction that folds on beside its neighbour N (:func:`_paired_on`) past N's top row c,
    the strip S going on, lays N's top edge and the zig-zag edge B_N(c) A_S(c+1); once S's
    rows above are folded, the lattice point B_N(c+1) outside has four rigid neighbours in a
    row, A_N(c+1) B_N(c) A_S(c+1) A_S(c+2), joined by laid edges.  The walk coming down S's
    west side reaches it and cannot leave: B_N(c+1), entered from A_S(c+2), is fixed only by
    a link to B_N(c) or A_S(c+1), whose every other edge is laid, and a link on to A_N(c+1) is
    straight ('climbing stuck' at B_N(c): the deep comb at 45 and 50 degrees, the spiral at 45
    degrees r/8).  Returns the pair whose N's top-right corner is ``tip`` (or the tip's
    neighbour the walk was about to hop from), or None."""
    if not w.fans:
        return None
    got = w.fans.get(tip)
    if got is None and len(w.chain) > 1:
        got = w.fans.get(w.chain[-1])
    return got


def climb_step(w: Walk, tip: Vertex, prev: Vertex) -> tuple[Vertex, Vertex]:
    """One step of the walk around the folded structure; returns the new (tip, previous vertex).

    Either a climbing hop over the next boundary edge (or links between rigid vertices at a
    reflex corner or a notch, :func:`_notch_beyond`), or, when the hop would use an edge of the
    unfolded sub-lattice, the pattern that folds what has been reached.
    """
    nxt = w.next_boundary(tip, prev)
    d = DIRECTION_OF[(nxt[0] - tip[0], nxt[1] - tip[1])]
    dx, dy = DIRECTIONS[(d + 1) % 6]
    v = (tip[0] + dx, tip[1] + dy)
    if w.reserved(tip, v) or w.reserved(v, nxt):
        got = _arrive(w, tip)
        if got is None:
            raise FoldError(
                f"the walk reached unfolded sub-lattice at lattice vertex {tip} "
                f"(next {nxt}, apex {v}) "
                f"in a configuration it cannot fold; try a smaller link length or another --angle"
            )
        return got
    # a reflex corner: the apex also touches the vertex after nxt; hop straight there
    far = w.next_boundary(nxt, tip)
    if (
        far != tip
        and far != v
        and (far[0] - v[0], far[1] - v[1]) in DIRECTION_OF
        and not w.is_used(tip, v)
        and not w.is_used(v, far)
        and not w.reserved(v, far)
    ):
        beyond = _reflex_dead_end(w, tip, v, far, nxt)
        if beyond is not None:
            w.path(beyond, "climb")
            return beyond[-1], beyond[-2]
        w.step(v, "climb")
        w.step(far, "climb")
        return far, v
    if v in w.rigid:
        if w.is_used(tip, v):
            other = _outer_prev(w, tip, prev)
            if other is not None:
                return climb_step(w, tip, other)
            raise FoldError(
                f"internal: climbing stuck at {tip} (from {prev}, next {nxt}, apex {v})"
            )
        if w.is_used(v, nxt) or _closed_beyond(w, v, nxt, tip):
            # only the notch tip-nxt-v is closed; but when v's next boundary edge would be
            # climbed through tip again (a 60-degree notch at v), v is a dead end: skip it
            x = _notch_beyond(w, tip, v)
            if x is not None:
                return _close_notch(w, tip, x, prev)
            return _close_notch(w, tip, v, prev)
        if _pocket_ahead(w, tip, v, nxt):
            # the hop would shut the walk in the pocket between nxt and v (a slit between two
            # folded parts whose zig-zag is not laid): link across its mouth instead and go on
            # round the rest, leaving the slit unbraced (and, when the boundary turns back at
            # v, the notch beside it: _notch_beyond)
            w.slits += 1
            x = _notch_beyond(w, tip, v)
            if x is not None:
                return _close_notch(w, tip, x, prev)
            return _close_notch(w, tip, v, prev)
        w.step(v, "climb")
        w.step(nxt, "climb")
        return nxt, v
    w.step(v, "climb")
    w.step(nxt, "climb")
    return nxt, v


def _close_notch(w: Walk, u: Vertex, v: Vertex, p: Vertex) -> tuple[Vertex, Vertex]:
    """Link rigid u to rigid v across a notch, or climb over that link (u -> o -> v) where the
    link would leave a dead-end corner o (:func:`_notch_corner`); returns (tip, previous)."""
    o = _notch_corner(w, u, v, p)
    if o is not None:
        w.step(o, "climb")
        w.step(v, "climb")
        return v, o
    w.step(v, "climb")
    return v, u


def _notch_corner(w: Walk, u: Vertex, v: Vertex, p: Vertex) -> Vertex | None:
    """Rigid u, v neighbours, the walk (come from p) about to close a notch with u -> v: would
    that leave a dead-end corner for the next lap?

    The lattice point o beyond u -> v (o, u, v a triangle on the outside) touches p; when the
    step after v goes through a point beside o too (its hop's apex, or a rigid point there that
    it links to), o is left with four laid neighbours in a row.  The
    next lap reaches o over the first of them and can leave it only in line with the way it
    came (a straight joint) or by edges it lays itself: 'climbing stuck' one hop later (the
    online walk round shapes with holes, bench/online_holes.py at l = 0.9 and 1.0).  Then the
    walk climbs over u -> v instead, u -> o -> v (o fixed at once), so that o is part of the
    structure.
    Returns o, or None when the corner is not a dead end or o is not free.  Reads the walk
    only (the dry run of a climb step must not change it before its first link).
    """
    dv = DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]
    ox, oy = DIRECTIONS[(dv + 1) % 6]
    o = (u[0] + ox, u[1] + oy)
    if (p[0] - o[0], p[1] - o[1]) not in DIRECTION_OF:
        return None
    if o in w.adj:
        return None
    n2 = w.next_boundary(v, u)
    d2 = DIRECTION_OF.get((n2[0] - v[0], n2[1] - v[1]))
    if d2 is None or n2 == u:
        return None
    ax, ay = DIRECTIONS[(d2 + 1) % 6]
    a2 = (v[0] + ax, v[1] + ay)
    if a2 == o or (a2[0] - o[0], a2[1] - o[1]) not in DIRECTION_OF:
        return None
    # the structure first, membership last (an online walk's questions are probes)
    if w.reserved(u, o) or w.reserved(o, v):
        return None
    return o


def _outer_prev(w: Walk, u: Vertex, prev: Vertex) -> Vertex | None:
    """The walk stands at u as if it came from prev, but the hop over the next boundary edge
    would go through a link it laid (the face on prev -> u's right is closed: a pattern handed
    back a previous vertex on the wrong side of a zig-zag laid before).  Another laid neighbour
    p of u whose link p -> u has the outside on its right and whose next hop is free, or None.
    Reads the walk only."""
    mask = w.adj.get(u, 0)
    for d, (dx, dy) in enumerate(DIRECTIONS):
        p = (u[0] + dx, u[1] + dy)
        if p == prev or not mask >> d & 1 or in_pocket(w, p, u):
            continue
        nxt = w.next_boundary(u, p)
        e = DIRECTION_OF[(nxt[0] - u[0], nxt[1] - u[1])]
        ax, ay = DIRECTIONS[(e + 1) % 6]
        if not w.is_used(u, (u[0] + ax, u[1] + ay)):
            return p
    return None


def _pocket_ahead(w: Walk, u: Vertex, v: Vertex, nxt: Vertex) -> bool:
    """Would the hop u -> v -> nxt, v rigid and on the boundary, shut the walk in a pocket?

    The hop splits what lies outside the structure in two: the boundary from nxt on to v (the
    walk goes on there) and from v on to u.  The walk can never leave the first part again (its
    way out, the edges at v, would be laid), so the hop is right when the first part is the
    larger one (the second, behind the walk, is a notch it passed), and a trap when it is the
    smaller one: a slit or pocket ahead.  Both ways round are walked at once until one of them
    reaches v.  The notch right at the hop (the boundary goes from nxt straight to v) is no
    pocket.  Reads the walk only (a dry run must not change it before its first link).
    """
    a, p = nxt, u  # ahead: the boundary from nxt on (a follows p)
    b, q = u, nxt  # behind: the boundary before u, backwards (b comes before q)
    for n in range(1 << 20):
        a, p = w.next_boundary(a, p), a
        if a == v:
            return n > 0
        if a == b or (p, a) == (b, q):
            return False  # the two walks met: v is not on this boundary
        b, q = w.prev_boundary(b, q), b
        if b == v:
            return False
        if b == a or (b, q) == (p, a):
            return False
    return False


def _reflex_dead_end(w: Walk, u: Vertex, v: Vertex, far: Vertex, nxt: Vertex):
    """The hop u -> v -> far at a reflex corner: would it leave the walk at a dead end?

    When the boundary after far goes on to y = v + (v - u) (u, v, y in line), the hop over
    far -> y has its apex at v, whose edge to far the hop itself lays: 'climbing stuck' at far
    (a strip coming down a line of climbing apexes, where the boundary turns back up at the
    foot of the strip beyond).  v cannot be fixed by y either (a straight joint).  Then v is
    fixed by the apex a below it of the previous hop and a new apex x between a and y:
    u v a x v y (the triangles u v far and v far y stay unbraced).  Returns those vertices
    after u, or None when the hop is not a dead end or the detour is not free.  Reads the
    walk only (the dry run of a climb step must not change it before its first link).
    """
    d = DIRECTION_OF[(v[0] - u[0], v[1] - u[1])]
    y = (v[0] + v[0] - u[0], v[1] + v[1] - u[1])
    if w.next_boundary(far, nxt) != y or y not in w.rigid or w.is_used(v, y):
        return None
    ax, ay = DIRECTIONS[(d + 2) % 6]
    a = (v[0] + ax, v[1] + ay)
    xx, xy = DIRECTIONS[(d + 1) % 6]
    x = (v[0] + xx, v[1] + xy)
    if a not in w.rigid or x in w.adj or w.is_used(v, a):
        return None
    if w.reserved(v, a) or w.reserved(a, x) or w.reserved(x, v) or w.reserved(v, y):
        return None
    return [v, a, x, v, y]


def _notch_beyond(w: Walk, u: Vertex, v: Vertex) -> Vertex | None:
    """Rigid u, v neighbours, the walk about to close a notch with u -> v: is v a dead end?

    After u -> v the boundary at v goes on to x = next_boundary(v, u); when the hop over v -> x
    would go through u again (the outside angle at v is 60 degrees: the triangle u, v, x is an
    open notch too), the walk could only go back.  Then it goes u -> x instead (two rigid
    points, x next on the boundary after v), leaving the rhombus of the two notches unbraced
    (its diagonal u-v out).  Returns x, or None when v is not a dead end or u -> x is not free.
    Reads the walk only (the dry run of a climb step must not change it before its first link).
    """
    x = w.next_boundary(v, u)
    d = DIRECTION_OF[(x[0] - v[0], x[1] - v[1])]
    dx, dy = DIRECTIONS[(d + 1) % 6]
    if (v[0] + dx, v[1] + dy) != u or x not in w.rigid:
        return None
    if w.reserved(v, u) or w.reserved(u, x) or w.is_used(u, x):
        return None  # the next step would fold something at v instead (_arrive), or cannot
    return x


def _closed_beyond(w: Walk, v: Vertex, x: Vertex, u: Vertex) -> bool:
    """Is the triangle on the far side of edge v-x (not the one with u) already closed?

    Then laying v-x would bury the walk inside the structure; the edge is left out instead (an
    unbraced rhombus between two rigid triangles).
    """
    for dx, dy in DIRECTIONS:
        t = (v[0] + dx, v[1] + dy)
        if t != u and (x[0] - t[0], x[1] - t[1]) in DIRECTION_OF:
            if w.is_used(v, t) and w.is_used(t, x):
                return True
    return False


def _start_strip(membership) -> tuple[int, int, int]:
    """(c, lo, hi) of the left-downmost strip."""
    c, j = membership.start_component()
    return c, j, membership.run_end(c, j, +1)


def plan_fold(
    membership,
    frame: LatticeFrame | None = None,
    *,
    max_links: int | None = None,
    pipes=(),
    pair_past: bool = False,
    pair_on: int = 0,
    no_pair=(),
    avoid_fans: bool = False,
) -> FoldResult:
    """Plan the fold of the sub-lattice given by ``membership`` (Algorithm 1); ``pair_past``:
    see :attr:`Walk.pair_past`; ``pair_on``, ``no_pair``, ``avoid_fans``: :attr:`Walk.pair_on`,
    :attr:`Walk.no_pair`, :attr:`Walk.avoid_fans`."""
    if hasattr(membership, "check"):
        membership.check()
    start = _start_strip(membership)
    total = int(membership.n_components)
    w = fold_components(
        membership, start, total, max_links=max_links, pipes=pipes, pair_past=pair_past,
        pair_on=pair_on, no_pair=no_pair, avoid_fans=avoid_fans,
    )
    close_at_end(w)  # the seam ending at the tip, closed to its other end ('brace' links)
    stats = {
        "links": len(w.chain) - 1,
        "components": total,
        "links_by_kind": dict(w.counts),
        "patterns": dict(w.patterns),
        "start_strip": list(start),
    }
    if w.fans_avoided:  # pairs not made where S goes on one row past N's end (_pair_on_fits)
        stats["fans_avoided"] = w.fans_avoided
    if w.no_pair:  # the pairs left out (the planner's walks again past a fan, _pair_fan)
        stats["pairs_left_out"] = [list(k) for k in sorted(w.no_pair)]
    if pipes:
        stats["pipe_rows_left_open"] = len(w.dropped)
        stats["pair_past_chances"] = w.pair_past_chances
    return FoldResult(chain=w.chain, labels=w.labels, stats=stats, outside_links=w.outside_links)

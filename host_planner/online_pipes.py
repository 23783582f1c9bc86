"""Pipes found by probe: how the online walk reaches the holes nobody told it of.

Offline, each hole's pipe (:mod:`host_planner.pipes`, Section VI of the paper) is cut from the
whole shape before the walk starts.  Online the sensors meet a hole only as out components
beside a strip.  :class:`PipeFinder` (a part of :class:`host_planner.online.OnlineFolder`)
decides on each sensed answer, before the walk reads it, whether to cut a pipe there
(:meth:`PipeFinder._pipe_rule`: mouth at the top, where the walk meets a column again from the
east above a gap it folded below), grows it as the sensors find its rows on the climb down
beside it, releases it when no gap turns out to be there, and halts cleanly
(:class:`PipeError`) as soon as a pipe it cut can no longer be filled or its hole would be
covered.  Pure: it reads the walk's structure and the sensed answers, nothing of the shape.
See docs/online.md, "Shapes with holes".
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from .fold import A, B, FoldError, Walk
from .lattice import Vertex

if TYPE_CHECKING:
    from .online import ProbeMembership

__all__ = ["HoleCoveredError", "PipeError", "PipeFinder"]


class PipeError(FoldError):
    """A pipe the online walk cut cannot be filled, or the climb round its hole covered it:
    the walk halts (``pipe``: (column, lowest row, top row, mouth))."""

    def __init__(self, msg: str, pipe: tuple[int, int, int, int]):
        super().__init__(msg)
        self.pipe = pipe


class HoleCoveredError(FoldError):
    """The structure would cover a hole the sensors found (sensed out, shut in by the folded
    components) with no pipe into it: the walk halts (``component``: the one sensed out)."""

    def __init__(self, msg: str, component: tuple[int, int]):
        super().__init__(msg)
        self.component = component


class PipeFinder:
    """The pipe rule of the online walk (mixed into :class:`host_planner.online.OnlineFolder`,
    which holds the walk ``w``, the sensed answers ``m`` and the climb step's context
    ``_ctx``)."""

    w: Walk
    m: ProbeMembership
    _ctx: tuple | None

    def _init_pipes(self, find_pipes: bool) -> None:
        # cut a pipe where the walk meets a column again above a gap it folded below
        # (_pipe_rule); pid -> (column, lowest row it may reach, top)
        self.find_pipes = bool(find_pipes)
        self._reach_rows: dict[int, tuple[int, int, int]] = {}
        # pid -> (column, lo, hi, mouth) of each pipe cut, its rows as the sensors ended it
        self._found: dict[int, tuple[int, int, int, int]] = {}
        self.released = 0  # pipes released: no gap below them after all
        self._last_pid = -1  # the last pipe id given (_new_pid)
        self._dropped: set[tuple[int, int]] = set()  # pipe rows left open, out of the count
        # _frontier_shut_in's flood, computed once per (folded, sensed, frontier) count
        self._shut_key: tuple | None = None
        self._shut_ok = False

    def add_pipe(self, c: int, lo: int, hi: int, mouth: int = -1) -> None:
        """Cut a pipe (Section VI, :mod:`host_planner.pipes`): rows lo..hi of column c are
        left out of the walk's sub-lattice until the strip beside it fills them on the way
        out of the hole (``mouth`` -1: the hole above, the fill strip east; +1 rotated).  As
        the offline walk's pipes, registered in ``Walk.pipes`` / ``Walk.pipe_cells``; the
        walk does not fold a stacked part together with the strip beside it (``Walk.pair``,
        on in offline walks with pipes): that pattern asks about the strip beside from 1.53 l
        away, beyond a probe's reach.  Only rows not folded yet can be cut.  The walk finds
        pipes itself (``find_pipes``, :meth:`_pipe_rule`); this is for a pipe given from
        outside (tests, comparisons with the offline planner's pipes)."""
        w = self.w
        c, lo, hi, mouth = int(c), int(lo), int(hi), int(mouth)
        if lo > hi or mouth not in (-1, 1):
            raise ValueError(f"a pipe is rows lo..hi with mouth -1 or +1 (got {lo}..{hi}, "
                             f"{mouth})")
        rows = [(c, k) for k in range(lo, hi + 1)]
        if any(r in w.folded or r in w.pipe_cells for r in rows):
            raise ValueError(f"pipe rows {lo}..{hi} of column {c} are folded or cut already")
        pid = self._new_pid()
        w.pipes[pid] = (c, lo, hi, mouth)
        w.pipe_cells.update({r: pid for r in rows})

    def _new_pid(self) -> int:
        """A pipe id never used before in this walk: a pipe filled leaves ``Walk.pipes``, and
        its id reused for the next pipe overwrote the first one's entry in ``_found`` (the
        pipe dropped from ``pipes_found``, ``holed(3)`` at ``l`` = 0.9)."""
        self._last_pid = max(self._last_pid, max(self.w.pipes, default=-1)) + 1
        return self._last_pid

    def _forget_dropped(self) -> None:
        """Pipe rows left open (``Walk.dropped``, :func:`host_planner.fold.close_pipe`) are
        part of the hole from then on: out of the count of components to fold, and their
        unsensed neighbours no longer need sensing (unless a live component has them too)."""
        m = self.m
        for key in self.w.dropped - self._dropped:
            self._dropped.add(key)
            if m.known.get(key):
                m.n_in -= 1
            c, j = key
            for nb in ((c, j - 1), (c, j + 1), (c - 1, j), (c + 1, j)):
                if nb not in m.frontier:
                    continue
                b, k = nb
                if not any(m.known.get(x) and x not in self._dropped
                           for x in ((b, k - 1), (b, k + 1), (b - 1, k), (b + 1, k))):
                    m.frontier.discard(nb)

    def _pipe_rule(self, c: int, j: int, inside: bool) -> None:
        """A pipe found online, decided on each answer before the walk reads it.

        A row of a pipe's reach sensed in joins the pipe (``Walk.pipe_cells``: the walk climbs
        beside it instead of folding it); one sensed out ends the pipe there (the rows below
        it leave the pipe's reach untouched).  Otherwise a component ``(c, j)`` sensed in
        starts a pipe (mouth at the top) when the walk meets column c from the east again
        above a gap it folded below: ``(c, j + 1)`` out (the mouth), ``(c + 1, j)`` folded
        (the wall the walk climbs down), ``(c - 1, j)`` not folded (the strip that fills the
        pipe on the way out), and the highest row ``g < j`` of column c sensed out has the
        row below it folded: the gap is closed below by the structure, so the region beyond
        the column's top strip is a hole or a bay of the shape the walk has gone round."""
        w, m = self.w, self.m
        for pid, (pc, lo, hi) in list(self._reach_rows.items()):
            if pc != c or pid not in w.pipes:
                continue
            if not lo - 1 <= j <= hi:
                continue
            if inside:
                if j >= lo and (c, j) not in w.folded and w.pipe_cells.get((c, j + 1)) == pid:
                    k = j  # the pipe grows down from its top, and on through rows sensed before
                    while k >= lo and m.known.get((c, k)) and (c, k) not in w.folded:
                        w.pipe_cells[(c, k)] = pid
                        k -= 1
                elif j >= lo:
                    # a row in below rows not sensed yet (reached from below, round the hole):
                    # the pipe cannot reach it, it ends above
                    self._reach_rows[pid] = (c, j + 1, hi)
                    w.pipes[pid] = self._found[pid] = (c, j + 1, hi, +1)
                    return
                lo = self._reach_rows[pid][1]
                if m.known.get((c, lo - 1)) and all(w.pipe_cells.get((c, k)) == pid
                                                    for k in range(lo, hi + 1)):
                    # no gap below the pipe after all (the column is one strip down to its
                    # folded part): release it, the walk folds the column as it finds it
                    for k in range(lo, hi + 1):
                        del w.pipe_cells[(c, k)]
                    del w.pipes[pid], self._reach_rows[pid], self._found[pid]
                    self.released += 1
                return
            if j < lo:
                continue
            # the pipe ends above j: the rows from j down leave it (none is folded or cut yet:
            # the walk climbs down beside the pipe from its top)
            for k in range(lo, j + 1):
                if w.pipe_cells.get((c, k)) == pid:
                    del w.pipe_cells[(c, k)]
            self._reach_rows[pid] = (c, j + 1, hi)
            w.pipes[pid] = self._found[pid] = (c, j + 1, hi, +1)
            return
        if not inside or (c, j) in w.folded or (c, j) in w.pipe_cells:
            return
        known = m.known
        if known.get((c, j + 1)) or (c + 1, j) not in w.folded or (c + 1, j - 1) not in w.folded:
            return  # (the wall folded along two rows at least: the walk climbs down beside it)
        if (c - 1, j) in w.folded or known.get((c - 1, j)) is False:
            return
        g = self._gap_below(c, j)
        if g is None:
            return
        lo = g + 1
        for qc, qlo, qhi, _m in w.pipes.values():
            if abs(qc - c) <= 1 and qlo <= j + 1 and lo <= qhi + 1:
                return  # one pipe's wall would be another pipe
        if self._ctx is None or not self._open_to_outside(
                {A(c, g), A(c, g + 1), B(c, g - 1), B(c, g)}, *self._ctx[:2]):
            return  # the gap is shut in already (a hole the walk went round through a pipe)
        pid = self._new_pid()
        w.pipes[pid] = (c, lo, j, +1)
        self._reach_rows[pid] = (c, lo, j)
        k = j
        while k >= lo and known.get((c, k)) and (c, k) not in w.folded:
            w.pipe_cells[(c, k)] = pid  # the rows down from the top sensed in already
            k -= 1
        self._found[pid] = (c, lo, j, +1)

    def _gap_below(self, c: int, j: int) -> int | None:
        """The gap in column c below row j that a pipe from row j would lead into: the
        highest row sensed out, with the row below it folded and the strip west of it (which
        fills the pipe) sensed in; else, when the wall (column c + 1) has such a gap itself,
        folded from its gap up to row j, the lowest row column c's gap may start at (the
        pipe's rows are then found by the sensors on the way down).  Either way the wall
        has a row sensed out beside column c's gap.  None: no gap known."""
        w, known = self.w, self.m.known
        below = [k for (x, k) in w.folded if x == c and k < j]
        if not below:
            return None
        f = max(below)  # the column's folded part below
        gaps = [k for (x, k), v in known.items() if x == c and f < k < j and v is False]
        if not any(known.get((c + 1, k)) is False for k in range(f + 1, j)):
            # the wall has no gap beside: a hole a column wide, which the walk goes round
            # without a pipe (a pipe into it was filled over it), or a notch of the outside
            return None
        if gaps:
            g = max(gaps)
            return g if g == f + 1 and known.get((c - 1, g)) else None
        if all(known.get((c, k)) for k in range(f + 1, j)):
            return None
        wall = [k for (x, k), v in known.items() if x == c + 1 and f < k < j and v is False]
        if not wall:
            return None
        gw = max(wall)
        if any((c + 1, k) not in w.folded for k in range(gw + 1, j + 1)):
            return None
        if not any((c + 1, k) in w.folded for k in range(gw - 1, f - 1, -1)):
            return None
        return f + 1

    @property
    def pipes_found(self) -> list[tuple[int, int, int, int]]:
        """The pipes the walk cut, (column, lowest row, top row, mouth +1), in order."""
        return list(self._found.values())

    def _check_holes_kept(self) -> None:
        """A pipe found online is filled: the hole it led into must still be a hole of the
        structure (the climb round a small hole can cover it, and the verifier would refuse
        the plan); else halt, naming the pipe."""
        w = self.w
        for pid, (c, lo, hi) in list(self._reach_rows.items()):
            if pid in w.pipes:
                continue
            del self._reach_rows[pid]
            if not _face_holds_vertex(w, [(A(c, lo - 1), B(c, lo - 2), B(c, lo - 1)),
                                          (A(c, lo - 1), B(c, lo - 1), A(c, lo))]):
                raise PipeError(
                    f"the climb round the hole reached through the pipe in column {c} (rows "
                    f"{lo}..{hi}) covered it: the structure would not keep the shape's hole "
                    f"(halted after {len(w.chain) - 1} links; try a smaller link length)",
                    (c, lo, hi, +1))

    def _check_holes_covered(self) -> None:
        """Before the walk reports its fold done: every hole as the sensors found it must be
        a hole of the structure of its own; else halt (:class:`HoleCoveredError`).

        A hole as sensed: the components sensed out that the folded components shut in
        (the components not folded that a flood from beyond the structure, across component
        sides, does not reach), joined into one hole where they touch, at a side or a corner
        (a hole the sensors split by components sensed in, or not sensed, counts as two).
        A face of the structure keeps a hole when it is bounded (it reaches nothing beyond
        the structure's box: the outside) and holds a lattice vertex off the structure, as
        the verifier counts holes; a gap (no free vertex) covers it.  Each hole needs a face
        that keeps it, and holes sharing faces need as many faces as they are: else the
        verifier would refuse the plan (a hole covered by the climb round it, or two joined
        through a strip left unfolded between them).  Only sensed answers and the walk's own
        structure are read; the floods cost the structure's box, once per fold."""
        w, known = self.w, self.m.known
        folded = w.folded
        out = [k for k, v in known.items() if v is False]
        if not folded or not out:
            return
        cs = [c for c, _ in folded]
        js = [j for _, j in folded]
        c0, c1, j0, j1 = min(cs) - 1, max(cs) + 1, min(js) - 1, max(js) + 1
        # flood the components not folded from the box's border: what it misses is shut in
        todo = [(c, j) for c in range(c0, c1 + 1) for j in (j0, j1)]
        todo += [(c, j) for j in range(j0 + 1, j1) for c in (c0, c1)]
        outside = set(todo)
        while todo:
            c, j = todo.pop()
            for n in ((c - 1, j), (c + 1, j), (c, j - 1), (c, j + 1)):
                if (c0 <= n[0] <= c1 and j0 <= n[1] <= j1 and n not in outside
                        and n not in folded):
                    outside.add(n)
                    todo.append(n)
        if not any(c0 < k[0] < c1 and j0 < k[1] < j1 and k not in outside for k in out):
            return
        # a hole: the components shut in, sensed out or not sensed, joined at sides and
        # corners; components sensed in part holes, and so does a strip a component wide
        # not sensed between two folded strips (the structure's strips on both sides of it:
        # a strip of the shape the walk went round, not a hole)
        def corridor(c: int, j: int) -> bool:
            return (known.get((c, j), 0) is None or (c, j) not in known) and \
                (c - 1, j) in folded and (c + 1, j) in folded

        shut = {(c, j) for c in range(c0 + 1, c1) for j in range(j0 + 1, j1)
                if (c, j) not in outside and (c, j) not in folded and not known.get((c, j))
                and not (corridor(c, j) and (corridor(c, j - 1) or corridor(c, j + 1)))}
        xs = [v[0] for v in w.adj]
        ys = [v[1] for v in w.adj]
        box = (min(xs), max(xs), min(ys), max(ys))
        face_of: dict = {}      # triangle -> face id, of the faces flooded so far
        keeps: list[bool] = []  # face id -> does it keep a hole
        holes: list[tuple[tuple[int, int], set[int]]] = []  # (a component, its faces kept)
        seen: set = set()
        for k in sorted(shut):
            if k in seen or known.get(k) is not False:
                continue
            todo, faces = [k], set()
            seen.add(k)
            while todo:
                c, j = todo.pop()
                fid = _face_id(w, (c, j), box, face_of, keeps)
                if keeps[fid]:
                    faces.add(fid)
                for dc in (-1, 0, 1):
                    for dj in (-1, 0, 1):
                        n = (c + dc, j + dj)
                        if n in shut and n not in seen:
                            seen.add(n)
                            todo.append(n)
            holes.append((k, faces))
        # holes sharing faces, grouped: each group needs as many faces as it has holes
        group = list(range(len(holes)))

        def root(i: int) -> int:
            while group[i] != i:
                group[i] = group[group[i]]
                i = group[i]
            return i

        owner: dict[int, int] = {}
        for i, (_k, faces) in enumerate(holes):
            for fid in faces:
                if fid in owner:
                    group[root(i)] = root(owner[fid])
                else:
                    owner[fid] = i
        n_holes: dict[int, int] = {}
        n_faces: dict[int, set[int]] = {}
        for i, (_k, faces) in enumerate(holes):
            r = root(i)
            n_holes[r] = n_holes.get(r, 0) + 1
            n_faces.setdefault(r, set()).update(faces)
        for i, (k, faces) in enumerate(holes):
            r = root(i)
            if faces and len(n_faces[r]) >= n_holes[r]:
                continue
            what = ("would cover it" if not faces else
                    "would join it with another hole of the shape in one hole of the structure")
            raise HoleCoveredError(
                f"the climb round the hole at component {k} (sensed out, shut in by the "
                f"folded components) {what}: no pipe found for it (halted after "
                f"{len(w.chain) - 1} links; try a smaller link length)", k)

    def _check_fillable(self) -> None:
        """Halt as soon as a pipe the walk cut can no longer be filled (:class:`PipeError`).

        A pipe (mouth at the top) is filled by the strip west of it, column c - 1, folded
        upwards past it from the hole (:func:`host_planner.fold.pipe_row`).  When the tip is
        west of that strip (on column c - 2's lines or beyond) a row or more above the pipe's
        top row and no row of the strip beside the pipe is folded, the walk came out of the
        hole round the strip's west side: the strip is left between the pipe and the
        structure, and the walk, going on round the outside, comes back only to the pipe's
        top, where it cannot fold (it halted there, hundreds of links later, before this
        check).  At the pipe's top row itself the walk may still be in the hole, folding
        column c - 2 up beside a strip c - 1 that is part of the hole but for its top row
        (which it then folds from above, with the pipe's top row; the rest of the pipe is
        left open): measured, a check from that row on halted two such folds."""
        w = self.w
        if not w.chain:
            return
        ti, ty = w.tip
        for pid, (c, lo, hi, _mouth) in w.pipes.items():
            if pid not in self._found or ti > 2 * (c - 2) + 1 or ty < 2 * hi + 2:
                continue
            rows = [k for k in range(lo, hi + 1) if w.pipe_cells.get((c, k)) == pid]
            if not rows or any((c - 1, k) in w.folded for k in rows):
                continue
            raise PipeError(
                f"the walk came out of the hole reached through the pipe in column {c} (rows "
                f"{lo}..{hi}) west of column {c - 1} without folding that column beside the "
                f"pipe: nothing can fill the pipe any more (halted after {len(w.chain) - 1} "
                f"links; try a smaller link length)", (c, lo, hi, +1))

    def _frontier_shut_in(self, tip: Vertex, prev: Vertex) -> bool:
        """Can the walk stop with neighbours still unsensed: is each of them shut in by the
        folded components, beside a component sensed out there (a hole the sensors found),
        and out of the free link's reach from anywhere the walk can still climb?

        Only the two ends of a component's short diagonal, ``A(j)`` and ``B(j)``, sense all
        three of its feature points within ``l`` ("What the walk needs to sense"); the walk
        climbs the outer boundary of its structure (from the tip) and lays new vertices
        beyond it only, so a component shut in whose ``A(j)`` and ``B(j)`` are not on that
        boundary can never be sensed: the walk used to lap the structure for the 720
        degrees of the lap bound before it stopped, piling a second climbing layer outside
        the first (``holed(3)`` at ``l`` = 0.9: a link 3.01 ``l`` outside the shape).  A
        region with nothing sensed out in it is not taken as a hole (the walk laps on).
        The holes as sensed are checked before the fold is reported done
        (:meth:`_check_holes_covered`)."""
        w, m = self.w, self.m
        fr = m.frontier
        if not fr or not w.folded:
            return False
        key = (len(w.folded), len(m.known), len(fr))
        if self._shut_key != key:
            self._shut_key = key
            self._shut_ok = _shut_in_beside_out(w.folded, m.known, fr)
        if not self._shut_ok:
            return False
        corners = {v for c, j in fr for v in (A(c, j), B(c, j))}
        return not self._open_to_outside(corners, tip, prev)

    def _open_to_outside(self, corners: set, tip: Vertex, prev: Vertex) -> bool:
        """Is one of ``corners`` on the structure's outer boundary (a lap from the tip)?"""
        w = self.w
        u, p = tip, prev
        first = w.next_boundary(u, p)
        for _ in range(4 * len(w.adj) + 8):
            if u in corners:
                return True
            u, p = w.next_boundary(u, p), u
            if u == tip and w.next_boundary(u, p) == first:
                break
        return False


def _shut_in_beside_out(folded: set, known: dict, comps: set) -> bool:
    """Is each of ``comps`` shut in by the ``folded`` components (a flood across component
    sides through the components not folded does not leave the structure's box), in a
    region that holds a component sensed out?"""
    cs = [c for c, _ in folded]
    js = [j for _, j in folded]
    c0, c1, j0, j1 = min(cs), max(cs), min(js), max(js)
    done: set = set()
    for k in comps:
        if k in done:
            continue
        if not (c0 < k[0] < c1 and j0 < k[1] < j1):
            return False
        seen, todo, out = {k}, [k], False
        while todo:
            c, j = todo.pop()
            out = out or known.get((c, j)) is False
            for n in ((c - 1, j), (c + 1, j), (c, j - 1), (c, j + 1)):
                if n in folded or n in seen:
                    continue
                if not (c0 < n[0] < c1 and j0 < n[1] < j1):
                    return False  # reaches beyond the structure: not shut in
                seen.add(n)
                todo.append(n)
        if not out:
            return False
        done |= seen
    return True


def _face_holds_vertex(w: Walk, start: list, limit: int = 20000) -> bool:
    """Does the face of the structure round the lattice triangles ``start`` (flooded across
    the lattice edges the chain has not laid) hold a lattice vertex off the structure, as a
    hole does for the verifier (a face holding none is a gap), within ``limit`` triangles?"""
    seen = {tuple(sorted(t)) for t in start}
    todo = list(seen)
    while todo:
        t = todo.pop()
        if any(v not in w.adj for v in t):
            return True
        for k in range(3):
            a, b, o = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
            if w.is_used(a, b):
                continue
            d = (a[0] + b[0] - o[0], a[1] + b[1] - o[1])
            n = tuple(sorted((a, b, d)))
            if n not in seen:
                if len(seen) >= limit:
                    return False
                seen.add(n)
                todo.append(n)
    return False


def _face(w: Walk, start: list, box: tuple[int, int, int, int]) -> tuple[set, bool]:
    """The face of the structure round the lattice triangles ``start`` (flooded across the
    lattice edges the chain has not laid), as far as it was flooded, and whether it keeps a
    hole: bounded (no triangle beyond ``box``, the structure's (x0, x1, y0, y1)) and holding
    a lattice vertex off the structure."""
    x0, x1, y0, y1 = box
    seen = set(start)
    todo = list(seen)
    free = False
    while todo:
        t = todo.pop()
        for v in t:
            if not (x0 <= v[0] <= x1 and y0 <= v[1] <= y1):
                return seen, False
            free = free or v not in w.adj
        for k in range(3):
            a, b, o = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
            if w.is_used(a, b):
                continue
            n = tuple(sorted((a, b, (a[0] + b[0] - o[0], a[1] + b[1] - o[1]))))
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen, free


def _face_id(w: Walk, k: tuple[int, int], box: tuple[int, int, int, int], face_of: dict,
             keeps: list[bool]) -> int:
    """The face of the structure holding component k's triangles (flooded by :func:`_face`
    unless met before; ``face_of``: triangle -> face id, ``keeps``: face id -> keeps a
    hole).  A component whose two triangles lie in two faces is given the first."""
    c, j = k
    start = [tuple(sorted(t)) for t in ((A(c, j), B(c, j - 1), B(c, j)),
                                         (A(c, j), B(c, j), A(c, j + 1)))]
    for t in start:
        if t in face_of:
            return face_of[t]
    face, ok = _face(w, start[:1], box)
    fid = len(keeps)
    keeps.append(ok)
    for t in face:
        face_of[t] = fid
    return fid

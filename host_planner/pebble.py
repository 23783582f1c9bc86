"""2D pebble game (Jacobs & Hendrickson; (2,3)-sparsity, Laman): generic rigidity.

An independent reference for the verifier's tests: it knows nothing of lattices or of the
incremental rule.  It decides *generic* rigidity, which ignores special positions: a vertex held
by two collinear links (a straight-through joint) counts as rigid generically although it is not
infinitesimally rigid (it can move perpendicular to the line to first order).  So on a lattice:
strict incremental rule (rigid) => infinitesimally rigid (rank) => generically rigid (pebbles).

Each vertex has 2 pebbles; an edge is independent iff 4 pebbles can be gathered on its two ends;
an independent edge is inserted, directed away from the end whose pebble covers it.
"""
from __future__ import annotations

from collections.abc import Hashable, Iterable

__all__ = ["PebbleGame", "rigid_component_of_edge"]


class PebbleGame:
    def __init__(self) -> None:
        self.peb: dict[Hashable, int] = {}
        self.out: dict[Hashable, list[Hashable]] = {}
        self.independent = 0
        self.redundant = 0

    def add_vertex(self, v: Hashable) -> None:
        if v not in self.peb:
            self.peb[v] = 2
            self.out[v] = []

    def _find_pebble(self, x: Hashable, protect: Hashable) -> bool:
        """Move one free pebble to x along reversed directed paths, never taking protect's."""
        parent: dict[Hashable, Hashable] = {x: x}
        stack = [x]
        while stack:
            y = stack.pop()
            for z in self.out[y]:
                if z in parent:
                    continue
                parent[z] = y
                if z != protect and self.peb[z] > 0:
                    self.peb[z] -= 1
                    w = z
                    while w != x:
                        p = parent[w]
                        self.out[p].remove(w)
                        self.out[w].append(p)
                        w = p
                    self.peb[x] += 1
                    return True
                stack.append(z)
        return False

    def _gather(self, u: Hashable, v: Hashable) -> bool:
        """Try to hold 2 pebbles on u and 2 on v (4 = the edge u-v would be independent)."""
        while self.peb[u] < 2 and self._find_pebble(u, v):
            pass
        while self.peb[v] < 2 and self._find_pebble(v, u):
            pass
        return self.peb[u] + self.peb[v] == 4

    def add_edge(self, u: Hashable, v: Hashable) -> bool:
        """Insert edge u-v; True if independent (it removes a degree of freedom)."""
        self.add_vertex(u)
        self.add_vertex(v)
        if u == v:
            return False
        if self._gather(u, v):
            self.peb[u] -= 1
            self.out[u].append(v)
            self.independent += 1
            return True
        self.redundant += 1
        return False

    def would_be_independent(self, u: Hashable, v: Hashable) -> bool:
        """Would an edge u-v be independent?  (Does not insert it.)"""
        if u == v:
            return False
        return self._gather(u, v)

    def rigidly_connected(self, a: Hashable, b: Hashable, w: Hashable) -> bool:
        """Is w in the rigid component of the (present, independent) edge a-b?

        w is iff a-w and b-w would both be redundant: then a, w and b, w lie in rigid
        components, which together with the one holding a, b form one rigid body.
        """
        if w in (a, b):
            return True
        if w not in self.peb:
            return False
        return not self.would_be_independent(a, w) and not self.would_be_independent(b, w)

    @property
    def free_dof(self) -> int:
        """Degrees of freedom left, trivial motions (3) included."""
        return sum(self.peb.values())


def rigid_component_of_edge(edges: Iterable[tuple[Hashable, Hashable]], a: Hashable,
                            b: Hashable) -> set:
    """Vertices generically rigid with the edge a-b in the graph of ``edges`` (a-b inserted
    first)."""
    g = PebbleGame()
    g.add_edge(a, b)
    verts = {a, b}
    for u, v in edges:
        g.add_edge(u, v)
        verts.update((u, v))
    return {w for w in verts if g.rigidly_connected(a, b, w)}

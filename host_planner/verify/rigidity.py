"""Section 3 of the verifier: the strict incremental rigidity rule, link by link, in one pass.

The first link's endpoints are the rigid body; a vertex becomes rigid when it has links to two
rigid vertices that are not collinear with it (a Henneberg step), and a vertex that becomes
rigid fixes, in cascade, pending neighbours that now qualify (docs/verifier.md, "Why the
rigidity test can be trusted").
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["rigidity_steps"]

_PIECE = 1 << 16  # links handed to the Python pass at a time (as Python ints)


def rigidity_steps(
    ids: list[int] | np.ndarray,
    pos: np.ndarray,
    skip: np.ndarray | None = None,
    allowed: int = 1,
    lines: np.ndarray | None = None,
) -> dict:
    """Strict incremental rigidity along a chain of vertex ids (one pass).

    ``ids[k]`` is the vertex id of p_k, ``pos[id]`` its position, ``skip[k]`` marks link k+1 as
    adding no constraint (a repeated edge or a zero-length link).  Two links at a vertex are
    collinear when the cross product of their vectors is below 1e-6 of the product of their
    lengths; ``lines`` (optional, one integer per link) says the same exactly when it is known,
    e.g. the lattice direction mod 3 of unit lattice links: links are collinear iff their codes
    are equal.  Returns the nonrigid count after every link (``counts``, length N), the max, the
    first link reaching it, the first link where the count exceeds ``allowed``, the final count.
    """
    ids_a = np.asarray(ids, dtype=np.int64).reshape(-1)
    n_links = len(ids_a) - 1
    nv = int(ids_a.max()) + 1 if len(ids_a) else 0
    act = _constraining_links(ids_a, skip)
    rigid, rigid_at = _rigid_pass(ids_a, act, _bends(ids_a, pos, lines), nv)
    counts = _nonrigid_counts(ids_a, rigid_at)
    mx = int(counts.max()) if n_links > 0 else 0
    over = np.flatnonzero(counts > allowed)
    return {
        "counts": counts,
        "max": mx,
        "max_link": int(np.argmax(counts)) + 1 if mx > 0 else None,
        "first_exceeded": int(over[0]) + 1 if len(over) else None,
        "final": int(counts[-1]) if n_links > 0 else 0,
        "rigid": rigid,
    }


def _constraining_links(ids_a: np.ndarray, skip: np.ndarray | None) -> np.ndarray:
    """Links 2..N (0-based k: p_k -> p_k+1) that add a constraint: not skipped, not of length 0."""
    act = np.arange(1, max(len(ids_a) - 1, 1))
    if skip is not None:
        act = act[~np.asarray(skip, dtype=bool)[act]]
    return act[ids_a[act] != ids_a[act + 1]]


def _bends(ids_a: np.ndarray, pos: np.ndarray,
           lines: np.ndarray | None) -> Callable[[int, int], bool]:
    """``bends(f, k)``: links f and k (at one vertex) are not collinear.  Per-link data as
    memoryviews or bytes: indexed like lists, 8 (1) bytes per link."""
    if lines is not None:
        line = np.asarray(lines).astype(np.uint8).tobytes()  # equal codes stay equal

        def bends_on_lattice(f: int, k: int) -> bool:
            return line[f] != line[k]

        return bends_on_lattice
    P = np.asarray(pos, dtype=float)[ids_a]
    vec = np.diff(P, axis=0)
    del P
    vx = np.ascontiguousarray(vec[:, 0]).data  # memoryviews: fast scalar reads
    vy = np.ascontiguousarray(vec[:, 1]).data
    nrm = np.ascontiguousarray(np.hypot(vec[:, 0], vec[:, 1])).data
    del vec
    eps = 1e-6

    def bends(f: int, k: int) -> bool:
        return abs(vx[f] * vy[k] - vy[f] * vx[k]) > eps * nrm[k] * nrm[f]

    return bends


def _rigid_pass(ids_a: np.ndarray, act: np.ndarray, bends: Callable[[int, int], bool], nv: int):
    """(rigid, rigid_at): per vertex whether it is rigid at the end, and the link (0-based)
    after which it became rigid (0: never, or an end of link 1)."""
    rigid = bytearray(nv)
    rigid_at = [0] * nv
    first = [-1] * nv  # the link of the first rigid neighbour of a pending vertex
    padj: dict[int, list[tuple[int, int]]] = {}  # pending vertex -> [(pending neighbour, link)]
    if len(ids_a) >= 2:
        rigid[int(ids_a[0])] = rigid[int(ids_a[1])] = 1

    def make_rigid(w: int, k: int) -> None:
        """w is rigid after link k; so, in cascade, are pending neighbours that now qualify."""
        stack = [w]
        while stack:
            x = stack.pop()
            if rigid[x]:
                continue
            rigid[x] = 1
            rigid_at[x] = k
            for y, e in padj.pop(x, ()):
                if not rigid[y]:
                    f = first[y]
                    if f < 0:
                        first[y] = e
                    elif bends(f, e):
                        stack.append(y)

    for c0 in range(0, len(act), _PIECE):
        sl = act[c0 : c0 + _PIECE]
        for k, a, b in zip(sl.tolist(), ids_a[sl].tolist(), ids_a[sl + 1].tolist(), strict=True):
            if rigid[a]:
                if rigid[b]:
                    continue
                w = b
            elif rigid[b]:
                w = a
            else:
                padj.setdefault(a, []).append((b, k))
                padj.setdefault(b, []).append((a, k))
                continue
            f = first[w]
            if f < 0:
                first[w] = k
            elif bends(f, k):
                if w in padj:
                    make_rigid(w, k)
                else:
                    rigid[w] = 1
                    rigid_at[w] = k
    return rigid, rigid_at


def _nonrigid_counts(ids_a: np.ndarray, rigid_at: list[int]) -> np.ndarray:
    """Nonrigid vertices after link k+1 (per link): the vertices first seen in p2..p(k+1), less
    those made rigid by then."""
    n_links = len(ids_a) - 1
    counts = np.zeros(max(n_links, 0), dtype=np.int64)
    if n_links >= 2:
        _, first_seen = np.unique(ids_a, return_index=True)
        new = np.zeros(n_links + 1, dtype=np.int64)
        new[first_seen[first_seen >= 2]] = 1
        made = np.bincount(np.asarray(rigid_at, dtype=np.int64), minlength=n_links)
        made[0] = 0
        counts[1:] = np.cumsum(new[2:]) - np.cumsum(made[1:n_links])
    return counts

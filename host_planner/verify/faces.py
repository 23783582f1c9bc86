"""Section 4 of the verifier by sorting: triangles, faces, holes and gaps of any lattice structure.

The general way, for links that are not all unit lattice edges (only a failed plan has those)
or a bounding box too large for the dense grid of :mod:`.grid`: the filled triangles are found
from the sorted edges, the faces by labelling the lattice triangles of the bounding box
(``scipy.sparse.csgraph``).  The link graph of a chain is connected (every link joins two
consecutive vertices), so Euler's formula counts its bounded faces as E - V + 1.
"""
from __future__ import annotations

import numpy as np

from ..lattice import DIRECTIONS
from .grid import _grid_faces, _grid_of_edges
from .lattice import _box

_DIR = np.array(DIRECTIONS, dtype=np.int64)


def _components(nv: int, eu: np.ndarray, ev: np.ndarray) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if nv == 0:
        return 0
    g = coo_matrix((np.ones(len(eu), dtype=np.int8), (eu, ev)), shape=(nv, nv))
    n, _ = connected_components(g, directed=False)
    return int(n)


def _faces(uniq: np.ndarray, ue: np.ndarray, eu: np.ndarray, ev: np.ndarray, nv: int, n_links: int):
    """Section 4 on a lattice structure: (triangles, non-triangle bounded faces by Euler, holes
    of the filled triangles, holes, gaps, largest gap, faces by labelling or None, unbraced
    rhombi: gaps of two triangles).

    ``uniq`` the lexsorted lattice vertices, ``ue`` the distinct edges as lo * nv + hi (sorted),
    ``eu``, ``ev`` their ends.  The faces are labelled (holes and gaps told apart) unless the
    bounding box is far larger than the structure (a long diagonal shape): then conservatively
    every non-triangle face counts as a hole, gaps and largest gap None, labelled count None.

    A structure of unit links in a box of moderate size is counted on a dense grid
    (:func:`_grid_faces`: faces labelled by their boundary walks); any other by sorting and by
    labelling the box's triangles (:func:`_triangles_and_holes`, :func:`_classify_faces`).
    """
    lo, hi = _box(uniq)
    span = hi - lo + 5
    up = _grid_of_edges(uniq, eu, ev, n_links)
    if up is not None:
        return _grid_faces(up, n_links, lambda masks: span, filled=True)
    tri, faces, filled_holes = _triangles_and_holes(uniq, eu, ev, nv)
    if faces <= 0:
        return tri, faces, filled_holes, 0, 0, 0, faces, 0
    if float(span[0]) * float(span[1]) > max(8e6, 40.0 * n_links):
        return tri, faces, filled_holes, faces, None, None, None, None
    n_faces, holes, gaps, max_gap, rhombi = _classify_faces(uniq, ue, nv)
    return tri, faces, filled_holes, holes, gaps, max_gap, n_faces, rhombi


def _triangles_and_holes(uniq: np.ndarray, eu: np.ndarray, ev: np.ndarray, nv: int):
    """Filled lattice triangles, non-triangle bounded faces, holes of the filled-triangle union.

    Every edge u-v (u < v) with its lattice direction c is the side of at most two triangles,
    with apex w = u + D[c + 1] or u + D[c - 1]; a triangle is filled when both u-w and v-w are
    links, and each filled one is seen from its three edges.
    """
    U = uniq[eu]
    dd = uniq[ev] - U
    # direction code of each edge u->v (-1: not a unit lattice edge)
    code = np.full(len(eu), -1, dtype=np.int64)
    for k, (di, dY) in enumerate(DIRECTIONS):
        code[(dd[:, 0] == di) & (dd[:, 1] == dY)] = k
    del dd
    lo = uniq.min(axis=0)
    nY = int(uniq[:, 1].max() - lo[1]) + 1
    n_cells = float(uniq[:, 0].max() - lo[0] + 1) * nY
    if len(code) and code.min() >= 0 and n_cells <= max(1 << 23, 16 * nv):
        tri_edges = _triangle_edges_dense(uniq, eu, ev, code, lo, nY, int(n_cells))
    else:
        tri_edges = _triangle_edges_sorted(uniq, eu, ev, U, code, nv)
    del U, code
    T = sum(int(t.sum()) for t in tri_edges) // 3
    E = len(eu)
    holes = E - nv + 1 - T  # one piece: a chain's link graph is connected
    # union of filled triangles as a 2-complex: holes = E_f - V_f - T + C_f
    if T == 0:
        return 0, holes, 0
    fe = tri_edges[0] | tri_edges[1]
    del tri_edges
    used = np.zeros(nv, bool)  # vertices of filled triangles (sorted, as np.unique would give)
    used[eu[fe]] = True
    used[ev[fe]] = True
    fv = np.flatnonzero(used)
    remap = -np.ones(nv, np.int64)
    remap[fv] = np.arange(len(fv))
    cf = _components(len(fv), remap[eu[fe]], remap[ev[fe]])
    filled_holes = int(fe.sum()) - len(fv) - T + cf
    return T, int(holes), int(filled_holes)


def _triangle_edges_dense(uniq, eu, ev, code, lo, nY: int, n_cells: int) -> list[np.ndarray]:
    """Per side s = +1, -1: whether edge u-v (direction c) has both other sides of the triangle
    u, v, u + D[c + s].  Unit lattice edges, bounding box of ``n_cells`` cells: one byte per
    cell, bit k set when the vertex there has a link in direction k.  v + D[c + 2s] is the apex
    (D[k] + D[k + 2] = D[k + 1] on the triangle lattice)."""
    cell = (uniq[:, 0] - lo[0]) * nY + (uniq[:, 1] - lo[1])
    cu, cv = cell[eu], cell[ev]
    del cell
    links = np.zeros(n_cells, np.uint8)
    for k in range(6):  # one link per vertex and direction (edges are distinct): no repeats
        m = code == k
        links[cu[m]] |= np.uint8(1 << k)
        links[cv[m]] |= np.uint8(1 << ((k + 3) % 6))
    lu, lv = links[cu], links[cv]
    del links, cu, cv
    out = []
    for s in (1, -1):
        t = (lu >> ((code + s) % 6).astype(np.uint8)) & (
            lv >> ((code + 2 * s) % 6).astype(np.uint8))
        out.append((t & 1).astype(bool))
    return out


def _triangle_edges_sorted(uniq, eu, ev, U, code, nv: int) -> list[np.ndarray]:
    """The same by binary search in sorted vertex and edge keys (any bounding box, any edges)."""
    OFF = 1 << 30
    vkey = (uniq[:, 0] + OFF) * (1 << 31) + (uniq[:, 1] + OFF)  # sorted since uniq is lexsorted
    ekeys = eu * nv + ev  # sorted unique

    def vid(i, Y):
        k = (i + OFF) * (1 << 31) + (Y + OFF)
        pos = np.searchsorted(vkey, k)
        pos = np.minimum(pos, len(vkey) - 1)
        return np.where(vkey[pos] == k, pos, -1)

    def has_edge(x, y):
        ok = (x >= 0) & (y >= 0)
        lo = np.minimum(x, y)
        hi = np.maximum(x, y)
        k = np.where(ok, lo * nv + hi, -1)
        pos = np.minimum(np.searchsorted(ekeys, k), len(ekeys) - 1)
        return ok & (ekeys[pos] == k)

    out = []
    for s in (1, -1):
        w = U + _DIR[(code + s) % 6]
        wid = vid(w[:, 0], w[:, 1])
        out.append(has_edge(eu, wid) & has_edge(ev, wid))
    return out


def _classify_faces(uniq: np.ndarray, ue: np.ndarray, nv: int):
    """Label the lattice triangles of the bounding box into faces of the link graph.

    Returns (bounded non-triangle faces, holes, gaps, largest gap in triangles, gaps of two
    triangles).  The cell (b, Y) of the box holds one triangle: ``R(b, Y)`` = (b, Y), (b, Y+2),
    (b+1, Y+1) when b = Y (mod 2), else ``L(b, Y)`` = (b+1, Y), (b+1, Y+2), (b, Y+1).  Two
    triangles sharing an edge are in one face unless that edge is a link.  Dense grids: vertex
    presence and, per vertex, its links in directions 0 (up), 1 (up-right), 2 (down-right).
    """
    i0, Y0, present, E = _box_grids(uniq, ue, nv)
    nb, nY = present.shape
    # the cells (b, Y), b < nb - 1, Y < nY - 2, as grids (b down, Y across), so that every
    # (b + db, Y + dY) lookup is a slice
    mb, mY = nb - 1, nY - 2
    b_ = np.arange(mb)[:, None]
    Y_ = np.arange(mY)[None, :]
    isR = ((b_ + i0) - (Y_ + Y0)) % 2 == 0
    n, lab = _label_cells(E, isR)
    border = (b_ == 0) | (b_ == nb - 2) | (Y_ <= 1) | (Y_ >= nY - 4)
    outer = np.zeros(n, bool)
    outer[lab[border]] = True
    # filled triangles and triangles with a vertex that is not in the structure
    filled = _filled_cells(E, isR)
    del E
    free = _free_cells(present, isR)
    size = np.bincount(lab.ravel(), minlength=n)
    face_filled = np.zeros(n, bool)
    face_filled[lab[filled]] = True  # a filled triangle is a face of its own
    bounded = ~outer & ~face_filled & (size > 0)
    has_free = np.zeros(n, bool)
    has_free[lab[free]] = True
    holes = bounded & has_free
    gaps = bounded & ~has_free
    max_gap = int(size[gaps].max()) if gaps.any() else 0
    rhombi = int((gaps & (size == 2)).sum())
    return int(bounded.sum()), int(holes.sum()), int(gaps.sum()), max_gap, rhombi


def _box_grids(uniq: np.ndarray, ue: np.ndarray, nv: int):
    """(i0, Y0, present, E): the bounding box with a margin of 3 from (i0, Y0), vertex
    presence on it, and E[c] per vertex whether it has a link in direction c = 0 (up),
    1 (up-right), 2 (down-right)."""
    i0, Y0 = (uniq.min(axis=0) - 3).tolist()
    i1, Y1 = (uniq.max(axis=0) + 3).tolist()
    nb, nY = i1 - i0 + 1, Y1 - Y0 + 1
    present = np.zeros((nb, nY), bool)
    present[uniq[:, 0] - i0, uniq[:, 1] - Y0] = True
    eu, ev = ue // nv, ue % nv
    P, Q = uniq[eu], uniq[ev]
    del eu, ev
    swap = (Q[:, 0] < P[:, 0]) | ((Q[:, 0] == P[:, 0]) & (Q[:, 1] < P[:, 1]))
    if swap.any():  # (never: ids are ranks of lexsorted vertices and u < v)
        P, Q = np.where(swap[:, None], Q, P), np.where(swap[:, None], P, Q)
    d = Q - P  # (0, 2), (1, 1) or (1, -1)
    del Q, swap
    E = np.zeros((3, nb, nY), bool)
    code = np.where(d[:, 0] == 0, 0, np.where(d[:, 1] > 0, 1, 2))
    del d
    E[code, P[:, 0] - i0, P[:, 1] - Y0] = True
    return i0, Y0, present, E


def _label_cells(E: np.ndarray, isR: np.ndarray):
    """(number of faces, face label per cell): the cells' triangles joined across every edge
    that is not a link; graph nodes numbered b * mY + Y."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    E0, E1, E2 = E
    mb, mY = isR.shape
    b_ = np.arange(mb)[:, None]
    Y_ = np.arange(mY)[None, :]
    n_nodes = mb * mY
    idx = np.int32 if n_nodes < 2**31 - 1 else np.int64
    node = np.arange(n_nodes, dtype=idx).reshape(mb, mY)
    src, dst = [], []
    # R(b,Y) -- L(b, Y-1) across (b,Y)-(b+1,Y+1): E1[b, Y]
    m = isR & (Y_ >= 1) & ~E1[:mb, :mY]
    src.append(node[m])
    dst.append(node[m] - 1)
    # R(b,Y) -- L(b, Y+1) across (b,Y+2)-(b+1,Y+1): E2[b, Y+2]
    m = isR & (Y_ + 1 < mY) & ~E2[:mb, 2:]
    src.append(node[m])
    dst.append(node[m] + 1)
    # R(b,Y) -- L(b-1, Y) across the vertical (b,Y)-(b,Y+2): E0[b, Y]
    m = isR & (b_ >= 1) & ~E0[:mb, :mY]
    src.append(node[m])
    dst.append(node[m] - mY)
    del node, m
    src_a = np.concatenate(src)
    dst_a = np.concatenate(dst)
    del src, dst
    A = coo_matrix((np.ones(len(src_a), np.int8), (src_a, dst_a)), shape=(n_nodes, n_nodes))
    del src_a, dst_a
    n, lab = connected_components(A, directed=False)
    return n, lab.reshape(mb, mY)


def _filled_cells(E: np.ndarray, isR: np.ndarray) -> np.ndarray:
    """Per cell: whether its triangle's three sides are links."""
    E0, E1, E2 = E
    mb, mY = isR.shape
    filledR = E0[:mb, :mY] & E1[:mb, :mY] & E2[:mb, 2:]
    filledL = E0[1:, :mY] & E2[:mb, 1 : mY + 1] & E1[:mb, 1 : mY + 1]
    return np.where(isR, filledR, filledL)


def _free_cells(present: np.ndarray, isR: np.ndarray) -> np.ndarray:
    """Per cell: whether its triangle has a vertex that is not in the structure."""
    mb, mY = isR.shape
    freeR = ~present[:mb, :mY] | ~present[:mb, 2:] | ~present[1:, 1 : mY + 1]
    freeL = ~present[1:, :mY] | ~present[1:, 2:] | ~present[:mb, 1 : mY + 1]
    return np.where(isR, freeR, freeL)

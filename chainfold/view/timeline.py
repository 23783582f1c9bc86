"""Every link's life in a fold, from the log: when it was told to fold, when it reported done,
whether it latched or faulted, and where it lies (the replay's reconstruction).

State of link ``k`` at time ``t`` (seconds from the log's first frame):

* ``waiting``  before it was told to fold (still on the spool: not drawn, or as the plan's ghost);
* ``turning``  from the moment it was told to fold (its predecessor's FOLD_DONE, which a
  pipelined fold starts it on, or the host's FOLD_CMD when that came later: an online fold, a
  lost FOLD_DONE) to its own FOLD_DONE; drawn turning from straight on to its measured angle;
* ``folded``   after its FOLD_DONE, tip free;
* ``latched``  after its FOLD_DONE, tip latched onto an existing vertex;
* ``faulted``  from its EMCY on (or its FOLD_DONE with a failed latch; or, for the culprit of a
  halted fold that sent no EMCY, from the halt on).

A link that faulted before it reported FOLD_DONE (a stuck actuator) is not in the
reconstruction; the one right after its end is drawn at the angle its EMCY reports.
The page (``assets/view.js``) computes the same states; the browser tests compare the two.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bus.protocol import Latch

__all__ = ["RESULTS", "ROLES", "STATES", "LinkTimeline", "build_timeline"]

STATES = ("waiting", "turning", "folded", "latched", "faulted")
WAITING, TURNING, FOLDED, LATCHED, FAULTED = range(5)
#: what a link's FOLD_DONE said: tip free, latched, latch failed; inferred (filled from the
#: plan, no FOLD_DONE); never (faulted before its FOLD_DONE)
RESULTS = ("folded", "latched", "latch_failed", "inferred", "never")
#: the plan's label kinds (host_planner.plan.LABEL_KINDS), "unknown" without a plan
ROLES = ("unknown", "strip", "zigzag", "connector", "climb", "pipe", "extra", "other",
         "brace")


@dataclass
class LinkTimeline:
    """Links 1..m (m = the reconstruction's n, plus one link that faulted right after its end)."""

    start: np.ndarray   # (m,) told to fold
    done: np.ndarray    # (m,) FOLD_DONE (inf: never)
    fault: np.ndarray   # (m,) faulted from (inf: never)
    fault_code: np.ndarray  # (m,) uint8 EMCY fault code (0: none)
    result: np.ndarray  # (m,) uint8 index into RESULTS
    angle: np.ndarray   # (m,) measured joint angle, degrees (a link that never folded: its EMCY's)
    turn: np.ndarray    # (m,) int8 rounded turn code (0 for node 1 and a link that never folded)
    role: np.ndarray    # (m,) uint8 index into ROLES
    vertices: np.ndarray  # (m+1, 2) p0..pm
    n_structure: int    # links in the reconstruction (the rest never folded)
    base_direction: float  # degrees, direction of link 1 at angle 0

    @property
    def m(self) -> int:
        return len(self.start)

    def states_at(self, t: float) -> np.ndarray:
        st = np.full(self.m, WAITING, np.uint8)
        st[t >= self.start] = TURNING
        done = t >= self.done
        st[done] = FOLDED
        st[done & (self.result == RESULTS.index("latched"))] = LATCHED
        st[(t >= self.fault) | (done & (self.result == RESULTS.index("latch_failed")))] = FAULTED
        return st

    def segments_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(segments (k, 2, 2), states (k,))`` of the links drawn at ``t`` (all but the
        waiting ones), turning links at their angle of the moment."""
        st = self.states_at(t)
        idx = np.flatnonzero(st != WAITING)
        V = self.vertices
        seg = np.stack([V[idx], V[idx + 1]], axis=1) if len(idx) else np.zeros((0, 2, 2))
        moving = np.flatnonzero((st[idx] == TURNING) | ((st[idx] == FAULTED) &
                                                       (self.done[idx] > t)))
        for j in moving:
            k = int(idx[j])
            seg[j, 1] = self.tip_at(k, t)
        return seg, st[idx]

    def tip_at(self, k: int, t: float) -> np.ndarray:
        """Tip of link ``k+1`` (0-based ``k``) while it turns: from straight on towards its
        angle, linearly in time (a link that never folded reaches its EMCY angle at its fault)."""
        end = self.done[k] if math.isfinite(self.done[k]) else self.fault[k]
        u = 1.0 if not math.isfinite(end) or end <= self.start[k] else \
            min(1.0, max(0.0, (t - self.start[k]) / (end - self.start[k])))
        V = self.vertices
        if k == 0:
            prev = self.base_direction
        else:
            d = V[k] - V[k - 1]
            prev = math.degrees(math.atan2(d[1], d[0]))
        a = math.radians(prev + u * self.angle[k])
        l = float(np.hypot(*(V[k + 1] - V[k])))
        return V[k] + l * np.array([math.cos(a), math.sin(a)])


def build_timeline(recon, scan, rel, *, labels=None, culprit: int | None = None,
                   halt_t: float | None = None) -> LinkTimeline:
    """The timeline of a :class:`~chainfold.replay.Reconstruction` and the
    :class:`~chainfold.view.scan.LogScan` it came from; ``rel(t)`` turns a log timestamp into
    the view's time."""
    n = recon.n_links
    sess = scan.rec.sessions.get(recon.session) if recon.session is not None else None
    t_first = rel(scan.t[0]) if scan.n else 0.0
    s_start = rel(sess.started) if sess is not None and sess.started is not None else t_first
    emcy = _first_emcy(scan, rel)
    extra = n + 1 in emcy and n + 1 not in {r.node for r in recon.folds if r is not None}
    m = n + (1 if extra else 0)
    start = np.zeros(m)
    done = np.full(m, np.inf)
    fault = np.full(m, np.inf)
    code = np.zeros(m, np.uint8)
    result = np.zeros(m, np.uint8)
    angle = np.zeros(m)
    turn = np.zeros(m, np.int8)
    cmds = scan.fold_cmds
    prev = s_start
    for k in range(1, n + 1):
        r = recon.folds[k - 1]
        if r is None:
            start[k - 1] = done[k - 1] = prev
            result[k - 1] = RESULTS.index("inferred")
        else:
            d = rel(r.t_first)
            start[k - 1], done[k - 1] = _swing_start(cmds.get(k, ()), prev, d, rel), d
            result[k - 1] = RESULTS.index({int(Latch.engaged): "latched",
                                           int(Latch.failed): "latch_failed"}.get(
                                               int(r.latch), "folded"))
            prev = d
        angle[k - 1] = float(recon.angles[k - 1])
        turn[k - 1] = int(recon.turns_all[k - 1]) if k >= 2 else 0
    V = np.asarray(recon.vertices, float).reshape(-1, 2)
    base_dir = float(recon.base.direction_deg)
    if extra:  # the link past the chain's end that reported a fault: drawn where it swung
        tf, c, ang = emcy[n + 1]
        start[n] = _swing_start(cmds.get(n + 1, ()), prev, tf, rel)
        result[n] = RESULTS.index("never")
        angle[n] = ang
        V = np.vstack([V, _tip_past_the_end(V, n, base_dir, ang, float(recon.base.link_length))])
    for node, (t, c, _a) in emcy.items():
        if 1 <= node <= m:
            fault[node - 1] = t
            code[node - 1] = c
    if culprit and 1 <= culprit <= m and not math.isfinite(fault[culprit - 1]) and \
            halt_t is not None:
        fault[culprit - 1] = halt_t
    role = _roles(labels, m)
    return LinkTimeline(start, done, fault, code, result, angle, turn, role, V, n, base_dir)


def _first_emcy(scan, rel) -> dict[int, tuple[float, int, float]]:
    """Each node's first EMCY in the log: node -> (view time, fault code, angle)."""
    emcy: dict[int, tuple[float, int, float]] = {}
    for node, t, code, ang in scan.emcy:
        if node not in emcy:
            emcy[node] = (rel(t), code, ang)
    return emcy


def _swing_start(cmd_times, prev: float, until: float, rel) -> float:
    """When a link's swing began: its first FOLD_CMD after ``prev`` (the link before it done)
    and not after ``until`` (its own report), else ``prev``; never after ``until``."""
    begin = prev
    for tc in cmd_times:
        if prev < rel(tc) <= until:
            begin = rel(tc)
            break
    return min(begin, until)


def _tip_past_the_end(V, n: int, base_dir: float, angle: float, l: float):
    """The far vertex of link n+1 at joint ``angle`` after the chain's n links (``V``)."""
    if n >= 1:
        d = V[n] - V[n - 1]
        th = math.degrees(math.atan2(d[1], d[0]))
    else:
        th = base_dir
    a = math.radians(th + angle)
    return V[n] + l * np.array([math.cos(a), math.sin(a)])


def _roles(labels, m: int):
    """Each link's role (:data:`ROLES`) from the plan's labels ("climb:...": climb)."""
    role = np.zeros(m, np.uint8)
    if labels:
        for k in range(min(m, len(labels))):
            kind = str(labels[k]).partition(":")[0]
            role[k] = ROLES.index(kind) if kind in ROLES else ROLES.index("other")
    return role

"""Rebuild the fold from a log alone: which link folded to which angle, in what order, which
latches closed; written as a ``chainfold.plan/1`` structure.

What the log gives (``FOLD_DONE`` of every link: node, measured joint angle, latch state, tip
contact, boundary sensor, turn code, seq; the plan download ``PLAN_BEGIN``/``PLAN_CHUNK``/
``PLAN_END``; ``CHAIN_REPORT``; ``ESTOP``/``EMCY``) is not enough for geometry: the link length
and the base pose (``p0`` and the direction of link 1, which the spool holds) never go over the
bus. They come from a :class:`BasePose`: ``--plan PLAN.json`` (its link length, p0, direction of
link 1 and lattice frame) or ``--link-length L`` with the default pose of the simulated world
(``p0 = (0, 0)``, link 1 along +x, 0 degrees), which ``--base X,Y,DEG`` overrides.

Joint conventions (docs/design.md, link_firmware/sim/world.py): node ``k`` drives joint ``k-1``; its
measured angle is the turn from link ``k-1`` to link ``k`` (node 1: relative to the base
direction). Vertices are the forward kinematics of the measured angles
(``theta_k = direction + sum(angle_1..angle_k)``, ``p_k = p_(k-1) + l (cos theta_k, sin
theta_k)``); ``turns`` are the angles of nodes 2..N rounded to multiples of 60 degrees (the max
rounding error is reported; ``snap=True`` writes the vertices of the rounded turns instead).

What a link says of its fold is its FOLD_DONE and, when the host asked (a FOLD_DONE lost or
corrupted, the host's last sweep), its ``STATUS`` reply: a STATUS in state ``folded`` is a
report like a FOLD_DONE (angle, latch, contact, boundary, turn) and so is counted, its node
listed as ``from_status`` when it is the only one.

Per session: the structure is the session of the last fold report (or the one asked for). A
link that reported twice keeps its last report (a re-fold after a reboot is the truth) and its
first time for the order. A node that never reported between folded ones is filled from the
plan's turn when the log (or ``--plan``) holds the plan, and listed as inferred; otherwise the
structure stops before it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bus.codec import PlanAssembler, plan_crc
from bus.protocol import ChainKind, Fn, Latch, State

from .decode import Item

__all__ = ["BasePose", "FoldRecord", "Reconstruction", "Reconstructor"]


@dataclass
class BasePose:
    link_length: float = 1.0
    p0: tuple[float, float] = (0.0, 0.0)
    direction_deg: float = 0.0
    lattice: object = None  # host_planner.lattice.LatticeFrame or None (derived)
    lattice_start: tuple[int, int] = (0, 0)
    lattice_dir: int = 0  # direction code (0..5) of link 1 in lattice coordinates
    planned_turns: list[int] | None = None  # from --plan, to compare and fill gaps
    source: str = "default"

    @classmethod
    def from_plan(cls, plan) -> BasePose:
        from host_planner.lattice import DIRECTION_OF, LatticeFrame
        V = np.asarray(plan.vertices, float)
        l = float(plan.link_length)
        d = V[1] - V[0]
        direction = math.degrees(math.atan2(d[1], d[0]))
        frame = plan.lattice
        start, dcode = (0, 0), 0
        if plan.lattice_vertices is not None and frame is not None:
            lv = np.asarray(plan.lattice_vertices, np.int64)
            start = (int(lv[0, 0]), int(lv[0, 1]))
            dcode = DIRECTION_OF[(int(lv[1, 0] - lv[0, 0]), int(lv[1, 1] - lv[0, 1]))]
        else:
            frame = LatticeFrame(l, direction - 90.0, (float(V[0, 0]), float(V[0, 1])))
        turns = None if plan.turns is None else [int(t) for t in plan.turns]
        return cls(l, (float(V[0, 0]), float(V[0, 1])), direction, frame, start, dcode, turns,
                   "plan")

    def frame(self):
        from host_planner.lattice import LatticeFrame
        if self.lattice is not None:
            return self.lattice
        return LatticeFrame(self.link_length, self.direction_deg - 90.0, tuple(self.p0))


@dataclass
class FoldRecord:
    node: int
    t: float  # last report
    t_first: float
    angle: float
    latch: int
    contact: int
    boundary: int
    turn: int
    seq: int
    session: int
    reports: int = 1
    source: str = "FOLD_DONE"   # the first report's frame: FOLD_DONE, or STATUS (a reply)


@dataclass
class _Session:
    folds: dict = field(default_factory=dict)  # node -> FoldRecord
    plan: PlanAssembler | None = None
    plan_n: int | None = None
    plan_crc: int | None = None
    plan_ready: tuple | None = None  # (count, crc, t)
    started: float | None = None  # NMT start time


class Reconstructor:
    """Feed it every classified frame (:meth:`add`); :meth:`result` builds the structure."""

    def __init__(self):
        self.sessions: dict[int, _Session] = {}
        self.last_fold_session: int | None = None
        self.enumerated: tuple | None = None  # (count, t)
        self.events: list[dict] = []  # ESTOP, EMCY, BOOTUP (first few hundred)
        self.n_events = 0
        self.t_last: float | None = None

    def _s(self, session: int) -> _Session:
        s = self.sessions.get(session)
        if s is None:
            s = self.sessions[session] = _Session()
        return s

    def _event(self, d: dict) -> None:
        self.n_events += 1
        if len(self.events) < 500:
            self.events.append(d)

    def add(self, frame, item: Item) -> None:
        self.t_last = frame.timestamp
        if item.kind != "msg":
            return
        fn = item.fn
        sig = item.signals
        t = frame.timestamp
        if fn == Fn.FOLD_DONE or (fn == Fn.STATUS and sig["State"] == State.folded
                                  and sig["Session"]):
            self._fold_report(item.node, t, sig, fn == Fn.FOLD_DONE)
        elif fn == Fn.PLAN_BEGIN:
            s = self._s(sig["Session"])
            s.plan = PlanAssembler(sig["Session"], sig["NTurns"], sig["Crc"])
            s.plan_n, s.plan_crc = sig["NTurns"], sig["Crc"]
        elif fn == Fn.PLAN_CHUNK:
            s = self._s(sig["Session"])
            if s.plan is None:
                s.plan = PlanAssembler(sig["Session"])
            s.plan.add(item.node, frame.data)
        elif fn == Fn.PLAN_END:
            s = self._s(sig["Session"])
            if s.plan is None:
                s.plan = PlanAssembler(sig["Session"])
            s.plan.n_turns, s.plan.crc = sig["Count"], sig["Crc"]
            s.plan_n, s.plan_crc = sig["Count"], sig["Crc"]
        elif fn == Fn.CHAIN_REPORT:
            if sig["Kind"] == ChainKind.enumerated:
                self.enumerated = (sig["Count"], t)
            elif sig["Kind"] == ChainKind.plan_ready:
                self._s(sig["Session"]).plan_ready = (sig["Count"], sig["Crc"], t)
        elif fn == Fn.NMT:
            if sig["Command"] == 1 and sig["Session"]:  # start
                s = self._s(sig["Session"])
                if s.started is None:
                    s.started = t
        elif fn == Fn.ESTOP:
            self._event({"t": t, "msg": "ESTOP", "reason": int(sig["Reason"]),
                         "culprit": sig["Culprit"]})
        elif fn == Fn.EMCY:
            self._event({"t": t, "msg": "EMCY", "node": item.node,
                         "fault": int(sig["FaultCode"]), "angle": sig["Angle"]})
        elif fn == Fn.BOOTUP:
            self._event({"t": t, "msg": "BOOTUP", "node": item.node, "reason": int(sig["Reason"]),
                         "angle": sig["Angle"]})

    def _fold_report(self, node: int, t: float, sig: dict, fold_done: bool) -> None:
        """A FOLD_DONE, or a STATUS of a folded link (its Seq is the request's, not kept)."""
        ses = sig["Session"]
        s = self._s(ses)
        r = s.folds.get(node)
        turn = sig["Turn"]
        if not fold_done:
            # a STATUS's Turn is the link's turn in the plan it holds (0 without a plan, e.g.
            # rebooted, then folded by FOLD_CMD): the fold it reports is the angle it measures
            turn = max(-2, min(2, round(sig["Angle"] / 60.0)))
        if r is None:
            s.folds[node] = FoldRecord(node, t, t, sig["Angle"], sig["Latch"], sig["Contact"],
                                       sig["Boundary"], turn,
                                       sig["Seq"] if fold_done else 0, ses,
                                       source="FOLD_DONE" if fold_done else "STATUS")
        else:
            r.t, r.angle, r.latch, r.contact = t, sig["Angle"], sig["Latch"], sig["Contact"]
            r.boundary, r.turn = sig["Boundary"], turn
            if fold_done:
                r.seq = sig["Seq"]
            r.reports += 1
        self.last_fold_session = ses

    # -----------------------------------------------------------------------------------------
    def result(self, base: BasePose, session: int | None = None, snap: bool = False
               ) -> Reconstruction:
        if session is None:
            session = self.last_fold_session
        s = self.sessions.get(session) if session is not None else None
        return Reconstruction.build(self, s, session, base, snap)


@dataclass
class Reconstruction:
    session: int | None
    base: BasePose
    folds: list  # FoldRecord of nodes 1..n in chain order (inferred ones: None)
    n_links: int
    expected_links: int | None
    expected_from: str | None
    order: list[int]  # nodes by time of first FOLD_DONE
    out_of_order: list[int]
    inferred: list[int]
    from_status: list[int]  # nodes whose only fold report is a STATUS reply
    beyond_gap: list[int]  # folded nodes not in the structure (after an unfillable gap)
    stop_reason: str | None
    angles: np.ndarray
    turns_all: np.ndarray  # rounded turn code per node 1..n
    rounding_error: float
    rounding_node: int | None
    vertices: np.ndarray
    lattice_vertices: np.ndarray
    latches: list[dict]
    anomalies: list[str]
    planned: list[int] | None
    plan_source: str | None
    plan_mismatch: list[dict]
    last_node: int | None
    last_time: float | None
    log_end: float | None
    events: list[dict]
    complete: bool
    snap: bool = False

    @classmethod
    def build(cls, rec: Reconstructor, s: _Session | None, session, base: BasePose,
              snap: bool) -> Reconstruction:
        folds = dict(s.folds) if s else {}
        planned, plan_source = _planned(s, base)
        expected, expected_from = _expected(rec, s, base)
        order = sorted(folds, key=lambda k: (folds[k].t_first, k))
        out_of_order = [k for i, k in enumerate(order) if i and k < order[i - 1]]
        chain, inferred, angles, stop_reason = _chain(folds, planned)
        n = len(chain)
        beyond = sorted(k for k in folds if k > n) if stop_reason else []
        a = np.asarray(angles, float)
        t_all = np.rint(a / 60.0).astype(np.int64)
        bad = np.flatnonzero(np.abs(t_all) >= 3)
        if len(bad):  # a fold-back: the structure stops before it
            j = int(bad[0])
            stop_reason = (f"node {j + 1} reports {a[j]:.2f} deg: a fold-back of 180 degrees is "
                           "not a lattice turn; structure stops before it")
            beyond = sorted(set(beyond) | {k for k in folds if k > j})
            chain, a, t_all = chain[:j], a[:j], t_all[:j]
            inferred = [x for x in inferred if x <= j]
            n = j
        err = np.abs(a - 60.0 * t_all)
        V = _vertices(base, 60.0 * t_all if snap else a)
        lat = _lattice_chain(base, t_all)
        latches, anomalies = _latches(chain, lat, t_all)
        mism = _plan_mismatch(planned, chain, t_all, a, anomalies)
        real = [r for r in chain if r is not None]
        last = max(real, key=lambda r: r.t_first) if real else None
        complete = expected is not None and n == expected and not stop_reason
        from_status = [r.node for r in chain if r is not None and r.source == "STATUS"]
        return cls(session, base, chain, n, expected, expected_from, order, out_of_order,
                   inferred, from_status, beyond, stop_reason, a, t_all,
                   float(err.max()) if n else 0.0, int(np.argmax(err)) + 1 if n else None, V,
                   lat, latches, anomalies, planned, plan_source, mism, last.node if last else None,
                   last.t_first if last else None, rec.t_last, rec.events, complete, snap)

    # -----------------------------------------------------------------------------------------
    @property
    def turns(self) -> np.ndarray:
        """Turns of joints 1..N-1 (the plan's ``turns``: nodes 2..N)."""
        return self.turns_all[1:].astype(np.int8)

    def to_plan(self, log_path: str | None = None):
        from host_planner.plan import Plan
        if self.n_links < 1:
            raise ValueError("no link folded in the log: nothing to write")
        return Plan(link_length=self.base.link_length, vertices=self.vertices,
                    lattice_vertices=self.lattice_vertices, turns=self.turns,
                    lattice=self.base.frame(), meta=self.meta(log_path))

    def meta(self, log_path: str | None = None) -> dict:
        return {
            "source": "chainfold replay --reconstruct",
            "log": log_path,
            "session": self.session,
            "base": {"source": self.base.source, "p0": list(self.base.p0),
                     "direction_deg": self.base.direction_deg,
                     "link_length": self.base.link_length},
            "complete": self.complete,
            "expected_links": self.expected_links,
            "stopped": self.stop_text(),
            "last_node": self.last_node, "last_time": self.last_time,
            "vertices_from": "rounded turns" if self.snap else "measured angles",
            "max_rounding_error_deg": self.rounding_error,
            "max_rounding_error_node": self.rounding_node,
            "angles_deg": [round(float(x), 2) for x in self.angles],
            "order": self.order,
            "inferred_nodes": self.inferred,
            "from_status_nodes": self.from_status,
            "latches": self.latches,
            "anomalies": self.anomalies,
        }

    def stop_text(self) -> str | None:
        if self.complete:
            return None
        if self.last_node is None:
            return "no link folded"
        where = f"last node folded {self.last_node} at t={self.last_time:.6f}"
        if self.stop_reason:
            return f"{self.stop_reason}; {where}"
        nxt = self.n_links + 1
        exp = (f" of {self.expected_links}" if self.expected_links is not None else "")
        return f"stopped after {self.n_links}{exp} links: {where}; node {nxt} never reported " \
               f"FOLD_DONE (log ends at t={self.log_end:.6f})"

    def to_json(self) -> dict:
        return {
            "session": self.session, "n_links": self.n_links,
            "expected_links": self.expected_links, "complete": self.complete,
            "stopped": self.stop_text(), "last_node": self.last_node,
            "last_time": self.last_time, "order": self.order,
            "out_of_order": self.out_of_order, "inferred_nodes": self.inferred,
            "from_status_nodes": self.from_status,
            "beyond_gap": self.beyond_gap,
            "max_rounding_error_deg": self.rounding_error,
            "max_rounding_error_node": self.rounding_node,
            "turns": self.turns.astype(int).tolist(),
            "folds": [None if r is None else {
                "node": r.node, "t": r.t_first, "angle": r.angle,
                "latch": Latch(r.latch).name, "contact": r.contact, "boundary": r.boundary,
                "turn": r.turn, "seq": r.seq, "reports": r.reports, "source": r.source}
                for r in self.folds],
            "latches": self.latches, "anomalies": self.anomalies,
            "plan_source": self.plan_source, "plan_mismatch": self.plan_mismatch,
            "events": self.events[:50],
        }

    def text(self, rows: int = 30) -> str:
        out: list[str] = []
        add = out.append
        add(f"== reconstruct (session {self.session}) ==")
        exp = f" of {self.expected_links} ({self.expected_from})" if self.expected_links else ""
        add(f"links folded: {self.n_links}{exp}" + (", complete" if self.complete else ""))
        b = self.base
        add(f"base pose ({b.source}): l = {b.link_length:g}, p0 = ({b.p0[0]:g}, {b.p0[1]:g}), "
            f"link 1 at {b.direction_deg:g} deg")
        if len(self.order) <= rows:
            add("order: " + ", ".join(map(str, self.order)))
        else:
            add(f"order: {', '.join(map(str, self.order[:10]))}, ... "
                f"{', '.join(map(str, self.order[-5:]))}")
        add("  " + ("sequential" if not self.out_of_order else
                    f"out of order: {len(self.out_of_order)} nodes, first "
                    f"{self.out_of_order[:10]}"))
        node = self.rounding_node  # set with the first link
        if self.n_links and node is not None:
            add(f"max rounding error: {self.rounding_error:.2f} deg (node {node}: "
                f"{self.angles[node - 1]:.2f} deg -> {60 * int(self.turns_all[node - 1]):+d})")
        for r in self.folds[:rows] if self.n_links <= rows else []:
            if r is not None:
                add(f"  node {r.node:<5} t={r.t_first:.6f} angle {r.angle:8.2f} deg -> "
                    f"{round(r.angle / 60):+d}  latch {Latch(r.latch).name:<8} "
                    f"contact {r.contact} boundary {r.boundary}"
                    + (f" ({r.reports} reports)" if r.reports > 1 else ""))
        if self.from_status:
            add(f"from STATUS replies (no FOLD_DONE): nodes {self.from_status[:20]}")
        if self.inferred:
            add(f"inferred from the plan (no report): nodes {self.inferred[:20]}")
        add(f"latches closed: {len(self.latches)}" + ("" if not self.latches else ": " + ", ".join(
            f"node {x['node']}" + (f" onto p{x['onto_vertex']}" if x['onto_vertex'] is not None
                                   else "") for x in self.latches[:rows])))
        if self.planned is not None:
            if self.plan_mismatch:
                m = self.plan_mismatch[0]
                add(f"plan ({self.plan_source}): {len(self.plan_mismatch)} turns differ, first at "
                    f"node {m['node']}: folded {m['folded']:+d}, planned {m['planned']:+d}")
            else:
                add(f"plan ({self.plan_source}): every folded turn agrees")
        for e in self.events[:10]:
            add(f"  event ({e['t']:.6f}) " + " ".join(f"{k}={v}" for k, v in e.items()
                                                       if k != "t"))
        for an in self.anomalies[:rows]:
            add(f"  ! {an}")
        st = self.stop_text()
        add(f"stopped: {st}" if st else "fold complete")
        return "\n".join(out)


# ---------------------------------------------------------------------------------------------
# the steps of Reconstruction.build
# ---------------------------------------------------------------------------------------------
def _planned(s: _Session | None, base: BasePose) -> tuple[list[int] | None, str | None]:
    """The planned turns: the session's download in the log (its CRC checked), else the plan
    file's."""
    if s is not None and s.plan is not None and s.plan.complete():
        try:
            planned = s.plan.turns()
            return planned, "log" + ("" if s.plan.crc is None or plan_crc(planned) == s.plan.crc
                                     else " (CRC mismatch)")
        except (KeyError, ValueError):
            pass
    if base.planned_turns is not None:
        return list(base.planned_turns), "plan file"
    return None, None


def _expected(rec: Reconstructor, s: _Session | None, base: BasePose
              ) -> tuple[int | None, str | None]:
    """How many links the fold should have, and where that comes from."""
    if s is not None and s.plan_n is not None:
        return s.plan_n + 1, "PLAN_BEGIN/END of the session"
    if s is not None and s.plan_ready is not None:
        return s.plan_ready[0], "CHAIN_REPORT plan_ready"
    if base.planned_turns is not None:
        return len(base.planned_turns) + 1, "plan file"
    if rec.enumerated is not None:
        return rec.enumerated[0], "CHAIN_REPORT enumerated"
    return None, None


def _chain(folds: dict, planned: list[int] | None
           ) -> tuple[list, list[int], list[float], str | None]:
    """Nodes 1.. in chain order: ``(records (None: inferred), inferred nodes, angles, why it
    stops early)``. A node without FOLD_DONE is filled from the plan's turn when there is a
    plan; otherwise the structure stops before it."""
    chain: list = []
    inferred: list[int] = []
    angles: list[float] = []
    for k in range(1, (max(folds) if folds else 0) + 1):
        r = folds.get(k)
        if r is not None:
            chain.append(r)
            angles.append(r.angle)
        elif planned is not None and (k == 1 or k - 2 < len(planned)):
            chain.append(None)
            inferred.append(k)
            angles.append(0.0 if k == 1 else 60.0 * planned[k - 2])
        else:
            return chain, inferred, angles, f"node {k} has no FOLD_DONE nor STATUS of its fold " \
                f"(and no plan to fill it from)"
    return chain, inferred, angles, None


def _vertices(base: BasePose, angles: np.ndarray) -> np.ndarray:
    """Forward kinematics of node angles from the base pose: p0..pn."""
    n = len(angles)
    th = np.radians(base.direction_deg + np.cumsum(angles))
    steps = base.link_length * np.stack([np.cos(th), np.sin(th)], axis=-1) if n else \
        np.zeros((0, 2))
    p0 = np.asarray(base.p0, float)
    return np.vstack([p0[None, :], p0 + np.cumsum(steps, axis=0)])


def _lattice_chain(base: BasePose, t_all: np.ndarray) -> np.ndarray:
    """The lattice vertices of the rounded turns, from the base's lattice start."""
    from host_planner.lattice import DIRECTIONS
    n = len(t_all)
    lat = np.zeros((n + 1, 2), np.int64)
    lat[0] = base.lattice_start
    d = base.lattice_dir
    D = np.asarray(DIRECTIONS, np.int64)
    for i in range(n):
        d = (d - int(t_all[i])) % 6
        lat[i + 1] = lat[i] + D[d]
    return lat


def _latches(chain: list, lat: np.ndarray, t_all: np.ndarray) -> tuple[list[dict], list[str]]:
    """Which tips landed on an existing vertex, which latches closed, and what disagrees."""
    first_at: dict = {}
    latches: list[dict] = []
    anomalies: list[str] = []
    closed_wrong = []
    for i in range(len(chain) + 1):
        key = (int(lat[i, 0]), int(lat[i, 1]))
        j = first_at.get(key)
        if i >= 1:
            r = chain[i - 1]
            lands = j is not None and j != i - 1
            if r is not None:
                engaged = r.latch == Latch.engaged
                if engaged:
                    latches.append({"node": i, "t": r.t, "onto_vertex": j if lands else None,
                                    "lattice_vertex": list(key), "contact": r.contact})
                if lands and not engaged:
                    anomalies.append(f"node {i}: tip on p{j} but latch {Latch(r.latch).name}")
                elif engaged and not lands:
                    anomalies.append(f"node {i}: latch engaged but no vertex under its tip")
                if r.contact and not lands:
                    closed_wrong.append(i)
                if r.latch == Latch.failed:
                    anomalies.append(f"node {i}: latch failed")
                if r.turn != int(t_all[i - 1]):
                    anomalies.append(f"node {i}: reports Turn={r.turn:+d} but measured "
                                     f"{r.angle:.2f} deg")
            elif lands:
                anomalies.append(f"node {i} (inferred): tip on p{j}, latch unknown")
        if j is None:
            first_at[key] = i
    anomalies += [f"node {i}: contact reported but no vertex under its tip" for i in closed_wrong]
    return latches, anomalies


def _plan_mismatch(planned: list[int] | None, chain: list, t_all: np.ndarray, a: np.ndarray,
                   anomalies: list[str]) -> list[dict]:
    """The first 20 folded turns that differ from the plan (node 1 must be at 0 degrees)."""
    mism: list[dict] = []
    if planned is None:
        return mism
    n = len(chain)
    for i in range(2, n + 1):
        if i - 2 < len(planned) and int(t_all[i - 1]) != planned[i - 2] and \
                chain[i - 1] is not None and len(mism) < 20:
            mism.append({"node": i, "folded": int(t_all[i - 1]), "planned": int(planned[i - 2])})
    if n >= 1 and int(t_all[0]) != 0:
        anomalies.append(f"node 1 (laid by the base) reports {a[0]:.2f} deg")
    return mism


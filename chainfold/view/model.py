"""Everything the viewer shows of one run, from its log (and, when given, its plan, shape,
report and the faults its simulated bus injected): :func:`build_view` -> :class:`View`.

The fold is the replay's reconstruction (``chainfold replay --reconstruct``, with the same base
pose: the plan's, else the report's, else the default pose with ``l = 1``), so the page draws
what the log says. Times are seconds from the log's first frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chainfold.replay import BasePose

from .scan import MARKER_KINDS, LogScan
from .timeline import LinkTimeline, build_timeline

__all__ = ["View", "ViewError", "base_from_report", "build_view", "plan_mismatch"]


class ViewError(ValueError):
    """Inputs that do not fit together (a plan that is not the log's, a report of another run)."""


@dataclass
class View:
    scan: LogScan
    recon: Any  # chainfold.replay.Reconstruction
    timeline: LinkTimeline
    t0: float
    duration: float
    outcome: dict
    markers: dict  # t (float64), kind (uint8), frame (int32, -1: none), sub (uint8)
    injected_kinds: list[str]
    plan: Any = None
    region: Any = None
    report: dict | None = None
    title: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def n_links(self) -> int:
        return self.recon.n_links

    def frame_us(self) -> np.ndarray:
        """Frame times in whole microseconds from the first frame (the page's times)."""
        t = np.frombuffer(self.scan.t, np.float64) if self.scan.n else np.zeros(0)
        return np.round((t - self.t0) * 1e6).astype(np.int64)

    def frame_times(self) -> np.ndarray:
        """Frame times in seconds from the first frame, as the page has them."""
        return self.frame_us() / 1e6

    def marker_counts(self) -> dict[str, int]:
        kinds = np.bincount(self.markers["kind"], minlength=len(MARKER_KINDS))
        return {k: int(kinds[i]) for i, k in enumerate(MARKER_KINDS) if kinds[i]}


def base_from_report(report: dict) -> BasePose | None:
    """The base pose a run's report implies: its world's first joint and link 1 (an online run's
    report has no plan to take it from)."""
    V = report.get("vertices") if isinstance(report, dict) else None
    if not V or len(V) < 2:
        return None
    (x0, y0), (x1, y1) = V[0], V[1]
    lat = report.get("lattice") or {}
    l = float(lat.get("link_length") or math.hypot(x1 - x0, y1 - y0))
    return BasePose(l, (float(x0), float(y0)), math.degrees(math.atan2(y1 - y0, x1 - x0)),
                    source="report")


def plan_mismatch(plan, scan: LogScan, recon) -> str | None:
    """Why ``plan`` is not the plan of the log's fold (None: it fits)."""
    turns = [] if plan.turns is None else [int(t) for t in plan.turns]
    s = scan.rec.sessions.get(recon.session) if recon.session is not None else None
    if s is not None and s.plan_n is not None and s.plan_n != len(turns):
        return (f"the log downloads a plan of {s.plan_n} turns ({s.plan_n + 1} links), the plan "
                f"has {len(turns)} ({plan.n_links} links)")
    if s is not None and s.plan_crc is not None and turns:
        from bus.codec import plan_crc
        if plan_crc(turns) != s.plan_crc:
            return (f"the log's plan download has CRC 0x{s.plan_crc:08X}, the plan's turns "
                    f"0x{plan_crc(turns):08X}")
    if recon.n_links > plan.n_links:
        return f"{recon.n_links} links folded in the log, the plan has {plan.n_links}"
    for r in recon.folds[1:]:
        if r is not None and r.node - 2 < len(turns) and r.turn != turns[r.node - 2]:
            return (f"node {r.node} folded turn {r.turn:+d} in the log, the plan says "
                    f"{turns[r.node - 2]:+d}")
    return None


def _outcome(report, recon, scan: LogScan, halt_i: int | None) -> dict:
    if report is not None and "outcome" in report:
        return {"source": "report", "ok": bool(report.get("ok")),
                "outcome": str(report["outcome"]), "reason": str(report.get("reason", "")),
                "culprit": int(report.get("culprit") or 0)}
    est = [e for e in recon.events if e.get("msg") == "ESTOP"]
    if est:
        from bus.protocol import EstopReason
        e = est[0]
        try:
            why = EstopReason(e["reason"]).name
        except ValueError:
            why = str(e["reason"])
        return {"source": "log", "ok": False, "outcome": "halted",
                "reason": f"ESTOP ({why}), culprit node {e['culprit']}" if e["culprit"]
                else f"ESTOP ({why})", "culprit": int(e["culprit"])}
    if recon.complete:
        return {"source": "log", "ok": True, "outcome": "folded",
                "reason": f"{recon.n_links} links folded (as the log shows)", "culprit": 0}
    if scan.ours == 0:
        return {"source": "log", "ok": False, "outcome": "no fold",
                "reason": "no chainfold frame in the log", "culprit": 0}
    return {"source": "log", "ok": False, "outcome": "stopped",
            "reason": recon.stop_text() or "", "culprit": 0}


def build_view(log: str, *, plan=None, region=None, report: dict | None = None,
               injected: list | None = None, base: BasePose | None = None,
               session: int | None = None, bitrate: int | None = None, window: float = 0.1,
               fmt: str | None = None, title: str | None = None,
               check_plan: bool = True) -> View:
    """Read ``log`` once and put together what the page, the GIF and the tests show.

    ``injected``: ``[(t, kind), ...]`` in the log's clock, or a function of the logged frames'
    timestamps that gives them (:meth:`chainfold.view.recorder.InjectedFaults.in_log_clock`).
    ``check_plan``: a plan that does not fit the log raises :class:`ViewError`.
    """
    if bitrate is None:
        bitrate = int((report or {}).get("bitrate") or 1_000_000)
    scan = LogScan(log, bitrate=bitrate, window=window, fmt=fmt).run()
    notes: list[str] = []
    if base is None:
        base = _base_pose(plan, report, scan, notes)
    recon = scan.rec.result(base, session=session)
    _check_fit(plan if check_plan else None, report, scan, recon)
    t = np.frombuffer(scan.t, np.float64) if scan.n else np.zeros(0)
    if callable(injected):
        injected = injected(t)
    t0 = float(t[0]) if len(t) else 0.0
    rel = np.round((t - t0) * 1e6) / 1e6  # the page's times: microseconds from the first frame
    duration = float(rel.max()) if len(rel) else 0.0
    mf = np.frombuffer(scan.m_frame, np.int32)
    mk = np.frombuffer(scan.m_kind, np.uint8)
    est = mf[mk == MARKER_KINDS.index("estop")]
    halt_i = int(est[0]) if len(est) else None
    outcome = _outcome(report, recon, scan, halt_i)
    halted = outcome["outcome"] == "halted"
    if halted and halt_i is None and len(t):
        halt_i = len(t) - 1
    halt_t = float(rel[halt_i]) if halted and halt_i is not None else None
    tl = build_timeline(recon, scan, lambda x: round((x - t0) * 1e6) / 1e6,
                        labels=getattr(plan, "labels", None),
                        culprit=outcome["culprit"] or None, halt_t=halt_t)
    halt = (halt_i, halt_t) if halt_i is not None and halt_t is not None else None
    markers, kinds = _markers(rel, t0, mf, mk, injected, halt,
                              tl if outcome["ok"] and tl.n_structure else None)
    if scan.ours == 0 and scan.n:
        notes.append(f"no chainfold frame: {scan.n} frames, all not ours")
    name = title or Path(str(log)).name
    return View(scan, recon, tl, t0, duration, outcome, markers, kinds, plan=plan, region=region,
                report=report, title=name, notes=notes)


def _base_pose(plan, report: dict | None, scan: LogScan, notes: list[str]) -> BasePose:
    """The plan's base pose, else the report's, else the default (saying so in ``notes``)."""
    base = None
    if plan is not None:
        base = BasePose.from_plan(plan)
    elif report is not None:
        base = base_from_report(report)
    if base is None:
        base = BasePose()
        if scan.ours:
            notes.append("no plan or report: link length 1 and the default base pose "
                         "(as replay --reconstruct without --plan)")
    return base


def _check_fit(plan, report: dict | None, scan: LogScan, recon) -> None:
    """ViewError if ``plan`` (when given) is not the log's, or ``report`` is of another log."""
    if plan is not None:
        why = plan_mismatch(plan, scan, recon)
        if why:
            raise ViewError(f"the plan does not fit the log: {why}")
    if report is not None and report.get("log_frames") is not None and \
            int(report["log_frames"]) != scan.n + scan.summary.copies:
        raise ViewError(f"the report is of another log: it counts {report['log_frames']} "
                        f"logged frames, the log has {scan.n}")


def _markers(rel: np.ndarray, t0: float, mf: np.ndarray, mk: np.ndarray, injected,
             halt: tuple[int, float] | None, folded: LinkTimeline | None):
    """(markers, injected kinds): the frames' markers (frame ``mf``, kind ``mk``), then the
    injected faults, the halt (frame, time) or the end of a fold (``folded``: its timeline)."""
    m_t = [rel[mf.astype(np.int64)]] if len(mf) else []
    m_kind, m_frame, m_sub = [mk], [mf.astype(np.int32)], [np.zeros(len(mf), np.uint8)]
    kinds: list[str] = []
    if injected:
        names = sorted({str(k) for _t, k in injected})
        kinds = names
        it = np.array([float(x) for x, _k in injected]) - t0
        m_t.append(it)
        m_kind.append(np.full(len(it), MARKER_KINDS.index("injected"), np.uint8))
        m_frame.append(np.searchsorted(rel, it).clip(0, max(0, len(rel) - 1)).astype(np.int32)
                       if len(rel) else np.full(len(it), -1, np.int32))
        m_sub.append(np.array([names.index(str(k)) for _t, k in injected], np.uint8))
    if halt is not None:
        halt_i, halt_t = halt
        m_t.append(np.array([halt_t]))
        m_kind.append(np.array([MARKER_KINDS.index("halt")], np.uint8))
        m_frame.append(np.array([halt_i], np.int32))
        m_sub.append(np.zeros(1, np.uint8))
    elif folded is not None:
        td = float(np.max(folded.done[: folded.n_structure]))
        m_t.append(np.array([td]))
        m_kind.append(np.array([MARKER_KINDS.index("folded")], np.uint8))
        m_frame.append(np.array([int(np.searchsorted(rel, td))], np.int32).clip(0, len(rel) - 1))
        m_sub.append(np.zeros(1, np.uint8))
    markers = {
        "t": np.concatenate(m_t) if m_t else np.zeros(0),
        "kind": np.concatenate(m_kind),
        "frame": np.concatenate(m_frame),
        "sub": np.concatenate(m_sub),
    }
    return markers, kinds

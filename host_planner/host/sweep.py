"""The verification sweep both hosts run after foreign host frames (sans-IO).

When host frames this host did not send were on the bus and it was told not to halt on them
(docs/host.md, "What the host trusts"), the offline core (:mod:`.core`) and the online core
(:mod:`.online`) ask every link its state once more before they say "folded": one STATUS_REQ
to all, then to each link still silent, each compared with what it must be
(:class:`~host_planner.host.guard.Sweep`). A foreign frame during the sweep starts it again, at
most ``verify_rounds`` times. :class:`SweepDriver` is that procedure; it returns what to do
(:class:`Ask`, :class:`Stop`, :class:`Confirmed`) and :func:`carry_out` turns it into the
core's frames and timers, the same for both; only how a core halts differs (its
``_sweep_stop``).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from .events import CancelTimer, SetTimer
from .guard import Sweep, Want

__all__ = ["Ask", "Confirmed", "Stop", "SweepCore", "SweepDriver", "carry_out"]

#: bits of one STATUS frame on the wire (an upper bound, for the answers' time)
_STATUS_BITS = 160.0


@dataclass(frozen=True)
class Ask:
    """Send STATUS_REQ ``seq`` to ``nodes`` (``(0,)``: every link at once), then wait
    ``after`` seconds for the answers (the core's ``verify`` timer)."""

    nodes: tuple[int, ...]
    seq: int
    after: float


@dataclass(frozen=True)
class Stop:
    """Halt: ``cause`` (forged, verify, silent), ``reason`` in words, the link to name."""

    cause: str
    reason: str
    culprit: int = 0


@dataclass(frozen=True)
class Confirmed:
    """Every link answered as it must: the fold stands."""


class SweepDriver:
    """One host's verification sweeps (see the module docstring)."""

    def __init__(self, cfg, counters: Counter, source: str = "the plan"):
        # cfg: the core's config (HostConfig, OnlineHostConfig), read when used: verify_rounds,
        # status_retries, status_timeout_s, bitrate, angle_tol_deg
        self.cfg = cfg
        self.counters = counters
        self.source = source
        self.sweeps = 0
        self.sweep: Sweep | None = None
        self._extra_s = 0.0

    @property
    def seq(self) -> int | None:
        return None if self.sweep is None else self.sweep.seq

    def _timeout(self, answers: int) -> float:
        return self.cfg.status_timeout_s + 2 * answers * _STATUS_BITS / self.cfg.bitrate + \
            self._extra_s

    def begin(self, wants: Callable[[], list[Want]], next_seq: Callable[[], int],
              session: int, heard: str, extra_s: float = 0.0) -> Ask | Stop:
        """A (new) sweep of every link: ``wants()`` what each must be, ``next_seq()`` the
        STATUS_REQ's sequence number (drawn only when the sweep runs), ``session`` the one
        they must be folded in, ``heard`` the foreign frames in words, ``extra_s`` added to
        every wait (gateways on the way)."""
        self.sweeps += 1
        if self.sweeps > self.cfg.verify_rounds:
            return Stop("forged", f"the bus keeps carrying host frames this host did not "
                                  f"send; the structure cannot be confirmed ({heard})")
        w = wants()
        self.sweep = Sweep(w, next_seq(), session, self.cfg.angle_tol_deg, self.source)
        self._extra_s = extra_s
        self.counters["verify_sweeps"] += 1
        return Ask((0,), self.sweep.seq, self._timeout(len(w)))

    def on_status(self, k: int, s: dict, heard: str) -> Stop | Confirmed | None:
        """Link k's STATUS of this sweep (the caller checks its Seq)."""
        sw = self.sweep
        if sw is None or k not in sw.missing:
            return None
        bad = sw.check(k, s)
        if bad is not None:
            return Stop("verify", f"{bad} (its state after the fold; {heard})", k)
        return Confirmed() if not sw.missing else None

    def on_timer(self) -> Ask | Stop:
        """The wait is over: ask the silent links again, or name the first of them."""
        sw = self.sweep
        if sw is None:  # the "verify" timer is set only by start()
            raise RuntimeError("internal: sweep timer with no sweep under way")
        sw.rounds += 1
        if sw.rounds > self.cfg.status_retries:
            k = min(sw.missing)
            return Stop("silent", f"link {k} is silent: no answer to {sw.rounds} status "
                                  f"requests after the fold ({len(sw.missing)} links did not "
                                  f"answer)", k)
        self.counters["status_retries"] += 1
        return Ask(tuple(sorted(sw.missing)), sw.seq, self._timeout(len(sw.missing)))


class SweepCore(Protocol):
    """What :func:`carry_out` needs of a core (:class:`~.core.HostCore`,
    :class:`~.online.OnlineHostCore`)."""

    phase: str

    @property
    def now(self) -> float: ...

    @property
    def session(self) -> int: ...

    def _send(self, out: list, name: str, node: int, **sig) -> None: ...

    def _folded_outcome(self, out: list) -> None: ...

    def _sweep_stop(self, out: list, stop: Stop) -> None:
        """Halt as ``stop`` says (each core's own ESTOP reason and halt)."""


def carry_out(core: SweepCore, step: Ask | Stop | Confirmed | None, out: list) -> None:
    """What the sweep said to do (``step``, None: nothing yet), as ``core``'s actions on
    ``out``: its halt, its "folded" outcome, or STATUS_REQ frames and the ``verify`` timer."""
    if step is None:
        return
    if isinstance(step, Stop):
        core._sweep_stop(out, step)
    elif isinstance(step, Confirmed):
        out.append(CancelTimer("verify"))
        core._folded_outcome(out)
    else:
        core.phase = "verify"
        for k in step.nodes:
            core._send(out, "STATUS_REQ", k, Session=core.session, Seq=step.seq)
        out.append(SetTimer("verify", core.now + step.after))

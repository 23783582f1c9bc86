"""Where a segmented chain is split: which gateway stopped forwarding, from status requests alone.

    s = SplitSearch(silent=140, gateways=(31, 62, 93, 124), n_links=161)
    k = s.probe()              # 93: ask it for its STATUS
    s.answer(93, True)         # it answered (False: silent after the retries)
    ...                        # until s.probe() is None
    s.verdict()                # Verdict(cause="gateway_dead", culprit=124, text="gateway link ...")

A link the host cannot hear any more may be mute itself, or sit behind a gateway that no longer
forwards (a dead module splits the chain). The gateways between the host and the silent link
answer in a prefix (every gateway up to the break answers, none behind it), so bisection finds
the first that does not answer in log2 of their number; then one request to the first link
behind the last gateway that answers tells a dead gateway (that link answers) from a gateway
that no longer forwards into its segment (it does not either). Pure: no clock, no frames.
"""
from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass

__all__ = ["SplitSearch", "Verdict"]


@dataclass(frozen=True)
class Verdict:
    cause: str                         # "gateway_dead" | "split" | "silent"
    culprit: int                       # the gateway named (or the silent link)
    text: str                          # one line, for the host's halt ("silent": a note)
    cut_off: tuple[int, int] | None    # links the host cannot reach any more


class SplitSearch:
    """See the module docstring. ``gateways``: every gateway link of the chain, sorted."""

    def __init__(self, silent: int, gateways: tuple[int, ...] | list[int], n_links: int,
                 why: str = ""):
        self.silent = silent
        self.n = n_links
        self.why = why                   # what made the link count as silent
        gw = list(gateways)
        self.path = gw[:bisect_left(gw, silent)]   # the gateways between the host and it
        self.silent_is_gateway = silent in set(gw)
        self.lo, self.hi = 0, len(self.path)       # path[:lo] answer; path[hi] does not
        self.confirm: int | None = None            # the link behind the last that answers
        self.confirmed: bool | None = None
        self.asked: list[tuple[int, bool]] = []

    @property
    def needed(self) -> bool:
        """Is there anything to look for (a gateway between, or the silent link one)?"""
        return bool(self.path) or self.silent_is_gateway

    def _target(self) -> int:
        """The first node known silent: the first silent gateway, else the silent link."""
        return self.path[self.lo] if self.lo < len(self.path) else self.silent

    def _first_behind(self) -> int:
        return self.path[self.lo - 1] + 1 if self.lo > 0 else 1

    def probe(self) -> int | None:
        """The next node to ask (None: the search is over, :meth:`verdict` has it)."""
        if self.lo < self.hi:
            return self.path[(self.lo + self.hi) // 2]
        if self.confirmed is None:
            first = self._first_behind()
            if first == self._target():
                self.confirmed = False  # nothing between: the target is that first link
                return None
            self.confirm = first
            return first
        return None

    def answer(self, node: int, ok: bool) -> None:
        self.asked.append((node, ok))
        if self.lo < self.hi:
            mid = (self.lo + self.hi) // 2
            if node != self.path[mid]:
                return
            if ok:
                self.lo = mid + 1
            else:
                self.hi = mid
            return
        if node == self.confirm:
            self.confirmed = ok

    def verdict(self) -> Verdict:
        n = self.n
        target = self._target()
        gw_silent = self.lo < len(self.path) or self.silent_is_gateway
        before = self.path[self.lo - 1] if self.lo > 0 else None
        seg_behind = self.lo  # the segment fed by ``before`` (0: the host's)
        if self.confirmed:  # the first link behind the last good gateway answers
            if gw_silent:
                return Verdict("gateway_dead", target,
                               f"gateway link {target} does not answer: the gateway is dead "
                               f"and the chain is split there; links {target + 1}..{n} are "
                               f"cut off behind it (the ESTOP cannot reach them)"
                               + (f"; link {self.silent} {self.why}" if self.why and
                                  target != self.silent else ""),
                               (target + 1, n))
            return Verdict("silent", self.silent, "the gateways before it answer", None)
        if before is not None:
            first = self.confirm if self.confirm is not None else target
            return Verdict("split", before,
                           f"gateway link {before} answers but nothing behind it does (link "
                           f"{first} and link {target} are silent): gateway {before} does not "
                           f"forward into segment {seg_behind}, or that segment is down; links "
                           f"{before + 1}..{n} are cut off (the ESTOP cannot reach them)",
                           (before + 1, n))
        first = self.confirm if self.confirm is not None else target
        return Verdict("silent", self.silent,
                       f"nothing on the host's segment answers either (link {first})"
                       if first != self.silent else "", None)

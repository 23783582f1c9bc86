"""Which FOLD_DONEs the host hears when the gateways forward summaries (docs/segments.md).

    spans = ReportSpans(gateways=(31, 62, 93), n_links=100)
    spans.reporter(40)        # 62: link 40's FOLD_DONE stays on segment 1; 62's says it folded
    spans.reporter(20)        # 20: segment 0 is the host's own, every report is heard
    spans.span(62)            # range(32, 62): the links link 62's report stands for
    spans.reporter(95)        # 100: the last segment's last link is the chain's tail

With summary forwarding (``bus.gateway.GatewayConfig.summary``) a gateway passes upstream the
FOLD_DONE of its downstream segment's last link (and those from beyond) and keeps the others on
that segment. Each link folds only on its predecessor's FOLD_DONE (or a host command sent when
the predecessor had folded), so the last link's report says that every link of its segment
before it has folded: those are the links it stands for. Pure: no I/O, no clock.
"""
from __future__ import annotations

from bisect import bisect_left

__all__ = ["ReportSpans"]


class ReportSpans:
    """The segments' reporters for ``gateways`` (sorted gateway links) on ``n_links``."""

    def __init__(self, gateways: tuple[int, ...] | list[int], n_links: int):
        self.gw = tuple(sorted(gateways))
        self.n = int(n_links)

    def reporter(self, k: int) -> int:
        """The link whose FOLD_DONE the host hears for link ``k`` (``k`` itself on segment
        0, and for each segment's last link)."""
        gw = self.gw
        if not gw or k <= gw[0]:
            return k
        i = bisect_left(gw, k)
        return gw[i] if i < len(gw) else self.n

    def span(self, s: int) -> range:
        """The links (before ``s``) that reporter ``s`` stands for; empty for a link that is
        no reporter beyond segment 0."""
        gw = self.gw
        if not gw or s <= gw[0] or self.reporter(s) != s:
            return range(0)
        return range(gw[bisect_left(gw, s) - 1] + 1, s)

    def heard(self) -> int:
        """How many links' FOLD_DONEs reach the host."""
        if not self.gw:
            return self.n
        return self.gw[0] + len(self.gw) - 1 + (self.n != self.gw[-1])

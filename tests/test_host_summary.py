"""Which links' FOLD_DONEs the host hears when the gateways forward summaries
(host_planner.host.summary.ReportSpans), exactly and over random layouts."""
import random

from bus.network import Layout
from host_planner.host.summary import ReportSpans


def test_the_reporters_of_two_gateways():
    s = ReportSpans((31, 62), 65)
    assert [s.reporter(k) for k in (1, 30, 31, 32, 61, 62, 63, 64, 65)] == \
        [1, 30, 31, 62, 62, 62, 65, 65, 65]
    assert s.span(62) == range(32, 62) and s.span(65) == range(63, 65)
    assert s.span(31) == s.span(40) == s.span(5) == range(0)
    assert s.heard() == 31 + 1 + 1
    assert ReportSpans((), 9).reporter(5) == 5 and ReportSpans((), 9).heard() == 9


def test_every_link_is_heard_or_stood_for_by_exactly_one_reporter():
    rng = random.Random(3)
    for _ in range(200):
        lay = Layout(rng.randrange(2, 3000), rng.choice([2, 3, 8, 32, 110]))
        n, gw = lay.n_links, lay.gateways
        s = ReportSpans(gw, n)
        heard = sorted({s.reporter(k) for k in range(1, n + 1)})
        assert len(heard) == s.heard()
        covered = sorted(j for r in heard for j in s.span(r))
        assert len(covered) + len(heard) == n   # no link twice
        assert sorted(covered + heard) == list(range(1, n + 1))
        for k in range(1, n + 1):
            r = s.reporter(k)
            assert r >= k and (r == k or k in s.span(r))
            # a reporter is a link of segment 0, a gateway or the tail: never more than one
            # per segment beyond the first
            assert r <= (gw[0] if gw else n) or r in gw or r == n

"""Enumeration on whole simulated chains: the chain-line round reaches the tail when links miss
the NMT enumerate (per-receiver loss) or hear it late (behind gateways).

Before the round (docs/firmware.md "Boot and enumeration"), every link had to hear the NMT:
a 401-link chain under ``rxloss=0.1`` never confirmed enumeration in these seeds (3 tries, then
the host's fallback), and 8-link segments cost one re-enumeration.
"""
from __future__ import annotations

from bus.network import Layout
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan

PLAN = strip_plan(2)  # a short plan: the figures are the enumeration's, the chain is long


def _enum(r: dict) -> tuple:
    c = r["host"]["counters"]
    return (r["outcome"], r["host"]["chain_links"], c.get("enum_retries", 0),
            c.get("enum_unconfirmed", 0))


def test_rxloss_enumeration_confirms_at_the_first_try():
    """400 receivers at 10 % loss: almost every NMT enumerate misses some link (1 - 0.9^400),
    yet the tail confirms the whole chain at the first try; a retry is left only when the head
    itself, or the host, loses a frame (seed 6 here; seeds 0-9: three retries, as before the
    links kept their place among a frame's receivers when they change filters, which moved
    the per-receiver losses: then seed 4 was one)."""
    runs = [_enum(simulate(PLAN, seed=seed, faults="rxloss=0.1", links=401))
            for seed in range(7)]
    assert runs == [("folded", 401, 0, 0)] * 6 + [("folded", 401, 1, 0)]


def test_short_segments_enumerate_at_the_first_try():
    """8-link segments: the cascade (10 us a link) outruns the NMT's hop through each gateway
    (about 170 us); the links behind it pass the round on before they hear the NMT."""
    r = simulate(PLAN, seed=0, links=161, layout=Layout(161, 8))
    assert _enum(r) == ("folded", 161, 0, 0)
    assert r["ok"]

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
    yet the tail confirms the whole chain, most often at the first try; a retry is left only
    when the head itself, or the host, loses a frame (about one seed in four: seeds 0-27 had
    7 runs with a retry, one of them three and then the host's fallback). Before the round
    no seed confirmed at the first try."""
    runs = [_enum(simulate(PLAN, seed=seed, faults="rxloss=0.1", links=401))
            for seed in range(7)]
    # at every seed: the fold, with every one of the 401 links found
    assert [r[:2] for r in runs] == [("folded", 401)] * 7, runs
    # the round's point: first tries confirm (fewer than 3 of 7: about 1 % at 1 in 4)
    assert sum(r[2] == 0 and r[3] == 0 for r in runs) >= 3, runs


def test_short_segments_enumerate_at_the_first_try():
    """8-link segments: the cascade (10 us a link) outruns the NMT's hop through each gateway
    (about 170 us); the links behind it pass the round on before they hear the NMT."""
    r = simulate(PLAN, seed=0, links=161, layout=Layout(161, 8))
    assert _enum(r) == ("folded", 161, 0, 0)
    assert r["ok"]

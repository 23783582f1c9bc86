"""A lost half of an authenticated pair is recovered by the host's resend (bus/secoc.py,
link_firmware/auth.py): seeded runs of the fault campaign's ``everything`` mix online (the
two runs of ``bench/online.py --part faults --seeds 2`` that halted before: the first NMT
open_session corrupted on the wire, the open_sessions sent after the links' no_epoch nacks
lost, every link without the epoch). docs/security.md, "Pairing"."""
import pytest
from shapely.geometry import Point

from bench.faults import MIXES
from bench.online import U
from bus.protocol import Fn, function_of
from chainfold.sim.online import run_online

EVERYTHING = dict((m[0], m[1]) for m in MIXES)["everything"]
DISC = Point(0, 0).buffer(3.0, 32)


def _fold(poly, l, **kw):
    seen = {}

    def setup(ctx):
        seen["fleet"] = ctx.fleet
        seen["wire"] = wire = []
        ctx.bus.add_tap(lambda f: len(wire) < 4 and wire.append(f))
    r = run_online(poly, l, links=400, offline=False, setup=setup, **kw)
    return r, seen["fleet"], seen["wire"]


def _epochs_of_the_fold(r, fleet) -> list[int]:
    """The epoch each link of the fold holds (links 1..n of the chain; the links beyond it
    never act, and one whose no_epoch nack was kept quiet by another's may stay without)."""
    return [sh.fw.auth.epoch for sh in list(fleet)[:len(r["_chain"]) - 1]]


@pytest.mark.parametrize("poly, l", [(DISC, 0.75), (U, 0.8)], ids=["disc", "U"])
def test_links_that_lost_open_session_get_the_epoch_from_the_hosts_resends(poly, l):
    clean, _, _ = _fold(poly, l)
    r, fleet, wire = _fold(poly, l, seed=2, faults=EVERYTHING)
    assert r["outcome"] == "folded", r["reason"]
    assert r["world_ok"] and r["_chain"] == clean["_chain"]
    # the scenario happened (seed 2's): the host's first frame, open_session, was corrupted
    # (an error frame in its place), its AUTH arrived; links asked for the epoch (no_epoch) ...
    assert wire[0].is_error and function_of(wire[1].arbitration_id) == Fn.AUTH
    fws = [sh.fw for sh in fleet]
    assert sum(fw.counters["nack_no_epoch"] > 0 for fw in fws) >= 40
    # ... and in the end every link of the fold holds the epoch
    assert _epochs_of_the_fold(r, fleet) == [1] * (len(r["_chain"]) - 1)
    assert r["faults"]["moving_at_end"] == 0


@pytest.mark.parametrize("seed", [0, 4, 10])
def test_under_the_everything_mix_every_link_of_the_fold_holds_the_epoch(seed):
    # what must hold at every seed (checked over seeds 0-27 of the disc, 0-15 of the U):
    # the fold is the clean run's, or a halt with no link moving; folded, every link of the
    # fold acted under the epoch. Seeds 4 (69 links asked) and 10 (links 253 and 356, past
    # the fold's 245, end without the epoch) are two of the ways it goes.
    clean, _, _ = _fold(DISC, 0.75)
    r, fleet, _ = _fold(DISC, 0.75, seed=seed, faults=EVERYTHING)
    assert r["faults"]["moving_at_end"] == 0
    if r["outcome"] != "folded":
        assert r["outcome"] == "halted" and r["reason"], r
        return
    assert r["world_ok"] and r["_chain"] == clean["_chain"]
    assert _epochs_of_the_fold(r, fleet) == [1] * (len(clean["_chain"]) - 1)

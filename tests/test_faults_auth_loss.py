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


@pytest.mark.parametrize("poly, l", [(DISC, 0.75), (U, 0.8)], ids=["disc", "U"])
def test_links_that_lost_open_session_get_the_epoch_from_the_hosts_resends(poly, l):
    clean, _, _ = _fold(poly, l)
    r, fleet, wire = _fold(poly, l, seed=2, faults=EVERYTHING)
    assert r["outcome"] == "folded", r["reason"]
    assert r["world_ok"] and r["_chain"] == clean["_chain"]
    # the scenario happened: the host's first frame, open_session, was corrupted (an error
    # frame in its place), its AUTH arrived; links asked for the epoch (no_epoch) ...
    assert wire[0].is_error and function_of(wire[1].arbitration_id) == Fn.AUTH
    fws = [sh.fw for sh in fleet]
    assert sum(fw.counters["nack_no_epoch"] > 0 for fw in fws) >= 40
    # ... and in the end every link holds the epoch
    assert all(fw.auth.epoch == 1 for fw in fws)
    assert r["faults"]["moving_at_end"] == 0

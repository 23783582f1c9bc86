"""The online host on a segmented network names a dead gateway as the offline host does: a
link silent behind a gateway gets one ESTOP, then status requests to the gateways by bisection
(host_planner.host.split.SplitSearch), then the halt naming what split the chain. Driven by
hand: frames and timer expiries in, every frame out asserted."""
import pytest

from bus.protocol import EstopReason, Latch, State
from host_planner.online import OnlineResult
from test_host_online_core import CHAIN, Driver, ScriptedWalk, only

GW = (4, 8)          # segments 1..4, 5..8, 9..13 (a gateway is the last link of its segment)
HOP = 0.01
SILENT_REASON = "link 6 did not answer FOLD_CMD after 2 retries"


def folded_to_silent_6(**cfg):
    """Links 1..5 fold as commanded; link 6's FOLD_CMD is never answered. Returns the driver
    and the frames of the last expiry (the ESTOP and the first status request)."""
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})), retries=2, gateways=GW, hop_s=HOP,
               **cfg)
    d.powered_on(count=13)
    f = only(d.start())
    while f.node < 6:
        f = only(d.fold_done(f), "FOLD_CMD")
    assert f.node == 6 and d.core.folded == 6
    # link 6 sits behind gateway 4: its deadline allows the round trip through it
    assert only(d.fire("cmd")) == f
    assert only(d.fire("cmd")) == f
    return d, d.fire("cmd")


def status_of(d, k, req):
    return d.frame("STATUS", k, State=int(State.folded), Session=1, Angle=0.0,
                   Latch=int(Latch.open), Contact=0, Boundary=0, PlanOk=1, Turn=0,
                   Seq=req.signals["Seq"], FaultCode=0)


def unanswered(d, req, times=3):
    """``req`` (a STATUS_REQ) asked ``times`` in all, never answered; the frames after."""
    for _ in range(times - 1):
        again = only(d.fire("locate"), "STATUS_REQ")
        assert again.node == req.node and again.signals["Seq"] != req.signals["Seq"]
    return d.fire("locate")


def halted(d, frames, culprit):
    (est,) = frames
    assert est.name == "ESTOP" and est.signals["Culprit"] == culprit
    return d.halted(est)


def test_a_dead_gateway_is_asked_then_named_with_the_links_cut_off():
    d, (est, ask) = folded_to_silent_6()
    # the ESTOP first (what the host reaches stops), naming the silent link, then gateway 4
    assert est.name == "ESTOP" and est.signals["Culprit"] == 6
    assert est.signals["Reason"] == EstopReason.host_abort
    assert (ask.name, ask.node) == ("STATUS_REQ", 4) and d.core.phase == "locate"
    assert "cmd" not in d.timers and d.outcome is None
    assert d.timers["locate"] == pytest.approx(d.t + 0.2)  # gateway 4 is on the host's segment
    (first,) = unanswered(d, ask)
    assert (first.name, first.node) == ("STATUS_REQ", 1)   # is the host's segment there?
    oc = halted(d, status_of(d, 1, first), 4)
    assert oc.cause == "gateway_dead" and oc.culprit == 4
    assert oc.reason == ("gateway link 4 does not answer: the gateway is dead and the chain is "
                         "split there; links 5..13 are cut off behind it (the ESTOP cannot "
                         "reach them); link 6 did not answer FOLD_CMD after 2 retries")
    assert d.core.split == {"cause": "gateway_dead", "culprit": 4, "cut_off": [5, 13],
                            "asked": [[4, False], [1, True]]}
    assert [f.name for f in d.sent].count("ESTOP") == 3
    assert d.core.counters["split_searches"] == 1 and d.core.counters["split_probes"] == 4


def test_a_gateway_that_answers_but_does_not_forward_is_a_split_there():
    d, (_, ask) = folded_to_silent_6()
    (behind,) = status_of(d, 4, ask)
    assert (behind.name, behind.node) == ("STATUS_REQ", 5)
    assert d.timers["locate"] == pytest.approx(d.t + 0.2 + 2 * HOP)  # one gateway between
    oc = halted(d, unanswered(d, behind), 4)
    assert oc.cause == "split" and oc.culprit == 4
    assert oc.reason == ("gateway link 4 answers but nothing behind it does (link 5 and link 6 "
                         "are silent): gateway 4 does not forward into segment 1, or that "
                         "segment is down; links 5..13 are cut off (the ESTOP cannot reach "
                         "them)")
    assert d.core.split["asked"] == [[4, True], [5, False]]


def test_the_link_itself_is_silent_when_everything_before_it_answers():
    d, (_, ask) = folded_to_silent_6()
    (behind,) = status_of(d, 4, ask)
    oc = halted(d, status_of(d, 5, behind), 6)
    assert oc.cause == "silent" and oc.culprit == 6
    assert oc.reason == f"{SILENT_REASON} (the gateways before it answer)"
    assert d.core.split == {"cause": "silent", "culprit": 6, "cut_off": None,
                            "asked": [[4, True], [5, True]]}


def test_motion_while_locating_is_stopped_again_and_stray_answers_are_not_taken():
    d, (est, ask) = folded_to_silent_6()
    # link 6 moves after all (it missed the ESTOP): stopped again, the search goes on
    again = d.frame("FOLD_DONE", 6, Session=1, Seq=6, Turn=0, Angle=0.0, Contact=0,
                    Latch=0, Boundary=0)
    assert only(again, "ESTOP").signals == est.signals
    assert status_of(d, 5, ask) == [] and d.core.phase == "locate"  # not the node asked
    assert d.core.counters["estop_extra"] == 1
    (first,) = unanswered(d, ask)
    assert first.node == 1


def test_without_a_gateway_before_it_a_silent_link_halts_at_once():
    for gw in ((), (8,)):
        d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})), retries=2, gateways=gw,
                   hop_s=HOP)
        d.powered_on(count=13)
        f = only(d.start())
        while f.node < 6:
            f = only(d.fold_done(f), "FOLD_CMD")
        d.fire("cmd")
        d.fire("cmd")
        oc = halted(d, d.fire("cmd"), 6)
        assert oc.reason == SILENT_REASON and oc.cause == "silent"
        assert d.core.split is None and "STATUS_REQ" not in [f.name for f in d.sent]


def test_a_gateway_that_is_the_silent_link_is_named_after_one_request_to_link_1():
    # gateway 4 dies ahead of the fold: its own FOLD_CMD goes unanswered; no gateway before it
    d = Driver(ScriptedWalk(OnlineResult(CHAIN, [], {})), retries=1, gateways=GW, hop_s=HOP)
    d.powered_on(count=13)
    f = only(d.start())
    while f.node < 4:
        f = only(d.fold_done(f), "FOLD_CMD")
    assert only(d.fire("cmd")) == f
    est, ask = d.fire("cmd")
    assert (est.name, est.signals["Culprit"], ask.name, ask.node) == ("ESTOP", 4,
                                                                      "STATUS_REQ", 1)
    oc = halted(d, status_of(d, 1, ask), 4)
    assert oc.cause == "gateway_dead"
    assert oc.reason == ("gateway link 4 does not answer: the gateway is dead and the chain is "
                         "split there; links 5..13 are cut off behind it (the ESTOP cannot "
                         "reach them)")
    assert d.core.split["asked"] == [[1, True]]

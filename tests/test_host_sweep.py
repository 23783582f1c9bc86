"""host_planner.host.sweep: the verification sweep both cores drive, step by step."""
from collections import Counter
from types import SimpleNamespace

import pytest

from bus.protocol import FaultCode, Latch, State
from host_planner.host.events import CancelTimer, SetTimer
from host_planner.host.guard import Want
from host_planner.host.sweep import Ask, Confirmed, Stop, SweepDriver, carry_out

CFG = SimpleNamespace(verify_rounds=2, status_retries=2, status_timeout_s=0.2, bitrate=500_000.0,
                      angle_tol_deg=2.0)
WANTS = [Want(0.0, False, None), Want(120.0, False, None), Want(-60.0, True, 0)]


def status(angle, latch=Latch.open, state=State.folded, session=3):
    return {"State": int(state), "Session": session, "Angle": angle, "Latch": int(latch),
            "FaultCode": int(FaultCode.none)}


def driver():
    seqs = iter(range(7, 100))
    c = Counter()
    d = SweepDriver(CFG, c, source="the walk's chain")
    return d, c, lambda: next(seqs)


def test_one_request_to_all_then_the_silent_ones_then_the_first_silent_is_named():
    d, c, seq = driver()
    step = d.begin(lambda: WANTS, seq, 3, "heard x", extra_s=0.5)
    assert step == Ask((0,), 7, pytest.approx(0.2 + 2 * 3 * 160 / 500_000 + 0.5))
    assert d.seq == 7 and c["verify_sweeps"] == 1
    assert d.on_status(2, status(120.0), "heard x") is None
    assert d.on_status(2, status(120.0), "heard x") is None       # a repeat: nothing new
    step = d.on_timer()
    assert step == Ask((1, 3), 7, pytest.approx(0.2 + 2 * 2 * 160 / 500_000 + 0.5))
    assert c["status_retries"] == 1
    assert d.on_timer() == Ask((1, 3), 7, step.after)
    assert d.on_timer() == Stop("silent", "link 1 is silent: no answer to 3 status requests "
                                          "after the fold (2 links did not answer)", 1)


def test_every_link_as_it_must_be_confirms_and_one_that_is_not_stops_naming_it():
    d, _c, seq = driver()
    d.begin(lambda: WANTS, seq, 3, "h")
    assert d.on_status(1, status(0.0), "h") is None
    assert d.on_status(3, status(-60.0, Latch.engaged), "h") is None
    assert d.on_status(2, status(120.0), "h") == Confirmed()
    d, _c, seq = driver()
    d.begin(lambda: WANTS, seq, 3, "h")
    assert d.on_status(2, status(60.0), "h") == Stop(
        "verify", "link 2: joint at 60.00 deg, the walk's chain says 120 deg (its state after "
                  "the fold; h)", 2)


def test_sweeps_restarted_more_than_verify_rounds_times_stop_as_forged_without_a_seq():
    d, _c, seq = driver()
    assert isinstance(d.begin(lambda: WANTS, seq, 3, "h"), Ask)
    assert d.begin(lambda: WANTS, seq, 3, "h").seq == 8
    drawn = []
    step = d.begin(lambda: WANTS, lambda: drawn.append(1) or 99, 3, "two frames")
    assert step == Stop("forged", "the bus keeps carrying host frames this host did not send; "
                                  "the structure cannot be confirmed (two frames)")
    assert drawn == []  # no sequence number spent on a sweep that does not run


class StubCore:
    """The part of a core :func:`carry_out` uses, recording what it was asked to do."""

    def __init__(self):
        self.phase, self.now, self.session = "check", 2.5, 4
        self.calls = []

    def _send(self, out, name, node, **sig):
        out.append((name, node, sig))

    def _folded_outcome(self, out):
        self.calls.append("folded")

    def _sweep_stop(self, out, stop):
        self.calls.append(stop)


def test_carry_out_turns_each_step_into_the_cores_frames_timer_outcome_or_halt():
    core, out = StubCore(), []
    carry_out(core, None, out)
    assert (out, core.calls, core.phase) == ([], [], "check")
    carry_out(core, Ask((2, 5), 9, 0.25), out)
    assert core.phase == "verify"
    assert out == [("STATUS_REQ", 2, {"Session": 4, "Seq": 9}),
                   ("STATUS_REQ", 5, {"Session": 4, "Seq": 9}), SetTimer("verify", 2.75)]
    out.clear()
    carry_out(core, Confirmed(), out)
    assert out == [CancelTimer("verify")] and core.calls == ["folded"]
    stop = Stop("silent", "link 2 is silent", 2)
    carry_out(core, stop, out)
    assert out == [CancelTimer("verify")] and core.calls == ["folded", stop]

"""Plan nacks under losses: one lost chunk costs a few nacks, not one per link.

A link that misses a chunk waits its slot (``FirmwareConfig.nack_slot_s`` x node up to 31,
x (32 + node % 32) beyond),
listening to the other links' acks meanwhile, and drops its nacks when another link's nack of
the same session and reason names its first missing chunk first. A link sends one nack per run
of missing chunks (Detail..Detail+Run); the host resends exactly the chunks named.
"""
from bus.codec import default_codec, plan_frames
from bus.protocol import FUNCTION_ID_MASK, MAX_NODE, AckReason, Fn, make_id
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan
from link_firmware.events import (
    CancelTimer,
    FrameReceived,
    SetAcceptanceFilters,
    SetTimer,
    TimerExpired,
)
from link_firmware.filters import link_filters
from link_firmware.firmware import FirmwareConfig
from link_firmware.testing import boot, frame, sent

C = default_codec()
TURNS = list(range(-2, 3)) * 10  # 50 turns: 3 chunks
ACK_ALL = (make_id(Fn.ACK), FUNCTION_ID_MASK)


def missing_chunk_1(node=30, config=None):
    fw, _ = boot(node, config=config)
    fs = plan_frames(TURNS, 2)
    out = []
    for f in fs:
        if f.arbitration_id != make_id(Fn.PLAN_CHUNK, 1):
            out += fw.handle(FrameReceived(f.arbitration_id, f.data))
    return fw, fs, out


def nack(node, detail, session=2, reason=AckReason.missing_chunk):
    return frame("ACK", node, Function=int(Fn.PLAN_END), Result=1, Session=session, Seq=0,
                 Reason=int(reason), Detail=detail)


def listens(actions):
    fl = [a for a in actions if isinstance(a, SetAcceptanceFilters)]
    return ACK_ALL in fl[-1].filters if fl else None


def programmed(actions):
    return [a.filters for a in actions if isinstance(a, SetAcceptanceFilters)]


def test_nack_waits_its_slot_listening():
    fw, _fs, out = missing_chunk_1(30)
    assert [d.name for d in sent(out)] == []
    (t,) = [a for a in out if isinstance(a, SetTimer) and a.name == "nack"]
    assert abs(t.after - 30 * FirmwareConfig().nack_slot_s) < 1e-12
    assert listens(out) is True and programmed(out) == [link_filters(30, nacks=True)]
    out = fw.handle(TimerExpired("nack"))
    (a,) = sent(out)
    assert a.name == "ACK" and a.signals["Reason"] == AckReason.missing_chunk
    assert a.signals["Detail"] == 1 and listens(out) is False
    assert programmed(out) == [link_filters(30)]
    # other numbers, up to the last: their own filters, nacks on and off
    for node in (2, 31, 32, 70_000, MAX_NODE):
        fw, _fs, out = missing_chunk_1(node)
        assert programmed(out)[-1] == link_filters(node, nacks=True)
        assert programmed(fw.handle(TimerExpired("nack"))) == [link_filters(node)]


def test_an_identical_nack_of_another_link_suppresses_ours():
    fw, _fs, _ = missing_chunk_1(30)
    out = fw.handle(nack(7, 1))
    assert any(isinstance(a, CancelTimer) and a.name == "nack" for a in out)
    assert listens(out) is False and fw.counters["nack_suppressed"] == 1
    assert sent(fw.handle(TimerExpired("nack"))) == []  # a late timer sends nothing


def test_another_gap_or_session_does_not_suppress():
    for other in (nack(7, 0), nack(7, 2), nack(7, 1, session=3),
                  nack(7, 0, reason=AckReason.bad_crc),
                  frame("ACK", 7, Function=int(Fn.FOLD_CMD), Result=0, Session=2, Seq=4,
                        Reason=0, Detail=0)):
        fw, _fs, _ = missing_chunk_1(30)
        fw.handle(other)
        (a,) = sent(fw.handle(TimerExpired("nack")))
        assert a.signals["Detail"] == 1


def test_a_gap_filled_meanwhile_drops_the_nack():
    fw, fs, _ = missing_chunk_1(30)
    out = fw.handle(FrameReceived(fs[2].arbitration_id, fs[2].data))
    assert fw.plan_ok
    assert sent(out + fw.handle(TimerExpired("nack"))) == []
    assert fw.counters["nack_dropped"] == 1


def test_nodes_beyond_31_wait_behind_the_first_31_and_config_zero_nacks_at_once():
    for node, slots in ((1, 1), (31, 31), (32, 32), (33, 33), (64, 32), (10_000, 48)):
        _fw, _fs, out = missing_chunk_1(node)
        (t,) = [a for a in out if isinstance(a, SetTimer) and a.name == "nack"]
        assert abs(t.after - slots * FirmwareConfig().nack_slot_s) < 1e-12, node
    _fw, _fs, out = missing_chunk_1(30, FirmwareConfig(nack_slot_s=0.0))
    assert [d.signals["Detail"] for d in sent(out) if d.name == "ACK"] == [1]


def test_one_nack_per_round_on_the_bus():
    # chunk 1 is lost every time for all 49 links: one nack per PLAN_END, not 49
    r = simulate(strip_plan(12), faults="loss=1/id=0x10100001")
    fm = r["frames_by_message"]
    assert r["outcome"] == "halted" and "misses plan chunks" in r["reason"]
    assert fm["ACK"] <= fm["PLAN_END"] + 2
    # 10 % loss on 101 links: a handful of nacks, the fold completes
    r = simulate(strip_plan(25), faults="loss=0.1", seed=4)
    assert r["ok"] and r["frames_by_message"].get("ACK", 0) < 40


# -- a nack per run of missing chunks (ACK.Detail .. Detail+Run) ------------------------------
def download_without(lost, n_chunks_, node=30):
    """A link of a plan of ``n_chunks_`` chunks that heard everything but chunks ``lost``."""
    fw, _ = boot(node)
    fs = plan_frames([1] * (20 * n_chunks_), 2)
    out = []
    for f in fs:
        if f.arbitration_id not in {make_id(Fn.PLAN_CHUNK, k) for k in lost}:
            out += fw.handle(FrameReceived(f.arbitration_id, f.data))
    return fw, fs, out


def runs_named(actions):
    return [(d.signals["Detail"], d.signals["Run"]) for d in sent(actions) if d.name == "ACK"]


def test_one_nack_per_run_of_missing_chunks():
    fw, _fs, out = download_without({1, 3, 4, 5, 9}, 10)
    assert runs_named(out) == []  # at its slot
    out = fw.handle(TimerExpired("nack"))
    # the first gap twice, then every run again: a lost copy is named by the other
    assert runs_named(out) == [(1, 0), (1, 0), (3, 2), (9, 0), (3, 2), (9, 0)]
    assert {d.signals["Reason"] for d in sent(out)} == {AckReason.missing_chunk}
    assert listens(out) is False


def test_runs_are_cut_at_sixteen_chunks_and_sixty_four_nacks():
    fw, _fs, _ = download_without(set(range(2, 40)), 45)
    assert runs_named(fw.handle(TimerExpired("nack"))) == [(2, 15), (2, 15), (18, 15),
                                                           (34, 5), (18, 15), (34, 5)]
    # every other chunk missing, 64 gaps: each named twice, 128 nacks
    fw, _fs, _ = download_without(set(range(1, 129, 2)), 130)
    out = fw.handle(TimerExpired("nack"))
    first = [(k, 0) for k in range(1, 129, 2)]
    assert runs_named(out) == [(1, 0), *first, *first[1:]]
    assert len(set(runs_named(out))) == fw.MAX_RUN_NACKS == 64


def test_more_gaps_than_sixty_four_are_named_once_in_the_same_128_nacks():
    # 150 gaps (a plan of thousands of chunks under loss): 127 named once, the first twice,
    # the rest next round; before, 64 named twice and 86 left (the rounds grew with the chain)
    fw, _fs, _ = download_without(set(range(1, 300, 2)), 300)
    out = fw.handle(TimerExpired("nack"))
    runs = [(k, 0) for k in range(1, 255, 2)]
    assert runs_named(out) == [(1, 0), *runs]
    assert len(runs_named(out)) == fw.MAX_RUN_NACKS * fw.NACK_RUN_COPIES == 128
    # 80 gaps: each once, the first twice, then the first 47 after the first again
    fw, _fs, _ = download_without(set(range(1, 160, 2)), 161)
    runs = [(k, 0) for k in range(1, 160, 2)]
    assert runs_named(fw.handle(TimerExpired("nack"))) == [(1, 0), *runs, *runs[1:48]]


def test_a_nack_whose_run_holds_our_first_gap_suppresses_ours():
    for other, drops in ((nack(7, 2), False), (nack(7, 4), False), (nack(7, 3), True)):
        fw, _fs, _ = download_without({3, 4, 8}, 10)
        fw.handle(other)
        assert (runs_named(fw.handle(TimerExpired("nack"))) == []) is drops
    fw, _fs, _ = download_without({3, 4, 8}, 10)
    arb, data = C.encode("ACK", {"Function": int(Fn.PLAN_END), "Result": 1, "Session": 2,
                                 "Reason": int(AckReason.missing_chunk), "Detail": 1,
                                 "Run": 2}, 7)
    fw.handle(FrameReceived(arb, data))  # names chunks 1..3
    assert fw.counters["nack_suppressed"] == 1
    assert runs_named(fw.handle(TimerExpired("nack"))) == []


def test_the_first_nack_goes_twice_so_a_lost_one_stops_the_others_at_the_second():
    # links 1 and 40 miss chunks 1, 3 and 5 (a loss that hit every link): link 1 nacks first,
    # its first gap twice; link 40 heard every frame of it but the first (lost): the second
    # names its first gap, so it stops listening there and sends nothing
    first, _fs, _ = download_without({1, 3, 5}, 10, node=1)
    burst = sent(first.handle(TimerExpired("nack")))
    assert runs_named_of(burst) == [(1, 0), (1, 0), (3, 0), (5, 0), (3, 0), (5, 0)]
    other, _fs, _ = download_without({1, 3, 5}, 10, node=40)
    out = other.handle(FrameReceived(*C.encode("ACK", dict(burst[1].signals), 1)))
    assert [type(a).__name__ for a in out] == ["CancelTimer", "SetAcceptanceFilters"]
    assert listens(out) is False and other.counters["nack_suppressed"] == 1
    assert sent(other.handle(TimerExpired("nack"))) == []
    # one gap: one nack (a lost one costs the next link's, as before)
    single, _fs, _ = download_without({4}, 10, node=1)
    assert runs_named(single.handle(TimerExpired("nack"))) == [(4, 0)]
    # a nack that does not name the first gap (the burst's third frame) only defers ours
    other, _fs, _ = download_without({1, 3, 5}, 10, node=40)
    out = other.handle(FrameReceived(*C.encode("ACK", dict(burst[2].signals), 1)))
    assert [type(a).__name__ for a in out] == ["SetTimer"] and listens(out) is None
    assert runs_named(other.handle(TimerExpired("nack"))) == runs_named_of(burst)


def runs_named_of(decoded):
    return [(d.signals["Detail"], d.signals["Run"]) for d in decoded if d.name == "ACK"]


def test_the_runs_are_those_still_missing_when_the_slot_comes():
    fw, fs, _ = download_without({1, 3, 4, 5, 9}, 10)
    fw.handle(FrameReceived(fs[1 + 4].arbitration_id, fs[1 + 4].data))  # chunk 4 came late
    assert runs_named(fw.handle(TimerExpired("nack"))) == [(1, 0), (1, 0), (3, 0), (5, 0),
                                                           (9, 0), (3, 0), (5, 0), (9, 0)]


def test_every_gap_repaired_in_one_round_under_loss():
    # 10 % loss on 501 links (25 chunks): the gaps of a round are all named, so the download
    # needs no more PLAN_END rounds than there are losses of the repair itself
    # (rounds the host starts on its timeout, a PLAN_END or the nacks it drew lost: not
    # counted; seed 5 loses link 1's nack of chunk 11 in the first round, later another)
    r = simulate(strip_plan(125), faults="loss=0.1", seed=5)
    fm = r["frames_by_message"]
    timeouts = r["host"]["counters"].get("plan_timeouts", 0)
    assert r["ok"] and fm["PLAN_END"] - timeouts <= 3, (fm, timeouts)

"""The gateway's forwarding core without an event loop: every routing rule, the store-and-forward
timing, the mailboxes and the queue, by exact actions."""
import random

import pytest

from bus.codec import default_codec
from bus.frame import Frame
from bus.gateway import (
    DOWN,
    HOST_FUNCTIONS,
    LINK_FUNCTIONS,
    UP,
    DeliverLocal,
    GatewayConfig,
    GatewayCore,
    LocalSent,
    NodeAssigned,
    PowerOff,
    Received,
    SetWake,
    Transmit,
    Transmitted,
    Wake,
)
from bus.protocol import FUNCTION_ID_MASK, Fn, function_of, make_id, node_of

C = default_codec()
G = 31  # the gateway link's node number


def fr(name, node=0, **sig):
    arb, data = C.encode(name, sig, node)
    return Frame(arb, data)


def fold_done(node, turn=1):
    return fr("FOLD_DONE", node, Session=1, Angle=60.0 * turn, Turn=turn)


def core(latency=0.0, mailboxes=3, queue_len=64, node=G):
    c = GatewayCore(GatewayConfig(latency_s=latency, mailboxes=mailboxes, queue_len=queue_len))
    if node is not None:
        c.handle(NodeAssigned(node, 0.0))
    return c


def tx(actions):
    return [(a.side, a.frame) for a in actions if type(a) is Transmit]


def local(actions):
    return [a.frame for a in actions if type(a) is DeliverLocal]


# -- routing ---------------------------------------------------------------------------------
def test_host_broadcast_goes_down_and_to_the_own_link():
    c = core()
    f = fr("NMT", 0, Command=1, Session=1)
    out = c.handle(Received(UP, f, 1.0))
    assert out == [DeliverLocal(f), Transmit(DOWN, f)]


@pytest.mark.parametrize("target,down", [(1, False), (G - 1, False), (G, False), (G + 1, True),
                                         (65535, True)])
def test_host_command_goes_down_only_for_nodes_beyond(target, down):
    c = core()
    f = fr("FOLD_CMD", target, Session=1, Seq=3, Turn=1)
    out = c.handle(Received(UP, f, 1.0))
    assert local(out) == [f]
    assert tx(out) == ([(DOWN, f)] if down else [])
    assert c.counters["kept_upstream"] == (0 if down else 1)


def test_every_plan_chunk_goes_down_whatever_its_index():
    c = core()
    for k in (0, 1, G, G + 1, 499):
        f = Frame(make_id(Fn.PLAN_CHUNK, k), bytes(8))
        assert tx(c.handle(Received(UP, f, 1.0))) == [(DOWN, f)]
        c.handle(Transmitted(DOWN, True, 1.0))


def test_auth_follows_the_node_field_of_the_frame_it_signs():
    c = core()
    for node, down in ((0, True), (5, False), (G + 2, True)):
        f = fr("AUTH", node, Kind=2, Fv=7, Mac=0x12345678)
        assert tx(c.handle(Received(UP, f, 1.0))) == ([(DOWN, f)] if down else [])
        c.handle(Transmitted(DOWN, True, 1.0))


def test_link_reports_from_beyond_go_up_not_down():
    c = core()
    for name, sig in (("FOLD_DONE", {"Session": 1, "Turn": 1, "Angle": 60.0}),
                      ("HEARTBEAT", {"State": 8, "Session": 1}),
                      ("CHAIN_REPORT", {"Kind": 1, "Count": 90}),
                      ("ACK", {"Function": int(Fn.PLAN_END), "Result": 1, "Session": 1,
                               "Reason": 5, "Detail": 3})):
        f = fr(name, G + 9, **sig)
        out = c.handle(Received(DOWN, f, 1.0))
        assert out == [Transmit(UP, f)], name
        c.handle(Transmitted(UP, True, 1.0))


def test_link_frames_heard_up_are_not_forwarded():
    c = core()
    f = fold_done(G - 1)  # the gateway link's predecessor: its own link needs it
    assert c.handle(Received(UP, f, 1.0)) == [DeliverLocal(f)]
    assert c.counters["suspicious"] == 0


def test_a_link_frame_upstream_with_a_downstream_id_goes_to_its_owner():
    """Only a forger sends FOLD_DONE(40) on the segment of links 1..31: it goes down to link
    40, which reports a frame with its own ID (as it would on one bus)."""
    c = core()
    f = fold_done(40)
    assert c.handle(Received(UP, f, 1.0)) == [DeliverLocal(f), Transmit(DOWN, f)]
    assert c.counters["suspicious"] == 1


def test_every_link_frame_from_downstream_goes_up_even_a_forged_one():
    c = core(mailboxes=8)
    for node in (1, G - 1):  # senders that cannot be downstream: forged, toward the host
        f = fold_done(node)
        assert c.handle(Received(DOWN, f, 1.0)) == [Transmit(UP, f)]
    own = fold_done(G)  # our own link's ID from downstream: forged; the link is told
    assert c.handle(Received(DOWN, own, 1.0)) == [DeliverLocal(own), Transmit(UP, own)]
    assert c.counters["suspicious"] == 0  # a link frame from below is what gateways carry


def test_host_frames_from_downstream_are_forged_and_go_to_the_host():
    """Nothing but the host sends host frames, and the host is upstream: one heard below is
    forged (or a second host); it goes up so that the host halts on it, as on one bus."""
    c = core(mailboxes=8)
    for name, node, sig in (("NMT", 0, {"Command": 4}), ("PLAN_END", 0, {"Session": 1}),
                            ("STATUS_REQ", 3, {"Session": 1, "Seq": 1})):
        f = fr(name, node, **sig)
        assert c.handle(Received(DOWN, f, 1.0)) == [Transmit(UP, f)]
    assert c.counters["suspicious"] == 3


def test_estop_goes_both_ways_and_to_the_link():
    c = core()
    e = fr("ESTOP", 0, Reason=1)
    assert c.handle(Received(UP, e, 1.0)) == [DeliverLocal(e), Transmit(DOWN, e)]
    e2 = fr("ESTOP", 77, Reason=2, Culprit=77)  # any node field
    assert c.handle(Received(DOWN, e2, 1.0)) == [DeliverLocal(e2), Transmit(UP, e2)]


def test_own_link_frames_go_up_and_its_fold_done_also_down():
    c = core()
    hb = fr("HEARTBEAT", G, State=5, Session=1)
    assert c.handle(LocalSent(hb, 1.0)) == [Transmit(UP, hb)]
    fd = fold_done(G)
    assert c.handle(LocalSent(fd, 1.0)) == [Transmit(UP, fd), Transmit(DOWN, fd)]
    assert c.local == 2 and c.forwarded == [0, 1]  # the DOWN copy is a copy


def test_before_its_number_everything_is_forwarded_its_way():
    c = core(node=None)
    f = fr("FOLD_CMD", 3, Session=1, Seq=1, Turn=1)
    assert tx(c.handle(Received(UP, f, 1.0))) == [(DOWN, f)]
    r = fold_done(2)
    assert tx(c.handle(Received(DOWN, r, 1.0))) == [(UP, r)]
    c.handle(NodeAssigned(G, 2.0))
    c.handle(Transmitted(DOWN, True, 2.0))
    c.handle(Transmitted(UP, True, 2.0))
    assert tx(c.handle(Received(UP, f, 3.0))) == []


@pytest.mark.parametrize("f", [
    Frame(0x20000088, bytes(8), is_error=True),                 # an error frame
    Frame(make_id(Fn.NMT), b"", is_remote=True),                # a remote frame
    Frame(0x123, bytes(8), is_extended=False),                  # 11-bit
    Frame(make_id(Fn.NMT), bytes(12), is_fd=True),              # CAN FD
    Frame(make_id(0x1ABC, 3), bytes(8)),                        # a function code not ours
])
def test_what_is_not_ours_is_never_forwarded(f):
    c = core()
    assert c.handle(Received(UP, f, 1.0)) == []
    assert c.handle(Received(DOWN, f, 1.0)) == []


def test_routing_is_a_function_of_the_id_alone_over_random_ids():
    """route() against the rules written out, over random IDs, sides and gateway numbers."""
    rng = random.Random(4)
    fns = sorted(HOST_FUNCTIONS | LINK_FUNCTIONS)
    for _ in range(3000):
        g = rng.choice([None, 1, rng.randrange(2, 60000)])
        c = core(node=g)
        fn = rng.choice(fns)
        node = rng.choice([0, 1, rng.randrange(0, 65536)] + ([g, g + 1] if g else []))
        side = rng.choice([UP, DOWN])
        arb = make_id(fn, node)
        assert function_of(arb) == fn and node_of(arb) == node
        beyond = g is None or node > g
        if side == DOWN:
            want = UP
        elif fn == Fn.ESTOP:
            want = DOWN
        elif fn in HOST_FUNCTIONS:
            want = DOWN if fn == Fn.PLAN_CHUNK or node == 0 or beyond else None
        else:
            want = DOWN if g is not None and node > g else None
        assert c.route(side, arb) == want, (g, fn, node, side)


def test_filters_take_in_every_function_of_the_protocol_and_nothing_else():
    for side in (UP, DOWN):
        f = GatewayCore.filters(side)
        assert all(m == FUNCTION_ID_MASK for _, m in f)
        assert {function_of(i) for i, _ in f} == set(HOST_FUNCTIONS | LINK_FUNCTIONS)
        assert all(node_of(i) == 0 for i, _ in f)


# -- timing, mailboxes, queue ----------------------------------------------------------------
def test_store_and_forward_latency():
    c = core(latency=20e-6)
    a, b = fold_done(40), fold_done(41)
    assert c.handle(Received(DOWN, a, 1.0)) == [SetWake(1.0 + 20e-6)]
    assert c.handle(Received(DOWN, b, 1.0001)) == []      # one wake at a time
    assert c.holding == 2
    assert c.handle(Wake(1.0 + 20e-6)) == [Transmit(UP, a), SetWake(1.0001 + 20e-6)]
    assert c.handle(Wake(1.0001 + 20e-6)) == [Transmit(UP, b)]
    assert c.holding == 0


def test_mailboxes_then_a_priority_queue_an_estop_overtakes_chunks():
    c = core(mailboxes=2)
    chunks = [Frame(make_id(Fn.PLAN_CHUNK, k), bytes(8)) for k in range(5)]
    out = []
    for ch in chunks:
        out += c.handle(Received(UP, ch, 1.0))
    assert tx(out) == [(DOWN, chunks[0]), (DOWN, chunks[1])]   # two mailboxes
    e = fr("ESTOP", 0, Reason=1)
    assert tx(c.handle(Received(UP, e, 1.0))) == []              # mailboxes full
    assert c.queue_max[DOWN] == 4
    assert c.handle(Transmitted(DOWN, True, 1.1)) == [Transmit(DOWN, e)]
    order = []
    for _ in range(3):
        order += tx(c.handle(Transmitted(DOWN, True, 1.2)))
    assert order == [(DOWN, chunks[2]), (DOWN, chunks[3]), (DOWN, chunks[4])]
    assert c.handle(Transmitted(DOWN, True, 1.3)) == []


def test_a_full_queue_drops_its_lowest_priority_frame():
    c = core(mailboxes=1, queue_len=2)
    c.handle(Received(UP, Frame(make_id(Fn.PLAN_CHUNK, 0), bytes(8)), 1.0))  # in the mailbox
    c1 = Frame(make_id(Fn.PLAN_CHUNK, 1), bytes(8))
    c2 = Frame(make_id(Fn.PLAN_CHUNK, 2), bytes(8))
    e = fr("ESTOP", 0, Reason=1)
    for f in (c2, c1, e):
        c.handle(Received(UP, f, 1.0))
    assert c.dropped[DOWN] == 1
    sent = [tx(c.handle(Transmitted(DOWN, True, 2.0))) for _ in range(3)]
    assert sent == [[(DOWN, e)], [(DOWN, c1)], []]   # chunk 2 (the highest ID) was dropped


def test_a_failed_transmission_frees_its_mailbox():
    c = core(mailboxes=1)
    a, b = fold_done(40), fold_done(41)
    c.handle(Received(DOWN, a, 1.0))
    c.handle(Received(DOWN, b, 1.0))
    assert c.handle(Transmitted(UP, False, 1.1)) == [Transmit(UP, b)]
    assert c.counters["tx_failed_up"] == 1


def test_a_dead_gateway_forwards_nothing_ever():
    c = core(latency=1e-5)
    c.handle(Received(UP, fr("NMT", 0, Command=1), 1.0))
    c.handle(PowerOff(1.0))
    assert c.handle(Wake(1.1)) == []
    assert c.handle(Received(UP, fr("ESTOP", 0), 1.2)) == []
    assert c.handle(LocalSent(fold_done(G), 1.3)) == []
    assert c.holding == 0 and c.dead


# -- summary forwarding ----------------------------------------------------------------------
def summary_core(node=G, down_links=31, summary=True):
    c = GatewayCore(GatewayConfig(latency_s=0.0, summary=summary), down_links=down_links)
    if node is not None:
        c.handle(NodeAssigned(node, 0.0))
    return c


def test_summary_keeps_the_segments_fold_dones_but_its_last_links():
    c = summary_core()                                     # segment below: links 32..62
    up = []
    for k in range(1, 200):
        sent = tx(c.handle(Received(DOWN, fold_done(k), 1.0)))
        if sent:
            assert sent == [(UP, fold_done(k))]
            up.append(k)
            c.handle(Transmitted(UP, True, 1.0))
    assert up == [*range(1, 32), *range(62, 200)]
    assert c.counters["summarised"] == 30 and c.summary()["summarised"] == 30
    # every other report of the segment still goes up: EMCY, STATUS, ACK, HEARTBEAT, ...
    for fn in LINK_FUNCTIONS - {int(Fn.FOLD_DONE)}:
        assert c.route(DOWN, make_id(fn, 40)) == UP
    # the own link's FOLD_DONE goes both ways as ever (the next segment's trigger)
    assert {s for s, _ in tx(c.handle(LocalSent(fold_done(G), 2.0)))} == {UP, DOWN}


def test_summary_needs_its_segment_and_its_number_else_forwards_all():
    for c in (summary_core(down_links=None), summary_core(node=None),
              summary_core(summary=False)):
        assert all(c.route(DOWN, make_id(Fn.FOLD_DONE, k)) == UP for k in range(1, 100))


def test_summary_routing_over_random_ids():
    rng = random.Random(9)
    for _ in range(3000):
        g = rng.randrange(1, 60000)
        d = rng.randrange(1, 120)
        c = summary_core(node=g, down_links=d)
        fn = rng.choice(sorted(LINK_FUNCTIONS))
        k = rng.choice([g, g + 1, g + d - 1, g + d, g + d + 1, rng.randrange(0, 65536)])
        kept = fn == Fn.FOLD_DONE and g < k < g + d
        assert c.route(DOWN, make_id(fn, k)) == (None if kept else UP), (g, d, fn, k)


# -- repair nacks ----------------------------------------------------------------------------
def nack(node, first, run=0, reason=5, fn=Fn.PLAN_END):
    return fr("ACK", node, Function=int(fn), Result=1, Session=1, Reason=reason, Detail=first,
              Run=run)


def test_a_repair_nack_goes_up_twice_per_round_whoever_sends_it():
    c = core()
    sent = []
    # two links beyond name run 3 twice each, run 7 once: 3 goes up twice, 7 once
    for f in (nack(G + 2, 3, 1), nack(G + 2, 3, 1), nack(G + 5, 3, 1), nack(G + 5, 3, 1),
              nack(G + 5, 7)):
        sent += tx(c.handle(Received(DOWN, f, 1.0)))
        c.handle(Transmitted(UP, True, 1.0))
    assert sent == [(UP, nack(G + 2, 3, 1)), (UP, nack(G + 2, 3, 1)), (UP, nack(G + 5, 7))]
    assert c.counters["nack_copies_kept"] == 2
    # another run length is another nack; other ACKs are never held
    assert tx(c.handle(Received(DOWN, nack(G + 5, 3, 2), 1.0))) == [(UP, nack(G + 5, 3, 2))]
    c.handle(Transmitted(UP, True, 1.0))
    for f in (nack(G + 5, 3, 1, reason=1), nack(G + 5, 3, 1, fn=Fn.AUTH)):
        for _ in range(3):
            assert tx(c.handle(Received(DOWN, f, 1.0))) == [(UP, f)]
            c.handle(Transmitted(UP, True, 1.0))
    # the host's next PLAN_END (heard UP) opens a new round: run 3 goes up again
    end = fr("PLAN_END", 0, Session=1, Count=40, Crc=7)
    assert tx(c.handle(Received(UP, end, 1.1))) == [(DOWN, end)]
    assert tx(c.handle(Received(DOWN, nack(G + 5, 3, 1), 1.2))) == [(UP, nack(G + 5, 3, 1))]


def test_every_repair_nack_goes_up_without_the_cap():
    c = GatewayCore(GatewayConfig(latency_s=0.0, nack_copies=None))
    c.handle(NodeAssigned(G, 0.0))
    for _ in range(5):
        assert tx(c.handle(Received(DOWN, nack(G + 2, 3), 1.0))) == [(UP, nack(G + 2, 3))]
        c.handle(Transmitted(UP, True, 1.0))


def test_the_nack_cap_forgets_rather_than_grows(monkeypatch):
    import bus.gateway as gw
    monkeypatch.setattr(gw, "_NACKS_REMEMBERED", 4)
    c = core()
    for first in range(6):                          # 6 runs: the memory is cleared at the 5th
        for _ in range(3):
            c.handle(Received(DOWN, nack(G + 2, first), 1.0))
            c.handle(Transmitted(UP, True, 1.0))
    assert len(c._nacks) == 2 and c.counters["nack_copies_kept"] == 6
    # run 0 was forgotten: it goes up again
    assert tx(c.handle(Received(DOWN, nack(G + 2, 0), 1.0))) == [(UP, nack(G + 2, 0))]

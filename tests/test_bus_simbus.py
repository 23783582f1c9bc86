"""Simulated bus: filters, arbitration, bit timing, statistics, scale, determinism."""
import asyncio

import pytest

from bus.clock import run_virtual
from bus.frame import Frame
from bus.protocol import FUNCTION_ID_MASK, Fn, function_of, make_id
from bus.simbus import SimBus, frame_bit_list, frame_bits, stuff_bits

FULL = 0x1FFFFFFF


# -- frame length: an independent, string-based computation -------------------------------
def _crc15_longdiv(bitstr: str) -> int:
    """CRC-15/CAN by polynomial long division of msg * x^15 by x^15+x^14+x^10+x^8+x^7+x^4+x^3+1."""
    poly = 0xC599
    v = int(bitstr + "0" * 15, 2)
    for shift in range(len(bitstr) - 1, -1, -1):
        if v >> (shift + 15) & 1:
            v ^= poly << shift
    return v


def _wire_len(arb, data, extended=True):
    if extended:
        s = "0" + f"{arb >> 18:011b}" + "11" + f"{arb & 0x3FFFF:018b}" + "000"
    else:
        s = "0" + f"{arb:011b}" + "000"
    s += f"{len(data):04b}" + "".join(f"{b:08b}" for b in data)
    s += f"{_crc15_longdiv(s):015b}"
    out, run, prev = [], 0, ""
    for c in s:  # insert the stuff bits literally
        out.append(c)
        run = run + 1 if c == prev else 1
        prev = c
        if run == 5:
            prev = "1" if c == "0" else "0"
            out.append(prev)
            run = 1
    return len(out) + 13  # CRC delim, ACK slot, ACK delim, 7 EOF, 3 IFS


def test_crc15_against_long_division():
    bits = frame_bit_list(0x1234567, b"\x01\x02\x03")
    msg, crc = bits[:-15], bits[-15:]
    assert int("".join(map(str, crc)), 2) == _crc15_longdiv("".join(map(str, msg)))


@pytest.mark.parametrize("arb,data,ext", [
    (0, b"", True), (0x1FFFFFFF, bytes(8), True),
    (make_id(Fn.PLAN_CHUNK, 3), bytes([0x55] * 8), True),
    (make_id(Fn.FOLD_DONE, 7), b"\x03\x70\x17\x01\x00", True), (0x7FF, b"\xff" * 8, False),
    (0x123, b"", False), (make_id(Fn.ESTOP), b"\0\0\0\0", True),
])
def test_frame_bits_match_independent_computation(arb, data, ext):
    n = frame_bits(arb, data, extended=ext)
    assert n == _wire_len(arb, data, ext)
    base = (67 if ext else 47) + 8 * len(data)
    assert base <= n <= (80 if ext else 55) + 10 * len(data)
    assert frame_bits(arb, data, extended=ext, stuffing=False) == base


def test_hand_counted_stuffing():
    # 12 zeros (SOF + 11-bit base ID 0): stuff after bits 5 and 10 -> 2 stuff bits there.
    assert stuff_bits([0] * 12) == 2
    assert stuff_bits([0] * 5 + [1] * 3) == 1
    assert stuff_bits([0] * 5 + [1] * 4) == 2  # the stuff bit (1) + four 1s make a run of 5
    assert stuff_bits([0] * 4 + [1] * 4) == 0
    assert stuff_bits([0, 1] * 20) == 0
    # ID 0, DLC 0 extended: 1+11+2+18+3+4 = 39 bits + 15 CRC bits
    bits = frame_bit_list(0, b"")
    assert len(bits) == 54 and frame_bits(0, b"") == 54 + stuff_bits(bits) + 13


# -- arbitration and timing ----------------------------------------------------------------
def test_arbitration_lowest_id_first_and_exact_timing():
    async def main():
        bus = SimBus(500_000)
        a, b, c = bus.attach("a"), bus.attach("b"), bus.attach("c")
        rx = bus.attach("rx")
        frames = [Frame(make_id(Fn.HEARTBEAT, 1), bytes(7)),
                  Frame(make_id(Fn.FOLD_DONE, 2), bytes(5)),
                  Frame(make_id(Fn.ESTOP), bytes(4)), Frame(make_id(Fn.FOLD_DONE, 1), bytes(5))]
        a.send(frames[0])
        b.send(frames[1])
        c.send(frames[2])
        a.send(frames[3])
        got = [await rx.recv() for _ in range(4)]
        return got, frames

    got, frames = run_virtual(main())
    assert [f.arbitration_id for f in got] == sorted(f.arbitration_id for f in frames)
    t = 0.0
    for f in got:
        t += frame_bits(f.arbitration_id, f.data) / 500_000
        assert f.timestamp == pytest.approx(t, abs=1e-12)


def test_busy_bus_arbitrates_at_idle_moment():
    async def main():
        bus = SimBus(1_000_000)
        a, b = bus.attach("a"), bus.attach("b")
        rx = bus.attach("rx")
        a.send(Frame(make_id(Fn.PLAN_CHUNK, 0), bytes(8)))  # starts at t=0
        await asyncio.sleep(10e-6)  # bus busy now
        a.send(Frame(make_id(Fn.PLAN_CHUNK, 1), bytes(8)))
        await asyncio.sleep(10e-6)
        b.send(Frame(make_id(Fn.FOLD_DONE, 9), bytes(5)))  # later, but higher priority
        end = await b.transmit(Frame(make_id(Fn.EMCY, 9), bytes(6)))
        got = [await rx.recv() for _ in range(4)]
        return got, end

    got, end = run_virtual(main())
    ids = [function_of(f.arbitration_id) for f in got]
    assert ids == [Fn.PLAN_CHUNK, Fn.EMCY, Fn.FOLD_DONE, Fn.PLAN_CHUNK]
    assert got[1].timestamp == end
    t0 = frame_bits(make_id(Fn.PLAN_CHUNK, 0), bytes(8)) * 1e-6
    assert got[0].timestamp == pytest.approx(t0)
    assert got[1].timestamp == pytest.approx(t0 + frame_bits(make_id(Fn.EMCY, 9), bytes(6)) * 1e-6)


def test_same_id_from_two_ports_counts_collision():
    async def main():
        bus = SimBus()
        a, b = bus.attach("a"), bus.attach("b")
        a.send(Frame(0x100, b"\x01"))
        b.send(Frame(0x100, b"\x02"))
        await bus.wait_idle()
        return bus.stats

    st = run_virtual(main())
    assert st.id_collisions == 1 and st.frames == 2


# -- filters -------------------------------------------------------------------------------
def test_filters_exact_function_general_and_dedupe():
    async def main():
        bus = SimBus()
        host = bus.attach("host")
        seen = {k: [] for k in ("exact", "fn", "general", "multi", "all", "own")}
        bus.attach("exact", filters=[(make_id(Fn.FOLD_DONE, 4), FULL)],
                   callback=seen["exact"].append)
        bus.attach("fn", filters=[{"can_id": make_id(Fn.PLAN_CHUNK), "can_mask": FUNCTION_ID_MASK,
                                   "extended": True}], callback=seen["fn"].append)
        bus.attach("general", filters=[(0x00000004, 0x0000FFFF)],
                   callback=seen["general"].append)
        bus.attach("multi", filters=[(make_id(Fn.FOLD_DONE, 4), FULL),
                                     (make_id(Fn.FOLD_DONE), FUNCTION_ID_MASK), (0, 0)],
                   callback=seen["multi"].append)
        bus.attach("all", callback=seen["all"].append)
        own = bus.attach("own", filters=[(0x42, FULL)], receive_own=True,
                         callback=seen["own"].append)
        for f in [Frame(make_id(Fn.FOLD_DONE, 4), bytes(5)),
                  Frame(make_id(Fn.FOLD_DONE, 5), bytes(5)),
                  Frame(make_id(Fn.PLAN_CHUNK, 4), bytes(8)),
                  Frame(make_id(Fn.PLAN_CHUNK, 5), bytes(8))]:
            host.send(f)
        own.send(Frame(0x42, b""))
        await bus.wait_idle()
        return seen, host

    seen, host = run_virtual(main())
    ids = {k: [f.arbitration_id for f in v] for k, v in seen.items()}
    assert ids["exact"] == [make_id(Fn.FOLD_DONE, 4)]
    assert ids["fn"] == [make_id(Fn.PLAN_CHUNK, 4), make_id(Fn.PLAN_CHUNK, 5)]
    assert ids["general"] == [make_id(Fn.FOLD_DONE, 4), make_id(Fn.PLAN_CHUNK, 4)]
    assert len(ids["multi"]) == 5  # every frame once although 3 filters match some
    assert len(ids["all"]) == 5
    assert ids["own"] == [0x42]
    assert host.pending() == 1  # the host accepts all but does not hear itself: only 0x42


def test_an_exact_id_taken_by_one_then_several_ports_then_none():
    # an exact ID's receivers in the order they attached, each once (a port with the same
    # filter twice too), through every change of who takes it; gone once nobody does
    arb = make_id(Fn.NMT, 0)
    order = []

    async def main():
        bus = SimBus()
        host = bus.attach("host")
        d = bus.dispatcher

        def port(name, twice=False):
            return bus.attach(name, filters=[(arb, FULL)] * (2 if twice else 1),
                              callback=lambda f, name=name: order.append(name))

        async def send():
            order.append("|")
            host.send(Frame(arb, bytes(8)))
            await bus.wait_idle()
        a = port("a", twice=True)
        await send()
        b, c = port("b"), port("c")
        await send()
        b.set_filters([(make_id(Fn.NMT, 2), FULL)])
        await send()
        a.close()
        await send()
        c.set_filters([(arb, FULL), (make_id(Fn.NMT), FUNCTION_ID_MASK)])  # two filters match
        await send()
        c.close()
        gone = arb not in d.exact and d.exact_receivers(arb) == []
        b.set_filters([(arb, FULL)])
        await send()
        return gone, d.exact_receivers(make_id(Fn.NMT, 2)), [p.rx_count for p in (a, b, c)]

    gone, nmt2, counts = run_virtual(main())
    assert "".join(order) == "|a|abc|ac|c|c|b"
    assert gone and nmt2 == []
    assert counts == [3, 2, 4]


def test_set_filters_and_queue_limits():
    async def main():
        bus = SimBus()
        tx = bus.attach("tx", tx_queue_size=3)
        rx = bus.attach("rx", filters=[(1, FULL)], rx_queue_size=2)
        for i in range(5):
            tx.send(Frame(1, bytes([i])))
        await bus.wait_idle()
        first = [rx.recv_nowait().data for _ in range(2)]
        rx.set_filters([(2, FULL)])
        tx.send(Frame(1, b""))
        tx.send(Frame(2, b""))
        await bus.wait_idle()
        return first, rx, tx, bus.stats

    first, rx, tx, st = run_virtual(main())
    assert first == [b"\0", b"\1"]
    assert tx.tx_dropped == 2 and st.tx_dropped == 2
    assert rx.rx_overflow == 1  # 3 sent frames accepted, queue of 2
    assert rx.recv_nowait().arbitration_id == 2 and rx.recv_nowait() is None


def test_recv_timeout_uses_loop_time():
    async def main():
        bus = SimBus()
        p = bus.attach("p")
        loop = asyncio.get_running_loop()
        t = loop.time()
        r = await p.recv(timeout=2.5)
        return r, loop.time() - t

    r, dt = run_virtual(main())
    assert r is None and dt == pytest.approx(2.5)


# -- statistics ----------------------------------------------------------------------------
def test_statistics_and_load_windows():
    async def main():
        bus = SimBus(1_000_000, stats_window=0.01)
        a, b = bus.attach("a"), bus.attach("b")
        for i in range(100):
            a.send(Frame(make_id(Fn.HEARTBEAT, 1), bytes([i]) + bytes(6)))
        await bus.wait_idle()
        await asyncio.sleep(0.02)
        b.send(Frame(make_id(Fn.STATUS, 2), bytes(7)))
        await bus.wait_idle()
        return bus.stats

    st = run_virtual(main())
    assert st.frames == 101 and st.per_node == {"a": 100, "b": 1}
    assert st.per_id[make_id(Fn.HEARTBEAT, 1)] == 100
    bits = sum(frame_bits(make_id(Fn.HEARTBEAT, 1), bytes([i]) + bytes(6)) for i in range(100))
    bits += frame_bits(make_id(Fn.STATUS, 2), bytes(7))
    assert st.bits == bits and st.busy_time == pytest.approx(bits * 1e-6)
    series = st.load_series()
    assert series[0][1] == pytest.approx(1.0)  # back-to-back frames fill the first window
    assert sum(v * 0.01 for _, v in series) == pytest.approx(st.busy_time)
    assert st.load_max() == pytest.approx(1.0) and 0 < st.load_mean() < 1


def test_deterministic_trace():
    async def main():
        bus = SimBus(seed=3)
        ports = [bus.attach(f"n{i}") for i in range(20)]
        trace = []
        bus.add_tap(lambda f: trace.append((f.timestamp, f.arbitration_id, f.data, f.sender)))

        async def chatter(i, p):
            for k in range(10):
                p.send(Frame(make_id(Fn.STATUS, i), bytes([k]) * 7))
                await asyncio.sleep(0.0001 * ((i * 7 + k) % 5))
        await asyncio.gather(*(chatter(i, p) for i, p in enumerate(ports)))
        await bus.wait_idle()
        return trace

    t1, t2 = run_virtual(main()), run_virtual(main())
    assert t1 == t2 and len(t1) == 200


class _CountingBucket(dict):
    """A dispatch bucket that counts how it is used: entries set and popped, and scans."""

    def __init__(self, *a):
        super().__init__(*a)
        self.sets = self.pops = self.scans = 0

    def __setitem__(self, k, v):
        self.sets += 1
        super().__setitem__(k, v)

    def pop(self, *a):
        self.pops += 1
        return super().pop(*a)

    def values(self):
        self.scans += 1
        return super().values()

    def __iter__(self):
        self.scans += 1
        return super().__iter__()


def test_ten_thousand_nodes_each_frame_looks_only_at_its_receivers():
    # an addressed frame is offered to its exact-ID bucket only, never to the 10^4 ports of
    # the PLAN_CHUNK bucket; a chunk scans that bucket once (the time: bench/bus.py)
    async def main():
        bus = SimBus()
        host = bus.attach("host")
        counts = [0] * 10_001

        def cb_for(k):
            def cb(f):
                counts[k] += 1
            return cb
        for k in range(1, 10_001):
            bus.attach(f"l{k}", filters=[(make_id(Fn.FOLD_DONE, k - 1), FULL),
                                         (make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK)],
                       callback=cb_for(k))
        by_fn = bus.dispatcher.by_fn
        big = by_fn[Fn.PLAN_CHUNK] = _CountingBucket(by_fn[Fn.PLAN_CHUNK])
        for k in range(200):
            host.send(Frame(make_id(Fn.FOLD_DONE, k), bytes(5)))  # one receiver each
        await bus.wait_idle()
        scans = big.scans
        host.send(Frame(make_id(Fn.PLAN_CHUNK, 0), bytes(8)))  # 10^4 receivers
        await bus.wait_idle()
        return counts, scans, big.scans

    counts, scans_addressed, scans_all = run_virtual(main())
    assert sum(counts) == 200 + 10_000
    assert counts[1] == 2 and counts[201] == 1 and counts[202] == 1
    assert (scans_addressed, scans_all) == (0, 1)


def test_mixed_standard_and_extended_arbitration():
    async def main():
        bus = SimBus()
        a = bus.attach("a")
        rx = bus.attach("rx")
        fs = [Frame(0x123, b"", is_extended=False),            # base 0x123
              Frame(0x123 << 18, b""),                          # extended, same base: loses
              Frame(0x122 << 18 | 0x3FFFF, b""),                # extended, base 0x122: wins
              Frame(0x123, b"", is_extended=False, is_remote=True),  # remote after data
              Frame(0x00000001, b"")]                           # base 0: first
        for f in fs:
            a.send(f)
        return [await rx.recv() for _ in fs]

    got = run_virtual(main())
    assert [(f.arbitration_id, f.is_extended, f.is_remote) for f in got] == [
        (1, True, False), (0x122 << 18 | 0x3FFFF, True, False), (0x123, False, False),
        (0x123, False, True), (0x123 << 18, True, False)]


def test_refiltering_ten_thousand_ports_touches_only_their_own_entries():
    # re-programming one port's filters costs O(its filters), never a scan of the 10^4
    # entries of the function bucket it shares with every other port; delivering an addressed
    # frame scans only its exact-ID bucket (the bench for the time: bench/bus.py --refilter)
    n = 10_000

    async def main():
        bus = SimBus()
        ports = [bus.attach(f"l{k}", filters=[(make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK),
                                              (make_id(Fn.NMT, 0), FULL)]) for k in range(n)]
        by_fn = bus.dispatcher.by_fn
        big = by_fn[Fn.PLAN_CHUNK] = _CountingBucket(by_fn[Fn.PLAN_CHUNK])
        exact = bus.dispatcher.exact
        bcast = exact[make_id(Fn.NMT, 0)] = _CountingBucket(exact[make_id(Fn.NMT, 0)])
        assert len(big) == len(bcast) == n
        for k, p in enumerate(ports):
            p.set_filters([(make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK),
                           (make_id(Fn.NMT, k + 1), FULL), (make_id(Fn.FOLD_DONE, k), FULL)])
        counts = (big.sets, big.pops, big.scans, bcast.pops, bcast.scans)
        host = bus.attach("host")
        host.send(Frame(make_id(Fn.NMT, 77), bytes(8)))
        host.send(Frame(make_id(Fn.NMT, 0), bytes(8)))  # nobody listens to broadcast NMT now
        await bus.wait_idle()
        return counts, big.scans, [k for k, p in enumerate(ports) if p.pending()], bus, ports
    counts, scans_after, heard, bus, ports = run_virtual(main())
    # the filter each port kept is not touched (it keeps its place in the shared bucket);
    # the broadcast bucket emptied
    assert counts == (0, 0, 0, n, 0)
    assert scans_after == 0          # two NMT frames: the PLAN_CHUNK bucket never looked at
    assert make_id(Fn.NMT, 0) not in bus.dispatcher.exact
    assert heard == [76]
    # each own ID is taken by its one port
    assert all(bus.dispatcher.exact_receivers(make_id(Fn.NMT, k + 1)) == [ports[k]]
               for k in range(n))


def test_fast_frame_bits_equals_bitwise_reference():
    import random as _r
    rnd = _r.Random(5)
    for _ in range(3000):
        ext = rnd.random() < 0.8
        arb = rnd.getrandbits(29 if ext else 11)
        remote = rnd.random() < 0.1
        data = bytes(rnd.choice([0, 0xFF, rnd.getrandbits(8)]) for _ in range(rnd.randint(0, 8)))
        if remote:
            data = b""
        bits = frame_bit_list(arb, data, ext, remote)
        assert frame_bits(arb, data, ext, remote) == len(bits) + stuff_bits(bits) + 13


def test_stuff_count_by_long_runs_equals_bit_by_bit():
    # the fast count walks 8 bits at a time (the first chunk shorter) through a table of
    # states: messages made of runs of every length around the stuffing boundary (3, 4, 5, 9,
    # 10 ...), across chunk borders, starting with either bit, give the bitwise count
    import random as _r

    from bus.wire import _stuff_count_int

    def count(s: str) -> int:
        return _stuff_count_int(int(s, 2), len(s))
    rnd = _r.Random(11)
    lengths = [1, 2, 3, 4, 4, 5, 5, 6, 8, 9, 10, 11, 14, 15, 19, 20]
    for _ in range(5000):
        s = "".join(str((k + 1) % 2) * rnd.choice(lengths) for k in range(rnd.randint(1, 25)))
        if rnd.random() < 0.5:
            s = "1" + s  # a message that starts with 1 (its value has no leading zeros to lose)
        assert count(s) == stuff_bits([int(c) for c in s]), s
    assert count("0000" + "1111" + "0000") == 0
    assert count("00000" + "1111" + "0") == 2  # the stuff bit 1 makes 1111 a five


def test_raising_callback_does_not_stall_the_bus():
    async def main():
        reported = []
        asyncio.get_running_loop().set_exception_handler(lambda loop, ctx: reported.append(ctx))
        bus = SimBus()
        tx = bus.attach("tx")
        good = []

        def bad(f):
            raise RuntimeError("firmware bug")
        bus.attach("bad", callback=bad)
        bus.attach("good", callback=good.append)
        for i in range(3):
            tx.send(Frame(0x100 + i, b""))
        await bus.wait_idle()
        return good, bus.callback_errors, reported
    good, errors, reported = run_virtual(main())
    assert len(good) == 3 and errors == 3 and len(reported) == 3
    assert isinstance(reported[0]["exception"], RuntimeError)


def test_two_waiters_on_one_port_and_per_function_stats():
    async def main():
        bus = SimBus()
        tx, rx = bus.attach("tx"), bus.attach("rx")
        w1 = asyncio.ensure_future(rx.recv())
        w2 = asyncio.ensure_future(rx.recv(timeout=1.0))
        await asyncio.sleep(0)
        tx.send(Frame(make_id(Fn.ACK, 1), bytes(7)))
        await asyncio.sleep(0.01)
        done = [w.done() for w in (w1, w2)]
        tx.send(Frame(make_id(Fn.ACK, 2), bytes(7)))
        a, b = await w1, await w2
        return done, a, b, bus.stats.per_function()
    done, a, b, per_fn = run_virtual(main())
    assert done.count(True) == 1  # the first frame woke exactly one of them for good
    assert {a.arbitration_id, b.arbitration_id} == {make_id(Fn.ACK, 1), make_id(Fn.ACK, 2)}
    assert per_fn == {"ACK": 2}


async def test_same_code_on_real_time():
    bus = SimBus(1_000_000)
    a, b = bus.attach("a"), bus.attach("b")
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    end = await a.transmit(Frame(make_id(Fn.PLAN_CHUNK, 1), bytes(8)))
    f = await b.recv(timeout=1)
    n = frame_bits(make_id(Fn.PLAN_CHUNK, 1), bytes(8))
    assert f.timestamp == end and end - t0 >= n * 1e-6 * 0.999


def test_pipelined_chain_of_1000_nodes_timing_and_load():
    """Each node sends its FOLD_DONE 10 ms after hearing its predecessor's (frame-level only)."""
    from bus.codec import decode_frame, encode

    async def main():
        bus = SimBus(1_000_000)
        loop = asyncio.get_running_loop()
        host = bus.attach("host")
        n = 1000
        ports = {}

        def make(k):
            def on_frame(f):
                d = decode_frame(f)
                assert d.name == "FOLD_DONE" and d.node == k - 1
                loop.call_later(0.010, ports[k].send,
                                Frame(*encode("FOLD_DONE", Session=1, Angle=60.0, Turn=1, node=k)))
            return on_frame
        for k in range(2, n + 1):
            ports[k] = bus.attach(f"l{k}", filters=[(make_id(Fn.FOLD_DONE, k - 1), FULL)],
                                  callback=make(k), node=k)
        ports[1] = bus.attach("l1", node=1)
        ports[1].send(Frame(*encode("FOLD_DONE", Session=1, node=1)))
        last = None
        while True:
            f = await host.recv(timeout=1.0)
            if f is None:
                break
            last = f
        return last, bus.stats, n

    last, st, n = run_virtual(main())
    fb = frame_bits(last.arbitration_id, last.data)
    assert decode_frame(last).node == n and st.frames == n
    # the last frame ends after n-1 hops of 10 ms plus every frame's own time on the wire
    assert last.timestamp == pytest.approx((n - 1) * 0.010 + st.busy_time, rel=1e-9)
    assert 0.010 < st.load_mean() < 0.02 and fb < 130


def test_a_few_frames_close_together_never_show_a_mean_above_the_busiest_window():
    """A segment that carried 3 frames in 0.4 ms: the mean is over one window at least (it was
    busy / 0.4 ms: 59 % against a busiest 100 ms window of 0.24 %)."""
    from bus.stats import BusStats

    st = BusStats(window=0.1)
    for k in range(3):
        st._busy(1.0 + k * 1.5e-4, 1.0 + k * 1.5e-4 + 8e-5)
    assert st.load_max() == pytest.approx(2.4e-3)
    assert st.load_mean() == pytest.approx(st.load_max())  # 2.4e-4 s busy over one window
    st._busy(2.0, 2.0 + 8e-5)  # a span longer than a window: busy time over the span
    assert st.load_mean() == pytest.approx(3.2e-4 / (2.0 + 8e-5 - 1.0))


def test_exact_id_buckets_deliver_in_attach_order_through_every_size():
    # an exact ID's receivers: the port itself, a tuple of up to Dispatcher.SMALL, then a
    # dict; random attaches, filter changes and closes of 8 ports sharing one ID always
    # deliver to the ports that take it, once each, in the order they (re)joined
    import random as _r

    from bus.dispatch import Dispatcher
    rnd = _r.Random(4)
    arb, other = make_id(Fn.FOLD_DONE, 7), make_id(Fn.FOLD_DONE, 8)
    kinds_seen = set()

    async def main():
        bus = SimBus()
        host = bus.attach("host")
        heard: list[str] = []
        ports, joined = [], []       # joined: the ports taking ``arb``, in the order they came
        for _ in range(400):
            op = rnd.random()
            if op < 0.4 or not ports:
                name = f"p{len(ports)}"
                p = bus.attach(name, filters=[(arb, FULL), (arb, FULL)],
                               callback=lambda f, name=name: heard.append(name))
                ports.append(p)
                joined.append(p)
            elif op < 0.7:
                p = rnd.choice(ports)
                if p in joined:
                    joined.remove(p)
                    p.set_filters([(other, FULL)])
                else:
                    p.set_filters([(arb, FULL)])
                    joined.append(p)
            else:
                p = ports.pop(rnd.randrange(len(ports)))
                if p in joined:
                    joined.remove(p)
                p.close()
            b = bus.dispatcher._exact_get(arb)
            kinds_seen.add(type(b).__name__ if isinstance(b, (tuple, dict)) else
                           "port" if b is not None else "none")
            if isinstance(b, tuple):
                assert 2 <= len(b) <= Dispatcher.SMALL
            assert bus.dispatcher.exact_receivers(arb) == joined
            heard.clear()
            host.send(Frame(arb, bytes(5)))
            await bus.wait_idle()
            assert heard == [p.name for p in joined]
        for p in ports:
            p.close()
        return arb in bus.dispatcher.exact
    assert run_virtual(main()) is False  # the last one out takes the ID out of the index
    assert {"port", "tuple", "dict"} <= kinds_seen


def test_exact_ids_by_node_table_and_dict_take_the_same_frames_as_a_scan():
    # exact IDs live in a node table per function code, or in the dict (node 0, numbers far
    # beyond the table, standard IDs): random ports with exact filters on node numbers near
    # and far (up to 0xFFFFF), re-filtered and closed at random, receive exactly the frames
    # a scan of every port's filters gives, and every ID leaves the index with its last port
    import random as _r

    from bus.port import matches
    from bus.protocol import NODE_MASK
    rnd = _r.Random(9)
    fns = [Fn.NMT, Fn.FOLD_DONE, Fn.ACK, Fn.STATUS]

    def some_id():
        r = rnd.random()
        node = (0 if r < 0.1 else rnd.randint(1, 40) if r < 0.7 else
                rnd.randint(1, NODE_MASK) if r < 0.9 else NODE_MASK)
        return make_id(rnd.choice(fns), node) if rnd.random() < 0.9 else rnd.getrandbits(11)

    async def main():
        bus = SimBus()
        host = bus.attach("host", filters=[(0x1FFFFFFF, FULL)])  # hears nothing sent here
        heard: list = []
        ports: list = []
        ids: list[int] = []
        for step in range(300):
            r = rnd.random()
            if r < 0.45 or not ports:
                name = f"p{step}"
                fl = [(some_id(), FULL) for _ in range(rnd.randint(1, 4))]
                ports.append(bus.attach(name, filters=fl,
                                        callback=lambda f, name=name: heard.append(name)))
            elif r < 0.75:
                rnd.choice(ports).set_filters([(some_id(), FULL) for _ in range(2)])
            else:
                ports.pop(rnd.randrange(len(ports))).close()
            ids += [f[0] for p in ports for f in p.filters]
            for arb in [*rnd.sample(ids, min(4, len(ids))), some_id()]:
                heard.clear()
                host.send(Frame(arb, bytes(2), is_extended=arb > 0x7FF))
                await bus.wait_idle()
                want = [p.name for p in ports if matches(p.filters, arb)]
                assert sorted(heard) == sorted(want), hex(arb)
                assert sorted(p.name for p in bus.dispatcher.exact_receivers(arb)) == \
                    sorted(want)
        for p in ports:
            p.close()
        d = bus.dispatcher
        return d.exact, [b for lst in d.nodes.values() for b in lst if b is not None], d
    exact, left, d = run_virtual(main())
    assert list(exact) == [0x1FFFFFFF] and left == []  # only the host's own filter
    assert d.nodes  # the tables were used


def test_refiltering_moves_only_the_filters_that_changed():
    # a port that adds a filter keeps its place among the receivers of the filters it kept;
    # filters equal as indexed ((id & mask, mask)) count as one; accept-all and back
    nmt, ack = make_id(Fn.NMT, 0), make_id(Fn.ACK, 9)
    acks, ack5 = (make_id(Fn.ACK), FUNCTION_ID_MASK), (make_id(Fn.ACK, 5), FUNCTION_ID_MASK)

    async def main():
        bus = SimBus()
        got: list = []
        ports = [bus.attach(f"l{k}", filters=[(nmt, FULL)],
                            callback=lambda f, k=k: got.append(k)) for k in range(3)]
        host = bus.attach("host")

        async def heard(arb):
            got.clear()
            host.send(Frame(arb, bytes(8)))
            await bus.wait_idle()
            return list(got)
        ports[0].set_filters([(nmt, FULL), acks])
        out = [await heard(nmt), await heard(ack)]
        ports[1].set_filters([(nmt, FULL), acks, ack5])  # one filter, two spellings
        ports[1].set_filters([(nmt, FULL), ack5])
        ports[0].set_filters([(nmt, FULL)])
        ports[2].set_filters(None)
        out += [await heard(ack), await heard(nmt)]
        ports[2].set_filters([(nmt, FULL)])
        out += [await heard(ack), await heard(nmt)]
        return out, [e[0].name for e in bus.dispatcher.general]
    out, general = run_virtual(main())
    assert out == [[0, 1, 2], [0], [1, 2], [0, 1, 2], [1], [0, 1, 2]]
    assert general == ["host"]  # the host's accept-all; l2's went with its filters


def test_frame_bits_by_tables_match_the_bit_lists_over_random_frames():
    """The table-driven CRC and stuff count of frame_bits against frame_bit_list + stuff_bits
    bit by bit: random IDs (and the all-0 / all-1 extremes, long runs), data, DLCs, RTR."""
    import random

    from bus import wire
    rng = random.Random(16)
    for _ in range(1000):
        ext = rng.random() < 0.8
        arb = rng.choice([rng.getrandbits(29 if ext else 11), 0,
                          (1 << 29) - 1 if ext else 0x7FF])
        data = bytes(rng.choice([0, 255, 0xF0, rng.getrandbits(8)])
                     for _ in range(rng.randint(0, 8)))
        rtr = rng.random() < 0.1
        bits = frame_bit_list(arb, data, ext, rtr)
        wire._BITS_CACHE.clear()
        assert frame_bits(arb, data, ext, rtr) == len(bits) + stuff_bits(bits) + 13
        assert frame_bits(arb, data, ext, rtr, stuffing=False) == len(bits) + 13


def test_closing_the_bus_closes_every_port_at_once():
    """SimBus.close drops the whole index: no port hears anything after it, a port's late
    filter change is harmless, a waiting reader wakes, the receivers' error count stays, and
    a port attached afterwards is indexed alone."""
    async def main():
        bus = SimBus()
        ids = [make_id(Fn.HEARTBEAT, k) for k in range(1, 6)]
        heard: list = []
        ports = [bus.attach(f"l{k}", filters=[(i, 0x1FFFFFFF)], callback=heard.append)
                 for k, i in enumerate(ids, start=1)]
        rx = bus.attach("rx")
        sender = bus.attach("tx")
        sender.send(Frame(ids[0], bytes(7)))
        await bus.wait_idle()
        before = (len(heard), bus.callback_errors)
        reader = asyncio.ensure_future(rx.recv())
        await asyncio.sleep(0)
        bus.close()
        await asyncio.sleep(0)
        ports[2].set_filters([(ids[3], 0x1FFFFFFF)])
        late = bus.attach("late", filters=[(ids[1], 0x1FFFFFFF)], callback=heard.append)
        tx2 = bus.attach("tx2")
        tx2.send(Frame(ids[1], bytes(7)))
        await bus.wait_idle()
        return before, heard, ports, rx, reader, late, bus

    before, heard, ports, rx, reader, late, bus = run_virtual(main())
    assert not late.closed
    assert before == (1, 0)
    assert all(p.closed for p in ports) and rx.closed and reader.done()
    assert [f.arbitration_id for f in heard] == [make_id(Fn.HEARTBEAT, 1),
                                                 make_id(Fn.HEARTBEAT, 2)]  # the late port's
    assert [p.name for p in bus.ports] == ["late", "tx2"]

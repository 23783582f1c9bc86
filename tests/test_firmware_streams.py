"""A simulated fleet's links share the chunk state of one plan download (ChunkStreams): every
link still ends with exactly what it would hold alone, and an in-order chunk costs one update
for all of them instead of one per link."""
from __future__ import annotations

import asyncio

import pytest

from bus.clock import run_virtual
from bus.codec import plan_frames
from bus.protocol import NmtCommand, State
from bus.simbus import SimBus
from chainfold.sim import public_report, simulate
from chainfold.sim.plans import strip_of_links
from chainfold.sim.rig import SimRig
from link_firmware.firmware import Firmware
from link_firmware.shell import LinkShell
from link_firmware.sim import Fleet
from support.fleet import MiniHost

N = 401                                               # 400 turns: 20 chunks
TURNS = [int(t) for t in strip_of_links(N).turns]


def _download(share: bool, *, drop: int | None = None, reboot: int | None = None,
              fold: bool = False, begin: bool = True):
    """Enumerate, download (chunk ``drop`` left out of the first pass, link ``reboot``
    rebooted during it, no PLAN_BEGIN unless ``begin``), optionally fold; what every link
    holds, and the host's frames."""
    async def main():
        bus = SimBus()
        host = MiniHost(bus)
        fleet = Fleet(bus, N, shared_chunks=True, share_downloads=share).start()
        await host.enumerated()
        frames = plan_frames(TURNS, 1)
        loop = asyncio.get_running_loop()
        if reboot is not None:  # the 7th chunk is on the wire 1 ms after the plan's start
            loop.call_at(loop.time() + 0.001, fleet.reboot, reboot)
        for f in frames[0 if begin else 1:]:
            if drop is None or f.arbitration_id != frames[1 + drop].arbitration_id:
                host.port.send(f)
        await asyncio.sleep(1.0)
        if drop is not None or reboot is not None:  # the host's second pass: all again
            for f in frames:
                host.port.send(f)
            await asyncio.sleep(2.0)
        if fold:
            host.send("NMT", Command=int(NmtCommand.start), Session=1)
            await host.wait(lambda: host.frames("FOLD_DONE", N), 2000.0)
        links = [(sh.fw.state, sh.fw.own_turn, sh.fw.plan_ok, sh.fw.plan_crc,
                  sorted(sh.fw.counters.items()), sh.dropped_while_off) for sh in fleet]
        sent = [(round(t, 9), d.name, d.node, tuple(sorted(d.signals.items())))
                for t, d in host.log]
        return links, sent, fleet.streams
    return run_virtual(main())


def test_every_link_keeps_its_own_turn_and_chunks_cost_one_update(monkeypatch):
    calls = [0]
    on_chunk = LinkShell.on_chunk

    def counted(self, ev):
        calls[0] += 1
        on_chunk(self, ev)
    monkeypatch.setattr(LinkShell, "on_chunk", counted)
    alone, sent_alone, _ = _download(False, fold=True)
    assert calls[0] == N * 20           # each link handles each chunk
    calls[0] = 0
    shared, sent_shared, streams = _download(True, fold=True)
    assert calls[0] == N                # only the last chunk, which ends every link's download
    assert shared == alone and sent_shared == sent_alone
    assert [own for _, own, *_ in shared] == [None, *TURNS]
    assert {st for st, *_ in shared} == {State.folded}
    assert streams.streams() == []      # every link left its stream with the plan held


def test_downloads_opened_by_a_chunk_share_it_and_ride_on_through_plan_end(monkeypatch):
    # PLAN_BEGIN lost: each link opens its download from the first chunk it hears, count and
    # CRC unknown; the fleet opens them all before that chunk, so they share every chunk,
    # and PLAN_END (count and CRC at last) completes each link's download on its own
    calls = [0]
    on_chunk = LinkShell.on_chunk

    def counted(self, ev):
        calls[0] += 1
        on_chunk(self, ev)
    monkeypatch.setattr(LinkShell, "on_chunk", counted)
    alone = _download(False, begin=False, fold=True)[:2]
    assert calls[0] == N * 20
    calls[0] = 0
    shared, sent, streams = _download(True, begin=False, fold=True)
    assert calls[0] == 0                # not one chunk given to a link on its own
    assert (shared, sent) == alone
    assert [own for _, own, *_ in shared] == [None, *TURNS]
    assert {st for st, *_ in shared} == {State.folded}
    assert all(dict(c)["downloads"] == 1 and "dup_plan" not in dict(c) for *_, c, _ in shared)
    assert streams.streams() == []


@pytest.mark.parametrize("drop, reboot, begin", [(7, None, True), (None, 150, True),
                                                 (3, 9, True), (5, None, False),
                                                 (None, 40, False)])
def test_a_lost_chunk_or_a_reboot_during_the_download_changes_nothing(drop, reboot, begin):
    # the links leave their shared state where one alone would do something else: the gap
    # after a lost chunk (out of order, buffered, nacked), a reboot; the end is the same,
    # PLAN_BEGIN heard or lost
    alone = _download(False, drop=drop, reboot=reboot, begin=begin)[:2]
    shared = _download(True, drop=drop, reboot=reboot, begin=begin)[:2]
    assert shared == alone
    links, _ = shared
    assert all(ok for _, _, ok, *_ in links)
    if drop is not None:
        # every chunk after the gap came out of order (the rebooted link: those after it)
        assert all(dict(c)["chunk_out_of_order"] == 19 - drop
                   for k, (*_, c, _) in enumerate(links, start=1) if k != reboot)
    if reboot is not None:
        assert links[reboot - 1][5] > 0  # it missed frames while it was off


def _run(spec: str, shared: bool | None, tmp_path) -> tuple:
    log = tmp_path / f"{shared}.log"
    r = public_report(simulate(strip_of_links(N), seed=3, faults=spec, log=str(log),
                               shared_chunks=shared))
    r.pop("wall_time_s")
    r.pop("log")
    return log.read_bytes(), r


def test_faults_that_hit_every_receiver_alike_keep_the_shared_chunk_port(tmp_path):
    # loss, bursts, duplicates, reordering, delay and corruption decide a frame's fate once
    # for all receivers: the same run with the chunks through one port (and shared downloads)
    # or through each link's own; the harness shares them beyond 2,000 links under such
    # faults only
    spec = "loss=0.1,dup=0.05,reorder=0.05:2,delay=1ms:2ms:0.3,corrupt=0.05,burst=0.02:3"
    alone, shared = _run(spec, False, tmp_path), _run(spec, True, tmp_path)
    assert shared == alone and alone[1]["ok"]
    assert alone[1]["faults"]["injected_by_kind"]["loss"] > 10
    for each, share in ((spec, True), ("loss=0.1,rxloss=0.1", False),
                        ("delay=1ms:2ms:0.3", True), ("corrupt=0.05", True),
                        ("node=5:cut@1.0+0.5", False), ("node=5:reboot@1.0", True), ("", True)):
        rig = SimRig(2001, None, faults=each or None)
        assert rig.shared_chunks is share, each


def test_whole_runs_with_plan_begin_lost_are_the_same_shared_or_alone(tmp_path, monkeypatch):
    # every frame fault that hits all receivers alike, and PLAN_BEGIN always lost: every
    # download is opened by a chunk; shared, one chunk (the one that completes a download)
    # reaches each link on its own, the rest are shared through loss, duplicates, reordering,
    # delay, corruption, bursts and the repair rounds
    spec = ("loss=1/fn=PLAN_BEGIN,loss=0.1,dup=0.05,reorder=0.05:2,delay=1ms:2ms:0.3,"
            "corrupt=0.05,burst=0.02:3")
    calls, opened = [0], [0]
    on_chunk, open_for = LinkShell.on_chunk, Firmware.open_download_for

    def counted(self, ev):
        calls[0] += 1
        on_chunk(self, ev)

    def opens(self, sess):
        done = open_for(self, sess)
        opened[0] += done
        return done
    monkeypatch.setattr(LinkShell, "on_chunk", counted)
    monkeypatch.setattr(Firmware, "open_download_for", opens)
    alone = _run(spec, False, tmp_path)
    assert calls[0] == 0 and opened[0] == 0   # each link's own port: no shared chunk events
    shared = _run(spec, True, tmp_path)
    assert shared == alone and alone[1]["ok"]
    assert alone[1]["faults"]["injected_by_kind"]["loss"] > 10
    assert opened[0] == N                     # every link's download opened by a chunk
    # the chunk that completes the downloads, and the few that come while a complete one
    # waits for its authenticated PLAN_END, reach each link on its own; the other chunks and
    # resends are shared (alone: every link handles every one of them)
    sent = alone[1]["host"]["counters"]["tx_plan"]   # chunks, PLAN_BEGINs and PLAN_ENDs
    assert N <= calls[0] <= 5 * N and sent > 25


def test_a_link_that_joins_late_rides_alone_and_the_others_go_on():
    # link 9 reboots after half the chunks and comes back; the whole plan again: its new
    # download cannot join the others' (theirs has moved on), and theirs must go on being fed
    async def main():
        bus = SimBus()
        host = MiniHost(bus)
        fleet = Fleet(bus, N, shared_chunks=True).start()
        await host.enumerated()
        frames = plan_frames(TURNS, 1)
        for f in frames[:11]:                   # PLAN_BEGIN, chunks 0..9
            host.port.send(f)
        await asyncio.sleep(0.1)
        fleet.reboot(9, down_s=0.05)
        await asyncio.sleep(0.5)
        for f in frames:
            host.port.send(f)
        await asyncio.sleep(2.0)
        return [(sh.fw.plan_ok, sh.fw.own_turn) for sh in fleet], fleet.streams.streams()
    links, left = run_virtual(main())
    assert links == [(True, t) for t in [None, *TURNS]]
    assert left == []


def test_the_chunk_that_fills_the_last_gap_is_worked_out_once_for_every_link(monkeypatch):
    # chunk 0 lost: every link buffers chunks 1..19 behind the gap; the resent chunk 0
    # completes every download. The shared state takes the 20 chunks (CRC, SHA-256) once and
    # each link's private copy adopts the result: 20 takes, not 20 per link, the same end
    from link_firmware.download import _Chunks
    takes = [0]
    take = _Chunks.take

    def counted(self, turns):
        takes[0] += 1
        take(self, turns)
    monkeypatch.setattr(_Chunks, "take", counted)
    alone = _download(False, drop=0)[:2]
    assert takes[0] == N * 20            # each link runs its CRC over every chunk
    takes[0] = 0
    shared = _download(True, drop=0)[:2]
    assert takes[0] == 20
    assert shared == alone
    assert all(ok and dict(c)["chunk_out_of_order"] == 19 for _, _, ok, _, c, _ in shared[0][1:])


def test_a_private_change_before_the_completing_chunk_drops_the_worked_out_state():
    # the links leave the shared state at the chunk that completes it, each with the state
    # worked out once; one that changes its copy first (a reset), or gets other bytes under
    # the same index, works the chunk out itself: it ends as a link alone would
    from bus.codec import plan_crc
    from link_firmware.download import ChunkStreams, ChunkTurns, PlanDownload
    tt = ChunkTurns()
    turns = [tt.turns(f.data) for f in plan_frames(TURNS, 1)[1:-1]]
    n, crc = len(TURNS), plan_crc(TURNS)
    forged = bytes((t + 1) & 7 for t in turns[0])

    def alone(first: bytes, reset: bool = False) -> tuple:
        d = PlanDownload(1, n, crc, secure=True)
        for k in range(1, 20):
            d.buffer(k, turns[k])
        if reset:
            d.reset_chunks()
        d.append(first)
        return d.next, sorted(d.buf), d.crc_ok(), d.digest_for(n), d.held

    streams = ChunkStreams()
    riders = [PlanDownload(1, n, crc, secure=True, streams=streams) for _ in range(3)]
    c = riders[0].c
    for k in range(1, 20):                  # chunk 0 lost: 1..19 buffered once for all
        assert streams.deliver(c, k, 1, turns[k])
    assert not streams.deliver(c, 0, 1, turns[0])   # it completes them: each acts alone
    assert c.ahead is not None and c.ahead[0] == 0
    for d in riders:
        d.unshare()
    a, b, f = riders
    b.reset_chunks()
    for d, first in ((a, turns[0]), (b, turns[0]), (f, forged)):
        d.append(first)
    got = [(d.next, sorted(d.buf), d.crc_ok(), d.digest_for(n), d.held) for d in riders]
    assert got == [alone(turns[0]), alone(turns[0], reset=True), alone(forged)]
    assert got[0][:3] == (20, [], True) and got[1][:3] == (1, [], False)
    assert got[2][:3] == (20, [], False)

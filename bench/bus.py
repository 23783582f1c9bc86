"""Frames/s through the simulated bus vs python-can ``virtual``, same receivers, same run.

    python bench/bus.py [--nodes 10,1000,10000] [--budget 2.0] [--refilter 1000 10000]

Two workloads for each number N of receiving nodes:
  addressed   every frame is accepted by exactly one receiver (exact-ID filter), as FOLD_DONE
              is by the successor link;
  broadcast   every frame is accepted by all N receivers, as PLAN_CHUNK is.
The simulated bus runs on the virtual clock (its bit timing is computed but costs no real
time); python-can ``virtual`` gets one Bus per receiver with the same filters (its filters
apply at recv, and send copies each frame into every receiver's queue). Both sides drain every
receiver's queue. Figures are wall-clock frames per second (a broadcast frame counts once).
First, the cost of re-programming the acceptance filters of N ports that share one function
bucket, per port, against attaching them (it stays flat in N: the index is by key).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import can

from bus.clock import run_virtual
from bus.frame import Frame
from bus.protocol import FUNCTION_ID_MASK, NODE_MASK, Fn, make_id
from bus.simbus import SimBus

FULL = 0x1FFFFFFF


def _frames(n_nodes: int, n_frames: int, broadcast: bool) -> list[Frame]:
    if broadcast:
        return [Frame(make_id(Fn.PLAN_CHUNK, k & NODE_MASK), (k & 0xFF).to_bytes(1, "little") * 8)
                for k in range(n_frames)]
    return [Frame(make_id(Fn.FOLD_DONE, 1 + k % n_nodes), bytes(5)) for k in range(n_frames)]


def _filters(k: int):
    return [(make_id(Fn.FOLD_DONE, k), FULL), (make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK)]


def bench_sim(n_nodes: int, n_frames: int, broadcast: bool) -> tuple[float, int]:
    frames = _frames(n_nodes, n_frames, broadcast)

    async def main():
        bus = SimBus(1_000_000)
        tx = bus.attach("host", filters=[(0, FULL)])
        ports = [bus.attach(f"l{k}", filters=_filters(k)) for k in range(1, n_nodes + 1)]
        t = time.perf_counter()
        for f in frames:
            tx.send(f)
        await bus.wait_idle()
        got = 0
        for p in ports:
            while p.recv_nowait() is not None:
                got += 1
        return time.perf_counter() - t, got
    return run_virtual(main())


def bench_pycan(n_nodes: int, n_frames: int, broadcast: bool) -> tuple[float, int]:
    frames = _frames(n_nodes, n_frames, broadcast)
    chan = f"bench-{n_nodes}-{broadcast}-{time.perf_counter_ns()}"
    tx = can.Bus(interface="virtual", channel=chan)
    rx = []
    for k in range(1, n_nodes + 1):
        rx.append(can.Bus(interface="virtual", channel=chan, can_filters=[
            {"can_id": c, "can_mask": m, "extended": True} for c, m in _filters(k)]))
    msgs = [can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=True)
            for f in frames]
    try:
        t = time.perf_counter()
        for m in msgs:
            tx.send(m)
        got = 0
        for b in rx:  # recv(0) returns None on a filtered-out frame, so drain by queue size
            while b.queue.qsize():
                if b.recv(0) is not None:
                    got += 1
        return time.perf_counter() - t, got
    finally:
        tx.shutdown()
        for b in rx:
            b.shutdown()


def bench_refilter(n_ports: int) -> tuple[float, float]:
    """Seconds to attach ``n_ports`` ports (two filters each, one shared function bucket) and to
    re-program every one's filters afterwards (as enumeration does when numbers change)."""
    async def main():
        bus = SimBus()
        t = time.perf_counter()
        ports = [bus.attach(f"l{k}", filters=[(make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK),
                                              (make_id(Fn.NMT, 0), FULL)])
                 for k in range(n_ports)]
        t_attach = time.perf_counter() - t
        t = time.perf_counter()
        for k, p in enumerate(ports):
            p.set_filters([(make_id(Fn.PLAN_CHUNK), FUNCTION_ID_MASK),
                           (make_id(Fn.NMT, k + 1), FULL), (make_id(Fn.FOLD_DONE, k), FULL)])
        return t_attach, time.perf_counter() - t
    return run_virtual(main())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="10,1000,10000")
    ap.add_argument("--budget", type=float, default=2.0,
                    help="approximate seconds of python-can work per case (sets frame counts)")
    ap.add_argument("--refilter", type=int, nargs="*", default=[1000, 10000],
                    help="port counts for the re-filtering figures")
    args = ap.parse_args(argv)
    for n in args.refilter:
        ta, tr = bench_refilter(n)
        print(f"refilter {n:,} ports: attach {1e6 * ta / n:.1f} us/port, re-program "
              f"{1e6 * tr / n:.1f} us/port ({tr:.3f} s; {tr / ta:.2f}x attaching)", flush=True)
    print(f"{'nodes':>6} {'workload':>10} {'frames':>7} {'sim frames/s':>13} "
          f"{'pcan frames/s':>14} {'ratio':>8}")
    for n in (int(x) for x in args.nodes.split(",")):
        for broadcast in (False, True):
            # python-can virtual costs ~n microseconds per frame: size the run to the budget
            frames = int(max(20, min(20000, args.budget / (max(n, 10) * 4e-6))))
            ts, gs = bench_sim(n, frames, broadcast)
            tp, gp = bench_pycan(n, frames, broadcast)
            want = frames * n if broadcast else frames
            assert gs == want, (gs, want)
            assert gp == want, (gp, want)
            fs, fp = frames / ts, frames / tp
            wl = "broadcast" if broadcast else "addressed"
            print(f"{n:>6} {wl:>10} {frames:>7} {fs:>13,.0f} {fp:>14,.0f} {fs / fp:>7.1f}x",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

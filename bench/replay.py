"""Benchmark: ``chainfold replay`` decode throughput vs ``cantools decode`` on the same log.

    python bench/replay.py                 # 10^6 frames (a few minutes in all)
    python bench/replay.py --frames 200000 --keep /tmp/bench.log

The log is generated with ``bus.codec`` + ``bus.logs.format_candump`` into a temporary file:
a fold-like mix (FOLD_DONE of 10^4 links, PLAN_CHUNKs, ACKs, HEARTBEATs, STATUS, a few error
frames and frames that are not ours), timestamps 120 us apart. Measured in the same run:

1. ``replay --summary`` in-process (read + parse + decode + summary: exact frame bits, load
   windows, retransmissions), no per-frame output;
2. ``chainfold replay LOG`` as a subprocess, every frame printed (to /dev/null), + summary;
3. ``chainfold replay LOG --json`` likewise;
4. ``cantools decode --single-line -m 0x1FF00000 bus/protocol.dbc < LOG`` as a subprocess
   (to /dev/null): cantools' own candump parser and decoder, one line per frame.

Figures are frames/s (wall clock, subprocesses include their start-up: ~0.4 s for replay,
~0.8 s for cantools; ``--repeat N`` takes the best of N); the ratios are cantools time over
replay time. Peak memory of
the in-process pass is reported too (streaming: it stays flat with the log's size).
"""
from __future__ import annotations

import argparse
import os
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def generate(path: str, n: int, seed: int = 1) -> None:
    from bus.codec import encode, pack_chunk
    from bus.frame import Frame
    from bus.logs import format_candump
    from bus.protocol import FUNCTION_SHIFT, Fn
    rnd = random.Random(seed)
    t = 1_700_000_000.0
    links = 10_000
    out = []
    write_every = 20_000
    with open(path, "w") as fh:
        for _ in range(n):
            t += 200e-6
            r = rnd.random()
            if r < 0.55:
                k = rnd.randint(1, links)
                tc = rnd.randint(-2, 2)
                arb, data = encode("FOLD_DONE", node=k, Session=3, Angle=60.0 * tc +
                                   rnd.randint(-50, 50) / 100, Turn=tc, Latch=rnd.choice((0, 2)),
                                   Contact=rnd.randint(0, 1))
            elif r < 0.70:
                k = rnd.randint(0, links // 20)
                arb = (int(Fn.PLAN_CHUNK) << FUNCTION_SHIFT) | k
                data = pack_chunk(3, [rnd.randint(-2, 2) for _ in range(20)])
            elif r < 0.80:
                arb, data = encode("ACK", node=rnd.randint(1, links), Function=0x20, Session=3,
                                   Seq=rnd.randint(0, 255))
            elif r < 0.90:
                arb, data = encode("HEARTBEAT", node=rnd.randint(1, links), State=5, Session=3,
                                   Uptime=int(t) % 100000)
            elif r < 0.97:
                arb, data = encode("STATUS", node=rnd.randint(1, links), State=8, Session=3,
                                   Angle=60.0, Seq=rnd.randint(0, 255), Turn=1)
            elif r < 0.98:
                arb, data = encode("FOLD_CMD", node=rnd.randint(1, links), Session=3,
                                   Seq=rnd.randint(0, 255), Turn=1)
            elif r < 0.99:
                out.append(format_candump(Frame(0x40 | 0x8, bytes(8), is_error=True,
                                                timestamp=t)))
                continue
            else:
                out.append(format_candump(Frame(rnd.randint(0, 0x7FF), bytes(rnd.randint(0, 8)),
                                                is_extended=False, timestamp=t)))
                continue
            out.append(format_candump(Frame(arb, data, timestamp=t)))
            if len(out) >= write_every:
                fh.write("\n".join(out) + "\n")
                out.clear()
        if out:
            fh.write("\n".join(out) + "\n")


REPEAT = 1


def timed(cmd, stdin_path=None) -> float:
    """Best wall time of REPEAT runs (the machine may be shared)."""
    best = float("inf")
    for _ in range(REPEAT):
        t = time.perf_counter()
        with open(os.devnull, "w") as null, open(stdin_path or os.devnull) as inp:
            subprocess.run(cmd, stdin=inp, stdout=null, check=True, cwd=ROOT,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
        best = min(best, time.perf_counter() - t)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--keep", metavar="PATH", help="write the log here and keep it")
    ap.add_argument("--no-cantools", action="store_true")
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs of each subprocess measurement, best taken (default 1)")
    a = ap.parse_args(argv)
    global REPEAT
    REPEAT = max(1, a.repeat)
    py = sys.executable
    tmp = None
    if a.keep:
        path = a.keep
    else:
        tmp = tempfile.NamedTemporaryFile(suffix=".log", delete=False)
        tmp.close()
        path = tmp.name
    try:
        t = time.perf_counter()
        generate(path, a.frames)
        size = os.path.getsize(path)
        print(f"log: {a.frames} frames, {size / 1e6:.1f} MB, generated in "
              f"{time.perf_counter() - t:.1f} s ({path})")
        from chainfold.replay import scan
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t = time.perf_counter()
        summ, _, _ = scan(path)
        dt = time.perf_counter() - t
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        assert summ.frames == a.frames, summ.frames
        print(f"replay --summary (in-process): {a.frames / dt:,.0f} frames/s ({dt:.2f} s), "
              f"peak RSS +{(rss1 - rss0) / 1024:.1f} MB; ours {summ.per_kind['msg']}, "
              f"error {summ.error_frames}, not ours {summ.per_kind['foreign']}, "
              f"load mean {100 * summ.load_mean():.1f} %")
        cmd = [py, "-m", "chainfold.cli", "replay", path]
        d_text = timed(cmd)
        print(f"chainfold replay LOG (text, subprocess): {a.frames / d_text:,.0f} frames/s "
              f"({d_text:.2f} s)")
        d_json = timed([*cmd, "--json"])
        print(f"chainfold replay LOG --json (subprocess): {a.frames / d_json:,.0f} frames/s "
              f"({d_json:.2f} s)")
        if not a.no_cantools:
            cantools = str(Path(py).with_name("cantools"))
            if not os.path.exists(cantools):
                cantools = "cantools"
            d_ct = timed([cantools, "decode", "--single-line", "-m", "0x1FF00000",
                          str(ROOT / "bus" / "protocol.dbc")], stdin_path=path)
            print(f"cantools decode (subprocess): {a.frames / d_ct:,.0f} frames/s "
                  f"({d_ct:.2f} s)")
            print(f"ratio replay/cantools: text {d_ct / d_text:.1f}x, json "
                  f"{d_ct / d_json:.1f}x, summary-only {d_ct / dt:.1f}x")
    finally:
        if tmp is not None:
            os.unlink(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())

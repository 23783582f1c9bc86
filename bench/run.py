"""Benchmark of whole simulated folds: fleet + world + host + log on the simulated bus, 1 Mbit/s.

    python bench/run.py                          # strips: 10^3, 10^4, 10^5 links, fault-free
                                                 # and under 10 % loss; online 10^3, 10^4
    python bench/run.py --sizes 1000 10000 --modes clean loss
    python bench/run.py --shape disc             # planner plans of the disc, l chosen per size
    python bench/run.py --online-sizes 1000 --json bench.json
    python bench/run.py --sizes 100 1000 10000 --segmented   # and flat against segmented

Every row is one fold in a fresh process (so that its peak RSS is its own): one firmware
emulator per link, the world with its collision checks, the host and a candump log (in a
temporary directory, deleted after the row, unless ``--log-dir``). Modes: ``clean``
(fault-free), ``loss`` (``--loss-spec``, 10 % of frames lost by default), ``online`` (a disc
folded online, ``chainfold run --online``).

Per row: wall and CPU seconds of the fold (the plan's construction excluded, building the fleet
included), links per wall second and per CPU second, the seconds the fold was runnable but
waited for a core (``wait s``: the machine's load) and the seconds it was blocked (``blocked``:
sleeping, I/O, page faults; wall = CPU + wait + blocked, from /proc/self/schedstat), peak RSS
of the process, memory per
emulated link (the growth of RSS from before the simulation to the moment the host starts, over
the chain's links: firmware, shell, simulated hardware, the world's share, bus port and index,
the host's expectation), frames per link, the busiest 100 ms of bus load, sim time against the
actuation bound. Then the cost exponent of each mode between its sizes (log wall ratio over log
links ratio), loss against fault-free wall time at each size, the targets and what missed them.
Wall figures depend on what else the machine runs: the load average is printed with them.
Exit status 1 when a fold failed or did not fold; a missed target is printed, not an error.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

TARGETS = {"frames_per_link": 1.5, "time_ratio": 1.05, "load": 0.30, "exponent": 1.05,
           "links_per_s_10k": 5000.0, "wall_100k": 60.0, "rss_100k_mb": 1000.0,
           "loss_ratio": 2.0}
DEFAULT_SIZES = [1000, 10000, 100000]
DEFAULT_ONLINE = [1000, 10000]
LOSS_SPEC = "loss=0.1"


def shape_plan(shape: str, n: int):
    """A planner plan of ``shape`` with about ``n`` links (l scaled from a calibration plan)."""
    from chainfold.cmd_run import build_plan, load_region
    from host_planner.planner import default_link_length
    poly = load_region(shape)
    l0 = default_link_length(poly)[0]
    plan, _ = build_plan(shape, l0)
    for _ in range(3):
        if abs(plan.n_links - n) <= 0.15 * n:
            break
        l0 *= math.sqrt(plan.n_links / n)
        plan, _ = build_plan(shape, l0)
    return plan, poly


def rss_bytes() -> int:
    """Resident set size of this process now."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def peak_rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def sched_seconds() -> tuple[float, float] | None:
    """(seconds on a CPU, seconds runnable but waiting for one) of this process so far, from
    the kernel's scheduler statistics (None where /proc/self/schedstat does not exist). Wall
    time minus both is what the process spent blocked: sleeping, or waiting on I/O or page
    faults."""
    try:
        with open("/proc/self/schedstat") as f:
            on_cpu, waiting = f.read().split()[:2]
    except (OSError, ValueError):
        return None
    return int(on_cpu) / 1e9, int(waiting) / 1e9


# -- one row, in its own process -------------------------------------------------------------
def _online_case(n: int):
    """A disc whose online fold takes about ``n`` links: (polygon, l, chain links)."""
    from shapely.geometry import Point

    from chainfold.sim.online import offline_from_placement, operator_base
    poly = Point(0, 0).buffer(3.0, 128)
    l = math.sqrt(poly.area * 3.2 / (0.866 * n))
    for _ in range(3):
        _, off = offline_from_placement(poly, operator_base(poly, l), l)
        got = len(off.chain) - 1
        if abs(got - n) <= 0.1 * n:
            break
        l *= math.sqrt(got / n)
    return poly, l, int(got * 1.1) + 20


def child(spec: dict) -> dict:
    """Run one fold as ``spec`` says; the row's figures."""
    import gc
    import tempfile

    mode, n = spec["mode"], spec["links"]
    tmp = None if spec.get("log_dir") else tempfile.TemporaryDirectory()
    log = os.path.join(spec.get("log_dir") or tmp.name, f"{mode}-{n}.log")
    if mode == "online":
        from chainfold.sim.online import operator_base, simulate_online
        poly, l, chain = _online_case(n)
        name = f"disc l={l:.3g}"
    else:
        from chainfold.sim import simulate
        from chainfold.sim.plans import strip_of_links
        if spec.get("shape"):
            plan, target = shape_plan(spec["shape"], n)
            name = f"{spec['shape']} l={plan.link_length:.3g}"
        else:
            plan, target = strip_of_links(n), None
            name = "strip"
    gc.collect()
    mem: dict = {"rss0": rss_bytes()}

    def setup(ctx):
        mem["rss1"] = rss_bytes()
        mem["chain"] = len(ctx.fleet)

    faults = spec.get("faults") if mode == "loss" else None
    s0 = sched_seconds()
    t, c = time.perf_counter(), time.process_time()
    if mode == "online":
        r = simulate_online(poly, operator_base(poly, l), l, links=chain, seed=spec["seed"],
                            log=log, setup=setup)
        bound = r["actuation_bound_s"]
    else:
        r = simulate(plan, seed=spec["seed"], target=target, faults=faults, log=log,
                     setup=setup)
        bound = r["actuation_bound_s"]
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    s1 = sched_seconds()
    # where wall time that is not CPU time went: waiting for a core (the machine's load), or
    # blocked (sleeping, I/O, page faults: ours)
    wait = s1[1] - s0[1] if s0 and s1 else float("nan")
    blocked = wall - (s1[0] - s0[0]) - wait if s0 and s1 else float("nan")
    if tmp is not None:
        tmp.cleanup()
    return {"mode": mode, "plan": name, "links": r["links"], "chain": mem["chain"],
            "ok": bool(r["ok"]), "reason": r["reason"], "wall_s": wall, "cpu_s": cpu,
            "wait_s": wait, "blocked_s": blocked,
            "links_per_s": r["links"] / wall, "rss_peak_mb": peak_rss_bytes() / 1e6,
            "per_link_kb": (mem["rss1"] - mem["rss0"]) / mem["chain"] / 1e3,
            "frames": r["frames"], "frames_per_link": r["frames_per_link"],
            "load_max": r["bus_load_max"], "sim_s": r["sim_time_s"], "bound_s": bound,
            "ratio": r["sim_time_s"] / bound if bound else float("nan")}


def run_row(spec: dict) -> dict:
    p = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", json.dumps(spec)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        err = (p.stderr.strip().splitlines() or ["no output"])[-1]
        return {"mode": spec["mode"], "plan": "-", "links": spec["links"], "error": err}
    return json.loads(p.stdout.strip().splitlines()[-1])


# -- the table -------------------------------------------------------------------------------
HDR = (f"{'mode':>6} {'plan':>12} {'links':>7} {'ok':>3} {'wall s':>7} {'cpu s':>7} "
       f"{'links/s':>8} {'/cpu s':>7} {'wait s':>7} {'blocked':>7} {'RSS MB':>7} "
       f"{'KB/link':>7} {'fr/link':>7} {'load max':>8} "
       f"{'sim/bound':>9}")


def row_text(r: dict) -> str:
    if "error" in r:
        return f"{r['mode']:>6} {r['plan']:>12} {r['links']:>7}  failed: {r['error']}"
    return (f"{r['mode']:>6} {r['plan']:>12} {r['links']:>7} {'yes' if r['ok'] else 'NO':>3} "
            f"{r['wall_s']:>7.2f} {r['cpu_s']:>7.2f} {r['links_per_s']:>8.0f} "
            f"{r['links'] / r['cpu_s']:>7.0f} {r.get('wait_s', math.nan):>7.2f} "
            f"{r.get('blocked_s', math.nan):>7.2f} "
            f"{r['rss_peak_mb']:>7.0f} {r['per_link_kb']:>7.1f} {r['frames_per_link']:>7.3f} "
            f"{100 * r['load_max']:>7.1f}% {r['ratio']:>9.5f}")


def exponent(rows: list[dict], key: str = "wall_s") -> float | None:
    """Cost exponent between the smallest and the largest row (None with fewer than two)."""
    ok = sorted((r for r in rows if "error" not in r), key=lambda r: r["links"])
    if len(ok) < 2 or ok[0]["links"] == ok[-1]["links"]:
        return None
    a, b = ok[0], ok[-1]
    return math.log(b[key] / a[key]) / math.log(b["links"] / a["links"])


def summary(rows: list[dict]) -> tuple[list[str], list[str]]:
    """Lines of figures across rows, and the targets missed."""
    lines, misses = [], []
    by_mode: dict[str, list[dict]] = {}
    for r in rows:
        by_mode.setdefault(r["mode"], []).append(r)
    for mode, rs in by_mode.items():
        e, ec = exponent(rs), exponent(rs, "cpu_s")
        if e is not None:
            ns = sorted(r["links"] for r in rs if "error" not in r)
            lines.append(f"exponent {mode}: wall {e:.3f}, cpu {ec:.3f} "
                         f"({ns[0]} -> {ns[-1]} links)")
            if e > TARGETS["exponent"]:
                misses.append(f"{mode}: exponent {e:.3f}")
    clean = {r["links"]: r for r in by_mode.get("clean", []) if "error" not in r}
    for r in by_mode.get("loss", []):
        c = clean.get(r.get("links"))
        if c is not None and "error" not in r:
            q = r["wall_s"] / c["wall_s"]
            lines.append(f"loss / clean wall at {r['links']} links: {q:.2f}x "
                         f"(cpu {r['cpu_s'] / c['cpu_s']:.2f}x)")
            if q > TARGETS["loss_ratio"]:
                misses.append(f"{r['links']} links: loss {q:.2f}x the fault-free wall time")
    def measured(lo: int, hi: int) -> bool:
        return any(r["mode"] == "clean" and "error" not in r and lo <= r["links"] <= hi
                   for r in rows)
    if not measured(9000, 11000):
        lines.append("not measured: links/s at 10^4 links (no clean row of 9,000..11,000 links)")
    if not measured(90000, 110000):
        lines.append("not measured: 10^5 links' wall and RSS (no clean row of 90,000..110,000)")
    for r in rows:
        tag = f"{r['mode']} {r['links']} links"
        if "error" in r:
            misses.append(f"{tag}: {r['error']}")
            continue
        if not r["ok"]:
            misses.append(f"{tag}: did not fold ({r['reason']})")
        if r["mode"] == "clean" and r["frames_per_link"] > TARGETS["frames_per_link"]:
            misses.append(f"{tag}: {r['frames_per_link']:.3f} frames/link")
        if r["mode"] == "clean" and r["ratio"] > TARGETS["time_ratio"]:
            misses.append(f"{tag}: sim/bound {r['ratio']:.4f}")
        if r["load_max"] >= TARGETS["load"]:
            misses.append(f"{tag}: load max {100 * r['load_max']:.1f} %")
        if 9000 <= r["links"] <= 11000 and r["mode"] == "clean" and \
                r["links_per_s"] < TARGETS["links_per_s_10k"]:
            misses.append(f"{tag}: {r['links_per_s']:.0f} links/s")
        if r["links"] >= 90000 and r["mode"] == "clean":
            if r["wall_s"] > TARGETS["wall_100k"]:
                misses.append(f"{tag}: {r['wall_s']:.1f} s wall")
            if r["rss_peak_mb"] > TARGETS["rss_100k_mb"]:
                misses.append(f"{tag}: {r['rss_peak_mb']:.0f} MB peak RSS")
    return lines, misses


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=DEFAULT_SIZES,
                    help="links of the offline folds (clean and loss)")
    ap.add_argument("--online-sizes", type=int, nargs="*", default=DEFAULT_ONLINE)
    ap.add_argument("--modes", nargs="+", default=["clean", "loss", "online"],
                    choices=["clean", "loss", "online"])
    ap.add_argument("--loss-spec", default=LOSS_SPEC, help="the fault spec of the loss rows")
    ap.add_argument("--shape", default=None, help="plan this shape (e.g. disc) instead of strips")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--log-dir", default=None, help="keep each row's candump log here")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument("--segmented", type=int, nargs="*", metavar="NODES", default=None,
                    help="then each size flat and on segments of NODES (default 32): load "
                         "per segment, host to far end latency (bench/network_rows.py)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    from bench.environment import describe
    print(describe())
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"{os.cpu_count()} cores")
    specs = []
    for mode in args.modes:
        for n in (args.online_sizes if mode == "online" else args.sizes):
            specs.append({"mode": mode, "links": n, "seed": args.seed, "shape": args.shape,
                          "faults": args.loss_spec, "log_dir": args.log_dir})
    print(HDR)
    print("-" * len(HDR))
    rows = []
    for spec in specs:
        r = run_row(spec)
        rows.append(r)
        print(row_text(r), flush=True)
    lines, misses = summary(rows)
    for ln in lines:
        print(ln)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("targets: exponent <= 1.05; >= 5,000 links/s at 10^4 links; 10^5 links <= 60 s wall "
          "and <= 1 GB RSS; loss <= 2x fault-free wall; <= 1.5 frames/link; sim/bound <= 1.05; "
          "bus load < 30 %")
    print("all targets met" if not misses else "MISSED: " + "; ".join(misses))
    if args.segmented is not None:
        from network_rows import print_rows, run_rows
        print()
        print_rows(run_rows(args.sizes, args.segmented or [32], args.seed))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    # a missed figure is printed, not an error (it depends on the machine); a fold that
    # failed or did not fold is
    broken = [r for r in rows if "error" in r or not r["ok"]]
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())

"""The segmented rows of bench/run.py: the same fold on one flat bus and on segments.

    python bench/network_rows.py                       # strips of 10^2, 10^3, 10^4 links
    python bench/network_rows.py --sizes 100 1000 --segment-size 32 110 --json net.json

For each size, one fold on the flat bus and, per segment size (32 nodes by default, what
ISO 11898-2 transceivers guarantee; docs/segments.md), one with the gateways forwarding every
report and one forwarding summaries (``--summary``): frames the chain sent and frames on all
wires (the gateways' copies), wall and CPU time, simulated time and its growth over the flat
bus, bus load of the flat bus / of each segment (the mean over segments of their mean load,
the busiest segment's mean and its busiest 100 ms window), and the end-to-end latency from the
end of a host broadcast on segment 0 to the end of its copy on the last segment, and back.

Cost: every report crosses every segment between its link and the host, so a segmented fold
puts about N^2 / (2 S) frames on the wires for N links on segments of S nodes (10^4 links,
S = 32: 1.6 million; 10^5: 1.6 x 10^8); with summaries about N^2 / (2 S^2), plus the plan's
N / 20 chunks on each of the N / S segments.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from bus.gateway import GatewayConfig
from bus.network import DEFAULT_SEGMENT_SIZE, Layout
from chainfold.sim import public_report, simulate
from chainfold.sim.plans import strip_of_links

__all__ = ["network_row", "print_rows"]


def network_row(plan, segment_size: int, seed: int = 0, target=None,
                summary: bool = False) -> dict:
    """One fold of ``plan`` on segments of ``segment_size`` nodes (0: the flat bus); with
    ``summary`` the gateways forward summaries (each segment's last link's FOLD_DONE)."""
    layout = Layout(plan.n_links, segment_size) if segment_size else None
    t, c = time.perf_counter(), time.process_time()
    r = public_report(simulate(plan, seed=seed, target=target, layout=layout,
                               gateway=GatewayConfig(summary=summary)))
    wall = time.perf_counter() - t
    cpu = time.process_time() - c
    net = r.get("network") or {}
    segs = net.get("per_segment") or []
    row = {"links": r["links"], "segment_size": segment_size, "summary": bool(
               summary and segment_size), "ok": bool(r["ok"]),
           "segments": max(1, len(segs)), "frames": r["frames"],
           "wire_frames": net.get("wire_frames", r["frames"]), "wall_s": wall, "cpu_s": cpu,
           "sim_s": r["sim_time_s"], "load_mean": r["bus_load_mean"],
           "load_max": r["bus_load_max"], "busiest": None, "host_to_far_end": None,
           "far_end_to_host": None}
    if segs:
        busy = max(segs, key=lambda s: (s["load_max"], -s["segment"]))
        row["busiest"] = {"segment": busy["segment"], "load_mean": busy["load_mean"],
                          "load_max": busy["load_max"]}
        row["load_mean"] = sum(s["load_mean"] for s in segs) / len(segs)
        row["load_max"] = busy["load_max"]
        lat = net.get("latency") or {}
        row["host_to_far_end"] = lat.get("host_to_far_end")
        row["far_end_to_host"] = lat.get("far_end_to_host")
    return row


def _ms(d) -> str:
    if not d or not d.get("frames"):
        return f"{'-':>15}"
    return f"{1e3 * d['mean_s']:>7.2f}/{1e3 * d['max_s']:<7.2f}"


def print_rows(rows: list[dict]) -> None:
    """The table: one line per fold, the flat one first at each size."""
    hdr = (f"{'links':>6} {'network':>10} {'ok':>3} {'frames':>7} {'on wires':>9} "
           f"{'wall s':>7} {'cpu s':>7} {'sim s':>9} {'+sim ms':>8} {'load mean':>9} "
           f"{'busiest':>7} {'its mean':>8} {'its max':>7} {'host->far ms':>15} "
           f"{'far->host ms':>15}")
    print(hdr)
    print("-" * len(hdr))
    flat_sim: dict[int, float] = {}
    for r in rows:
        if r["segment_size"] == 0:
            flat_sim[r["links"]] = r["sim_s"]
        net = "flat" if r["segment_size"] == 0 else \
            f"{r['segments']}x{r['segment_size']}{' sum' if r.get('summary') else ''}"
        extra = r["sim_s"] - flat_sim[r["links"]] if r["links"] in flat_sim else float("nan")
        b = r["busiest"]
        its = "" if b is None else f"{100 * b['load_mean']:.3f}%"
        print(f"{r['links']:>6} {net:>10} {'yes' if r['ok'] else 'NO':>3} {r['frames']:>7} "
              f"{r['wire_frames']:>9} {r['wall_s']:>7.2f} {r.get('cpu_s', float('nan')):>7.2f} "
              f"{r['sim_s']:>9.2f} "
              f"{1e3 * extra:>8.1f} {100 * r['load_mean']:>8.3f}% "
              f"{'-' if b is None else 'can' + str(b['segment']):>7} "
              f"{its:>8} "
              f"{100 * r['load_max']:>6.1f}% {_ms(r['host_to_far_end'])} "
              f"{_ms(r['far_end_to_host'])}", flush=True)
    print("mean/max ms; load mean: the flat bus's, or the mean over segments of their means; "
          "its max: the busiest 100 ms window of the busiest segment; sum: the gateways "
          "forward summaries")


def run_rows(sizes, segment_sizes, seed: int = 0, summary: str = "no",
             flat: bool = True) -> list[dict]:
    """Per size: the flat bus (``flat``), then each segment size with every report forwarded
    (``summary`` "no" or "both") and with summaries ("yes" or "both")."""
    modes = {"no": [False], "yes": [True], "both": [False, True]}[summary]
    rows = []
    for n in sizes:
        plan = strip_of_links(n)
        if flat:
            rows.append(network_row(plan, 0, seed))
        for s in segment_sizes:
            for m in modes:
                rows.append(network_row(plan, s, seed, summary=m))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--segment-size", type=int, nargs="+", default=[DEFAULT_SEGMENT_SIZE])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--summary", choices=("no", "yes", "both"), default="both",
                    help="segmented rows with every report forwarded (no), with the gateways "
                         "forwarding summaries (yes), or both (default)")
    ap.add_argument("--no-flat", action="store_true", help="no flat row (the sizes where "
                                                            "it was run before)")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    args = ap.parse_args(argv)
    rows = run_rows(args.sizes, args.segment_size, args.seed, args.summary,
                    flat=not args.no_flat)
    print_rows(rows)
    flat = {r["links"]: r["frames"] for r in rows if r["segment_size"] == 0}
    same = all(r["ok"] for r in rows) and all(
        r["frames"] == flat[r["links"]] for r in rows if r["links"] in flat)
    print("every fold folded, the chain sent the same frames on segments as on one bus"
          if same else
          "MISSED: a fold failed, or the segments changed the frames sent")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())

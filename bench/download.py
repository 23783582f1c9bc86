"""The plan download under loss, phase by phase: where a lossy fold's extra time goes.

    python bench/download.py                          # 10,001-link strip, loss=0.1, seeds 0-7
    python bench/download.py --links 2001 --seeds 0 1 2 --faults loss=0.1,dup=0.05
    python bench/download.py --rounds                 # and every repair round of each run

Every run is one fold in a fresh process, fault-free first then under ``--faults`` (the loss
row of ``bench/run.py`` by default). Per run: the CPU seconds and the simulated seconds of
each phase (enumerate: from the host's start to PLAN_BEGIN; download: PLAN_BEGIN to the
tail's plan-ready, its repair rounds included; fold: to the end), the frames on the wire in
each, and the download's repair rounds: how many, started by nacks or by the plan timeout,
the chunks each resent, the host's plan nacks. Then loss against fault-free CPU per run.
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

LOSS_SPEC = "loss=0.1"
PHASES = ("enumerate", "download", "fold")


def child(spec: dict) -> dict:
    """One fold as ``spec`` says: its figures by phase and its repair rounds."""
    from chainfold.sim import simulate
    from chainfold.sim.plans import strip_of_links

    plan = strip_of_links(spec["links"])
    marks: list = []          # (phase that starts, cpu, sim, frames)
    rounds: list = []         # (sim time, why, chunks resent, nacks so far)
    ctx_box: dict = {}

    def mark(name: str) -> None:
        ctx = ctx_box["ctx"]
        marks.append((name, time.process_time(), ctx.loop.time(), ctx.bus.stats.frames))

    def setup(ctx):
        ctx_box["ctx"] = ctx
        host = ctx.host
        mark("enumerate")
        begin_download, begin_fold, resend = (host._begin_download, host._begin_fold,
                                              host._resend)

        def _begin_download(out):
            mark("download")
            begin_download(out)

        def _begin_fold(out):
            mark("fold")
            begin_fold(out)

        def _resend(out):
            c = host.counters
            before = c.get("chunk_resends", 0)
            why = "nacks" if host._gathering else "timeout"
            resend(out)
            rounds.append((round(ctx.loop.time() - marks[0][2], 4), why,
                           c.get("chunk_resends", 0) - before, c.get("plan_nacks", 0)))

        host._begin_download, host._begin_fold, host._resend = (_begin_download, _begin_fold,
                                                                _resend)

    from host_planner.host.core import HostConfig
    cfg = HostConfig(**spec.get("host", {}))
    r = simulate(plan, seed=spec["seed"], faults=spec.get("faults"), setup=setup, config=cfg)
    ctx = ctx_box["ctx"]
    marks.append(("end", time.process_time(), ctx.loop.time(), ctx.bus.stats.frames))
    phases = {}
    for (name, c0, t0, f0), (_, c1, t1, f1) in itertools.pairwise(marks):
        phases[name] = {"cpu_s": c1 - c0, "sim_s": t1 - t0, "frames": f1 - f0}
    hc = r["host"]["counters"]
    return {"seed": spec["seed"], "faults": spec.get("faults"), "ok": bool(r["ok"]),
            "links": r["links"], "phases": phases, "rounds": rounds,
            "cpu_s": marks[-1][1] - marks[0][1], "sim_s": r["sim_time_s"],
            "plan_nacks": hc.get("plan_nacks", 0), "chunk_resends": hc.get("chunk_resends", 0),
            "plan_timeouts": hc.get("plan_timeouts", 0),
            "enum_retries": hc.get("enum_retries", 0)}


def run(spec: dict) -> dict:
    p = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", json.dumps(spec)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        err = (p.stderr.strip().splitlines() or ["no output"])[-1]
        raise SystemExit(f"seed {spec['seed']}: the fold failed: {err}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def line(r: dict) -> str:
    ph = r["phases"]
    cells = " ".join(f"{ph[p]['cpu_s']:6.2f} {ph[p]['sim_s']:6.3f} {ph[p]['frames']:7d}"
                     if p in ph else f"{'-':>6} {'-':>6} {'-':>7}" for p in PHASES)
    kind = "loss" if r["faults"] else "clean"
    return (f"{r['seed']:>4} {kind:>5} {'yes' if r['ok'] else 'NO':>3} {r['cpu_s']:6.2f} "
            f"{cells} {len(r['rounds']):>6} {r['plan_nacks']:>5} {r['chunk_resends']:>7} "
            f"{r['plan_timeouts']:>4}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10001, help="links of the strip")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(8)))
    ap.add_argument("--faults", default=LOSS_SPEC, help="the fault spec of the lossy runs")
    ap.add_argument("--rounds", action="store_true", help="print every repair round")
    ap.add_argument("--loss-only", action="store_true", help="no fault-free runs")
    ap.add_argument("--host", nargs="*", default=[], metavar="FIELD=INT",
                    help="HostConfig fields of every run (e.g. resend_copies=2)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(json.loads(a.child))))
        return 0
    if a.links < 2:
        ap.error("--links must be at least 2")
    from dataclasses import fields

    from host_planner.host.core import HostConfig
    names = {f.name for f in fields(HostConfig)}
    host = {}
    for kv in a.host:
        k, _, v = kv.partition("=")
        try:
            host[k] = float(v) if "." in v else int(v)
        except ValueError:
            ap.error(f"--host {kv!r}: not FIELD=NUMBER")
        if k not in names:
            ap.error(f"--host {kv!r}: HostConfig has no field {k!r}")
    print(f"{a.links}-link strip, faults {a.faults!r}; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'seed':>4} {'mode':>5} {'ok':>3} {'cpu s':>6} "
          + " ".join(f"{p[:4] + ' c':>6} {'sim s':>6} {'frames':>7}" for p in PHASES)
          + f" {'rounds':>6} {'nacks':>5} {'resent':>7} {'tmo':>4}")
    ratios = []
    for seed in a.seeds:
        clean = None
        if not a.loss_only:
            clean = run({"links": a.links, "seed": seed, "host": host})
            print(line(clean), flush=True)
        loss = run({"links": a.links, "seed": seed, "faults": a.faults, "host": host})
        print(line(loss), flush=True)
        if a.rounds:
            for t, why, n, nacks in loss["rounds"]:
                print(f"{'':>10} round at {t:.4f} s ({why}): {n} chunks resent, "
                      f"{nacks} nacks so far")
        if clean is not None:
            ratios.append(loss["cpu_s"] / clean["cpu_s"])
        if not (loss["ok"] and (clean is None or clean["ok"])):
            print(f"seed {seed}: a fold failed")
            return 1
    if ratios:
        print("loss / clean cpu: " + ", ".join(f"{q:.2f}x" for q in ratios)
              + f" (max {max(ratios):.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Fault campaign (issue 8): hundreds of seeded simulated folds of small plans under fault mixes.

    python bench/faults.py                      # 8 plans x 17 mixes x 4 seeds = 544 runs
    python bench/faults.py --seeds 2 --jobs 2   # fewer, on 2 processes
    python bench/faults.py --json faults.json   # every run's classification and figures
    python bench/faults.py --fuzz 10000         # then the bad-frame fuzz tests with 10^4 examples

Every run is classified (the guarantee of docs/security.md and tests/test_faults_guarantee.py):

* **correct**: the host's outcome is ``folded``, ``ok`` is true and the world's joint positions
  equal the plan's (within 2 % of a link);
* **halted**: ``halted``, ``ok`` false, no link moving at the end, a reason; ``named``: the
  culprit is the link a hardware event was injected into (stuck, latch_fail);
* **wrong**: anything else -- a structure other than the plan's with ``ok``, ``folded`` on a
  world that differs, or links still moving after a halt. Must be 0 (exit status 1 otherwise).

Extra frames and extra simulated time are against the fault-free run of the same plan (completed
runs only). Plans: planner plans of built-in shapes at a coarse link length, random blobs, and
strips (50..250 links). Hardware mixes pick the link (and a latching link for latch_fail) from
the seed.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import time
from collections import Counter, defaultdict
from multiprocessing import Pool

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

from chainfold.sim import simulate  # noqa: E402
from chainfold.sim.outcome import classify  # noqa: E402

# name -> how to make it (kept small: every worker builds its own, plans are cached)
PLANS = {
    "strip49": ("strip", 12),
    "strip101": ("strip", 25),
    "disc l=4": ("shape", "disc", 4.0),
    "disc l=3.5": ("shape", "disc", 3.5),
    "default l=3": ("shape", "default", 3.0),
    "ell l=4": ("shape", "ell", 4.0),
    "blob0 l=0.3": ("blob", 0, 0.3),
    "blob1 l=0.3": ("blob", 1, 0.3),
}

# (name, spec template, kind): {p} loss, {k} a random link, {kc} a latching link,
# {t} a random time in the fold, {d} a random short duration
MIXES = [
    ("none", "", "frame"),
    ("loss 5%", "loss=0.05", "frame"),
    ("loss 10%", "loss=0.1", "frame"),
    ("loss 20%", "loss=0.2", "frame"),
    ("loss 30%", "loss=0.3", "frame"),
    ("rxloss 30%", "rxloss=0.3", "frame"),
    ("bursts", "burst=0.06:4", "frame"),
    ("dup+reorder", "loss=0.1,dup=0.1,reorder=0.1:3", "frame"),
    ("delay+jitter", "loss=0.2,delay=2ms:3ms,jitter=2ms", "frame"),
    ("corrupt", "corrupt=0.2,corrupt=0.1:retx", "frame"),
    ("per message", "loss=0.3/fn=FOLD_DONE|ACK|STATUS,rxloss=0.3/fn=PLAN_CHUNK|PLAN_END|NMT",
     "frame"),
    ("everything", "loss=0.1,rxloss=0.1,dup=0.05,reorder=0.05:2,delay=1ms:2ms:0.3,"
                   "corrupt=0.05,burst=0.02:3", "frame"),
    ("reboots", "loss=0.1,node={k}:reboot@FOLD_DONE:{k1}+{d},node={k2}:reboot@{t}", "reboot"),
    ("cut-offs", "loss=0.1,node={k}:cut@FOLD_DONE:{k1}+{d},node={k2}:busoff@{t}+0.3", "cut"),
    ("stuck", "loss=0.1,dup=0.02,node={k}:stuck@FOLD_DONE:{k1}", "hardware"),
    ("latch_fail", "loss=0.1,reorder=0.02,node={kc}:latch_fail", "hardware"),
    ("sensor_lie", "loss=0.1,node={k}:sensor_lie", "frame"),
    # a rogue port forging FOLD_DONE / FOLD_CMD / PLAN_CHUNK / ESTOP / STATUS / junk frames
    # during the fold (docs/security.md); "plan checks": the host's check of host frames it did
    # not send switched off, so that the links' own-ID reports and the plan checks must do it
    ("rogue", "loss=0.05", "rogue"),
    ("rogue, plan checks", "loss=0.05", "rogue2"),
]

_cache: dict = {}


def _blob(i: int):
    from shapely.geometry import Polygon
    rng = random.Random(i + 1)
    pts = [((1 + 0.3 * rng.random()) * math.cos(a), (1 + 0.3 * rng.random()) * math.sin(a))
           for a in (2 * math.pi * j / 12 for j in range(12))]
    return Polygon(pts).buffer(0.2).buffer(-0.1)


def get_plan(name: str):
    """(plan, region or None, Expectation)"""
    if name in _cache:
        return _cache[name]
    from host_planner.host import Expectation
    spec = PLANS[name]
    region = None
    if spec[0] == "strip":
        from chainfold.sim.plans import strip_plan
        plan = strip_plan(spec[1])
    else:
        from host_planner.planner import plan_shape
        if spec[0] == "shape":
            from chainfold.cmd_run import load_region
            region = load_region(spec[1])
        else:
            region = _blob(spec[1])
        plan = plan_shape(region, spec[2]).plan
    _cache[name] = (plan, region, Expectation.from_plan(plan))
    return _cache[name]


def fault_spec(template: str, plan_name: str, seed: int) -> tuple[str, int]:
    """The mix's spec for this seed, and the link a hardware event targets (0: none)."""
    plan, _region, x = get_plan(plan_name)
    n = plan.n_links
    rng = random.Random(f"{plan_name}/{template}/{seed}")
    k = rng.randint(2, n)
    latching = [i for i, c in enumerate(x.contacts, start=1) if c]
    kc = rng.choice(latching)
    bound = 1.0 * n
    vals = dict(k=k, k1=k - 1, k2=rng.randint(1, n), kc=kc, t=f"{rng.uniform(0.0, bound):.3f}",
                d=f"{rng.choice([0.05, 0.2, 0.5, 1.5]):.2f}")
    spec = template.format(**vals)
    target = kc if "{kc}" in template else k
    return spec, target


def rogue_setup(plan_name: str, seed: int):
    """A setup hook: a rogue port sends 1..8 forged frames when a random link's FOLD_DONE
    goes on the wire (plus a random delay)."""
    from bench.rogue import common_frame, send_on_a_fold_done
    from bus.codec import default_codec, plan_frames
    from bus.protocol import Latch
    plan, _region, x = get_plan(plan_name)
    n = plan.n_links
    rng = random.Random(f"rogue/{plan_name}/{seed}")
    C = default_codec()
    frames = []
    for _ in range(rng.randint(1, 8)):
        kind = rng.choice(["FOLD_DONE", "FOLD_CMD", "PLAN_CHUNK", "ESTOP", "STATUS", "junk"])
        k = rng.randint(1, n)
        t = x.node_turn(k)
        if kind == "FOLD_DONE":
            c = x.contacts[k - 1]
            frames.append(C.encode("FOLD_DONE", dict(
                Session=1, Latch=int(Latch.engaged if c else Latch.open), Contact=int(c),
                Boundary=0, Angle=rng.choice([60.0 * t, 0.0, 60.0 * rng.randint(-2, 2)]),
                Turn=t, Seq=0), k))
        elif kind == "FOLD_CMD":
            frames.append(C.encode("FOLD_CMD", dict(Session=rng.choice([1, 1, 2]), Flags=0,
                                                    Seq=rng.randint(0, 255),
                                                    Turn=rng.randint(-2, 2)), k))
        elif kind == "PLAN_CHUNK":
            f = plan_frames([rng.randint(-2, 2) for _ in range(n - 1)], rng.choice([1, 2]))
            f = rng.choice(f[1:-1])
            frames.append((f.arbitration_id, f.data))
        else:  # ESTOP, STATUS, junk
            frames.append(common_frame(C, rng, kind, k, t, n))
    return send_on_a_fold_done(rng, n, frames)


def one(job) -> dict:
    plan_name, mix, seed = job
    _name, template, kind = next(m for m in MIXES if m[0] == mix)
    plan, region, _x = get_plan(plan_name)
    spec, target = fault_spec(template, plan_name, seed)
    kw = {}
    if kind in ("rogue", "rogue2"):
        from host_planner.host import HostConfig
        kw = dict(setup=rogue_setup(plan_name, seed),
                  config=HostConfig(halt_on_foreign_host_frames=kind == "rogue"))
    t0 = time.perf_counter()
    try:
        r = simulate(plan, seed=seed, faults=spec or None, target=region, **kw)
    except Exception as e:  # a crash is a wrong run too
        import traceback
        return {"plan": plan_name, "mix": mix, "seed": seed, "spec": spec, "cls": "wrong",
                "reason": f"crash: {e!r}", "trace": traceback.format_exc()[-1500:]}
    cls = classify(r, plan)
    return {
        "plan": plan_name, "mix": mix, "kind": kind, "seed": seed, "spec": spec, "cls": cls,
        "named": cls == "halted" and kind == "hardware" and r["culprit"] == target,
        "target": target, "culprit": r["culprit"], "reason": r["reason"],
        "frames": r["frames"], "sim_time_s": r["sim_time_s"], "links": plan.n_links,
        "injected": r["faults"]["injected"], "moving_at_end": r["faults"]["moving_at_end"],
        "world_check": r["world_check"][:2], "wall_s": time.perf_counter() - t0,
    }


def table(rows: list[dict], base: dict) -> str:
    by = defaultdict(list)
    for r in rows:
        by[r["mix"]].append(r)
    head = (f"{'mix':<18} {'runs':>5} {'correct':>8} {'halted':>7} {'named':>6} {'wrong':>6} "
            f"{'extra frames':>13} {'extra time':>11} {'(rel)':>7} {'max extra t':>12}")
    lines = [head, "-" * len(head)]

    def line(label, rs):
        c = Counter(r["cls"] for r in rs)
        done = [r for r in rs if r["cls"] == "correct"]
        ef = [(r["frames"] - base[r["plan"]]["frames"]) / base[r["plan"]]["frames"] for r in done]
        et = [r["sim_time_s"] - base[r["plan"]]["sim_time_s"] for r in done]
        er = [(r["sim_time_s"] - base[r["plan"]]["sim_time_s"]) / base[r["plan"]]["sim_time_s"]
              for r in done]
        named = sum(1 for r in rs if r.get("named"))
        hw = any(r.get("kind") == "hardware" for r in rs)
        ef_s = f"{100 * sum(ef) / len(ef):+.1f} %" if ef else "-"
        et_s = f"{sum(et) / len(et):+.2f} s" if et else "-"
        er_s = f"{100 * sum(er) / len(er):+.1f}%" if er else "-"
        mt_s = f"{max(et):+.2f} s" if et else "-"
        lines.append(f"{label:<18} {len(rs):>5} {c['correct']:>8} {c['halted']:>7} "
                     f"{(str(named) if hw else '-'):>6} {c['wrong']:>6} {ef_s:>13} {et_s:>11} "
                     f"{er_s:>7} {mt_s:>12}")
    for m, *_ in MIXES:
        if by.get(m):
            line(m, by[m])
    lines.append("-" * len(head))
    line("all", rows)
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4, help="seeds per plan and mix (default 4)")
    ap.add_argument("--plans", nargs="*", default=list(PLANS), help="plan names")
    ap.add_argument("--mixes", nargs="*", default=[m[0] for m in MIXES], help="mix names")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", metavar="OUT.json", help="write every run here")
    ap.add_argument("--fuzz", type=int, default=0, metavar="N",
                    help="then run tests/test_faults_fuzz.py with FAULT_FUZZ_EXAMPLES=N")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    jobs = [(p, m, s) for p in a.plans for m in a.mixes for s in range(1, a.seeds + 1)]
    base_jobs = [(p, "none", 0) for p in a.plans]
    with Pool(a.jobs) as pool:
        base_rows = pool.map(one, base_jobs)
        rows = pool.map(one, jobs, chunksize=4)
    base = {r["plan"]: r for r in base_rows}
    assert all(r["cls"] == "correct" for r in base_rows), [r["reason"] for r in base_rows]
    print(f"fault campaign: {len(rows)} runs, {len(a.plans)} plans "
          f"({', '.join(p + ' (' + str(base[p]['links']) + ')' for p in a.plans)}), "
          f"{len(a.mixes)} mixes x {a.seeds} seeds\n")
    print(table(rows, base))
    wall = time.perf_counter() - t0
    print(f"\nwall {wall:.1f} s on {a.jobs} processes "
          f"({sum(r.get('wall_s', 0) for r in rows):.1f} s of simulation)")
    unexpected = [r for r in rows if r["cls"] == "halted" and r.get("kind") not in (
        "hardware", "rogue", "rogue2")]
    if unexpected:
        print(f"\nhalts outside the hardware mixes ({len(unexpected)}):")
        for r in unexpected[:12]:
            print(f"  {r['plan']:<12} seed {r['seed']} {r['spec']!r}: {r['reason']}")
    wrong = [r for r in rows if r["cls"] == "wrong"]
    for r in wrong:
        print(f"WRONG {r['plan']} seed {r['seed']} {r['spec']!r}: {r['reason']} "
              f"{r.get('world_check')} moving {r.get('moving_at_end')} {r.get('trace', '')}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"base": base_rows, "runs": rows}, f, indent=1)
    rc = 1 if wrong else 0
    if a.fuzz:
        env = dict(os.environ, FAULT_FUZZ_EXAMPLES=str(a.fuzz))
        t1 = time.perf_counter()
        # firmware and host tests in parallel (two processes)
        procs = [subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                                   os.path.join(ROOT, "tests", "test_faults_fuzz.py"), "-k", k],
                                  env=env, cwd=ROOT) for k in ("firmware", "not firmware")]
        codes = [p.wait() for p in procs]
        ok = all(c == 0 for c in codes)
        print(f"fuzz with {a.fuzz} examples per test: "
              f"{'passed' if ok else 'FAILED'} in {time.perf_counter() - t1:.1f} s")
        rc = rc or (0 if ok else 1)
    return rc


if __name__ == "__main__":
    sys.exit(main())

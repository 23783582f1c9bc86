"""Benchmark of online folds (issues 9, 16, 20): the chain folds a shape only its sensors see.

    python bench/online.py                     # all parts below but faults
    python bench/online.py --part bus          # the bench shapes over the simulated bus
    python bench/online.py --part placement --random 60
    python bench/online.py --part cost
    python bench/online.py --part bound        # the lower bound per shape, and the walk
    python bench/online.py --faults loss=0.05  # the bus part under frame loss

1. **bus**: disc, default, U, ell, crescent folded online over the simulated CAN bus from the
   simulated operator's placement (the shape's lower left), against the offline walk from the
   same placement: links, identical?, extra links, probes per link, probes beyond the free
   link's reach l, fold time (simulated) against the offline fold of that plan on the same
   bus, wall time.  The chain is the hardware's: a spool of a fixed length per shape.
2. **placement**: ``--random`` random smooth blobs (chainfold.holed_shapes.blob) at random
   lattice angles, l = r/4, folded online in process (sensors read the shape) from the
   operator's placement: how many fold, against how many the offline planner folds at its first
   lattice offset (the same angle); links against the offline walk from the same placement.
3. **cost**: online planning cost against the links (the walk and its sensing in process,
   discs of growing size): seconds, microseconds per link, and the exponent.
4. **bound**: per bench shape, in process, the lower bound of docs/online.md (the offline
   links plus the shortest way along the boundary to every neighbour no vertex of the offline
   chain senses, :func:`tail_bound`) next to the online walk's links.
5. **faults** (not in ``all``): the fault campaign's mixes (bench/faults.py) online, on small
   shapes over the simulated bus, classified as there: **correct** (folded, the world as the
   host's chain, the chain of the fault-free run), **other chain** (folded and the world as the
   host's chain, but another chain: a lying sensor changed the answers), **halted** (a clean
   halt: no link moving, a reason; **named**: the culprit is the link a hardware event was put
   in), **wrong** (anything else; must be 0).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from bench.environment import describe
from chainfold.sim.online import offline_from_placement, operator_base, run_online

U = Polygon([(0, 0), (7, 0), (7, 5.03), (5.04, 5.03), (5.04, 2.07), (2.06, 2.07), (2.06, 5.03),
             (0, 5.03)])


def shapes():
    """(name, polygon, l, links of the simulated chain: the hardware's spool)."""
    from chainfold.cmd_run import load_region
    return [("disc r=3", Point(0, 0).buffer(3.0, 64), 0.75, 400),
            ("default", load_region("default"), None, 1200),
            ("U (concave)", U, 0.5, 800),
            ("ell (concave)", load_region("ell"), None, 3000),
            ("crescent (concave)", load_region("crescent"), None, 9000)]


def _l(poly, l):
    if l is not None:
        return l
    from host_planner.planner import default_link_length
    return default_link_length(poly)[0]


def _sense(poly):
    shapely.prepare(poly)
    return lambda x, y: bool(shapely.contains_xy(poly, x, y))


def bus_part(a) -> list[dict]:
    rows = []
    hdr = (f"{'shape':<20} {'ok':>3} {'identical':>9} {'offline':>7} {'online':>7} {'extra':>6} "
           f"{'(%)':>6} {'probes/link':>11} {'>l':>4} {'max':>5} {'time vs off':>11} "
           f"{'wall s':>7}")
    print(hdr)
    print("-" * len(hdr))
    for name, poly, l, links in shapes():
        if a.only and not any(name.startswith(p) for p in a.only):
            continue
        l = _l(poly, l)
        t = time.perf_counter()
        r = run_online(poly, l, links=links, seed=a.seed, faults=a.faults, reach=a.reach,
                       stop=a.stop)
        wall = time.perf_counter() - t
        n_off = r["offline_links"]
        row = {"shape": name, "l": l, "ok": r["ok"], "identical": r["identical_to_offline"],
               "offline_is_prefix": r["offline_is_prefix"], "offline_links": n_off,
               "links": r["links"], "extra_links": r["extra_links"], "probes": r["probes"],
               "probes_per_link": r["probes_per_link"],
               "probe_reach_violations": r["probe_reach_violations"],
               "probe_reach_max": r["probe_reach_max"],
               "fold_time_vs_offline": r["fold_time_vs_offline"], "sim_time_s": r["sim_time_s"],
               "offline_sim_time_s": r.get("offline_sim_time_s"),
               "probe_retries": r["faults"]["probe_retries"], "wall_s": wall,
               "reason": r["reason"]}
        if r["ok"] and r.get("_offline") is not None and r.get("offline_sim_time_s"):
            row["time"] = time_account(r, l)
        rows.append(row)
        vs = row["fold_time_vs_offline"]
        pct = 100.0 * row["extra_links"] / n_off if n_off else float("nan")
        print(f"{name:<20} {'yes' if r['ok'] else 'NO':>3} {row['identical']!s:>9} "
              f"{n_off:>7} {row['links']:>7} {row['extra_links']:>+6} {pct:>5.1f}% "
              f"{row['probes_per_link']:>11.3f} {row['probe_reach_violations']:>4} "
              f"{row['probe_reach_max']:>5.2f} {(f'{vs:.2f}x') if vs else 'n/a':>11} {wall:>7.1f}"
              + ("" if r["ok"] else f"   {r['reason']}"))
        sys.stdout.flush()
    timed = [r for r in rows if "time" in r]
    if timed:
        print("\nwhere the online fold's extra time goes (seconds of simulated time, and in % of "
              "the offline fold's)")
        h2 = (f"{'shape':<20} {'offline s':>9} {'online s':>9} {'tail links':>14} "
              f"{'probe swings':>14} {'in folds':>14} {'reads':>11} {'folds from aim':>15} "
              f"{'waits':>11} "
              f"{'links only':>10}")
        print(h2)
        print("-" * len(h2))
        for r in timed:
            t = r["time"]
            off = t["offline_s"]

            def pc(v, w, off=off):
                return f"{v:>{w - 8}.1f} ({100.0 * v / off:>4.1f}%)"
            print(f"{r['shape']:<20} {off:>9.1f} {t['online_s']:>9.1f} {pc(t['tail_links_s'], 14)} "
                  f"{pc(t['swings_s'], 14)} {pc(t['overlapped_s'], 14)} {pc(t['reads_s'], 11)} "
                  f"{pc(t['fold_from_aim_s'], 15)} {pc(t['waits_s'], 11)} "
                  f"{t['links_only_ratio']:>9.3f}x")
        print("(tail links: the online chain's actuation bound less the offline chain's; probe "
              "swings: each held probe's swing from the last aim; in folds: first swings made "
              "while the fold before moved (pre-swing); reads: the strip's; folds from "
              "aim: a probed link's fold from its last aim less from straight; waits: the rest, "
              "frames and acknowledgements; links only: the ratio if probes were free)")
        print("\nprobes an earlier swing passed over (what BOUNDARY_EVENTs could answer): on the "
              "arc of its commanded station (the strip read one station at a time, as built) / "
              "anywhere in its sector (every station at once: beyond the data sheet)")
        for r in timed:
            t = r["time"]
            print(f"  {r['shape']:<20} {t['probes']:>5} probes: on an earlier arc "
                  f"{t['on_earlier_arc']}, in an earlier sector {t['in_earlier_sector']}")
    return rows


def time_account(r: dict, l: float) -> dict:
    """The online fold's simulated time against the offline fold's, by cause, replayed from
    the run's chain and probe log with the links' data sheet (link_spec)."""
    from host_planner.fold import B
    from host_planner.host.timing import actuation_bound, fold_time
    from host_planner.lattice import direction, turn_code
    from host_planner.online import START, feature_points, station_aims
    from link_spec import LinkParams

    model = LinkParams()
    act = model.actuator
    m, off = r["_offline"]
    on = [tuple(v) for v in r["_chain"]]
    frame = m.frame

    def turns_contacts(chain):
        seen, ts, cs = set(), [], []
        for k in range(1, len(chain)):
            ts.append(0 if k == 1 else turn_code(direction(chain[k - 2], chain[k - 1]),
                                                 direction(chain[k - 1], chain[k])))
            cs.append(tuple(chain[k]) in seen)
            seen.add(tuple(chain[k - 1]))
        return ts, cs

    ts, cs = turns_contacts(on)
    a_on = actuation_bound(ts, cs, model)
    a_off = actuation_bound(*turns_contacts([tuple(v) for v in off.chain]), model)
    held: dict[int, float] = {}
    swings = overlapped = 0.0
    arcs: dict[tuple, list] = {}   # grid cell of a hinge -> [(hinge, from, to, station)]
    on_arc = in_sector = 0
    V = frame.vertices_to_world(np.asarray(on, float))
    for c, j, feature, station, _inside, node in r["_probe_log"]:
        aim = next(a for a in station_aims(frame, on, node - 1, c, j) if a.feature == feature)
        aim_deg = round(aim.aim_deg, 2)
        start = held.get(node, 0.0)
        swing = act.move_time(aim_deg - start)
        swings += swing
        if node not in held and node >= 2:  # swung while link node-1 folded (pre-swing)
            k = node - 1
            overlapped += min(swing, fold_time(ts[k - 1], cs[k - 1], model, held.get(k, 0.0)))
        held[node] = aim_deg
        # would an earlier swing have answered this feature point? (BOUNDARY_EVENTs)
        pt = feature_points(frame, c, j)[feature]
        cell = (int(pt[0] // l), int(pt[1] // l))
        hit_arc = hit_sector = False
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for hinge, a0, a1, st in arcs.get((cell[0] + dx, cell[1] + dy), ()):
                    d = float(np.hypot(*(pt - hinge))) / l
                    ang = math.degrees(math.atan2(pt[1] - hinge[1], pt[0] - hinge[0]))
                    lo, hi = min(a0, a1), max(a0, a1)
                    if lo + (ang - lo) % 360.0 <= hi + 1e-6 and d <= 1.0 + 1e-9:
                        hit_sector = True
                        hit_arc = hit_arc or abs(d - st) < 1e-4
        on_arc += hit_arc
        in_sector += hit_sector
        hinge = V[node - 1]
        prev = V[node - 2] if node >= 2 else 2 * V[0] - frame.vertices_to_world(
            np.asarray([B(START[0], START[1] - 1)], float))[0]
        base_dir = math.degrees(math.atan2(hinge[1] - prev[1], hinge[0] - prev[0]))
        arcs.setdefault((int(hinge[0] // l), int(hinge[1] // l)), []).append(
            (hinge, base_dir + start, base_dir + aim_deg, station))
    from_aim = sum(fold_time(ts[k - 1], cs[k - 1], model, a) -
                   fold_time(ts[k - 1], cs[k - 1], model) for k, a in held.items() if k <= len(ts))
    reads = len(r["_probe_log"]) * model.sensor.read_time_s
    online_s, offline_s = r["sim_time_s"], r["offline_sim_time_s"]
    tail = a_on - a_off
    return {"offline_s": offline_s, "online_s": online_s, "tail_links_s": tail,
            "swings_s": swings, "reads_s": reads, "fold_from_aim_s": from_aim,
            "overlapped_s": -overlapped,
            "waits_s": online_s - offline_s - tail - swings + overlapped - reads - from_aim,
            "links_only_ratio": (offline_s + tail) / offline_s,
            "probes": len(r["_probe_log"]), "on_earlier_arc": on_arc,
            "in_earlier_sector": in_sector}


def placement_part(a) -> dict:
    """Online at the operator's placement vs the offline planner's first offset."""
    from chainfold.holed_shapes import blob
    from host_planner.errors import PlannerError
    from host_planner.online import compare_chains, fold_online
    from host_planner.planner import default_link_length, plan_shape

    rng = np.random.default_rng(a.seed + 20)
    n = online_ok = offline_first = identical = 0
    extra, fails, off_fails = [], [], []
    t0 = time.perf_counter()
    for seed in range(a.random):
        poly = blob(np.random.default_rng(seed), 10.0)
        angle = float(rng.uniform(0.0, 180.0))
        l = default_link_length(poly)[0]
        n += 1
        try:
            res = plan_shape(poly, l, angle)
            offline_first += res.attempt == 0 and not res.turned
            if not (res.attempt == 0 and not res.turned):
                off_fails.append(seed)
        except PlannerError:
            off_fails.append(seed)
        base = operator_base(poly, l, angle - 30.0)
        try:
            got, _log = fold_online(_sense(poly), base.frame(l))
        except PlannerError as e:
            fails.append((seed, angle, str(e).splitlines()[0][:90]))
            continue
        online_ok += 1
        try:
            _m, off = offline_from_placement(poly, base, l)
        except PlannerError:
            continue
        cmp = compare_chains(got.chain, off.chain)
        identical += cmp["identical"]
        extra.append(100.0 * cmp["extra_links"] / (len(off.chain) - 1))
    wall = time.perf_counter() - t0
    print(f"\nplacement: {a.random} random blobs (about 20 across), random lattice angles, "
          f"l = r/4, in process ({wall:.0f} s)")
    print(f"  online at the operator's placement: {online_ok} of {n} fold "
          f"({100.0 * online_ok / n:.1f} %)")
    print(f"  offline planner at its first lattice offset, same angle: {offline_first} of {n} "
          f"({100.0 * offline_first / n:.1f} %)")
    if extra:
        ex = np.array(extra)
        print(f"  links vs the offline walk from the same placement: identical {identical} of "
              f"{len(ex)}, extra median {np.median(ex):.1f} %, max {ex.max():.1f} %, "
              f"within 1 %: {int((ex <= 1.0).sum())}")
    for seed, angle, why in fails:
        print(f"  online failed: blob {seed} at {angle:.1f} deg: {why}")
    return {"n": n, "online_ok": online_ok, "offline_first_offset": offline_first,
            "identical": identical, "extra_pct": extra, "failures": fails,
            "offline_failures": off_fails}


def cost_part(a) -> list[dict]:
    """Online planning cost (walk + in-process sensing) against the links."""
    from host_planner.online import fold_online

    disc = Point(0, 0).buffer(10.0, 256)
    rows = []
    print("\nonline planning cost (the walk and its sensing in process, a disc of radius 10)")
    print(f"{'l':>7} {'links':>8} {'questions':>9} {'seconds':>8} {'us/link':>8}")
    for l in a.cost_l:
        base = operator_base(disc, l)
        t = time.perf_counter()
        got, _log = fold_online(_sense(disc), base.frame(l))
        dt = time.perf_counter() - t
        n = len(got.chain) - 1
        rows.append({"l": l, "links": n, "questions": got.stats["questions"], "s": dt})
        print(f"{l:>7.3f} {n:>8} {got.stats['questions']:>9} {dt:>8.2f} {1e6 * dt / n:>8.1f}")
        sys.stdout.flush()
    if len(rows) >= 2:
        x = np.log([r["links"] for r in rows])
        y = np.log([r["s"] for r in rows])
        k = float(np.polyfit(x, y, 1)[0])
        print(f"  exponent (seconds ~ links^k, {rows[0]['links']}..{rows[-1]['links']} links): "
              f"k = {k:.2f}")
    return rows


def tail_bound(poly, l: float, base) -> dict:
    """The lower bound of docs/online.md ("Identical to the offline plan?") for one shape:
    the offline walk from the placement, the neighbours of its components that are out and
    that no vertex of its chain senses within l (neither end of their short diagonal is on
    it), and the shortest way along the structure's boundary from the chain's end that stands
    on (or lays an apex on) a sensing vertex of each: all ahead (counter-clockwise), all
    behind (clockwise), or some ahead and back then the rest behind, or the other way round;
    in boundary edges.  ``bound_links``: the offline links plus one link an edge (the least
    a climb lays: a hop at a reflex corner passes two edges with its two links);
    ``two_links_an_edge``: plus two an edge (a hop over a straight side).  Along the boundary
    only (a climb that leaves it is not counted), and going back over a climbed layer is
    counted as if it were free to."""
    from host_planner import online_tail as tail
    from host_planner.fold import B, Walk, climb_step, fresh_strip
    from host_planner.sublattice import ShapeMembership

    m = ShapeMembership(poly, base.frame(l))
    hi = m.run_end(0, 0, +1)   # fold.fold_components, keeping the tip and its boundary prev
    w = Walk(m, batch=False)
    fresh_strip(w, 0, 0, hi)
    tip, prev = B(0, hi), B(0, hi - 1)
    while len(w.folded) < m.n_components:
        tip, prev = climb_step(w, tip, prev)
    on_chain = set(map(tuple, w.chain))
    comps = set(w.folded)
    unreach = []
    for c, j in sorted(comps):
        for n in ((c - 1, j), (c + 1, j), (c, j - 1), (c, j + 1)):
            if n in comps or m.contains(*n) or n in unreach:
                continue
            if not (tail.sensing_vertices([n]) & on_chain):
                unreach.append(n)
    lim = 4 * len(w.chain)
    ways = []
    for n in unreach:
        t = tail.sensing_vertices([n])
        ways.append((tail.boundary_steps(w, tip, prev, t, False, lim),
                     tail.boundary_steps(w, tip, prev, t, True, lim)))
    ways = [(a if a is not None else 10 ** 9, b if b is not None else 10 ** 9) for a, b in ways]
    best = 0
    if ways:
        order = sorted(ways)
        best = min(max(a for a, _ in ways), max(b for _, b in ways))
        for k in range(1, len(order)):
            ahead, behind = order[:k], order[k:]
            ma, mb = max(a for a, _ in ahead), max(b for _, b in behind)
            best = min(best, 2 * ma + mb, ma + 2 * mb)
    return {"offline_links": len(w.chain) - 1, "unreachable": unreach, "ways": ways,
            "edges": best, "bound_links": len(w.chain) - 1 + best,
            "two_links_an_edge": len(w.chain) - 1 + 2 * best}


def bound_part(a) -> list[dict]:
    """Per bench shape: the lower bound (tail_bound) next to what the online walk does."""
    from host_planner.online import fold_online

    print("\nthe lower bound per shape (in process, the operator's placement): the offline "
          "links, the neighbours no vertex of the offline chain senses, the shortest way along "
          "the boundary to all of them (edges), the bound (one link an edge), two links an "
          "edge, and the online walk")
    h = (f"{'shape':<20} {'offline':>7} {'unsensed':>8} {'edges':>5} {'bound':>6} {'(%)':>6} "
         f"{'2/edge':>6} {'(%)':>6} {'online':>6} {'(%)':>6} {'over bound':>10}")
    print(h)
    print("-" * len(h))
    rows = []
    for name, poly, l, _links in shapes():
        if a.only and not any(name.startswith(p) for p in a.only):
            continue
        l = _l(poly, l)
        base = operator_base(poly, l)
        b = tail_bound(poly, l, base)
        got, _log = fold_online(_sense(poly), base.frame(l))
        n_on, n_off, n_b = len(got.chain) - 1, b["offline_links"], b["bound_links"]
        n_2 = b["two_links_an_edge"]
        rows.append({"shape": name, **b, "online_links": n_on})
        print(f"{name:<20} {n_off:>7} {len(b['unreachable']):>8} {b['edges']:>5} {n_b:>6} "
              f"{100.0 * (n_b - n_off) / n_off:>5.1f}% {n_2:>6} "
              f"{100.0 * (n_2 - n_off) / n_off:>5.1f}% {n_on:>6} "
              f"{100.0 * (n_on - n_off) / n_off:>5.1f}% {n_on - n_b:>+10}")
        sys.stdout.flush()
    return rows


FAULT_SHAPES = {"disc l=0.75": (Point(0, 0).buffer(3.0, 32), 0.75, 400),
                "U l=0.8": (U, 0.8, 400)}


def _fault_job(job) -> dict:
    """One online run of the campaign: (shape, mix name, seed) -> its classification."""
    import random

    from bench.faults import MIXES
    from host_planner.host import Expectation, OnlineHostConfig
    from host_planner.plan import Plan

    shape, mix, seed, base_chain = job
    poly, l, links = FAULT_SHAPES[shape]
    _name, template, kind = next(m for m in MIXES if m[0] == mix)
    n = len(base_chain) - 1
    x = Expectation.from_plan(Plan.from_lattice_chain(base_chain, None, _frame(poly, l)))
    rng = random.Random(f"online/{shape}/{template}/{seed}")
    k = rng.randint(2, n)
    kc = rng.choice([i for i, c in enumerate(x.contacts, start=1) if c])
    spec = template.format(k=k, k1=k - 1, k2=rng.randint(1, n), kc=kc,
                           t=f"{rng.uniform(0.0, 1.5 * n):.3f}",
                           d=f"{rng.choice([0.05, 0.2, 0.5, 1.5]):.2f}")
    target = kc if "{kc}" in template else k
    kw: dict = {}
    if kind in ("rogue", "rogue2"):
        kw = dict(setup=_online_rogue(x, n, seed),
                  config=OnlineHostConfig(halt_on_foreign_host_frames=kind == "rogue"))
    t0 = time.perf_counter()
    try:
        r = run_online(poly, l, links=links, seed=seed, faults=spec or None, offline=False, **kw)
    except Exception as e:  # a crash is a wrong run too
        return {"shape": shape, "mix": mix, "seed": seed, "spec": spec, "cls": "wrong",
                "reason": f"crash: {e!r}"}
    chain = [tuple(v) for v in r["_chain"]]
    if r["ok"]:
        cls = "correct" if chain == [tuple(v) for v in base_chain] else "other chain"
        if not r["world_ok"] or r["outcome"] != "folded":
            cls = "wrong"
    elif r["outcome"] == "halted" and r["faults"]["moving_at_end"] == 0 and r["reason"]:
        cls = "halted"
    else:
        cls = "wrong"
    return {"shape": shape, "mix": mix, "kind": kind, "seed": seed, "spec": spec, "cls": cls,
            "named": cls == "halted" and kind == "hardware" and r["culprit"] == target,
            "reason": r["reason"], "sim_time_s": r["sim_time_s"],
            "wall_s": time.perf_counter() - t0}


def _frame(poly, l):
    return operator_base(poly, l).frame(l)


def _online_rogue(x, n: int, seed: int):
    """bench/faults.py's rogue (1..8 forged or junk frames when a random link's FOLD_DONE goes
    on the wire), against the chain of the fault-free online run."""
    import random

    from bench.rogue import common_frame, send_on_a_fold_done
    from bus.codec import default_codec
    from bus.protocol import Latch
    rng = random.Random(f"online-rogue/{seed}")
    C = default_codec()
    frames = []
    for _ in range(rng.randint(1, 8)):
        kind = rng.choice(["FOLD_DONE", "FOLD_CMD", "PROBE_CMD", "ESTOP", "STATUS", "junk"])
        k = rng.randint(1, n)
        t = x.node_turn(k)
        if kind == "FOLD_DONE":
            c = x.contacts[k - 1]
            frames.append(C.encode("FOLD_DONE", dict(
                Session=1, Latch=int(Latch.engaged if c else Latch.open), Contact=int(c),
                Boundary=0, Angle=rng.choice([60.0 * t, 0.0, 60.0 * rng.randint(-2, 2)]),
                Turn=t, Seq=rng.randint(0, 255)), k))
        elif kind == "FOLD_CMD":
            frames.append(C.encode("FOLD_CMD", dict(Session=1, Flags=0, Seq=rng.randint(0, 255),
                                                    Turn=rng.randint(-2, 2)), k))
        elif kind == "PROBE_CMD":
            frames.append(C.encode("PROBE_CMD", dict(Session=1, Flags=2, Seq=rng.randint(0, 255),
                                                     Turn=2, Aim=150.0, Station=0.5), k))
        else:  # ESTOP, STATUS, junk
            frames.append(common_frame(C, rng, kind, k, t, n))
    return send_on_a_fold_done(rng, n, frames)


def faults_part(a) -> list[dict]:
    from collections import Counter, defaultdict
    from multiprocessing import Pool

    from bench.faults import MIXES
    base = {}
    for shape, (poly, l, links) in FAULT_SHAPES.items():
        r = run_online(poly, l, links=links, offline=False)
        assert r["ok"], r["reason"]
        base[shape] = [tuple(v) for v in r["_chain"]]
    jobs = [(sh, m[0], seed, base[sh]) for sh in FAULT_SHAPES for m in MIXES
            for seed in range(1, a.seeds + 1)]
    t0 = time.perf_counter()
    with Pool(a.jobs) as pool:
        rows = pool.map(_fault_job, jobs, chunksize=2)
    by = defaultdict(list)
    for r in rows:
        by[r["mix"]].append(r)
    shapes_text = ", ".join(f"{s} ({len(c) - 1} links)" for s, c in base.items())
    print(f"\nonline fault campaign: {len(rows)} runs ({shapes_text}), {len(MIXES)} mixes x "
          f"{a.seeds} seeds, {time.perf_counter() - t0:.0f} s on {a.jobs} processes")
    head = (f"{'mix':<20} {'runs':>5} {'correct':>8} {'other chain':>12} {'halted':>7} "
            f"{'named':>6} {'wrong':>6}")
    print(head)
    print("-" * len(head))

    def line(label, rs):
        c = Counter(r["cls"] for r in rs)
        hw = any(r.get("kind") == "hardware" for r in rs)
        named = sum(1 for r in rs if r.get("named"))
        print(f"{label:<20} {len(rs):>5} {c['correct']:>8} {c['other chain']:>12} "
              f"{c['halted']:>7} {(str(named) if hw else '-'):>6} {c['wrong']:>6}")
    for m, *_ in MIXES:
        line(m, by[m])
    print("-" * len(head))
    line("all", rows)
    for r in rows:
        if r["cls"] == "wrong":
            print(f"WRONG {r['shape']} {r['mix']} seed {r['seed']} {r['spec']!r}: {r['reason']}")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=["bus", "bound", "placement", "cost", "faults", "all"],
                    default="all")
    ap.add_argument("--seeds", type=int, default=2, help="faults part: seeds per shape and mix")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="faults part")
    ap.add_argument("--faults", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reach", type=float, default=1.0)
    ap.add_argument("--stop", default="frontier", choices=["frontier", "lap"])
    ap.add_argument("--only", nargs="*", help="bus part: shape names (prefixes)")
    ap.add_argument("--random", type=int, default=60, help="placement part: random shapes")
    ap.add_argument("--cost-l", type=float, nargs="*", default=[0.4, 0.2, 0.1, 0.05],
                    help="cost part: link lengths (disc of radius 10)")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args(argv)
    print(describe())
    out: dict = {}
    ok = True
    if a.part in ("bus", "all"):
        out["bus"] = bus_part(a)
        ok = ok and all(r["ok"] for r in out["bus"])
    if a.part in ("bound", "all"):
        out["bound"] = bound_part(a)
    if a.part in ("placement", "all"):
        out["placement"] = placement_part(a)
    if a.part in ("cost", "all"):
        out["cost"] = cost_part(a)
    if a.part == "faults":
        out["faults"] = faults_part(a)
        ok = ok and not any(r["cls"] == "wrong" for r in out["faults"])
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=float)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of shapes with holes folded online (issue 20): the walk finds its pipes by probe.

    python bench/online_holes.py                 # named() and holed(0..21) at l = 0.8
    python bench/online_holes.py --seeds 40 -l 0.8
    python bench/online_holes.py -l 0.9 --save before.json        # outcomes per shape
    python bench/online_holes.py -l 0.9 --against before.json     # folds lost, new, wrong

In process (the sensors read the shape; no bus), from the simulated operator's placement
(``operator_base``).  Per shape: how the online walk ends (folded and verified, or its halt),
its links, the pipes it found, probes beyond the free link's reach l; against the offline
walk from the same placement with the offline planner's first pipe set that folds there
(``offline``: its links, or ``-`` when none of its pipe choices folds from this placement).
Every online plan is checked by the verifier against the shape (a plan it refuses counts as
**wrong**: must be 0).  A halt is printed with the links the chain had folded when the walk
halted, and that as a fraction of the offline chain (the whole fold from this placement): how
far the chain folded before it stopped.  ``--save`` writes each shape's outcome (and links) to
a JSON file; ``--against`` compares this run with such a file and prints the folds that no
longer fold (**lost**: must be none), the new ones and the links that changed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import shapely

from chainfold.holed_shapes import holed, named
from chainfold.sim.online import operator_base
from host_planner.fold import FoldError, fold_components
from host_planner.online import HoleCoveredError, PipeError, ShutOutError, fold_online
from host_planner.pipes import pipe_choices
from host_planner.plan import Plan
from host_planner.sublattice import ShapeMembership
from host_planner.verify import verify_plan


def offline_links(poly, fr) -> int | None:
    m = ShapeMembership(poly, fr)
    try:
        choices = list(pipe_choices(poly, m, fr, limit=6))
    except Exception:
        return None
    for pipes in choices:
        try:
            w = fold_components(m, (0, 0, m.run_end(0, 0, +1)), m.n_components, pipes=pipes)
        except FoldError:
            continue
        return len(w.chain) - 1
    return None


def cause(e: FoldError) -> str:
    """The halt in a few words (the messages themselves are pinned in the tests)."""
    msg = str(e).splitlines()[0]
    if isinstance(e, PipeError):
        c, lo, hi, _m = e.pipe
        what = "covered its hole" if "covered it" in msg else "can no longer be filled"
        return f"pipe ({c}, {lo}..{hi}) {what}"
    if isinstance(e, HoleCoveredError):
        what = "join" if "join" in msg else "cover"
        return f"would {what} the hole at {e.component}: no pipe"
    if isinstance(e, ShutOutError):
        return "shut out"
    if "reached unfolded sub-lattice" in msg:
        return "reached unfolded sub-lattice it cannot fold"
    if "climbing stuck" in msg:
        return "climbing stuck"
    return msg[:80]


def one(name: str, poly, l: float) -> dict:
    fr = operator_base(poly, l).frame(l)
    shapely.prepare(poly)
    t = time.perf_counter()
    row = {"shape": name, "holes": len(poly.interiors), "offline": offline_links(poly, fr)}
    try:
        res, _log = fold_online(lambda x, y: bool(shapely.contains_xy(poly, x, y)), fr)
    except FoldError as e:
        row.update(outcome="halted", why=cause(e), at=getattr(e, "links_folded", None))
    else:
        ok = verify_plan(Plan.from_lattice_chain(res.chain, res.labels, fr), shape=poly).ok
        row.update(outcome="folded" if ok else "WRONG", links=res.stats["links"],
                   pipes=len(res.stats.get("pipes_found", [])),
                   beyond=res.stats["probe_reach_violations"])
    row["s"] = time.perf_counter() - t
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-l", type=float, default=0.8)
    ap.add_argument("--seeds", type=int, default=22)
    ap.add_argument("--save", help="write each shape's outcome and links here (JSON)")
    ap.add_argument("--against", help="compare with the outcomes --save wrote")
    a = ap.parse_args()
    before = None
    if a.against:
        try:
            with open(a.against) as fh:
                before = json.load(fh)
            if not isinstance(before, dict) or not all(
                    isinstance(v, dict) and "outcome" in v and "links" in v
                    for v in before.values()):
                raise ValueError("not the outcomes --save writes")
        except (OSError, ValueError) as e:
            sys.exit(f"online_holes: --against {a.against}: {e}")
    shapes = list(named().items()) + [(f"holed({s})", holed(s)) for s in range(a.seeds)]
    print("| shape | holes | outcome | online links | offline links | extra | pipes | "
          "probes > l | s |\n|---|---|---|---|---|---|---|---|---|", flush=True)
    tally: dict[str, int] = {}
    halts: list = []  # each halt's links folded / the offline chain's (None: no offline)
    outcomes: dict[str, dict] = {}
    for name, poly in shapes:
        r = one(name, poly, a.l)
        outcomes[name] = {"outcome": r["outcome"], "links": r.get("links", r.get("at"))}
        tally[r["outcome"]] = tally.get(r["outcome"], 0) + 1
        off = r["offline"]
        if r["outcome"] == "halted":
            at = r["at"]
            where = f"at link {at:,}" + (f" ({at / off:.2f} of offline)" if off else "")
            halts.append(at / off if off else None)
            print(f"| {name} | {r['holes']} | halted {where}: {r['why']} | - | "
                  f"{'-' if off is None else f'{off:,}'} | - | - | - | {r['s']:.1f} |",
                  flush=True)
            continue
        extra = f"{r['links'] - off:+d} ({100 * (r['links'] - off) / off:.1f} %)" if off else "-"
        print(f"| {name} | {r['holes']} | {r['outcome']} | {r['links']:,} | "
              f"{off if off is None else f'{off:,}'} | {extra} | {r['pipes']} | {r['beyond']} "
              f"| {r['s']:.1f} |", flush=True)
    print(f"\nl = {a.l}: {len(shapes)} shapes, " + ", ".join(f"{k} {v}" for k, v in
                                                         sorted(tally.items())))
    fr = sorted(h for h in halts if h is not None)
    if fr:
        print(f"halts: {len(halts)}, folded before halting (of the offline chain, where it "
              f"folds): median {fr[len(fr) // 2]:.2f}, max {fr[-1]:.2f}, under 0.75: "
              f"{sum(h < 0.75 for h in fr)} of {len(fr)}")
    if a.save:
        with open(a.save, "w") as fh:
            json.dump(outcomes, fh, indent=1)
    if before is not None:
        compare(before, outcomes)


def compare(before: dict, now: dict) -> None:
    """Print the folds lost (folded before, not now), new, wrong, and the links changed."""
    def folded(d: dict, k: str) -> bool:
        return d[k]["outcome"] == "folded"

    common = [k for k in now if k in before]
    lost = [k for k in common if folded(before, k) and not folded(now, k)]
    new = [k for k in common if folded(now, k) and not folded(before, k)]
    wrong = [k for k in now if now[k]["outcome"] == "WRONG"]
    changed = [f"{k} {before[k]['links']:,} -> {now[k]['links']:,}" for k in common
               if folded(before, k) and folded(now, k) and before[k]["links"] != now[k]["links"]]
    print(f"against the saved run ({len(common)} shapes in both): lost {len(lost)}"
          f"{': ' + ', '.join(lost) if lost else ''}; new {len(new)}"
          f"{': ' + ', '.join(new) if new else ''}; WRONG {len(wrong)}"
          f"{': ' + ', '.join(wrong) if wrong else ''}")
    if changed:
        print("links changed: " + "; ".join(changed))


if __name__ == "__main__":
    main()

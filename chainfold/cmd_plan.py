"""Plan the fold of a shape: the chain's joint positions on the triangle lattice (and pictures).

    chainfold plan                                  # the built-in default shape
    chainfold plan shape.geojson -l 0.5 --angle 15 -o plan.json --png plan.png
    chainfold plan disc --json             # built-in shapes: default, disc, crescent, ell, annulus

SHAPE is a GeoJSON, WKT or SVG file, a built-in shape name, or WKT/GeoJSON text. The link length
defaults to r/4, r the estimated minimum local feature size of the boundary (docs/plan-format.md,
"Link length"); with -l, r is not needed and not estimated unless --feature-size asks for it.
Exit status: 0 planned (and, with --verify, verified), 1 --verify failed, 2 bad
input or a shape that cannot be folded at this link length (one line on stderr, no plan written).
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MAX_COMPONENTS = 2_000_000  # about 10^7 links: refuse rather than plan for minutes
# from about 2 x 10^5 links, r is estimated beside the plan (-l and --feature-size given)
BACKGROUND_COMPONENTS = 50_000


def add_parser(subparsers) -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n")
    p = subparsers.add_parser(
        "plan",
        help="plan the fold of a shape (GeoJSON/WKT/SVG or built-in)",
        description=doc[0],
        epilog="\n\n".join(doc[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "shape",
        nargs="?",
        metavar="SHAPE",
        default=None,
        help="shape file, built-in name or WKT text (default: the built-in 'default')",
    )
    p.add_argument(
        "-l",
        "--link-length",
        dest="l",
        type=float,
        default=None,
        metavar="L",
        help="link length (default: r/4; given, r is not estimated unless --feature-size)",
    )
    p.add_argument(
        "--angle",
        type=float,
        default=None,
        metavar="DEG",
        help="rotate the lattice against the shape, and keep it (default: 0, strips "
        "vertical, then other angles if the walk fails there)",
    )
    p.add_argument("-o", "--output", metavar="PLAN.json", help="write the plan (chainfold.plan/1)")
    p.add_argument("--png", metavar="FILE", help="draw the plan (PNG)")
    p.add_argument("--svg", metavar="FILE", help="draw the plan (SVG)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--verify", action="store_true", help="also run the verifier against the shape")
    p.add_argument(
        "--feature-size",
        action="store_true",
        help="with -l: also estimate r, the shape's minimum local feature size, to report it and "
        "store it in the plan (without -l it is always estimated: l = r/4)",
    )
    p.set_defaults(func=run)
    return p


def resolve_shape(spec: str | None):
    """(polygon, name) from a file, a built-in name, or WKT/GeoJSON text; ShapeError otherwise."""
    from host_planner.shape_io import (
        ShapeError,
        builtin_shape,
        builtin_shape_names,
        load_shape,
        parse_shape_text,
    )

    if spec is None:
        return builtin_shape("default"), "default"
    p = Path(spec)
    if p.exists():
        return load_shape(p), p.name
    if spec in builtin_shape_names():
        return builtin_shape(spec), spec
    text = spec.strip()
    if text[:1] in "{[" or text.split("(", 1)[0].strip().upper() in (
        "POLYGON",
        "MULTIPOLYGON",
        "GEOMETRYCOLLECTION",
    ):
        return parse_shape_text(text, name="SHAPE"), "SHAPE"
    raise ShapeError(
        f"cannot read shape {spec!r}: no such file, and no built-in shape of that name "
        f"(built-ins: {', '.join(builtin_shape_names())})"
    )


def run(args) -> int:
    from chainfold.boundary import guarded

    return guarded("plan", _run, args)


def _components_estimate(poly, l: float) -> float:
    from chainfold.size_guard import components_estimate  # (l * l underflows for tiny l)

    return components_estimate(poly, l)  # parallelogram components, about 3.2 links each


def _run(args) -> int:
    from chainfold.progress import Progress

    with Progress() as progress:
        return _plan(args, progress)


@dataclass
class _Planned:
    """What planning found: the result, the feature size (and its time), the link length."""

    res: Any  # host_planner.planner.PlanningResult
    fs: Any  # FeatureSizeSummary, or None: not estimated (-l given without --feature-size)
    t_fs: float
    background: bool  # r was estimated beside the plan
    l: float
    plan_s: float


def _plan(args, progress) -> int:
    from chainfold.arg_checks import check_plan_args

    check_plan_args(args)  # the output paths, before the work
    t0 = time.perf_counter()
    poly, name = resolve_shape(args.shape)
    t_shape = time.perf_counter()
    done = _fold(args, poly, progress)
    plan = done.res.plan
    plan.meta.setdefault("shape", name)
    plan.meta.setdefault("angle_deg", done.res.angle)
    summary = _summary(args, name, done, {"shape": t_shape - t0,
                                          "feature_size": done.t_fs if done.fs else None,
                                          "plan": done.plan_s})
    rc = _outputs(args, done, poly, name, summary, progress)
    summary["time_s"]["total"] = time.perf_counter() - t0
    progress.close()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(args, name, done, summary, rc)
    return rc


def _fold(args, poly, progress) -> _Planned:
    """The link length (given, or r/4), checked against the shape's size, then the walk.  With
    -l, r is not needed: estimated only for --feature-size (beside the walk in a worker when the
    plan is large) or to name the smallest feature when the link count is refused."""
    from host_planner.errors import LatticeError
    from host_planner.planner import plan_shape

    if args.l is not None and not (args.l > 0 and args.l < float("inf")):
        raise LatticeError(f"link length must be a positive number (got {args.l})")
    if args.l is not None:
        from chainfold.size_guard import check_link_length

        check_link_length(args.l, poly)  # not absurdly small for the shape (-l 1e-300)
    job = None
    if args.l is None or args.feature_size:
        job = _feature_size_job(args, poly, progress)
    fs, t_fs = (None, 0.0) if job is None or job.in_background else job.result()
    t_lfs = time.perf_counter()
    if args.l is not None:
        l = float(args.l)
    elif fs is None:  # without -l the job runs inline (_feature_size_job)
        raise RuntimeError("internal: no -l and no feature size")
    else:
        l = fs.r / 4.0
    est = _components_estimate(poly, l)
    if est > MAX_COMPONENTS:
        if fs is None:  # (-l given: r names the feature that a larger l must resolve)
            job = job or _feature_size_job(args, poly, progress, background=False)
            fs, _ = job.result()
        raise LatticeError(
            f"l = {l:.4g} would need about {est:.3g} parallelogram components (> "
            f"{MAX_COMPONENTS:.0e}); "
            f"the shape's smallest feature r = {fs.r:.4g} is at ({fs.argmin[0]:.4g}, "
            f"{fs.argmin[1]:.4g}): "
            f"give a larger -l/--link-length"
        )
    progress.phase(f"planning {est:.3g} components")
    bg = job is not None and job.in_background
    try:
        res = plan_shape(poly, l, args.angle, r=None if fs is None else fs.r)
    except BaseException:
        if job is not None:
            job.cancel()
        raise
    if job is not None and bg:
        fs, t_fs = job.result()
        res.r = res.plan.r = float(fs.r)
    return _Planned(res, fs, t_fs, bg, l, time.perf_counter() - t_lfs)


def _feature_size_job(args, poly, progress, background: bool | None = None):
    """r's estimate, started now: beside the walk in a forked worker when -l is given and the
    plan is large (``background`` None), inline otherwise."""
    from chainfold.background import FeatureSizeJob

    if background is None:
        background = (args.l is not None
                      and _components_estimate(poly, float(args.l)) > BACKGROUND_COMPONENTS)
    return FeatureSizeJob(
        poly,
        refine=args.l is None,
        background=background,
        link_length=args.l,
        progress=lambda what: progress.phase(f"feature size: {what}"),
    )


def _summary(args, name: str, done: _Planned, time_s: dict) -> dict:
    """The summary ``--json`` prints (the text output says the same); r, r_at and l_over_r are
    null when r was not estimated (-l without --feature-size)."""
    res, fs, l, plan = done.res, done.fs, done.l, done.res.plan
    r = None if fs is None else fs.r
    return {
        "shape": name,
        "r": r,
        "r_at": None if fs is None else list(fs.argmin),
        "r_estimated": fs is not None,
        "link_length": l,
        "l_over_r": l / r if r else None,
        "angle_deg": res.angle,
        "angle_given": args.angle is not None,
        "lattice_turned": res.turned,
        "links": plan.n_links,
        **res.membership.summary(),
        "lattice": plan.lattice.to_json() if plan.lattice else None,
        "lattice_attempt": res.attempt,
        "links_by_kind": res.fold.stats.get("links_by_kind"),
        "time_s": time_s,
    }


def _outputs(args, done: _Planned, poly, name: str, summary: dict, progress) -> int:
    """--verify (its report into ``summary``), -o, --png and --svg; 1 if --verify failed."""
    plan, l = done.res.plan, done.l
    rc = 0
    if args.verify:
        from host_planner.verify import verify_plan

        rep = verify_plan(plan, poly)
        summary["verify"] = rep.to_json()
        rc = 0 if rep.ok else 1
    if args.output:
        progress.phase("writing the plan")
        plan.save(args.output)
        summary["output"] = args.output
    for path in (args.png, args.svg):
        if path:
            from host_planner.draw import draw_plan

            progress.phase("drawing the plan")
            draw_plan(
                plan.vertices,
                path,
                poly,
                link_length=l,
                labels=plan.labels,
                title=f"{name}: {plan.n_links} links, l = {l:.4g}"
                + ("" if done.fs is None else f" (r = {done.fs.r:.4g})")
                + f", angle {done.res.angle:g}°",
            )
    return rc


def _print_summary(args, name: str, done: _Planned, summary: dict, rc: int) -> None:
    res, fs, l, plan = done.res, done.fs, done.l, done.res.plan
    tried = (
        ""
        if args.angle is not None or res.angle == 0
        else (
            " (chosen: the walk failed at "
            f"{', '.join(f.split(':')[0] for f in res.failures if f.startswith('angle '))})"
        )
    )
    if res.turned:
        tried += ", the lattice frame turned by 180 degrees (the walk starts at its other end)"
    kinds = ", ".join(f"{k} {v}" for k, v in (summary["links_by_kind"] or {}).items())
    print(f"{name}: {plan.n_links} links ({kinds})")
    if fs is None:
        print(f"  l = {l:.6g} (r not estimated: -l was given; --feature-size estimates it), "
              f"angle {res.angle:g} deg{tried}")
    else:
        print(
            f"  r = {fs.r:.6g} (at {fs.argmin[0]:.4g}, {fs.argmin[1]:.4g}), l = {l:.6g} = "
            f"{l / fs.r:.3g} r, angle {res.angle:g} deg{tried}"
        )
    print(
        f"  {summary['components']} components in {summary['strips']} strips, "
        f"{summary['zigzags']} zig-zags, "
        f"lattice offset attempt {res.attempt}"
    )
    print(
        f"  planned in {done.plan_s:.3f} s"
        + ("" if fs is None else f" (feature size {done.t_fs:.3f} s"
           + (", beside the plan)" if done.background else ")"))
    )
    if args.verify:
        print("  verify: " + ("PASS" if rc == 0 else "FAIL"))
        if rc:
            print("\n".join("    " + s for s in summary["verify"]["failures"]))
    if args.output:
        print(f"  plan written to {args.output}")

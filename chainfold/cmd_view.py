"""Watch a fold. One self-contained HTML page (no network, opens from
disk), or the same animation as a GIF or MP4.

    chainfold view run.log --plan plan.json --shape disc -o run.html
    chainfold view run.log --report report.json --gif run.gif
    chainfold run disc -l 3 --html run.html          # the view of the run just done

The page: the chain folding over time as the log says (the reconstruction of chainfold replay
--reconstruct), links coloured by state, the shape, the plan as a ghost; a timeline with play,
speed and a scrubber, the markers (injected faults, retries, host interventions, reboots, link
faults, the ESTOP and the halt); bus load and frames per message kind; the frame table, filtered
by node or message, following the timeline. Click a link for its node, turn, times and frames.

The log gives no geometry: the link length and base pose come from --plan (as for replay),
else from --report (a run's report has its world's joints), else the default pose, l = 1.
Exit status: 0 written; 2 bad input (missing or unreadable log, a file that is not a CAN log,
a plan or report that is not the log's, an output that cannot be written, --mp4 without
ffmpeg), each as one line before anything is written. See docs/view.md.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from chainfold.cli import subcommand

PROBE_LINES = 200  # lines read to tell a CAN log from some other file before the whole scan


def add_parser(subparsers) -> argparse.ArgumentParser:
    return subcommand(subparsers, "view",
                      "watch a fold: a run's log as one HTML page (or a GIF / MP4)",
                      __doc__, add_arguments, run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="RUN.log", help="candump .log (or .asc / .blf) of a run")
    p.add_argument("--plan", metavar="PLAN.json",
                   help="the plan folded: link length, base pose, parts (strip, climb, ...), ghost")
    p.add_argument("--shape", metavar="SHAPE", help="shape file or built-in name to draw")
    p.add_argument("--report", metavar="REPORT.json",
                   help="the run's report: outcome and reason, fault counts (and the base pose "
                        "without --plan)")
    p.add_argument("-o", "--output", metavar="VIEW.html",
                   help="the page (default: RUN.html beside the log, unless --gif/--mp4 alone)")
    p.add_argument("--gif", metavar="FILE.gif", help="the fold as an animated GIF")
    p.add_argument("--mp4", metavar="FILE.mp4", help="the fold as an MP4 (needs ffmpeg)")
    p.add_argument("--frames", type=int, default=120,
                   help="frames of the GIF / MP4, evenly spaced in time (default 120)")
    p.add_argument("--fps", type=int, default=12, help="frames per second of the GIF / MP4")
    p.add_argument("--session", type=int, default=None,
                   help="plan session to show (default: the session of the last FOLD_DONE)")
    p.add_argument("--bitrate", type=int, default=None,
                   help="bit rate for the bus load (default: the report's, else 1000000)")
    p.add_argument("--title", default=None, help="title of the page (default: the log's name)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")


class _Bad(Exception):
    """Bad input: one line, exit 2."""


def run(args) -> int:
    from chainfold.boundary import guarded
    return guarded("view", _bad_is_input, args)  # the one error boundary, as every command


def _bad_is_input(args) -> int:
    from chainfold.boundary import InputError
    try:
        return _run(args)
    except _Bad as e:
        raise InputError(str(e)) from None


class _StopProbe(Exception):
    def __init__(self, err):
        self.err = err


def _probe(path: str) -> None:
    """A CAN log at all? A frame within its first lines (a JSON file, a picture, an empty file
    are refused here, before the whole scan)."""
    from chainfold.replay import LogOpenError, LogSource
    errs = []

    def on_error(e):
        errs.append(e)
        if e.lineno >= PROBE_LINES or len(errs) >= PROBE_LINES:
            raise _StopProbe(errs[0])
    try:
        src = LogSource(path, on_error=on_error)
        for _lineno, _frame in src:
            return
    except LogOpenError as e:
        raise _Bad(str(e)) from None
    except _StopProbe as e:
        raise _Bad(f"{path}: not a CAN log (line {e.err.lineno}: {e.err.reason})") from None
    if errs:
        raise _Bad(f"{path}: not a CAN log (line {errs[0].lineno}: {errs[0].reason})")
    raise _Bad(f"{path}: no frames (an empty log)")


def _load_inputs(args):
    plan = region = report = None
    if args.plan:
        from host_planner.errors import PlanFormatError
        from host_planner.plan import Plan
        try:
            plan = Plan.load(args.plan)
        except (PlanFormatError, OSError, ValueError) as e:
            raise _Bad(str(e).splitlines()[0] if str(e) else f"cannot read plan {args.plan}") \
                from None
    if args.shape:
        from chainfold.cmd_run import load_region
        try:
            region = load_region(args.shape)
        except Exception as e:  # shape_io's errors, OSError, ValueError: all one line here
            raise _Bad(f"--shape {args.shape}: {str(e).splitlines()[0] if str(e) else e!r}") \
                from None
    if args.report:
        try:
            with open(args.report) as fh:
                report = json.load(fh)
        except OSError as e:
            raise _Bad(f"cannot read report {args.report}: {e.strerror or e}") from None
        except ValueError as e:
            raise _Bad(f"{args.report}: not JSON ({e})") from None
        if not isinstance(report, dict) or "outcome" not in report:
            raise _Bad(f"{args.report}: not a chainfold run report (no 'outcome')")
    return plan, region, report


def _run(args) -> int:
    from chainfold.view.outputs import OutputError, check_outputs
    if args.bitrate is not None and args.bitrate <= 0:
        raise _Bad(f"--bitrate {args.bitrate}: must be positive")
    if not 2 <= args.frames <= 100_000 or not 1 <= args.fps <= 100:
        raise _Bad(f"--frames {args.frames} --fps {args.fps}: frames 2..100000, fps 1..100")
    html = args.output
    if html is None and not (args.gif or args.mp4):
        html = str(Path(args.log).with_suffix(".html")) if args.log != "-" else None
        if html is None:
            raise _Bad("reading standard input: say where the page goes with -o VIEW.html")
    try:
        check_outputs({"-o": html, "--gif": args.gif, "--mp4": args.mp4},
                      {"RUN.log": args.log, "--plan": args.plan, "--report": args.report,
                       "--shape": args.shape if args.shape and Path(args.shape).exists() else None})
    except OutputError as e:
        raise _Bad(str(e)) from None
    if args.log != "-":
        _probe(args.log)
    plan, region, report = _load_inputs(args)
    from chainfold.replay import LogFormatError, LogOpenError
    from chainfold.view import ViewError, build_view
    from chainfold.view.outputs import write_outputs
    try:
        view = build_view(args.log, plan=plan, region=region, report=report,
                          session=args.session, bitrate=args.bitrate, title=args.title)
    except (ViewError, LogOpenError, LogFormatError) as e:
        raise _Bad(f"{args.log}: {str(e).splitlines()[0]}") from None
    if view.scan.n == 0:
        raise _Bad(f"{args.log}: no frames")
    for note in view.notes:
        if not args.quiet:
            print(f"chainfold view: note: {note}", file=sys.stderr)
    try:
        write_outputs(view, html=html, gif=args.gif, mp4=args.mp4, quiet=args.quiet,
                      frames=args.frames, fps=args.fps)
    except OSError as e:
        raise _Bad(f"cannot write: {e}") from None
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="chainfold view", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

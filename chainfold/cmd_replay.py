"""Decode a recorded CAN log, summarise it, rebuild the fold from it, or re-inject its host
frames into a simulated chain and compare the answers.

    chainfold replay run.log                    # every frame decoded, then a summary
    chainfold replay run.log --json             # one JSON object per line
    chainfold replay run.log --summary --bitrate 500000 --window 0.05
    chainfold replay run.log --reconstruct --plan plan.json -o structure.json --verify disc
    chainfold replay run.log --reinject --plan plan.json --shape disc

Formats: candump .log ('-' reads standard input), .asc, .blf, .trc, .csv (python-can's
readers), each also gzip-compressed (run.log.gz, x.asc.gz). Exit status: 0 ok; 1 verification
failed, the re-injected run differs, or nothing to reconstruct; 2 unreadable log, a malformed
line with --strict, bad arguments (a flag the mode ignores among them); 3 internal error. See
docs/replay.md and docs/errors.md.
"""
from __future__ import annotations

import argparse
import json
import sys

from bus.protocol import DEFAULT_BITRATE
from chainfold.cli import subcommand

MAX_REPORTED = 1000  # malformed lines printed to stderr (all are counted)


def add_parser(subparsers) -> argparse.ArgumentParser:
    return subcommand(subparsers, "replay",
                      "decode, summarise, rebuild or re-inject a recorded CAN log",
                      __doc__, add_arguments, run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="candump .log, .asc or .blf ('-': candump on stdin)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--summary", action="store_true",
                   help="summary only (no per-frame lines)")
    p.add_argument("--no-summary", action="store_true", help="no summary after the frames")
    p.add_argument("--frames", action="store_true",
                   help="print the frames also with --reconstruct / --reinject")
    p.add_argument("--bitrate", type=int, default=None,
                   help=f"nominal bit rate for the bus load (default {DEFAULT_BITRATE}, as the "
                        "host's and the fleet's without -b)")
    p.add_argument("--window", type=float, default=None,
                   help="bus load window in seconds (default 0.1)")
    p.add_argument("--strict", action="store_true",
                   help="a malformed line is fatal (exit 2) instead of reported and skipped")
    p.add_argument("--format", dest="fmt", choices=("candump", "asc", "blf", "trc", "csv"),
                   help="log format (default: by extension; candump otherwise)")
    g = p.add_argument_group("reconstruct")
    g.add_argument("--reconstruct", action="store_true",
                   help="rebuild the fold (FOLD_DONE angles, latches, order) as a plan")
    g.add_argument("--plan", metavar="PLAN.json",
                   help="link length, base pose and lattice frame (and planned turns) from a plan")
    g.add_argument("--link-length", "-l", type=float, default=None,
                   help="link length without --plan (default 1.0)")
    g.add_argument("--base", metavar="X,Y,DEG", default=None,
                   help="base pose without --plan: p0 and the direction of link 1 "
                        "(default 0,0,0 as the simulated world)")
    g.add_argument("--session", type=int, default=None,
                   help="plan session to rebuild (default: the session of the last FOLD_DONE)")
    g.add_argument("--snap", action="store_true",
                   help="vertices from the rounded turns instead of the measured angles")
    g.add_argument("-o", "--output", metavar="STRUCTURE.json",
                   help="write the structure (chainfold.plan/1)")
    g.add_argument("--verify", metavar="SHAPE",
                   help="verify the structure against a shape (file or built-in name)")
    g.add_argument("--png", metavar="FILE", help="draw the structure")
    g = p.add_argument_group("re-inject")
    g.add_argument("--reinject", action="store_true",
                   help="feed the log's host frames to a simulated fleet and compare the answers")
    g.add_argument("--shape", metavar="SHAPE",
                   help="region under the boundary sensors for --reinject")
    g.add_argument("--links", type=int, default=None,
                   help="fleet size for --reinject (default: from the log)")
    g.add_argument("--time-offset", type=float, default=None,
                   help="log time of virtual time 0 for --reinject (default: the simulated-log "
                        "epoch 1000000000 for the logs of chainfold run, else 1 ms before the "
                        "first frame of a wall-clock log, else 0)")
    g.add_argument("--tail", type=float, default=None,
                   help="simulated seconds compared after the log's last frame (default 0.01)")
    g.add_argument("--faults", metavar="SPEC", default=None,
                   help="fault spec of the simulated bus (as chainfold run --faults)")
    g.add_argument("--seed", type=int, default=None,
                   help="seed of the simulated bus (faults; default 0)")
    g.add_argument("--segment-size", type=int, default=None, metavar="NODES",
                   help="nodes per segment of the simulated network for --reinject (default: "
                        "from the log: each interface is a segment, each link's frames start "
                        "on its own; 0: one flat bus)")


class _Fatal(Exception):
    def __init__(self, msg: str, code: int = 2):
        super().__init__(msg)
        self.code = code


def _base_pose(args):
    from chainfold.replay import BasePose
    if args.plan:
        from host_planner.errors import PlanFormatError
        from host_planner.plan import Plan
        try:
            plan = Plan.load(args.plan)
        except PlanFormatError as e:
            raise _Fatal(str(e)) from None
        base = BasePose.from_plan(plan)
        if args.link_length:
            raise _Fatal("--link-length and --plan are exclusive (the plan gives the length)")
        if args.base:
            raise _Fatal("--base and --plan are exclusive (the plan gives the base pose)")
        return base
    base = BasePose(link_length=args.link_length or 1.0)
    if args.link_length is not None and not args.link_length > 0:
        raise _Fatal("--link-length must be positive")
    if args.base:
        try:
            x, y, d = (float(v) for v in args.base.split(","))
        except ValueError:
            raise _Fatal(f"--base {args.base!r}: expected X,Y,DEG") from None
        base.p0, base.direction_deg = (x, y), d
        base.source = "--base"
    elif args.link_length:
        base.source = "--link-length, default pose"
    return base


def _load_shape(spec: str):
    from pathlib import Path

    from host_planner.shape_io import builtin_shape, load_shape
    try:
        if Path(spec).exists():
            return load_shape(spec)
        return builtin_shape(spec)
    except Exception as e:
        raise _Fatal(f"cannot load shape {spec!r}: {e}") from None


def _draw(plan, path: str, shape=None) -> None:
    """The harness's structure picture (chainfold.sim.draw) when present, else a plain one."""
    try:
        from types import SimpleNamespace

        from chainfold.sim.draw import draw_structure
    except ImportError:
        pass
    else:
        lat = [(x["node"], x["onto_vertex"]) for x in plan.meta.get("latches", [])
               if x.get("onto_vertex") is not None]
        st = SimpleNamespace(vertices=plan.vertices, latches=lat, faults=[])
        done = "complete" if plan.meta.get("complete") else "partial"
        draw_structure(st, path, region=shape, title=f"replay: {plan.n_links} links ({done})")
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    V = plan.vertices
    fig, ax = plt.subplots(figsize=(6, 6))
    if shape is not None:
        xs, ys = shape.exterior.xy
        ax.fill(xs, ys, color="#dde8f5", zorder=0)
    ax.plot(V[:, 0], V[:, 1], "-", color="#333", lw=1.2)
    ax.plot(V[:1, 0], V[:1, 1], "s", color="tab:green", ms=6, label="base p0")
    ax.plot(V[-1:, 0], V[-1:, 1], "o", color="tab:red", ms=5, label="last tip")
    for lat in plan.meta.get("latches", []):
        k = lat["node"]
        ax.plot(V[k, 0], V[k, 1], "o", mfc="none", mec="tab:blue", ms=7)
    ax.set_aspect("equal")
    ax.set_title(f"{plan.n_links} links (replay)")
    ax.legend(loc="best", fontsize=8)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def run(args) -> int:
    from chainfold.boundary import guarded
    return guarded("replay", _run_fatal, args)


def _run_fatal(args) -> int:
    from chainfold.boundary import InputError
    try:
        return _run(args)
    except _Fatal as e:
        if e.code == 2:
            raise InputError(str(e)) from None
        print(f"chainfold replay: error: {e}", file=sys.stderr)
        return e.code
    except BrokenPipeError:  # output piped into head & co.: not an error
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _run(args) -> int:
    from chainfold.arg_checks import check_replay_args
    check_replay_args(args)  # numbers, flags the mode ignores, output paths, --faults
    if args.window <= 0 or args.bitrate <= 0:
        raise _Fatal("--bitrate and --window must be positive")
    base = _base_pose(args) if (args.reconstruct or args.reinject) else None
    out = sys.stdout
    write = out.write
    show_frames = not args.summary and (args.frames or not (args.reconstruct or args.reinject))
    printer = _FramePrinter(args.json, write) if show_frames else None
    summ, rec, src = _scan(args, printer.on_frame if printer else None,
                           _MalformedReporter(args.log))
    if printer is not None:
        printer.finish()
    if summ.frames == 0 and summ.malformed == 0 and _has_content(args.log):
        raise _Fatal(f"{args.log}: no CAN frame in it: not a {src.fmt} log (--format to "
                     "say which)")
    if summ.frames == 0 and summ.malformed:
        raise _Fatal(f"{args.log}: no readable frame in it, only {summ.malformed} malformed "
                     "line(s)")
    status = 0
    if not args.no_summary:
        _write_summary(summ, args.json, write)
    if args.reconstruct:
        status = max(status, _reconstruct(args, rec, base))
    if args.reinject:
        status = max(status, _reinject(args, base))
    out.flush()
    return status


class _FramePrinter:
    """The per-frame lines (human or JSON), written in blocks of 4096 lines.

    A log of several interfaces (a segmented network): each human line says where the frame
    started; the first frames wait until the interfaces are known (or 256 have come).
    """

    def __init__(self, as_json: bool, write):
        from chainfold.replay import Decoder
        dec = Decoder()
        if as_json:
            self._fmt = dec.json_line
        else:
            def fmt(lineno, f, it, h=dec.human):
                return h(f, it)
            self._fmt = fmt
        self._json = as_json
        self._write = write
        self._buf: list[str] = []
        self._look: list = []
        self._chans: set = set()
        self._multi: bool | None = None

    def on_frame(self, lineno, f, it) -> None:
        if self._multi is not None:
            self._line(lineno, f, it)
            return
        self._chans.add(f.channel)
        self._look.append((lineno, f, it))
        if len(self._chans) > 1 or len(self._look) >= 256:
            self._flush_look()

    def finish(self) -> None:
        """After the last frame: the frames still held back and the last block."""
        self._flush_look()
        if self._buf:
            self._buf.append("")
            self._write("\n".join(self._buf))

    def _line(self, lineno, f, it) -> None:
        text = self._fmt(lineno, f, it)
        if self._multi and not self._json and f.channel is not None:
            text += f"  @{f.channel}"
        buf = self._buf
        buf.append(text)
        if len(buf) >= 4096:
            buf.append("")
            self._write("\n".join(buf))
            buf.clear()

    def _flush_look(self) -> None:
        if self._multi is None:
            self._multi = len(self._chans) > 1
        for x in self._look:
            self._line(*x)
        self._look.clear()


class _MalformedReporter:
    """``on_error`` of the scan: the first MAX_REPORTED malformed lines on stderr, then a note
    that the rest are only counted."""

    def __init__(self, log: str):
        self._log = log
        self._reported = 0

    def __call__(self, e) -> None:
        self._reported += 1
        if self._reported <= MAX_REPORTED:
            print(f"chainfold replay: {self._log}: skipped {e.where}: {e.reason}"
                  + (f": {e.line.strip()[:80]!r}" if e.line.strip() else ""), file=sys.stderr)
        elif self._reported == MAX_REPORTED + 1:
            print(f"chainfold replay: {self._log}: further malformed lines are counted, "
                  f"not shown", file=sys.stderr)


def _scan(args, on_frame, on_error):
    """(summary, reconstruction, source) of the log; an unreadable log or a fatal malformed
    line as one _Fatal line."""
    from chainfold.replay import LogFormatError, LogOpenError, scan
    try:
        return scan(args.log, strict=args.strict, bitrate=args.bitrate,
                    window=args.window, reconstruct=args.reconstruct,
                    on_frame=on_frame, on_error=on_error, fmt=args.fmt)
    except LogOpenError as e:
        raise _Fatal(str(e)) from None
    except LogFormatError as e:
        raise _Fatal(f"{args.log}: {e.where}: {e.reason}"
                     + (f": {e.line.strip()[:80]!r}" if e.line.strip() else "")) from None


def _write_summary(summ, as_json: bool, write) -> None:
    if as_json:
        write(json.dumps({"summary": summ.to_json()}, separators=(",", ":")) + "\n")
    else:
        write(summ.text() + "\n")


def _has_content(path: str) -> bool:
    """A file with more than blank lines (python-can's readers skip lines they do not know)."""
    if path == "-":
        return False
    try:
        with open(path, "rb") as fh:
            return bool(fh.read(4096).strip())
    except OSError:
        return False


def _reconstruct(args, rec, base) -> int:
    r = rec.result(base, session=args.session, snap=args.snap)
    status = 0
    report = None
    plan = None
    if r.n_links >= 1:
        plan = r.to_plan(args.log)
    shape = _load_shape(args.verify) if args.verify else None
    if args.verify and plan is not None:
        from host_planner.verify import verify_plan
        report = verify_plan(plan, shape)
        if not report.ok:
            status = 1
    if args.json:
        d = r.to_json()
        if report is not None:
            d["verify"] = report.to_json()
        sys.stdout.write(json.dumps({"reconstruct": d}, separators=(",", ":")) + "\n")
    else:
        sys.stdout.write(r.text() + "\n")
        if report is not None:
            sys.stdout.write(report.summary() + "\n")
    if plan is None:
        print("chainfold replay: no link folded in the log: no structure to write",
              file=sys.stderr)
        return 1
    if args.output:
        plan.save(args.output)
        if not args.json:
            sys.stdout.write(f"wrote {args.output} ({plan.n_links} links, chainfold.plan/1)\n")
    if args.png:
        _draw(plan, args.png, shape)
        if not args.json:
            sys.stdout.write(f"wrote {args.png}\n")
    return status


def _reinject(args, base) -> int:
    try:
        from chainfold.replay.reinject import reinject
    except ImportError as e:
        raise _Fatal(f"--reinject needs the simulated fleet: {e}") from None
    shape = _load_shape(args.shape) if args.shape else None
    plan_json = None
    if args.plan:
        with open(args.plan) as fh:
            plan_json = json.load(fh)
    if args.faults:
        from bus.faults import parse_fault_spec
        try:
            parse_fault_spec(args.faults)
        except ValueError as e:
            raise _Fatal(f"--faults: {e}") from None
    from chainfold.replay import LogFormatError, LogOpenError
    try:
        res = reinject(args.log, base=base, plan_json=plan_json, shape=shape,
                       n_links=args.links, bitrate=args.bitrate, time_offset=args.time_offset,
                       tail=args.tail, strict=args.strict, fmt=args.fmt, faults=args.faults,
                       seed=args.seed, segment_size=args.segment_size)
    except LogOpenError as e:
        raise _Fatal(str(e)) from None
    except LogFormatError as e:
        raise _Fatal(f"{args.log}: {e.where}: {e.reason}") from None
    if args.json:
        sys.stdout.write(json.dumps({"reinject": res.to_json()}, separators=(",", ":")) + "\n")
    else:
        sys.stdout.write(res.text() + "\n")
    return 0 if res.identical else 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="chainfold")
    sub = p.add_subparsers(dest="cmd", required=True)
    add_parser(sub)
    args = p.parse_args(["replay", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

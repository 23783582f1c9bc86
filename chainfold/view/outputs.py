"""Where a view goes (``-o`` / ``--html``, ``--gif``, ``--mp4``), checked before any work, and
the wiring of ``chainfold run --html/--gif/--mp4``: :class:`RunViews`.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path

__all__ = [
    "OutputError",
    "RunViews",
    "add_run_arguments",
    "check_output",
    "check_outputs",
    "mp4_available",
    "write_outputs",
]


class OutputError(ValueError):
    """An output that cannot be written (one line, exit 2)."""


def check_output(path: str, flag: str) -> None:
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{flag} {path}: is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{flag} {path}: no such directory {str(parent)!r}")
    if (p.exists() and not os.access(p, os.W_OK)) or (not p.exists() and not os.access(parent,
                                                                                    os.W_OK)):
        raise OutputError(f"{flag} {path}: permission denied")


def mp4_available() -> bool:
    import matplotlib.animation as animation
    return bool(animation.writers.is_available("ffmpeg"))


def check_outputs(outputs: dict[str, str | None], inputs: dict[str, str | None]) -> None:
    """``outputs``: flag -> path (None: not asked for); ``inputs``: flag -> path read. Every
    output writable, none the same file as another or as an input, ``--mp4`` only with ffmpeg."""
    seen: dict[str, str] = {}
    for flag, path in inputs.items():
        if path and path != "-":
            seen[os.path.realpath(path)] = flag
    for flag, path in outputs.items():
        if not path:
            continue
        check_output(path, flag)
        real = os.path.realpath(path)
        if real in seen:
            raise OutputError(f"{flag} {path}: the same file as {seen[real]}")
        seen[real] = flag
        want = {"--gif": ".gif", "--mp4": ".mp4"}.get(flag)
        if want and Path(path).suffix.lower() != want:  # matplotlib picks its writer by it
            raise OutputError(f"{flag} {path}: the file name must end in {want}")
    if outputs.get("--mp4") and not mp4_available():
        raise OutputError(f"--mp4 {outputs['--mp4']}: needs ffmpeg, which is not on the PATH "
                          f"(install ffmpeg, or write --gif instead)")


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """``--html``, ``--gif``, ``--mp4`` of ``chainfold run``."""
    g = p.add_argument_group("view (chainfold view of the run just done, docs/view.md)")
    g.add_argument("--html", metavar="VIEW.html",
                   help="write the run's viewer: one self-contained HTML page")
    g.add_argument("--gif", metavar="FILE.gif", help="write the fold as an animated GIF")
    g.add_argument("--mp4", metavar="FILE.mp4", help="write the fold as an MP4 (needs ffmpeg)")


def write_outputs(view, *, html: str | None = None, gif: str | None = None,
                  mp4: str | None = None, quiet: bool = False, prefix: str = "",
                  frames: int = 120, fps: int = 12) -> None:
    from . import write_html
    say = (lambda s: None) if quiet else (lambda s: print(prefix + s))
    if html:
        n = write_html(view, html)
        say(f"wrote {html} ({n / 1e6:.2f} MB; open it in a browser, no network needed)")
    for path, kind in ((gif, "gif"), (mp4, "mp4")):
        if path:
            from .animate import write_animation
            n = write_animation(view, path, kind=kind, frames=frames, fps=fps)
            say(f"wrote {path} ({n} frames, {Path(path).stat().st_size / 1e6:.2f} MB)")


def _run_title(args) -> str:
    what = getattr(args, "shape", None) or (Path(args.plan).name if getattr(args, "plan", None)
                                            else "default")
    how = " online" if getattr(args, "online", False) else ""
    return f"run of {what}{how}, seed {getattr(args, 'seed', 0)}"


class RunViews:
    """The view of ``chainfold run``: outputs checked before the run, the log (a temporary one
    when ``--log`` is not given) and the injected faults recorded during it, the page and the
    animations written after it (also after a halt: that is when one wants to watch).

        views = RunViews.from_args(args)      # OutputError: exit 2 before any work
        with views:
            ... kw["faults"] = views.faults(args.faults, args.seed)
            ... views.done(report, plan, region)      # offline: the report as returned
            return views.finish(status, args)
    """

    def __init__(self, html=None, gif=None, mp4=None, quiet=False):
        self.html, self.gif, self.mp4, self.quiet = html, gif, mp4, quiet
        self.tmp: str | None = None
        self.log: str | None = None
        self.log_is_temp = False
        self.report_path: str | None = None
        self.recorder = None
        self.result: tuple | None = None  # (report, plan, region)

    @property
    def wanted(self) -> bool:
        return bool(self.html or self.gif or self.mp4)

    @classmethod
    def from_args(cls, args) -> RunViews:
        v = cls(getattr(args, "html", None), getattr(args, "gif", None),
                getattr(args, "mp4", None), bool(getattr(args, "quiet", False)))
        if not v.wanted:
            return v
        check_outputs({"--html": v.html, "--gif": v.gif, "--mp4": v.mp4},
                      {"--plan": getattr(args, "plan", None), "--log": getattr(args, "log", None),
                       "--report": getattr(args, "report", None),
                       "--png": getattr(args, "png", None)})
        if not getattr(args, "log", None):
            v.tmp = tempfile.mkdtemp(prefix="chainfold-view-")
            args.log = os.path.join(v.tmp, "run.log")
            v.log_is_temp = True
        v.log = args.log
        if getattr(args, "online", False) and not getattr(args, "report", None):
            v.tmp = v.tmp or tempfile.mkdtemp(prefix="chainfold-view-")
            args.report = os.path.join(v.tmp, "report.json")
        v.report_path = getattr(args, "report", None)
        return v

    def faults(self, spec, seed: int = 0):
        """The faults to hand the harness (a spec string or a parsed layer): with a view, a
        layer that records its faults."""
        if not self.wanted or not spec or (isinstance(spec, str) and not spec.strip()):
            return spec
        from .recorder import InjectedFaults
        self.recorder = InjectedFaults()
        return self.recorder.layer(spec, seed=seed)

    def done(self, report: dict, plan=None, region=None) -> None:
        """The run's public report (offline): kept for the view; a temporary log leaves it."""
        if not self.wanted:
            return
        if self.log_is_temp:
            report.pop("log", None)
            report.pop("log_frames", None)
        self.result = (dict(report), plan, region)

    def finish(self, status: int, args) -> int:
        """Write the outputs; the run's exit status (2 if an output could not be written)."""
        if not self.wanted or status not in (0, 1) or not self.log or not os.path.exists(self.log):
            return status
        from .model import ViewError, build_view
        report, plan, region = self.result or (None, None, None)
        if report is None and self.report_path and os.path.exists(self.report_path):
            with open(self.report_path) as fh:
                report = json.load(fh)
            if region is None:
                from chainfold.cmd_run import load_region
                region = load_region(getattr(args, "shape", None) or "default")
        try:
            inj = self.recorder.in_log_clock if self.recorder is not None else None
            view = build_view(self.log, plan=plan, region=region, report=report, injected=inj,
                              title=_run_title(args))
            write_outputs(view, html=self.html, gif=self.gif, mp4=self.mp4, quiet=self.quiet,
                          prefix="  ")
        except (ViewError, OSError) as e:
            import sys
            print(f"chainfold run: error: {str(e).splitlines()[0]}", file=sys.stderr)
            return 2
        return status

    def close(self) -> None:
        if self.tmp:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

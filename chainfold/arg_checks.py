"""Argument checks of the commands (``run``, ``host``, ``fleet``, ``replay``; the output paths of
``plan`` and ``verify``), before anything starts.

Each ``check_*`` function takes the parsed arguments and raises
:class:`chainfold.boundary.InputError` (one line, exit 2) for

* a number out of range: NaN, infinities, negative or zero durations, sessions outside 1..15;
* a flag the chosen mode ignores (``--online --session 99``, ``--faults`` or ``--seed`` on a real
  interface, python-can's ``--fd``/``--timing``/... on the simulated bus, ``replay --snap``
  without ``--reconstruct``, ...): a flag either does what it says or is refused;
* an output path that cannot be written (no such directory, a directory, permission denied)
  or a format nobody writes (``--log run.foo``): checked here, so a long run never fails at
  its end for want of a place to put the report;
* a fault spec that does not parse (:mod:`bus.fault_spec`).

Options whose ignored use must be seen are parsed with ``default=None`` and given their
documented default here, once checked (``--seed`` 0, ``--session`` 1, ``replay --tail`` 0.01).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

from chainfold.boundary import InputError

#: python-can's bus options (bus.pcan.add_bus_arguments) that only a real interface takes
REAL_BUS_OPTIONS = {"fd": "--fd", "data_bitrate": "--data-bitrate", "timing": "--timing",
                    "bus_kwargs": "--bus-kwargs"}
#: classical CAN runs at most 1 Mbit/s: the simulated bus's range for -b/--bitrate
SIM_BITRATE = (1_000, 1_000_000)
#: replay's bus load window: log timestamps are microseconds
MIN_WINDOW_S = 1e-6


# -- values -------------------------------------------------------------------------------------
def number(value, flag: str, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False) -> float:
    """``value`` as a finite float in [lo, hi] (``lo_open``: (lo, hi]); InputError otherwise."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{flag} {value!r}: not a number") from None
    shown = f"{value:g}" if isinstance(value, float) else str(value).strip()
    if not math.isfinite(x):
        raise InputError(f"{flag} {shown}: must be a finite number")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise InputError(f"{flag} {shown}: must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and x > hi:
        raise InputError(f"{flag} {shown}: must be <= {hi:g}")
    return x


def session(value, flag: str = "--session", lo: int = 1) -> int:
    if not lo <= value <= 15:
        raise InputError(f"{flag} {value}: must be {lo}..15 (a plan session is 4 bits)")
    return value


def given(args, dest: str) -> bool:
    """Was the option given (a store_true flag set, a value other than None, or an argparse
    SUPPRESS default present at all)?"""
    v = getattr(args, dest, None)
    return v is not None and v is not False


def refuse_given(args, flags: dict[str, str], why: str) -> None:
    """InputError for the first of ``flags`` (dest -> flag as typed) given: ``FLAG: why``."""
    for dest, flag in flags.items():
        if given(args, dest):
            raise InputError(f"{flag}: {why}")


# -- output paths ---------------------------------------------------------------------------------
def writable(path, flag: str) -> None:
    """Refuse an output path that cannot be created or overwritten (without creating it)."""
    p = Path(path)
    if str(path) == "" or p.is_dir():
        raise InputError(f"{flag} {str(path)!r}: is a directory, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise InputError(f"{flag} {str(path)!r}: no such directory {str(parent)!r}")
    if not parent.is_dir():
        raise InputError(f"{flag} {str(path)!r}: {str(parent)!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise InputError(f"{flag} {str(path)!r}: permission denied")


def log_formats() -> dict[str, str]:
    """Log extensions this program writes: candump ``.log`` itself, others through python-can."""
    out = {".log": "candump"}
    try:
        from can.io.logger import MESSAGE_WRITERS
        out.update({ext: cls.__name__ for ext, cls in MESSAGE_WRITERS.items() if ext != ".log"})
    except ImportError:  # pragma: no cover
        out.update({".asc": "ASCWriter", ".blf": "BLFWriter"})
    if ".mf4" in out:
        import importlib.util

        if importlib.util.find_spec("asammdf") is None:
            del out[".mf4"]  # python-can writes MF4 only with asammdf installed
    return out


def log_path(path, flag: str = "--log") -> None:
    """A log to record: writable, and of a format something writes (``.gz`` compressed too)."""
    writable(path, flag)
    name = Path(path).name.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    ext = os.path.splitext(name)[1]
    fmts = log_formats()
    if ext not in fmts:
        raise InputError(f"{flag} {str(path)!r}: unknown log format {ext or '(no extension)'!r} "
                         f"(writes: {', '.join(sorted(fmts))})")


def picture_path(path, flag: str = "--png") -> None:
    """A picture to draw: writable, and of a format matplotlib writes (no extension: PNG)."""
    writable(path, flag)
    ext = Path(path).suffix.lower().lstrip(".")
    if not ext:
        return
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    if ext not in kinds:
        raise InputError(f"{flag} {str(path)!r}: unknown picture format '.{ext}' "
                         f"(matplotlib writes: {', '.join(sorted(kinds))})")


# -- fault specs ----------------------------------------------------------------------------------
def fault_layer(spec: str, seed: int | None, flag: str = "--faults"):
    """The parsed layer of ``spec`` (node events: those the harness applies,
    ``bus.fault_spec.HARDWARE_EVENTS``); InputError."""
    from bus.fault_spec import FaultSpecError, parse_fault_spec

    try:
        layer = parse_fault_spec(spec, seed=seed)
    except FaultSpecError as e:
        raise InputError(f"{flag}: {e}") from None
    if not (layer.rules or getattr(layer, "rx_rules", None) or getattr(layer, "events", None)
            or getattr(layer, "extra", None)):
        raise InputError(f"{flag} {spec!r}: no fault item: it would inject nothing (leave "
                         f"{flag} out for a run without faults)")
    return layer


def fault_warnings(layer, links: int, ports=("host",), flag: str = "--faults") -> list[str]:
    """:func:`bus.fault_spec.check_fault_layer` against a chain of ``links`` links; InputError
    for a rule that can never match anything, warnings otherwise."""
    from bus.fault_spec import FaultSpecError, check_fault_layer

    try:
        return check_fault_layer(layer, links=links, ports=ports)
    except FaultSpecError as e:
        raise InputError(f"{flag}: {e}") from None


# -- per command -----------------------------------------------------------------------------
def _real_bus(args) -> bool:
    return given(args, "interface") or given(args, "channel")


def refuse_fd(args) -> None:
    """CAN FD is refused on every bus, simulated or real: the protocol is classic CAN."""
    if getattr(args, "fd", False) or getattr(args, "data_bitrate", None):
        raise InputError("CAN FD is not supported: the chainfold protocol is classic CAN "
                         "(29-bit IDs, at most 8 data bytes, see docs/protocol.md)")


def bus_bitrate(args) -> None:
    """-b/--bitrate of a real interface: a positive number of bit/s (python-can's virtual
    interface takes any; a controller would be misconfigured)."""
    b = getattr(args, "bitrate", None)
    if b is not None and b <= 0:
        raise InputError(f"-b/--bitrate {b}: must be a positive number of bit/s")


def check_run_args(args) -> None:
    """``chainfold run``: everything that can be checked before the shape or plan is read."""
    refuse_fd(args)
    if _real_bus(args):
        bus_bitrate(args)
    if args.links is not None and args.links < 1:
        raise InputError(f"--links {args.links}: must be at least 1")
    if args.session is not None:
        session(args.session)
    if given(args, "bitrate") and not _real_bus(args):
        lo, hi = SIM_BITRATE
        if not lo <= args.bitrate <= hi:
            raise InputError(f"-b/--bitrate {args.bitrate}: the simulated bus runs at "
                             f"{lo}..{hi} bit/s")
    if args.no_verify and not args.plan:
        raise InputError("--no-verify: only a --plan file is checked before folding (a plan "
                         "made here comes from the planner)")
    if args.plan and args.l is not None:
        raise InputError("-l applies to planning a shape, not to --plan")
    if args.online:
        refuse_given(args, {"plan": "--plan"}, "--online folds a shape found by the sensors, "
                                              "not a plan")
        refuse_given(args, {"session": "--session"}, "the online host has no plan session to "
                                                     "number")
        refuse_given(args, {"realtime": "--realtime", "interface": "-i/--interface",
                            "channel": "-c/--channel"},
                     "--online runs on the simulated bus in virtual time only (for now)")
        if args.l is None:
            raise InputError("--online needs -l/--link-length: the chain's link length is the "
                             "hardware's (an online fold does not know the shape)")
        if getattr(args, "base", None) is not None:
            from chainfold.sim.online import parse_base
            try:
                parse_base(args.base)
            except ValueError as e:
                raise InputError(str(e)) from None
    elif getattr(args, "base", None) is not None:
        raise InputError("--base: places the base of an online fold (--online); a plan "
                         "carries its own base pose")
    if _real_bus(args):
        refuse_given(args, {"faults": "--faults", "seed": "--seed"},
                     "faults are injected by the simulated bus only, not on a real interface")
    else:
        refuse_given(args, REAL_BUS_OPTIONS, "applies to a real interface (-i/-c), not to "
                                             "the simulated bus")
    if args.log:
        log_path(args.log)
    if args.report:
        writable(args.report, "--report")
    if args.png:
        picture_path(args.png)
    if args.faults is not None:
        fault_layer(args.faults, args.seed)
    args.seed = 0 if args.seed is None else args.seed
    args.session = 1 if args.session is None else args.session


RECOVER_REFUSES = {"shape": "SHAPE", "plan": "--plan", "l": "-l/--link-length",
                   "no_verify": "--no-verify", "session": "--session", "wait": "--wait",
                   "timeout": "--timeout"}


def check_host_args(args) -> None:
    """``chainfold host`` (and ``host --recover``)."""
    bus_bitrate(args)
    if getattr(args, "recover", False):
        refuse_given(args, RECOVER_REFUSES, "--recover folds nothing: it asks the chain as it "
                                            "is (each link says the session it holds)")
        if args.links is not None and args.links < 1:
            raise InputError(f"--links {args.links}: must be at least 1")
        from bus.protocol import NODE_MASK
        if args.links is not None and args.links > NODE_MASK:
            raise InputError(f"--links {args.links}: node numbers are 1..{NODE_MASK}")
    elif getattr(args, "links", None) is not None and not getattr(args, "online", False):
        raise InputError("--links: applies to --recover and --online (a fold has its plan's "
                         "links)")
    args.session = session(1 if args.session is None else args.session)
    args.wait = 10.0 if args.wait is None else args.wait
    if args.plan and args.shape:
        raise InputError(f"{args.shape}: the host has no boundary sensors; with --plan the "
                         f"region under them goes to the fleet (chainfold fleet --shape)")
    if args.plan and args.l is not None:
        raise InputError("-l applies to planning a shape, not to --plan")
    if args.no_verify and not args.plan:
        raise InputError("--no-verify: only a --plan file is checked before folding")
    if args.timeout is not None:
        number(args.timeout, "--timeout", lo=0, lo_open=True)
    number(args.wait, "--wait", lo=0)
    if args.log:
        log_path(args.log)
    if args.report:
        writable(args.report, "--report")


def check_fleet_args(args) -> None:
    """``chainfold fleet`` (the plan's own link count is checked when it is read)."""
    from chainfold.size_guard import check_simulated_links

    bus_bitrate(args)
    if args.links is not None:
        if args.links < 1:
            raise InputError(f"--links {args.links}: must be at least 1")
        check_simulated_links(args.links, f"--links {args.links}")
    if args.link_length is not None:
        number(args.link_length, "-l/--link-length", lo=0, lo_open=True)
    if args.duration is not None:
        number(args.duration, "--duration", lo=0, lo_open=True)
    if args.no_verify and not args.plan:
        raise InputError("--no-verify: only a --plan file is checked")
    if args.report:
        writable(args.report, "--report")


RECONSTRUCT_ONLY = {"session": "--session", "snap": "--snap", "output": "-o/--output",
                    "verify": "--verify", "png": "--png"}
REINJECT_ONLY = {"shape": "--shape", "links": "--links", "time_offset": "--time-offset",
                 "tail": "--tail", "faults": "--faults", "seed": "--seed",
                 "segment_size": "--segment-size"}
EITHER = {"plan": "--plan", "link_length": "-l/--link-length", "base": "--base",
          "frames": "--frames"}


def check_replay_args(args) -> None:
    """``chainfold replay``."""
    from chainfold.size_guard import check_simulated_links

    if args.bitrate is not None and args.bitrate <= 0:
        raise InputError(f"--bitrate {args.bitrate}: must be positive")
    if args.window is not None:
        number(args.window, "--window", lo=MIN_WINDOW_S)
    if args.no_summary:
        refuse_given(args, {"window": "--window"}, "the bus load window is the summary's "
                                                   "(--no-summary)")
        if not args.reinject:
            refuse_given(args, {"bitrate": "--bitrate"}, "the bit rate is the summary's and "
                                                         "--reinject's (--no-summary)")
    if args.log == "-" and args.fmt not in (None, "candump"):
        raise InputError(f"--format {args.fmt}: standard input ('-') is read as candump")
    if args.summary and args.no_summary:
        raise InputError("--summary and --no-summary: choose one")
    if args.summary and args.frames:
        raise InputError("--summary and --frames: --summary prints no frames")
    if not args.reconstruct:
        refuse_given(args, RECONSTRUCT_ONLY, "applies to --reconstruct")
    if not args.reinject:
        refuse_given(args, REINJECT_ONLY, "applies to --reinject")
    if not (args.reconstruct or args.reinject):
        refuse_given(args, EITHER, "applies to --reconstruct or --reinject")
    if args.link_length is not None:
        number(args.link_length, "-l/--link-length", lo=0, lo_open=True)
    if args.base:
        parts = args.base.split(",")
        if len(parts) != 3:
            raise InputError(f"--base {args.base!r}: expected X,Y,DEG")
        for v in parts:
            number(v, f"--base {args.base!r}:")
    if args.session is not None:
        session(args.session, lo=0)
    if args.links is not None:
        if args.links < 1:
            raise InputError(f"--links {args.links}: must be at least 1")
        check_simulated_links(args.links, f"--links {args.links}")
    if args.time_offset is not None:
        number(args.time_offset, "--time-offset")
    size = getattr(args, "segment_size", None)
    if size is not None and size != 0 and size < 2:
        raise InputError(f"--segment-size {size}: a segment carries at least 2 nodes, or 0 "
                         f"for one flat bus")
    if args.tail is not None:
        number(args.tail, "--tail", lo=0)
    if args.output:
        writable(args.output, "-o/--output")
    if args.png:
        picture_path(args.png)
    if args.faults is not None:
        layer = fault_layer(args.faults, args.seed)
        if args.links is not None:
            fault_warnings(layer, args.links, ports=("replay-host",))
    args.tail = 0.01 if args.tail is None else args.tail
    args.seed = 0 if args.seed is None else args.seed
    from bus.protocol import DEFAULT_BITRATE
    args.bitrate = DEFAULT_BITRATE if args.bitrate is None else args.bitrate
    args.window = 0.1 if args.window is None else args.window


def check_plan_args(args) -> None:
    """``chainfold plan``: the lattice angle and the outputs, before the planning."""
    a = args.angle
    if a is not None and not (math.isfinite(a) and -360.0 <= a <= 360.0):
        raise InputError(f"--angle {a:g}: must be a number of degrees in -360..360")
    if args.output:
        writable(args.output, "-o/--output")
    for flag in ("png", "svg"):
        if getattr(args, flag):
            picture_path(getattr(args, flag), f"--{flag}")


def check_verify_args(args) -> None:
    """``chainfold verify``: the outputs, and a nonrigid allowance that means something."""
    if args.max_nonrigid < 0:
        raise InputError(f"--max-nonrigid {args.max_nonrigid}: must be >= 0")
    for flag in ("png", "svg"):
        if getattr(args, flag):
            picture_path(getattr(args, flag), f"--{flag}")

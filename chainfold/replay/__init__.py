"""``chainfold replay LOG``: decode, summarise, reconstruct and re-inject recorded bus logs.

Pieces (all streaming: a log is read one frame at a time):

* :mod:`.reader`      ``LogSource``: candump ``.log`` (via :func:`bus.logs.parse_candump_line`),
  ``.asc`` / ``.blf`` (python-can), malformed lines counted with their line numbers;
* :mod:`.decode`      ``Decoder``: message / error frame / not ours, human lines and JSON;
* :mod:`.bits`        exact frame lengths (fast, equal to ``bus.simbus.frame_bits``);
* :mod:`.summary`     ``Summary``: per message / node, bus load windows, retransmissions, ...;
* :mod:`.reconstruct` ``Reconstructor``: the fold from FOLD_DONE frames -> chainfold.plan/1;
* :mod:`.reinject`    host frames of the log to a fresh simulated fleet, answers compared.

See docs/replay.md.
"""
from __future__ import annotations

from .decode import Decoder, Item, describe_error
from .reader import LogFormatError, LogOpenError, LogSource
from .reconstruct import BasePose, Reconstruction, Reconstructor
from .summary import Summary

__all__ = [
    "BasePose",
    "Decoder",
    "Item",
    "LogFormatError",
    "LogOpenError",
    "LogSource",
    "Reconstruction",
    "Reconstructor",
    "Summary",
    "describe_error",
    "scan",
]


def scan(path, *, strict: bool = False, bitrate: int = 1_000_000, window: float = 0.1,
         reconstruct: bool = False, on_frame=None, on_error=None, fmt: str | None = None):
    """One pass over a log: ``(summary, reconstructor or None, source)``.

    ``on_frame(lineno, frame, item)`` is called for every frame (e.g. to print it). A log of
    a segmented network (several interfaces, :mod:`.network`) is read as the chain sent it:
    the copies the gateways forwarded are counted per interface (``summary.segments``) and
    in ``summary.copies``, and passed on to nobody else."""
    from .network import ForwardedCopies, SegmentLoads
    dec = Decoder()
    summ = Summary(bitrate, window)
    segments = summ.segments = SegmentLoads(bitrate, window)
    copies = ForwardedCopies()
    rec = Reconstructor() if reconstruct else None

    def err(e):
        summ.add_malformed(e)
        if on_error is not None:
            on_error(e)

    src = LogSource(path, strict=strict, fmt=fmt, on_error=err)
    classify = dec.classify
    add = summ.add
    host = dec.host_fns
    radd = rec.add if rec is not None else None
    seg_add = segments.add
    is_copy = copies.is_copy
    for lineno, f in src:
        seg_add(f)
        it = classify(f)
        if it.kind == "msg" and is_copy(f):
            summ.copies += 1
            continue
        add(f, it, host)
        if radd is not None:
            radd(f, it)
        if on_frame is not None:
            on_frame(lineno, f, it)
    return summ, rec, src

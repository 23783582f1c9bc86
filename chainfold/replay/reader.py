"""Streaming log input for ``chainfold replay``: candump ``.log`` (our reader), ``.asc`` / ``.blf``
(python-can's readers), one frame at a time.

candump lines go through :func:`bus.logs.parse_candump_line` (it already handles what
python-can's reader gets wrong: error frames by CAN_ERR_FLAG whatever their class, ``.``
separators, ``_E`` length suffixes, ``##`` FD with a flags nibble, ``R``/``R<dlc>`` remote
frames, 3-digit standard and 8-digit extended IDs). This wrapper adds what a replay needs:
line numbers on every frame, lenient mode that counts and reports malformed lines without
keeping them all (only the first ``keep_errors``), ``-`` for standard input, gzip-compressed
logs (``run.log.gz``, ``x.asc.gz``, or any file that starts with the gzip magic), and a clear
:class:`LogOpenError` for a missing or unreadable file.

Frames from python-can's readers are checked as a CAN controller would have them
(:func:`bus.logs.frame_problem`): python-can hands back what a file says, e.g. an 11-bit frame
with ID 0x4444444 and DLC 51 from its own ``test_CanMessage.blf``. Such a record is malformed:
counted and reported with its ordinal, fatal with ``strict``, never passed on.
"""
from __future__ import annotations

import gzip
import io
import math
import os
import re
import sys
from collections.abc import Callable, Iterator

from bus.frame import Frame
from bus.logs import LogFormatError, frame_problem, parse_candump_line

__all__ = ["LogFormatError", "LogOpenError", "LogSource", "detect_format", "parse_line"]

# the common line, "(1700000000.000100) can0 00300007#E370170100": parsed here directly; any
# other form (error flag, FD, remote, '.', '_X', direction flags, odd spacing, errors) goes
# to bus.logs.parse_candump_line, so both give the same frames (tests check it)
_FAST = re.compile(r"\((\d{1,14}\.\d+)\) (\S+) ([0-9A-Fa-f]{8}|[0-9A-Fa-f]{3})"
                   r"#((?:[0-9A-Fa-f]{2}){0,8})\n?")


def parse_line(line: str, lineno: int = 0, _fast=_FAST.fullmatch, _slow=parse_candump_line):
    """One candump line -> Frame (None for a blank line); LogFormatError if malformed."""
    m = _fast(line)
    if m is not None:
        ts, ch, ident, data = m.groups()
        arb = int(ident, 16)
        if len(ident) == 8:
            if arb < 0x20000000:
                return Frame(arb, bytes.fromhex(data), timestamp=float(ts), channel=ch)
        elif arb <= 0x7FF:
            return Frame(arb, bytes.fromhex(data), is_extended=False, timestamp=float(ts),
                         channel=ch)
    return _slow(line, lineno)


class LogOpenError(OSError):
    """The log cannot be opened or read (one-line message)."""


GZIP_MAGIC = b"\x1f\x8b"


def is_compressed(path: str) -> bool:
    """A ``.gz`` name, or a file that starts with the gzip magic."""
    if path == "-":
        return False
    if path.lower().endswith(".gz"):
        return True
    try:
        with open(path, "rb") as fh:
            return fh.read(2) == GZIP_MAGIC
    except OSError:
        return False


#: python-can's reader class of each format (``--format``)
_READERS = {"asc": "ASCReader", "blf": "BLFReader", "csv": "CSVReader", "trc": "TRCReader",
            "db": "SqliteReader", "mf4": "MF4Reader"}


def detect_format(path: str) -> str:
    """``candump`` | ``asc`` | ``blf`` | other python-can extension, by extension (else candump);
    a ``.gz`` suffix is looked through (``x.asc.gz`` is ``asc``)."""
    if path == "-":
        return "candump"
    low = path.lower()
    if low.endswith(".gz"):
        low = low[:-3]
    for ext, fmt in ((".log", "candump"), (".asc", "asc"), (".blf", "blf"), (".csv", "csv"),
                     (".trc", "trc"), (".mf4", "mf4"), (".db", "db")):
        if low.endswith(ext):
            return fmt
    return "candump"


class LogSource:
    """Iterate ``(lineno, Frame)`` over a log, streaming.

    ``lineno`` is the 1-based line of a candump file, the frame's ordinal for python-can formats.
    ``strict``: a malformed line raises :class:`LogFormatError`; otherwise it is counted in
    ``n_errors``, the first ``keep_errors`` are kept in ``errors`` and ``on_error(err)`` is
    called for each (e.g. to print it).
    """

    def __init__(self, path: str, strict: bool = False, fmt: str | None = None,
                 on_error: Callable[[LogFormatError], None] | None = None, keep_errors: int = 100):
        self.path = str(path)
        self.fmt = fmt or detect_format(self.path)
        self.compressed = False
        self.strict = strict
        self.on_error = on_error
        self.keep_errors = keep_errors
        self.errors: list[LogFormatError] = []
        self.n_errors = 0
        self.lines = 0
        self.frames = 0
        if self.path != "-":
            if not os.path.exists(self.path):
                raise LogOpenError(f"cannot read {self.path}: no such file")
            if os.path.isdir(self.path):
                raise LogOpenError(f"cannot read {self.path}: is a directory")
            if not os.access(self.path, os.R_OK):
                raise LogOpenError(f"cannot read {self.path}: permission denied")
            self.compressed = is_compressed(self.path)

    def _error(self, err: LogFormatError) -> None:
        if self.strict:
            raise err
        self.n_errors += 1
        if len(self.errors) < self.keep_errors:
            self.errors.append(err)
        if self.on_error is not None:
            self.on_error(err)

    def __iter__(self) -> Iterator[tuple[int, Frame]]:
        if self.fmt == "candump":
            return self._candump()
        return self._python_can()

    def _candump(self) -> Iterator[tuple[int, Frame]]:
        if self.path == "-":
            fh = io.TextIOWrapper(sys.stdin.buffer, encoding="ascii", errors="replace")
            own = False
        else:
            try:
                if self.compressed:
                    fh = gzip.open(self.path, "rt", encoding="ascii", errors="replace")
                else:
                    fh = open(self.path, encoding="ascii", errors="replace", newline=None)
            except OSError as e:
                raise LogOpenError(f"cannot read {self.path}: {e.strerror or e}") from None
            own = True
        parse = parse_line
        try:
            lineno = 0
            try:
                for lineno, line in enumerate(fh, 1):
                    try:
                        f = parse(line, lineno)
                    except LogFormatError as e:
                        self._error(e)
                        continue
                    if f is not None:
                        self.frames += 1
                        yield lineno, f
            except (OSError, EOFError) as e:  # a truncated or corrupt gzip stream too
                raise LogOpenError(f"cannot read {self.path}: "
                                   f"{getattr(e, 'strerror', None) or e}") from None
            finally:
                self.lines = lineno
        finally:
            if own:
                fh.close()

    def _python_can(self) -> Iterator[tuple[int, Frame]]:
        import can
        try:
            if self.compressed and not self.path.lower().endswith(".gz"):
                raise ValueError("compressed (gzip): name it with .gz for python-can's readers")
            cls = None if self.compressed else getattr(can, _READERS.get(self.fmt, ""), None)
            # the format asked for, whatever the file's name (can.LogReader goes by the name)
            reader = can.LogReader(self.path) if cls is None else cls(self.path)
        except Exception as e:  # unknown extension, bad header
            raise LogOpenError(f"cannot read {self.path} as {self.fmt}: {_first_line(e)}") \
                from None
        n = 0
        it = iter(reader)
        try:
            while True:
                try:
                    m = next(it)
                except StopIteration:
                    break
                except Exception as e:  # python-can cannot resume after a bad record
                    if n == 0:  # not even one record: not this format at all
                        raise LogOpenError(f"cannot read {self.path} as {self.fmt}: "
                                           f"{_first_line(e)}") from None
                    err = LogFormatError(n + 1, "", f"{self.fmt} reader stopped: "
                                         f"{_first_line(e)}", "record")
                    self._error(err)
                    break
                n += 1
                arb = m.arbitration_id
                if m.is_error_frame:
                    arb &= 0x1FFFFFFF
                problem = frame_problem(arb, bool(m.is_extended_id), bool(m.is_remote_frame),
                                        bool(m.is_fd), bool(m.is_error_frame), int(m.dlc),
                                        len(m.data))
                if problem is None and not (math.isfinite(m.timestamp) and
                                            abs(m.timestamp) < 1e15):
                    problem = f"bad timestamp {m.timestamp!r}"
                if problem is not None:
                    self._error(LogFormatError(n, _describe(m), problem, "record"))
                    continue
                self.frames += 1
                data = bytes(min(m.dlc, 8)) if m.is_remote_frame else bytes(m.data)
                yield n, Frame(arb, data, is_extended=bool(m.is_extended_id),
                               is_remote=bool(m.is_remote_frame), is_error=bool(m.is_error_frame),
                               is_fd=bool(m.is_fd), timestamp=float(m.timestamp),
                               channel=None if m.channel is None else str(m.channel))
        finally:
            self.lines = n
            stop = getattr(reader, "stop", None)
            if stop:
                stop()


def _describe(m) -> str:
    """A python-can message as a short line for error messages (the record, not a file line)."""
    ident = f"{m.arbitration_id:08X}" if m.is_extended_id else f"{m.arbitration_id:03X}"
    kind = "error" if m.is_error_frame else "remote" if m.is_remote_frame else \
        "fd" if m.is_fd else "data"
    return f"{kind} frame ID {ident} DLC {m.dlc} data {bytes(m.data[:8]).hex().upper()}"


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__

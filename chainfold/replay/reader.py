"""Streaming log input for ``chainfold replay``: candump ``.log`` (our reader), ``.asc`` / ``.blf``
(python-can's readers), one frame at a time.

candump lines go through :func:`bus.logs.parse_candump_line` (it already handles what
python-can's reader gets wrong: error frames by CAN_ERR_FLAG whatever their class, ``.``
separators, ``_E`` length suffixes, ``##`` FD with a flags nibble, ``R``/``R<dlc>`` remote
frames, 3-digit standard and 8-digit extended IDs). This wrapper adds what a replay needs:
line numbers on every frame, lenient mode that counts and reports malformed lines without
keeping them all (only the first ``keep_errors``), ``-`` for standard input, and a clear
:class:`LogOpenError` for a missing or unreadable file.
"""
from __future__ import annotations

import io
import os
import re
import sys
from typing import Callable, Iterator

from bus.frame import Frame
from bus.logs import LogFormatError, parse_candump_line

__all__ = ["LogSource", "LogOpenError", "LogFormatError", "detect_format", "parse_line"]

# the common line, "(1700000000.000100) can0 00300007#E370170100": parsed here directly; any
# other form (error flag, FD, remote, '.', '_X', direction flags, odd spacing, errors) goes
# to bus.logs.parse_candump_line, so both give the same frames (tests check it)
_FAST = re.compile(r"\((\d+\.\d+)\) (\S+) ([0-9A-Fa-f]{8}|[0-9A-Fa-f]{3})#((?:[0-9A-Fa-f]{2}){0,8})\n?")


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


def detect_format(path: str) -> str:
    """``candump`` | ``asc`` | ``blf`` | other python-can extension, by extension (else candump)."""
    if path == "-":
        return "candump"
    low = path.lower()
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
                fh = open(self.path, "r", encoding="ascii", errors="replace", newline=None)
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
            except OSError as e:
                raise LogOpenError(f"cannot read {self.path}: {e.strerror or e}") from None
            finally:
                self.lines = lineno
        finally:
            if own:
                fh.close()

    def _python_can(self) -> Iterator[tuple[int, Frame]]:
        import can
        try:
            reader = can.LogReader(self.path)
        except Exception as e:  # unknown extension, bad header
            raise LogOpenError(f"cannot read {self.path}: {e}") from None
        n = 0
        it = iter(reader)
        try:
            while True:
                try:
                    m = next(it)
                except StopIteration:
                    break
                except Exception as e:  # python-can cannot resume after a bad record
                    err = LogFormatError(n + 1, "", f"{self.fmt} reader stopped: {e}")
                    self._error(err)
                    break
                n += 1
                self.frames += 1
                arb = m.arbitration_id
                if m.is_error_frame:
                    arb &= 0x1FFFFFFF
                data = bytes(m.dlc) if m.is_remote_frame else bytes(m.data)
                yield n, Frame(arb, data, is_extended=bool(m.is_extended_id),
                               is_remote=bool(m.is_remote_frame), is_error=bool(m.is_error_frame),
                               is_fd=bool(m.is_fd), timestamp=float(m.timestamp),
                               channel=None if m.channel is None else str(m.channel))
        finally:
            self.lines = n
            stop = getattr(reader, "stop", None)
            if stop:
                stop()

"""Record any bus (simulated or python-can) to candump ``.log`` / ``.asc`` / ``.blf``, read back.

    rec = LogRecorder(bus, "run.log")   # taps the bus: every frame on the wire, error frames too
    ...
    rec.close()
    for frame in read_log("run.log"): ...

Timestamps are the loop's clock plus an epoch, as candump's are wall-clock time: on the virtual
clock of a simulation the fixed :data:`SIM_LOG_EPOCH` (so that a seeded run logs the same
stamps every time), in real time the wall clock. Tools that assume epoch stamps then read our
logs right: can-utils' ``log2asc`` (Debian's 2020.11) writes a ``date`` banner and shifts the
times whenever the seconds restart near 0.
``.log`` is written and read by this module (streaming, one line at a time, so logs of millions
of frames never load whole); other extensions go through python-can's writers and readers
(``can.Logger`` / ``can.LogReader``).

The candump reader reads every form can-utils' ``lib.h`` documents and handles what python-can's
gets wrong (``shared/notes/can-facts.md``): error frames by the CAN_ERR_FLAG bit (0x20000000)
whatever their class bits, ``.`` byte separators anywhere between bytes, ``_X`` length-code
suffixes of 8-byte frames (``R8_X`` on remote frames), ``##`` CAN FD frames with their flags
nibble, remote frames ``R`` / ``R<dlc>``, nanosecond timestamps, trailing direction flags
(``R``/``T``) written by ``asc2log``; a CAN XL line is a malformed line that says so. IDs
written with 8 digits are extended, 3 digits standard. A malformed line raises
:class:`LogFormatError` with its line number (or, with ``strict=False``, is skipped and listed in
``reader.errors``).
"""
from __future__ import annotations

import io
import math
import os
from collections.abc import Iterator
from typing import IO, Any

from .frame import Frame

#: the start of every simulated (virtual-time) log: 2001-09-09 01:46:40 UTC, 10^9 s, which no
#: capture of a real bus made now can be mistaken for; ``chainfold run --log-epoch`` sets another
SIM_LOG_EPOCH = 1_000_000_000.0
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CAN_SFF_MASK = 0x7FF
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_HEX = frozenset("0123456789abcdefABCDEF")


def frame_problem(arb: int, extended: bool, remote: bool, fd: bool, error: bool, dlc: int,
                  n_data: int) -> str | None:
    """Why a frame read from a log cannot have been on a CAN bus, or None if it can: an ID
    beyond its format (11-bit above 0x7FF, 29-bit above 0x1FFFFFFF), a classic frame with
    more than 8 data bytes or a DLC that no controller sends, a CAN FD length that is not one
    of FD's. A classic DLC of 9..15 means 8 bytes (python-can may hand it back as the FD length
    of that code, 12..64: accepted with 8 bytes). Error frames carry their class bits in the
    ID: only the data count is checked. (Vector logs classic remote frames as CANFD events:
    python-can reads them as remote FD frames, which are kept as remote frames.)"""
    if n_data < 0 or dlc < 0:
        return "negative length"
    if error:
        return None if n_data <= 8 else f"error frame with {n_data} data bytes"
    if extended:
        if arb > CAN_EFF_MASK or arb < 0:
            return f"29-bit identifier 0x{arb:X} out of range"
    elif arb > CAN_SFF_MASK or arb < 0:
        return f"11-bit identifier 0x{arb:X} out of range (a standard ID is at most 0x7FF)"
    if fd and not remote:
        if n_data not in FD_LENGTHS:
            return f"CAN FD frame of {n_data} bytes (not a CAN FD length)"
        return None
    if n_data > 8:
        return f"classic CAN frame with {n_data} data bytes (at most 8)"
    if dlc > 8 and not (dlc <= 15 or dlc in FD_LENGTHS):
        return f"DLC {dlc} on a classic CAN frame"
    if not remote and n_data != min(dlc, 8):
        return f"DLC {dlc} but {n_data} data bytes"
    return None


class LogFormatError(ValueError):
    """A line of a log that is not a valid frame. ``lineno`` is 1-based; ``unit`` says what it
    counts: ``line`` (text logs), ``record`` (a python-can reader's n-th frame)."""

    def __init__(self, lineno: int, line: str, reason: str, unit: str = "line"):
        super().__init__(f"{unit} {lineno}: {reason}: {line.strip()!r}")
        self.lineno = lineno
        self.line = line
        self.reason = reason
        self.unit = unit

    @property
    def where(self) -> str:
        """``line 17`` / ``record 3``."""
        return f"{self.unit} {self.lineno}"


# -- candump format ---------------------------------------------------------------------------
def format_stamp(t: float, offset: float = 0.0) -> str:
    """``t + offset`` with 6 decimals. A whole-second ``offset`` (an epoch) is added to the
    decimal text, so the microseconds are those of ``t`` itself: a float sum near 10^9 s
    would round some of them the other way (its resolution there is 0.12 us)."""
    if t >= 0 and offset == int(offset) and offset >= 0:
        whole, _, frac = f"{t:.6f}".partition(".")
        return f"{int(whole) + int(offset)}.{frac}"
    return f"{t + offset:.6f}"


def format_candump(frame: Frame, channel: str = "can0", time_offset: float = 0.0) -> str:
    """One candump ``-l`` line (no newline)."""
    if frame.is_error:
        ident = f"{(frame.arbitration_id & CAN_EFF_MASK) | CAN_ERR_FLAG:08X}"
        body = "#" + frame.data.hex().upper()
    else:
        ident = (f"{frame.arbitration_id:08X}" if frame.is_extended
                 else f"{frame.arbitration_id:03X}")
        if frame.is_remote:
            body = "#R" + (str(len(frame.data)) if frame.data else "")
        elif frame.is_fd:
            body = "##0" + frame.data.hex().upper()
        else:
            body = "#" + frame.data.hex().upper()
    return f"({format_stamp(frame.timestamp, time_offset)}) {channel} {ident}{body}"


def parse_candump_line(line: str, lineno: int = 0) -> Frame | None:
    """Parse one candump ``.log`` line; None for a blank line; LogFormatError if malformed."""
    s = line.strip()
    if not s:
        return None
    parts = s.split()
    if len(parts) < 3:
        raise LogFormatError(lineno, line, "expected '(timestamp) interface frame'")
    ts_s, chan, tok = parts[0], parts[1], parts[2]
    if len(parts) > 3 and not (len(parts) == 4 and parts[3] in ("R", "T")):
        raise LogFormatError(lineno, line, "unexpected trailing fields")
    if not (ts_s.startswith("(") and ts_s.endswith(")")):
        raise LogFormatError(lineno, line, "timestamp must be in parentheses")
    try:
        ts = float(ts_s[1:-1])
    except ValueError:
        raise LogFormatError(lineno, line, "bad timestamp") from None
    if not math.isfinite(ts):  # (nan), (inf), (1e400)
        raise LogFormatError(lineno, line, "timestamp is not a finite number")
    if not 0.0 <= ts < 1e15:  # negative times and times past year 33658 are not candump's
        raise LogFormatError(lineno, line, "bad timestamp")
    if "#" not in tok:
        raise LogFormatError(lineno, line, "no '#' in frame")
    ident, _, rest = tok.partition("#")
    if len(ident) == 5 and set(ident) <= _HEX and rest.count(":") == 2 and "#" in rest:
        raise LogFormatError(lineno, line, "CAN XL frame: not read (chainfold reads classic "
                             "CAN and CAN FD)")
    if not ident or not set(ident) <= _HEX:
        raise LogFormatError(lineno, line, "bad identifier")
    if len(ident) == 3:
        ext = False
    elif len(ident) == 8:
        ext = True
    else:
        raise LogFormatError(lineno, line, "identifier must have 3 or 8 hex digits")
    raw_id = int(ident, 16)
    is_error = ext and bool(raw_id & CAN_ERR_FLAG)
    if ext and raw_id > (CAN_EFF_MASK | CAN_ERR_FLAG):
        raise LogFormatError(lineno, line, "identifier out of range")
    arb = raw_id & CAN_EFF_MASK
    if not ext and arb > CAN_SFF_MASK:
        raise LogFormatError(lineno, line, "standard identifier out of range")
    if "#" in rest and not rest.startswith("#"):
        raise LogFormatError(lineno, line, "CAN XL or malformed frame")
    if rest.startswith("#"):  # CAN FD: ##<flags><data>
        body = rest[1:]
        if not body or body[0] not in _HEX:
            raise LogFormatError(lineno, line, "CAN FD frame needs a flags nibble")
        data = _hex_data(body[1:], lineno, line)
        if len(data) not in FD_LENGTHS:
            raise LogFormatError(lineno, line, "invalid CAN FD length")
        return Frame(arb, data, is_extended=ext, is_fd=True, is_error=is_error, timestamp=ts,
                     channel=chan)
    if rest[:1] in ("R", "r"):
        dlc_s = rest[1:]
        if dlc_s.startswith("8_") and len(dlc_s) == 3 and dlc_s[2] in "9ABCDEFabcdef":
            dlc_s = "8"  # length 8 with its DLC code 9..15 (len8_dlc)
        if dlc_s and not (len(dlc_s) == 1 and dlc_s in "012345678"):
            raise LogFormatError(lineno, line, "bad remote frame length")
        return Frame(arb, bytes(int(dlc_s or 0)), is_extended=ext, is_remote=True,
                     is_error=is_error, timestamp=ts, channel=chan)
    body = rest
    if "_" in body:  # length-code suffix of 8-byte frames: 1122334455667788_E
        body, _, dlc_s = body.partition("_")
        if len(dlc_s) != 1 or dlc_s not in "9ABCDEFabcdef":
            raise LogFormatError(lineno, line, "bad length suffix")
    data = _hex_data(body, lineno, line)
    if len(data) > 8:
        raise LogFormatError(lineno, line, "classic CAN frame longer than 8 bytes")
    if "_" in rest and len(data) != 8:
        raise LogFormatError(lineno, line, "length suffix on a frame shorter than 8 bytes")
    return Frame(arb, data, is_extended=ext, is_error=is_error, timestamp=ts, channel=chan)


def _hex_data(s: str, lineno: int, line: str) -> bytes:
    if "." in s:  # can-utils allows a '.' between any two bytes: 11.2233.44556677.88
        groups = s.split(".")
        if any(not g or len(g) % 2 for g in groups):
            raise LogFormatError(lineno, line, "bad '.' separated data")
        s = "".join(groups)
    if len(s) % 2 or not set(s) <= _HEX:
        raise LogFormatError(lineno, line, "bad data bytes")
    return bytes.fromhex(s)


class CandumpReader:
    """Streams frames from a candump ``.log`` (path or text file object)."""

    def __init__(self, source, strict: bool = True):
        self.source = source
        self.strict = strict
        self.errors: list[LogFormatError] = []
        self.lines = 0

    def __iter__(self) -> Iterator[Frame]:
        own = isinstance(self.source, (str, os.PathLike))
        fh = open(self.source, encoding="ascii", errors="replace") if own else self.source
        try:
            for lineno, line in enumerate(fh, 1):
                self.lines = lineno
                try:
                    f = parse_candump_line(line, lineno)
                except LogFormatError as e:
                    if self.strict:
                        raise
                    self.errors.append(e)
                    continue
                if f is not None:
                    yield f
        finally:
            if own:
                fh.close()


class CandumpWriter:
    """Writes candump ``.log`` lines. Accepts :class:`Frame` objects."""

    def __init__(self, dest, channel: str = "can0", time_offset: float = 0.0):
        self.own = isinstance(dest, (str, os.PathLike))
        self.fh: IO[str] = open(dest, "w", encoding="ascii") if self.own else dest
        self.channel = channel
        self.time_offset = time_offset
        self.count = 0

    def write(self, frame: Frame, channel: str | None = None) -> None:
        self.fh.write(format_candump(frame, channel or self.channel, self.time_offset))
        self.fh.write("\n")
        self.count += 1

    def close(self) -> None:
        if self.own:
            self.fh.close()
        else:
            self.fh.flush()


class _PythonCanWriter:
    """Adapter: Frame -> can.Message -> python-can writer chosen by extension."""

    def __init__(self, path, channel: str, time_offset: float):
        import can
        self._can = can
        self.w = can.Logger(path)
        self.channel = channel
        self.time_offset = time_offset
        self.count = 0

    def write(self, frame: Frame, channel: str | None = None) -> None:
        m = self._can.Message(timestamp=frame.timestamp + self.time_offset,
                              arbitration_id=frame.arbitration_id,
                              is_extended_id=frame.is_extended, is_remote_frame=frame.is_remote,
                              is_error_frame=frame.is_error, is_fd=frame.is_fd,
                              data=frame.data, dlc=len(frame.data),
                              channel=channel or self.channel, check=False)
        self.w.on_message_received(m)
        self.count += 1

    def close(self) -> None:
        self.w.stop()


def open_writer(path, channel: str = "can0", time_offset: float = 0.0):
    """A writer for ``path`` by extension: ``.log`` here, others through python-can."""
    if str(path).lower().endswith(".log"):
        return CandumpWriter(path, channel, time_offset)
    return _PythonCanWriter(path, channel, time_offset)


def read_log(path, strict: bool = True) -> Iterator[Frame]:
    """Frames of a log by extension: ``.log`` with :class:`CandumpReader`, else python-can."""
    if str(path).lower().endswith(".log"):
        yield from CandumpReader(path, strict)
        return
    import can
    for m in can.LogReader(path):
        yield Frame(m.arbitration_id, bytes(m.data), is_extended=m.is_extended_id,
                    is_remote=m.is_remote_frame, is_error=m.is_error_frame, is_fd=m.is_fd,
                    timestamp=m.timestamp, channel=str(m.channel) if m.channel is not None
                    else None)


class LogRecorder:
    """Taps a bus (SimBus or PcanBus: anything with ``add_tap``) and records every frame.

    A network of segments (:class:`bus.segments.Network`: ``buses`` and their ``names``) is
    recorded into one log, each segment as its own interface (``can0``, ``can1``, ... as
    ``candump -l any`` writes), in the order the frames left their wires.

    ``time_offset`` is added to the loop time of every frame: ``"epoch"`` makes it
    ``time.time() - loop.time()`` now, so a real-time run logs wall-clock timestamps as
    candump does; None (the default) is ``"epoch"`` on a real-time loop and
    :data:`SIM_LOG_EPOCH` on the virtual clock (:mod:`bus.clock`, which starts at 0)."""

    def __init__(self, bus: Any, path: str | os.PathLike, channel: str = "can0",
                 time_offset: float | str | None = None):
        if time_offset is None:
            import asyncio

            from .clock import VirtualEventLoop
            virtual = isinstance(asyncio.get_running_loop(), VirtualEventLoop)
            time_offset = SIM_LOG_EPOCH if virtual else "epoch"
        if isinstance(time_offset, str):
            if time_offset != "epoch":
                raise ValueError(f"time_offset {time_offset!r}: a number of seconds or 'epoch'")
            import asyncio
            import time
            time_offset = time.time() - asyncio.get_running_loop().time()
        self.time_offset = float(time_offset)
        self.bus = bus
        self.path = path
        self.writer = open_writer(path, channel, time_offset)
        buses = getattr(bus, "buses", None)
        if buses is not None and len(buses) > 1:
            self._taps = [(b, self._segment_tap(name)) for b, name in zip(buses, bus.names,
                                                                           strict=True)]
        else:
            self._taps = [(buses[0] if buses else bus, self._on_frame)]
        for b, tap in self._taps:
            b.add_tap(tap)
        self.closed = False

    def _on_frame(self, frame: Frame) -> None:
        self.writer.write(frame)

    def _segment_tap(self, name: str):
        write = self.writer.write

        def tap(frame: Frame) -> None:
            write(frame, name)
        return tap

    @property
    def count(self) -> int:
        return self.writer.count

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            for b, tap in self._taps:
                try:
                    b.remove_tap(tap)
                except ValueError:
                    pass
            self.writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def frames_from_text(text: str, strict: bool = True) -> list[Frame]:
    """Parse candump lines from a string (tests, hand-written logs)."""
    return list(CandumpReader(io.StringIO(text), strict))

"""Encode and decode chainfold frames by message name, with the node number in the ID.

The message set comes from ``bus/protocol.dbc`` (loaded once with cantools). Packing and
unpacking are done by precompiled shift/mask tables (all signals are little endian), which is
several times faster than cantools' own encode/decode; tests check both agree bit for bit.

    >>> arb, data = encode("FOLD_DONE", {"Session": 3, "Angle": 60.0, "Turn": 1}, node=7)
    >>> decode(arb, data)
    Decoded(name='FOLD_DONE', node=7, signals={...}, fn=48)

A frame that does not decode raises :class:`DecodeError` (a ``ValueError``) with ``kind`` one of
``unknown_id``, ``bad_length``, ``bad_value``, ``not_data``: callers count it, never crash.
"""
from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping
from importlib import resources
from typing import TYPE_CHECKING, NamedTuple

import cantools

from .frame import Frame

if TYPE_CHECKING:
    import can

from .protocol import (
    FUNCTION_MASK,
    FUNCTION_SHIFT,
    ID_MASK,
    MAX_NODE,
    NODE_MASK,
    TURNS_PER_CHUNK,
    Fn,
)

DBC_PATH = str(resources.files("bus") / "protocol.dbc")
#: decoded frames kept by content (cleared when full): a broadcast frame is decoded by its
#: 10^4 receivers in a row, so recent frames are what hits (65,536 entries held ~36 MB at
#: 10^5 links, most of them frames one link heard once)
_CACHE_SIZE = 4096


class DecodeError(ValueError):
    """A frame that is not a valid chainfold message. ``kind`` names the cause; ``counter`` is
    the counter name the firmware and the host count it under: ``bad_`` and the kind, with
    ``bad_`` once (``bad_length``, ``bad_unknown_id``, ``bad_not_data``)."""

    kind = "decode_error"
    counter = "bad_decode_error"

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        cls.counter = "bad_" + cls.kind.removeprefix("bad_")

    def __init__(self, msg: str, arbitration_id: int | None = None, data: bytes | None = None):
        super().__init__(msg)
        self.arbitration_id = arbitration_id
        self.data = data


class UnknownId(DecodeError):
    kind = "unknown_id"


class BadLength(DecodeError):
    kind = "bad_length"


class BadValue(DecodeError):
    kind = "bad_value"


class NotData(DecodeError):
    """Error frames, remote frames, 11-bit frames, CAN FD frames: never ours."""

    kind = "not_data"


class EncodeError(ValueError):
    """Bad message name, signal name or value given to :func:`encode`."""


class Decoded(NamedTuple):
    name: str
    node: int  # sender (link frames), target (host commands), chunk index (PLAN_CHUNK)
    signals: dict
    fn: int


class _Sig:
    __slots__ = (
        "allowed",
        "by_name",
        "choices",
        "div",
        "hi",
        "is_int",
        "lo",
        "mask",
        "name",
        "offset",
        "scale",
        "shift",
        "signed",
    )

    def __init__(self, s):
        self.name = s.name
        self.shift = s.start
        self.mask = (1 << s.length) - 1
        self.signed = s.is_signed
        self.scale = s.scale
        self.offset = s.offset
        inv = 1 / s.scale
        self.div = round(inv) if abs(inv - round(inv)) < 1e-9 and s.scale < 1 else None
        self.is_int = s.scale == 1 and s.offset == 0
        lo = s.minimum if s.minimum is not None else s.offset + (
            -(1 << (s.length - 1)) if s.is_signed else 0) * s.scale
        hi = s.maximum if s.maximum is not None else s.offset + (
            ((1 << (s.length - 1)) - 1) if s.is_signed else self.mask) * s.scale
        self.lo = round((lo - s.offset) / s.scale)  # raw bounds
        self.hi = round((hi - s.offset) / s.scale)
        self.choices = {int(k): str(v) for k, v in (s.choices or {}).items()}
        self.by_name = {v: k for k, v in self.choices.items()}
        self.allowed = frozenset(self.choices) if self.choices else None

    def to_phys(self, raw: int):
        if self.is_int:
            return raw
        if self.div is not None and self.offset == 0:
            return raw / self.div
        return raw * self.scale + self.offset

    def to_raw(self, value) -> int:
        if isinstance(value, str):
            try:
                return self.by_name[value]
            except KeyError:
                raise EncodeError(f"{self.name}: unknown choice {value!r}") from None
        if self.is_int:
            r = int(value)
            if r != value:
                raise EncodeError(f"{self.name}: {value!r} is not an integer")
            return r
        return round((value - self.offset) / self.scale)


class MessageSpec:
    """One message of the DBC, precompiled. ``fn`` is its function code."""

    __slots__ = (
        "cantools",
        "comment",
        "fast_decode",
        "fn",
        "length",
        "name",
        "names",
        "reserved",
        "senders",
        "sigs",
    )

    def __init__(self, m):
        self.name = m.name
        self.fn = (m.frame_id >> FUNCTION_SHIFT) & FUNCTION_MASK
        self.length = m.length
        self.sigs = tuple(_Sig(s) for s in m.signals)
        self.names = {s.name: s for s in self.sigs}
        used = 0
        for s in self.sigs:
            used |= s.mask << s.shift
        self.reserved = ((1 << (8 * self.length)) - 1) & ~used  # must be 0 on the wire
        self.fast_decode = _compile_decoder(self)
        self.cantools = m
        self.comment = m.comment
        self.senders = list(m.senders)

    def signal(self, name: str) -> _Sig:
        return self.names[name]


def _compile_decoder(spec: MessageSpec):
    """Straight-line decoder for one message: ``f(v) -> dict`` or None if a value is out of
    range (v is the data as a little-endian int with reserved bits already checked)."""
    lines = ["def _dec(v):"]
    names = []
    env: dict = {}
    for i, s in enumerate(spec.sigs):
        r = f"r{i}"
        lines.append(f"    {r} = (v >> {s.shift}) & {s.mask}" if s.shift
                     else f"    {r} = v & {s.mask}")
        if s.signed:
            lines.append(f"    if {r} > {s.mask >> 1}: {r} -= {s.mask + 1}")
        full = s.lo == (-(s.mask + 1) // 2 if s.signed else 0) and \
            s.hi == ((s.mask >> 1) if s.signed else s.mask)
        if s.allowed is not None:
            env[f"A{i}"] = s.allowed
            lines.append(f"    if {r} not in A{i}: return None")
        elif not full:
            lines.append(f"    if {r} < {s.lo} or {r} > {s.hi}: return None")
        if s.is_int:
            names.append(f"{s.name!r}: {r}")
        elif s.div is not None and s.offset == 0:
            names.append(f"{s.name!r}: {r} / {s.div}")
        else:
            names.append(f"{s.name!r}: {r} * {s.scale!r} + {s.offset!r}")
    lines.append("    return {" + ", ".join(names) + "}")
    exec("\n".join(lines), env)
    return env["_dec"]


class Codec:
    """Codec over a DBC whose frame IDs carry node 0; the node is the ID's node field."""

    def __init__(self, dbc_path: str = DBC_PATH):
        db = cantools.database.load_file(dbc_path, frame_id_mask=FUNCTION_MASK << FUNCTION_SHIFT)
        if not isinstance(db, cantools.database.can.Database):
            raise TypeError(f"{dbc_path}: not a CAN database")
        self.db = db
        self.by_name: dict[str, MessageSpec] = {}
        self.by_fn: dict[int, MessageSpec] = {}
        self._cache: dict[tuple[int, bytes], Decoded | DecodeError] = {}
        for m in self.db.messages:
            spec = MessageSpec(m)
            self.by_name[spec.name] = spec
            self.by_fn[spec.fn] = spec

    # -- lookup ----------------------------------------------------------------------------
    def message(self, name_or_fn) -> MessageSpec:
        """Message spec by name (``"ACK"``) or function code (``Fn.ACK`` / 0x40)."""
        try:
            if isinstance(name_or_fn, str):
                return self.by_name[name_or_fn]
            return self.by_fn[int(name_or_fn)]
        except KeyError:
            raise EncodeError(f"unknown message {name_or_fn!r}") from None

    def message_for_id(self, arbitration_id: int) -> MessageSpec | None:
        return self.by_fn.get((arbitration_id >> FUNCTION_SHIFT) & FUNCTION_MASK)

    def name_of(self, arbitration_id: int) -> str | None:
        m = self.message_for_id(arbitration_id)
        return m.name if m else None

    def id_of(self, name_or_fn, node: int = 0) -> int:
        return (self.message(name_or_fn).fn << FUNCTION_SHIFT) | node

    # -- encode ----------------------------------------------------------------------------
    def encode(self, name, signals: Mapping | None = None, node: int = 0, **kw
               ) -> tuple[int, bytes]:
        """Pack a message: ``(arbitration_id, data)``. Signals not given are 0.

        Values are physical (Angle in degrees); enumerated signals take ints, IntEnums or
        choice names. Out-of-range values raise :class:`EncodeError`.
        """
        spec = self.message(name)
        if not 0 <= node <= MAX_NODE:
            raise EncodeError(f"node {node} out of 0..{MAX_NODE}")
        vals = dict(signals) if signals else {}
        if kw:
            vals.update(kw)
        names = spec.names
        v = 0
        for k, value in vals.items():
            s = names.get(k)
            if s is None:
                raise EncodeError(f"{spec.name} has no signal {k!r}")
            r = s.to_raw(value)
            if r < s.lo or r > s.hi or (s.allowed is not None and r not in s.allowed):
                raise EncodeError(f"{spec.name}.{k} = {value!r} out of range")
            v |= (r & s.mask) << s.shift
        for s in spec.sigs:
            if s.name not in vals and not s.lo <= 0 <= s.hi:
                raise EncodeError(f"{spec.name}.{s.name} must be given")
        return (spec.fn << FUNCTION_SHIFT) | node, v.to_bytes(spec.length, "little")

    def frame(self, name, signals: Mapping | None = None, node: int = 0, **kw) -> Frame:
        arb, data = self.encode(name, signals, node, **kw)
        return Frame(arb, data)

    # -- decode ----------------------------------------------------------------------------
    def decode(self, arbitration_id: int, data: bytes, choices: bool = False) -> Decoded:
        """Unpack a frame. ``choices=True`` gives value-table names instead of ints."""
        spec = self.by_fn.get((arbitration_id >> FUNCTION_SHIFT) & FUNCTION_MASK)
        if spec is None or arbitration_id > ID_MASK or arbitration_id < 0:
            raise UnknownId(f"unknown arbitration id 0x{arbitration_id:X}", arbitration_id, data)
        if len(data) != spec.length:
            raise BadLength(f"{spec.name}: {len(data)} bytes, expected {spec.length}",
                            arbitration_id, data)
        v = int.from_bytes(data, "little")
        if v & spec.reserved:
            raise BadValue(f"{spec.name}: reserved bits set", arbitration_id, data)
        if not choices:
            out = spec.fast_decode(v)
            if out is not None:
                return Decoded(spec.name, arbitration_id & NODE_MASK, out, spec.fn)
        out = {}
        for s in spec.sigs:
            r = (v >> s.shift) & s.mask
            if s.signed and r > (s.mask >> 1):
                r -= s.mask + 1
            if r < s.lo or r > s.hi or (s.allowed is not None and r not in s.allowed):
                raise BadValue(f"{spec.name}.{s.name}: raw {r} out of range", arbitration_id,
                               data)
            out[s.name] = s.choices[r] if (choices and s.allowed is not None) else s.to_phys(r)
        return Decoded(spec.name, arbitration_id & NODE_MASK, out, spec.fn)

    def decode_frame(self, frame: Frame | can.Message) -> Decoded:
        """Decode a :class:`Frame` or ``can.Message`` (error/remote/11-bit/FD -> NotData).

        Results are cached by content (ID and data), failures too: every receiver of a frame on
        the bus is handed the same bytes, so 10^4 links decode each frame once. The signals dict
        of a cached result is shared: treat it as read-only.
        """
        if isinstance(frame, Frame):
            arb, data = frame.arbitration_id, frame.data
            kind = ("error frame" if frame.is_error else "remote frame" if frame.is_remote
                    else "11-bit frame" if not frame.is_extended else "CAN FD frame"
                    if frame.is_fd else None)
        else:
            arb, data = frame.arbitration_id, bytes(frame.data)
            kind = ("error frame" if frame.is_error_frame else "remote frame"
                    if frame.is_remote_frame else "11-bit frame" if not frame.is_extended_id
                    else "CAN FD frame" if frame.is_fd else None)
        if kind is not None:
            raise NotData(kind, arb, data)
        key = (arb, data)
        d = self._cache.get(key)
        if d is None:
            try:
                d = self.decode(arb, data)
            except DecodeError as e:
                d = e
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = d
        if isinstance(d, DecodeError):
            raise d.with_traceback(None)  # do not grow its traceback at every raise
        return d

    def describe(self, arbitration_id: int, data: bytes) -> str:
        """One human-readable line, e.g. ``FOLD_DONE node=7 Session=3 Latch=open ...``."""
        d = self.decode(arbitration_id, data, choices=True)
        sig = " ".join(f"{k}={v}" for k, v in d.signals.items())
        return f"{d.name} node={d.node} {sig}"


# ---------------------------------------------------------------------------------------
# Plan helpers (turn codes <-> PLAN_* frames). Turn codes are -2..2, 3-bit two's complement.

def plan_crc(turns: Iterable[int]) -> int:
    """CRC-32 of a turn-code list: ``zlib.crc32(bytes(t & 7 for t in turns))``."""
    return zlib.crc32(bytes(t & 7 for t in turns))


def n_chunks(n_turns: int) -> int:
    return (n_turns + TURNS_PER_CHUNK - 1) // TURNS_PER_CHUNK


def pack_chunk(session: int, turns: Iterable[int]) -> bytes:
    """Data of one PLAN_CHUNK: session in bits 0-3, turn i in bits 4+3i (up to 20 turns)."""
    v = session & 0xF
    for i, t in enumerate(turns):
        if i >= TURNS_PER_CHUNK or not -2 <= t <= 2:
            raise EncodeError(f"turn {i} = {t!r}: needs <= 20 turns in -2..2")
        v |= (t & 7) << (4 + 3 * i)
    return v.to_bytes(8, "little")


_CHUNK_CACHE: dict[bytes, tuple] = {}


def unpack_chunk(data: bytes) -> tuple[int, tuple[int, ...]]:
    """``(session, 20 turn codes)`` of a PLAN_CHUNK's data. Cached by content (all links
    receive the same bytes). Raises :class:`BadLength` / :class:`BadValue`."""
    r = _CHUNK_CACHE.get(data)
    if r is None:
        if len(data) != 8:
            raise BadLength(f"PLAN_CHUNK: {len(data)} bytes, expected 8", None, data)
        v = int.from_bytes(data, "little")
        turns = []
        for i in range(TURNS_PER_CHUNK):
            t = (v >> (4 + 3 * i)) & 7
            if 3 <= t <= 5:
                raise BadValue(f"PLAN_CHUNK turn {i}: raw {t}", None, data)
            turns.append(t - 8 if t > 3 else t)
        session = v & 0xF
        if session == 0:
            raise BadValue("PLAN_CHUNK session 0", None, data)
        r = (session, tuple(turns))
        if len(_CHUNK_CACHE) > 65536:
            _CHUNK_CACHE.clear()
        _CHUNK_CACHE[data] = r
    return r


def chunk_of(index: int) -> tuple[int, int]:
    """``(chunk index, position in chunk)`` of plan turn index ``index`` (0-based)."""
    return divmod(index, TURNS_PER_CHUNK)


def plan_frames(turns: list[int], session: int, codec: Codec | None = None) -> list[Frame]:
    """PLAN_BEGIN, the PLAN_CHUNKs (index in the ID) and PLAN_END for a turn list."""
    c = codec or default_codec()
    crc = plan_crc(turns)
    n = len(turns)
    out = [c.frame("PLAN_BEGIN", Session=session, NTurns=n, Crc=crc)]
    base = Fn.PLAN_CHUNK << FUNCTION_SHIFT
    for k in range(n_chunks(n)):
        out.append(Frame(base | k, pack_chunk(session, turns[20 * k:20 * k + 20])))
    out.append(c.frame("PLAN_END", Session=session, Count=n, Crc=crc))
    return out


def unpack_plan(chunks: Mapping[int, bytes], n_turns: int) -> list[int]:
    """Turn list from ``{chunk index: data}``; raises KeyError naming a missing chunk."""
    out: list[int] = []
    for k in range(n_chunks(n_turns)):
        if k not in chunks:
            raise KeyError(k)
        out.extend(unpack_chunk(chunks[k])[1])
    return out[:n_turns]


class PlanAssembler:
    """Collects one session's PLAN_CHUNK data (frame level, no geometry).

    ``add(index, data)`` returns False for a foreign session; ``missing()`` lists the chunk
    indices not yet seen; ``turns()`` / ``crc_ok()`` once complete. Chunks are stored by
    reference (the simulated bus shares one bytes object among all receivers).
    """

    __slots__ = ("chunks", "crc", "n_turns", "session")

    def __init__(self, session: int, n_turns: int | None = None, crc: int | None = None):
        self.session = session
        self.n_turns = n_turns
        self.crc = crc
        self.chunks: dict[int, bytes] = {}

    def add(self, index: int, data: bytes) -> bool:
        if len(data) != 8 or (data[0] & 0xF) != self.session:
            return False
        self.chunks[index] = data
        return True

    def missing(self) -> list[int]:
        if self.n_turns is None:
            return []
        return [k for k in range(n_chunks(self.n_turns)) if k not in self.chunks]

    def complete(self) -> bool:
        return self.n_turns is not None and not self.missing()

    def turns(self) -> list[int]:
        if self.n_turns is None:
            raise KeyError("PLAN_BEGIN/PLAN_END not seen: the plan's length is unknown")
        return unpack_plan(self.chunks, self.n_turns)

    def turn(self, index: int) -> int:
        k, i = chunk_of(index)
        return unpack_chunk(self.chunks[k])[1][i]

    def crc_ok(self) -> bool:
        return self.complete() and plan_crc(self.turns()) == self.crc


# ---------------------------------------------------------------------------------------
_DEFAULT: Codec | None = None


def default_codec() -> Codec:
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Codec()
    return _DEFAULT


def encode(name, signals: Mapping | None = None, node: int = 0, **kw) -> tuple[int, bytes]:
    """Module-level :meth:`Codec.encode` with the default codec."""
    return default_codec().encode(name, signals, node, **kw)


def frame(name, signals: Mapping | None = None, node: int = 0, **kw) -> Frame:
    return default_codec().frame(name, signals, node, **kw)


def decode(arbitration_id: int, data: bytes, choices: bool = False) -> Decoded:
    """Module-level :meth:`Codec.decode` with the default codec."""
    return default_codec().decode(arbitration_id, data, choices)


def decode_frame(frame: Frame | can.Message) -> Decoded:
    """Module-level :meth:`Codec.decode_frame` with the default codec (cached by content)."""
    return default_codec().decode_frame(frame)

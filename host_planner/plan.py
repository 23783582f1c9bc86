"""The fold plan: ``chainfold.plan/1`` JSON (documented field by field in docs/plan-format.md).

A plan is the chain's joint positions ``p0..pN`` in folding order (link ``i`` joins ``p(i-1)``
to ``p(i)``), plus what was derived from them or from the lattice: integer lattice vertices,
turn codes, the lattice frame, r, per-link labels.  Arrays are numpy internally (a 10^6-link plan
stays small in memory); equality compares values.
"""
from __future__ import annotations

import contextlib
import gc
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PlanFormatError
from .lattice import DIRECTIONS, LatticeFrame

__all__ = ["FORMAT", "LABEL_KINDS", "Plan", "chain_directions", "chain_turns", "parse_label"]

FORMAT = "chainfold.plan/1"

#: Label kinds a planner may use; a label is ``kind`` or ``kind:id``; the fold walk writes
#: ``strip:c,j`` (strip column c, part starting at row j), ``zigzag:c|c+1,j``, ``connector``,
#: ``climb``, ``pipe:c``, ``brace`` (the run that closes the seam at the chain's end,
#: :mod:`host_planner.seams`).
LABEL_KINDS = ("strip", "zigzag", "connector", "climb", "extra", "pipe", "brace", "other")

# (di, dY) -> direction code lookup table indexed by (di + 1) * 5 + (dY + 2); -1 = not an edge
_DIR_LUT = np.full(15, -1, dtype=np.int8)
for _k, (_di, _dy) in enumerate(DIRECTIONS):
    _DIR_LUT[(_di + 1) * 5 + (_dy + 2)] = _k


def chain_directions(chain: np.ndarray) -> np.ndarray:
    """Direction code (0..5) of every link of a lattice chain (n+1, 2); ValueError if not edges."""
    chain = np.asarray(chain, dtype=np.int64).reshape(-1, 2)
    d = np.diff(chain, axis=0)
    ok = (np.abs(d[:, 0]) <= 1) & (np.abs(d[:, 1]) <= 2)
    idx = np.where(ok, (d[:, 0] + 1) * 5 + (d[:, 1] + 2), 0)
    codes = np.where(ok, _DIR_LUT[idx], -1)
    bad = np.flatnonzero(codes < 0)
    if len(bad):
        k = int(bad[0])
        raise ValueError(
            f"link {k + 1} ({tuple(chain[k])} -> {tuple(chain[k + 1])}) is not a lattice edge"
        )
    return codes.astype(np.int8)


def chain_turns(dirs: np.ndarray) -> np.ndarray:
    """Turn codes (-2..2, CCW positive) at joints 1..N-1 from link direction codes (vectorised)."""
    dirs = np.asarray(dirs, dtype=np.int64)
    t = np.mod(dirs[:-1] - dirs[1:], 6)
    t = np.where(t > 3, t - 6, t)
    back = np.flatnonzero(t == 3)
    if len(back):
        raise ValueError(
            f"joint {int(back[0]) + 1} folds back onto link {int(back[0]) + 1} "
            f"(turn of 180 degrees)"
        )
    return t.astype(np.int8)


def parse_label(label: str) -> tuple[str, str | None]:
    """``"strip:3,0"`` -> ``("strip", "3,0")``; ``"climb"`` -> ``("climb", None)``."""
    kind, sep, rest = label.partition(":")
    return (kind, rest) if sep else (label, None)


@dataclass(eq=False)
class Plan:
    link_length: float
    vertices: np.ndarray  # (N+1, 2) float world positions p0..pN
    lattice_vertices: np.ndarray | None = None  # (N+1, 2) int (i, Y), or None
    turns: np.ndarray | None = None  # (N-1,) int8 in -2..2
    lattice: LatticeFrame | None = None
    r: float | None = None
    labels: list[str] | None = None  # N strings
    meta: dict = field(default_factory=dict)
    format: str = FORMAT

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=float).reshape(-1, 2)
        if self.lattice_vertices is not None:
            self.lattice_vertices = np.asarray(self.lattice_vertices, dtype=np.int64).reshape(-1, 2)
        if self.turns is not None:
            self.turns = np.asarray(self.turns, dtype=np.int8).reshape(-1)
        self.link_length = float(self.link_length)

    # --- derived ------------------------------------------------------------------------------
    @property
    def n_links(self) -> int:
        return max(0, len(self.vertices) - 1)

    @property
    def start(self) -> dict:
        """Pose of link 1, which the base holds: p0 and the direction of link 1 (degrees)."""
        if self.n_links == 0:
            return {
                "p0": self.vertices[0].tolist() if len(self.vertices) else None,
                "direction_deg": None,
            }
        d = self.vertices[1] - self.vertices[0]
        return {
            "p0": [float(x) for x in self.vertices[0]],
            "direction_deg": math.degrees(math.atan2(d[1], d[0])),
        }

    # --- construction ---------------------------------------------------------------------------
    @classmethod
    def from_lattice_chain(
        cls,
        chain_vertices: Sequence[tuple[int, int]] | np.ndarray,
        labels: Sequence[str] | None,
        frame: LatticeFrame,
        r: float | None = None,
        meta: dict | None = None,
    ) -> Plan:
        """Plan from lattice vertices p0..pN (integer (i, Y)), labels (N strings) and the frame."""
        if (
            isinstance(chain_vertices, list)
            and chain_vertices
            and isinstance(chain_vertices[0], tuple)
        ):
            # the fold walk's list of (i, Y) tuples: fromiter is several times faster than asarray
            chain = np.fromiter(
                itertools.chain.from_iterable(chain_vertices),
                dtype=np.int64,
                count=2 * len(chain_vertices),
            ).reshape(-1, 2)
        else:
            chain = np.asarray(chain_vertices, dtype=np.int64).reshape(-1, 2)
        if len(chain) < 2:
            raise ValueError("a plan needs at least one link")
        if np.any((chain[:, 0] - chain[:, 1]) % 2 != 0):
            k = int(np.flatnonzero((chain[:, 0] - chain[:, 1]) % 2 != 0)[0])
            raise ValueError(
                f"vertex p{k} = {tuple(chain[k])} is not a lattice vertex "
                f"(i and Y of different parity)"
            )
        dirs = chain_directions(chain)
        turns = chain_turns(dirs)
        if labels is not None:
            labels = list(labels)
            if set(map(type, labels)) - {str}:  # (the walk's are all str: 2.5 times cheaper)
                labels = list(map(str, labels))
            if len(labels) != len(chain) - 1:
                raise ValueError(f"{len(labels)} labels for {len(chain) - 1} links")
        return cls(
            link_length=frame.link_length,
            vertices=frame.vertices_to_world(chain),
            lattice_vertices=chain,
            turns=turns,
            lattice=frame,
            r=None if r is None else float(r),
            labels=labels,
            meta=dict(meta or {}),
        )

    # --- JSON ---------------------------------------------------------------------------------
    def to_json(self, arrays: bool = False) -> dict:
        """The JSON object (lists; numpy arrays left in place with ``arrays=True``)."""
        conv = (lambda a: a) if arrays else (lambda a: a.tolist())
        d: dict[str, Any] = {
            "format": self.format,
            "link_length": self.link_length,
            "n_links": self.n_links,
            "vertices": conv(np.ascontiguousarray(self.vertices, dtype=np.float64)),
        }
        d["start"] = self.start
        if self.turns is not None:
            d["turns"] = conv(self.turns.astype(np.int64))
        if self.lattice_vertices is not None:
            d["lattice_vertices"] = conv(
                np.ascontiguousarray(self.lattice_vertices, dtype=np.int64)
            )
        if self.lattice is not None:
            d["lattice"] = self.lattice.to_json()
        if self.r is not None:
            d["r"] = self.r
        if self.labels is not None:
            d["labels"] = list(self.labels)
        d["meta"] = self.meta
        return d

    @classmethod
    def from_json(cls, d: Any) -> Plan:
        if not isinstance(d, dict):
            raise PlanFormatError("plan is not a JSON object")
        fmt = d.get("format", FORMAT)
        if fmt != FORMAT:
            raise PlanFormatError(f"unknown plan format {fmt!r} (expected {FORMAT!r})")
        l, V = core_fields(d)
        n = len(V) - 1
        try:
            lv = d.get("lattice_vertices")
            lv = None if lv is None else _integers(lv, "lattice_vertices", 2).reshape(-1, 2)
            turns = d.get("turns")
            turns = None if turns is None else _integers(turns, "turns", 1)
            frame = None if d.get("lattice") is None else LatticeFrame.from_json(d["lattice"])
        except PlanFormatError:
            raise
        except (TypeError, ValueError, KeyError) as e:
            raise PlanFormatError(f"plan has a malformed field: {e}") from None
        if lv is not None and len(lv) != n + 1:
            raise PlanFormatError(f"plan has {len(lv)} lattice_vertices for {n + 1} vertices")
        if turns is not None:
            if len(turns) != max(n - 1, 0):
                raise PlanFormatError(
                    f"plan has {len(turns)} turns for {n} links (expected {max(n - 1, 0)})"
                )
            if len(turns) and (turns.min() < -2 or turns.max() > 2):
                raise PlanFormatError("plan 'turns' must lie in -2..2")
        labels = d.get("labels")
        if labels is not None:
            if not isinstance(labels, list) or not all(isinstance(s, str) for s in labels):
                raise PlanFormatError("plan 'labels' must be a list of strings")
            if len(labels) != n:
                raise PlanFormatError(f"plan has {len(labels)} labels for {n} links")
        r = d.get("r")
        meta = d.get("meta") or {}
        if not isinstance(meta, dict):
            raise PlanFormatError("plan 'meta' must be an object")
        return cls(l, V, lv, turns, frame, None if r is None else float(r), labels, meta, fmt)

    def save(self, path: str | Path) -> None:
        """Write the plan as compact JSON (:meth:`to_json_bytes`, and a newline), piece by
        piece: the document is never whole in memory."""
        with open(path, "wb") as f:
            for part in self._json_parts():
                f.write(part)
            f.write(b"\n")

    def to_json_bytes(self) -> bytes:
        """The JSON object of :meth:`to_json` as compact UTF-8 text, by msgspec (a dependency):
        the same document as ``json.dumps`` writes (floats by their shortest repr), without the
        lists of lists."""
        return b"".join(self._json_parts())

    def _json_parts(self):
        """The compact JSON text of :meth:`to_json`, in pieces.  Each array is encoded
        :data:`_ROWS` rows at a time from one flat ``tolist`` (only the piece's Python objects
        exist at once); the cyclic garbage collector is paused meanwhile (a big plan's millions
        of new objects would otherwise set off collections that rescan everything alive)."""
        import msgspec

        enc = msgspec.json.Encoder()
        with _gc_paused():
            sep = b"{"
            for key, value in self.to_json(arrays=True).items():
                yield sep + enc.encode(key) + b":"
                sep = b","
                if isinstance(value, np.ndarray):
                    yield from _array_parts(value, enc)
                else:
                    yield enc.encode(value)
            yield b"}"

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        return cls.from_json(read_plan(path))

    # --- equality -----------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented

        def same(a, b):
            if a is None or b is None:
                return a is None and b is None
            return np.array_equal(np.asarray(a), np.asarray(b))

        return (
            self.format == other.format
            and self.link_length == other.link_length
            and same(self.vertices, other.vertices)
            and same(self.lattice_vertices, other.lattice_vertices)
            and same(self.turns, other.turns)
            and self.lattice == other.lattice
            and self.r == other.r
            and self.labels == other.labels
            and self.meta == other.meta
        )


@contextlib.contextmanager
def _gc_paused():
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


#: rows of an array encoded at a time (Plan._json_parts): a piece's numbers are freed, and the
#: memory they took is mostly reused by the next piece's (fewer fresh pages than at 2^16)
_ROWS = 1 << 14


def _array_parts(a: np.ndarray, enc):
    """JSON text of a 1-D array, or of the rows of a 2-column array (lists of two numbers),
    in pieces of :data:`_ROWS` rows."""
    yield b"["
    for s0 in range(0, len(a), _ROWS):
        if s0:
            yield b","
        text = enc.encode(a[s0 : s0 + _ROWS].ravel().tolist())[1:-1]  # without its brackets
        yield _pairs(text) if a.ndim == 2 else text
        del text
    yield b"]"


def _pairs(text: bytes) -> bytearray:
    """``x0,y0,x1,y1,...,xn,yn`` -> ``[x0,y0],[x1,y1],...,[xn,yn]``, on the bytes: a number's
    text has no comma, so every second comma is between rows; those are marked (a byte no number
    has) and the marks replaced by ``],[`` in one pass.  Building the rows as pairs of Python
    numbers for the encoder would cost more than encoding them."""
    buf = bytearray(len(text) + 2)
    buf[0], buf[1:-1], buf[-1] = ord("["), text, ord("]")
    at = np.frombuffer(buf, dtype=np.uint8)
    at[np.flatnonzero(at == ord(","))[1::2]] = 1
    del at  # (a bytearray with a view of it cannot be resized)
    return buf.replace(b"\x01", b"],[")


def checked_chain(link_length: Any, vertices: Any) -> tuple[float, np.ndarray]:
    """(l, V) checked: l a positive number, V at least two finite [x, y] points."""
    try:
        l = float(link_length)
        V = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        raise PlanFormatError(
            "plan 'link_length' must be a number and 'vertices' a list of [x, y]"
        ) from None
    if not (l > 0 and math.isfinite(l)):
        raise PlanFormatError(f"plan 'link_length' must be positive (got {link_length!r})")
    if V.ndim != 2 or V.shape[1] != 2 or len(V) < 2:
        raise PlanFormatError("plan 'vertices' must be a list of at least two [x, y] pairs")
    if not np.all(np.isfinite(V)):
        raise PlanFormatError("plan 'vertices' has non-finite coordinates")
    return l, V


def core_fields(d: Any) -> tuple[float, np.ndarray]:
    """The two fields every plan must have, from a plan's JSON object (anything else derived)."""
    if not isinstance(d, dict):
        raise PlanFormatError("plan is not a JSON object")
    if "link_length" not in d or "vertices" not in d:
        raise PlanFormatError("plan needs at least 'link_length' and 'vertices'")
    return checked_chain(d["link_length"], d["vertices"])


def load_plan_json(path: str | Path) -> Any:
    """Read a plan file as JSON; PlanFormatError naming the problem (file, JSON)."""
    text = _read(path, Path.read_text)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise PlanFormatError(
            f"plan {Path(path).name}: bad JSON: {e.msg} at line {e.lineno} column {e.colno}"
        ) from None


def _read(path: str | Path, how):
    try:
        return how(Path(path))
    except FileNotFoundError:
        raise PlanFormatError(f"cannot read plan {str(path)!r}: no such file") from None
    except UnicodeDecodeError:
        raise PlanFormatError(f"plan {Path(path).name}: not a text file (not UTF-8)") from None
    except OSError as e:
        raise PlanFormatError(f"cannot read plan {str(path)!r}: {e.strerror or e}") from None


def _integers(value: Any, name: str, width: int) -> np.ndarray:
    """``value`` as an int64 array of rows of ``width`` (1: a flat list), refusing what is not
    a whole number (1.5, NaN, true: a cast would truncate it silently) and any other shape (a
    reshape would reinterpret it). Whole floats (``1.0``) are the integers they are."""
    a = value if isinstance(value, np.ndarray) else np.asarray(value)
    if a.size and (a.ndim != (1 if width == 1 else 2) or (width > 1 and a.shape[1] != width)):
        what = "a list of whole numbers" if width == 1 else f"a list of {width}-number lists"
        raise PlanFormatError(f"plan has a malformed field: '{name}' must be {what}")
    if a.dtype.kind in "iu":
        return a.astype(np.int64, copy=False)
    if a.dtype.kind == "f":
        bad = ~np.isfinite(a) | (np.round(a) != a) | (np.abs(a) > 2.0 ** 53)
        if bad.any():
            i = np.unravel_index(int(np.argmax(bad)), a.shape)
            where = "][".join(str(int(j)) for j in i)
            raise PlanFormatError(f"plan '{name}' must be whole numbers: {name}[{where}] is "
                                  f"{float(a[i])!r}")
        return a.astype(np.int64)
    if a.dtype.kind == "b":
        raise PlanFormatError(f"plan '{name}' must be whole numbers, not true/false")
    raise PlanFormatError(f"plan has a malformed field: '{name}' must be a list of whole "
                          f"numbers")


#: top-level fields that ``read_plan`` hands out as numpy arrays when they have the usual shape:
#: name -> (element type, elements per row; 1 = a flat list)
ARRAY_FIELDS = {"vertices": (float, 2), "lattice_vertices": (int, 2), "turns": (int, 1)}
_WS = b" \t\n\r"
_NUMBER_BYTES = b"0123456789.eE+-"


def read_plan(path: str | Path, fields: Sequence[str] | None = None) -> Any:
    """A plan file's JSON object with its big arrays read straight into numpy.

    The same document as ``load_plan_json`` (a file is accepted or refused as ``json.loads``
    would, with the same PlanFormatError), except that ``vertices`` and ``lattice_vertices``
    (lists of two-number lists) and ``turns`` (a list of integers) come as numpy arrays (float64
    ``(n, 2)``, int64 ``(n, 2)``, int64 ``(n,)``) when they have that shape; a field of any
    other shape or type comes as parsed JSON, for the caller's checks to name.  With ``fields``,
    only those top-level keys are decoded; the rest of the file is checked as JSON and skipped.

    With msgspec installed, the file is checked and cut into its top-level fields in one pass
    without building Python objects, and a numeric array is decoded as flat lists of numbers, a
    piece of its text at a time, into a numpy array (its shape checked first on the text's
    brackets and commas).  A 10^6-link plan's ``vertices`` and ``turns``: about 0.5 s and 140 MB
    instead of 2.5 s and 480 MB for ``json.loads`` and ``np.asarray``.  Without msgspec, or when
    it refuses the file (to give json's message, or to accept what json accepts, e.g. NaN), this
    is ``load_plan_json``.
    """
    try:
        import msgspec
    except ImportError:
        return _json_fields(path, fields)
    data = _read(path, Path.read_bytes)
    try:
        if not data.isascii():
            data.decode(
                "utf-8"
            )  # json.loads refuses what is not UTF-8; msgspec skips strings unchecked
        # the Raw views into data, or (below) their bytes copied out
        top: dict[str, msgspec.Raw | bytes] = msgspec.json.decode(
            data, type=dict[str, msgspec.Raw])
    except (msgspec.DecodeError, msgspec.ValidationError, UnicodeDecodeError):
        return _json_fields(path, fields)
    if fields is not None:  # copy out the fields wanted, and let the file's bytes go
        top = {k: bytes(v) for k, v in top.items() if k in fields}
    del data
    out: dict[str, Any] = {}
    for key in list(top):
        raw = top.pop(key)
        value = _numeric_array(raw, *ARRAY_FIELDS[key]) if key in ARRAY_FIELDS else None
        # every other value: json.loads of its own text, which is what it is inside the document
        out[key] = json.loads(bytes(raw)) if value is None else value
        del raw
    return out


def _json_fields(path: str | Path, fields: Sequence[str] | None) -> Any:
    d = load_plan_json(path)
    if fields is None or not isinstance(d, dict):
        return d
    return {k: v for k, v in d.items() if k in fields}


def _numeric_array(raw: Any, kind: type, width: int) -> np.ndarray | None:
    """``raw`` (the bytes of a valid JSON value) as an array if it is a list of numbers (width 1)
    or of ``width``-number lists, all ``kind``; None otherwise (the caller parses it as JSON)."""
    import msgspec

    s = bytes(raw)
    if any(w in s for w in (b" ", b"\t", b"\n", b"\r")):
        s = s.translate(None, _WS)  # valid JSON: whitespace only between tokens, outside strings
    # brackets and commas only, at the places of a list of rows: the rest is numbers (valid JSON)
    row = b"," if width == 1 else b"[" + b"," * (width - 1) + b"],"
    n = s.count(b"[") - 1 if width > 1 else s.count(b",") + 1
    if n < 1 or s.translate(None, _NUMBER_BYTES) != b"[" + row * (n - 1) + row[:-1] + b"]":
        return None
    # decode the numbers as flat lists, a piece of about 1 MB of text at a time
    out = np.empty(n * width, dtype=np.float64 if kind is float else np.int64)
    dec: msgspec.json.Decoder[list[float]] | msgspec.json.Decoder[list[int]] = (
        msgspec.json.Decoder(list[float]) if kind is float else msgspec.json.Decoder(list[int]))
    sep = b"],[" if width > 1 else b","
    pos, end, filled = 1, len(s) - 1, 0  # inside the outer brackets
    try:
        while pos < end:
            cut = s.find(sep, pos + (1 << 20), end) if pos + (1 << 20) < end else -1
            stop = end if cut < 0 else cut + (1 if width > 1 else 0)
            piece = s[pos:stop]  # [a,b],...,[y,z]  or  a,...,z
            values = dec.decode(
                b"[" + (piece.translate(None, b"[]") if width > 1 else piece) + b"]"
            )
            out[filled : filled + len(values)] = values
            filled += len(values)
            pos = stop + 1
    except (msgspec.ValidationError, OverflowError, ValueError):
        return None  # out of range, or a float among ints: as JSON, for the caller to judge
    if filled != len(out):
        return None
    return out.reshape(n, width) if width > 1 else out

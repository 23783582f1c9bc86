"""The page: ``assets/view.html`` with its CSS and JS inlined and the view's data as one gzip'd
binary blob (base64) in a ``<script type="application/octet-stream">``: a single file that opens
from disk with no network.

The blob: ``b"CFV1"``, the header's length (uint32, little endian), the header (JSON, UTF-8:
titles, outcome, message set, and for every array its type, offset and length), then the
arrays (little endian, each at an 8-byte aligned offset). The page inflates it with the
browser's ``DecompressionStream`` and views the arrays in place (typed arrays, no parsing).
"""
from __future__ import annotations

import base64
import gzip
import json
import re
import struct
from importlib import resources

import numpy as np

from bus.protocol import NODE_MASK, FaultCode

from .scan import MARKER_KINDS
from .timeline import RESULTS, ROLES, STATES

__all__ = ["FORMAT", "pack", "render", "unpack"]

FORMAT = "chainfold.view/1"
_DTYPES = {"f8": "Float64", "f4": "Float32", "u4": "Uint32", "i4": "Int32", "u2": "Uint16",
           "u1": "Uint8", "i1": "Int8"}


def _asset(name: str) -> str:
    return (resources.files("chainfold.view") / "assets" / name).read_text(encoding="utf-8")


def _signal_table(classes: list[str]) -> dict:
    """What the page needs to decode the payload of every message class present: the DBC's
    signals (all little endian) with the way ``chainfold replay`` prints them."""
    from bus.codec import default_codec
    codec = default_codec()
    out = {}
    for name in classes:
        spec = codec.by_name.get(name)
        if spec is None:
            continue
        units = {s.name: s.unit for s in spec.cantools.signals}
        host = "HOST" in [x.upper() for x in spec.senders]
        sigs = []
        for s in spec.sigs:
            unit = units.get(s.name) or ""
            if s.choices:
                fmt = "choice"
            elif unit == "60deg":
                fmt = "turn"
            elif s.name == "Crc":
                fmt = "hex"
            elif not s.is_int:
                fmt = "fixed"
            else:
                fmt = "int"
            digits = len(repr(s.scale).split(".")[-1]) if not s.is_int and s.scale < 1 else 0
            sigs.append([s.name, s.shift, s.mask.bit_length(), bool(s.signed), s.scale,
                         s.offset, fmt, digits, "" if fmt == "turn" else unit,
                         {str(k): v for k, v in s.choices.items()} or None])
        out[name] = {"fn": spec.fn, "host": host, "length": spec.length, "signals": sigs}
    return out


def _rings(region) -> list[list]:
    if region is None:
        return []
    polys = getattr(region, "geoms", None) or [region]
    out = []
    for g in polys:
        if not hasattr(g, "exterior"):
            continue
        out.append(np.round(np.asarray(g.exterior.coords), 9).tolist())
        for h in g.interiors:
            out.append(np.round(np.asarray(h.coords), 9).tolist())
    return out


def _arrays(view) -> dict[str, np.ndarray]:
    """The typed arrays of the blob. Frame times are microseconds from the first frame, and
    they, the line numbers and the load windows are stored as differences; IDs as two 16-bit
    planes (a third of the size, gzip'd); the page adds them up again (``view.js`` load)."""
    sc, tl, mk = view.scan, view.timeline, view.markers
    us = view.frame_us()
    dt = np.diff(us, prepend=0)
    ident = np.frombuffer(sc.ident, np.uint32)
    line = np.frombuffer(sc.line, np.uint32).astype(np.int64)
    summ = sc.summary
    keys = np.array(sorted(summ.windows), np.int64)
    arrays = {
        "f_dt": dt.astype(np.int32) if len(dt) == 0 or np.abs(dt).max() < 2**31 else None,
        "f_idh": (ident >> 16).astype(np.uint16),
        "f_idl": (ident & 0xFFFF).astype(np.uint16),
        "f_flags": np.frombuffer(sc.flags, np.uint8),
        "f_len": np.frombuffer(sc.dlen, np.uint8),
        "f_data": np.frombuffer(bytes(sc.data), np.uint8),
        "f_cls": np.frombuffer(sc.cls, np.uint8),
        "f_dline": np.diff(line, prepend=0).astype(np.uint32),
        "l_start": tl.start, "l_done": tl.done, "l_fault": tl.fault,
        "l_code": tl.fault_code, "l_result": tl.result, "l_angle": tl.angle,
        "l_turn": tl.turn, "l_role": tl.role, "l_v": tl.vertices.reshape(-1),
        "m_t": mk["t"], "m_kind": mk["kind"], "m_frame": mk["frame"], "m_sub": mk["sub"],
        "w_dk": np.diff(keys - (keys[0] if len(keys) else 0), prepend=0).astype(np.uint32),
        "w_bits": np.array([summ.windows[k] for k in keys.tolist()], np.uint32),
    }
    if arrays["f_dt"] is None:  # a gap of more than 35 minutes between frames: plain seconds
        del arrays["f_dt"]
        arrays["f_t"] = us / 1e6
    if view.plan is not None:
        arrays["p_v"] = np.asarray(view.plan.vertices, np.float64).reshape(-1)
    return arrays


def _window0(view) -> float:
    """Start of the first bus-load window, seconds from the first frame."""
    summ = view.scan.summary
    wus = max(1, round(summ.window * 1e6))  # the summary's windows: whole microseconds
    return min(summ.windows) * wus / 1e6 - view.t0 if summ.windows else 0.0


def _bounds(view) -> list[float]:
    pts = [view.timeline.vertices]
    if view.plan is not None:
        pts.append(np.asarray(view.plan.vertices, float))
    for r in _rings(view.region):
        pts.append(np.asarray(r, float))
    P = np.vstack([p.reshape(-1, 2) for p in pts if len(p)])
    lo, hi = P.min(axis=0), P.max(axis=0)
    return [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])]


def header(view) -> dict:
    sc, r, tl = view.scan, view.recon, view.timeline
    summ = sc.summary
    lmax, lmax_at = summ.load_max()
    rep = view.report
    report = None
    if rep is not None:
        report = {k: rep[k] for k in ("ok", "outcome", "reason", "culprit", "links", "frames",
                                      "frames_per_link", "bus_load_mean", "bus_load_max",
                                      "sim_time_s", "actuation_bound_s", "faults", "world_check",
                                      "seed", "online", "probes") if k in rep}
    return {
        "format": FORMAT,
        "title": view.title,
        "log": {"frames": sc.n, "lines": sc.src.lines, "malformed": sc.src.n_errors,
                "t0": view.t0, "duration": view.duration, "ours": sc.ours,
                "kinds": dict(summ.per_kind), "backwards": summ.backwards,
                # a segmented network's log: the gateways' copies (not in the frame table)
                "copies": summ.copies,
                "interfaces": len(summ.segments.per) if summ.segments is not None else 1},
        "classes": sc.classes,
        "node_mask": NODE_MASK,   # the node field of an ID (bus.protocol's layout)
        "messages": _signal_table(sc.classes),
        "err_classes": [[b, n] for b, n in _err_classes()],
        "fault_codes": [c.name for c in FaultCode],
        "outcome": view.outcome,
        "report": report,
        "recon": {"session": r.session, "n_links": r.n_links, "expected": r.expected_links,
                  "complete": r.complete, "stopped": r.stop_text(), "latches": len(r.latches),
                  "anomalies": r.anomalies[:20], "plan_source": r.plan_source,
                  "base": {"source": r.base.source, "p0": list(r.base.p0),
                           "direction_deg": r.base.direction_deg,
                           "link_length": r.base.link_length}},
        "links": {"m": tl.m, "n_structure": tl.n_structure,
                  "link_length": float(r.base.link_length),
                  "base_direction": tl.base_direction},
        "states": list(STATES), "results": list(RESULTS), "roles": list(ROLES),
        "marker_kinds": list(MARKER_KINDS), "injected_kinds": view.injected_kinds,
        "load": {"bitrate": summ.bitrate, "window": summ.window, "w0": _window0(view),
                 "mean": summ.load_mean(),
                 "max": lmax, "max_at": lmax_at - view.t0 if summ.windows else 0.0},
        "region": _rings(view.region),
        "plan": None if view.plan is None else {
            "n_links": view.plan.n_links, "labels": view.plan.labels is not None},
        "bounds": _bounds(view),
        "notes": view.notes,
    }


def _err_classes():
    from bus.errors import ERR_CLASSES
    return ERR_CLASSES


def pack(view) -> bytes:
    """The gzip'd blob (see the module docstring)."""
    arrays = _arrays(view)
    head = header(view)
    layout, parts, off = {}, [], 0
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        code = a.dtype.newbyteorder("<").str[1:]
        if code not in _DTYPES:
            raise TypeError(f"{name}: no typed array for {a.dtype}")
        b = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        layout[name] = [_DTYPES[code], off, int(a.size)]
        parts.append(b + bytes(-len(b) % 8))
        off += len(parts[-1])
    head["arrays"] = layout
    hj = json.dumps(head, separators=(",", ":"), allow_nan=False).encode()
    hj += b" " * (-(len(hj) + 8) % 8)
    raw = b"CFV1" + struct.pack("<I", len(hj)) + hj + b"".join(parts)
    return gzip.compress(raw, compresslevel=6, mtime=0)


def unpack(blob: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    """The inverse of :func:`pack` (for tests and tools): ``(header, arrays)``."""
    raw = gzip.decompress(blob)
    if raw[:4] != b"CFV1":
        raise ValueError("not a chainfold view blob")
    (n,) = struct.unpack("<I", raw[4:8])
    head = json.loads(raw[8:8 + n])
    base = 8 + n
    inv = {v: k for k, v in _DTYPES.items()}
    arrays = {name: np.frombuffer(raw, "<" + inv[ty], count, base + off)
              for name, (ty, off, count) in head["arrays"].items()}
    return head, arrays


def render(view) -> str:
    """The whole page as text."""
    fill = {
        "/*CHAINFOLD_CSS*/": _asset("view.css"),
        "/*CHAINFOLD_JS*/": _asset("view.js").replace("</script", "<\\/script"),
        "CHAINFOLD_TITLE": view.title.replace("&", "&amp;").replace("<", "&lt;")
                                     .replace(">", "&gt;"),
        "CHAINFOLD_DATA": base64.b64encode(pack(view)).decode("ascii"),
    }
    html = _asset("view.html")
    missing = [k for k in fill if k not in html]
    if missing:
        raise RuntimeError(f"assets/view.html lacks {missing[0]}")
    # one pass over the template: nothing inserted is scanned again
    return re.sub("|".join(re.escape(k) for k in fill), lambda m: fill[m.group(0)], html)

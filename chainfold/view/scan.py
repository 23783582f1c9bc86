"""One pass over a log for the viewer: every frame as compact columns, the timeline's markers,
and what the link timelines need (host fold commands, link faults), beside the replay's own
:class:`~chainfold.replay.Summary` and :class:`~chainfold.replay.Reconstructor`.

Columns (one entry per frame, in log order): ``t`` (timestamp as logged), ``ident`` (the
arbitration ID, 29 or 11 bits), ``flags`` (``FLAG_*``), ``dlen`` and the data bytes back to back,
``cls`` (index into :attr:`LogScan.classes`: a message name of ``bus/protocol.dbc``, ``error``,
or ``foreign:<reason>``) and ``line`` (the log line, or the ordinal for ``.asc``/``.blf``).

A log of a segmented network (one interface per segment) is read as the chain sent it: the
copies its gateways forwarded (:class:`chainfold.replay.network.ForwardedCopies`) are left out
of the columns, the markers and the reconstruction; the summary counts them per interface.

Markers (what a reader of the log can see; the injected faults themselves are not in a log, a run
records them with :mod:`chainfold.view.recorder`):

* ``error``  an error frame;
* ``retry``  a FOLD_CMD with the retry flag, or one of our messages repeated with the
  same ID and data as the previous frame of that ID (a re-sent chunk, a duplicate on the wire);
  periodic messages (HEARTBEAT, STATUS) and ESTOP are not counted as repeats;
* ``nack``   an ACK whose result is nack;
* ``host``   the host steps in: a STATUS_REQ to a silent link, or a FOLD_CMD without the retry
  flag in a pipelined fold (in an online fold, with PROBE_CMD frames, FOLD_CMD is the normal
  command and not marked);
* ``reboot`` a BOOTUP whose reason is not power-on;
* ``emcy``   a link reports a fault;
* ``estop``  an emergency stop.
"""
from __future__ import annotations

from array import array

from bus.protocol import FLAG_RETRY, AckResult, BootReason, Fn
from chainfold.replay import Decoder, LogSource, Reconstructor, Summary
from chainfold.replay.network import ForwardedCopies, SegmentLoads

__all__ = ["FLAG_ERROR", "FLAG_EXTENDED", "FLAG_FD", "FLAG_REMOTE", "MARKER_KINDS", "LogScan"]

FLAG_EXTENDED, FLAG_REMOTE, FLAG_ERROR, FLAG_FD = 1, 2, 4, 8

#: marker kinds in drawing order (later ones on top); "injected", "halt" and "folded" come from
#: the run or the outcome (chainfold.view.model), the others from the frames
MARKER_KINDS = ("injected", "error", "retry", "nack", "host", "reboot", "emcy", "estop", "halt",
                "folded")
_K = {k: i for i, k in enumerate(MARKER_KINDS)}
_CMD = 255  # a FOLD_CMD without the retry flag, until the end of the log says what it was

# messages whose repetition (same ID, same data) is a retry or a duplicate, never by design
# (an AUTH's freshness value is new in every one the host sends)
_REPEATABLE = frozenset(int(f) for f in (
    Fn.NMT, Fn.AUTH, Fn.FOLD_CMD, Fn.PROBE_CMD, Fn.FOLD_DONE, Fn.PROBE_RESULT,
    Fn.BOUNDARY_EVENT, Fn.ACK, Fn.CHAIN_REPORT, Fn.PLAN_BEGIN, Fn.PLAN_CHUNK, Fn.PLAN_END,
    Fn.EMCY))
_SPECIAL = frozenset(int(f) for f in (Fn.ESTOP, Fn.EMCY, Fn.FOLD_CMD, Fn.PROBE_CMD, Fn.ACK,
                                      Fn.STATUS_REQ, Fn.BOOTUP))


class LogScan:
    """Read a log once (see the module docstring). ``src`` is the :class:`LogSource` (line and
    malformed-line counts), ``summary`` and ``rec`` the replay's summary and reconstructor."""

    def __init__(self, path: str, *, bitrate: int = 1_000_000, window: float = 0.1,
                 fmt: str | None = None):
        self.path = str(path)
        self.decoder = Decoder()
        self.summary = Summary(bitrate, window)
        self.segments = self.summary.segments = SegmentLoads(bitrate, window)
        self.rec = Reconstructor()
        self.classes: list[str] = []
        self._cls: dict = {}
        self.t = array("d")
        self.ident = array("I")
        self.flags = array("B")
        self.dlen = array("B")
        self.data = bytearray()
        self.cls = array("B")
        self.line = array("I")
        self.m_frame = array("i")
        self.m_kind = array("B")
        self.fold_cmds: dict[int, list[float]] = {}  # node -> times of the FOLD_CMDs to it
        self.emcy: list[tuple[int, float, int, float]] = []  # (node, t, fault code, angle)
        self.probes = 0
        self.src = LogSource(self.path, fmt=fmt, on_error=self.summary.add_malformed)

    def _class(self, key) -> int:
        c = self._cls.get(key)
        if c is None:
            if len(self.classes) >= 255:
                key = "foreign:other"
                c = self._cls.get(key)
                if c is not None:
                    return c
            c = self._cls[key] = len(self.classes)
            self.classes.append(key)
        return c

    def run(self) -> LogScan:
        classify = self.decoder.classify
        host = self.decoder.host_fns
        sadd, radd = self.summary.add, self.rec.add
        t, ident, flags, dlen, data, cls, line = (self.t, self.ident, self.flags, self.dlen,
                                                 self.data, self.cls, self.line)
        m_frame, m_kind = self.m_frame, self.m_kind
        last: dict[int, bytes] = {}
        by_fn: dict[int, int] = {}
        seg_add = self.segments.add
        is_copy = ForwardedCopies().is_copy
        for lineno, f in self.src:
            seg_add(f)
            it = classify(f)
            if it.kind == "msg" and is_copy(f):
                self.summary.copies += 1
                continue
            sadd(f, it, host)
            radd(f, it)
            i = len(t)
            t.append(f.timestamp)
            ident.append(f.arbitration_id & 0x1FFFFFFF)
            flags.append((FLAG_EXTENDED if f.is_extended else 0) | (FLAG_REMOTE if f.is_remote
                         else 0) | (FLAG_ERROR if f.is_error else 0) | (FLAG_FD if f.is_fd else 0))
            d = f.data
            dlen.append(min(len(d), 255))
            data += d[:255]
            line.append(lineno)
            if it.kind == "msg":
                fn = it.fn
                c = by_fn.get(fn)
                if c is None:
                    c = by_fn[fn] = self._class(it.name)
                cls.append(c)
                mark = None
                if fn in _REPEATABLE:
                    arb = f.arbitration_id
                    if last.get(arb) == d:
                        mark = "retry"
                    else:
                        last[arb] = d
                if fn in _SPECIAL:
                    s = self._special(fn, it, f.timestamp)
                    if s is not None and (mark is None or s != "_cmd"):
                        mark = s
                if mark is not None:
                    m_frame.append(i)
                    m_kind.append(_K.get(mark, _CMD))
            elif it.kind == "error":
                cls.append(self._class("error"))
                m_frame.append(i)
                m_kind.append(_K["error"])
            else:
                cls.append(self._class("foreign:" + str(it.reason)))
        # a pipelined fold's FOLD_CMD is the host stepping in; an online fold's is its command
        if self.probes == 0:
            for j in range(len(self.m_frame)):
                if self.m_kind[j] == _CMD:
                    self.m_kind[j] = _K["host"]
        else:
            keep = [j for j in range(len(self.m_frame)) if self.m_kind[j] != _CMD]
            self.m_frame = array("i", (self.m_frame[j] for j in keep))
            self.m_kind = array("B", (self.m_kind[j] for j in keep))
        return self

    def _special(self, fn: int, it, ts: float) -> str | None:
        sig = it.signals
        if fn == Fn.ESTOP:
            return "estop"
        if fn == Fn.EMCY:
            self.emcy.append((it.node, ts, int(sig["FaultCode"]), float(sig["Angle"])))
            return "emcy"
        if fn == Fn.FOLD_CMD or fn == Fn.PROBE_CMD:
            if fn == Fn.PROBE_CMD:
                self.probes += 1
                return None  # an online host's retry repeats the frame: a repeat above
            self.fold_cmds.setdefault(it.node, []).append(ts)
            if sig["Flags"] & FLAG_RETRY:
                return "retry"
            return "_cmd"  # decided at the end of the log (pipelined or online fold)
        if fn == Fn.ACK:
            return "nack" if sig["Result"] == AckResult.nack else None
        if fn == Fn.STATUS_REQ:
            return "host"
        if fn == Fn.BOOTUP:
            return "reboot" if sig["Reason"] != BootReason.power_on else None
        return None

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def ours(self) -> int:
        """Frames that are chainfold messages."""
        return self.summary.per_kind.get("msg", 0)

"""Re-inject a log's host frames into a fresh simulated fleet and compare the answers.

The host's frames (every frame whose function code the DBC gives to the host: ESTOP, NMT,
FOLD_CMD, PROBE_CMD, STATUS_REQ, PLAN_BEGIN/CHUNK/END, AUTH) are sent by one port on a new
:class:`bus.simbus.SimBus`, each at the time it started on the wire in the log (its candump
timestamp, the end of the frame, minus its exact length at ``bitrate``, less 0.75 us so the
microsecond rounding of the log can never make it late: it joins the same arbitration as it
did). A :class:`link_firmware.sim.Fleet` of ``n_links`` links (from the log: the tail's
enumeration report, else the highest node heard) in a :class:`link_firmware.sim.World`
with the base pose of ``--plan`` (or ``--link-length`` / ``--base``) and the boundary region
``--shape`` is powered on at virtual time 0 (log time ``time_offset``:
``bus.logs.SIM_LOG_EPOCH`` for the logs of ``chainfold run --log``) and answers.

Every frame on the simulated wire (host frames included) is compared, in order, with the log
(same arbitration ID, data, and flags: extended / remote / error / FD): a simulated run
replays frame-identically. The first difference is reported with its index (0-based frame
number, and the log's line), the expected frame (the log's) and the one the simulation put on
the wire instead (or "nothing" when one side ended). Frames the simulation sends after the
log's last timestamp (+ ``tail``) are not compared (the recording had stopped). Timing is
compared too (max difference of timestamps over the identical prefix) but does not count as
a difference. Both streams are consumed as they go: memory does not grow with the log.

A log of a segmented network (several interfaces, ``chainfold run --log``'s ``can0``,
``can1``, ...) is re-injected into a simulated network of the same layout: the segments are
the interfaces in their natural order, their size is inferred from where each link's frames
start (:func:`infer_layout`; ``segment_size`` overrides it), the host's frames are those of the
first interface, and every frame is compared with its interface too.
"""
from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from bus.logs import SIM_LOG_EPOCH
from bus.network import Layout
from bus.protocol import ChainKind, Fn, function_of

from .bits import wire_bits
from .decode import Decoder
from .network import ForwardedCopies, interface_order
from .reader import LogSource

EARLY = 0.75e-6  # s: submit this much before the start implied by the (rounded) log stamp


@dataclass
class ReinjectResult:
    identical: bool = False
    compared: int = 0
    log_frames: int = 0
    sim_frames: int = 0
    host_frames: int = 0
    n_links: int = 0
    first_diff: dict | None = None
    max_dt: float = 0.0
    after_end: int = 0
    sim_time: float = 0.0
    segments: int = 1
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return dict(self.__dict__)

    def text(self) -> str:
        net = "" if self.segments <= 1 else f" on {self.segments} segments"
        out = ["== reinject ==",
               f"fleet of {self.n_links} links{net}, {self.host_frames} host frames "
               f"re-injected, {self.sim_time:.6f} s simulated"]
        if self.identical:
            out.append(f"identical: {self.compared} frames, same IDs, data and order "
                       f"(max timestamp difference {self.max_dt * 1e6:.1f} us)")
        else:
            d = self.first_diff or {}
            out.append(f"DIFFERENT after {self.compared} identical frames "
                       f"(max timestamp difference so far {self.max_dt * 1e6:.1f} us)")
            out.append(f"  first difference at frame {d.get('index')} (log line "
                       f"{d.get('line')}):")
            out.append(f"    expected (log): {d.get('expected')}")
            out.append(f"    got (sim):      {d.get('got')}")
        out.append(f"log frames {self.log_frames}, simulated frames {self.sim_frames}"
                   + (f" (+{self.after_end} after the log's end, not compared)"
                      if self.after_end else ""))
        out.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(out)


#: the longest log (seconds of simulated time) re-injected: a longer one is almost surely
#: timestamps that jump (a clock set, a junk line), and would simulate an idle fleet for days
MAX_SPAN_S = 1e6


def _scan_links(path, strict, fmt, dec: Decoder) -> tuple[int, float | None, int, float | None,
                                                          int | None, dict]:
    """(links from the log, last timestamp, frames, first timestamp, first line whose
    timestamp goes back, {node: the interface its frames start on}): the tail's enumeration
    report if any."""
    enum = None
    top = 0
    last = first = None
    back = None
    n = 0
    copies = ForwardedCopies()
    origin: dict = {}
    for lineno, f in LogSource(path, strict=strict, fmt=fmt):
        n += 1
        if last is not None and f.timestamp < last and back is None:
            back = lineno
        last = f.timestamp
        if first is None:
            first = f.timestamp
        it = dec.classify(f)
        if it.kind != "msg":
            continue
        if copies.is_copy(f) or it.fn in dec.host_fns:
            continue
        origin.setdefault(it.node, f.channel)
        if it.fn == Fn.CHAIN_REPORT and it.signals["Kind"] == ChainKind.enumerated and enum is None:
            enum = it.signals["Count"]
        if it.node > top:
            top = it.node
    return (enum or top), last, n, first, back, origin


def infer_layout(links: int, origin: dict) -> tuple[Layout | None, list]:
    """The segments of a log's network from where each link's frames start (``origin``:
    node -> interface): ``(layout, interfaces in segment order)``; (None, interfaces) when no
    segment size fits them all. One interface: the flat bus."""
    chans = interface_order({c for c in origin.values()})
    if len(chans) <= 1:
        return Layout.flat(links), chans
    idx = {c: j for j, c in enumerate(chans)}
    lo, hi = 1, links
    for node, ch in origin.items():
        j = idx[ch]
        if not 1 <= node <= links:
            continue
        lo = max(lo, -(-node // (j + 1)))          # node <= (j + 1) * per
        if j > 0:
            hi = min(hi, (node - 1) // j)          # node > j * per
    for per in range(lo, hi + 1):
        lay = Layout(links, per + 1)
        if lay.n_segments == len(chans) and all(
                chans[lay.segment_of(k)] == ch for k, ch in origin.items() if 1 <= k <= links):
            return lay, chans
    return None, chans


def _describe(dec: Decoder, f, interface=None) -> str:
    if f is None:
        return "nothing"
    text = dec.human(f, dec.classify(f))
    return text if interface is None else f"{text}  @{interface}"


def _name_of(iface: dict, segment: int) -> str:
    for name, j in iface.items():
        if j == segment:
            return str(name)
    return f"segment {segment}"


def reinject(path, *, base=None, plan_json: dict | None = None, shape=None,
             n_links: int | None = None, bitrate: int = 1_000_000,
             time_offset: float | None = None, tail: float = 0.01, strict: bool = False,
             fmt: str | None = None, faults=None, seed: int = 0,
             shared_chunks: bool | None = None,
             segment_size: int | None = None) -> ReinjectResult:
    from bus.clock import run_virtual
    return run_virtual(reinject_async(
        path, base=base, plan_json=plan_json, shape=shape, n_links=n_links, bitrate=bitrate,
        time_offset=time_offset, tail=tail, strict=strict, fmt=fmt, faults=faults, seed=seed,
        shared_chunks=shared_chunks, segment_size=segment_size))


async def reinject_async(path, *, base=None, plan_json=None, shape=None, n_links=None,
                         bitrate=1_000_000, time_offset=None, tail=0.01, strict=False,
                         fmt=None, faults=None, seed=0, shared_chunks=None,
                         segment_size=None) -> ReinjectResult:
    from chainfold.sim.rig import SimRig

    dec = Decoder()
    res = ReinjectResult()
    links, t_last, nlog, t_first, back, origin = _scan_links(path, strict, fmt, dec)
    links = n_links or links
    res.log_frames = nlog
    why = _not_replayable(links, back, t_first, t_last)
    if why is not None:
        res.notes.append(why)
        return res
    res.n_links = links
    off = _power_on(time_offset, t_first, res.notes)
    if t_last is not None and t_last - off > MAX_SPAN_S:
        res.notes.append(f"the log ends {t_last - off:.0f} s after the power-on at log time "
                         f"{off:.6f} (more than {MAX_SPAN_S:.0f} s): not re-injected "
                         "(--time-offset to set the power-on)")
        return res
    t_end = (t_last if t_last is not None else off) - off + tail
    layout, chans, why = _segments(links, origin, segment_size)
    if layout is None:
        res.notes.append(why)
        return res
    res.segments = layout.n_segments
    world = _world(links, base, plan_json, shape)
    iface = {c: j for j, c in enumerate(chans)} if len(chans) > 1 else None
    async with SimRig(links, world, seed=seed, bitrate=bitrate, faults=faults,
                      shared_chunks=shared_chunks, layout=layout) as rig:
        cmp = _Comparison(res, dec, iter(LogSource(path, strict=strict, fmt=fmt)), rig.t0, off,
                          t_end, iface)
        net = rig.network
        if iface is None:
            rig.bus.add_tap(cmp.tap)
        else:
            for j, b in enumerate(net.buses):
                b.add_tap(lambda f, j=j: cmp.tap(f, j))
        host = rig.bus.attach("replay-host", filters=[(0x1FFFFFFF, 0x1FFFFFFF)],
                              callback=lambda f: None)
        replay = _HostReplay(res, host, iter(LogSource(path, strict=strict, fmt=fmt)),
                             dec.host_fns, rig.loop, rig.t0, off, 1.0 / bitrate,
                             chans[0] if iface is not None else None)
        rig.start()  # powered on at virtual time 0 (log time ``off``); node events scheduled
        replay.schedule(replay.next_host())
        await asyncio.sleep(max(0.0, t_end))
        await asyncio.sleep(0)
        res.sim_time = asyncio.get_running_loop().time() - rig.t0  # the rig's loop
    cmp.finish()
    res.identical = res.first_diff is None and res.compared == nlog
    return res


def _not_replayable(links: int, back, t_first, t_last) -> str | None:
    """Why the log cannot be re-injected at all (None: it can): time going back, a span
    longer than :data:`MAX_SPAN_S`, no link frame."""
    span = t_last - t_first if t_first is not None and t_last is not None else 0.0
    if back is not None:
        return f"timestamps go back at line {back}: cannot re-inject out of time order"
    if span > MAX_SPAN_S:
        return f"the log spans {span:.0f} s (more than {MAX_SPAN_S:.0f} s): not re-injected"
    if not links:
        return "no link frame in the log: nothing to re-inject into"
    return None


def _power_on(time_offset, t_first, notes: list[str]) -> float:
    """The log time at which the fleet powers on: ``--time-offset``, else a simulated run's
    epoch, else just before the first frame of a wall-clock log (said in ``notes``), else 0."""
    if time_offset is None and t_first is not None and \
            SIM_LOG_EPOCH <= t_first < SIM_LOG_EPOCH + MAX_SPAN_S:
        time_offset = SIM_LOG_EPOCH  # a simulated run's log (chainfold run --log)
    elif time_offset is None and t_first is not None and t_first > 1e6:
        # wall-clock stamps (candump, an epoch offset): power the fleet on just before the
        # first frame; the exact instant is not in the log, so timing-dependent answers may differ
        time_offset = t_first - 0.001
        notes.append(f"log stamps look like wall-clock time: fleet powered on at log time "
                     f"{time_offset:.6f} (--time-offset to set it)")
    return float(time_offset or 0.0)


def _segments(links: int, origin, segment_size):
    """The network's segments and the log's interfaces: ``(layout, channels, "")``, or
    ``(None, channels, why)`` when the log fits no layout (or not ``--segment-size``'s)."""
    layout, chans = infer_layout(links, origin)
    if segment_size is not None:
        layout = Layout(links, segment_size)
        if len(chans) > 1 and layout.n_segments != len(chans):
            return None, chans, (f"--segment-size {segment_size} makes {layout.n_segments} "
                                 f"segments, the log has {len(chans)} interfaces: not "
                                 f"re-injected")
    if layout is None:
        return None, chans, (f"the log's {len(chans)} interfaces fit no layout of segments "
                             f"(each link's frames start on its segment's): not re-injected "
                             f"(--segment-size to say it)")
    return layout, chans, ""


def _world(links: int, base, plan_json, shape):
    """The world the fleet folds in: the pose of ``--plan`` or ``--base``, the default's else."""
    from link_firmware.sim import World
    if plan_json is not None:
        return World.from_plan(plan_json, n_links=links, target=shape)
    if base is not None:
        return World(links, base.link_length, base.p0, base.direction_deg, target=shape)
    return World(links, 1.0, target=shape)


class _Comparison:
    """A tap that reads the log in step with the simulated wire: the first difference, the
    frames compared, the timing difference over the identical prefix."""

    def __init__(self, res: ReinjectResult, dec: Decoder, expect_it, t0: float, off: float,
                 t_end: float, iface: dict | None = None):
        self.res, self.dec, self.expect_it = res, dec, expect_it
        self.t0, self.off, self.t_end = t0, off, t_end
        self.iface = iface  # interface name -> segment (a segmented network's log)
        self.done = False

    def tap(self, frame, segment: int | None = None) -> None:
        res = self.res
        if frame.timestamp - self.t0 > self.t_end:
            res.after_end += 1
            return
        res.sim_frames += 1
        if self.done:
            return
        nxt = next(self.expect_it, None)
        if nxt is None:
            res.first_diff = {"index": res.compared, "line": None, "expected": "nothing",
                              "got": _describe(self.dec, frame)}
            self.done = True
            return
        lineno, exp = nxt
        where = None if self.iface is None else self.iface.get(exp.channel)
        if exp.key() != frame.key() or where != segment:
            got = frame.copy(timestamp=frame.timestamp - self.t0 + self.off)
            res.first_diff = {"index": res.compared, "line": lineno,
                              "expected": _describe(self.dec, exp, exp.channel
                                                    if self.iface else None),
                              "got": _describe(self.dec, got, None if segment is None else
                                               _name_of(self.iface or {}, segment))}
            self.done = True
            return
        dt = abs(frame.timestamp - self.t0 + self.off - exp.timestamp)
        if dt > res.max_dt:
            res.max_dt = dt
        res.compared += 1

    def finish(self) -> None:
        """What the log holds beyond the simulated stream is a difference too."""
        res = self.res
        if res.first_diff is None:
            nxt = next(self.expect_it, None)
            if nxt is not None:
                lineno, exp = nxt
                res.first_diff = {"index": res.compared, "line": lineno,
                                  "expected": _describe(self.dec, exp), "got": "nothing"}


class _HostReplay:
    """The log's host frames, each sent when it started on the log's wire (its stamp, the end
    of the frame, less its length at the bit rate and ``EARLY``)."""

    def __init__(self, res: ReinjectResult, port, src, host_fns, loop, t0: float, off: float,
                 bit_time: float, interface=None):
        self.res, self.port, self.src, self.host_fns = res, port, src, host_fns
        self.loop, self.t0, self.off, self.bit_time = loop, t0, off, bit_time
        self.interface = interface  # a segmented network's log: the host's interface only

    def next_host(self):
        for _, f in self.src:
            if f.is_error or not f.is_extended:
                continue
            if self.interface is not None and f.channel != self.interface:
                continue
            if function_of(f.arbitration_id) in self.host_fns:
                return f
        return None

    def schedule(self, f) -> None:
        if f is None:
            return
        start = f.timestamp - self.off - wire_bits(f) * self.bit_time - EARLY
        when = self.t0 + start
        if when <= self.loop.time():
            self.loop.call_soon(self.fire, f)
        else:
            self.loop.call_at(when, self.fire, f)

    def fire(self, f) -> None:
        self.res.host_frames += 1
        self.port.send(f.copy(timestamp=0.0))
        self.schedule(self.next_host())

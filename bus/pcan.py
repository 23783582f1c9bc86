"""The port API over any python-can interface (``virtual``, ``socketcan``, ``remote``, ...).

    bus = PcanBus(interface="socketcan", channel="vcan0")     # or PcanBus() for python-can's
    port = bus.attach("host")                                 # config file / CAN_* env vars
    port.send(frame); f = await port.recv(1.0)

One python-can ``Bus`` object per process serves any number of ports (a fleet of 10^4 link
emulators shares one): frames from the wire go through the same indexed filter dispatch as the
simulated bus, and a frame sent by one local port is also delivered to the other local ports
(as the other nodes of a real bus would hear it).

Reading is done on the event loop, never by a thread: with ``loop.add_reader`` on the bus's
file descriptor when it has one (socketcan, remote), otherwise by a loop task that drains
non-blocking ``recv(0)`` and sleeps ``poll_interval`` when there is nothing (virtual).
Frame timestamps are the loop's clock at reception. Bus-load statistics are estimated from the
exact frame lengths (:func:`bus.wire.frame_bits`) at the configured bitrate (``-b``, else what
the interface says, else :data:`bus.protocol.DEFAULT_BITRATE`; ``bitrate_source`` says which).

Failures (:mod:`bus.errors`):

* a **transient** send error (a full transmit buffer, ``ENOBUFS``, a send timeout) is retried:
  the frame waits, in order with the frames sent after it, and goes out again every
  ``retry_interval`` for up to ``send_retry_s``; then it is dropped and counted;
* any **fatal** error (the socket closed, the interface down, a ``CanOperationError`` or
  ``OSError`` that is not transient, any exception of the interface's ``recv``) stops the
  reader at once. With ``reconnect`` seconds and a way to ``reopen`` the interface, the bus
  tries to open it again every ``reconnect_interval`` meanwhile (frames sent while it is down
  are dropped and counted: the protocol's own retries cover them); otherwise, or when that
  time is up, the bus is **lost**: ``lost`` is a :class:`bus.interface.BusLost` naming the
  cause, the loss listeners are called once, and every later send is dropped;
* error frames the interface delivers (SocketCAN reports its controller's state so) update
  ``controller_state`` (``error_active``, ``error_warning``, ``error_passive``, ``bus_off``),
  counted in ``controller_states`` and told to the state listeners.

Configuration is python-can's: keyword arguments of ``can.Bus`` (interface, channel, bitrate,
...), falling back to its config file (``~/can.conf``, ``~/.canrc``, ``$CAN_CONFIG``) and
environment variables (``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_BITRATE``). For a command
line, :func:`add_bus_arguments` adds ``-i/--interface``, ``-c/--channel``, ``-b/--bitrate``
(and ``--reconnect``) and :func:`from_namespace` opens the bus from the parsed arguments.
"""
from __future__ import annotations

import argparse
import asyncio
import logging
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

import can

from .dispatch import Dispatcher
from .errors import controller_state, is_transient, one_line
from .frame import Frame
from .interface import BusLost
from .port import Filters, FrameDone, Port, normalize_filters
from .protocol import DEFAULT_BITRATE
from .remote import RemoteServer, free_port
from .stats import BusStats
from .wire import frame_bits

__all__ = [
    "BusOpenError",
    "PcanBus",
    "PcanPort",
    "RemoteServer",
    "add_bus_arguments",
    "free_port",
    "from_message",
    "from_namespace",
    "open_bus",
    "resolved_config",
    "to_message",
]

log = logging.getLogger(__name__)


def to_message(frame: Frame) -> can.Message:
    return can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                       is_extended_id=frame.is_extended, is_remote_frame=frame.is_remote,
                       is_error_frame=frame.is_error, is_fd=frame.is_fd,
                       dlc=len(frame.data), check=False)


def from_message(msg: can.Message, timestamp: float | None = None) -> Frame:
    return Frame(msg.arbitration_id, bytes(msg.data), is_extended=msg.is_extended_id,
                 is_remote=msg.is_remote_frame, is_error=msg.is_error_frame, is_fd=msg.is_fd,
                 timestamp=msg.timestamp if timestamp is None else timestamp,
                 channel=str(msg.channel) if msg.channel is not None else None)


class PcanPort(Port):
    def __init__(self, owner: PcanBus, name: str, **kw: Any):
        super().__init__(name, **kw)
        self.owner = owner

    def _submit(self, frame: Frame, fut: FrameDone) -> None:
        self.owner._send(self, frame, fut)

    async def recv(self, timeout: float | None = None) -> Frame | None:
        self.owner.start()  # ports attached outside the loop start reading on first use
        return await super().recv(timeout)

    def set_filters(self, filters: Filters) -> None:
        self.filters = normalize_filters(filters)
        self.owner.dispatcher.refilter(self)

    def close(self) -> None:
        if not self.closed:
            self.owner.detach(self)
        super().close()


class PcanBus:
    """Ports over one python-can bus. Pass ``bus=`` an open ``can.BusABC`` or the arguments of
    ``can.Bus`` (None values are left to python-can's configuration). ``reopen`` opens the
    interface again (given arguments instead of ``bus``: ``can.Bus`` with them)."""

    def __init__(self, bus: can.BusABC | None = None, *, interface: str | None = None,
                 channel: Any = None, bitrate: int | None = None, poll_interval: float = 0.001,
                 send_timeout: float = 0.2, stats_window: float = 0.1, loopback: bool = True,
                 name: str | None = None, send_retry_s: float = 1.0,
                 retry_interval: float = 0.005, reconnect: float = 0.0,
                 reconnect_interval: float = 0.5,
                 reopen: Callable[[], can.BusABC] | None = None, **kwargs: Any):
        self.owns_bus = bus is None
        if bus is None:
            cfg: dict[str, Any] = {k: v for k, v in (("interface", interface),
                                                     ("channel", channel),
                                                     ("bitrate", bitrate)) if v is not None}
            cfg.update(kwargs)
            bus = can.Bus(**cfg)
            if reopen is None:
                reopen = lambda: can.Bus(**cfg)  # noqa: E731
        self.can_bus = bus
        iface_rate = getattr(bus, "bitrate", None)
        self.bitrate: int = int(bitrate or iface_rate or DEFAULT_BITRATE)
        self.bitrate_source = "given" if bitrate else "interface" if iface_rate else "default"
        self.poll_interval = poll_interval
        self.send_timeout = send_timeout
        self.send_retry_s = send_retry_s
        self.retry_interval = retry_interval
        self.reconnect = reconnect
        self.reconnect_interval = reconnect_interval
        self.reopen = reopen
        self.loopback = loopback
        self.name = name or str(getattr(bus, "channel_info", "can"))
        self.dispatcher = Dispatcher()
        self.ports: list[PcanPort] = []
        self.taps: list[Callable[[Frame], None]] = []
        self.stats = BusStats(stats_window)
        self.tx_errors = 0       # send failures of any kind
        self.tx_retries = 0      # transient failures retried
        self.rx_frames = 0
        self.tx_frames = 0
        self.reconnects = 0
        self.lost: BusLost | None = None
        self.down: str | None = None  # the cause while reconnecting
        self.controller_state = "error_active"
        self.controller_states: Counter = Counter()  # state -> times entered
        self._loss_listeners: list[Callable[[BusLost], None]] = []
        self._state_listeners: list[Callable[[str, Frame], None]] = []
        self._retry: deque[tuple[PcanPort, Frame, FrameDone, float]] = deque()
        self._retry_handle: asyncio.TimerHandle | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._fd: int | None = None
        self._task: asyncio.Task | None = None
        self._reconnect_task: asyncio.Task | None = None
        self.closed = False

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        """Start reading on the running loop (called by ``attach`` inside a loop)."""
        if self._loop is not None:
            return
        self._loop = asyncio.get_running_loop()
        self._start_reader()

    def _start_reader(self) -> None:
        loop = self._loop
        assert loop is not None
        fd = None
        try:
            fd = self.can_bus.fileno()
        except (NotImplementedError, AttributeError, OSError):
            fd = None
        if isinstance(fd, int) and fd >= 0:
            self._fd = fd
            loop.add_reader(fd, self._drain)
        else:
            self._task = loop.create_task(self._pump(), name=f"pcan-pump-{self.name}")

    def _stop_reader(self) -> None:
        if self._fd is not None and self._loop is not None and not self._loop.is_closed():
            self._loop.remove_reader(self._fd)
        self._fd = None
        if self._task is not None:
            if self._task is not _current_task():
                self._task.cancel()
            self._task = None

    @property
    def mode(self) -> str:
        """``"fd"`` (add_reader) or ``"poll"`` (loop task), once started."""
        return "fd" if self._fd is not None else "poll" if self._task is not None else "idle"

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._stop_reader()
        for t in (self._reconnect_task,):
            if t is not None:
                t.cancel()
        if self._retry_handle is not None:
            self._retry_handle.cancel()
        for p in list(self.ports):
            Port.close(p)
        if self.owns_bus:
            self._shutdown(self.can_bus)

    def _shutdown(self, bus: can.BusABC) -> None:
        """Shut the python-can bus down; an interface already gone may fail doing it."""
        try:
            bus.shutdown()
        except Exception as e:  # a closed socket, a dead server
            log.debug("%s: shutdown: %s", self.name, e)
            try:
                can.BusABC.shutdown(bus)
            except Exception:
                pass

    def __enter__(self) -> PcanBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- loss and controller state ---------------------------------------------------------
    def add_loss_listener(self, fn: Callable[[BusLost], None]) -> None:
        if self.lost is not None:
            fn(self.lost)
        else:
            self._loss_listeners.append(fn)

    def add_state_listener(self, fn: Callable[[str, Frame], None]) -> None:
        """``fn(state, error_frame)`` when the controller's state changes."""
        self._state_listeners.append(fn)

    def _fatal(self, exc: BaseException, where: str) -> None:
        """A fatal interface error: stop reading; reconnect if asked to, else the bus is lost."""
        if self.lost is not None or self.down is not None or self.closed:
            return
        cause = f"{where} failed on {self.name}: {one_line(exc)}"
        self._stop_reader()
        if self.reconnect > 0 and self.reopen is not None and self._loop is not None:
            self.down = cause
            log.warning("%s; reconnecting for up to %g s", cause, self.reconnect)
            self._reconnect_task = self._loop.create_task(self._reconnecting(exc))
            return
        self._lose(BusLost(cause, exc))

    def _lose(self, lost: BusLost) -> None:
        self.lost = lost
        self.down = None
        log.info("%s", lost)
        while self._retry:
            _, _, fut, _ = self._retry.popleft()
            self._drop(fut, lost)
        for fn in self._loss_listeners:
            try:
                fn(lost)
            except Exception as e:  # a listener must not stop the others
                log.error("%s: loss listener raised %r", self.name, e)
        self._loss_listeners.clear()

    async def _reconnecting(self, first: BaseException) -> None:
        loop = self._loop
        assert loop is not None and self.reopen is not None
        deadline = loop.time() + self.reconnect
        old = self.can_bus
        self._shutdown(old)
        last: BaseException = first
        while loop.time() < deadline:
            await asyncio.sleep(min(self.reconnect_interval, max(0.0, deadline - loop.time())))
            try:
                self.can_bus = self.reopen()
            except Exception as e:  # still gone
                last = e
                continue
            self.reconnects += 1
            self.down = None
            log.warning("%s: reconnected", self.name)
            self._start_reader()
            return
        cause = self.down or one_line(last)
        self._lose(BusLost(f"{cause} (no reconnection within {self.reconnect:g} s: "
                           f"{one_line(last)})", last))

    def _on_error_frame(self, f: Frame) -> None:
        st = controller_state(f.arbitration_id, f.data)
        if st is None or st == self.controller_state:
            return
        log.info("%s: controller %s -> %s", self.name, self.controller_state, st)
        self.controller_state = st
        self.controller_states[st] += 1
        for fn in self._state_listeners:
            fn(st, f)

    # -- ports -----------------------------------------------------------------------------
    def attach(self, name: str | None = None, filters: Filters = None, *,
               callback: Callable[[Frame], None] | None = None,
               rx_queue_size: int | None = None, receive_own: bool = False,
               receive_errors: bool = False, node: int | None = None,
               **_ignored: Any) -> PcanPort:
        p = PcanPort(self, name or f"port{len(self.ports)}", filters=filters, callback=callback,
                     rx_queue_size=rx_queue_size, receive_own=receive_own,
                     receive_errors=receive_errors, node=node)
        self.ports.append(p)
        self.dispatcher.add(p)
        try:
            asyncio.get_running_loop()
        except RuntimeError:
            pass
        else:
            self.start()
        return p

    def detach(self, port: PcanPort) -> None:
        self.dispatcher.remove(port)
        if port in self.ports:
            self.ports.remove(port)

    def add_tap(self, fn: Callable[[Frame], None]) -> None:
        self.taps.append(fn)

    def remove_tap(self, fn: Callable[[Frame], None]) -> None:
        self.taps.remove(fn)

    def time(self) -> float:
        return (self._loop or asyncio.get_running_loop()).time()

    async def wait_idle(self) -> None:
        """Until the frames waiting for a retry have gone (or been dropped), and the reader
        has caught up once."""
        while self._retry and self.lost is None and not self.closed:
            await asyncio.sleep(self.retry_interval)
        await asyncio.sleep(0)

    # -- data path -------------------------------------------------------------------------
    def _account(self, f: Frame, now: float) -> None:
        if f.is_error:
            self.stats.error_frames += 1
            return
        n = frame_bits(f.arbitration_id, f.data, f.is_extended, f.is_remote)
        st = self.stats
        st.frames += 1
        st.bits += n
        st.per_id[f.arbitration_id] += 1
        st.per_node[f.sender or "wire"] += 1
        st._busy(now - n / self.bitrate, now)

    def _drop(self, fut: FrameDone, exc: BaseException,
              port: PcanPort | None = None) -> None:
        self.stats.tx_dropped += 1
        if port is not None:
            port.tx_dropped += 1
        if fut is not None and not fut.done():
            fut.set_exception(exc)

    def _send(self, port: PcanPort, frame: Frame, fut: FrameDone) -> None:
        if self._loop is None:
            self.start()
        if self.lost is not None or self.down is not None:
            self.tx_errors += 1
            self._drop(fut, self.lost or ConnectionError(self.down or "bus down"), port)
            return
        if self._retry:  # frames wait behind the one being retried, in order
            self._retry.append((port, frame, fut, self.time() + self.send_retry_s))
            return
        self._send_now(port, frame, fut)

    def _send_now(self, port: PcanPort, frame: Frame, fut: FrameDone,
                  deadline: float | None = None) -> bool:
        """Send one frame; False if it must wait for a retry (queued at the front)."""
        loop = self._loop
        assert loop is not None
        try:
            self.can_bus.send(to_message(frame), timeout=self.send_timeout)
        except Exception as e:  # python-can raises CanError; interfaces may raise anything
            self.tx_errors += 1
            if is_transient(e):
                now = loop.time()
                if deadline is None:
                    deadline = now + self.send_retry_s
                if now < deadline:
                    self.tx_retries += 1
                    self._retry.appendleft((port, frame, fut, deadline))
                    self._schedule_retry()
                    return False
                log.warning("%s: dropped a frame after %g s of retries: %s", port.name,
                            self.send_retry_s, one_line(e))
                self._drop(fut, e, port)
                return True
            self._drop(fut, e, port)
            self._fatal(e, "send")
            return True
        now = loop.time()
        self.tx_frames += 1
        wire = Frame(frame.arbitration_id, frame.data, is_extended=frame.is_extended,
                     is_remote=frame.is_remote, is_fd=frame.is_fd, timestamp=now,
                     channel=self.name, sender=port.name)
        self._account(wire, now)
        for t in self.taps:
            t(wire)
        if self.loopback:
            self.dispatcher.dispatch(wire, port)
        if fut is not None and not fut.done():
            fut.set_result(now)
        return True

    def _schedule_retry(self) -> None:
        if self._retry_handle is None and self._loop is not None:
            self._retry_handle = self._loop.call_later(self.retry_interval, self._retry_sends)

    def _retry_sends(self) -> None:
        self._retry_handle = None
        while self._retry and self.lost is None and self.down is None and not self.closed:
            port, frame, fut, deadline = self._retry.popleft()
            if not self._send_now(port, frame, fut, deadline):
                return  # still full: _send_now queued it again and scheduled the next try

    def _drain(self, limit: int = 1000) -> int:
        bus = self.can_bus
        loop = self._loop
        assert loop is not None
        n = 0
        while n < limit and self.lost is None and self.down is None:
            try:
                msg = bus.recv(0)
            except Exception as e:  # any failure to read: the interface is gone
                if is_transient(e) and isinstance(e, OSError) and not isinstance(e, can.CanError):
                    break  # EAGAIN / EINTR from a raw socket: try again later
                self._fatal(e, "receive")
                break
            if msg is None:
                break
            n += 1
            now = loop.time()
            f = from_message(msg, now)
            f.channel = self.name
            self.rx_frames += 1
            self._account(f, now)
            for t in self.taps:
                t(f)
            if f.is_error:
                self._on_error_frame(f)
                for p in self.ports:
                    if p.receive_errors:
                        self.dispatcher.deliver(p, f)
            else:
                self.dispatcher.dispatch(f, None)
        return n

    async def _pump(self) -> None:
        while not self.closed and self.lost is None and self.down is None:
            n = self._drain()
            await asyncio.sleep(0 if n else self.poll_interval)


def _current_task() -> asyncio.Task | None:
    try:
        return asyncio.current_task()
    except RuntimeError:
        return None


# -- the python-can way of configuring a bus ------------------------------------------------
class _Channels(argparse.Action):
    """``-c`` given again adds a channel (one per bus segment, docs/segments.md): ``channels``
    lists them all, ``channel`` stays the first (what one python-can bus opens)."""

    def __call__(self, parser, namespace, values, option_string=None):
        chans = [*(getattr(namespace, "channels", None) or []), values]
        namespace.channels = chans
        setattr(namespace, self.dest, chans[0])


def add_bus_arguments(parser: argparse.ArgumentParser, **kw: Any) -> None:
    """``-i/--interface``, ``-c/--channel``, ``-b/--bitrate`` (and python-can's other bus
    options), exactly as python-can's own command-line tools take them; and ``--reconnect``.
    ``-c`` may be given once per bus segment: ``channels`` has them all, ``channel`` the
    first."""
    import can.cli
    can.cli.add_bus_arguments(parser, **kw)
    for a in parser._actions:
        if a.dest == "channel" and type(a) is argparse._StoreAction:
            a.__class__ = _Channels  # type: ignore[assignment]  # -c repeatable
    parser.add_argument(
        "--reconnect", type=float, default=0.0, metavar="SECONDS",
        help="when the CAN interface fails, try to open it again for this long before giving "
             "up (default 0: a lost bus ends the run at once)")


class BusOpenError(OSError):
    """A python-can bus could not be opened, or not as asked; the message is one line."""


def _refuse_fd(ns: argparse.Namespace) -> None:
    timing = getattr(ns, "timing", None)
    if getattr(ns, "fd", False) or getattr(ns, "data_bitrate", None) or \
            type(timing).__name__ == "BitTimingFd":
        raise BusOpenError(
            "CAN FD is not supported: the chainfold protocol is classic CAN (29-bit IDs, at "
            "most 8 data bytes, see docs/protocol.md); leave out --fd / --data-bitrate")


def from_namespace(ns: argparse.Namespace, **kw: Any) -> PcanBus:
    """Open a :class:`PcanBus` from arguments added by :func:`add_bus_arguments`; missing ones
    come from python-can's config file and environment variables. CAN FD is refused."""
    import can.cli
    _refuse_fd(ns)
    reconnect = float(getattr(ns, "reconnect", 0.0) or 0.0)
    if reconnect < 0:
        raise BusOpenError(f"--reconnect {reconnect:g}: must be 0 or more seconds")
    try:
        raw = can.cli.create_bus_from_namespace(ns)
    except Exception as e:  # python-can: no interface configured, no such channel, ...
        cause = e.__cause__ or e
        where = ", ".join(f"{k} {getattr(ns, k)!r}" for k in ("interface", "channel")
                          if getattr(ns, k, None))
        raise BusOpenError(
            f"cannot open the CAN bus{' (' + where + ')' if where else ''}: "
            f"{str(cause).splitlines()[0] if str(cause) else type(cause).__name__}"
            + ("" if where else " (give -i/--interface and -c/--channel, or a python-can "
               "config file)")
        ) from e
    pb = PcanBus(raw, reconnect=reconnect,
                 reopen=lambda: can.cli.create_bus_from_namespace(ns), **kw)
    pb.owns_bus = True
    if getattr(ns, "bitrate", None):
        pb.bitrate = int(ns.bitrate)
        pb.bitrate_source = "given"
    return pb


def channels_of(ns: argparse.Namespace) -> list[Any]:
    """Every ``-c`` channel given (one per bus segment); ``[None]`` for none."""
    chans = getattr(ns, "channels", None)
    if chans:
        return list(chans)
    return [getattr(ns, "channel", None)]


def from_namespace_channel(ns: argparse.Namespace, channel: Any, **kw: Any) -> PcanBus:
    """:func:`from_namespace` for one of the channels given (a segment's)."""
    one = argparse.Namespace(**vars(ns))
    one.channel = channel
    one.channels = [channel]
    return from_namespace(one, **kw)


def open_bus(interface: str | None = None, channel: Any = None, bitrate: int | None = None,
             **kwargs: Any) -> PcanBus:
    """``PcanBus`` with python-can's configuration resolution (``can.util.load_config``)."""
    return PcanBus(interface=interface, channel=channel, bitrate=bitrate, **kwargs)


def resolved_config(interface: str | None = None, channel: Any = None,
                    bitrate: int | None = None) -> dict:
    """What python-can would use (config file + env + arguments), without opening a bus."""
    given = {k: v for k, v in (("interface", interface), ("channel", channel),
                               ("bitrate", bitrate)) if v is not None}
    return dict(can.util.load_config(config=given))

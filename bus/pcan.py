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
exact frame lengths (:func:`bus.simbus.frame_bits`) at the configured bitrate.

Configuration is python-can's: keyword arguments of ``can.Bus`` (interface, channel, bitrate,
...), falling back to its config file (``~/can.conf``, ``~/.canrc``, ``$CAN_CONFIG``) and
environment variables (``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_BITRATE``). For a command
line, :func:`add_bus_arguments` adds ``-i/--interface``, ``-c/--channel``, ``-b/--bitrate``
and :func:`from_namespace` opens the bus from the parsed arguments.
"""
from __future__ import annotations

import argparse
import asyncio
import logging
from typing import Any, Callable

import can

from .dispatch import Dispatcher
from .frame import Frame
from .port import Port, normalize_filters
from .simbus import BusStats, frame_bits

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
    def __init__(self, owner: "PcanBus", name: str, **kw):
        super().__init__(name, **kw)
        self.owner = owner

    def _submit(self, frame, fut):
        self.owner._send(self, frame, fut)

    async def recv(self, timeout: float | None = None):
        self.owner.start()  # ports attached outside the loop start reading on first use
        return await super().recv(timeout)

    def set_filters(self, filters) -> None:
        self.owner.dispatcher.remove(self)
        self.filters = normalize_filters(filters)
        self.owner.dispatcher.add(self)

    def close(self) -> None:
        if not self.closed:
            self.owner.detach(self)
        super().close()


class PcanBus:
    """Ports over one python-can bus. Pass ``bus=`` an open ``can.BusABC`` or the arguments of
    ``can.Bus`` (None values are left to python-can's configuration)."""

    def __init__(self, bus: can.BusABC | None = None, *, interface: str | None = None,
                 channel: Any = None, bitrate: int | None = None, poll_interval: float = 0.001,
                 send_timeout: float = 0.2, stats_window: float = 0.1, loopback: bool = True,
                 name: str | None = None, **kwargs):
        self.owns_bus = bus is None
        if bus is None:
            cfg = {k: v for k, v in (("interface", interface), ("channel", channel),
                                     ("bitrate", bitrate)) if v is not None}
            cfg.update(kwargs)
            bus = can.Bus(**cfg)
        self.can_bus = bus
        self.bitrate = bitrate or getattr(bus, "bitrate", None) or 500_000
        self.poll_interval = poll_interval
        self.send_timeout = send_timeout
        self.loopback = loopback
        self.name = name or str(getattr(bus, "channel_info", "can"))
        self.dispatcher = Dispatcher()
        self.ports: list[PcanPort] = []
        self.taps: list[Callable[[Frame], None]] = []
        self.stats = BusStats(stats_window)
        self.tx_errors = 0
        self.rx_frames = 0
        self.tx_frames = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._fd: int | None = None
        self._task: asyncio.Task | None = None
        self.closed = False

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        """Start reading on the running loop (called by ``attach`` inside a loop)."""
        if self._loop is not None:
            return
        loop = self._loop = asyncio.get_running_loop()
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

    @property
    def mode(self) -> str:
        """``"fd"`` (add_reader) or ``"poll"`` (loop task), once started."""
        return "fd" if self._fd is not None else "poll" if self._task is not None else "idle"

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self._fd is not None and self._loop is not None and not self._loop.is_closed():
            self._loop.remove_reader(self._fd)
        if self._task is not None:
            self._task.cancel()
        for p in list(self.ports):
            Port.close(p)
        if self.owns_bus:
            self.can_bus.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- ports -----------------------------------------------------------------------------
    def attach(self, name: str | None = None, filters=None, *, callback=None,
               rx_queue_size: int | None = None, receive_own: bool = False,
               receive_errors: bool = False, **_ignored) -> PcanPort:
        p = PcanPort(self, name or f"port{len(self.ports)}", filters=filters, callback=callback,
                     rx_queue_size=rx_queue_size, receive_own=receive_own,
                     receive_errors=receive_errors)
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

    def remove_tap(self, fn) -> None:
        self.taps.remove(fn)

    def time(self) -> float:
        return (self._loop or asyncio.get_running_loop()).time()

    async def wait_idle(self) -> None:
        """Sends are synchronous here; just let the reader catch up once."""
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

    def _send(self, port: PcanPort, frame: Frame, fut) -> None:
        loop = self._loop or asyncio.get_running_loop()
        if self._loop is None:
            self.start()
        try:
            self.can_bus.send(to_message(frame), timeout=self.send_timeout)
        except (can.CanError, OSError) as e:
            self.tx_errors += 1
            port.tx_dropped += 1
            self.stats.tx_dropped += 1
            log.warning("%s: send failed: %s", port.name, e)
            if fut is not None and not fut.done():
                fut.set_exception(e)
            return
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

    def _drain(self, limit: int = 1000) -> int:
        bus = self.can_bus
        loop = self._loop
        n = 0
        while n < limit:
            try:
                msg = bus.recv(0)
            except (can.CanError, OSError) as e:
                log.warning("%s: recv failed: %s", self.name, e)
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
                for p in self.ports:
                    if p.receive_errors:
                        self.dispatcher.deliver(p, f)
            else:
                self.dispatcher.dispatch(f, None)
        return n

    async def _pump(self) -> None:
        while not self.closed:
            n = self._drain()
            await asyncio.sleep(0 if n else self.poll_interval)


# -- the python-can way of configuring a bus ------------------------------------------------
def add_bus_arguments(parser: argparse.ArgumentParser, **kw) -> None:
    """``-i/--interface``, ``-c/--channel``, ``-b/--bitrate`` (and python-can's other bus
    options), exactly as python-can's own command-line tools take them."""
    import can.cli
    can.cli.add_bus_arguments(parser, **kw)


class BusOpenError(OSError):
    """A python-can bus could not be opened; the message is one line."""


def from_namespace(ns: argparse.Namespace, **kw) -> PcanBus:
    """Open a :class:`PcanBus` from arguments added by :func:`add_bus_arguments`; missing ones
    come from python-can's config file and environment variables."""
    import can.cli
    try:
        raw = can.cli.create_bus_from_namespace(ns)
    except Exception as e:  # python-can: no interface configured, no such channel, ...
        cause = e.__cause__ or e
        where = ", ".join(f"{k} {getattr(ns, k)!r}" for k in ("interface", "channel") if getattr(ns, k, None))
        raise BusOpenError(
            f"cannot open the CAN bus{' (' + where + ')' if where else ''}: "
            f"{str(cause).splitlines()[0] if str(cause) else type(cause).__name__}"
            + ("" if where else " (give -i/--interface and -c/--channel, or a python-can config file)")
        ) from e
    pb = PcanBus(raw, **kw)
    pb.owns_bus = True
    if getattr(ns, "bitrate", None):
        pb.bitrate = ns.bitrate
    return pb


def open_bus(interface: str | None = None, channel: Any = None, bitrate: int | None = None,
             **kwargs) -> PcanBus:
    """``PcanBus`` with python-can's configuration resolution (``can.util.load_config``)."""
    return PcanBus(interface=interface, channel=channel, bitrate=bitrate, **kwargs)


def resolved_config(interface: str | None = None, channel: Any = None,
                    bitrate: int | None = None) -> dict:
    """What python-can would use (config file + env + arguments), without opening a bus."""
    given = {k: v for k, v in (("interface", interface), ("channel", channel),
                               ("bitrate", bitrate)) if v is not None}
    return dict(can.util.load_config(config=given))


# -- python-can-remote server for tests and multi-process runs --------------------------------
def free_port(host: str = "127.0.0.1") -> int:
    import socket
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class RemoteServer:
    """``python -m can_remote`` as a subprocess on loopback (a real multi-process bus).

        with RemoteServer() as srv:            # srv.url == "ws://127.0.0.1:<port>/"
            bus = PcanBus(interface="remote", channel=srv.url)
    """

    def __init__(self, interface: str = "virtual", channel: str = "0", port: int | None = None,
                 host: str = "127.0.0.1", timeout: float = 15.0):
        self.interface, self.channel, self.host = interface, channel, host
        self.port = port or free_port(host)
        self.timeout = timeout
        self.proc = None

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}/"

    def start(self) -> "RemoteServer":
        import socket
        import subprocess
        import sys
        import time
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "can_remote", f"--interface={self.interface}",
             f"--channel={self.channel}", "--host", self.host, "--port", str(self.port)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"can_remote exited with {self.proc.returncode}")
            try:
                with socket.create_connection((self.host, self.port), timeout=0.2):
                    return self
            except OSError:
                time.sleep(0.05)
        self.stop()
        raise TimeoutError(f"can_remote did not listen on {self.url}")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except Exception:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

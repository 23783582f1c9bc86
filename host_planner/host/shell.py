"""Thin asyncio driver of a host core on any bus port (SimBus or PcanBus).

    shell = HostShell(core, bus)          # attaches a port named "host" that hears everything
    outcome = await shell.run(timeout=None)

``core`` is a :class:`~host_planner.host.core.HostCore` (a plan) or an
:class:`~host_planner.host.online.OnlineHostCore` (a fold decided by probes): both take the events
and return the actions of :mod:`host_planner.host.events`.

The clock is the running loop's (``loop.time()`` / ``loop.call_at``), so the same code runs on
the virtual clock of :mod:`bus.clock` and in real time. Frames heard while the core's actions
are being executed (a local port answering synchronously) are queued and handled afterwards:
the core never sees a re-entrant call.
"""
from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Callable
from typing import Any

from bus.frame import Frame
from bus.interface import Bus
from bus.interface import BusLost as BusGone
from bus.port import Port

from .events import (
    BusLost,
    CancelTimer,
    ControllerState,
    Core,
    Finished,
    FrameIn,
    Outcome,
    SendFrame,
    SetTimer,
    Start,
    TimerFired,
)


def _not_attached(*_args: object) -> Any:
    raise RuntimeError("HostShell.attach() has not run")


class HostShell:
    def __init__(self, core: Core, bus: Bus, name: str = "host"):
        self.core = core
        self.bus = bus
        self.name = name
        self.port: Port | None = None
        self._timers: dict[str, Any] = {}
        self._queue: deque = deque()
        self._busy = False
        self._done: asyncio.Future | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        # the attached loop's and port's methods, bound once by attach(): the per-frame
        # paths call them without a None check
        self._time: Callable[[], float] = _not_attached
        self._call_at: Callable[..., asyncio.TimerHandle] = _not_attached
        self._tx: Callable[[Frame], None] = _not_attached
        self.sent = 0
        self.send_errors = 0

    # -- inputs ---------------------------------------------------------------------------
    def _on_frame(self, frame: Frame) -> None:
        if frame.is_error or frame.is_remote or not frame.is_extended:
            self.core.counters["not_data"] += 1
            return
        self._feed(FrameIn(self._time(), frame.arbitration_id, frame.data))

    def _on_lost(self, lost: BusGone) -> None:
        self._feed(BusLost(self._time(), str(lost)))

    def _on_controller(self, state: str, _frame: Frame) -> None:
        self._feed(ControllerState(self._time(), state))

    def _on_timer(self, name: str) -> None:
        self._timers.pop(name, None)
        self._feed(TimerFired(self._time(), name))

    def _feed(self, ev) -> None:
        self._queue.append(ev)
        if self._busy:
            return
        self._busy = True
        try:
            while self._queue:
                self._execute(self.core.handle(self._queue.popleft()))
        finally:
            self._busy = False

    # -- outputs --------------------------------------------------------------------------
    def _execute(self, actions) -> None:
        for a in actions:
            t = type(a)
            if t is SendFrame:
                try:
                    self._tx(Frame(a.arbitration_id, a.data))
                    self.sent += 1
                except Exception:  # a full tx queue or a closed interface: retries cover it
                    self.send_errors += 1
                    self.core.counters["send_errors"] += 1
            elif t is SetTimer:
                h = self._timers.pop(a.name, None)
                if h is not None:
                    h.cancel()
                self._timers[a.name] = self._call_at(a.at, self._on_timer, a.name)
            elif t is CancelTimer:
                h = self._timers.pop(a.name, None)
                if h is not None:
                    h.cancel()
            elif t is Finished:
                for h in self._timers.values():
                    h.cancel()
                self._timers.clear()
                if self._done is not None and not self._done.done():
                    self._done.set_result(a.outcome)

    # -- lifecycle ------------------------------------------------------------------------
    def attach(self) -> None:
        if self.loop is None:
            self.loop = asyncio.get_running_loop()
        self._time, self._call_at = self.loop.time, self.loop.call_at
        if self.port is None:
            self.port = self.bus.attach(self.name, callback=self._on_frame)
            self._tx = self.port.send
            self.bus.add_loss_listener(self._on_lost)
            states = getattr(self.bus, "add_state_listener", None)  # python-can interfaces
            if states is not None:
                states(self._on_controller)

    async def run(self, timeout: float | None = None) -> Outcome:
        """Run the core to its outcome (``timeout`` in loop seconds: then a halted outcome)."""
        self.loop = asyncio.get_running_loop()
        done = self._done = self.loop.create_future()
        self.attach()
        self._feed(Start(self._time()))
        try:
            if timeout is None:
                return await done
            return await asyncio.wait_for(asyncio.shield(done), timeout)
        except TimeoutError:
            oc = Outcome(False, "halted", f"host gave up after {timeout:g} s "
                         f"(phase {self.core.phase})", 0, "host_timeout", self._time())
            self.core.outcome = oc
            # stop everything that may still move
            try:
                if self.port is not None:
                    self.port.send_msg("ESTOP", Reason=1, Session=self.core.session,
                                       Culprit=0)
            except Exception:
                pass
            return oc

    def close(self) -> None:
        for h in self._timers.values():
            h.cancel()
        self._timers.clear()
        if self.port is not None:
            self.port.close()

"""Thin driver of a :class:`bus.gateway.GatewayCore` on two bus ports, and its link's own port.

    gw = GatewayShell(GatewayCore(), loop, name="link31")
    gw.attach(segment0_bus, segment1_bus, node=31)    # controller UP on one, DOWN on the other
    link_shell.attach(gw.link_bus, filters=..., node=31)   # the module's own link talks via UP
    gw.node_assigned(31)                              # the link learned its number
    gw.power_off()                                    # the module dies: the chain is split here

The buses are anything with ``attach`` (:class:`bus.simbus.SimBus`, :class:`bus.pcan.PcanBus`);
the clock is the scheduler's (``time()`` / ``call_at``: the event loop, virtual or real). The
module's link gets a port of its own (:attr:`link_bus`): what it sends goes through the core
(into controller UP's mailboxes, its FOLD_DONE also DOWN), what controller UP takes in reaches
it through its own acceptance filters, which are added to UP's. Events raised while actions
execute (an interface that completes a send at once) are queued and handled afterwards: the
core never sees a re-entrant call.
"""
from __future__ import annotations

import functools
from collections import deque
from collections.abc import Callable
from typing import Any

from .frame import Frame
from .gateway import (
    DOWN,
    UP,
    DeliverLocal,
    GatewayCore,
    LocalSent,
    NodeAssigned,
    PowerOff,
    Received,
    SetWake,
    Side,
    Transmit,
    Transmitted,
    Wake,
)
from .port import Filters, Port, normalize_filters

__all__ = ["GatewayShell", "LinkPort"]


class LinkPort(Port):
    """The port of a gateway module's own link: sends go to the core, frames come from
    controller UP through this port's filters."""

    def __init__(self, shell: GatewayShell, name: str, **kw: Any):
        super().__init__(name, **kw)
        self.shell = shell

    def _submit(self, frame: Frame, fut) -> None:
        if not self.online or self.shell.dead:
            self.tx_dropped += 1
            if fut is not None:
                fut.set_exception(ConnectionError(f"{self.name} is off the bus"))
            return
        self.shell._feed(LocalSent(frame, self.shell.sched.time()))
        if fut is not None and not fut.done():
            fut.set_result(self.shell.sched.time())

    def set_filters(self, filters: Filters) -> None:
        self.filters = normalize_filters(filters)
        self.shell._program_up()


class _LinkBus:
    """What the module's link attaches to (``attach`` as a bus has it)."""

    def __init__(self, shell: GatewayShell):
        self.shell = shell

    def attach(self, name: str | None = None, filters: Filters = None, *,
               callback: Callable[[Frame], None] | None = None, **kw: Any) -> LinkPort:
        kw.pop("rx_queue_size", None)
        kw.pop("tx_queue_size", None)
        p = LinkPort(self.shell, name or self.shell.name, filters=filters, callback=callback,
                     **kw)
        self.shell.link_port = p
        self.shell._program_up()
        return p


class GatewayShell:
    """See the module docstring."""

    def __init__(self, core: GatewayCore, scheduler: Any, name: str = "gateway"):
        self.core = core
        self.sched = scheduler
        self.name = name
        self.ports: list[Any] = [None, None]
        self.buses: list[Any] = [None, None]
        self.link_port: LinkPort | None = None
        self.link_bus = _LinkBus(self)
        self.dead = False
        self.callback_errors = 0
        self._wake: Any = None
        self._queue: deque = deque()
        self._busy = False
        # per side (UP, DOWN): a controller's receive callback and its transmit completion
        self._rx = tuple(functools.partial(self._on_frame, side) for side in (UP, DOWN))
        self._done = tuple(functools.partial(self._on_done, side) for side in (UP, DOWN))

    # -- wiring -----------------------------------------------------------------------------
    def attach(self, bus_up: Any, bus_down: Any, node: int | None = None) -> None:
        """Controller UP on ``bus_up`` (named like the module's link), DOWN on ``bus_down``
        (``<name>.down``); both tagged with ``node`` (fault specs select the module by it)."""
        self.buses = [bus_up, bus_down]
        self.ports[UP] = bus_up.attach(self.name, filters=self._up_filters(),
                                       callback=self._rx[UP], node=node)
        self.ports[DOWN] = bus_down.attach(f"{self.name}.down",
                                           filters=self.core.filters(DOWN),
                                           callback=self._rx[DOWN], node=node)
        for p in self.ports:
            p.forwards = True

    def _up_filters(self) -> list | None:
        own = self.core.filters(UP)
        lp = self.link_port
        if lp is None:
            return own
        if lp.filters is None:
            return None  # the link accepts everything: so does the controller
        return own + list(lp.filters)

    def _program_up(self) -> None:
        p = self.ports[UP]
        if p is not None:
            p.set_filters(self._up_filters())

    def node_assigned(self, node: int | None) -> None:
        if node != self.core.node:
            self._feed(NodeAssigned(node, self.sched.time()))

    def power_off(self) -> None:
        """The module loses power: both controllers leave their buses (queued frames are
        flushed), the link hears nothing more, nothing is forwarded again."""
        if self.dead:
            return
        self._feed(PowerOff(self.sched.time()))
        self.dead = True
        if self._wake is not None:
            self._wake.cancel()
            self._wake = None
        if self.link_port is not None:
            self.link_port.online = False
        for bus, port in zip(self.buses, self.ports, strict=True):
            if port is None:
                continue
            set_online = getattr(bus, "set_online", None)  # a simulated bus's control
            if set_online is not None:
                set_online(port, False, flush=True)
            else:
                port.close()

    # -- inputs -----------------------------------------------------------------------------
    def _on_frame(self, side: Side, frame: Frame) -> None:
        self._feed(Received(side, frame, self.sched.time()))

    def _on_done(self, side: Side, ok: bool) -> None:
        self._feed(Transmitted(side, ok, self.sched.time()))

    def _on_wake(self) -> None:
        self._wake = None
        self._feed(Wake(self.sched.time()))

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

    # -- outputs ----------------------------------------------------------------------------
    def _execute(self, actions) -> None:
        for a in actions:
            t = type(a)
            if t is Transmit:
                side = a.side
                port = self.ports[side]
                if port is None or port.closed:
                    self._queue.append(Transmitted(side, False, self.sched.time()))
                    continue
                try:
                    port.submit(a.frame, self._done[side])
                except Exception:  # a port closed under us: the mailbox frees
                    self._queue.append(Transmitted(side, False, self.sched.time()))
            elif t is DeliverLocal:
                lp = self.link_port
                if lp is not None and lp.online and lp.wants(a.frame.arbitration_id):
                    try:
                        lp._deliver(a.frame)
                    except Exception:  # the link's fault, not the gateway's: go on
                        self.callback_errors += 1
            elif t is SetWake:
                if self._wake is not None:
                    self._wake.cancel()
                self._wake = self.sched.call_at(a.at, self._on_wake)
            else:  # pragma: no cover
                raise TypeError(f"unknown gateway action {a!r}")

    # -- figures ----------------------------------------------------------------------------
    @property
    def holding(self) -> int:
        return self.core.holding

    def summary(self) -> dict:
        return {"name": self.name, **self.core.summary()}

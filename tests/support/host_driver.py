"""Drive a sans-IO host core by hand (``HostCore``, ``OnlineHostCore``): events in, actions out.

    d = CoreDriver(HostCore(expect, HostConfig()))
    d.start()                                         # the frames the core sent, decoded
    d.frame("CHAIN_REPORT", 9, Kind=..., Session=0, Count=9, Crc=0)
    d.fire("plan_tx")                                 # the clock jumps to the timer's time

The driver keeps the clock ``t``, the pending ``timers`` (name -> time), every frame ``sent``
and the core's ``outcome`` once it finishes.
"""
from __future__ import annotations

from bus.codec import default_codec
from host_planner.host.events import (
    CancelTimer,
    Finished,
    FrameIn,
    SendFrame,
    SetTimer,
    Start,
    TimerFired,
)

C = default_codec()


class CoreDriver:
    def __init__(self, core):
        self.core = core
        self.t = 0.0
        self.timers: dict[str, float] = {}
        self.sent: list = []
        self.outcome = None

    def apply(self, actions) -> list:
        """Carry out the core's actions; return the frames among them, decoded."""
        out = []
        for a in actions:
            if isinstance(a, SendFrame):
                d = C.decode(a.arbitration_id, a.data)
                self.sent.append(d)
                out.append(d)
            elif isinstance(a, SetTimer):
                self.timers[a.name] = a.at
            elif isinstance(a, CancelTimer):
                self.timers.pop(a.name, None)
            elif isinstance(a, Finished):
                self.outcome = a.outcome
        return out

    def start(self) -> list:
        return self.apply(self.core.handle(Start(self.t)))

    def frame(self, name, node, **sig) -> list:
        """A frame ``name`` from ``node`` with ``sig`` arrives now."""
        arb, data = C.encode(name, sig, node)
        return self.apply(self.core.handle(FrameIn(self.t, arb, data)))

    def fire(self, name) -> list:
        """Timer ``name`` expires (the clock moves to it, never back)."""
        self.t = max(self.t, self.timers.pop(name))
        return self.apply(self.core.handle(TimerFired(self.t, name)))

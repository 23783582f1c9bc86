"""A fleet of link emulators on the simulated bus, driven by a tiny host, in virtual time.

    def test_something():
        async def body(bus, host, fleet):
            await host.download(turns)
            host.send("NMT", Command=int(NmtCommand.start), Session=1)
            await host.wait(lambda: host.frames("FOLD_DONE", 10), 60.0)
        on_fleet(10, body)
"""
from __future__ import annotations

import asyncio

from bus.clock import run_virtual
from bus.codec import default_codec, plan_frames
from bus.protocol import ChainKind
from bus.secoc import DEMO_KEY, Authenticator, SecureBus
from bus.simbus import SimBus
from link_firmware.sim import Fleet

C = default_codec()


class MiniHost:
    """The host's side of the bus, by hand: every frame heard (decoded, with its time), frames
    sent with their AUTH frames (the fleet's links hold the demo key)."""

    def __init__(self, bus):
        self.log = []
        self._changed = asyncio.Event()
        self.port = SecureBus(bus, Authenticator(DEMO_KEY, 1)).attach("host", callback=self._on)

    def _on(self, frame):
        self.log.append((frame.timestamp, C.decode(frame.arbitration_id, frame.data)))
        self._changed.set()

    def send(self, name, node=0, **sig):
        self.port.send(C.frame(name, sig, node))

    def frames(self, name=None, node=None):
        return [d for _, d in self.log if (name is None or d.name == name) and
                (node is None or d.node == node)]

    async def wait(self, pred, timeout):
        """Until ``pred()`` holds; TimeoutError after ``timeout`` (virtual) seconds."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while not pred():
            self._changed.clear()
            left = end - loop.time()
            if left <= 0:
                raise TimeoutError
            try:
                await asyncio.wait_for(self._changed.wait(), left)
            except TimeoutError:
                if not pred():
                    raise

    async def enumerated(self):
        await self.wait(lambda: any(d.signals["Kind"] == ChainKind.enumerated
                                    for d in self.frames("CHAIN_REPORT")), 5.0)

    async def download(self, turns, session=1):
        """Once the chain has enumerated: the plan's frames, until the tail reports it ready."""
        await self.enumerated()
        for f in plan_frames(turns, session):
            self.port.send(f)
        await self.wait(lambda: any(d.signals["Kind"] == ChainKind.plan_ready and
                                    d.signals["Session"] == session
                                    for d in self.frames("CHAIN_REPORT")), 5.0)


def on_fleet(n, body, **fleet_kw):
    """Run ``await body(bus, host, fleet)`` in virtual time on a fresh :class:`SimBus`
    (1 Mbit/s), a :class:`MiniHost` attached first, then a started :class:`Fleet` of ``n``
    links (``fleet_kw`` to it); return what ``body`` returns."""
    async def main():
        bus = SimBus()
        host = MiniHost(bus)
        fleet = Fleet(bus, n, **fleet_kw).start()
        return await body(bus, host, fleet)
    return run_virtual(main())

"""The shell turns frames into firmware events: one event per frame a bus hands to many links."""
from bus.clock import run_virtual
from bus.codec import BadLength, default_codec
from bus.frame import Frame
from bus.protocol import Fn, NmtCommand, make_id
from bus.simbus import SimBus
from link_firmware.events import ChunkReceived, FrameReceived
from link_firmware.firmware import Firmware
from link_firmware.shell import LinkShell


class Recorder:
    """A firmware that records its events and asks for nothing."""

    node = None

    def __init__(self):
        self.events = []

    def handle(self, ev):
        self.events.append(ev)
        return []


def test_links_that_hear_one_frame_share_its_event_and_each_frame_has_its_own():
    async def main():
        bus = SimBus()
        host = bus.attach("host")
        shells = []
        for k in range(3):
            sh = LinkShell(Recorder(), None, bus.loop, name=f"l{k}")
            sh.attach(bus, filters=[(make_id(Fn.NMT), 0x1FFFFFFF),
                                    (make_id(Fn.PLAN_CHUNK), 0x1FFF0000)])
            shells.append(sh)
        nmt = Frame(make_id(Fn.NMT), bytes(8))
        host.send(nmt)
        host.send(Frame(make_id(Fn.NMT), bytes(8)))  # equal bytes, another frame, later
        host.send(Frame(make_id(Fn.PLAN_CHUNK, 7), bytes(range(8))))
        await bus.wait_idle()
        return [sh.fw.events for sh in shells]

    events = run_virtual(main())
    first, second, chunk = zip(*events, strict=True)
    for evs in (first, second, chunk):
        assert all(e is evs[0] for e in evs)  # one event object for every link
    assert first[0] is not second[0] and first[0].timestamp < second[0].timestamp
    assert type(first[0]) is FrameReceived and first[0].data == bytes(8)
    assert chunk[0] == ChunkReceived(7, bytes(range(8)))


def test_a_frame_object_handed_over_again_with_other_contents_gets_a_new_event():
    sh = LinkShell(Recorder(), None, None)
    f = Frame(make_id(Fn.NMT), bytes(8), timestamp=1.0)
    sh.on_frame(f)
    f.data, f.timestamp = bytes([1] * 8), 2.0  # not what a bus does; still no stale event
    sh.on_frame(f)
    a, b = sh.fw.events
    assert (a.data, a.timestamp) == (bytes(8), 1.0)
    assert (b.data, b.timestamp) == (bytes([1] * 8), 2.0)


class Forwarder:
    """A real firmware whose events are recorded on the way in."""

    def __init__(self):
        self.inner = Firmware()
        self.codec = self.inner.codec
        self.node = None
        self.events = []

    def acceptance_filters(self):
        return self.inner.acceptance_filters()

    def handle(self, ev):
        self.events.append(ev)
        return self.inner.handle(ev)


def test_the_shared_event_carries_the_firmwares_decode_and_a_garbage_frame_none():
    async def main():
        bus = SimBus()
        host = bus.attach("host")
        shells = [LinkShell(Forwarder(), None, bus.loop, name=f"l{k}") for k in range(3)]
        for sh in shells:
            sh.attach(bus, filters=[(make_id(Fn.NMT), 0x1FFFFFFF)])
        good = default_codec().encode("NMT", {"Command": int(NmtCommand.none)}, 0)
        host.send(Frame(*good))
        host.send(Frame(make_id(Fn.NMT), bytes(3)))  # an NMT of 3 bytes: does not decode
        await bus.wait_idle()
        return shells

    shells = run_virtual(main())
    (g0, b0), *rest = [sh.fw.events for sh in shells]
    assert all(g is g0 and b is b0 for g, b in rest)
    assert g0.decoded == default_codec().decode(g0.arbitration_id, g0.data)
    assert g0.decoded.signals["Command"] == NmtCommand.none
    assert b0.decoded is None  # each firmware decodes it itself, and counts why
    for sh in shells:
        c = sh.fw.inner.counters
        assert (c["rx"], c["bad_frames"], c[BadLength.counter]) == (1, 1, 1)

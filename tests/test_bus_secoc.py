"""bus/secoc.py: the MAC, the freshness window, the host's authenticator and bus adapter."""
import asyncio
import hashlib
import hmac
import itertools

import pytest

from bus.clock import run_virtual
from bus.codec import default_codec, plan_frames
from bus.protocol import AckReason, AuthKind, Fn, NmtCommand, function_of
from bus.secoc import (
    DEMO_KEY,
    WINDOW,
    Authenticator,
    FreshnessWindow,
    SecureBus,
    mac,
    plan_digest,
    provisioned_key,
)
from bus.simbus import SimBus

C = default_codec()
KEY = bytes(range(16))


def test_mac_is_the_documented_truncated_hmac():
    arb, data = C.encode("FOLD_CMD", dict(Session=1, Seq=7, Turn=-2, Flags=0), 9)
    msg = (b"chainfold-secoc-1" + (5).to_bytes(4, "big") + arb.to_bytes(4, "big") + b"\x03" +
           data + (300).to_bytes(3, "big"))
    want = int.from_bytes(hmac.new(KEY, msg, hashlib.sha256).digest()[:4], "big")
    assert mac(KEY, 5, arb, data, 300) == want
    # every input matters
    assert len({mac(KEY, 5, arb, data, 300), mac(KEY, 6, arb, data, 300),
                mac(KEY, 5, arb + 1, data, 300), mac(KEY, 5, arb, data[:2] + b"\x00", 300),
                mac(KEY, 5, arb, data, 301), mac(bytes(16), 5, arb, data, 300),
                mac(KEY, 5, arb, data, 300, b"digest")}) == 7


def test_freshness_window():
    w = FreshnessWindow()
    assert not w.accept(0)                       # values start at 1
    assert [w.accept(v) for v in (1, 3, 2, 3, 2)] == [True, True, True, False, False]
    assert w.accept(100) and w.accept(100 - WINDOW + 1) and not w.accept(100 - WINDOW)
    assert w.accept(50) and not w.accept(50)      # inside the window (above 100 - 64): once
    assert w.accept(10_000) and not w.accept(9_999 - WINDOW) and w.accept(9_999)


def test_authenticator_opens_its_epoch_and_follows_every_secured_frame():
    a = Authenticator(KEY, epoch=42)
    arb, data = C.encode("FOLD_CMD", dict(Session=1, Seq=1, Turn=1, Flags=0), 3)
    out = a.protect(arb, data)
    d = [C.decode(x, y) for x, y in out]
    assert [x.name for x in d] == ["NMT", "AUTH", "FOLD_CMD", "AUTH"]
    assert d[0].signals["Command"] == NmtCommand.open_session and d[0].signals["Param"] == 42
    assert d[1].node == 0 and d[1].signals["Kind"] == AuthKind.NMT
    assert d[3].node == 3 and d[3].signals == {"Kind": AuthKind.FOLD_CMD, "Fv": 2,
                                               "Mac": mac(KEY, 42, arb, data, 2)}
    assert d[1].signals["Mac"] == mac(KEY, 42, out[0][0], out[0][1], 1)
    # ESTOP and STATUS_REQ pass as they are; the next secured frame: its AUTH only
    for name, sig in (("ESTOP", dict(Reason=0)), ("STATUS_REQ", dict(Session=1, Seq=2))):
        f = C.encode(name, sig, 0)
        assert a.protect(*f) == [f]
    assert [C.decode(*x).name for x in a.protect(arb, data)] == ["FOLD_CMD", "AUTH"]
    with pytest.raises(ValueError):
        Authenticator(KEY, epoch=0)


def test_plan_end_covers_the_digest_of_the_chunks_sent():
    turns = [1, -1, 2, 0, -2] * 9
    a = Authenticator(KEY, epoch=1)
    out = []
    for f in plan_frames(turns, 3):
        out += a.protect(f.arbitration_id, f.data)
    names = [C.decode(*x).name for x in out]
    # PLAN_BEGIN's AUTH follows the last chunk: it covers the plan digest, as PLAN_END's does
    assert names == ["NMT", "AUTH", "PLAN_BEGIN", "PLAN_CHUNK", "PLAN_CHUNK", "PLAN_CHUNK",
                     "AUTH", "PLAN_END", "AUTH"]
    for frame_, auth in ((out[2], out[6]), (out[7], out[8])):
        a_ = C.decode(*auth)
        assert a_.signals["Mac"] == mac(KEY, 1, frame_[0], frame_[1], a_.signals["Fv"],
                                        plan_digest(turns))
    # a PLAN_BEGIN sent again once the chunks are out gets its AUTH at once; the chunks
    # are still known for PLAN_END
    f = plan_frames(turns, 3)
    again = a.protect(f[0].arbitration_id, f[0].data)
    assert [C.decode(*x).name for x in again] == ["NMT", "AUTH", "PLAN_BEGIN", "AUTH"]
    end = a.protect(f[-1].arbitration_id, f[-1].data)
    a_ = C.decode(*end[1])
    assert a_.signals["Mac"] == mac(KEY, 1, *end[0], a_.signals["Fv"], plan_digest(turns))
    assert plan_digest(turns) == hashlib.sha256(bytes(t & 7 for t in turns)).digest()


class EchoBus:
    """A bus that hands a port its own frames back (as loopback interfaces do)."""

    def __init__(self):
        self.wire = []

    def attach(self, name, filters=None, *, callback=None, **kw):
        bus = self

        class Port:
            def send(self, f):
                bus.wire.append(f)
                callback(f)
        return Port()


def test_secure_bus_adds_auth_frames_and_hides_only_their_echoes():
    heard = []

    async def main():
        bus = SecureBus(EchoBus(), Authenticator(KEY, epoch=1))
        port = bus.attach("host", callback=heard.append)
        port.send(C.frame("NMT", Command=int(NmtCommand.start), Session=1))
        return bus._bus.wire
    wire = run_virtual(main())
    assert [C.decode(f.arbitration_id, f.data).name for f in wire] == ["NMT", "AUTH", "NMT",
                                                                        "AUTH"]
    # the host hears its own NMT start echoed (its own echo check handles it), never the
    # frames the adapter added
    assert [(f.arbitration_id, f.data) for f in heard] == [(wire[2].arbitration_id,
                                                            wire[2].data)]


def test_secure_bus_on_a_simbus():
    async def main():
        bus = SimBus()
        seen = []
        bus.attach("links", callback=seen.append)
        sb = SecureBus(bus, Authenticator(KEY, epoch=3))
        p = sb.attach("host")
        p.send(C.encode("PROBE_CMD", dict(Session=1, Seq=1, Turn=0, Flags=1), 5))
        await bus.wait_idle()
        assert sb.stats is bus.stats   # everything else is the bus's own
        return seen
    seen = run_virtual(main())
    assert sorted(function_of(f.arbitration_id) for f in seen) == sorted(
        [Fn.NMT, Fn.AUTH, Fn.PROBE_CMD, Fn.AUTH])


def test_provisioned_key(tmp_path, monkeypatch):
    monkeypatch.delenv("CHAINFOLD_KEY_FILE", raising=False)
    assert provisioned_key() == DEMO_KEY
    f = tmp_path / "k"
    f.write_text("00112233445566778899aabbccddeeff\n")
    monkeypatch.setenv("CHAINFOLD_KEY_FILE", str(f))
    assert provisioned_key() == bytes.fromhex("00112233445566778899aabbccddeeff")
    f.write_bytes(bytes(range(1, 33)))
    assert provisioned_key() == bytes(range(1, 33))
    f.write_text("abcd")
    with pytest.raises(ValueError, match="a key is 16 to 64 bytes"):
        provisioned_key()


def test_secure_bus_opens_the_epoch_again_for_a_link_that_lost_it():
    heard = []

    async def main():
        bus = SimBus()
        wire = []
        bus.attach("tap", callback=wire.append)
        link = bus.attach("link7")
        sb = SecureBus(bus, Authenticator(KEY, epoch=9))
        port = sb.attach("host", callback=heard.append)
        port.send(C.frame("NMT", Command=int(NmtCommand.start), Session=1))
        await bus.wait_idle()
        n0 = len(wire)
        nack = C.frame("ACK", dict(Function=int(Fn.AUTH), Result=1, Session=0, Seq=0,
                                   Reason=int(AckReason.no_epoch), Detail=0), 7)
        link.send(nack)
        link.send(nack)                 # a second at once: one reopening is enough
        await bus.wait_idle()
        await asyncio.sleep(0.05)
        link.send(nack)
        await bus.wait_idle()
        return wire[n0:], port
    wire, port = run_virtual(main())
    names = [C.decode(f.arbitration_id, f.data).name for f in wire]
    # (the reopening wins arbitration over the second nack: NMT has the higher priority)
    assert sorted(names) == ["ACK", "ACK", "ACK", "AUTH", "AUTH", "NMT", "NMT"]
    opened = C.decode(wire[names.index("NMT")].arbitration_id,
                      wire[names.index("NMT")].data).signals
    assert opened["Command"] == NmtCommand.open_session and opened["Param"] == 9
    assert heard == [] and port.reopens == 2      # the host never sees them


def test_a_broadcast_resent_after_links_answered_it_carries_no_open_session():
    """The PLAN_END of a repair round follows the nacks the last one drew: its answer came,
    so it is not preceded by open_session (every link would handle one for nothing). Without
    an answer since, it is; addressed frames are resent with theirs as before."""
    async def main():
        bus = SimBus()
        wire = []
        bus.attach("tap", callback=wire.append)
        link = bus.attach("link7")
        port = SecureBus(bus, Authenticator(KEY, epoch=9)).attach("host", callback=list().append)
        end = C.frame("PLAN_END", dict(Session=1, Count=40, Crc=77))
        cmd = C.frame("FOLD_CMD", dict(Session=1, Flags=0, Seq=2, Turn=1), 7)

        def nack(fn):
            return C.frame("ACK", dict(Function=int(fn), Result=1, Session=1, Seq=0,
                                       Reason=int(AckReason.missing_chunk), Detail=3), 7)
        marks = []
        for f, answer in ((end, nack(Fn.PLAN_END)), (end, None), (end, None), (cmd, nack(
                Fn.FOLD_CMD)), (cmd, None)):
            await asyncio.sleep(0.05)   # beyond the 20 ms between broadcast open_sessions
            marks.append(len(wire))
            port.send(f)
            await bus.wait_idle()
            if answer is not None:
                link.send(answer)
                await bus.wait_idle()
        marks.append(len(wire))
        return [[(d.name, d.node, d.signals.get("Command")) for d in
                 (C.decode(x.arbitration_id, x.data) for x in wire[a:b])]
                for a, b in itertools.pairwise(marks)], port
    per_send, port = run_virtual(main())
    opn = int(NmtCommand.open_session)
    assert per_send == [
        # (AUTH frames win arbitration over PLAN_END)
        [("NMT", 0, opn), ("AUTH", 0, None), ("AUTH", 0, None), ("PLAN_END", 0, None),
         ("ACK", 7, None)],
        [("AUTH", 0, None), ("PLAN_END", 0, None)],            # the nack answered it
        [("NMT", 0, opn), ("AUTH", 0, None), ("AUTH", 0, None), ("PLAN_END", 0, None)],
        [("AUTH", 7, None), ("FOLD_CMD", 7, None), ("ACK", 7, None)],
        [("NMT", 7, opn), ("AUTH", 7, None), ("AUTH", 7, None), ("FOLD_CMD", 7, None)]]
    assert port.resend_reopens == 2


def test_a_resend_carries_open_session_to_the_link_it_is_for():
    """A secured frame the host sends again (its answer did not come) is preceded by
    open_session, addressed as the frame is: the link may have lost the epoch, and its
    no_epoch nack with it. First sends carry none (beyond the first frame's)."""
    async def main():
        bus = SimBus()
        wire = []
        bus.attach("tap", callback=wire.append)
        port = SecureBus(bus, Authenticator(KEY, epoch=9)).attach("host")
        cmd = C.frame("PROBE_CMD", dict(Session=1, Flags=2, Seq=1, Turn=1, Aim=60.0,
                                        Station=0.5), 5)
        start = C.frame("NMT", Command=int(NmtCommand.start), Session=1)
        sends = [cmd, C.frame("FOLD_CMD", dict(Session=1, Flags=0, Seq=2, Turn=1), 5),
                 cmd, cmd, start, start, start, start]
        marks = []
        for i, f in enumerate(sends):
            if i == 7:
                await asyncio.sleep(0.05)       # a broadcast one: at most every 20 ms
            marks.append(len(wire))
            port.send(f)
            await bus.wait_idle()
        marks.append(len(wire))
        return [[(d.name, d.node, d.signals.get("Command")) for d in
                 (C.decode(x.arbitration_id, x.data) for x in wire[a:b])]
                for a, b in itertools.pairwise(marks)], port
    per_send, port = run_virtual(main())
    opn = int(NmtCommand.open_session)
    assert per_send == [
        [("NMT", 0, opn), ("AUTH", 0, None), ("AUTH", 5, None), ("PROBE_CMD", 5, None)],
        [("AUTH", 5, None), ("FOLD_CMD", 5, None)],
        [("NMT", 5, opn), ("AUTH", 5, None), ("AUTH", 5, None), ("PROBE_CMD", 5, None)],
        [("NMT", 5, opn), ("AUTH", 5, None), ("AUTH", 5, None), ("PROBE_CMD", 5, None)],
        [("NMT", 0, int(NmtCommand.start)), ("AUTH", 0, None)],
        [("NMT", 0, opn), ("NMT", 0, int(NmtCommand.start)), ("AUTH", 0, None),
         ("AUTH", 0, None)],
        [("NMT", 0, int(NmtCommand.start)), ("AUTH", 0, None)],
        [("NMT", 0, opn), ("NMT", 0, int(NmtCommand.start)), ("AUTH", 0, None),
         ("AUTH", 0, None)]]
    assert port.resend_reopens == 4

"""Helpers to drive one Firmware by hand (tests, examples, the host's tests).

    fw, out = boot(node=3, tail=False)
    out = fw.handle(frame("FOLD_CMD", node=3, Session=1, Seq=7, Turn=1))
    assert sent(out)[0].name == "ACK"
    fw, out = holding(node=3, turns=[1, -1, 2], session=2)    # a link holding a plan

With a key (authentication, ``bus.secoc``): ``host = Authenticator(KEY, epoch=1)``, then
``feed(fw, signed(host, "FOLD_CMD", 3, Session=1, Seq=7, Turn=1))`` (the frame and its AUTH,
after an open_session the first time), ``boot(3, key=KEY)``, ``holding(..., host=host)``.
"""
from __future__ import annotations

import dataclasses

from bus.codec import Decoded, default_codec, plan_crc, plan_frames
from bus.secoc import Authenticator

from .events import (
    FrameReceived,
    HardwareState,
    LineValue,
    PowerOn,
    Reboot,
    SendFrame,
    SetActuatorTarget,
)
from .firmware import Firmware, FirmwareConfig

C = default_codec()


def frame(name: str, node: int = 0, **signals) -> FrameReceived:
    arb, data = C.encode(name, signals, node)
    return FrameReceived(arb, data)


#: a key for tests (not the simulation's demo key: a test shows which key it uses)
KEY = bytes(range(16))


def signed(host: Authenticator, name: str, node: int = 0, **signals) -> list[FrameReceived]:
    """A host frame as an authenticating host sends it: the frame, its AUTH (and before the
    first one, an open_session of the host's epoch)."""
    arb, data = C.encode(name, signals, node)
    return [FrameReceived(a, d) for a, d in host.protect(arb, data)]


def feed(fw: Firmware, events) -> list:
    """Every action of a sequence of events."""
    out: list = []
    for ev in events:
        out += fw.handle(ev)
    return out


def sent(actions) -> list[Decoded]:
    """The frames among ``actions``, decoded."""
    return [C.decode(a.arbitration_id, a.data) for a in actions if isinstance(a, SendFrame)]


def names(actions) -> list[str]:
    return [d.name for d in sent(actions)]


def of(actions, cls) -> list:
    return [a for a in actions if isinstance(a, cls)]


def moves(actions) -> list[float]:
    return [a.angle_deg for a in actions if isinstance(a, SetActuatorTarget)]


def hw(node: int | None = 3, *, tail: bool = False, encoder: float = 0.0,
       latch: bool = False, contact: bool = False, boundary: bool = False,
       ready=None, round: int = 0) -> HardwareState:
    return HardwareState(encoder_deg=encoder, latch_engaged=latch, latch_contact=contact,
                         boundary=boundary,
                         chain_in=LineValue(node, ready, round) if node is not None else None,
                         is_head=node == 1, is_tail=tail)


def boot(node: int | None = 3, *, tail: bool = False, reboot: bool = False,
         config: FirmwareConfig | None = None, key: bytes | None = None, **kw):
    """A firmware powered on with chain-line input ``node`` (None: not enumerated); ``key``:
    provisioned with that key."""
    if key is not None:
        config = dataclasses.replace(config or FirmwareConfig(), key=key)
    fw = Firmware(config)
    ev = (Reboot if reboot else PowerOn)(hw(node, tail=tail, **kw), now=0.0,
                                         reason=2 if reboot else 0)
    return fw, fw.handle(ev)


def download(fw: Firmware, turns, session: int = 1, host: Authenticator | None = None):
    """Feed a whole plan download (``host``: authenticated by it); returns all actions."""
    out = []
    for f in plan_frames(list(turns), session):
        pairs = host.protect(f.arbitration_id, f.data) if host else [(f.arbitration_id, f.data)]
        for arb, data in pairs:
            out += fw.handle(FrameReceived(arb, data))
    return out


def holding(node: int = 3, turns=(1, -1, 2, 0, 1), session: int = 1, *, tail: bool = False,
            ready: bool = True, config: FirmwareConfig | None = None,
            host: Authenticator | None = None):
    """A firmware in holding_plan (predecessor's chain-ready raised if ``ready``); ``host``:
    provisioned with its key, the download authenticated by it."""
    fw, out = boot(node, tail=tail, config=config, key=host.key if host else None)
    out += download(fw, turns, session, host)
    if ready and node != 1:
        from .events import ChainLineIn
        out += fw.handle(ChainLineIn(LineValue(node, (session, plan_crc(list(turns))))))
    return fw, out

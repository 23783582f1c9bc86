"""bus: everything about CAN frames for chainfold, nothing about folding geometry.

Modules: ``protocol`` (function codes, ID layout, value tables), ``codec`` (encode/decode by
message name), ``frame`` (the Frame object), ``simbus`` (in-process asyncio bus), ``clock``
(virtual-time loop), ``pcan`` (python-can adapter), ``logs`` (candump/asc/blf), ``faults``.
"""
from .frame import Frame
from .codec import (Codec, Decoded, DecodeError, EncodeError, decode, decode_frame, encode,
                    frame, plan_crc, plan_frames, unpack_chunk, pack_chunk, PlanAssembler)
from .protocol import Fn, make_id, function_of, node_of

__all__ = ["Frame", "Codec", "Decoded", "DecodeError", "EncodeError", "decode", "decode_frame",
           "encode", "frame", "plan_crc", "plan_frames", "unpack_chunk", "pack_chunk",
           "PlanAssembler", "Fn", "make_id", "function_of", "node_of"]


def open_bus(interface: str | None = "sim", channel=None, bitrate: int | None = None, **kw):
    """``"sim"`` -> :class:`bus.simbus.SimBus` (``seed=``, ``faults=`` in ``kw``); any other
    interface, or None for python-can's config file / CAN_* environment variables ->
    :class:`bus.pcan.PcanBus`. Both have ``attach(name, filters, callback=...)``,
    ``add_tap``, ``stats``, ``close()``."""
    if interface == "sim":
        from .simbus import SimBus
        return SimBus(bitrate or 1_000_000, **kw)
    from .pcan import PcanBus
    return PcanBus(interface=interface, channel=channel, bitrate=bitrate, **kw)

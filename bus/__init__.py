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

"""The frame object every part of ``bus`` passes around (lighter than ``can.Message``)."""
from __future__ import annotations


class Frame:
    """One CAN frame. ``data`` is ``bytes``; ``timestamp`` is in the loop's clock (seconds).

    A frame delivered by a bus is shared by all its receivers: treat it as immutable.
    :meth:`decode` caches its result on the frame, so 10^4 receivers decode it once.
    """

    __slots__ = ("arbitration_id", "data", "is_extended", "is_remote", "is_error", "is_fd",
                 "timestamp", "channel", "sender", "_decoded")

    def __init__(self, arbitration_id: int, data: bytes = b"", *, is_extended: bool = True,
                 is_remote: bool = False, is_error: bool = False, is_fd: bool = False,
                 timestamp: float = 0.0, channel: str | None = None, sender=None):
        self.arbitration_id = arbitration_id
        self.data = bytes(data)
        self.is_extended = is_extended
        self.is_remote = is_remote
        self.is_error = is_error
        self.is_fd = is_fd
        self.timestamp = timestamp
        self.channel = channel
        self.sender = sender  # opaque tag of the sending port (simulated bus), or None
        self._decoded = None

    @property
    def dlc(self) -> int:
        return len(self.data)

    def decode(self):
        """Decode with the default codec (cached on the frame; the signals dict is shared).

        Raises :class:`bus.codec.DecodeError` (also cached) if the frame is not ours.
        """
        d = self._decoded
        if d is None:
            from .codec import decode_frame_uncached
            try:
                d = decode_frame_uncached(self)
            except Exception as e:  # DecodeError
                d = e
            self._decoded = d
        if isinstance(d, Exception):
            raise d.with_traceback(None)  # do not grow its traceback at every raise
        return d

    def copy(self, **changes) -> "Frame":
        f = Frame(self.arbitration_id, self.data, is_extended=self.is_extended,
                  is_remote=self.is_remote, is_error=self.is_error, is_fd=self.is_fd,
                  timestamp=self.timestamp, channel=self.channel, sender=self.sender)
        for k, v in changes.items():
            setattr(f, k, v)
        return f

    def key(self) -> tuple:
        """What identifies the frame on the wire (for comparisons in tests and replay)."""
        return (self.arbitration_id, self.data, self.is_extended, self.is_remote, self.is_error,
                self.is_fd)

    def __eq__(self, other):
        if not isinstance(other, Frame):
            return NotImplemented
        return self.key() == other.key()

    def __hash__(self):
        return hash(self.key())

    def __repr__(self):
        ident = f"{self.arbitration_id:08X}" if self.is_extended else f"{self.arbitration_id:03X}"
        kind = "E" if self.is_error else "R" if self.is_remote else "#"
        return f"Frame({self.timestamp:.6f} {ident}{kind}{self.data.hex().upper()})"

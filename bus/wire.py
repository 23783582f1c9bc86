"""Classic CAN frames on the wire: exact lengths in bits (real stuffing and CRC-15), the order
of arbitration. Shared by the simulated bus, the python-can adapter's statistics and replay.

A frame's length counts SOF..CRC with the stuff bits computed from the real bits (a stuff bit
after five equal bits, the stuff bit itself starting the next run), then the CRC delimiter, ACK
slot and delimiter, 7 EOF bits and the 3-bit interframe space.
"""
from __future__ import annotations

import re

ERROR_FRAME_BITS = 14  # 6-bit active error flag + 8-bit error delimiter (IFS already counted)


def _crc15(bits: list[int]) -> int:
    crc = 0
    for b in bits:
        nxt = b ^ (crc >> 14)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def _bits(value: int, n: int) -> list[int]:
    return [(value >> (n - 1 - i)) & 1 for i in range(n)]


def frame_bit_list(arbitration_id: int, data: bytes, extended: bool = True,
                   remote: bool = False, dlc: int | None = None) -> list[int]:
    """The bits SOF..CRC of a classic CAN frame before stuffing (CRC-15 included)."""
    n = len(data) if dlc is None else dlc
    if extended:
        head = [0, *_bits(arbitration_id >> 18, 11), 1, 1, *_bits(arbitration_id & 0x3FFFF, 18),
                1 if remote else 0, 0, 0]
    else:
        head = [0, *_bits(arbitration_id, 11), 1 if remote else 0, 0, 0]
    body = head + _bits(n, 4)
    if not remote:
        for byte in data:
            body += _bits(byte, 8)
    return body + _bits(_crc15(body), 15)


def stuff_bits(bits: list[int]) -> int:
    """Number of stuff bits a transmitter inserts into ``bits`` (after 5 equal bits)."""
    count = 0
    run = 0
    prev = -1
    for b in bits:
        if b == prev:
            run += 1
        else:
            prev = b
            run = 1
        if run == 5:
            count += 1
            prev = 1 - b  # the stuff bit starts a new run
            run = 1
    return count


def _crc15_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = 0
        for i in range(8):
            b = (byte >> (7 - i)) & 1
            nxt = b ^ (crc >> 14)
            crc = (crc << 1) & 0x7FFF
            if nxt:
                crc ^= 0x4599
        table.append(crc)
    return table


_CRC15_T = _crc15_table()
_RUNS4 = re.compile(r"0{4,}|1{4,}")


def _crc15_int(value: int, n: int) -> int:
    """CRC-15/CAN of the ``n``-bit message ``value`` (MSB first), 8 bits at a time."""
    crc = 0
    lead = n % 8
    for i in range(lead):  # leading bits one by one
        b = (value >> (n - 1 - i)) & 1
        nxt = b ^ (crc >> 14)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    t = _CRC15_T
    for byte in (value & ((1 << (n - lead)) - 1)).to_bytes((n - lead) // 8, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ t[((crc >> 7) ^ byte) & 0xFF]
    return crc


def _stuff_count_str(bits: str) -> int:
    """Stuff bits for a '0'/'1' string, by runs: a run of L equal bits preceded by c stuff bits
    of the same value (0 or 1) gets (c+L)//5 stuff bits; one that ends on a stuff bit passes
    c=1 to the next run. Only runs of 4 or more can get a stuff bit (c <= 1), so only those
    are looked at; a shorter run between two of them passes c=0 on."""
    count = 0
    carry = 0
    last = -1
    for m in _RUNS4.finditer(bits):
        start, end = m.span()
        total = (carry if start == last else 0) + end - start
        count += total // 5
        carry = 1 if total % 5 == 0 else 0
        last = end
    return count


#: frame lengths by content: what repeats is recent (a heartbeat, a resend, a broadcast's
#: AUTH), and almost every frame of a fold is new, so the cache is small (cleared when full;
#: 200,000 entries held about 12 MB at 10^5 links)
_BITS_CACHE: dict[tuple, int] = {}
_BITS_CACHE_SIZE = 4096


def arbitration_key(arbitration_id: int, extended: bool = True, remote: bool = False) -> int:
    """Integer whose order is the order of arbitration on the wire (lower wins): base ID,
    then SRR/RTR, IDE, extended ID bits, RTR. A standard frame beats an extended one with the
    same base ID; a data frame beats a remote frame with the same ID."""
    if extended:
        return ((arbitration_id >> 18) << 21) | (1 << 20) | (1 << 19) | \
            ((arbitration_id & 0x3FFFF) << 1) | (1 if remote else 0)
    return (arbitration_id << 21) | ((1 if remote else 0) << 20)


def frame_bits(arbitration_id: int, data: bytes, extended: bool = True, remote: bool = False,
               stuffing: bool = True) -> int:
    """Length on the wire in bits, incl. stuffing, delimiters, ACK, EOF and the 3-bit IFS."""
    key = (arbitration_id, data, extended, remote, stuffing)
    n = _BITS_CACHE.get(key)
    if n is None:
        dlc = len(data)
        if extended:  # SOF, base ID, SRR=1, IDE=1, ext ID, RTR, r1, r0, DLC
            v = ((((arbitration_id >> 18) << 2 | 3) << 18 | (arbitration_id & 0x3FFFF)) << 3 |
                 (4 if remote else 0)) << 4 | dlc
            nb = 1 + 11 + 2 + 18 + 3 + 4
        else:  # SOF, ID, RTR, IDE=0, r0, DLC
            v = (arbitration_id << 3 | (4 if remote else 0)) << 4 | dlc
            nb = 1 + 11 + 3 + 4
        if not remote and dlc:
            v = v << (8 * dlc) | int.from_bytes(data, "big")
            nb += 8 * dlc
        crc = _crc15_int(v, nb)
        v = v << 15 | crc
        nb += 15
        n = nb + 13  # CRC delimiter, ACK slot + delimiter, 7 EOF, 3 IFS
        if stuffing:
            n += _stuff_count_str(format(v, f"0{nb}b"))
        if len(_BITS_CACHE) >= _BITS_CACHE_SIZE:
            _BITS_CACHE.clear()
        _BITS_CACHE[key] = n
    return n

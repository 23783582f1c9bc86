"""Classic CAN frames on the wire: exact lengths in bits (real stuffing and CRC-15), the order
of arbitration. Shared by the simulated bus, the python-can adapter's statistics and replay.

A frame's length counts SOF..CRC with the stuff bits computed from the real bits (a stuff bit
after five equal bits, the stuff bit itself starting the next run), then the CRC delimiter, ACK
slot and delimiter, 7 EOF bits and the 3-bit interframe space.
"""
from __future__ import annotations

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
#: CRC-15 (from 0) of a message of w < 8 bits, by its value: ``_CRC15_LEAD[w][value]``
_CRC15_LEAD = [[_crc15(_bits(v, w)) for v in range(1 << w)] for w in range(8)]


def _crc15_int(value: int, n: int) -> int:
    """CRC-15/CAN of the ``n``-bit message ``value`` (MSB first), 8 bits at a time."""
    lead = n % 8
    crc = _CRC15_LEAD[lead][value >> (n - lead)] if lead else 0  # the leading bits at once
    t = _CRC15_T
    for byte in (value & ((1 << (n - lead)) - 1)).to_bytes((n - lead) // 8, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ t[((crc >> 7) ^ byte) & 0xFF]
    return crc


def _stuff_tables() -> list[list[int]]:
    """Stuffing as a state machine over chunks of bits: the state is the last bit and the
    length of its run (1..4; 10: no bit yet), as :func:`stuff_bits` walks them (a stuff bit
    starts a run of the other value). ``tables[w][state << w | chunk]`` for a chunk of ``w``
    bits (MSB first) is ``stuff bits << 4 | the state after it``."""
    tables: list[list[int]] = [[]]
    for w in range(1, 9):
        t = [0] * (11 << w)
        for st in range(11):
            for chunk in range(1 << w):
                prev, run = (-1, 0) if st == 10 else divmod(st, 5)
                count = 0
                for i in range(w):
                    b = (chunk >> (w - 1 - i)) & 1
                    if b == prev:
                        run += 1
                    else:
                        prev, run = b, 1
                    if run == 5:
                        count += 1
                        prev, run = 1 - b, 1
                t[st << w | chunk] = count << 4 | (prev * 5 + run)
        tables.append(t)
    return tables


_STUFF_T = _stuff_tables()
_STUFF_T8 = _STUFF_T[8]


def _stuff_count_int(value: int, n: int) -> int:
    """Stuff bits of the ``n``-bit message ``value`` (MSB first), 8 bits at a time: the same
    count as :func:`stuff_bits` of its bits."""
    lead = n % 8
    st = 10
    count = 0
    if lead:
        e = _STUFF_T[lead][st << lead | (value >> (n - lead))]
        count, st = e >> 4, e & 15
    t = _STUFF_T8
    for byte in (value & ((1 << (n - lead)) - 1)).to_bytes((n - lead) // 8, "big"):
        e = t[st << 8 | byte]
        count += e >> 4
        st = e & 15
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
            n += _stuff_count_int(v, nb)
        if len(_BITS_CACHE) >= _BITS_CACHE_SIZE:
            _BITS_CACHE.clear()
        _BITS_CACHE[key] = n
    return n

"""The chain's CAN network as configured: bus segments in chain order, joined by gateway links.

    layout = Layout(n_links=1000, segment_size=32)    # 32 CAN nodes per segment (the default)
    layout.segments[0]          # (1, 31): links 1..31 on segment 0, with the host
    layout.gateways             # (31, 62, 93, ...): link 31 joins segment 0 to segment 1
    layout.segment_of(40)       # 1
    check_cable(layout, link_metres=0.05, bitrate=1_000_000)   # CableCheck: refusals, warnings

Every segment carries ``segment_size`` CAN nodes (transceivers): the one that feeds it from
upstream (the host on segment 0, the downstream controller of a gateway on the others) and
``segment_size - 1`` links, the last of which is the gateway to the next segment (unless it is
the chain's tail). ``segment_size`` 0 is the flat network: every link on one bus, as a
comparison (no real bus carries more than a few hundred nodes).

Why 32 by default (docs/segments.md, "How many nodes a segment carries"): ISO 11898-2
transceivers guarantee 32 nodes on a segment; ~110 hold only with parts of high input
resistance (NXP's TJA1050 family and TI's ISO1042 say "at least 110" and "up to 100"), which
the chain's modules cannot be assumed to have.

Cable length per bit rate (docs/segments.md, "Cable length"): the bus must settle within a bit
time before the sample point, so its length falls with the bit rate. :data:`CABLE_LIMITS` has
the figures used, the widely quoted CiA table (1 Mbit/s 25 m, 800 kbit/s 50 m, 500 kbit/s
100 m, 250 kbit/s 250 m, 125 kbit/s 500 m, 50 kbit/s 1 km, 20 kbit/s 2.5 km, 10 kbit/s 5 km)
with ISO 11898-2's 40 m at 1 Mbit/s as the hard limit there: a segment longer than its limit
is refused, one between CiA's 25 m and ISO's 40 m at 1 Mbit/s is warned about. A bit rate
between two rows takes the row of the next higher rate (the shorter cable).

Pure: no asyncio, no I/O; it knows nodes and metres, nothing of folding.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

__all__ = ["CABLE_LIMITS", "DEFAULT_LINK_METRES", "DEFAULT_SEGMENT_SIZE", "TYPICAL_SEGMENT_SIZE",
           "CableCheck", "Layout", "cable_limits", "check_cable"]

#: CAN nodes per segment by default: what ISO 11898-2 transceivers guarantee
DEFAULT_SEGMENT_SIZE = 32
#: what typical parts carry (high input resistance): ``--segment-size 110``
TYPICAL_SEGMENT_SIZE = 110
#: the length of one link module along the bus, metres (modules of a few centimetres)
DEFAULT_LINK_METRES = 0.05
#: (bit rate, recommended metres, maximum metres), highest rate first: CiA's table, with
#: ISO 11898-2's 40 m as the maximum at 1 Mbit/s
CABLE_LIMITS: tuple[tuple[int, float, float], ...] = (
    (1_000_000, 25.0, 40.0),
    (800_000, 50.0, 50.0),
    (500_000, 100.0, 100.0),
    (250_000, 250.0, 250.0),
    (125_000, 500.0, 500.0),
    (50_000, 1000.0, 1000.0),
    (20_000, 2500.0, 2500.0),
    (10_000, 5000.0, 5000.0),
)


def cable_limits(bitrate: int) -> tuple[float, float]:
    """(recommended, maximum) cable length in metres of one segment at ``bitrate``: the row of
    :data:`CABLE_LIMITS` of the lowest tabulated rate at or above it. Above 1 Mbit/s (not
    classic CAN) or below 10 kbit/s: ValueError."""
    if bitrate > CABLE_LIMITS[0][0]:
        raise ValueError(f"{bitrate} bit/s is above classic CAN's 1 Mbit/s")
    if bitrate < CABLE_LIMITS[-1][0]:
        raise ValueError(f"{bitrate} bit/s is below the slowest rate with a cable figure "
                         f"({CABLE_LIMITS[-1][0]} bit/s)")
    rec, top = CABLE_LIMITS[0][1], CABLE_LIMITS[0][2]
    for rate, r, m in CABLE_LIMITS:
        if rate < bitrate:
            break
        rec, top = r, m
    return rec, top


@dataclass(frozen=True)
class Layout:
    """Links 1..``n_links`` on segments of ``segment_size`` CAN nodes (0: one flat bus)."""

    n_links: int
    segment_size: int = DEFAULT_SEGMENT_SIZE

    def __post_init__(self) -> None:
        if self.n_links < 1:
            raise ValueError(f"a chain needs at least one link (got {self.n_links})")
        if self.segment_size != 0 and self.segment_size < 2:
            raise ValueError(f"segment size {self.segment_size}: a segment carries at least "
                             f"2 nodes (its feed and one link), or 0 for one flat bus")

    @classmethod
    def flat(cls, n_links: int) -> Layout:
        return cls(n_links, 0)

    @property
    def mode(self) -> str:
        """``flat`` (one bus, ``segment_size`` 0) or ``segmented``."""
        return "flat" if self.segment_size == 0 else "segmented"

    @property
    def links_per_segment(self) -> int:
        return self.n_links if self.segment_size == 0 else self.segment_size - 1

    @cached_property
    def segments(self) -> tuple[tuple[int, int], ...]:
        """(first link, last link) of every segment, from the host's."""
        per = self.links_per_segment
        return tuple((a, min(a + per - 1, self.n_links))
                     for a in range(1, self.n_links + 1, per))

    @cached_property
    def gateways(self) -> tuple[int, ...]:
        """The gateway links: the last link of every segment but the last."""
        return tuple(last for _first, last in self.segments[:-1])

    @cached_property
    def _gateway_set(self) -> frozenset[int]:
        return frozenset(self.gateways)

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    def is_gateway(self, position: int) -> bool:
        return position in self._gateway_set

    def segment_of(self, position: int) -> int:
        """The segment of link ``position``'s CAN controller (a gateway's upstream one)."""
        if not 1 <= position <= self.n_links:
            raise ValueError(f"link {position} is not in the chain of {self.n_links}")
        return (position - 1) // self.links_per_segment

    def hops(self, position: int) -> int:
        """Gateways a frame crosses between the host and link ``position``."""
        return self.segment_of(position)

    def links_on(self, segment: int) -> int:
        first, last = self.segments[segment]
        return last - first + 1

    def nodes_on(self, segment: int) -> int:
        """CAN nodes on ``segment``: its links and its feed (the host, or a gateway)."""
        return self.links_on(segment) + 1

    def gateway_into(self, segment: int) -> int | None:
        """The gateway link that feeds ``segment`` (None for the host's, segment 0)."""
        return None if segment == 0 else self.gateways[segment - 1]

    def to_json(self) -> dict:
        return {"mode": self.mode, "segment_size": self.segment_size,
                "segments": self.n_segments, "gateways": list(self.gateways)}


@dataclass
class CableCheck:
    """What :func:`check_cable` found: ``refused`` and ``warnings`` (one line each)."""

    refused: list[str]
    warnings: list[str]
    cable_m: list[float]
    recommended_m: float
    max_m: float

    @property
    def ok(self) -> bool:
        return not self.refused


def check_cable(layout: Layout, link_metres: float, bitrate: int) -> CableCheck:
    """Each segment's cable (its links times ``link_metres``) against what ``bitrate``
    allows (:func:`cable_limits`). The first segment too long is refused (one line naming it,
    its length, the limit and what to change); a segment within the limit but beyond the
    recommended length is a warning."""
    rec, top = cable_limits(bitrate)
    cables = [layout.links_on(j) * link_metres for j in range(layout.n_segments)]
    refused, warnings = [], []
    rate = _rate(bitrate)
    worst = max(range(len(cables)), key=cables.__getitem__)
    m = cables[worst]
    what = ("the flat bus" if layout.mode == "flat" else
            f"segment {worst} ({layout.links_on(worst)} links)")
    if m > top:
        fix = ("segments (--segment-size), " if layout.mode == "flat" else
               "a smaller --segment-size, ")
        refused.append(f"{what} is {m:.4g} m of cable at {link_metres:g} m per link: "
                       f"{rate} allows at most {top:g} m; use {fix}a lower bit rate "
                       f"(-b) or shorter modules (--link-metres)")
    elif m > rec:
        warnings.append(f"{what} is {m:.4g} m of cable: beyond the {rec:g} m recommended at "
                        f"{rate} (CiA), within ISO 11898-2's {top:g} m")
    return CableCheck(refused, warnings, cables, rec, top)


def _rate(bitrate: int) -> str:
    if bitrate % 1_000_000 == 0:
        return f"{bitrate // 1_000_000} Mbit/s"
    if bitrate % 1000 == 0:
        return f"{bitrate // 1000} kbit/s"
    return f"{bitrate} bit/s"

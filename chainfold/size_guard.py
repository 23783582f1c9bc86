"""Size guards: a fold too big for this process is refused before anything is allocated.

Every command that makes a plan or a fleet asks here first: ``plan`` and ``host`` (planning a
shape), ``run`` (planning and simulating), ``fleet --links`` and ``replay --reinject --links``
(simulating).  A refusal names the estimated link count and memory, and what to change.

The link count of a shape at link length ``l`` is estimated from its area: about
:data:`LINKS_PER_COMPONENT` links per parallelogram component of area ``0.866 l^2``.  Memory
per link: :data:`PLAN_BYTES_PER_LINK` to plan (above the peaks docs/folding.md, "Cost",
gives for 10^6 links), :data:`SIM_BYTES_PER_LINK` to simulate (firmware, simulated hardware,
world and bus port of one link; docs/errors.md says how it was measured).
"""
from __future__ import annotations

import math

from chainfold.boundary import InputError

#: links per parallelogram component (built-in shapes at their default l: 3.1 to 3.3)
LINKS_PER_COMPONENT = 3.2
#: planning: bytes per link of the plan (walk, plan arrays, JSON)
PLAN_BYTES_PER_LINK = 400
#: simulating: bytes per link of the fleet, world, host and bus in one process
SIM_BYTES_PER_LINK = 25_000
#: the most links ``run``, ``fleet`` and ``replay --reinject`` simulate (about 5 GB)
SIM_MAX_LINKS = 200_000
#: a link length below this fraction of the shape's size is refused outright (it would need
#: more than 10^18 links, and its square underflows for the tiniest values)
MIN_LINK_FRACTION = 1e-9


def plan_max_links() -> float:
    """The most links ``chainfold plan`` plans (its ``MAX_COMPONENTS``), in links."""
    from chainfold.cmd_plan import MAX_COMPONENTS

    return MAX_COMPONENTS * LINKS_PER_COMPONENT


def shape_size(poly) -> float:
    """The diagonal of the shape's bounding box."""
    x0, y0, x1, y1 = poly.bounds
    return math.hypot(x1 - x0, y1 - y0)


def components_estimate(poly, l: float) -> float:
    """Parallelogram components of the shape at link length ``l`` (never divides by l*l, which
    underflows to 0 for l near 1e-300; inf when the count overflows)."""
    return poly.area / l / (0.866 * l)


def estimated_links(poly, l: float) -> float:
    return components_estimate(poly, l) * LINKS_PER_COMPONENT


def check_link_length(l, poly, flag: str = "-l/--link-length") -> float:
    """``l`` as a float: finite, positive and not absurdly small for the shape; else InputError."""
    try:
        x = float(l)
    except (TypeError, ValueError):
        raise InputError(f"{flag}: link length must be a number (got {l!r})") from None
    if not (x > 0 and math.isfinite(x)):
        raise InputError(f"{flag}: link length must be a positive number (got {l!r})")
    size = shape_size(poly)
    if x < MIN_LINK_FRACTION * size:
        raise InputError(
            f"l = {x:.4g} is {x / size:.3g} of the shape's size {size:.4g} (at least "
            f"{MIN_LINK_FRACTION:g} of it, and even that is some 10^18 links): "
            f"give a larger {flag}")
    return x


def memory_text(nbytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes / 1e3:.3g} kB"


def check_links(n: float, *, what: str, limit: float, bytes_per_link: float, doing: str,
                advice: str) -> None:
    """Refuse ``n`` links (estimated or exact) beyond ``limit``, naming the memory it needs."""
    if n > limit:
        count = f"{int(n)}" if n < 1e7 and float(n).is_integer() else f"about {n:.3g}"
        raise InputError(
            f"{what}: {count} links, about {memory_text(n * bytes_per_link)} to {doing} "
            f"(at most {limit:.3g} links here): {advice}")


def check_shape_fold(poly, l: float, *, simulate: bool, how: str = "") -> None:
    """Refuse planning ``poly`` at ``l`` when the plan (or, with ``simulate``, its fleet) is too
    big; ``how`` says where ``l`` came from (e.g. ``" (r/4)"``)."""
    n = estimated_links(poly, l)
    if simulate:
        check_links(n, what=f"l = {l:.4g}{how}", limit=SIM_MAX_LINKS,
                    bytes_per_link=SIM_BYTES_PER_LINK, doing="simulate",
                    advice="give a larger -l/--link-length, or fold it on a real bus "
                           "(chainfold fleet + chainfold host)")
    else:
        check_links(n, what=f"l = {l:.4g}{how}", limit=plan_max_links(),
                    bytes_per_link=PLAN_BYTES_PER_LINK, doing="plan",
                    advice="give a larger -l/--link-length")


def check_addressable(n: int, what: str) -> None:
    """Refuse a chain of ``n`` links when one bus cannot number them all: node numbers are the
    arbitration ID's node field, 1..``bus.protocol.MAX_NODE`` (docs/protocol.md, "ID layout")."""
    from bus import protocol

    if n > protocol.MAX_NODE:
        raise InputError(
            f"{what}: {n} links, but one CAN bus numbers at most {protocol.MAX_NODE:,} links "
            f"(the {protocol.NODE_BITS}-bit node field of the arbitration ID, docs/protocol.md): "
            f"give a larger -l/--link-length or a shorter chain")


def check_simulated_links(n: int, what: str) -> None:
    """Refuse a simulated chain of ``n`` links beyond :data:`SIM_MAX_LINKS`."""
    check_links(n, what=what, limit=SIM_MAX_LINKS, bytes_per_link=SIM_BYTES_PER_LINK,
                doing="simulate", advice="simulate a smaller chain, or run the fleet on real "
                                         "link modules")

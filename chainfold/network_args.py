"""The network options of ``run``, ``fleet`` and ``host``: segments, gateways, cable length.

    add_network_arguments(parser, channels=True)      # --segment-size, --flat, --link-metres
    layout = run_layout(args, n_links)                # a bus.network.Layout; InputError
    layout = channel_layout(args, n_links, channels)  # fleet / host: the segments are channels

``chainfold run`` is segmented by default (``--segment-size 32``: what ISO 11898-2 transceivers
guarantee), ``--flat`` (``--segment-size 0``) puts every link on one bus for comparison. Every
segment's cable (its links times ``--link-metres``) is checked against what the bit rate allows
(:func:`bus.network.check_cable`): too long is refused in one line (exit 2), within ISO 11898-2's
limit but beyond CiA's recommendation is a warning. On real interfaces each segment is a
python-can channel: ``fleet`` with several ``-c`` runs the gateways between them, ``host`` runs
on the first and is told the layout (``--segments K`` or ``--segment-size``) to know its
gateways.
"""
from __future__ import annotations

import argparse
import math

from bus.network import (
    DEFAULT_LINK_METRES,
    DEFAULT_SEGMENT_SIZE,
    TYPICAL_SEGMENT_SIZE,
    Layout,
    check_cable,
)
from bus.protocol import DEFAULT_BITRATE
from chainfold.boundary import InputError

__all__ = ["add_network_arguments", "cable_notes", "channel_layout", "check_network_args",
           "gateway_config", "run_layout"]


def add_network_arguments(p: argparse.ArgumentParser, *, segments: bool = False) -> None:
    g = p.add_argument_group("network (docs/segments.md)")
    g.add_argument("--segment-size", type=int, default=None, metavar="NODES",
                   help=f"CAN nodes per bus segment, its feed (the host or a gateway) "
                        f"included; the last link of each is a gateway to the next (default "
                        f"{DEFAULT_SEGMENT_SIZE}, what ISO 11898-2 transceivers guarantee; "
                        f"{TYPICAL_SEGMENT_SIZE} with typical parts; 0: one flat bus)")
    g.add_argument("--flat", action="store_true",
                   help="every link on one bus, no gateways (as --segment-size 0): for "
                        "comparison, no real bus carries thousands of nodes")
    g.add_argument("--link-metres", type=float, default=None, metavar="M",
                   help=f"length of one link module along the bus, metres (default "
                        f"{DEFAULT_LINK_METRES:g}): a segment's cable is its links times this, "
                        f"checked against the bit rate")
    g.add_argument("--summary-reports", action="store_true",
                   help="the gateways pass up only each segment's last link's FOLD_DONE (the "
                        "host counts the links before it folded, unchecked); every other "
                        "frame crosses as ever. Fleet and host must agree (docs/segments.md)")
    if segments:
        g.add_argument("--segments", type=int, default=None, metavar="K",
                       help="the chain's links split evenly over K segments (as the fleet's K "
                            "channels -c); the host needs it to know its gateways")


def check_network_args(args) -> None:
    """The values alone, before anything is read."""
    size = getattr(args, "segment_size", None)
    if size is not None and size != 0 and size < 2:
        raise InputError(f"--segment-size {size}: a segment carries at least 2 nodes (its "
                         f"feed and one link), or 0 for one flat bus")
    if getattr(args, "flat", False) and size not in (None, 0):
        raise InputError(f"--flat and --segment-size {size}: choose one (--flat is "
                         f"--segment-size 0)")
    k = getattr(args, "segments", None)
    if k is not None:
        if k < 1:
            raise InputError(f"--segments {k}: must be at least 1")
        if size is not None or getattr(args, "flat", False):
            raise InputError("--segments and --segment-size/--flat: give one of them")
    if getattr(args, "summary_reports", False) and (size == 0 or getattr(args, "flat", False)):
        raise InputError("--summary-reports and a flat bus: summaries are what gateways "
                         "forward; a flat bus has none")
    lm = getattr(args, "link_metres", None)
    if lm is not None and not (math.isfinite(lm) and lm > 0):
        raise InputError(f"--link-metres {lm:g}: must be a positive number of metres")


def gateway_config(args):
    """Every gateway's :class:`bus.gateway.GatewayConfig` (``--summary-reports``)."""
    from bus.gateway import GatewayConfig
    return GatewayConfig(summary=bool(getattr(args, "summary_reports", False)))


def _size(args, default: int) -> int:
    if getattr(args, "flat", False):
        return 0
    size = getattr(args, "segment_size", None)
    return default if size is None else size


def run_layout(args, n_links: int, bitrate: int | None = None) -> tuple[Layout, list[str]]:
    """The layout of ``chainfold run`` (segmented by default) and the cable warnings; a
    segment too long for the bit rate is refused (InputError)."""
    layout = Layout(n_links, _size(args, DEFAULT_SEGMENT_SIZE))
    return layout, cable_notes(layout, args, bitrate, refuse=True)


def cable_notes(layout: Layout, args, bitrate: int | None, refuse: bool) -> list[str]:
    """Warnings on the cable; with ``refuse``, InputError for a segment too long."""
    lm = getattr(args, "link_metres", None) or DEFAULT_LINK_METRES
    rate = int(bitrate or getattr(args, "bitrate", None) or DEFAULT_BITRATE)
    try:
        chk = check_cable(layout, lm, rate)
    except ValueError as e:
        raise InputError(f"-b/--bitrate {rate}: {e}") from None
    notes = list(chk.warnings)
    if chk.refused:
        if refuse:
            raise InputError(chk.refused[0])
        notes = chk.refused + notes  # a real bus is what it is: said, not refused
    size = layout.segment_size
    if size > DEFAULT_SEGMENT_SIZE:
        notes.append(f"segments of {size} nodes: beyond the {DEFAULT_SEGMENT_SIZE} that "
                     f"ISO 11898-2 transceivers guarantee (needs parts rated for more)")
    elif size == 0 and layout.n_links + 1 > DEFAULT_SEGMENT_SIZE:
        notes.append(f"a flat bus of {layout.n_links + 1} nodes: beyond the "
                     f"{DEFAULT_SEGMENT_SIZE} that ISO 11898-2 transceivers guarantee (a "
                     f"real chain needs segments)")
    return notes


def channel_layout(args, n_links: int, channels: int, *, fleet: bool = True) -> Layout:
    """The layout of ``fleet`` (``channels``: its ``-c`` channels, one per segment) or
    ``host`` (``fleet`` False: on the first channel, told the layout by ``--segments`` /
    ``--segment-size``). One channel and no segment option: the flat bus. InputError when the
    layout and the fleet's channels disagree."""
    k = getattr(args, "segments", None)
    size = getattr(args, "segment_size", None)
    if getattr(args, "flat", False):
        size = 0
    if k is None and size is None:
        if channels <= 1:
            return Layout.flat(n_links)
        k = channels
    if k is not None:
        if k == 1:
            return Layout.flat(n_links)
        per = -(-n_links // k)
        layout = Layout(n_links, per + 1)
        if layout.n_segments != k:
            raise InputError(f"{n_links} links do not fill {k} segments evenly "
                             f"({per} per segment make {layout.n_segments}); give "
                             f"--segment-size, or {layout.n_segments} segments")
    else:  # k None: size was given (both None took the channels' count above)
        assert size is not None
        layout = Layout(n_links, size)
    if fleet and layout.n_segments != channels:
        raise InputError(f"{n_links} links at {layout.segment_size} nodes per segment make "
                         f"{layout.n_segments} segments: give as many channels (-c), one per "
                         f"segment (got {channels})")
    return layout

"""The ``chainfold`` command line: one module per subcommand (``chainfold/cmd_*.py``), each with
``add_parser(subparsers)``; a module's docstring is its help text (first paragraph: the
description, the rest: the epilog), written for users.

    chainfold plan|verify|run|fleet|host|replay|view|dbc ...   (``chainfold CMD -h`` for each)
"""
from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable

#: subcommand modules (``chainfold/cmd_*.py``), in help order; a missing one is skipped
COMMANDS = [
    "chainfold.cmd_plan",
    "chainfold.cmd_verify",
    "chainfold.cmd_run",
    "chainfold.cmd_fleet",
    "chainfold.cmd_host",
    "chainfold.cmd_replay",
    "chainfold.cmd_view",
    "chainfold.cmd_dbc",
]

def subcommand(subparsers, name: str, help: str, doc: str,
               add_arguments: Callable[[argparse.ArgumentParser], None],
               run: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
    """Subcommand ``name``'s parser, the way every ``cmd_*`` module makes it: ``help`` its line
    in ``chainfold -h``, ``doc`` (the module's docstring) its description (first paragraph) and
    epilog (the rest), ``add_arguments`` its options, ``run`` what it does."""
    p = subparsers.add_parser(name, help=help, description=doc.split("\n\n")[0],
                              epilog=doc.split("\n\n", 1)[1],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=run)
    return p


DESCRIPTION = """\
Fold a serial chain of equal links into a rigid triangle lattice that covers a planar shape,
and run the chain, one firmware per link, on a CAN bus (after Li, Balkcom and Dollar, "Rigid 2D
space-filling folds of unbroken linear chains")."""

EPILOG = """\
a fold from start to end:
  chainfold plan disc -l 0.5 -o plan.json --png plan.png   plan the fold of a shape
  chainfold verify plan.json disc                          check the plan, trusting nothing
  chainfold run --plan plan.json --log run.log             fold it: links, world, host, bus
  chainfold replay run.log --reconstruct                   what the log says was folded

The chain and the host can also run as separate processes on any python-can interface
(chainfold fleet, chainfold host). chainfold COMMAND -h shows the options of each command.
Exit status: 0 done as asked, 1 the fold halted or a check failed, 2 bad input, 3 internal
error (docs/errors.md)."""

#: python-can's bus options (can.cli.add_bus_arguments) in this command line's words
BUS_HELP = {
    "interface": ("INTERFACE", "python-can interface: socketcan, pcan, kvaser, vector, "
                  "virtual, remote, ... (default: python-can's configuration file or "
                  "environment)"),
    "channel": ("CHANNEL", "the interface's channel, e.g. can0, vcan0, PCAN_USBBUS1, or "
                "ws://HOST:PORT/ for remote"),
    "bitrate": ("BITRATE", "bit rate in bit/s"),
    "fd": (None, "use CAN FD"),
    "data_bitrate": ("BITRATE", "CAN FD data-phase bit rate in bit/s"),
    "timing": ("NAME=VALUE", "bit timing instead of a bit rate, as python-can takes it, e.g. "
               "f_clock=8000000 tseg1=5 tseg2=2 sjw=2 brp=2 nof_samples=1"),
    "bus_kwargs": ("NAME=VALUE", "more arguments for python-can's Bus, e.g. for vector: "
                   "app_name=MyCanApp serial=1234"),
}


def for_users(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Put python-can's bus options (its group "bus arguments") in this command line's words:
    metavars, one-line help without python-can's markup, a group title."""
    for g in p._action_groups:
        if g.title != "bus arguments":
            continue
        g.title = "CAN interface (python-can)"
        for a in g._group_actions:
            h = BUS_HELP.get(a.dest)
            if h is None:
                continue
            if a.metavar is not None or a.choices is not None:
                a.metavar = h[0]
            a.help = h[1]
            if a.dest == "bitrate" and p.prog.endswith(" run"):
                a.help += ", of the simulated bus too (default 1000000)"
    return p


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of all subcommands, or with ``only`` (a subcommand's name) of that one alone:
    some subcommands' arguments import what they need (python-can, cantools: slow imports),
    which a ``chainfold verify`` of a big plan should not wait for."""
    from chainfold.boundary import ArgumentParser  # usage errors in one line, exit 2

    p = ArgumentParser(prog="chainfold", description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", title="commands", metavar="COMMAND")
    for name in COMMANDS:
        if only is not None and name != f"chainfold.cmd_{only}":
            continue
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue
            raise
        for_users(mod.add_parser(sub))
    if only is not None and not sub.choices:
        return build_parser()
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    named = argv[0] if argv and f"chainfold.cmd_{argv[0]}" in COMMANDS else None
    p = build_parser(only=named)
    args = p.parse_args(argv)
    if not getattr(args, "func", None):
        p.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

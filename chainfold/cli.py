"""``chainfold`` command line: one module per subcommand, each with ``add_parser(subparsers)``.

    chainfold plan|verify|run|fleet|host|replay ...   (``chainfold CMD -h`` for each)
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand modules (``chainfold/cmd_*.py``), in help order; a missing one is skipped
COMMANDS = [
    "chainfold.cmd_plan",
    "chainfold.cmd_verify",
    "chainfold.cmd_run",
    "chainfold.cmd_fleet",
    "chainfold.cmd_host",
    "chainfold.cmd_replay",
]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="chainfold", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue
            raise
        mod.add_parser(sub)
    return p


def main(argv=None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if not getattr(args, "func", None):
        p.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

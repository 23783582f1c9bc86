"""Write a DBC with every node's IDs, for tools that cannot mask the node out.

    chainfold dbc --nodes 1-161 -o chain.dbc
    python -m cantools decode chain.dbc < run.log                  # every frame decoded
    python -m cantools decode --frame-id-mask 0x1FF00000 bus/protocol.dbc < run.log   # the same

The node number is in the arbitration ID (ID = function_code << 20 | node), so
bus/protocol.dbc, which lists each message once with node 0, decodes a run only with the
node masked out (cantools' --frame-id-mask 0x1FF00000). SavvyCAN, Vector's tools and a plain
cantools decode match the whole ID: give them this file, which lists every message for each
node in --nodes (FOLD_DONE_7: from link 7; NMT_7: to link 7, NMT: to all;
PLAN_CHUNK_K: chunk K). C code: cantools generate_c_source bus/protocol.dbc and the
package's bus/chainfold_id.h (CHAINFOLD_ID(PROTOCOL_FOLD_DONE_FRAME_ID, node)).
Exit status: 0 written, 2 bad arguments or an unwritable file.
"""
from __future__ import annotations

import argparse
import sys

from chainfold.cli import subcommand


def add_parser(subparsers) -> argparse.ArgumentParser:
    return subcommand(subparsers, "dbc",
                      "write a DBC with every node's IDs (for tools that cannot mask the node)",
                      __doc__, add_arguments, run)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--nodes", default="1-64", metavar="RANGE",
                   help="link nodes to list: N, N-M, N..M, comma-separated (default 1-64; "
                        "at most 4096 nodes)")
    p.add_argument("-o", "--output", metavar="FILE.dbc",
                   help="write here (default: standard output)")


def run(args) -> int:
    from chainfold.boundary import guarded
    return guarded("dbc", _run, args)


def _run(args) -> int:
    from bus.dbc import parse_nodes, per_node_database
    nodes = parse_nodes(args.nodes)
    db = per_node_database(nodes)
    text = db.as_dbc_string()
    if args.output:
        with open(args.output, "w", encoding="ascii") as fh:
            fh.write(text)
        print(f"wrote {args.output}: {len(db.messages)} messages for nodes "
              f"{nodes[0]}..{nodes[-1]} ({len(nodes)} nodes)", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="chainfold dbc", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

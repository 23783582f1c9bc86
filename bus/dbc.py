"""A DBC with every node's IDs, for tools that match a frame's whole ID and cannot mask.

``bus/protocol.dbc`` lists each message once, with node 0 in its ID (``ID = fn << 20 | node``).
Tools that can mask the node out read it as it is (``cantools decode --frame-id-mask
0x1FF00000``); SavvyCAN, Vector's tools or a plain ``cantools decode`` cannot, and leave every
frame of node k != 0 "unknown". :func:`per_node_dbc` writes one message per node instead:

* a link's messages (FOLD_DONE, ACK, STATUS, ...: the node is the sender) as ``FOLD_DONE_7``;
* a host command that targets one link (NMT, FOLD_CMD, PROBE_CMD, STATUS_REQ) as ``NMT_7``,
  plus its broadcast (node 0) under the plain name; so is AUTH, which carries the node field
  of the frame it authenticates (``AUTH_7``, ``AUTH``);
* ESTOP, PLAN_BEGIN and PLAN_END (always node 0) once, under the plain name;
* PLAN_CHUNK as ``PLAN_CHUNK_K`` for every chunk K that holds a turn of the nodes asked for
  (node k's turn is in chunk ``(k - 2) // 20``).
"""
from __future__ import annotations

import copy
from collections.abc import Iterable

import cantools
from cantools.database.can import Bus, Database, Message

from .codec import DBC_PATH
from .protocol import MAX_NODE, TURNS_PER_CHUNK, Fn, function_of

#: messages whose node field is always 0
NODE_ZERO = frozenset({Fn.ESTOP, Fn.PLAN_BEGIN, Fn.PLAN_END})
#: the most nodes one DBC is written for (a DBC of 4,096 nodes has ~60,000 messages)
MAX_NODES = 4096

COMMENT = ("chainfold CAN protocol, every message for each node in {nodes} ({count} messages, "
           "written by chainfold dbc), for tools that match the whole arbitration ID. 29-bit "
           "extended IDs: ID = (function_code << 20) | node; node is the sender for link "
           "frames (FOLD_DONE_7: from link 7), the target for host commands (NMT_7; NMT: all "
           "links), the chunk index for PLAN_CHUNK (PLAN_CHUNK_K). bus/protocol.dbc lists each "
           "message once, with node 0, and decodes every node with the node masked out: "
           "cantools decode --frame-id-mask 0x1FF00000 bus/protocol.dbc < run.log. See "
           "docs/protocol.md.")


def parse_nodes(text: str) -> list[int]:
    """``"1-200"``, ``"1..200"``, ``"5"``, ``"1-10,20,30-40"`` -> sorted node numbers.
    Raises ValueError with a one-line message."""
    out: set[int] = set()
    for part in text.replace(" ", "").split(","):
        if not part:
            raise ValueError(f"--nodes {text!r}: empty item")
        sep = ".." if ".." in part else "-" if "-" in part[1:] else None
        try:
            if sep is None:
                lo = hi = int(part, 0)
            else:
                a, b = part.split(sep, 1)
                lo, hi = int(a, 0), int(b, 0)
        except ValueError:
            raise ValueError(f"--nodes {text!r}: expected N, N-M or N..M items") from None
        if not 1 <= lo <= hi <= MAX_NODE:
            raise ValueError(f"--nodes {text!r}: nodes are 1..{MAX_NODE}, low to high")
        out.update(range(lo, hi + 1))
        if len(out) > MAX_NODES:
            raise ValueError(f"--nodes {text!r}: more than {MAX_NODES} nodes")
    return sorted(out)


def _message(m: Message, node: int, name: str) -> Message:
    c = copy.deepcopy(m)
    c.frame_id = m.frame_id | node
    c.name = name
    return c


def chunks_of(nodes: Iterable[int]) -> list[int]:
    """The PLAN_CHUNK indices that hold the turns of ``nodes`` (node 1 has none)."""
    return sorted({(k - 2) // TURNS_PER_CHUNK for k in nodes if k >= 2})


def per_node_database(nodes: Iterable[int], dbc_path: str = DBC_PATH) -> Database:
    nodes = sorted(set(nodes))
    base = cantools.database.load_file(dbc_path)
    assert isinstance(base, Database)
    db = copy.deepcopy(base)
    out: list[Message] = []
    for m in base.messages:
        fn = function_of(m.frame_id)
        host = "HOST" in m.senders
        if fn == Fn.PLAN_CHUNK:
            out.extend(_message(m, k, f"{m.name}_{k}") for k in chunks_of(nodes))
            continue
        if fn in NODE_ZERO or host:
            out.append(_message(m, 0, m.name))
            if fn in NODE_ZERO:
                continue
        out.extend(_message(m, k, f"{m.name}_{k}") for k in nodes)
    db.messages[:] = out
    db.refresh()
    if db.buses:
        span = f"{nodes[0]}..{nodes[-1]}" if nodes == list(range(nodes[0], nodes[-1] + 1)) \
            else ",".join(map(str, nodes[:10])) + ("..." if len(nodes) > 10 else "")
        b = db.buses[0]
        db.buses[0] = Bus(b.name, comment=COMMENT.format(nodes=span, count=len(out)),
                          baudrate=b.baudrate, fd_baudrate=b.fd_baudrate,
                          autosar_specifics=b.autosar)
    return db


def per_node_dbc(nodes: Iterable[int], dbc_path: str = DBC_PATH) -> str:
    """The DBC text of :func:`per_node_database`."""
    return per_node_database(nodes, dbc_path).as_dbc_string()

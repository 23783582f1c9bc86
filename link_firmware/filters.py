"""Which frames reach a link: its CAN controller's acceptance filters (``SetAcceptanceFilters``).

    link_filters(7)          # ((can_id, mask), ...) of link 7
    link_filters(None)       # before enumeration: ESTOP and broadcast NMT only
"""
from __future__ import annotations

from bus.protocol import FUNCTION_ID_MASK, FUNCTION_SHIFT, ID_MASK, Fn

__all__ = ["LINK_FUNCTIONS", "link_filters"]

FULL = ID_MASK
#: functions only links send, each with its own node number in the ID: one of these carrying our
#: number was sent by someone else (a CAN node never receives its own frames)
LINK_FUNCTIONS = (Fn.EMCY, Fn.FOLD_DONE, Fn.PROBE_RESULT, Fn.BOUNDARY_EVENT, Fn.ACK, Fn.STATUS,
                  Fn.CHAIN_REPORT, Fn.HEARTBEAT, Fn.BOOTUP)


def link_filters(node: int | None, chunks: bool = True, nacks: bool = False) -> tuple:
    """Acceptance filters of link ``node`` (None: not enumerated yet): ``((id, mask), ...)``.

    ESTOP (any node field), NMT and AUTH broadcast and own, FOLD_CMD / PROBE_CMD / STATUS_REQ
    own (and STATUS_REQ broadcast), PLAN_BEGIN / PLAN_END broadcast, every PLAN_CHUNK
    (``chunks``), and
    FOLD_DONE of the predecessor (the pipeline); and the link frames carrying its own number
    (exact IDs), which only another node can have sent: a forger or a second link with the same
    number (docs/security.md). ``nacks``: also the other links' ACKs (while a plan nack of this
    link waits for its slot, to drop it if another link sends it first).
    """
    k = node
    if k is None:
        return _UNNUMBERED
    f = [*_UNNUMBERED, (_i(Fn.NMT, k), FULL), (_i(Fn.AUTH, k), FULL), (_i(Fn.FOLD_CMD, k), FULL),
         (_i(Fn.PROBE_CMD, k), FULL), _STATUS_REQ_ALL, (_i(Fn.STATUS_REQ, k), FULL),
         _PLAN_BEGIN, _PLAN_END]
    if chunks:
        f.append(_CHUNKS)
    if k >= 2:
        f.append((_i(Fn.FOLD_DONE, k - 1), FULL))
    f += [(_i(fn, k), FULL) for fn in LINK_FUNCTIONS]
    if nacks:
        f.append(_ACKS)
    return tuple(f)


def _i(fn: int, n: int = 0) -> int:
    return (int(fn) << FUNCTION_SHIFT) | n


# the filters every link has: one tuple each, shared by the filters of 10^5 emulated links
_UNNUMBERED = ((_i(Fn.ESTOP), FUNCTION_ID_MASK), (_i(Fn.NMT), FULL), (_i(Fn.AUTH), FULL))
_STATUS_REQ_ALL = (_i(Fn.STATUS_REQ), FULL)
_PLAN_BEGIN = (_i(Fn.PLAN_BEGIN), FULL)
_PLAN_END = (_i(Fn.PLAN_END), FULL)
_CHUNKS = (_i(Fn.PLAN_CHUNK), FUNCTION_ID_MASK)
_ACKS = (_i(Fn.ACK), FUNCTION_ID_MASK)

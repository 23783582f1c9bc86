"""Protocol constants mirroring ``bus/protocol.dbc``: function codes, ID layout, value tables.

The DBC file is the reference; ``tests/test_bus_codec.py`` checks that every enum here matches
its value table there. Enums are ``IntEnum`` so they compare equal to the raw integers that
:func:`bus.codec.decode` returns.

ID layout (29-bit extended): ``ID = (function_code << 20) | node``: 9 bits of function code
(the priority; the highest code is 0x102), 20 bits of node (links 1..1,048,575; docs/protocol.md,
"ID layout"). Code outside this module composes and splits IDs with :func:`make_id`,
:func:`function_of` and :func:`node_of` (or the masks below), never with literal shifts.
"""
from __future__ import annotations

from enum import IntEnum

#: bits of the node field (the low bits of the ID) and of the function code (the high bits)
NODE_BITS = 20
FUNCTION_BITS = 9
FUNCTION_SHIFT = NODE_BITS
NODE_MASK = (1 << NODE_BITS) - 1            # 0xFFFFF
FUNCTION_MASK = (1 << FUNCTION_BITS) - 1    # 0x1FF
ID_MASK = 0x1FFFFFFF
#: Mask of the function-code bits inside an arbitration ID (acceptance filter mask).
FUNCTION_ID_MASK = FUNCTION_MASK << FUNCTION_SHIFT   # 0x1FF00000
HOST_NODE = 0
BROADCAST = 0
#: the highest node number (links are 1..MAX_NODE): the chain's hard limit on one bus
MAX_NODE = NODE_MASK
TURNS_PER_CHUNK = 20
#: The nominal bit rate of a chainfold bus (bit/s): the simulated bus's, and the one bus-load
#: figures assume (host, fleet, replay) when neither ``-b`` nor the interface gives another.
DEFAULT_BITRATE = 1_000_000


class Fn(IntEnum):
    """Function codes, by priority (lower value wins arbitration)."""

    ESTOP = 0x001
    EMCY = 0x008
    NMT = 0x010
    AUTH = 0x012
    FOLD_CMD = 0x020
    PROBE_CMD = 0x021
    FOLD_DONE = 0x030
    PROBE_RESULT = 0x031
    BOUNDARY_EVENT = 0x032
    ACK = 0x040
    STATUS_REQ = 0x050
    STATUS = 0x051
    CHAIN_REPORT = 0x060
    HEARTBEAT = 0x070
    BOOTUP = 0x071
    PLAN_BEGIN = 0x100
    PLAN_CHUNK = 0x101
    PLAN_END = 0x102


def make_id(fn: int, node: int = 0) -> int:
    """Arbitration ID of function code ``fn`` for ``node`` (or chunk index for PLAN_CHUNK)."""
    return (int(fn) << FUNCTION_SHIFT) | node


def function_of(arbitration_id: int) -> int:
    """Function code of an arbitration ID (node masked out)."""
    return (arbitration_id >> FUNCTION_SHIFT) & FUNCTION_MASK


def node_of(arbitration_id: int) -> int:
    """Node number (or chunk index) carried in an arbitration ID."""
    return arbitration_id & NODE_MASK


class State(IntEnum):
    """Firmware states (STATUS.State, HEARTBEAT.State, ...)."""

    boot = 0
    wait_node = 1
    idle = 2
    holding_plan = 3
    armed = 4
    moving = 5
    settling = 6
    latching = 7
    folded = 8
    fault = 9
    estopped = 10


class Latch(IntEnum):
    open = 0
    engaging = 1
    engaged = 2
    failed = 3


class FaultCode(IntEnum):
    none = 0
    stall = 1
    latch_timeout = 2
    latch_lost = 3
    collision = 4
    encoder = 5
    overcurrent = 6
    overtemp = 7
    bad_plan = 8
    watchdog = 9
    bus_error = 10
    chain_line = 11
    boundary_sensor = 12
    deadline = 13
    power = 14
    internal = 15


class NmtCommand(IntEnum):
    none = 0
    start = 1
    stop = 2
    reset = 3
    enumerate = 4
    set_heartbeat = 5
    clear_fault = 6
    drop_plan = 7
    release_latch = 8
    identify = 9
    open_session = 10


class EstopReason(IntEnum):
    operator = 0
    host_abort = 1
    link_fault = 2
    timeout = 3
    deviation = 4
    collision = 5
    test = 6


class AckResult(IntEnum):
    ack = 0
    nack = 1


class AckReason(IntEnum):
    none = 0
    bad_session = 1
    stale_session = 2
    bad_state = 3
    bad_crc = 4
    missing_chunk = 5
    bad_value = 6
    busy = 7
    unknown_command = 8
    not_enumerated = 9
    fault = 10
    estopped = 11
    bad_length = 12
    no_plan = 13
    no_epoch = 14      # an AUTH came, no epoch is open (bus.secoc): open_session again


class AuthKind(IntEnum):
    """AUTH.Kind: the host frame an AUTH frame authenticates (docs/security.md)."""

    NMT = 1
    FOLD_CMD = 2
    PROBE_CMD = 3
    PLAN_BEGIN = 4
    PLAN_END = 5


class ChainKind(IntEnum):
    none = 0
    enumerated = 1
    plan_ready = 2
    chain_broken = 3


class BootReason(IntEnum):
    power_on = 0
    reset_cmd = 1
    watchdog = 2
    brownout = 3
    fault_reset = 4


class ProbeOutcome(IntEnum):
    ok = 0
    blocked = 1
    timeout = 2
    fault = 3


class Edge(IntEnum):
    left = 0
    entered = 1


# FOLD_CMD.Flags / PROBE_CMD.Flags bits
FLAG_NO_PIPELINE = 0x1
FLAG_RETRY = 0x2
FLAG_PROBE_RETURN = 0x1
FLAG_PROBE_AIM = 0x2  # PROBE_CMD: swing to Aim, read the sensor strip at Station (docs/online.md)
#: PROBE_CMD with aim: stay swung at Aim after the reading (the free link held above the folded
#: layer; its next probe or its fold starts from there) instead of swinging back
FLAG_PROBE_HOLD = 0x4

#: (message, signal) -> enum of its value table, for every signal that has one.
VALUE_TABLES: dict[tuple[str, str], type[IntEnum]] = {
    ("ESTOP", "Reason"): EstopReason,
    ("ACK", "Function"): Fn,
    ("EMCY", "FaultCode"): FaultCode,
    ("EMCY", "State"): State,
    ("NMT", "Command"): NmtCommand,
    ("AUTH", "Kind"): AuthKind,
    ("FOLD_DONE", "Latch"): Latch,
    ("PROBE_RESULT", "Outcome"): ProbeOutcome,
    ("BOUNDARY_EVENT", "Edge"): Edge,
    ("ACK", "Result"): AckResult,
    ("ACK", "Reason"): AckReason,
    ("STATUS", "State"): State,
    ("STATUS", "Latch"): Latch,
    ("STATUS", "FaultCode"): FaultCode,
    ("CHAIN_REPORT", "Kind"): ChainKind,
    ("HEARTBEAT", "State"): State,
    ("BOOTUP", "State"): State,
    ("BOOTUP", "Reason"): BootReason,
    ("BOOTUP", "Latch"): Latch,
}

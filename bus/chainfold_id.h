/*
 * chainfold_id.h: compose and take apart chainfold arbitration IDs in C.
 *
 * The C that `cantools generate_c_source bus/protocol.dbc` makes has one frame ID per
 * message, with node 0 (PROTOCOL_FOLD_DONE_FRAME_ID == 0x3000000). On the bus the node number
 * is in the ID: ID = (function_code << 20) | node, 9 bits of function code and 20 of node
 * (links 1..1048575; docs/protocol.md). A link sends its own
 * frames as CHAINFOLD_ID(PROTOCOL_FOLD_DONE_FRAME_ID, my_node); a receiver finds the message
 * of a frame with CHAINFOLD_FUNCTION_ID_OF(id) == PROTOCOL_..._FRAME_ID and the node with
 * CHAINFOLD_NODE_OF(id), then unpacks the data with protocol_..._unpack(). Always 29-bit
 * (extended) frames.
 *
 * Shipped with the chainfold package (bus/chainfold_id.h); checked against bus/protocol.py
 * and compiled with cantools' generated code by tests/test_dbc_tools.py.
 */
#ifndef CHAINFOLD_ID_H
#define CHAINFOLD_ID_H

#include <stdint.h>

#define CHAINFOLD_FUNCTION_SHIFT 20u
#define CHAINFOLD_NODE_MASK 0xFFFFFu
#define CHAINFOLD_FUNCTION_ID_MASK 0x1FF00000u
#define CHAINFOLD_MAX_NODE 0xFFFFFu
#define CHAINFOLD_HOST_NODE 0u
#define CHAINFOLD_BROADCAST 0u
#define CHAINFOLD_TURNS_PER_CHUNK 20u

/* the arbitration ID of a message (its _FRAME_ID constant) for a node (or chunk index) */
static inline uint32_t chainfold_id(uint32_t frame_id, uint32_t node)
{
    return (frame_id & CHAINFOLD_FUNCTION_ID_MASK) | (node & CHAINFOLD_NODE_MASK);
}

/* the message part of an ID, to compare with a _FRAME_ID constant */
static inline uint32_t chainfold_function_id_of(uint32_t id)
{
    return id & CHAINFOLD_FUNCTION_ID_MASK;
}

/* the node (sender of a link frame, target of a host command, PLAN_CHUNK index) */
static inline uint32_t chainfold_node_of(uint32_t id)
{
    return id & CHAINFOLD_NODE_MASK;
}

/* the PLAN_CHUNK index and position of node k's turn code (k >= 2) */
static inline uint32_t chainfold_chunk_of_node(uint32_t node)
{
    return (node - 2u) / CHAINFOLD_TURNS_PER_CHUNK;
}

#define CHAINFOLD_ID(frame_id, node) chainfold_id((frame_id), (uint32_t)(node))
#define CHAINFOLD_FUNCTION_ID_OF(id) chainfold_function_id_of(id)
#define CHAINFOLD_NODE_OF(id) chainfold_node_of(id)

#endif /* CHAINFOLD_ID_H */

"""Plain tools decode our frames: cantools with the mask, cantools on the per-node DBC that
``chainfold dbc`` writes, and C from ``cantools generate_c_source`` with bus/chainfold_id.h."""
import re
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import cantools
import pytest

from bus import codec
from bus.dbc import chunks_of, parse_nodes, per_node_database
from bus.logs import read_log
from bus.protocol import FUNCTION_ID_MASK, FUNCTION_SHIFT, MAX_NODE, NODE_MASK, TURNS_PER_CHUNK, Fn
from chainfold.cli import main as cli
from chainfold.sim import simulate
from chainfold.sim.plans import strip_plan

HEADER = Path(str(resources.files("bus") / "chainfold_id.h"))


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    p = tmp_path_factory.mktemp("dbc") / "run.log"
    simulate(strip_plan(6), log=str(p))  # 25 links: nodes 1..25, plan chunks 0 and 1
    return p


def _cantools_decode(dbc: Path, log: Path, *extra: str) -> list[str]:
    r = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", *extra,
                        str(dbc)], stdin=log.open(), capture_output=True, text=True,
                       check=True, timeout=120)
    return r.stdout.splitlines()


def test_plain_cantools_needs_the_mask_or_the_per_node_dbc(run_log, tmp_path, capsys):
    n = sum(1 for _ in read_log(run_log))
    plain = _cantools_decode(Path(codec.DBC_PATH), run_log)
    unknown = [x for x in plain if "Unknown frame id" in x]
    # only node-0 IDs are in the DBC: every frame to or from a node k != 0 is unknown
    assert len(plain) == n
    assert len(unknown) == sum(1 for f in read_log(run_log) if f.arbitration_id & NODE_MASK)
    masked = _cantools_decode(Path(codec.DBC_PATH), run_log, "--frame-id-mask", "0x1FF00000")
    assert not [x for x in masked if "Unknown" in x]
    out = tmp_path / "chain.dbc"
    assert cli(["dbc", "--nodes", "1-25", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().err
    per_node = _cantools_decode(out, run_log)
    assert not [x for x in per_node if "Unknown" in x] and len(per_node) == n
    # the host's authenticators (bus.secoc) too: after NMT open_session, PLAN_BEGIN, PLAN_END
    assert sum(":: AUTH(" in x for x in per_node) == sum(
        f.arbitration_id >> FUNCTION_SHIFT == Fn.AUTH for f in read_log(run_log)) > 0
    # the same signals either way, and the per-node names say the node
    for a, b, f in zip(masked, per_node, read_log(run_log), strict=True):
        name_a, sig_a = re.search(r":: (\w+)\((.*)\)$", a).groups()
        name_b, sig_b = re.search(r":: (\w+)\((.*)\)$", b).groups()
        assert sig_a == sig_b
        node = f.arbitration_id & NODE_MASK
        indexed = node != 0 or name_a == "PLAN_CHUNK"  # PLAN_CHUNK_0 is chunk 0
        assert name_b == (f"{name_a}_{node}" if indexed else name_a)


def test_per_node_dbc_is_strict_and_decodes_as_our_codec():
    db = per_node_database(range(1, 41))
    text = db.as_dbc_string()
    again = cantools.database.load_string(text, database_format="dbc", strict=True)
    names = {m.name for m in again.messages}
    assert {"FOLD_DONE_1", "FOLD_DONE_40", "NMT", "NMT_40", "AUTH", "AUTH_40", "ESTOP",
            "PLAN_BEGIN", "PLAN_CHUNK_0", "PLAN_CHUNK_1"} <= names
    assert not {"ESTOP_1", "PLAN_END_3", "FOLD_DONE", "PLAN_CHUNK_2"} & names
    assert len(again.messages) == 9 * 40 + 5 * 41 + 3 + 2  # link, host (+all), node 0, chunks
    assert "--frame-id-mask 0x1FF00000" in text and "1..40" in text
    C = codec.default_codec()
    for name, node in (("FOLD_DONE", 7), ("NMT", 12), ("AUTH", 12), ("STATUS", 40),
                       ("ACK", 1)):
        spec = C.message(name)
        sig = {s.name: (s.lo + s.hi) // 2 if s.allowed is None else min(s.allowed)
               for s in spec.sigs}
        arb, data = C.encode(name, sig, node=node)
        d = again.decode_message(arb, data, decode_choices=False)
        ours = C.decode(arb, data).signals
        assert d.keys() == ours.keys() and all(d[k] == pytest.approx(ours[k]) for k in d)
    assert chunks_of([1]) == [] and chunks_of([2, 21, 22]) == [0, 1]


@pytest.mark.parametrize("text, err", [("0-5", "1..1048575"), ("5-3", "low to high"),
                                       ("a", "expected"), ("1-5000", "more than 4096"),
                                       ("1,,2", "empty")])
def test_bad_node_ranges(text, err, capsys):
    with pytest.raises(ValueError, match=err):
        parse_nodes(text)
    assert cli(["dbc", "--nodes", text]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("chainfold dbc: error: ")


def test_node_range_forms():
    assert parse_nodes("3") == [3] and parse_nodes("1..3,7,9-10") == [1, 2, 3, 7, 9, 10]


def test_header_matches_the_protocol():
    h = HEADER.read_text()
    consts = dict(re.findall(r"#define (CHAINFOLD_\w+) (0x[0-9A-Fa-f]+|\d+)u", h))
    assert int(consts["CHAINFOLD_FUNCTION_SHIFT"], 0) == FUNCTION_SHIFT
    assert int(consts["CHAINFOLD_NODE_MASK"], 0) == NODE_MASK
    assert int(consts["CHAINFOLD_FUNCTION_ID_MASK"], 0) == FUNCTION_ID_MASK
    assert int(consts["CHAINFOLD_TURNS_PER_CHUNK"], 0) == TURNS_PER_CHUNK
    assert int(consts["CHAINFOLD_MAX_NODE"], 0) == MAX_NODE


MAIN_C = r"""
#include <stdio.h>
#include <string.h>
#include "protocol.h"
#include "chainfold_id.h"

int main(int argc, char **argv)
{
    /* send: link 7's FOLD_DONE, as its firmware would */
    struct protocol_fold_done_t done;
    uint8_t buf[8];
    memset(&done, 0, sizeof(done));
    protocol_fold_done_init(&done);
    done.session = 3;
    done.latch = 2;
    done.angle = protocol_fold_done_angle_encode(60.0);
    done.turn = 1;
    int n = protocol_fold_done_pack(buf, &done, sizeof(buf));
    printf("tx %08X", (unsigned)CHAINFOLD_ID(PROTOCOL_FOLD_DONE_FRAME_ID, 7));
    for (int i = 0; i < n; i++) printf(" %02X", buf[i]);
    printf("\n");
    /* receive: the frame given on the command line (ID, then data bytes) */
    uint32_t id = (uint32_t)strtoul(argv[1], NULL, 16);
    uint8_t data[8];
    int len = argc - 2;
    for (int i = 0; i < len; i++) data[i] = (uint8_t)strtoul(argv[2 + i], NULL, 16);
    if (CHAINFOLD_FUNCTION_ID_OF(id) == PROTOCOL_STATUS_FRAME_ID) {
        struct protocol_status_t st;
        protocol_status_unpack(&st, data, (size_t)len);
        printf("rx STATUS node=%u state=%u turn=%d angle=%.2f chunk=%u\n",
               (unsigned)CHAINFOLD_NODE_OF(id), (unsigned)st.state, (int)st.turn,
               protocol_status_angle_decode(st.angle),
               (unsigned)chainfold_chunk_of_node(CHAINFOLD_NODE_OF(id)));
    }
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_generated_c_composes_node_ids_with_the_shipped_header(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cantools", "generate_c_source", codec.DBC_PATH,
                        "-o", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    (tmp_path / "main.c").write_text(MAIN_C.replace("<string.h>", "<string.h>\n#include "
                                                    "<stdlib.h>"))
    exe = tmp_path / "probe"
    c = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(tmp_path),
                        "-I", str(HEADER.parent), "-o", str(exe), str(tmp_path / "main.c"),
                        str(tmp_path / "protocol.c"), "-lm"],
                       capture_output=True, text=True, timeout=60)
    assert c.returncode == 0, c.stderr
    arb, data = codec.encode("STATUS", {"State": 8, "Angle": -120.0, "Turn": -2, "Latch": 2},
                             node=100_001)   # beyond 16 bits of node: the 20-bit layout
    out = subprocess.run([str(exe), f"{arb:X}", *[f"{b:02X}" for b in data]],
                         capture_output=True, text=True, check=True, timeout=30).stdout
    tx, rx = out.splitlines()
    want_arb, want_data = codec.encode("FOLD_DONE", {"Session": 3, "Latch": 2, "Angle": 60.0,
                                                    "Turn": 1}, node=7)
    assert tx == f"tx {want_arb:08X} " + " ".join(f"{b:02X}" for b in want_data)
    assert rx == "rx STATUS node=100001 state=8 turn=-2 angle=-120.00 chunk=4999"
    assert (want_arb >> FUNCTION_SHIFT) == Fn.FOLD_DONE

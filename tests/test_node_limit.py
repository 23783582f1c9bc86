"""The chain's length limit on one bus: node numbers fill the arbitration ID's 20-bit node field
(docs/protocol.md, "ID layout"), and a longer chain is refused in one line before anything
starts (docs/errors.md, "Size guards")."""
from __future__ import annotations

import json

import pytest

from bus import protocol
from bus.codec import EncodeError, decode, encode
from bus.protocol import Fn
from chainfold.boundary import InputError
from chainfold.cli import main as cli
from chainfold.sim.plans import strip_plan
from chainfold.size_guard import check_addressable


def test_the_last_node_is_addressable_and_the_next_is_refused():
    check_addressable(protocol.MAX_NODE, "plan p.json")  # 1,048,575 links: fits
    with pytest.raises(InputError) as e:
        check_addressable(protocol.MAX_NODE + 1, "plan p.json")
    assert str(e.value) == (
        "plan p.json: 1048576 links, but one CAN bus numbers at most 1,048,575 links (the "
        "20-bit node field of the arbitration ID, docs/protocol.md): give a larger "
        "-l/--link-length or a shorter chain")
    # every frame the last link sends or receives round-trips; the codec refuses node + 1
    for name, sig in (("FOLD_DONE", {}), ("STATUS", {}), ("ACK", {"Function": Fn.FOLD_CMD}),
                      ("FOLD_CMD", {}), ("NMT", {}), ("STATUS_REQ", {})):
        arb, data = encode(name, sig, node=protocol.MAX_NODE)
        assert decode(arb, data).node == protocol.MAX_NODE
        with pytest.raises(EncodeError):
            encode(name, sig, node=protocol.MAX_NODE + 1)
    arb, data = encode("CHAIN_REPORT", {"Kind": 1, "Count": protocol.MAX_NODE}, node=1)
    assert decode(arb, data).signals["Count"] == protocol.MAX_NODE
    arb, data = encode("ESTOP", {"Culprit": protocol.MAX_NODE})
    assert decode(arb, data).signals["Culprit"] == protocol.MAX_NODE


@pytest.mark.parametrize("argv", [
    ["host", "--plan", "{plan}", "-i", "virtual", "-c", "node-limit"],
    ["fleet", "--plan", "{plan}", "-i", "virtual", "-c", "node-limit"],
    ["run", "--plan", "{plan}", "-q"],
    ["run", "--plan", "{plan}", "--links", "40", "-q"],
])
def test_commands_refuse_a_chain_beyond_the_node_field(argv, tmp_path, monkeypatch, capsys):
    # a bus whose node field held 20 links: the 29-link plan (or a 40-link chain) is refused
    # with exit 2 and one line, before a bus is opened or a link built
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(strip_plan(7).to_json()))     # 29 links
    monkeypatch.setattr(protocol, "MAX_NODE", 20)
    rc = cli([a.format(plan=path) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    n = 40 if "--links" in argv else 29
    assert f"{n} links, but one CAN bus numbers at most 20 links" in err[0]

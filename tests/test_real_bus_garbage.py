"""Garbage on a python-can bus during a real fold: counted, never acted on, never a traceback.

``chainfold run --plan`` (fleet and host in one process) on python-can's virtual interface, real
time, a 3-link plan (about 3 s), while another python-can client sends what a foreign node or a
broken one would: 11-bit frames, remote frames, error frames, CAN FD frames, unknown function
codes, wrong lengths, frames of nodes the chain does not have. The simulated-bus and sans-IO
versions are tests/test_faults_fuzz.py's.
"""
from __future__ import annotations

import json
import math
import threading
import time

import can

from bus.protocol import Fn, make_id
from chainfold.cli import main

S3 = math.sqrt(3) / 2
CH = "real-bus-garbage"


def garbage() -> list[can.Message]:
    def ext(fn, node, data):
        return can.Message(arbitration_id=make_id(fn, node), data=data, is_extended_id=True)
    return [
        can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False),
        can.Message(arbitration_id=0x000, data=b"", is_extended_id=False),      # 11-bit ID 0
        can.Message(arbitration_id=make_id(Fn.FOLD_DONE, 2), is_remote_frame=True,
                    dlc=8, is_extended_id=True),                               # remote
        can.Message(arbitration_id=0x20000080, is_error_frame=True, data=bytes(8)),
        can.Message(arbitration_id=0x1FFF0001, data=bytes(8), is_extended_id=True),  # fn 511
        can.Message(arbitration_id=0x1ABC0000, data=b"\xff" * 3, is_extended_id=True),
        ext(Fn.FOLD_DONE, 500, b"\x01"),                  # a node the chain has not, too short
        ext(Fn.STATUS, 400, bytes(7)),                    # a node the chain has not
        ext(Fn.HEARTBEAT, 65535, b"\x08" * 7),
        can.Message(arbitration_id=make_id(Fn.BOOTUP, 300), data=bytes(12),
                    is_extended_id=True, is_fd=True),      # CAN FD, 12 bytes
    ]


def test_a_fold_on_python_can_with_garbage_on_the_bus(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plan = tmp_path / "tri.json"
    plan.write_text(json.dumps({"link_length": 1,
                                "vertices": [[0, 0], [1, 0], [0.5, S3], [0, 0]]}))
    stop = threading.Event()
    sent = [0]

    def spam():
        with can.Bus(interface="virtual", channel=CH, receive_own_messages=False) as b:
            while not stop.is_set():
                for m in garbage():
                    b.send(m)
                    sent[0] += 1
                time.sleep(0.02)
    t = threading.Thread(target=spam, daemon=True)
    t.start()
    try:
        rc = main(["run", "--plan", str(plan), "-i", "virtual", "-c", CH, "-q",
                   "--report", "r.json"])
    finally:
        stop.set()
        t.join(5)
    r = json.loads((tmp_path / "r.json").read_text())
    assert sent[0] > 100
    assert rc == 0 and r["ok"] and r["outcome"] == "folded", r["reason"]
    assert r["faults"]["link_faults"] == 0 and r["link_faults"] == []
    assert r["faults"]["bad_frames"] > 0                 # the host counted what it decoded
    c = r["host"]["counters"]
    assert c.get("forged_host_frames", 0) == 0
    # each kind reached the host and was counted: not data frames (11-bit, remote, error),
    # unknown function codes, wrong lengths (FD's 12 bytes too), a node the chain has not
    assert min(c["not_data"], c["bad_unknown_id"], c["bad_length"],
               c["unsolicited_status"]) > 0, c

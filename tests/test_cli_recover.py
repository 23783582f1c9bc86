"""``chainfold host --recover`` end to end: a fleet of 4 links on python-can's virtual bus, a
rogue on the same bus, the command itself (``chainfold.cli.main``) in a thread.

Real time, a few seconds (the recovery waits for the next second of the wall clock for its
epoch): the one test that the command, the key, the epoch and the log work on a python-can
interface; the cases are tests/test_host_recover.py's, in virtual time.
"""
from __future__ import annotations

import argparse
import asyncio
import json

from bus.codec import default_codec
from bus.frame import Frame
from bus.logs import read_log
from bus.pcan import PcanBus
from bus.protocol import Fn, NmtCommand, State, function_of
from chainfold import cmd_fleet
from chainfold.cli import main

C = default_codec()
CH = "cli-recover-test"


def fleet_args(tmp_path):
    p = argparse.ArgumentParser()
    cmd_fleet.add_parser(p.add_subparsers())
    return p.parse_args(["fleet", "--links", "4", "--duration", "30", "--quiet",
                         "-i", "virtual", "-c", CH])


async def states(port, heard) -> dict:
    """Every link's state, asked by STATUS_REQ."""
    heard.clear()
    port.send(Frame(*C.encode("STATUS_REQ", dict(Seq=99, Session=0), 0)))
    await asyncio.sleep(0.3)
    return {d.node: State(d.signals["State"]).name for d in heard if d.name == "STATUS"}


def test_host_recover_lifts_a_stop_that_forgeries_and_replays_cannot(tmp_path, monkeypatch):
    monkeypatch.delenv("CHAINFOLD_KEY_FILE", raising=False)
    report, log = tmp_path / "recover.json", tmp_path / "recover.log"

    def recover(*extra):
        return main(["host", "--recover", "-i", "virtual", "-c", CH, "--links", "4", "-q",
                     "--report", str(report), *extra])

    async def run():
        loop = asyncio.get_running_loop()
        fbus = PcanBus(interface="virtual", channel=CH)
        rbus = PcanBus(interface="virtual", channel=CH)
        heard = []
        rogue = rbus.attach("rogue", callback=lambda f: heard.append(
            C.decode(f.arbitration_id, bytes(f.data))))
        try:
            fleet = asyncio.create_task(cmd_fleet.run_fleet(fleet_args(tmp_path), fbus))
            await asyncio.sleep(0.3)                    # the chain numbers itself
            assert await states(rogue, heard) == {k: "idle" for k in (1, 2, 3, 4)}
            rogue.send(Frame(*C.encode("ESTOP", dict(Reason=0, Session=0, Culprit=0), 0)))
            await asyncio.sleep(0.1)
            for node in (0, 2):                         # forged recoveries
                for cmd in (NmtCommand.clear_fault, NmtCommand.reset):
                    rogue.send(Frame(*C.encode("NMT", dict(Command=int(cmd), Session=0,
                                                           Param=0, Param2=0), node)))
            assert await states(rogue, heard) == {k: "estopped" for k in (1, 2, 3, 4)}
            rc = await loop.run_in_executor(None, recover, "--log", str(log))
            r = json.loads(report.read_text())
            assert rc == 0 and r["outcome"] == "recovered", r
            assert r["before"] == {"estopped": 4} and r["recovered"] == [1, 2, 3, 4]
            assert r["key"] == "demo" and r["forged_host_frames"] == 0
            assert await states(rogue, heard) == {k: "idle" for k in (1, 2, 3, 4)}
            # stopped again; the recovery's own frames, replayed off its log: refused
            rogue.send(Frame(*C.encode("ESTOP", dict(Reason=0, Session=0, Culprit=0), 0)))
            await asyncio.sleep(0.1)
            replay = [f for f in read_log(str(log)) if function_of(f.arbitration_id) in
                      (Fn.NMT, Fn.AUTH)]
            assert len(replay) == 4                     # open_session, clear_fault, 2 AUTH
            for f in replay:
                rogue.send(Frame(f.arbitration_id, bytes(f.data)))
            assert await states(rogue, heard) == {k: "estopped" for k in (1, 2, 3, 4)}
            fleet.cancel()
        finally:
            fbus.close()
            rbus.close()
    asyncio.run(run())

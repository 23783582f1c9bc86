"""A bus that fails: transient send errors retried, fatal errors end the run naming the cause,
reconnection, the controller's error states; and the README's three processes over
python-can-remote with the server killed mid-fold."""
import asyncio
import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import can
import pytest

from bus.clock import run_virtual
from bus.errors import (
    CAN_ERR_BUSOFF,
    CAN_ERR_CRTL,
    CAN_ERR_CRTL_RX_PASSIVE,
    CAN_ERR_RESTARTED,
    controller_state,
    error_data,
    is_transient,
)
from bus.frame import Frame
from bus.interface import Bus, BusLost
from bus.pcan import PcanBus
from bus.protocol import Fn, make_id
from bus.simbus import SimBus
from chainfold.sim.plans import strip_plan
from host_planner.host import Expectation, HostConfig, HostCore, HostShell
from host_planner.host.core import BusLost as LostEvent
from host_planner.host.core import ControllerState, Finished, SendFrame, SetTimer, Start, TimerFired

ROOT = Path(__file__).resolve().parents[1]


class FlakyBus(can.BusABC):
    """A python-can bus whose send raises the scripted errors in turn (None: succeed) and whose
    recv raises ``recv_error`` once set. No file descriptor: PcanBus polls it."""

    def __init__(self, send_errors=(), recv_error=None):
        self.script = list(send_errors)
        self.recv_error = recv_error
        self.sent: list[can.Message] = []
        self.recv_calls = 0
        self.channel_info = "flaky"
        super().__init__(channel="flaky")

    def send(self, msg, timeout=None):
        e = self.script.pop(0) if self.script else None
        if e is not None:
            raise e
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        self.recv_calls += 1
        if self.recv_error is not None:
            raise self.recv_error
        return None, False

    def fileno(self):
        raise NotImplementedError


def _frames(n):
    return [Frame(make_id(Fn.STATUS_REQ, k), bytes([1, k])) for k in range(1, n + 1)]


def test_transient_and_fatal_errors_are_told_apart():
    assert is_transient(can.CanOperationError("Transmit buffer full"))
    assert is_transient(can.CanOperationError("Failed to transmit: No buffer space available",
                                              errno.ENOBUFS))
    assert is_transient(OSError(errno.EAGAIN, "again"))
    assert is_transient(can.CanTimeoutError("send timed out"))
    assert not is_transient(can.CanOperationError("Failed to transmit: Network is down",
                                                  errno.ENETDOWN))
    assert not is_transient(OSError(errno.EBADF, "bad file descriptor"))
    assert not is_transient(ConnectionResetError(errno.ECONNRESET, "reset"))
    assert not is_transient(RuntimeError("WebsocketClosed"))


def test_a_full_transmit_buffer_is_retried_in_order():
    full = can.CanOperationError("Transmit buffer full")

    async def main():
        raw = FlakyBus([None, full, full, full])  # the 2nd frame meets a full buffer 3 times
        bus = PcanBus(raw, retry_interval=0.001)
        port = bus.attach("a")
        lost = []
        bus.add_loss_listener(lost.append)
        for f in _frames(5):
            port.send(f)
        await bus.wait_idle()
        bus.close()
        return raw, bus, lost

    raw, bus, lost = run_virtual(main())
    assert [m.arbitration_id for m in raw.sent] == [f.arbitration_id for f in _frames(5)]
    assert bus.tx_retries == 3 and bus.stats.tx_dropped == 0 and bus.tx_frames == 5
    assert bus.lost is None and lost == []


def test_a_buffer_full_for_too_long_drops_the_frame_and_goes_on():
    full = can.CanOperationError("Transmit buffer full")

    async def main():
        raw = FlakyBus([full] * 10_000)
        bus = PcanBus(raw, retry_interval=0.01, send_retry_s=0.1)
        port = bus.attach("a")
        port.send(_frames(1)[0])
        await bus.wait_idle()
        raw.script.clear()
        port.send(_frames(2)[1])
        await bus.wait_idle()
        return raw, bus

    raw, bus = run_virtual(main())
    assert bus.stats.tx_dropped == 1 and bus.lost is None
    assert [m.arbitration_id for m in raw.sent] == [_frames(2)[1].arbitration_id]


def test_a_fatal_send_error_loses_the_bus_once():
    down = can.CanOperationError("Failed to transmit: Network is down", errno.ENETDOWN)

    async def main():
        raw = FlakyBus([down])
        bus = PcanBus(raw)
        port = bus.attach("a")
        told = []
        bus.add_loss_listener(told.append)
        with pytest.raises(can.CanOperationError):
            await port.transmit(_frames(1)[0])
        for f in _frames(3):
            port.send(f)  # after the loss: dropped, never raised
        with pytest.raises(BusLost):
            await port.transmit(_frames(1)[0])
        late = []
        bus.add_loss_listener(late.append)  # added after the loss: told at once
        polls = raw.recv_calls
        await asyncio.sleep(0.1)
        bus.close()
        return raw, bus, told, late, polls

    raw, bus, told, late, polls = run_virtual(main())
    assert len(told) == 1 and late == told and isinstance(told[0], BusLost)
    assert str(told[0]) == ("CAN bus lost: send failed on flaky: Failed to transmit: Network is "
                            "down [Error Code 100]")
    assert raw.sent == [] and bus.stats.tx_dropped == 5
    assert raw.recv_calls == polls  # the reader stopped with the loss


def test_a_failing_receive_stops_the_reader_at_once():
    async def main():
        raw = FlakyBus()
        bus = PcanBus(raw, poll_interval=0.001)
        bus.attach("a")
        told = []
        bus.add_loss_listener(told.append)
        await asyncio.sleep(0.01)
        raw.recv_error = ConnectionResetError(errno.ECONNRESET, "Connection reset by peer")
        await asyncio.sleep(0.01)
        calls = raw.recv_calls
        await asyncio.sleep(1.0)
        return raw, bus, told, calls

    raw, bus, told, calls = run_virtual(main())
    assert len(told) == 1 and raw.recv_calls == calls  # one failing call, then no more polling
    assert "receive failed on flaky" in str(bus.lost) and "Connection reset by peer" in \
        str(bus.lost)


def test_reconnect_reopens_the_interface_within_its_time():
    async def main(ok_after):
        opened = []

        def reopen():
            opened.append(1)
            if len(opened) < ok_after:
                raise can.CanInitializationError("no such device")
            return FlakyBus()

        raw = FlakyBus(recv_error=OSError(errno.ENETDOWN, "Network is down"))
        bus = PcanBus(raw, reconnect=2.0, reconnect_interval=0.5, reopen=reopen)
        port = bus.attach("a")
        await asyncio.sleep(0.01)
        assert bus.down is not None and bus.lost is None
        port.send(_frames(1)[0])  # while down: dropped, counted
        await asyncio.sleep(3.0)
        if bus.lost is None:
            port.send(_frames(2)[1])
        return bus, len(opened)

    bus, opened = run_virtual(main(ok_after=3))  # fails twice, opens at the third try
    assert bus.lost is None and bus.reconnects == 1 and opened == 3
    assert bus.stats.tx_dropped == 1 and [m.arbitration_id for m in bus.can_bus.sent] == \
        [_frames(2)[1].arbitration_id]
    bus, opened = run_virtual(main(ok_after=99))  # never: lost when the 2 s are up
    assert bus.lost is not None and bus.reconnects == 0 and opened == 4
    assert "no reconnection within 2 s" in str(bus.lost) and "no such device" in str(bus.lost)


def test_both_buses_are_the_declared_bus():
    assert isinstance(SimBus(), Bus)
    raw = FlakyBus()
    assert isinstance(PcanBus(raw), Bus)


# -- the host core: bus loss and its controller's states (sans-IO) ------------------------------
def _core():
    return HostCore(Expectation.from_plan(strip_plan(2)), HostConfig(bus_off_grace_s=2.0))


def test_host_core_ends_at_once_when_the_bus_is_lost():
    core = _core()
    core.handle(Start(0.0))
    out = core.handle(LostEvent(1.0, "CAN bus lost: receive failed on can0: Network is down"))
    fin = [a for a in out if type(a) is Finished]
    assert len(fin) == 1 and not any(type(a) is SendFrame for a in out)  # no ESTOP can go out
    oc = fin[0].outcome
    assert (oc.ok, oc.outcome, oc.cause) == (False, "halted", "bus_lost")
    assert oc.reason == "CAN bus lost: receive failed on can0: Network is down"
    assert core.handle(LostEvent(1.5, "again")) == []


def test_host_core_halts_on_a_lasting_bus_off_and_counts_states():
    core = _core()
    core.handle(Start(0.0))
    core.handle(ControllerState(0.5, "error_passive"))
    out = core.handle(ControllerState(1.0, "bus_off"))
    assert SetTimer("bus_off", 3.0) in out
    core.handle(ControllerState(2.0, "error_active"))  # recovered in time: no halt
    assert core.handle(TimerFired(3.0, "bus_off")) == []
    core.handle(ControllerState(4.0, "bus_off"))
    out = core.handle(TimerFired(6.0, "bus_off"))
    assert any(type(a) is SendFrame for a in out) and core._pending_outcome is not None
    assert core._pending_outcome.cause == "bus_off"
    assert "did not recover within 2 s" in core._pending_outcome.reason
    assert core.counters["controller_bus_off"] == 2
    assert core.counters["controller_error_passive"] == 1


def test_error_frames_give_the_controller_state():
    assert controller_state(CAN_ERR_CRTL, error_data(controller=CAN_ERR_CRTL_RX_PASSIVE)) == \
        "error_passive"
    assert controller_state(CAN_ERR_BUSOFF, bytes(8)) == "bus_off"
    assert controller_state(CAN_ERR_RESTARTED, bytes(8)) == "error_active"
    assert controller_state(0x08, error_data(prot_location=0x08)) is None


async def test_controller_states_reported_by_the_interface_reach_the_host():
    """Error frames as a SocketCAN controller reports its state, through python-can's virtual
    interface: counted by the bus, told to the host core, named in its halt."""
    chan = f"loss-{os.getpid()}"
    bus = PcanBus(interface="virtual", channel=chan, receive_own_messages=False)
    ctrl = can.Bus(interface="virtual", channel=chan)
    core = _core()
    shell = HostShell(core, bus)
    shell.attach()
    try:
        ctrl.send(can.Message(arbitration_id=CAN_ERR_CRTL, is_error_frame=True,
                              data=error_data(controller=CAN_ERR_CRTL_RX_PASSIVE)))
        for _ in range(50):
            await asyncio.sleep(0.01)
            if bus.controller_state != "error_active":
                break
        assert bus.controller_state == "error_passive"
        assert core.controller_state == "error_passive"
        assert core.counters["controller_error_passive"] == 1
        assert bus.controller_states == {"error_passive": 1}
    finally:
        shell.close()
        bus.close()
        ctrl.shutdown()


def test_host_on_a_simulated_bus_that_is_lost_ends_with_the_cause():
    async def main():
        bus = SimBus()
        core = _core()
        shell = HostShell(core, bus)
        loop = asyncio.get_running_loop()
        loop.call_later(0.3, bus.lose, "simulated interface failure")
        return await shell.run(60.0), bus

    oc, bus = run_virtual(main())
    assert oc.cause == "bus_lost" and oc.reason == "CAN bus lost: simulated interface failure"
    assert bus.lost is not None


# -- the README's three processes: the python-can-remote server killed mid-fold ----------------
def _cmd(*args):
    return [sys.executable, "-m", "chainfold.cli", *args]


@pytest.mark.slow
def test_killing_the_remote_server_mid_fold_ends_both_processes(tmp_path):
    pytest.importorskip("can_remote")
    from bus.remote import RemoteServer
    plan = strip_plan(2)  # 9 links, ~8 s of folding
    plan_path = tmp_path / "plan.json"
    plan.save(plan_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    key = tmp_path / "site.key"   # a provisioned key: no demo key warning on stderr
    key.write_text(os.urandom(16).hex())
    with RemoteServer() as srv:
        bus = ["-i", "remote", "-c", srv.url, "--key-file", str(key)]
        fleet = subprocess.Popen(
            _cmd("fleet", "--plan", str(plan_path), "--exit-when-done", "--report",
                 str(tmp_path / "fleet.json"), *bus),
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        host = None
        try:
            assert fleet.stdout.readline().startswith("fleet:")
            host = subprocess.Popen(
                _cmd("host", "--plan", str(plan_path), "--report", str(tmp_path / "host.json"),
                     "--timeout", "50", *bus),
                cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            while True:  # mid-fold: two links have folded
                line = fleet.stdout.readline()
                assert line, "the fleet ended before the fold did"
                if "folded 2/9" in line:
                    break
            srv.kill()
            # both end by themselves (the timeouts only guard against a hang)
            _, f_err = fleet.communicate(timeout=20)
            _, h_err = host.communicate(timeout=20)
        finally:
            for p in (fleet, host):
                if p is not None and p.poll() is None:
                    p.kill()
                    p.wait()
    for name, p, err in (("fleet", fleet, f_err), ("host", host, h_err)):
        assert p.returncode == 4, (name, p.returncode, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, (name, err)  # one line, no traceback
        assert lines[0].startswith(f"chainfold {name}: CAN bus lost: receive failed on ")
        assert "Socket closed unexpectedly" in lines[0]
    rep = json.loads((tmp_path / "host.json").read_text())
    assert rep["outcome"] == "halted" and not rep["ok"] and rep["links"] == 9
    assert rep["reason"].startswith("CAN bus lost: ") and rep["bus_lost"] == rep["reason"]
    assert 2 <= rep["folded"] < 9 and len(rep["reported"]["angles_deg"]) == rep["folded"]
    assert rep["bitrate"] == 1_000_000 and rep["bitrate_source"] == "default"
    fr = json.loads((tmp_path / "fleet.json").read_text())
    assert fr["bus_lost"].startswith("CAN bus lost: ") and fr["structure"]["laid"] >= 3

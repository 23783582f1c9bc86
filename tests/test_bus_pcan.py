"""python-can adapter: virtual (poll pump), remote (fd reader, separate server process), config."""
import argparse
import asyncio
import itertools
import threading

import pytest

from bus.clock import run_virtual
from bus.codec import decode_frame
from bus.frame import Frame
from bus.pcan import PcanBus, RemoteServer, add_bus_arguments, from_namespace, resolved_config
from bus.protocol import Fn, make_id

FULL = 0x1FFFFFFF
_chan = itertools.count()


def _channel():
    return f"cf-test-{next(_chan)}"


async def _exchange(a: PcanBus, b: PcanBus, n: int = 20):
    tx = a.attach("tx")
    local = a.attach("local", filters=[(make_id(Fn.FOLD_DONE, 3), FULL)])
    rx = b.attach("rx")
    only3 = b.attach("only3", filters=[(make_id(Fn.FOLD_DONE, 3), FULL)])
    sent = [Frame(make_id(Fn.FOLD_DONE, i % 5), bytes([i, 0, 0, 0, 0])) for i in range(n)]
    for f in sent:
        tx.send(f)
    got = []
    while len(got) < n:
        f = await rx.recv(timeout=5)
        assert f is not None, f"timed out after {len(got)} frames"
        got.append(f)
    await asyncio.sleep(0.01)
    threes = []
    while only3.pending():
        threes.append(only3.recv_nowait())
    locals_ = []
    while local.pending():
        locals_.append(local.recv_nowait())
    return sent, got, threes, locals_


def _check(sent, got, threes, locals_):
    assert [f.key() for f in got] == [f.key() for f in sent]
    want3 = [f.key() for f in sent if f.arbitration_id == make_id(Fn.FOLD_DONE, 3)]
    assert [f.key() for f in threes] == want3
    assert [f.key() for f in locals_] == want3  # same-process ports hear each other too


async def test_virtual_interface_real_loop():
    ch = _channel()
    with PcanBus(interface="virtual", channel=ch) as a, \
            PcanBus(interface="virtual", channel=ch) as b:
        res = await _exchange(a, b)
        assert a.mode == "poll" and b.mode == "poll"
        _check(*res)
        assert a.tx_frames == 20 and b.rx_frames == 20
        assert b.stats.frames == 20 and b.stats.bits > 20 * 67


def test_virtual_interface_on_virtual_clock_is_deterministic():
    def run():
        async def main():
            ch = _channel()
            with PcanBus(interface="virtual", channel=ch) as a, \
                    PcanBus(interface="virtual", channel=ch) as b:
                sent, got, threes, locals_ = await _exchange(a, b, 50)
                _check(sent, got, threes, locals_)
                return [round(f.timestamp, 9) for f in got]
        return run_virtual(main())
    assert run() == run()


def test_config_from_env_and_file(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("CAN_INTERFACE", raising=False)
    monkeypatch.delenv("CAN_CHANNEL", raising=False)
    monkeypatch.delenv("CAN_BITRATE", raising=False)
    (tmp_path / ".canrc").write_text("[default]\ninterface = virtual\nchannel = filechan\n"
                                     "bitrate = 250000\n")
    cfg = resolved_config()
    assert cfg["interface"] == "virtual" and cfg["channel"] == "filechan"
    assert cfg["bitrate"] == 250000
    monkeypatch.setenv("CAN_CHANNEL", "envchan")
    assert resolved_config()["channel"] == "envchan"
    assert resolved_config(channel="argchan")["channel"] == "argchan"
    pb = PcanBus()  # opens through can.Bus() with the file + env configuration
    try:
        assert pb.can_bus.channel_info.endswith("envchan") or "envchan" in str(pb.can_bus.channel)
    finally:
        pb.close()


async def test_argparse_the_python_can_way():
    p = argparse.ArgumentParser()
    add_bus_arguments(p)
    ch = _channel()
    ns = p.parse_args(["-i", "virtual", "-c", ch, "-b", "500000"])
    with from_namespace(ns) as a, PcanBus(interface="virtual", channel=ch) as b:
        assert a.bitrate == 500000
        _check(*(await _exchange(a, b, 5)))


@pytest.fixture(scope="module")
def remote_server():
    with RemoteServer() as srv:
        yield srv


async def test_remote_two_clients_multi_process(remote_server):
    url = remote_server.url
    threads = threading.active_count()
    with PcanBus(interface="remote", channel=url) as a, \
            PcanBus(interface="remote", channel=url) as b:
        sent, got, threes, locals_ = await _exchange(a, b, 30)
        assert a.mode == "fd" and b.mode == "fd"  # add_reader on the websocket, no thread
        _check(sent, got, threes, locals_)
        # and back the other way
        back = b.attach("back")
        ra = a.attach("ra")
        back.send(Frame(make_id(Fn.ACK, 9), bytes(7)))
        f = await ra.recv(timeout=5)
        assert f is not None and f.arbitration_id == make_id(Fn.ACK, 9)
        assert threading.active_count() == threads  # no reader threads


async def test_open_bus_same_api_on_both():
    import bus as busmod
    from bus.simbus import SimBus
    for b in (busmod.open_bus("sim", seed=1), busmod.open_bus("virtual", channel=_channel())):
        with b:
            seen = []
            b.add_tap(seen.append)
            p1 = b.attach("p1", filters=[(make_id(Fn.ACK, 1), FULL)], callback=None)
            p2 = b.attach("p2")
            p2.send_msg("ACK", {"Function": "FOLD_CMD", "Seq": 4}, node=1)
            f = await p1.recv(timeout=1)
            d = decode_frame(f)
            assert d.signals["Seq"] == 4 and d.signals["Function"] == Fn.FOLD_CMD
            assert len(seen) == 1 and b.stats.frames == 1
        assert isinstance(b, SimBus) or b.closed

"""A rogue node on the simulated bus, against the host alone (docs/host.md, "What the host trusts").

The rogue forges or replays the frames that move or unlatch a folded chain behind the host's
back (NMT release_latch, PROBE_CMD to a folded link) and the link reports the host acts on
(FOLD_DONE, PROBE_RESULT), offline and online, with the host's halt on foreign host frames on
and off. Whatever it does, the host never says ``folded`` on a world that is unlatched or
collided: it halts, names what happened, and every link holds still. The links refuse the
forged commands themselves (they wait for an AUTH frame that never comes: bus.secoc,
tests/test_faults_security.py), so with the host's check off a forged command changes nothing:
the host asks every link its state once more and says ``folded`` on a world that is as
planned. The host's halts on links that did obey (an ACK of an NMT, a PROBE_RESULT of a probe
it never sent) are driven by hand in tests/test_host_core.py and test_host_online_core.py.
"""
from __future__ import annotations

import pytest
from shapely.geometry import box

from bus.codec import default_codec
from bus.protocol import FLAG_PROBE_AIM, FLAG_PROBE_RETURN, FUNCTION_SHIFT, Fn, NmtCommand, node_of
from chainfold.sim import simulate
from chainfold.sim.online import run_online
from chainfold.sim.plans import strip_plan
from host_planner.host import HostConfig, OnlineHostConfig

C = default_codec()
PLAN = strip_plan(4)               # 17 links; links 3, 5, 7, ... latch
FIELD = box(0, 0, 3.1, 2.3)        # online at l = 0.8: 71 links, 48 probes


def fn_of(frame) -> int:
    return frame.arbitration_id >> FUNCTION_SHIFT


class Rogue:
    """A port on the bus that acts once, when ``when(frame)`` first holds for a frame on the
    wire: ``act(frame, ctx)`` returns the frames to send ``delay`` seconds later."""

    def __init__(self, when, act, delay=0.0):
        self.when, self.act, self.delay = when, act, delay
        self.sent = []

    def __call__(self, ctx):
        port = ctx.bus.attach("rogue")

        def tap(frame):
            if self.sent or not self.when(frame):
                return
            out = self.act(frame, ctx)
            self.sent.extend(out)
            ctx.loop.call_later(self.delay, lambda: [port.send(f) for f in out])
        ctx.bus.add_tap(tap)


def after_fold_done(k, delay, *frames):
    """Send ``frames`` (name, node, signals) ``delay`` s after link k's FOLD_DONE."""
    return Rogue(lambda f: fn_of(f) == Fn.FOLD_DONE and node_of(f.arbitration_id) == k,
                 lambda f, ctx: [C.encode(n, s, k2) for n, k2, s in frames], delay)


def release(node=0):
    return ("NMT", node, dict(Command=int(NmtCommand.release_latch), Session=0, Param=0,
                              Param2=0))


def probe(node, flags, turn=2, **aim):
    return ("PROBE_CMD", node, dict(Session=1, Flags=flags, Seq=99, Turn=turn, Aim=0.0,
                                    Station=0.0) | aim)


def mimic_fold_done(k, online):
    """A forger that knows what the host expects: as soon as link k starts (its predecessor's
    FOLD_DONE offline, its FOLD_CMD online), it claims k is done, with the expected angle and
    latch and the command's seq."""
    def when(f):
        if online:
            return fn_of(f) == Fn.FOLD_CMD and node_of(f.arbitration_id) == k
        return fn_of(f) == Fn.FOLD_DONE and node_of(f.arbitration_id) == k - 1

    def act(f, ctx):
        if online:
            d = C.decode(f.arbitration_id, f.data)
            seq, turn, latched = d.signals["Seq"], d.signals["Turn"], ctx.host._fold[2]
        else:
            seq, turn, latched = 0, ctx.expect.node_turn(k), ctx.expect.contacts[k - 1]
        return [C.encode("FOLD_DONE", dict(Session=1, Latch=2 if latched else 0,
                                           Contact=int(latched), Boundary=0,
                                           Angle=60.0 * turn, Turn=turn, Seq=seq), k)]
    return Rogue(when, act, 0.0005)


def replay(fn, k, delay):
    """Record link k's (None: any link's) first ``fn`` frame, send it again ``delay`` s
    later."""
    return Rogue(lambda f: fn_of(f) == fn and k in (None, node_of(f.arbitration_id)),
                 lambda f, ctx: [f.copy(timestamp=0.0)], delay)


def mimic_probe_result(inside):
    """Answer the first probe command before the link does, with ``inside``."""
    def act(f, ctx):
        d = C.decode(f.arbitration_id, f.data)
        return [C.encode("PROBE_RESULT", dict(Session=1, Outcome=0, Contact=0,
                                              Boundary=int(inside), Angle=d.signals["Aim"],
                                              Turn=d.signals["Turn"], Seq=d.signals["Seq"]),
                         d.node)]
    return Rogue(lambda f: fn_of(f) == Fn.PROBE_CMD, act, 0.0005)



class Refused(str):
    """With the host's check off: the links refused the forged command (nothing moved), the
    host confirmed every link by STATUS and says ``folded``, naming the frame it heard."""


# attack: (the rogue, what the halt names with the host's check on, with it off)
ATTACKS = {
    "release_latch": (lambda: after_fold_done(7, 0.1, release()),
                      ["NMT release_latch (broadcast)",
                       Refused("NMT release_latch (broadcast) (session 0)")]),
    "release_latch_to_link_3": (lambda: after_fold_done(7, 0.1, release(3)),
                                ["NMT release_latch to link 3",
                                 Refused("NMT release_latch to link 3 (session 0)")]),
    "probe_cmd_to_folded_link": (lambda: after_fold_done(7, 0.1, probe(4, FLAG_PROBE_RETURN)),
                                 ["PROBE_CMD to link 4", Refused("PROBE_CMD to link 4 (")]),
    "aim_probe_to_folded_link": (lambda: after_fold_done(7, 0.1, probe(
        6, FLAG_PROBE_AIM, Aim=150.0, Station=0.5)),
        ["PROBE_CMD to link 6", Refused("PROBE_CMD to link 6 (Session=1, Flags=2")]),
    "forged_fold_done": (mimic_fold_done, ["link 9: another node sends FOLD_DONE frames with "
                                           "its ID"] * 2),
    "replayed_fold_done": (lambda: replay(Fn.FOLD_DONE, 4, 0.5),
                           ["link 4: another node sends FOLD_DONE frames with its ID"] * 2),
}
ONLINE_ONLY = {
    "forged_probe_result": (lambda: mimic_probe_result(False),
                            ["PROBE_RESULT frames with its ID"] * 2),
    "replayed_probe_result": (lambda: replay(Fn.PROBE_RESULT, None, 0.0),
                              ["PROBE_RESULT frames with its ID"] * 2),
}


def _check(r, named):
    assert r["faults"]["moving_at_end"] == 0          # every link holds still
    assert named in r["reason"], r["reason"]
    if isinstance(named, Refused):
        assert r["ok"] and r["outcome"] == "folded" and r["world_ok"], r["reason"]
        assert "confirmed by STATUS" in r["reason"] and r["frames_by_message"]["STATUS_REQ"] >= 1
        assert r["faults"]["link_auth"]["waiting"] >= 1  # held without its AUTH, never acted on
        return
    assert r["outcome"] == "halted" and not r["ok"], r["reason"]


@pytest.mark.parametrize("halt_on_foreign", [True, False], ids=["check_on", "check_off"])
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_offline_host_never_folds_behind_a_rogue(attack, halt_on_foreign):
    make, named = ATTACKS[attack]
    rogue = make(9, False) if make is mimic_fold_done else make()
    r = simulate(PLAN, config=HostConfig(halt_on_foreign_host_frames=halt_on_foreign),
                 setup=rogue)
    _check(r, named[0 if halt_on_foreign else 1])


@pytest.mark.parametrize("halt_on_foreign", [True, False], ids=["check_on", "check_off"])
@pytest.mark.parametrize("attack", sorted(ATTACKS | ONLINE_ONLY))
def test_online_host_never_folds_behind_a_rogue(attack, halt_on_foreign):
    make, named = (ATTACKS | ONLINE_ONLY)[attack]
    rogue = make(9, True) if make is mimic_fold_done else make()
    r = run_online(FIELD, 0.8, links=120, offline=False, setup=rogue,
                   config=OnlineHostConfig(halt_on_foreign_host_frames=halt_on_foreign))
    _check(r, named[0 if halt_on_foreign else 1])


def test_without_a_rogue_both_hosts_fold_and_never_sweep():
    # the checks cost nothing on a clean bus: no STATUS round, the same frames as before
    r = simulate(PLAN, config=HostConfig(halt_on_foreign_host_frames=False))
    assert r["ok"] and r["faults"]["status_requests"] == 0
    assert "verify_sweeps" not in r["host"]["counters"]
    o = run_online(FIELD, 0.8, links=120, offline=False,
                   config=OnlineHostConfig(halt_on_foreign_host_frames=False))
    assert o["ok"] and o["faults"]["forged_host_frames"] == 0
    assert "STATUS_REQ" not in o["frames_by_message"]


def test_a_foreign_frame_that_changes_nothing_costs_one_status_round():
    # with the check off, a harmless foreign frame (a repeated NMT start) taints the fold:
    # every link's state is asked once more (one broadcast STATUS_REQ, 17 STATUS), then folded
    start = ("NMT", 0, dict(Command=int(NmtCommand.start), Session=1, Param=0, Param2=0))
    r = simulate(PLAN, config=HostConfig(halt_on_foreign_host_frames=False),
                 setup=after_fold_done(7, 0.1, start))
    assert r["ok"] and r["outcome"] == "folded", r["reason"]
    assert "confirmed by STATUS" in r["reason"] and "NMT start (broadcast)" in r["reason"]
    assert r["host"]["counters"]["verify_sweeps"] == 1
    assert r["frames_by_message"]["STATUS_REQ"] == 1 and r["frames_by_message"]["STATUS"] == 17

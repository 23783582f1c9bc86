"""Station probes: the firmware's PROBE_CMD extended with ``Flags.aim`` (used by online folding).

The free link swings to ``Aim`` relative to its predecessor, reads its boundary sensor strip at
``Station`` (link lengths from the hinge) and swings back; docs/online.md has the sensor model.
"""
from __future__ import annotations

from bus.protocol import FLAG_PROBE_AIM, AckReason, Fn, ProbeOutcome

from .events import SendFrame, SetTimer
from .firmware import ACTIVE, PLAN_STATES, Firmware
from .hardware import ActuatorParams, move_time

__all__ = ["StationProbeFirmware"]



class StationProbeFirmware(Firmware):
    """Firmware + PROBE_CMD ``Flags.aim``: read the boundary sensor strip at a station.

    The free link (not latched, not folded into the lattice plane yet: it still hangs from the
    spool feed above the folded layer) swings to ``Aim`` relative to its predecessor, the strip
    is read at ``Station`` (link lengths from the hinge), and the link swings back: the answer
    comes after the two swings (trapezoid profile of the actuator) and the settle time. The
    joint is back where it was, so the world does not move. Repeats of a seq are answered
    idempotently like every direct command.
    """

    def __init__(self, config=None, *, sensor=None, actuator: ActuatorParams | None = None):
        super().__init__(config)
        self._sensor = sensor
        self._act = actuator or ActuatorParams()
        self._aim: tuple | None = None

    def _f_probe_station(self, node, s, out) -> None:
        if not int(s.get("Flags", 0)) & FLAG_PROBE_AIM:
            return Firmware._f_probe_cmd(self, node, s, out)
        fn = Fn.PROBE_CMD
        if not self._cmd_accepted(fn, node, s, out, turn_checked=False):
            return
        sess, seq = s["Session"], s["Seq"]
        if self.state in ACTIVE or self._aim is not None:
            self._ack(out, fn, seq, sess, AckReason.busy)
            return
        if self.state not in PLAN_STATES or self.latch == 2:
            self._ack(out, fn, seq, sess, AckReason.bad_state)
            return
        if not self._cmd_session(sess, fn, seq, out):
            return
        ack = self._ack(out, fn, seq, self.session)
        self.last_cmd[fn] = (sess, seq, ack, None)
        aim, station = float(s["Aim"]), float(s["Station"])
        a = self._act
        swing = move_time(abs(aim - self.angle), a.max_speed_dps, a.accel_dps2)
        self._aim = (seq, int(s["Turn"]), aim, station)
        self.counters["station_probes"] += 1
        out.append(SetTimer("probe_aim", 2 * swing + a.settle_time_s))

    _FRAME_HANDLERS = dict(Firmware._FRAME_HANDLERS)
    _FRAME_HANDLERS[Fn.PROBE_CMD] = _f_probe_station

    def _on_timer(self, name: str, out) -> None:
        if name != "probe_aim":
            return super()._on_timer(name, out)
        if self._aim is None:
            self.counters["stale_timer"] += 1
            return
        seq, turn, aim, station = self._aim
        self._aim = None
        inside = bool(self._sensor.read_at(aim, station)) if self._sensor is not None else False
        arb, data = self._enc("PROBE_RESULT", {
            "Session": self.session, "Outcome": int(ProbeOutcome.ok), "Contact": 0,
            "Boundary": int(inside), "Angle": max(-180.0, min(180.0, round(aim, 2))),
            "Turn": turn, "Seq": seq}, self.node)
        f = SendFrame(arb, data)
        out.append(f)
        self.counters["tx"] += 1
        last = self.last_cmd.get(Fn.PROBE_CMD)
        if last is not None and last[1] == seq:
            self.last_cmd[Fn.PROBE_CMD] = (last[0], last[1], last[2], f)

"""The rogue node of the fault benches (bench/faults.py, bench/online.py): forged frames that
both benches make alike, and the hook that sends them when a random link's FOLD_DONE goes on
the wire (plus a random delay). Each bench draws its own kinds of frame; the draws come from
the bench's ``random.Random`` in the same order as when each bench had its own copy."""
from __future__ import annotations

import random

from bus.codec import Codec
from bus.frame import Frame
from bus.protocol import Fn, State, make_id


def common_frame(C: Codec, rng: random.Random, kind: str, k: int, t: int, n: int):
    """An ESTOP, a forged STATUS of link ``k`` (turn ``t``) or junk (a known message of the
    wrong length, any node up to ``n``), as (arbitration ID, data)."""
    if kind == "ESTOP":
        return C.encode("ESTOP", dict(Reason=6, Session=0, Culprit=0), 0)
    if kind == "STATUS":
        return C.encode("STATUS", dict(
            State=int(State.folded), Session=1, Angle=60.0 * t, Latch=0, Contact=0,
            Boundary=0, PlanOk=1, Turn=t, Seq=rng.randint(0, 255), FaultCode=0), k)
    spec = rng.choice(list(C.by_name.values()))
    ln = rng.choice([i for i in range(9) if i != spec.length])
    return make_id(spec.fn, rng.randint(0, n)), rng.randbytes(ln)


def send_on_a_fold_done(rng: random.Random, n: int, frames: list):
    """A simulation setup hook: a port named ``rogue`` sends ``frames`` once, a random delay
    (0..1 s) after a random link's FOLD_DONE is on the wire."""
    when = make_id(Fn.FOLD_DONE, rng.randint(1, max(1, n - 1)))
    delay = rng.uniform(0.0, 1.0)

    def setup(ctx):
        rogue = ctx.bus.attach("rogue")
        fired = []

        def tap(fr):
            if not fired and fr.arbitration_id == when:
                fired.append(1)
                ctx.loop.call_later(delay, lambda: [rogue.send(Frame(a, d)) for a, d in frames])
        ctx.bus.add_tap(tap)
    return setup

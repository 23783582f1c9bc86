"""A simulated run's outcome against its plan: correct, halted or wrong (the fault guarantee).

The guarantee (docs/security.md, docs/faults.md): under any frame faults a fold either
completes with exactly the plan's structure or halts safely, naming its cause, with no link
moving at the end; never a different structure reported as folded.  ``tests/test_faults_*.py``
and ``bench/faults.py`` classify their runs with this one definition.
"""
from __future__ import annotations

from typing import Literal

import numpy as np

__all__ = ["Outcome", "classify"]

Outcome = Literal["correct", "halted", "wrong"]


def classify(report: dict, plan) -> Outcome:
    """``report`` is what :func:`chainfold.sim.simulate` returns, ``plan`` what it folded.

    * ``correct``: the host says folded and the world's joints are the plan's (within 2 % of a
      link, checked here again rather than trusting ``ok``);
    * ``halted``: the host halted, gave a reason and nothing moves at the end;
    * ``wrong``: anything else (a fold the world does not have, a halt that is not safe).
    """
    if report["ok"]:
        if report["outcome"] != "folded" or len(report["vertices"]) != plan.n_links + 1 or \
                not np.allclose(report["vertices"], plan.vertices, atol=0.02 * plan.link_length):
            return "wrong"
        return "correct"
    if report["outcome"] == "folded":
        return "wrong"  # the host believed a fold that the world does not have
    if report["outcome"] != "halted" or report["faults"]["moving_at_end"] != 0 \
            or not report["reason"]:
        return "wrong"
    return "halted"

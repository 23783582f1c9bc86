"""The host runtime: streams a plan over CAN and supervises the fold.

Depends on :mod:`bus` and on the plan data only (never on ``link_firmware``).

* :mod:`.core` -- :class:`HostCore`, the sans-IO state machine (events in, actions out)
* :mod:`.shell` -- :class:`HostShell`, the thin asyncio driver on any bus port
* :mod:`.expect` -- :class:`Expectation`: turns, latch contacts, base pose from a plan
* :mod:`.timing` -- the link model: move times, deadlines, the actuation bound
"""
from .core import HostConfig, HostCore, Outcome
from .expect import Expectation
from .shell import HostShell
from .timing import LinkModel, actuation_bound, fold_time, move_time

__all__ = ["HostCore", "HostConfig", "Outcome", "Expectation", "HostShell", "LinkModel",
           "actuation_bound", "fold_time", "move_time"]

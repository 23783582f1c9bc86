"""Errors of the planner: each carries a one-line message meant for the user.

The CLI catches :class:`PlannerError` (and ``OSError``) at its boundary, prints the message and
exits with code 2.  Everything else is a bug.
"""
from __future__ import annotations


class PlannerError(ValueError):
    """Base class: bad input or a shape/plan that cannot be handled.  ``str(e)`` is one line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


class ShapeError(PlannerError):
    """The shape file is unreadable, malformed or not a single valid polygon."""


class LatticeError(PlannerError):
    """The shape cannot be folded at this link length (falls apart, too thin, empty)."""


class PlanFormatError(PlannerError):
    """A plan file is malformed."""

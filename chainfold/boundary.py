"""The CLI boundary: every error becomes one line on stderr and an exit code, never a traceback.

Every subcommand runs its body through :func:`guarded`; the exit codes are the same for all
commands (docs/errors.md):

====  ===================================================================================
0     ok: planned, verified, folded as planned, replayed
1     the command ran and the answer is no: a check failed, the fold halted or the world
      differs from the plan, the re-injected run differs, the fleet saw link or world faults
2     bad input, refused before anything moved or was written: a file, a flag, a fault
      spec, a plan that fails the structural checks, a fold too big, a bus that cannot open
3     internal error (a bug): one line; ``CHAINFOLD_DEBUG=1`` re-raises it with its traceback
4     CAN bus lost while running (the bus went away under a running fold)
130   interrupted (Ctrl-C)
====  ===================================================================================
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Callable
from typing import NoReturn

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INPUT = 2
EXIT_INTERNAL = 3
EXIT_BUS_LOST = 4
EXIT_INTERRUPTED = 130


class InputError(ValueError):
    """Bad input: reported as one line (its message, whitespace folded), exit status 2."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


class ArgumentParser(argparse.ArgumentParser):
    """argparse, with a usage error as one line like every other refusal (exit 2)."""

    def error(self, message: str) -> NoReturn:
        msg = " ".join(message.split())
        self.exit(EXIT_INPUT, f"{self.prog}: error: {msg} (see {self.prog} -h)\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse, but arguments left over are the chosen subcommand's error."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            sub = self
            for a in self._actions:
                if isinstance(a, argparse._SubParsersAction) and getattr(ns, a.dest, None):
                    sub = a.choices.get(getattr(ns, a.dest), self)
            sub.error(f"unrecognized arguments: {' '.join(extras)}")
        return ns


def one_line(e: BaseException) -> str:
    """The first line of an exception's message (its class name when it has none)."""
    s = str(e)
    return s.splitlines()[0] if s.strip() else type(e).__name__


def _is_bad_input(e: BaseException) -> str | None:
    """The one-line refusal for errors that only bad input causes, else None (a bug)."""
    from host_planner.errors import PlannerError

    if isinstance(e, (PlannerError, OSError, ValueError)):  # ValueError: a bad argument
        return one_line(e)
    if isinstance(e, RecursionError):  # json and shapely on absurdly nested input
        return "input nested too deeply (RecursionError)"
    if isinstance(e, MemoryError):  # past the size guards: still the input's size
        return f"not enough memory for this input ({type(e).__name__}: {one_line(e)})"
    if type(e).__name__ == "QhullError":  # scipy.spatial: a degenerate point set
        return f"the shape is degenerate (Qhull: {one_line(e)})"
    return None


def guarded(command: str, body: Callable, args) -> int:
    """Run ``body(args)``; bad input -> exit 2, a bug -> exit 3, both as one line naming
    ``command``; Ctrl-C -> exit 130; output piped into ``head`` and closed -> exit 0.
    RuntimeWarnings (numpy's and shapely's arithmetic on hostile numbers: the refusal or the
    report says what is wrong) are not printed unless ``CHAINFOLD_DEBUG`` is set."""
    try:
        with warnings.catch_warnings():
            if not os.environ.get("CHAINFOLD_DEBUG"):
                warnings.simplefilter("ignore", RuntimeWarning)
            return int(body(args) or 0)
    except BrokenPipeError:  # output piped into head & co.: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        print(f"chainfold {command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:
        msg = _is_bad_input(e)
        if msg is not None:
            print(f"chainfold {command}: error: {msg}", file=sys.stderr)
            return EXIT_INPUT
        if os.environ.get("CHAINFOLD_DEBUG"):
            raise
        print(
            f"chainfold {command}: internal error: {type(e).__name__}: {one_line(e)} "
            f"(set CHAINFOLD_DEBUG=1 for a traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def warn(command: str, message: str) -> None:
    """A one-line warning on stderr (the run goes on)."""
    print(f"chainfold {command}: warning: {' '.join(message.split())}", file=sys.stderr)

"""The CLI boundary: every error becomes one line on stderr and an exit code, never a traceback."""
from __future__ import annotations

import os
import sys
from typing import Callable


def guarded(command: str, body: Callable, args) -> int:
    """Run ``body(args)``; bad input -> exit 2, a bug -> exit 1, both as one line naming ``command``."""
    from host_planner.errors import PlannerError

    try:
        return body(args)
    except BrokenPipeError:  # output piped into head & co.: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (PlannerError, OSError, ValueError) as e:  # bad input (ValueError: a bad argument)
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"chainfold {command}: error: {msg}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug: still one line, unless CHAINFOLD_DEBUG is set
        if os.environ.get("CHAINFOLD_DEBUG"):
            raise
        msg = str(e).splitlines()[0] if str(e) else ""
        print(
            f"chainfold {command}: internal error: {type(e).__name__}: {msg} (set CHAINFOLD_DEBUG=1 for a traceback)",
            file=sys.stderr,
        )
        return 1

"""What the CLI shows while a step takes more than a second: one line on a terminal's stderr.

``with Progress() as p: p.phase("planning"); ...`` shows a rich status line ("planning ...,
3 s") once the current phase has run for a second, and clears it at the end.  Nothing is shown
when stderr is not a terminal (a pipe, a log file, the tests), so output stays clean there.
"""
from __future__ import annotations

import os
import sys
import threading
import time

DELAY_S = 1.0


def _maybe_terminal() -> bool:
    """Could rich take stderr for a terminal?  (A superset of ``Console.is_terminal``'s cases,
    so that rich, 0.04 s of CPU to import, is not imported where it could not be.)"""
    if os.environ.get("TTY_COMPATIBLE") == "1" or os.environ.get("FORCE_COLOR"):
        return True
    try:
        return sys.stderr is not None and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class Progress:
    def __init__(self, enabled: bool | None = None):
        self._console = None
        if enabled is None:
            enabled = _maybe_terminal() and self._rich_console().is_terminal
        self.enabled = enabled
        self._status = None
        self._text = ""
        self._since = time.monotonic()
        self._lock = threading.Lock()
        self._timer: threading.Timer | None = None

    def _rich_console(self):
        if self._console is None:
            from rich.console import Console

            self._console = Console(stderr=True)
        return self._console

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def phase(self, text: str) -> None:
        """A new phase: shown after :data:`DELAY_S` if it lasts that long."""
        if not self.enabled:
            return
        with self._lock:
            self._text, self._since = text, time.monotonic()
            if self._status is not None:
                self._status.update(f"{text} ...")
                return
            if self._timer is None:
                self._timer = threading.Timer(DELAY_S, self._show)
                self._timer.daemon = True
                self._timer.start()

    def _show(self) -> None:
        with self._lock:
            if self._status is None and self._timer is not None:
                status = self._status = self._rich_console().status(f"{self._text} ...")
                status.start()

    def close(self) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            if self._status is not None:
                self._status.stop()
                self._status = None

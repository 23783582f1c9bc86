"""Headless Chromium (the system's: Debian's ``chromium`` package) driven by Playwright for
Python, for the browser tests, ``bench/view.py`` and the README's picture. Playwright's own
browser download is never used (``playwright install`` is not needed).

    with chromium() as browser:
        page = open_view(browser, "run.html")      # waits until the page has drawn
        page.evaluate("chainfoldView.state()")
"""
from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path

__all__ = ["CHROMIUM_ARGS", "ViewPage", "chromium", "chromium_path", "open_view"]

#: headless, and nothing that would reach for the network (this machine has none)
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


def chromium_path() -> str | None:
    """``$CHAINFOLD_CHROMIUM``, else ``/usr/bin/chromium``, else ``chromium`` on the PATH."""
    env = os.environ.get("CHAINFOLD_CHROMIUM")
    if env:
        return env
    if os.path.exists("/usr/bin/chromium"):
        return "/usr/bin/chromium"
    return shutil.which("chromium") or shutil.which("chromium-browser")


@contextmanager
def chromium(executable: str | None = None):
    from playwright.sync_api import sync_playwright
    exe = executable or chromium_path()
    if exe is None:
        raise RuntimeError("no Chromium found (apt-get install chromium, or set "
                           "CHAINFOLD_CHROMIUM)")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


class ViewPage:
    """A loaded view: the Playwright ``page``, its console messages and page errors, and every
    request it made other than its own file (there must be none)."""

    def __init__(self, page, url: str):
        self.page = page
        self.url = url
        self.console: list[tuple[str, str]] = []
        self.page_errors: list[str] = []
        self.requests: list[str] = []

    @property
    def errors(self) -> list[str]:
        return [t for kind, t in self.console if kind == "error"] + self.page_errors

    def state(self) -> dict:
        return self.page.evaluate("chainfoldView.state()")

    def evaluate(self, js: str, arg=None):
        return self.page.evaluate(js, arg) if arg is not None else self.page.evaluate(js)

    def play_to_end(self, speed: float | None = None, timeout_ms: int = 60_000) -> dict:
        """Press play (at ``speed`` simulated seconds per second; default: the whole log in
        about 2 s) and wait until it stops at the end."""
        p = self.page
        s = speed if speed is not None else \
            max(1.0, p.evaluate("chainfoldView.state().duration") / 2)
        p.evaluate(f"chainfoldView.setSpeed({s!r})")
        p.click("#play")
        wait_for(p, "(() => { const s = chainfoldView.state(); "
                    "return !s.playing && s.time >= s.duration; })()", timeout_ms)
        return self.state()


def wait_for(page, expression: str, timeout_ms: int) -> None:
    """Poll ``expression`` until it is true. (Playwright's ``wait_for_function`` evaluates its
    predicate with ``eval`` inside the page, which the page's Content-Security-Policy forbids;
    ``page.evaluate`` goes through the debugging protocol and is not affected.)"""
    import time
    end = time.monotonic() + timeout_ms / 1000
    while not page.evaluate(expression):
        if time.monotonic() > end:
            raise TimeoutError(f"the page did not get to {expression!r} in {timeout_ms} ms")
        page.wait_for_timeout(25)


def open_view(browser, path: str | Path, *, width: int = 1400, height: int = 1000,
              timeout_ms: int = 60_000) -> ViewPage:
    """Open a view page from disk and wait until it has drawn (or shown an error)."""
    url = Path(path).resolve().as_uri()
    page = browser.new_page(viewport={"width": width, "height": height})
    vp = ViewPage(page, url)
    page.on("console", lambda m: vp.console.append((m.type, m.text)))
    page.on("pageerror", lambda e: vp.page_errors.append(str(e)))

    def on_request(r) -> None:
        if r.url != url and not r.url.startswith("data:"):
            vp.requests.append(r.url)

    page.on("request", on_request)
    page.goto(url)
    wait_for(page, "!!(window.chainfoldView && window.chainfoldView.ready) || "
                   "!document.getElementById('error').hidden", timeout_ms)
    return vp

"""Debian's chromium under playwright, offline: the browser tests' one way to open a page."""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

CHROMIUM = os.environ.get("RTKDR_CHROMIUM") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None) \
    or shutil.which("chromium") or shutil.which("chromium-browser")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]


@contextlib.contextmanager
def offline_page(allowed_prefix: str, viewport: dict[str, int], extra_args: tuple[str, ...] = ()):
    """A chromium page that may fetch only URLs starting with ``allowed_prefix``.

    Yields (page, errors, blocked): page errors and console errors, and every URL it tried beyond the prefix.
    """
    from playwright import sync_api

    errors: list[str] = []
    blocked: list[str] = []

    def route(r):
        if r.request.url.startswith(allowed_prefix):
            r.continue_()
        else:
            blocked.append(r.request.url)
            r.abort()

    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[*ARGS, *extra_args])
        try:
            page = browser.new_page(viewport=viewport)
            page.route("**/*", route)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            yield page, errors, blocked
        finally:
            browser.close()

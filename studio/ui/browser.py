"""Headless Chromium for the browser tests, screenshots and the UI benchmark (Playwright)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from studio.errors import StudioError

__all__ = ["CHROMIUM_ARGS", "chromium_path", "headless_page"]

CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu-sandbox", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
]


def chromium_path() -> str:
    """Debian's Chromium (never a downloaded browser); STUDIO_CHROMIUM overrides."""
    path = os.environ.get("STUDIO_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not os.path.exists(path):
        raise StudioError("Chromium not found: install Debian's `chromium` "
                          "(apt-get install chromium) or set STUDIO_CHROMIUM")
    return path


@contextmanager
def headless_page(url: str, width: int = 1400, height: int = 900) -> Iterator[Any]:
    """A Playwright page on `url`, in headless Chromium with software WebGL."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path(), headless=True,
                                     args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(viewport={"width": width, "height": height},
                                          accept_downloads=True)
            page = context.new_page()
            page.goto(url)
            yield page
        finally:
            browser.close()

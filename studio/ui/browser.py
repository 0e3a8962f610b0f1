"""Headless Chromium for the browser tests, screenshots and the UI benchmark (Playwright)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from studio.errors import StudioError

__all__ = [
    "CHROMIUM_ARGS",
    "canvas_left",
    "chromium_path",
    "close_notifications",
    "headless_page",
    "number_field",
    "open_folder",
    "open_runs_window",
    "panel_folder",
    "select_option",
    "top_level_order",
]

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


def panel_folder(page: Any, folder: str) -> Any:
    """The panel folder titled `folder` (innermost match)."""
    xpath = (f"xpath=//div[contains(@class,'mantine-Paper-root')][./div[normalize-space(text())"
             f"='{folder}']]")
    return page.locator(xpath).last


def number_field(page: Any, folder: str, label: str) -> Any:
    """The number field beside the slider `label` in folder `folder`."""
    box = panel_folder(page, folder)
    target = box.locator(f"xpath=.//label[normalize-space(text())='{label}']").first
    ident = target.get_attribute("for")
    return page.locator(f'xpath=//*[@id="{ident}"]/following-sibling::div//input').first


_FOLDER_OPEN = """box => {
    const body = box.querySelector(':scope > div[aria-hidden]');
    if (!body || body.getAttribute('aria-hidden') !== 'false') return false;
    const h = body.getBoundingClientRect().height, still = body.__openHeight === h;
    body.__openHeight = h;
    return still && h > 0;
}"""
"""Whether a folder's body is open and has stopped sliding (the same height as at the last
poll)."""


def open_folder(page: Any, folder: str, timeout_ms: float = 10000) -> None:
    """Expand a collapsed folder and wait until it has slid open (no-op when it is open)."""
    box = panel_folder(page, folder)
    title = box.locator("xpath=./div").first
    body = box.locator("xpath=./div[@aria-hidden]").first
    if body.count() == 0 or body.get_attribute("aria-hidden") == "true":
        title.click()
        page.wait_for_function(_FOLDER_OPEN, arg=box.element_handle(), timeout=timeout_ms,
                               polling=100)


_CANVAS_X = "() => { const c = document.querySelector('canvas'); " \
            "return c ? c.getBoundingClientRect().x : -1; }"


def canvas_left(page: Any) -> float:
    """Where the 3D canvas starts [px]: right of whatever is docked left of it."""
    return float(page.evaluate(_CANVAS_X))


def open_runs_window(page: Any, timeout_ms: float = 60000) -> None:
    """Open the runs window (it starts as a rail of its tab names) on its Runs tab."""
    # Wait for the window's placement first: a click before it lands opens a squeezed window.
    page.wait_for_function(f"() => ({_CANVAS_X})() > 0", timeout=timeout_ms)
    if not page.get_by_text("launch search", exact=True).is_visible():
        page.get_by_text("Runs", exact=True).first.click(timeout=timeout_ms)
    page.get_by_text("launch search", exact=True).wait_for(timeout=timeout_ms)
    # The window slides open: wait until the canvas edge has stood still for 0.5 s.
    page.wait_for_function(f"""() => {{
        const x = ({_CANVAS_X})(), now = performance.now(), w = window;
        if (x <= 100 || x !== w.__runsX) {{ w.__runsX = x; w.__runsSince = now; return false; }}
        return now - w.__runsSince > 500;
    }}""", timeout=timeout_ms, polling=100)


def top_level_order(page: Any) -> list[str]:
    """The control panel's top-level elements as the page shows them, top to bottom: a
    folder by its title, anything else by its text (the panel holding the Design folder)."""
    return page.evaluate("""() => {
        const title = p => p.firstElementChild ? p.firstElementChild.textContent.trim() : '';
        const design = [...document.querySelectorAll('.mantine-Paper-root')]
            .find(p => title(p) === 'Design');
        if (!design) return [];
        return [...design.parentElement.children].map(e =>
            e.classList.contains('mantine-Paper-root') ? title(e) : e.textContent.trim());
    }""")


def overlay_boxes(page: Any) -> list[tuple[float, float, float, float]]:
    """Where the page draws over the 3D canvas, as (x, y, width, height) [px]: the control
    panel (the container of the Design folder) and any visible notification."""
    return [tuple(b) for b in page.evaluate("""() => {
        const title = p => p.firstElementChild ? p.firstElementChild.textContent.trim() : '';
        const design = [...document.querySelectorAll('.mantine-Paper-root')]
            .find(p => title(p) === 'Design');
        const els = [...document.querySelectorAll('.mantine-Notification-root')];
        if (design) els.push(design.parentElement);
        return els.map(e => e.getBoundingClientRect())
            .filter(r => r.width > 0 && r.height > 0)
            .map(r => [r.x, r.y, r.width, r.height]);
    }""")]


def select_option(page: Any, label: str, option: str) -> None:
    """Pick `option` in the dropdown labelled `label`."""
    target = page.locator(f"xpath=//label[normalize-space(text())='{label}']").first
    ident = target.get_attribute("for")
    page.locator(f'[id="{ident}"]').click()
    page.get_by_role("option", name=option, exact=True).click()


def close_notifications(page: Any) -> None:
    """Hide viser's toast about software WebGL (headless Chromium renders with SwiftShader),
    so screenshots show the scene; the studio's own notifications stay visible."""
    page.add_style_tag(content=".mantine-Notification-root:has(> div > "
                               "div:first-child:is(:not(:empty))) { }")
    page.evaluate("""() => {
        for (const n of document.querySelectorAll('.mantine-Notification-root')) {
            if (n.textContent.includes('Software WebGL')) n.style.display = 'none';
        }
    }""")

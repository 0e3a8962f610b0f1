"""Browser-test helpers only the tests use (the shared ones, used by the UI benchmark and the
screenshot script too, are in studio/ui/browser.py)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from studio.ui.browser import chromium_path, panel_folder

__all__ = ["HAVE_CHROMIUM", "browser", "project", "skip_without_chromium", "slider_thumb"]

try:
    chromium_path()
    HAVE_CHROMIUM = True
except Exception:  # noqa: BLE001 - whatever is missing, the browser tests cannot run
    HAVE_CHROMIUM = False

browser = pytest.mark.skipif(not HAVE_CHROMIUM, reason="Debian chromium is not installed")
"""Marks a test that drives Chromium (skipped where Debian's chromium is missing)."""


def skip_without_chromium() -> None:
    """Skip the whole calling test module where Debian's chromium is missing."""
    if not HAVE_CHROMIUM:
        pytest.skip("Debian chromium is not installed", allow_module_level=True)


def slider_thumb(page: Any, folder: str, label: str) -> Any:
    """The draggable thumb of the slider `label` in folder `folder`."""
    box = panel_folder(page, folder)
    target = box.locator(f"xpath=.//label[normalize-space(text())='{label}']").first
    ident = target.get_attribute("for")
    return page.locator(f'[id="{ident}"] [role="slider"]')


def project(camera: Any, point: np.ndarray, width: int = 1400,
            height: int = 900) -> tuple[float, float]:
    """Pixel of a scene point in the tab's view (pinhole camera of viser's vertical fov;
    the canvas fills the `width` x `height` page)."""
    pos, look = np.asarray(camera.position), np.asarray(camera.look_at)
    fwd = (look - pos) / np.linalg.norm(look - pos)
    right = np.cross(fwd, np.asarray(camera.up_direction))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    d = np.asarray(point) - pos
    f = 0.5 * height / math.tan(0.5 * camera.fov)
    return 0.5 * width + f * (d @ right) / (d @ fwd), 0.5 * height - f * (d @ up) / (d @ fwd)

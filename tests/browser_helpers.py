"""Browser-test helpers only the tests use (the shared ones, used by the UI benchmark and the
screenshot script too, are in studio/ui/browser.py)."""

from __future__ import annotations

from typing import Any

from studio.ui.browser import panel_folder

__all__ = ["slider_thumb"]


def slider_thumb(page: Any, folder: str, label: str) -> Any:
    """The draggable thumb of the slider `label` in folder `folder`."""
    box = panel_folder(page, folder)
    target = box.locator(f"xpath=.//label[normalize-space(text())='{label}']").first
    ident = target.get_attribute("for")
    return page.locator(f'[id="{ident}"] [role="slider"]')

"""Take the README's screenshots of every main view from headless Chromium (Playwright).

Run: `python scripts/screenshots.py` (writes screenshots/*.png). Needs Debian's chromium.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from studio.ui.app import Studio
from studio.ui.browser import (
    close_notifications,
    headless_page,
    number_field,
    open_folder,
    select_option,
)

OUT = Path(__file__).resolve().parents[1] / "screenshots"


def _wait(pred, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise TimeoutError("screenshot state not reached")
        time.sleep(0.2)


def _scroll_panel_to(page, text: str) -> None:
    page.get_by_text(text, exact=True).first.scroll_into_view_if_needed()
    page.wait_for_timeout(300)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    studio = Studio(port=0)
    try:
        with headless_page(f"http://127.0.0.1:{studio.port}", 1500, 950) as page:
            page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
            (s,) = studio.sessions.values()
            physics, evaluate = s.extras["physics"], s.extras["evaluate"]
            close_notifications(page)
            # 1. Editor with the printable CAD of v7 and its print report.
            select_option(page, "preset", "v7")
            s.cad.idle(30)
            physics.show.value = False
            s.cad.set_housing_visible(False)
            s.client.camera.position = (0.17, -0.06, 0.2)
            s.client.camera.look_at = (0.0, 0.08, 0.01)
            open_folder(page, "Index placement")
            page.wait_for_timeout(1500)
            page.screenshot(path=str(args.out / "editor_cad.png"))
            # 2. Physics preview in the middle of a scripted grasp of the board (v5).
            s.cad.set_housing_visible(True)
            select_option(page, "preset", "v5")
            s.cad.idle(30)
            physics.show.value = True
            open_folder(page, "Physics preview")
            select_option(page, "object", "board x1")
            physics.idle(30)
            s.client.camera.position = (0.3, 0.15, 0.12)
            s.client.camera.look_at = (0.06, 0.42, -0.07)
            open_folder(page, "Play policy")
            select_option(page, "policy", "scripted grasp")
            _scroll_panel_to(page, "play")
            page.get_by_text("play", exact=True).click()
            _wait(lambda: physics.player.object_travel > 0.05, 30)
            page.screenshot(path=str(args.out / "physics_grasp.png"))
            page.get_by_text("stop", exact=True).click()
            # 3. The S(F) plot of a background evaluation.
            open_folder(page, "Evaluate (AUC of S(F))")
            select_option(page, "eval policy", "scripted grasp")
            select_option(page, "goals per level", "4")
            page.get_by_text("evaluate design", exact=True).click()
            _wait(lambda: evaluate.last is not None, 300)
            page.wait_for_timeout(1500)
            _scroll_panel_to(page, "evaluate design")
            page.screenshot(path=str(args.out / "sf_plot.png"))
            # 4. The export panel.
            _scroll_panel_to(page, "MJCF (zip)")
            s.client.camera.position = (0.2, -0.13, 0.2)
            s.client.camera.look_at = (0.0, 0.07, 0.0)
            field = number_field(page, "Phalanges", "proximal [mm]")
            field.fill("52")
            field.press("Enter")
            s.cad.idle(30)
            _scroll_panel_to(page, "MJCF (zip)")
            page.wait_for_timeout(1200)
            page.screenshot(path=str(args.out / "export_panel.png"))
    finally:
        studio.stop()
    print(f"wrote {sorted(p.name for p in args.out.glob('*.png'))}")


if __name__ == "__main__":
    main()

"""Take the README's screenshots of every main view from headless Chromium (Playwright).

Run: `python scripts/screenshots.py` (writes screenshots/*.png). Needs Debian's chromium.
`--views by-hand` takes only the try-by-hand view; `--views runs` takes only the runs views
(runs, gallery, compare, progress); they show a real tiny search (`--runs-dir DIR` with a finished
run in it, or one made here: a tiny-trained expert for both seeds, then a tiny-budget run of
10 candidates with q = 25 %, a few minutes). `--views tabs` takes the control panels of eight
tabs opened one after another, side by side (`panel_order_tabs.png`): the same order in each.
`--views infeasible` takes only `infeasible_design.png`: overlapping fingers, their warning.
`--views gallery` takes only `gallery.png` (its cards say what changed from the seed).
`--views poses` takes only `poses_goal.png`: a level poses episode with its goal ghost.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from PIL import Image, ImageDraw, ImageFont

from studio.ui.app import Studio
from studio.ui.browser import (
    close_notifications,
    headless_page,
    number_field,
    open_folder,
    panel_folder,
    select_option,
    top_level_order,
)
from studio.ui.layout import TOP_LEVEL

OUT = Path(__file__).resolve().parents[1] / "screenshots"


def _wait(pred, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise TimeoutError("screenshot state not reached")
        time.sleep(0.2)



@contextlib.contextmanager
def _one_tab(runs_dir: str | Path | None,
             height: int = 950) -> Iterator[tuple[object, object]]:
    """A studio with one tab open in headless Chromium at 1500 x `height`, its sliders shown
    and its session registered, notifications closed: yields (page, session)."""
    studio = Studio(port=0, runs_dir=runs_dir)
    try:
        with headless_page(f"http://127.0.0.1:{studio.port}", 1500, height) as page:
            page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
            _wait(lambda: len(studio.sessions) == 1, 60)
            (session,) = studio.sessions.values()
            close_notifications(page)
            yield page, session
    finally:
        studio.stop()

def _scroll_panel_to(page, text: str) -> None:
    page.get_by_text(text, exact=True).first.scroll_into_view_if_needed()
    page.wait_for_timeout(300)


def tiny_run(runs_dir: Path) -> Path:
    """A finished tiny search in `runs_dir/tiny` (v3 and v5 seeds, one tiny-trained expert)."""
    from studio.design import PRESETS
    from studio.learn.trainer import train_design
    from studio.search import PoolEntry, RunStore, SearchConfig, start_run

    folder = runs_dir / "tiny"
    policy = runs_dir / "v5_tiny.pt"
    print("training a tiny expert for the seeds...", flush=True)
    train_design(PRESETS["v5"], policy, "tiny")
    config = SearchConfig.for_budget("tiny", N=10, q=25.0, initial_pool=(
        PoolEntry("v3", str(policy)), PoolEntry("v5", str(policy))))
    proc = start_run(folder, config)
    while proc.poll() is None:
        with RunStore.open(folder) as store:
            s = store.summary()
        print(f"  run: {s['designs_evaluated']} designs evaluated, pool {s['pool_size']}",
              flush=True)
        time.sleep(10)
    if proc.returncode != 0:
        raise SystemExit(f"the tiny run failed; see {folder / 'run.log'}")
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--views", choices=("all", "editor", "infeasible", "by-hand", "poses",
                                            "runs", "gallery", "tabs"),
                        default="all",
                        help="editor: editor, physics, S(F), export, infeasible, by-hand "
                             "and poses; infeasible: overlapping fingers and their warning; "
                             "by-hand: the board lifted by hand; poses: a level poses episode "
                             "with its goal ghost; runs: runs, gallery, compare, progress; "
                             "tabs: the panel order of eight tabs")
    parser.add_argument("--runs-dir", type=Path,
                        help="a runs folder with a finished run (default: make a tiny one)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        runs_dir = args.runs_dir
        if args.views in ("all", "runs", "gallery") and runs_dir is None:
            runs_dir = Path(tmp)
            tiny_run(runs_dir)
        if args.views in ("all", "editor"):
            editor_views(args.out)
        if args.views in ("all", "editor", "infeasible"):
            infeasible_view(args.out)
        if args.views in ("all", "editor", "by-hand"):
            by_hand_view(args.out)
        if args.views in ("all", "editor", "poses"):
            poses_view(args.out)
        if args.views in ("all", "runs"):
            assert runs_dir is not None
            runs_views(args.out, runs_dir)
        if args.views == "gallery":
            assert runs_dir is not None
            gallery_view(args.out, runs_dir)
        if args.views in ("all", "tabs"):
            tabs_view(args.out, Path(tmp) / "tabs-runs")
    print(f"wrote {sorted(p.name for p in args.out.glob('*.png'))}")



def _gallery_best_loaded(page: Any, runs: Any, s: Any) -> None:
    """Open the Gallery, load its best design into the editor's CAD (housing hidden) and
    aim the camera at it, once every card's thumbnail is drawn."""
    page.get_by_text("Gallery", exact=True).first.click()
    _wait(lambda: len(runs.gallery.shown) >= 3)
    page.get_by_role("button", name="load", exact=True).first.click()
    _wait(lambda: all(c.thumb is not None for c in runs.gallery._cards if c.elite), 60)
    s.cad.idle(30)
    s.cad.set_housing_visible(False)
    s.client.camera.position = (0.3, -0.17, 0.3)
    s.client.camera.look_at = (0.07, 0.1, 0.0)

def runs_views(out: Path, runs_dir: Path) -> None:
    """The runs tab with its New search form, the gallery of a run, two elites compared
    (and played), the progress plots."""
    with _one_tab(runs_dir, 1000) as (page, s):
        runs = s.runs
        s.physics.show.value = False
        # 0. The runs tab: the run's state and the New search form (quick budget's fields).
        page.get_by_text("Runs", exact=True).first.click()
        page.wait_for_timeout(1500)
        page.mouse.move(200, 600)
        page.mouse.wheel(0, 400)  # down to the form's last fields
        page.mouse.move(700, 900)  # off the form: no tooltip over it
        page.wait_for_timeout(800)
        page.screenshot(path=str(out / "runs.png"))
        # 1. The gallery, its best design loaded into the editor's CAD.
        _gallery_best_loaded(page, runs, s)
        page.wait_for_timeout(2000)
        page.screenshot(path=str(out / "gallery.png"))
        # 2. Designs #1 and #2 compared, both playing under the same force.
        page.get_by_text("Compare", exact=True).first.click()
        _wait(lambda: all(runs.compare.picked()))
        page.get_by_text("play A and B together", exact=True).click()
        player = runs.compare.player
        _wait(lambda: player is not None and player.frames_sent > 40, 60)
        page.wait_for_timeout(800)
        page.screenshot(path=str(out / "compare.png"))
        page.get_by_text("stop playing", exact=True).click()
        _wait(lambda: player is not None and not player.playing)
        # 3. The progress plots.
        page.get_by_text("Progress", exact=True).first.click()
        page.wait_for_timeout(1500)
        page.screenshot(path=str(out / "progress.png"))


def gallery_view(out: Path, runs_dir: Path) -> None:
    """The gallery alone (`gallery.png`): its cards, each saying what it changed from its
    seed, the best design loaded into the editor's CAD."""
    with _one_tab(runs_dir, 1000) as (page, s):
        runs = s.runs
        s.physics.show.value = False
        page.get_by_text("Runs", exact=True).first.click()
        page.wait_for_timeout(1000)
        _gallery_best_loaded(page, runs, s)
        page.mouse.move(700, 900)
        page.wait_for_timeout(2000)
        page.screenshot(path=str(out / "gallery.png"))


def editor_views(out: Path) -> None:
    """Editor with CAD, physics preview in a grasp, S(F) plot, export panel."""
    with _one_tab("runs") as (page, s):
        physics, evaluate = s.physics, s.evaluate
        # 1. Editor with the printable CAD of v7 and its print report.
        select_option(page, "preset", "v7")
        s.cad.idle(30)
        physics.show.value = False
        s.cad.set_housing_visible(False)
        s.client.camera.position = (0.17, -0.06, 0.2)
        s.client.camera.look_at = (0.0, 0.08, 0.01)
        open_folder(page, "Index placement")
        page.wait_for_timeout(1500)
        page.screenshot(path=str(out / "editor_cad.png"))
        # 2. Physics preview in the middle of v5's scripted grasp of the sphere (a wrap).
        s.cad.set_housing_visible(True)
        select_option(page, "preset", "v5")
        s.cad.idle(30)
        physics.show.value = True
        open_folder(page, "Physics preview")
        select_option(page, "object", "sphere x1")
        physics.idle(30)
        # Back far enough for the 50 deg default fov to hold the hand and the lifted object.
        s.client.camera.position = (0.42, 0.02, 0.24)
        s.client.camera.look_at = (0.06, 0.40, -0.02)
        open_folder(page, "Play policy")
        select_option(page, "policy", "scripted grasp")
        _scroll_panel_to(page, "speed")  # the button reads "stop" while it plays
        page.get_by_text("play", exact=True).click()
        _wait(lambda: physics.player.object_travel > 0.05, 30)
        page.screenshot(path=str(out / "physics_grasp.png"))
        page.get_by_text("stop", exact=True).click()
        # 3. The S(F) plot of a background evaluation.
        open_folder(page, "Evaluate (AUC of S(F))")
        select_option(page, "eval policy", "scripted grasp")
        select_option(page, "goals per level", "4")
        page.get_by_text("evaluate design", exact=True).click()
        _wait(lambda: evaluate.last is not None, 300)
        page.wait_for_timeout(1500)
        _scroll_panel_to(page, "evaluate design")
        page.screenshot(path=str(out / "sf_plot.png"))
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
        page.screenshot(path=str(out / "export_panel.png"))


def infeasible_view(out: Path) -> None:
    """v5 with index x = 8 and middle x = 20 mm: the fingers overlap; the warning in the
    Index and Middle placement folders beside the sliders, export refused until "export
    anyway"."""
    with _one_tab(None) as (page, s):
        s.physics.show.value = False
        _collapse_folders(page)
        for folder, value in (("Index placement", 8), ("Middle placement", 20)):
            open_folder(page, folder)
            field = number_field(page, folder, "x [mm]")
            field.fill(f"{value:g}")
            field.press("Enter")
            page.wait_for_timeout(600)
        _wait(lambda: s.editor.overlap_notes["middle"].visible, 60)
        s.cad.set_housing_visible(False)
        s.client.camera.position = (0.16, -0.10, 0.22)
        s.client.camera.look_at = (0.0, 0.07, 0.0)
        open_folder(page, "Export")
        page.get_by_text("STL parts (zip)", exact=True).click()
        page.get_by_text("export anyway (fingers overlap)", exact=True).wait_for()
        close_notifications(page)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(out / "infeasible_design.png"))


def by_hand_view(out: Path) -> None:
    """Try by hand: v5 holds the board it lifted by hand (palm vertical, index and ring
    scissored shut) under a 0.5 N push drawn as an arrow; the gizmo on the mount."""
    with _one_tab(None) as (page, s):
        physics, hand = s.physics, s.by_hand
        open_folder(page, "Physics preview")
        select_option(page, "object", "board x1")
        open_folder(page, "Try by hand")
        page.get_by_role("button", name="start by hand", exact=True).click()
        _wait(lambda: hand.active and physics.built == (hand.episode.design,
                                                        hand.episode.instance), 60)
        pitch = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # palm vertical
        steps = [((0.009, 0.0, 0.194), "spread", 1.0), ((0.009, 0.0, 0.140), "middle", 1.0),
                 ((0.009, 0.0, 0.140), "spread", -0.2), ((0.009, 0.0, 0.194), "", 0.0)]
        for position, label, value in steps:  # the recipe of docs/studio.md
            hand.move_mount(position, pitch)
            if label:
                field = number_field(page, "Try by hand", label)
                field.fill(f"{value:g}")
                field.press("Enter")
            page.wait_for_timeout(1200)
        _wait(lambda: hand.episode.lift >= 0.03, 30)
        page.get_by_role("button", name="push", exact=True).click()  # 0.5 N along +y
        _wait(lambda: hand.push.arrow.visible, 10)
        root = physics.root.position
        s.client.camera.position = (root[0] + 0.32, root[1] + 0.05, root[2] + 0.15)
        s.client.camera.look_at = (root[0], root[1], root[2] + 0.08)
        _scroll_panel_to(page, "release push")
        page.wait_for_timeout(1500)
        page.screenshot(path=str(out / "by_hand.png"))


def poses_view(out: Path) -> None:
    """Play at level poses: v5's scripted grasp of the pen for pose tilt 45 deg, held still
    at its start (the pen on the table), the goal ghost in the hand at 45 deg to the palm."""
    with _one_tab(None) as (page, s):
        physics = s.physics
        player = physics.player
        _collapse_folders(page)
        open_folder(page, "Physics preview")
        select_option(page, "object", "pen x1")
        _wait(lambda: physics.built is not None and physics.built[1].name == "pen", 60)
        panel_folder(page, "Physics preview").locator("xpath=./div").first.click()
        open_folder(page, "Play policy")
        select_option(page, "level", "poses")
        select_option(page, "pose", "tilt 45 deg")
        select_option(page, "policy", "scripted grasp")
        root = physics.root.position
        # Beside the hand, along palm x: the tilt lies in the plane of the picture.
        s.client.camera.position = (root[0] + 0.06, root[1] + 0.38, root[2] + 0.20)
        s.client.camera.look_at = (root[0] + 0.01, root[1], root[2] + 0.11)
        page.get_by_role("button", name="play", exact=True).click()
        _wait(lambda: player.episode is not None and player.episode.env.t[0] >= 3, 60)
        player.hold(True)  # the ghost's first frames: the hand still at home
        _scroll_panel_to(page, "speed")  # the button reads "stop" while it plays
        page.wait_for_timeout(2500)
        page.screenshot(path=str(out / "poses_goal.png"))
        player.hold(False)


def _collapse_folders(page) -> None:
    """Close every open top-level folder, so the panel shows all of their titles."""
    for _ in range(5):  # a click during the panel's first layout can be lost: check again
        still_open = False
        for title in TOP_LEVEL:
            box = panel_folder(page, title)
            body = box.locator("xpath=./div[@aria-hidden]").first
            if box.count() and body.count() and body.get_attribute("aria-hidden") == "false":
                box.locator("xpath=./div").first.click()
                page.wait_for_timeout(300)
                still_open = True
        if not still_open:
            return
    raise SystemExit("could not close the control panel's folders")


def tabs_view(out: Path, runs_dir: Path, tabs: int = 8) -> None:
    """The control panel of `tabs` tabs opened one after another, side by side."""
    runs_dir.mkdir(parents=True, exist_ok=True)
    studio = Studio(port=0, runs_dir=runs_dir)
    url = f"http://127.0.0.1:{studio.port}"
    shots, orders = [], []
    try:
        with headless_page("about:blank", 1500, 950) as first:
            for k in range(tabs):
                page = first if k == 0 else first.context.new_page()
                page.goto(url)
                page.get_by_text("Print report", exact=True).wait_for(timeout=60000)
                page.get_by_text("Evaluate (AUC of S(F))", exact=True).wait_for(timeout=60000)
                close_notifications(page)
                _collapse_folders(page)
                page.wait_for_timeout(500)
                orders.append(top_level_order(page))
                panel = page.locator("xpath=//div[contains(@class,'mantine-Paper-root')]"
                                     "[./div[normalize-space(text())='Design']]/..").first
                shots.append(Image.open(io.BytesIO(panel.screenshot())).convert("RGB"))
                if k:
                    page.close()
    finally:
        studio.stop()
    if any(order != orders[0] for order in orders):
        raise SystemExit(f"the tabs show different panel orders: {orders}")
    w, h = max(s.width for s in shots), max(s.height for s in shots)
    sheet = Image.new("RGB", (len(shots) * (w + 10) + 10, h + 50), "white")
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default(size=24)
    for k, shot in enumerate(shots):
        x = 10 + k * (w + 10)
        draw.text((x + 4, 10), f"tab {k + 1}", fill="black", font=font)
        sheet.paste(shot, (x, 45))
    sheet.save(out / "panel_order_tabs.png")


if __name__ == "__main__":
    main()

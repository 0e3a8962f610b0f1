"""The studio in a real browser: Playwright driving Debian's Chromium headless."""

from __future__ import annotations

import io
import json
import re
import zipfile

import numpy as np
import pytest
import trimesh
from conftest import screenshot, slider_thumb, wait_for

from studio.design import PARAMETERS, PRESETS
from studio.ui.browser import number_field, open_folder, select_option
from studio.ui.editor import GROUPS

# (`studio` and `page`, the module's server and its browser tab: tests/conftest.py)


def session(studio):
    """The tab's session, once its CAD worker is idle."""
    (s,) = studio.sessions.values()
    assert s.cad.idle(20)
    return s


def shows(thumb, value: float) -> bool:
    """Whether the slider `thumb` shows `value` on the page."""
    return float(thumb.get_attribute("aria-valuenow")) == pytest.approx(value, abs=1e-6)


def test_page_has_every_control(page, studio):
    page.get_by_text("Print report", exact=True).wait_for(timeout=60000)
    s = session(studio)
    assert sum(len(n) for _, n in GROUPS) == 19
    for title, names in GROUPS:
        open_folder(page, title)
        for name in names:
            assert slider_thumb(page, title, s.editor.sliders[name].label).count() == 1, name
    for label in ("preset", "fingertip", "name"):
        assert page.locator(f"xpath=//label[normalize-space(text())='{label}']").count() == 1
    for text in ("undo", "redo", "reset", "download design JSON", "upload design JSON",
                 "STL parts (zip)", "3MF (all parts)", "GLB (assembled)", "MJCF (zip)"):
        assert page.get_by_text(text, exact=True).count() >= 1, text
    s = session(studio)
    assert set(s.cad.last_vertices) == {"palm", "index", "middle", "ring", "thumb", "housing"}
    # The studio's name once: in viser's title bar, not again as a panel heading.
    assert page.evaluate("document.body.innerText.split('DASH Studio').length - 1") == 1


def test_slider_changes_mesh_and_screen(page, studio):
    s = session(studio)
    before = {k: v.copy() for k, v in s.cad.last_vertices.items()}
    shot_before = screenshot(page)
    field = number_field(page, "Phalanges", "proximal [mm]")
    field.fill("55")
    field.press("Enter")
    s = session(studio)
    wait_for(lambda: s.history.current.proximal_length == 55, 5, "the edit")
    assert s.cad.idle(20)
    # Server side: the finger meshes grew by 10 mm (0.01 m) along the finger; the palm did not.
    grew = s.cad.last_vertices["middle"][:, 1].max() - before["middle"][:, 1].max()
    assert grew == pytest.approx(0.010, abs=1e-5)
    assert np.array_equal(s.cad.last_vertices["palm"], before["palm"])
    wait_for(lambda: not np.array_equal(screenshot(page), shot_before), 10, "the page to redraw")


def test_preset_sets_every_slider(page, studio):
    select_option(page, "preset", "v7")
    s = session(studio)
    wait_for(lambda: s.history.current == PRESETS["v7"], 10, "preset v7")
    for title, names in GROUPS:
        open_folder(page, title)
        for name in names:
            spec = next(p for p in PARAMETERS if p.name == name)
            thumb = slider_thumb(page, title, s.editor.sliders[name].label)
            wait_for(lambda t=thumb, n=name: shows(t, getattr(PRESETS["v7"], n)), 10,
                     f"slider {name} [{spec.unit}] at v7's value")


def test_undo_redo(page, studio):
    s = session(studio)
    select_option(page, "preset", "v5")
    wait_for(lambda: s.history.current == PRESETS["v5"], 10, "preset v5")
    field = number_field(page, "Palm", "width [mm]")
    field.fill("70")
    field.press("Enter")
    wait_for(lambda: s.history.current.palm_width == 70, 10, "the edit")
    page.get_by_text("undo", exact=True).click()
    wait_for(lambda: s.history.current == PRESETS["v5"], 10, "undo")
    thumb = slider_thumb(page, "Palm", "width [mm]")
    wait_for(lambda: shows(thumb, 84), 10, "the slider back at 84")
    page.get_by_text("redo", exact=True).click()
    wait_for(lambda: s.history.current.palm_width == 70, 10, "redo")


def test_export_stl_zip_reloads_watertight(page, studio):
    with page.expect_download() as info:
        page.get_by_text("STL parts (zip)", exact=True).click()
    data = open(info.value.path(), "rb").read()
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        names = sorted(zf.namelist())
        assert names == sorted(f"{p}.stl" for p in ("palm", "index", "middle", "ring",
                                                    "thumb", "housing"))
        for n in names:
            mesh = trimesh.load(io.BytesIO(zf.read(n)), file_type="stl")
            assert mesh.is_watertight, n
    assert info.value.suggested_filename.endswith("_parts.zip")


def test_export_3mf_and_design_json(page, studio):
    with page.expect_download() as info:
        page.get_by_text("3MF (all parts)", exact=True).click()
    scene = trimesh.load(info.value.path(), file_type="3mf")
    assert len(scene.geometry) == 6 and all(m.is_watertight for m in scene.geometry.values())
    with page.expect_download() as info:
        page.get_by_text("download design JSON", exact=True).click()
    doc = json.loads(open(info.value.path()).read())
    assert doc["schema_version"] == 1
    assert doc["parameters"] == session(studio).history.current.parameters()


def watch_toasts(page) -> None:
    """Record the text of every toast the page shows from now on, as it changes (not of
    those already shown)."""
    page.evaluate("""() => {
        window.__toasts = new Set();
        const old = new Set(document.querySelectorAll('.mantine-Notification-root'));
        const seen = () => document.querySelectorAll('.mantine-Notification-root')
            .forEach(n => { if (!old.has(n)) window.__toasts.add(n.textContent); });
        if (window.__toastObserver) window.__toastObserver.disconnect();
        window.__toastObserver = new MutationObserver(seen);
        window.__toastObserver.observe(document.body,
            {childList: true, subtree: true, characterData: true});
    }""")


def toasts(page) -> list[str]:
    return page.evaluate("() => [...window.__toasts]")


def test_bad_upload_shows_only_the_error_and_changes_nothing(page, studio, tmp_path):
    before = session(studio).history.current
    bad = tmp_path / "bad.json"
    doc = PRESETS["v6"].to_json()
    doc["parameters"]["palm_width"] = 500
    bad.write_text(json.dumps(doc))
    watch_toasts(page)
    page.locator("input[type=file]").set_input_files(str(bad))
    page.locator(".mantine-Notification-root", has_text="is out of range").first.wait_for(
        timeout=30000)
    assert "'palm_width' = 500 is out of range; allowed range [69, 99] mm" in page.content()
    # Its "Uploading bad.json" toast is taken down, and never said "uploaded successfully".
    page.locator(".mantine-Notification-root", has_text="Uploading bad.json").wait_for(
        state="detached", timeout=30000)
    assert session(studio).history.current == before
    assert not [t for t in toasts(page) if "uploaded successfully" in t], toasts(page)
    assert [t for t in toasts(page) if "Uploading bad.json" in t]  # (the watch saw it)
    good = tmp_path / "good.json"
    good.write_text(json.dumps(PRESETS["v6"].to_json()))
    page.locator("input[type=file]").set_input_files(str(good))
    page.locator(".mantine-Notification-root", has_text="uploaded successfully").first.wait_for(
        timeout=30000)  # a file that loads keeps viser's toast
    assert session(studio).history.current == PRESETS["v6"]


def test_a_number_typed_out_of_range_is_set_to_the_bound_and_said(page, studio):
    s = session(studio)
    select_option(page, "preset", "v5")
    wait_for(lambda: s.history.current == PRESETS["v5"], 10, "preset v5")
    watch_toasts(page)
    field = number_field(page, "Phalanges", "proximal [mm]")
    field.click()
    field.press("Control+a")
    field.press_sequentially("80", delay=100)
    field.press("Enter")  # the field keeps its focus, and showed 80 before
    page.locator(".mantine-Notification-root", has_text="set to 55 mm").first.wait_for(
        timeout=30000)
    wait_for(lambda: s.history.current.proximal_length == 55, 10, "the clamp")
    wait_for(lambda: field.input_value() == "55", 10, "the field at the bound")
    said = toasts(page)
    assert any("'proximal_length' = 80 is out of range; allowed range [35, 55] mm; set to "
               "55 mm" in t for t in said), said
    assert not [t for t in said if "Design not changed" in t], said
    # Typing a valid number passes through an out-of-range one (8 on the way to 80): silent.
    watch_toasts(page)
    field = number_field(page, "Palm", "width [mm]")
    field.click()
    field.press("Control+a")
    field.press_sequentially("80", delay=100)
    field.press("Tab")
    wait_for(lambda: s.history.current.palm_width == 80, 10, "the edit")
    for timer in list(s.editor._clamps.values()):  # the clamp of 8 decides: nothing to say
        timer.join(10)
    assert field.input_value() == "80"
    assert not [t for t in toasts(page) if "palm_width" in t or "not changed" in t]


def test_tabs_have_their_own_editor(page, studio):
    s = session(studio)
    select_option(page, "preset", "v5")
    wait_for(lambda: s.history.current.name == "v5", 10, "preset v5")
    other = page.context.new_page()
    other.goto(f"http://127.0.0.1:{studio.port}")
    other.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
    wait_for(lambda: len(studio.sessions) == 2, 30, "the second tab's session")
    select_option(other, "preset", "v3")

    def names() -> list[str]:
        return sorted(t.history.current.name for t in studio.sessions.values())

    wait_for(lambda: names() == ["v3", "v5"], 10, f"v3 in the other tab, v5 here: {names()}")
    other.close()
    wait_for(lambda: len(studio.sessions) == 1, 10, "the other tab's session to close")


def test_physics_preview_poses_follow_the_grasp_slider(page, studio):
    s = session(studio)
    physics = s.physics
    assert physics.idle(30)
    model, data = physics.model, physics.data
    tip = model.site("index_tip").id
    before = data.site_xpos[tip].copy()
    open_folder(page, "Physics preview")
    field = number_field(page, "Physics preview", "grasp")
    field.fill("1")
    field.press("Enter")
    # the index tip sweeps several cm as the finger closes, in frames sent to the page
    wait_for(lambda: np.linalg.norm(physics.data.site_xpos[tip] - before) > 0.03
             and physics.frames_sent > 10, 30, "the finger to close")


def test_play_moves_the_object_and_reports_the_episode(page, studio):
    s = session(studio)
    physics = s.physics
    open_folder(page, "Physics preview")
    select_option(page, "object", "board x1")
    assert physics.idle(30)
    open_folder(page, "Play policy")
    select_option(page, "policy", "scripted grasp")
    page.get_by_text("play", exact=True).click()
    page.get_by_text("Episode 1:", exact=False).first.wait_for(timeout=60000)
    # While it plays, the button says stop and shows the stop icon.
    page.locator("button:has(svg.icon-tabler-player-stop)").get_by_text(
        "stop", exact=True).wait_for(timeout=5000)
    player = physics.player
    assert player.episodes >= 1
    # Episode 1's line (kept until the next one ends; by now the board may be back at rest
    # for episode 2): the scripted grasp lifted the board several cm.
    line = player.result.content
    assert "succeeded at 0.00 N" in line
    assert float(re.search(r"lift (-?[\d.]+) cm\)", line)[1]) > 3.0, line
    # The page names the planner's grasp the episode runs (board x1: a kept grasp of v5).
    page.get_by_text("in the planner's trial", exact=False).first.wait_for(timeout=5000)
    page.get_by_text("stop", exact=True).click()
    wait_for(lambda: not player.playing, 10, "the player to stop")
    page.locator("button:has(svg.icon-tabler-player-play)").get_by_text(
        "play", exact=True).wait_for(timeout=5000)


def test_evaluate_in_background_plots_s_of_f(page, studio):
    s = session(studio)
    panel = s.evaluate
    open_folder(page, "Evaluate (AUC of S(F))")
    select_option(page, "eval policy", "scripted grasp")
    select_option(page, "goals per level", "2")
    page.get_by_text("evaluate design", exact=True).click()
    # The progress line says how long is left.
    page.get_by_text(" left.", exact=False).first.wait_for(timeout=60000)
    # The tab stays live while the child process runs: the editor still answers.
    field = number_field(page, "Palm", "width [mm]")
    field.fill("86")
    field.press("Enter")
    page.get_by_text("M = ", exact=False).first.wait_for(timeout=120000)
    # Measured on the design before the edit: the results say so.
    assert panel.stale
    page.get_by_text("Stale:", exact=False).first.wait_for(timeout=5000)
    doc = panel.last
    assert doc is not None and len(doc["curve"]) == 31
    assert doc["episodes"] == 18 * 31 * 2
    assert doc["curve"][0]["success"] > doc["curve"][-1]["success"]
    assert panel.plot.visible
    assert session(studio).history.current.palm_width == 86

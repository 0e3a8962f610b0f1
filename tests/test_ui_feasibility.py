"""The CLI's feasibility rule in the studio: a design whose fingers overlap (v5 with index x = 8,
middle x = 20) is said beside the placement sliders and marked in the print report, export
asks first ("export anyway", the CLI's --allow-overlap) and evaluation is refused."""

from __future__ import annotations

import dataclasses
import io
import zipfile

import pytest
from conftest import browser
from ws_helpers import wait_for

from studio.design import PRESETS
from studio.geometry.interference import interference
from studio.geometry.parts import build_parts, print_orientation
from studio.geometry.report import report
from studio.ui.app import Studio
from studio.ui.cad_view import report_markdown
from studio.ui.feasibility import placement_notes

BAD = dataclasses.replace(PRESETS["v5"], index_x=8.0, middle_x=20.0, name="custom")


def test_the_notes_name_the_pair_the_volume_and_the_way_apart():
    notes = placement_notes(BAD, interference(BAD))
    assert notes["ring"] == notes["thumb"] == ""
    # Middle sits 12 mm further along x than index: index goes down in x, middle up.
    assert notes["index"] == ("Overlaps middle by 11099 mm3 at rest (middle is 12.0 mm away "
                              "in x): lower index x or raise middle x, or turn their yaws "
                              "apart.")
    assert notes["middle"].startswith("Overlaps index by 11099 mm3 at rest (index is 12.0 mm "
                                      "away in x): raise middle x or lower index x")
    assert placement_notes(PRESETS["v5"], interference(PRESETS["v5"])) == {
        f: "" for f in ("index", "middle", "ring", "thumb")}


def test_the_print_report_marks_the_pair():
    parts = build_parts(BAD)
    text = report_markdown(report(BAD, {n: print_orientation(n, s, BAD)
                                        for n, s in parts.items()}))
    rows = {line.split("|")[1].strip(): line for line in text.splitlines() if "|" in line}
    assert rows["index"].endswith("| ✘ overlaps middle |")
    assert rows["middle"].endswith("| ✘ overlaps index |")
    assert rows["ring"].endswith("| ✔ |") and rows["palm"].endswith("| ✔ |")


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    st = Studio(port=0, runs_dir=None)
    yield st
    st.stop()


def _type(page, folder: str, label: str, value: float) -> None:
    from studio.ui.browser import number_field, open_folder

    open_folder(page, folder)
    field = number_field(page, folder, label)
    field.fill(f"{value:g}")
    field.press("Enter")


@browser
def test_an_overlapping_design_is_said_at_the_sliders_export_asks_and_evaluate_refuses(studio):
    from studio.ui.browser import close_notifications, headless_page, panel_folder

    with headless_page(f"http://127.0.0.1:{studio.port}", 1400, 900) as page:
        page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
        wait_for(lambda: len(studio.sessions) == 1, what="the tab's session")
        (s,) = studio.sessions.values()
        close_notifications(page)
        _type(page, "Index placement", "x [mm]", 8)
        _type(page, "Middle placement", "x [mm]", 20)
        wait_for(lambda: s.history.current.parameters() == BAD.parameters(), timeout=30,
                 what="the typed design")
        assert s.cad.idle(60)

        # Beside the sliders, in the folders of both fingers; and one yellow notice.
        index = panel_folder(page, "Index placement")
        index.get_by_text("Overlaps middle by 11099 mm3 at rest", exact=False).wait_for(
            timeout=30000)
        assert "lower index x or raise middle x" in index.inner_text()
        middle = panel_folder(page, "Middle placement")
        assert "Overlaps index by 11099 mm3" in middle.inner_text()
        assert "Overlaps" not in panel_folder(page, "Ring placement").inner_text()
        page.get_by_text("Fingers overlap", exact=True).first.wait_for(timeout=10000)
        report_text = panel_folder(page, "Print report").inner_text()
        assert "✘ overlaps middle" in report_text and "✘ overlaps index" in report_text

        # Export asks first: no download, a reason, and the explicit "export anyway".
        downloads: list[object] = []
        page.on("download", downloads.append)
        page.get_by_text("STL parts (zip)", exact=True).click()
        anyway = page.get_by_text("export anyway (fingers overlap)", exact=True)
        anyway.wait_for(timeout=30000)
        export = panel_folder(page, "Export").inner_text()
        assert "Not exported:" in export and "fingers index and middle overlap" in export
        assert "--allow-overlap" in export
        page.wait_for_timeout(1000)
        assert downloads == []
        with page.expect_download(timeout=60000) as info:
            anyway.click()
        with zipfile.ZipFile(io.BytesIO(open(info.value.path(), "rb").read())) as zf:
            assert "index.stl" in zf.namelist()
        assert not anyway.is_visible()

        # Evaluate refuses, with the CLI's line.
        page.get_by_text("evaluate design", exact=True).click()
        folder = panel_folder(page, "Evaluate (AUC of S(F))")
        folder.get_by_text("Cannot evaluate:", exact=False).wait_for(timeout=60000)
        text = folder.inner_text()
        assert ("design 'custom' is infeasible: fingers index and middle overlap by 11099 mm3 "
                "at rest") in text and "move their bases or yaws apart" in text
        assert s.evaluate is not None and s.evaluate._proc is None  # no child process

        # Apart again: the notes go, export sends at once.
        _type(page, "Index placement", "x [mm]", PRESETS["v5"].index_x)
        _type(page, "Middle placement", "x [mm]", PRESETS["v5"].middle_x)
        wait_for(lambda: not s.editor.overlap_notes["index"].visible, timeout=30,
                 what="the note gone")
        page.wait_for_timeout(800)
        assert "Overlaps" not in panel_folder(page, "Index placement").inner_text()

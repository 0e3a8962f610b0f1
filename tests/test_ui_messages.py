"""Messages where the eye is, in Debian's Chromium: a typed value set to its bound is said at
the field; Play says what happened (here: an object not lifted) and its result is marked
stale once another design is loaded; the play button shows the stop icon while it plays."""

from __future__ import annotations

import pytest
from conftest import skip_without_chromium
from ws_helpers import wait_for

from studio.ui.app import Studio
from studio.ui.browser import (
    close_notifications,
    headless_page,
    number_field,
    open_folder,
    panel_folder,
    select_option,
)

skip_without_chromium()
pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def studio():
    st = Studio(port=0, runs_dir=None)
    yield st
    st.stop()


@pytest.fixture(scope="module")
def page(studio):
    with headless_page(f"http://127.0.0.1:{studio.port}", 1400, 900) as page:
        page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
        close_notifications(page)
        yield page


def session(studio):
    wait_for(lambda: len(studio.sessions) == 1, what="the tab's session")
    return next(iter(studio.sessions.values()))


def test_a_value_set_to_its_bound_is_said_at_the_field(page, studio):
    s = session(studio)
    field = number_field(page, "Phalanges", "proximal [mm]")
    field.fill("80")
    field.press("Enter")
    wait_for(lambda: s.editor.field_notes["Phalanges"].visible, timeout=10, what="the note")
    folder = panel_folder(page, "Phalanges")
    folder.get_by_text("Set to the nearest allowed value:", exact=False).wait_for(timeout=10000)
    assert "parameter 'proximal_length' = 80 is out of range; allowed range [35, 55] mm; " \
           "set to 55 mm" in folder.inner_text()
    assert "out of range" not in panel_folder(page, "Design file").inner_text()
    # The next edit takes the note away.
    page.get_by_text("undo", exact=True).click()
    wait_for(lambda: not s.editor.field_notes["Phalanges"].visible, timeout=10,
             what="the note gone")


def _play_one(page, s, policy: str, force: float) -> str:
    player = s.physics.player
    open_folder(page, "Play policy")
    select_option(page, "policy", policy)
    select_option(page, "speed", "4x")
    field = number_field(page, "Play policy", "force [N]")
    field.fill(f"{force:g}")
    field.press("Enter")
    wait_for(lambda: float(player.force.value) == force, timeout=10, what="the force")
    before = player.episodes
    page.get_by_role("button", name="play", exact=True).click()
    wait_for(lambda: player.playing, timeout=30, what="playing")
    # While it plays the button reads stop and carries the stop icon.
    assert player.button.label == "stop" and player.button.icon == "player-stop"
    wait_for(lambda: player.episodes > before, timeout=240, what="an episode's end")
    page.get_by_role("button", name="stop", exact=True).click()
    wait_for(lambda: not player.playing, timeout=10, what="stopped")
    assert player.button.icon == "player-play"
    folder = panel_folder(page, "Play policy")
    folder.get_by_text(f"Episode {player.episodes}:", exact=False).wait_for(timeout=10000)
    return folder.inner_text()


def test_play_says_what_happened_and_goes_stale_on_another_design(page, studio):
    s = session(studio)
    select_option(page, "preset", "v5")
    assert s.physics.idle(60)
    open_folder(page, "Physics preview")
    select_option(page, "object", "sphere x1")
    assert s.physics.idle(60)
    text = _play_one(page, s, "hold still", 0.0)
    assert "failure (not lifted when the force came on at 3 s)" in text
    assert "Stale" not in text
    # Another design loaded: the result stays, marked stale, as Evaluate marks its results.
    select_option(page, "preset", "v7")
    folder = panel_folder(page, "Play policy")
    folder.get_by_text("Stale:", exact=False).wait_for(timeout=10000)
    assert "played on v5 before the design changed; play again" in folder.inner_text()
    assert "not lifted when the force came on" in folder.inner_text()
    select_option(page, "preset", "v5")  # back to the design it was played on: fresh
    wait_for(lambda: not s.physics.player.stale, timeout=10, what="fresh again")
    page.wait_for_timeout(500)
    assert "Stale:" not in folder.inner_text()


"""What changed, visibly: each gallery card says what its design changed from its seed (the
three largest changes in mm or deg, the fingertip if it changed), computed by
`studio.search.changes.seed_changes`; checked on numbers and on the shipped demo in Chromium."""

from __future__ import annotations

import dataclasses

import pytest
from conftest import browser
from ws_helpers import wait_for

from studio.design import PRESETS
from studio.search.changes import seed_changes
from studio.ui.gallery import seed_of


def test_the_largest_changes_first_in_their_units_and_the_fingertip():
    v5 = PRESETS["v5"]
    design = dataclasses.replace(v5, ring_x=v5.ring_x + 2.0, middle_yaw=v5.middle_yaw - 3.5,
                                 palm_width=v5.palm_width + 0.5,
                                 index_y=v5.index_y - 1.25, fingertip="rounded")
    said = seed_changes(design.parameters(), v5.parameters(), "v5")
    assert [c.name for c in said.changes] == ["middle_yaw", "ring_x", "index_y", "palm_width"]
    assert said.differ == 5 and said.parameters == 20
    assert said.describe() == ("from v5: middle yaw -3.5 deg, ring x +2.0 mm, index y -1.2 mm, "
                               "fingertip flat → rounded; 5 of 20 parameters differ")
    assert seed_changes(v5.parameters(), v5.parameters(), "v5").describe() == \
        "the seed v5 itself"


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    from studio.search.demo import install_demo
    from studio.ui.app import Studio

    runs = tmp_path_factory.mktemp("runs")
    assert install_demo(runs)
    st = Studio(port=0, runs_dir=runs, physics=False)
    yield st
    st.stop()


def _demo_snapshot(tmp_path):
    """The shipped demo run as the gallery reads it (from a copy: opening writes)."""
    import shutil

    from studio.search.demo import shipped_demos
    from studio.search.store import RunStore

    (demo,) = shipped_demos()
    shutil.copytree(demo, tmp_path / demo.name)
    with RunStore.open(tmp_path / demo.name) as store:
        return store.snapshot(demo.name)


@browser
def test_a_gallery_card_names_its_changes_from_its_seed(studio, tmp_path):
    from studio.ui.browser import headless_page, open_runs_window

    with headless_page(f"http://127.0.0.1:{studio.port}", 1400, 900) as page:
        page.get_by_text("Print report", exact=True).wait_for(timeout=60000)
        wait_for(lambda: len(studio.sessions) == 1, what="the tab's session")
        open_runs_window(page)
        page.get_by_text("Gallery", exact=True).first.click()
        # what the demo's best card must say, from its data (the README's tour says it too)
        snap = _demo_snapshot(tmp_path)
        best = snap.elites[0]
        said = seed_changes(best.parameters, seed_of(best, snap).parameters,
                            seed_of(best, snap).name).describe()
        page.get_by_text(f"rank 1 · M {best.score:.1f} %", exact=False).first.wait_for(
            timeout=60000)
        card = page.get_by_text(f"changed {said}", exact=False).first
        card.wait_for(timeout=10000)
        # A seed's card has no such line; every other card of the top 6 has one.
        (s,) = studio.sessions.values()
        cards = [c for c in s.runs.gallery._cards if c.elite is not None]
        for c in cards:
            assert ("**changed**" in c.content) == (c.elite.kind != "seed"), c.elite.name


def test_the_thumbnail_draws_the_seeds_outline_over_the_design():
    import numpy as np

    from studio.ui.thumbnails import render_thumbnail, thumb_key

    v5 = PRESETS["v5"]
    moved = dataclasses.replace(v5, ring_x=v5.ring_x + 2.0, middle_length=v5.middle_length - 5)
    plain = render_thumbnail(moved)
    diff = render_thumbnail(moved, outline=v5)

    def red(img):  # the outline's colour, or blended half with its neighbours at least
        d = img.astype(int)
        return (d[..., 0] - d[..., 1] > 60) & (d[..., 0] - d[..., 2] > 60)

    assert red(plain).sum() == 0 and red(diff).sum() > 300  # the outline, and only with a seed
    # Where the outline runs off the design's silhouette, the change is visible: red pixels on
    # the background beyond the fingertips, 5 mm shorter.
    background = np.all(plain == plain[0, 0], axis=-1)
    assert (red(diff) & background).sum() > 20
    assert thumb_key(moved.parameters()) != thumb_key(moved.parameters(), v5.parameters())

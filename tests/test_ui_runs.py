"""Runs panel, live gallery, compare and progress: searches launched from the studio, in a real
browser (Playwright driving Debian's Chromium headless), and the store reads behind them."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import wait_for

from studio.bench.gallery import add_synthetic_design, synthetic_run
from studio.design import PRESETS, HandDesign
from studio.search.lock import is_running
from studio.search.runner import stop_run
from studio.search.store import RunStore
from studio.ui.browser import open_runs_window
from studio.ui.thumbnails import THUMB_SIZE, design_hash, render_thumbnail, thumbnail

# ---- store reads and thumbnails (no browser) -------------------------------------------------


@pytest.fixture(scope="module")
def big_run(tmp_path_factory):
    """A synthetic run store of 500 designs (made-up scores; the schema of a real run)."""
    return synthetic_run(tmp_path_factory.mktemp("runs500") / "big", 500)


def test_snapshot_ranks_the_pool_and_tracks_progress(big_run):
    with RunStore.open(big_run, readonly=True) as reader:
        snap = reader.snapshot()
    with RunStore.open(big_run) as store:
        pool = store.pool()
        designs = store.designs()
    assert snap.status == "finished" and snap.designs_evaluated == 500
    assert snap.pool_size == len(pool) == int(designs.in_pool.sum())
    # ranked by M, best first, ties by id: the store's own top-k of the pool
    with RunStore.open(big_run) as store:
        top = store.top(10, pool_only=True)
    assert [e.id for e in snap.elites[:10]] == top.id.tolist()
    assert all(a.auc >= b.auc for a, b in zip(snap.elites, snap.elites[1:]))
    # progress: running best of all scores, running median of the pool, pool size, steps
    auc = designs.auc.to_numpy()
    p = snap.progress
    assert p.evaluated.tolist() == list(range(1, 501))
    assert np.array_equal(p.best, np.maximum.accumulate(auc))
    for k in (0, 1, 7, 250, 499):
        upto = designs.iloc[: k + 1]
        assert p.median[k] == pytest.approx(np.median(upto.auc[upto.in_pool == 1]))
        assert p.pool[k] == upto.in_pool.sum()
    assert p.env_steps[-1] == designs.env_steps.sum() == snap.env_steps


def test_thumbnail_renders_the_design_and_is_cached(tmp_path):
    v3, v7 = render_thumbnail(PRESETS["v3"]), render_thumbnail(PRESETS["v7"])
    assert v3.shape == (THUMB_SIZE[1], THUMB_SIZE[0], 3) and v3.dtype == np.uint8
    background = np.all(v3 == v3[0, 0], axis=-1)
    assert 0.1 < 1 - background.mean() < 0.8  # the hand covers part of the image
    assert np.abs(v3.astype(int) - v7).mean() > 3  # another hand, another picture
    params = PRESETS["v3"].parameters()
    first = thumbnail(tmp_path, params)
    cached = tmp_path / "thumbnails" / f"{design_hash(params)}.png"
    assert cached.is_file()
    assert np.array_equal(thumbnail(tmp_path, params), first)  # read back, not re-rendered
    assert design_hash(params) == design_hash(dict(reversed(list(params.items()))))


def test_progress_plots_count_designs_in_whole_numbers_and_show_the_top_label(big_run):
    import viser

    from studio.ui.progress_plots import ProgressPlots

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        plots = ProgressPlots(server)  # type: ignore[arg-type]  # a server has the same .gui
        with RunStore.open(big_run, readonly=True) as reader:
            plots.show(reader.snapshot())
        for plot in (plots.auc, plots.pool, plots.steps):
            x_axis = plot.axes[0]
            assert all(float(i).is_integer() for i in x_axis["incrs"]), plot.title
            assert plot.padding is not None and plot.padding[0] >= 12  # half a label's height
        assert all(float(i).is_integer() for i in plots.pool.axes[1]["incrs"])
        assert plots.points == 500
    finally:
        server.stop()


# ---- the browser -----------------------------------------------------------------------------
def test_new_search_form_sets_the_margin_and_the_confirmed_and_validated_counts(tmp_path):
    """The New search form carries tune_margin, K and V into the config it launches, takes
    each budget's values when the budget changes, and 100 points means every stone below q."""
    from ws_helpers import open_tab

    from studio.errors import SearchError
    from studio.search.config import SearchConfig
    from studio.ui.app import Studio

    studio = Studio(port=0, runs_dir=tmp_path / "runs")
    try:
        with open_tab(studio) as (_conn, session):
            form = session.runs
            form.budget.value = "standard"
            form._budget_defaults("standard")
            std = SearchConfig.for_budget("standard")
            assert (form.tune_margin.value, form.K.value, form.V.value) == (
                std.transfer.tune_margin, std.confirm_top, std.validate_top) == (0.0, 10, 5)
            assert (form.q.value, form.theta.value) == (0.0, 0.1)  # search v2's standard
            form.tune_margin.value, form.K.value, form.V.value = 0.5, 6.0, 2.0
            form.algorithm.value = "bo"
            config = form.config(tmp_path / "runs" / "r")
            assert config.algorithm == "bo" and config.race and config.repair
            assert (config.transfer.tune_margin, config.confirm_top, config.validate_top,
                    config.validated_top) == (0.5, 6, 2, 2)
            form.tune_margin.value = 100.0
            assert form.config(tmp_path / "runs" / "r").transfer.tune_margin is None
            form._budget_defaults("quick")  # quick: no margin, K 3, V 0
            assert (form.tune_margin.value, form.K.value, form.V.value) == (100.0, 3, 0)
            form.K.value = -1
            with pytest.raises(SearchError, match="confirm_top = -1"):
                form.config(tmp_path / "runs" / "r")
    finally:
        studio.stop()


def _label(page, label):
    return page.locator(f"xpath=//label[normalize-space(text())='{label}']").first


def field(page, label):
    """The input of the control labelled `label`."""
    return page.locator(f"xpath=//label[normalize-space(text())='{label}']"
                        f"/ancestor::div[2]//input").first


def set_field(page, studio, label, value):
    """Type `value` into the control labelled `label` and wait until the server has it."""
    f = field(page, label)
    f.fill(str(value))
    f.press("Enter")
    uuid = _label(page, label).get_attribute("for")  # (viser's label is for its handle's uuid)
    handles = [h for s in list(studio.sessions.values())
               if (h := s.client.gui._gui_input_handle_from_uuid.get(uuid)) is not None]
    assert len(handles) == 1, f"{label}: {len(handles)} handles"
    handle = handles[0]
    wait_for(lambda: handle.value == type(handle.value)(value), 10, f"{label} = {value!r}")


def card_button(page, design_name, button):
    """The `button` of the gallery card whose heading names design `design_name`."""
    return page.locator(f"xpath=//p[strong and code[normalize-space(.)='{design_name}']]"
                        f"/parent::div/following-sibling::div[1]"
                        f"//button[normalize-space(.)='{button}']").first


def tab(page, name):
    """Open the runs window's tab `name`."""
    page.get_by_text(name, exact=True).first.click()
    page.locator("[role=tab][aria-selected=true]", has_text=name).first.wait_for(timeout=10000)


def runs_panel(studio, k=0):
    """The runs panel of the k-th tab (once the tab's session is registered)."""
    wait_for(lambda: len(studio.sessions) > k, 30, f"tab {k}")
    return list(studio.sessions.values())[k].runs


def run_status(folder):
    with RunStore.open(folder) as store:
        return store.summary()["status"]


def test_gallery_of_a_500_design_store_shows_the_best_and_follows_commits(big_run, open_browser):
    # (before the tests that hold a browser open for the whole module)
    from studio.ui.app import Studio
    from studio.ui.browser import select_option

    studio = Studio(port=0, runs_dir=big_run.parent, physics=False)
    try:
        with open_browser(f"http://127.0.0.1:{studio.port}") as page:
            open_runs_window(page)
            tab(page, "Gallery")
            select_option(page, "show top", "12")
            with RunStore.open(big_run) as store:
                top = store.top(12, pool_only=True)
            for rank, row in enumerate(top.itertuples(), start=1):
                page.get_by_text(f"rank {rank} · M {row.auc:.1f} %", exact=False).first.wait_for(
                    timeout=20000)
            panel = runs_panel(studio)
            assert [e.id for e in panel.gallery.shown] == top.id.tolist()
            assert panel.progress.points == 500
            # a new best design committed to the store becomes #1, no reload
            with RunStore.open(big_run) as store:
                rid = add_synthetic_design(store, 9999, 99.5, np.random.default_rng(5))
            page.get_by_text("rank 1 · M 99.5 %", exact=False).first.wait_for(timeout=10000)
            assert panel.gallery.shown[0].id == rid
            assert [e.id for e in panel.gallery.shown[1:]] == top.id.tolist()[:11]
            wait_for(lambda: panel.progress.points == 501, 5, "the progress plots")
            evaluated, best, median = panel.progress.auc.data
            assert len(evaluated) == 501 and best[-1] == 99.5
            # its confirmation scores it far lower: it leaves the cards, and the best design
            # confirmed at its screened M reads "confirmed" with its SE
            first = top.iloc[0]
            with RunStore.open(big_run) as store:
                store.set_confirmed(rid, {"auc": 10.0, "auc_se": 0.8, "success_at_zero": 0.2,
                                          "per_goal": [9.0, 11.0], "goals": 2, "seed": 0})
                store.set_confirmed(int(first.id), {
                    "auc": float(first.auc), "auc_se": 1.25, "success_at_zero": 0.5,
                    "per_object": {"ring": 77.0}, "per_goal": [first.auc - 1, first.auc + 1],
                    "goals": 2, "seed": 0})
            page.get_by_text(f"rank 1 · M {first.auc:.1f} % ± 1.2 confirmed · design "
                             f"{first.id}", exact=False).first.wait_for(timeout=10000)
            page.get_by_text("per object M [%]: ring 77", exact=False).first.wait_for(
                timeout=10000)
            assert [e.id for e in panel.gallery.shown] == top.id.tolist()
            assert "screened" in panel.gallery._cards[1].content
            assert "2 confirmed;" in panel.gallery.header.content
            wait_for(lambda: panel.progress.auc.data[1][-1] == first.auc, 5,
                       "the progress plots by the ranking score")
    finally:
        studio.stop()


def test_a_slider_move_opens_no_store_and_hashes_no_file(tmp_path, monkeypatch, open_browser):
    """With 20 runs in the folder, moving a slider rebuilds the policy menus from the
    watcher's snapshots: no store is opened and no policy file hashed on the UI's threads."""
    import threading

    from studio.search import store as store_mod
    from studio.ui.app import Studio
    from studio.ui.browser import number_field

    for k in range(20):
        synthetic_run(tmp_path / f"run{k:02d}", 12)
    calls: list[str] = []
    real_open, real_sha = store_mod.RunStore.open.__func__, store_mod.sha256_file

    def counted_open(cls, *args, **kwargs):
        calls.append(f"open on {threading.current_thread().name}")
        return real_open(cls, *args, **kwargs)

    def counted_sha(path):
        calls.append(f"sha256 on {threading.current_thread().name}")
        return real_sha(path)

    monkeypatch.setattr(store_mod.RunStore, "open", classmethod(counted_open))
    monkeypatch.setattr(store_mod, "sha256_file", counted_sha)
    studio = Studio(port=0, runs_dir=tmp_path)
    try:
        assert studio.runs is not None
        wait_for(lambda: len(studio.runs.snapshots()) == 20, 60, "20 runs read")
        with open_browser(f"http://127.0.0.1:{studio.port}") as page:
            page.wait_for_function("document.querySelectorAll('[role=slider]').length > 5")
            # the sliders show before the tab's session is registered (the end of connect)
            wait_for(lambda: len(studio.sessions) == 1, 30, "the tab's session")
            (session,) = studio.sessions.values()
            wait_for(lambda: session.cad.idle(0.1), 60, "the first CAD build")
            watcher_calls = len(calls)
            assert watcher_calls >= 20  # the watcher itself opened every store
            told = threading.Event()
            tell = session.design_changed

            def told_panels(design):
                tell(design)
                if design.proximal_length == 50:
                    told.set()

            monkeypatch.setattr(session, "design_changed", told_panels)
            field = number_field(page, "Phalanges", "proximal [mm]")
            field.fill("50")
            field.press("Enter")
            assert told.wait(30), "the panels were not told of the slider's design change"
            # and what they queued has run
            assert session.cad.idle(60) and session.physics.idle(60)
        on_ui = [c for c in calls[watcher_calls:] if not c.endswith("runs-watch")]
        assert on_ui == []
    finally:
        studio.stop()


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    """One tiny-trained expert (v5), used for both seeds of the runs below."""
    from studio.learn.trainer import train_design

    path = tmp_path_factory.mktemp("experts") / "v5.pt"
    train_design(PRESETS["v5"], path, "tiny")
    return path


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    yield folder
    for run in folder.iterdir():  # never leave a search running after the tests
        if (run / "run.sqlite").exists():
            stop_run(run, wait_s=60)


@pytest.fixture(scope="module")
def launched(runs_dir, tiny_policy, open_browser):
    """A studio whose first tab launched a tiny search `t1` from the Runs tab."""
    from studio.ui.app import Studio
    from studio.ui.browser import close_notifications

    studio = Studio(port=0, runs_dir=runs_dir)
    try:
        with open_browser(f"http://127.0.0.1:{studio.port}") as page:
            open_runs_window(page)
            close_notifications(page)
            yield studio, page, tiny_policy
    finally:
        _stop_once(studio)


def unescaped(markdown: str) -> str:
    """Panel markdown without md_escape's backslashes (the text the page shows)."""
    return markdown.replace("\\", "")


def _stop_once(studio):
    if not getattr(studio, "_test_stopped", False):
        studio._test_stopped = True
        studio.stop()


def test_bad_search_config_shows_one_error_and_launches_nothing(launched, runs_dir):
    studio, page, policy = launched
    set_field(page, studio, "run name", "bad")
    set_field(page, studio, "xi", 0)
    page.get_by_text("launch search", exact=True).click()
    page.get_by_text("Search not launched", exact=False).first.wait_for(timeout=5000)
    panel = runs_panel(studio)
    assert "xi = 0" in unescaped(panel.message.content)
    assert "must be a normalized distance in (0, 4.36]" in unescaped(panel.message.content)
    set_field(page, studio, "xi", 0.5)
    set_field(page, studio, "pool JSON", '[{"design": "v5", "policy": 3}]')
    page.get_by_text("launch search", exact=True).click()
    wait_for(lambda: "initial_pool[0].policy = 3; expected a file path or null" in
             unescaped(panel.message.content), 10, "the pool's error")
    set_field(page, studio, "pool JSON", f'[{{"design": "v5", "policy": "{runs_dir}/none.pt"}}]')
    page.get_by_text("launch search", exact=True).click()
    page.get_by_text("does not exist", exact=False).first.wait_for(timeout=10000)
    set_field(page, studio, "run name", "../escape")
    page.get_by_text("launch search", exact=True).click()
    wait_for(lambda: "run name '../escape' is not allowed" in unescaped(panel.message.content),
             10, "the run name's error")
    assert list(runs_dir.iterdir()) == []  # nothing was created


def test_launch_a_run_see_its_elites_live_load_and_export_one(launched, runs_dir):
    studio, page, policy = launched
    set_field(page, studio, "run name", "t1")
    from studio.ui.browser import select_option

    select_option(page, "budget", "tiny")
    set_field(page, studio, "N", 12)  # long enough to outlive the tab that starts it
    set_field(page, studio, "q [%]", -1)  # every stone joins the pool
    # Pool JSON from the browser may name files in the runs folder (or studio/policies/experts) only.
    inside = runs_dir / "t1-seed.pt"
    inside.write_bytes(policy.read_bytes())
    set_field(page, studio, "pool JSON", json.dumps([{"design": "v3", "policy": str(inside)},
                                             {"design": "v5", "policy": str(inside)}]))
    page.get_by_text("launch search", exact=True).click()
    page.get_by_text("Run t1 started", exact=False).first.wait_for(timeout=30000)
    folder = runs_dir / "t1"
    assert (folder / "run.sqlite").is_file()
    tab(page, "Gallery")
    # The two seeds show first; the first stone the run commits appears without a reload.
    page.get_by_text("c1s1", exact=True).first.wait_for(timeout=240000)
    panel = runs_panel(studio)
    shown = panel.gallery.shown
    assert any(e.name == "c1s1" for e in shown)
    assert [e.score for e in shown] == sorted((e.score for e in shown), key=lambda m: -(m or -1))
    wait_for(lambda: all(c.thumb is not None for c in panel.gallery._cards if c.elite),
               30, "thumbnails")
    assert any(p.suffix == ".png" for p in (folder / "thumbnails").iterdir())
    # load the stone into the editor from its card
    stone = next(e for e in shown if e.name == "c1s1")
    card_button(page, "c1s1", "load").click()
    session = next(iter(studio.sessions.values()))
    wait_for(lambda: f"Loaded design {stone.id} into the editor" in
               panel.gallery_message.content, 10, "the loaded design")
    assert session.history.current.name == f"t1-d{stone.id}-c1s1"
    assert session.history.current == HandDesign.from_parameters(stone.parameters)
    assert session.editor.sliders["palm_width"].value == stone.parameters["palm_width"]
    # play and evaluate offer (and select) the stone's own policy first
    own = f"own policy of design {stone.id} (run t1)"
    wait_for(lambda: session.physics.player.policy_menu.value == own, 10, "play's policy")
    assert session.physics.player.policy_menu.options[0] == own
    assert session.evaluate.policy_menu.options[0] == own
    assert session.evaluate.policy_menu.value == own
    assert "Play and Evaluate offer its own policy first" in panel.gallery_message.content
    # export it from its card (the run goes on: a card can re-rank between finding its
    # button and the click, which then exports the design now on that card: click again)
    for _ in range(3):
        with page.expect_download(timeout=60000) as info:
            card_button(page, "c1s1", "STL").click()
        if info.value.suggested_filename == f"t1-d{stone.id}-c1s1_parts.zip":
            break
    assert info.value.suggested_filename == f"t1-d{stone.id}-c1s1_parts.zip"
    with zipfile.ZipFile(io.BytesIO(Path(info.value.path()).read_bytes())) as zf:
        assert len(zf.namelist()) == 6
        for n in zf.namelist():
            assert trimesh.load(io.BytesIO(zf.read(n)), file_type="stl").is_watertight, n
    for _ in range(3):
        with page.expect_download(timeout=60000) as info:
            card_button(page, "c1s1", "MJCF").click()
        if f"-d{stone.id}-" in info.value.suggested_filename:
            break
    with zipfile.ZipFile(io.BytesIO(Path(info.value.path()).read_bytes())) as zf:
        assert {"hand.xml", "scene.xml"} <= set(zf.namelist())


def test_compare_two_elites_and_play_both(launched):
    studio, page, _ = launched
    panel = runs_panel(studio)
    shown = panel.gallery.shown
    tab(page, "Gallery")
    page.get_by_role("button", name="A", exact=True).nth(0).click()
    wait_for(lambda: "is A in" in panel.gallery_message.content, 10, "design A")
    a_message = panel.gallery_message.content
    page.get_by_role("button", name="B", exact=True).nth(2).click()
    wait_for(lambda: "is B in" in panel.gallery_message.content, 10, "design B")
    tab(page, "Compare")
    a, b = panel.compare.picked()
    # the run goes on and may re-rank the cards meanwhile: check against what was picked
    assert a_message == f"Design {a.id} is A in the Compare tab."
    assert panel.gallery_message.content == f"Design {b.id} is B in the Compare tab."
    assert a.id != b.id and {a.id, b.id} <= {e.id for e in panel.gallery.shown} | {
        e.id for e in shown}
    differ = [n for n in a.parameters if a.parameters[n] != b.parameters[n]]
    assert f"{len(differ)} of 20 parameters differ" in panel.compare.summary.content
    for n in differ:
        assert f"| {n}" in panel.compare.diff.content
    forces, sa, sb = panel.compare.plot.data
    # the run's own grid (benchmark v3: 31 levels to 30 N)
    assert len(forces) == 31 and np.isfinite(sa).all() and np.isfinite(sb).all()
    page.get_by_text("play A and B together", exact=True).click()
    page.get_by_text("Episode 1 at 0.00 N", exact=False).first.wait_for(timeout=60000)
    player = panel.compare.player
    assert [s.label for s in player.sides] == ["A", "B"]
    assert all(s.episodes >= 1 for s in player.sides) and player.frames_sent > 10
    # each side's line names the planner grasp its residual's script ran
    assert all(s.grasp for s in player.sides)
    assert all(f"**{s.label}** {s.last} with grasp" in player.summary() for s in player.sides)
    page.get_by_text("stop playing", exact=True).click()
    wait_for(lambda: not player.playing, 10, "playback to stop")


def test_seed_a_new_run_with_an_edited_elite(launched, runs_dir, monkeypatch):
    from studio.search.store import sha256_file
    from studio.ui.browser import number_field

    studio, page, policy = launched
    panel = runs_panel(studio)
    session = next(iter(studio.sessions.values()))
    if not any(e for e in panel.gallery.shown):  # run alone: no earlier test left a run
        synthetic_run(runs_dir / "seeded", 5)
    tab(page, "Gallery")
    wait_for(lambda: len(panel.gallery.shown) > 0, 60, "an elite in the gallery")
    page.get_by_role("button", name="load", exact=True).first.click()
    wait_for(lambda: "Loaded design" in panel.gallery_message.content, 10, "a loaded elite")
    width = number_field(page, "Palm", "width [mm]")
    width.fill("80")
    width.press("Enter")
    wait_for(lambda: session.history.current.palm_width == 80, 30, "the edit")
    edited = session.history.current
    # an edited design starts from the expert of its nearest seed (here: the tiny expert,
    # so that the test does not depend on the shipped experts)
    monkeypatch.setattr("studio.policies.experts.nearest_seed_policy",
                        lambda design, **_: policy)
    tab(page, "Runs")
    for label, handle, value in (("pool: v3", panel.pool_v3, False),
                                 ("pool: v5", panel.pool_v5, False),
                                 ("pool: editor design", panel.pool_editor, True)):
        field(page, label).click(force=True)
        wait_for(lambda h=handle, v=value: h.value == v, 10, label)
    set_field(page, studio, "pool JSON", "")
    set_field(page, studio, "run name", "t2")
    set_field(page, studio, "N", 1)
    page.get_by_text("launch search", exact=True).click()
    wait_for(lambda: "t2" in panel.message.content and "..." not in panel.message.content,
               60, "the launch")
    assert "Run **t2** started" in panel.message.content, panel.message.content
    folder = runs_dir / "t2"
    with RunStore.open(folder) as store:
        seeds = store.pool()
        config = store.meta("config")
    assert len(seeds) == 1 and seeds.kind.iloc[0] == "seed"
    assert HandDesign.from_parameters(seeds.parameters.iloc[0]) == edited
    assert seeds.policy_sha256.iloc[0] == sha256_file(policy)
    assert config["initial_pool"] == [{"design": str(folder.resolve() / "editor_design.json"),
                                       "policy": str(policy)}]
    wait_for(lambda: run_status(folder) != "stopped", 60, "run t2 to start")
    stop_run(folder, wait_s=120)  # free the cores for the tests below
    assert not is_running(folder)


def test_two_tabs_share_the_run_which_outlives_tabs_and_server(launched, runs_dir):
    from studio.ui.app import Studio
    from studio.ui.browser import select_option

    studio, page, _ = launched
    folder = runs_dir / "t1"
    tab(page, "Runs")
    select_option(page, "run", "t1")  # this tab launched t2 last, and follows it
    wait_for(lambda: runs_panel(studio).selected == "t1", 10, "t1 selected")
    context = page.context
    other = context.new_page()
    other.goto(f"http://127.0.0.1:{studio.port}")
    open_runs_window(other)
    assert len(studio.sessions) == 2
    first, second = runs_panel(studio, 0), runs_panel(studio, 1)
    wait_for(lambda: "| t1 |" in second.table.content and "| t2 |" in second.table.content,
             30, "both runs in the new tab's table")  # (its runs watcher reads them first)
    select_option(other, "run", "t1")
    wait_for(lambda: second.selected == "t1", 10, "t1 selected in the second tab")
    tab(other, "Gallery")
    other.get_by_text("rank 1 · M", exact=False).first.wait_for(timeout=10000)
    wait_for(lambda: [e.id for e in second.gallery.shown] == [
        e.id for e in first.gallery.shown], 5, "both tabs to show the same elites")
    # closing the tab that launched it does not stop the run: it goes on to its next design
    with RunStore.open(folder) as store:
        evaluated = store.summary()["designs_evaluated"]
    page.close()
    wait_for(lambda: len(studio.sessions) == 1, 10, "the tab to close")

    def went_on() -> bool:
        with RunStore.open(folder) as store:
            summary = store.summary()
        return summary["designs_evaluated"] > evaluated or summary["status"] != "running"

    wait_for(went_on, 240, "the run's next design")
    status = run_status(folder)
    assert status in ("running", "finished"), status
    if status == "running":  # stop it from the other tab; it ends at a stone boundary
        tab(other, "Runs")
        other.get_by_text("stop run", exact=True).click()
        wait_for(lambda: not is_running(folder), 180, "the run to stop")
        status = run_status(folder)
        assert status in ("stopped", "finished"), status
    with RunStore.open(folder) as store:
        top = store.top(3, pool_only=True)
    other.close()
    _stop_once(studio)
    # a new server on the same runs folder shows the run and its gallery again
    again = Studio(port=0, runs_dir=runs_dir, physics=False)
    try:
        fresh = context.new_page()
        fresh.goto(f"http://127.0.0.1:{again.port}")
        open_runs_window(fresh)
        fresh.get_by_text(status, exact=True).first.wait_for(timeout=10000)
        select_option(fresh, "run", "t1")
        tab(fresh, "Gallery")
        fresh.get_by_text(f"rank 1 · M {top.score.iloc[0]:.1f} %", exact=False).first.wait_for(
            timeout=10000)
        panel = runs_panel(again)
        assert [e.id for e in panel.gallery.shown[:3]] == top.id.tolist()
        if status == "stopped":  # resume it from the new server, then stop it again
            tab(fresh, "Runs")
            fresh.get_by_text("resume run", exact=True).click()
            wait_for(lambda: is_running(folder), 60, "the run to resume")
            fresh.get_by_text("running", exact=True).first.wait_for(timeout=10000)
            fresh.get_by_text("stop run", exact=True).click()
            wait_for(lambda: not is_running(folder), 180, "the resumed run to stop")
            with RunStore.open(folder) as store:
                assert store.summary()["status"] in ("stopped", "finished")
                assert store.integrity_check() == []
        fresh.close()
    finally:
        again.stop()


def test_serve_refuses_a_runs_dir_that_is_a_file(cli, tmp_path):
    target = tmp_path / "runs"
    target.write_text("not a folder")
    res = cli("serve", "--runs-dir", str(target), "--port", "1")
    assert res.returncode == 2
    assert f"--runs-dir {str(target)!r} is not a folder" in res.stderr

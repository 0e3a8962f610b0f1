"""The default view of a tab: the control panel's order, the same in every tab however many came
before (server side and in Debian's Chromium), and a first view that shows both the CAD and
the physics preview beside the open control panel, with the runs window collapsed."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import viser.transforms as tf
from conftest import browser, settled_screenshot, wait_for
from ws_helpers import open_tab

from studio.ui.layout import TOP_LEVEL, panel_order
from studio.ui.mj_meshes import body_meshes
from studio.ui.physics_view import SIM_OFFSET

SHOWN = list(TOP_LEVEL)
"""The top-level elements as the page shows them."""


# (`studio`, the module's server with an empty runs folder: tests/conftest.py)


def top_level(session) -> list[tuple[float, str]]:
    """(order, name) of every top-level element of a tab's control panel, server side."""
    root = session.client.gui._container_handle_from_uuid["root"]
    out = []
    for handle in root._children.values():
        label = getattr(handle, "label", None)
        out.append((handle.order, "title" if label is None else label))
    return sorted(out)


def test_every_top_level_element_takes_its_order_from_the_table(studio):
    for _ in range(3):  # a few tabs, one after another, each with the counter further on
        with open_tab(studio) as (_conn, session):
            elements = top_level(session)
            assert [name for _, name in elements] == list(TOP_LEVEL)
            assert all(order == panel_order(name) for order, name in elements)
    with pytest.raises(KeyError, match="'Try' has no place in the control panel; add it to "
                                       "studio.ui.layout.TOP_LEVEL"):
        panel_order("Try")


# ---- the browser ----------------------------------------------------------------------------
def _open(page, url: str) -> list[str]:
    """Load the studio in `page` and read its control panel's order once it is complete."""
    from studio.ui.browser import top_level_order

    page.goto(url)
    page.get_by_text("Print report", exact=True).wait_for(timeout=60000)
    page.get_by_text("Evaluate (AUC of S(F))", exact=True).wait_for(timeout=60000)
    return top_level_order(page)


def test_eight_tabs_one_after_another_show_the_same_panel_order(studio, open_browser):
    url = f"http://127.0.0.1:{studio.port}"
    with open_browser("about:blank") as page:
        first = _open(page, url)
        assert first == SHOWN
        for k in range(2, 9):
            other = page.context.new_page()
            order = _open(other, url)
            assert order == first, f"tab {k}"
            if k < 8:
                other.close()  # (the counter viser numbers elements with goes on regardless)
        assert order.index("Design") < order.index("Physics preview") < order.index("Play policy")
        assert len(studio.sessions) == 2


def _project(camera, points: np.ndarray, canvas: dict) -> np.ndarray:
    """Page pixels (x, y) of world `points` [m] seen by a tab's camera (OpenCV convention)."""
    R = tf.SO3(np.asarray(camera.wxyz)).as_matrix()
    p = (points - np.asarray(camera.position)) @ R  # camera frame: x right, y down, z ahead
    f = canvas["height"] / 2 / np.tan(camera.fov / 2)
    return np.stack([canvas["x"] + canvas["width"] / 2 + f * p[:, 0] / p[:, 2],
                     canvas["y"] + canvas["height"] / 2 + f * p[:, 1] / p[:, 2]], axis=1)


def _changed_columns(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Page x of every pixel column that differs between two screenshots."""
    changed = np.abs(a - b).sum(axis=-1) > 30
    return np.nonzero(changed)[1]


def test_the_default_view_shows_the_cad_and_the_preview_beside_the_open_panel(studio,
                                                                             open_browser):
    from studio.ui.browser import canvas_left, open_runs_window

    with open_browser(f"http://127.0.0.1:{studio.port}", 1500, 950) as page:
        page.get_by_text("Print report", exact=True).wait_for(timeout=60000)
        wait_for(lambda: len(studio.sessions) == 1, what="the tab's session")
        (s,) = studio.sessions.values()
        assert s.cad.idle(60) and s.physics.idle(60)
        wait_for(lambda: s.physics.mirror is not None, what="the preview")
        wait_for(lambda: canvas_left(page) > 0, what="the runs window's placement")
        settled_screenshot(page, still=1.0)  # the first view drawn
        canvas = page.locator("canvas").first.bounding_box()
        panel = page.evaluate("""() => {
            const d = [...document.querySelectorAll('.mantine-Paper-root')].find(p =>
                p.firstElementChild && p.firstElementChild.textContent.trim() === 'Design');
            const r = d.parentElement.getBoundingClientRect();
            return {x: r.x, y: r.y, width: r.width, height: r.height};
        }""")
        # The runs window starts as a rail of its tab names; the canvas has the rest.
        assert 0 < canvas["x"] < 60 and canvas["x"] + canvas["width"] == 1500
        left, right = canvas["x"], panel["x"]
        assert right > 1000  # the control panel is open on the right

        # Projected, the CAD and the preview (every mesh of it) lie left of the panel.
        cad = np.concatenate(list(s.cad.last_vertices.values()))
        m, d = s.physics.model, s.physics.data
        sim = np.concatenate([
            mesh.vertices @ tf.SO3(d.xquat[body]).as_matrix().T + d.xpos[body]
            for body, items in body_meshes(m, world_extent=0.16).items()  # as SceneMirror
            for mesh, _ in items]) + np.asarray(SIM_OFFSET)
        for name, points in (("CAD", cad), ("physics preview", sim)):
            uv = _project(s.client.camera, points, canvas)
            assert uv[:, 0].min() > left and uv[:, 0].max() < right, name
            assert uv[:, 1].min() > 0 and uv[:, 1].max() < 950, name

        # On screen: hiding either changes thousands of pixels, none under the panel.
        def columns_of(hide, show) -> np.ndarray:
            shown = settled_screenshot(page)
            hide()
            hidden = settled_screenshot(page, unlike=shown)
            show()
            settled_screenshot(page, unlike=hidden)
            return _changed_columns(shown, hidden)

        def set_cad(visible: bool) -> None:
            for handle in s.cad._handles.values():
                handle.visible = visible

        sim_cols = columns_of(lambda: setattr(s.physics.root, "visible", False),
                              lambda: setattr(s.physics.root, "visible", True))
        cad_cols = columns_of(lambda: set_cad(False), lambda: set_cad(True))
        for name, cols in (("physics preview", sim_cols), ("CAD", cad_cols)):
            assert cols.size > 20000, name
            # All but a sliver: a soft shadow's fringe or an anti-aliased edge may stray a
            # few pixels into the rail (seen once after other browser tests in the process).
            lo, hi = np.percentile(cols, [0.1, 99.9])
            assert left < lo and hi < right - 5, (name, cols.min(), lo, hi, cols.max())
            assert np.mean(cols >= right) < 1e-3, name  # never under the panel

        open_runs_window(page)  # a click on a tab name opens the window
        assert canvas_left(page) > 400


def _panel_left(page) -> float:
    """Where the control panel (the container of the Design folder) starts [px]."""
    return float(page.evaluate("""() => {
        const d = [...document.querySelectorAll('.mantine-Paper-root')].find(p =>
            p.firstElementChild && p.firstElementChild.textContent.trim() === 'Design');
        return d.parentElement.getBoundingClientRect().x;
    }"""))


def _hand_inside(page, s) -> None:
    """Every corner of the CAD's and the preview's boxes projects inside the visible canvas:
    right of whatever is docked left, left of the control panel, within the height."""
    from studio.ui.app import _hand_points

    canvas = page.locator("canvas").first.bounding_box()
    points = _hand_points(s)
    assert points is not None and len(points) == 16  # both boxes: the CAD and the preview
    uv = _project(s.client.camera, points, canvas)
    left, right = canvas["x"], _panel_left(page)
    assert left < uv[:, 0].min() and uv[:, 0].max() < right, (uv[:, 0].min(), uv[:, 0].max(),
                                                              left, right)
    assert canvas["y"] < uv[:, 1].min() and uv[:, 1].max() < canvas["y"] + canvas["height"]


def _settled(page, s, framed: int) -> None:
    """Wait until the tab was framed more than `framed` times and its camera stands still."""
    wait_for(lambda: s.framer.framed > framed, timeout=60, what="framing")
    last = None
    for _ in range(40):
        page.wait_for_timeout(250)
        now = (tuple(np.round(s.client.camera.position, 4)), s.client.camera.image_width)
        if now == last:
            return
        last = now
    raise AssertionError("the camera never stood still")


@browser
@pytest.mark.parametrize("width,height", [(1000, 800), (1400, 900), (1920, 1080)])
def test_the_hand_is_framed_in_the_free_canvas_at_every_width(tmp_path, width, height):
    from studio.ui.app import Studio
    from studio.ui.browser import headless_page, open_runs_window, select_option

    # A server of its own: the module's shared tab would share its runs window and camera.
    studio = Studio(port=0, runs_dir=tmp_path / "runs")
    before = set(studio.sessions)
    with contextlib.ExitStack() as stack:
        stack.callback(studio.stop)
        page = stack.enter_context(headless_page(f"http://127.0.0.1:{studio.port}", width,
                                                 height))
        page.get_by_text("Print report", exact=True).wait_for(timeout=60000)
        wait_for(lambda: set(studio.sessions) - before, what="the tab's session")
        (s,) = [studio.sessions[k] for k in set(studio.sessions) - before]
        assert s.cad.idle(60) and s.physics.idle(60)
        wait_for(lambda: s.physics.box() is not None, what="the preview")
        _settled(page, s, 0)  # on load: framed by the later of the two builds, with both
        _hand_inside(page, s)

        # A preset change frames the new hand.
        framed = s.framer.framed
        select_option(page, "preset", "v3")
        assert s.cad.idle(60) and s.physics.idle(60)
        _settled(page, s, framed)
        _hand_inside(page, s)

        # The user looks elsewhere; "frame the hand" brings it back.
        s.client.camera.position = (0.9, -0.9, 0.9)
        page.wait_for_timeout(800)
        framed = s.framer.framed
        page.get_by_text("frame the hand", exact=True).click()
        _settled(page, s, framed)
        _hand_inside(page, s)

        # The runs window (gallery) opened beside it: the hand moves into what is left.
        framed = s.framer.framed
        open_runs_window(page)
        _settled(page, s, framed)
        _hand_inside(page, s)

"""Level poses in a real browser: Play at level poses draws the goal as a translucent ghost of
the object at the palm-frame goal moved by the palm's pose, and the page shows it there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import project, settled_screenshot, wait_for

from studio.task.definition import TaskConfig
from studio.ui.browser import open_folder, overlay_boxes, select_option
from studio.ui.goal_ghost import GHOST_OPACITY, palm_to_world
from studio.ui.physics_view import SIM_OFFSET

STUDIO_OPTIONS = {"runs_dir": None}
"""The module's studio and its tab (`studio`, `page`: tests/conftest.py): no runs panel."""
WIDTH, HEIGHT = VIEWPORT = (1400, 900)


def solid(mask: np.ndarray, r: int = 2) -> np.ndarray:
    """`mask` eroded by a (2r+1)-square: true where every pixel within r is true."""
    h, w = mask.shape
    pad = np.zeros((h + 2 * r, w + 2 * r), bool)
    pad[r:r + h, r:r + w] = mask
    out = np.ones_like(mask)
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            out &= pad[dy:dy + h, dx:dx + w]
    return out


@pytest.mark.slow
def test_play_at_level_poses_shows_the_goal_ghost_at_the_palm_frame_goal(page, studio):
    wait_for(lambda: len(studio.sessions) == 1, 60, "the tab's session")
    (s,) = studio.sessions.values()
    physics = s.physics
    assert physics is not None
    player = physics.player
    open_folder(page, "Physics preview")
    select_option(page, "object", "pen x1")
    wait_for(lambda: physics.built is not None and physics.built[1].name == "pen",
             60, "the preview of the pen")
    open_folder(page, "Play policy")
    select_option(page, "level", "poses")
    select_option(page, "pose", "vertical")  # shown once the level is poses
    # At poses only the poses experts are offered (studio/policies/experts/poses/).
    experts = [o for o in player.policy_menu.options if o.startswith("expert")]
    assert any(o.startswith("expert v5") for o in experts)
    # both trained under poses-v3, the current metric: offered without the older-metric mark
    assert experts and not any("older metric" in o for o in experts), experts
    assert all(Path(player._choices[o]).parent.name == "poses" for o in experts)
    select_option(page, "policy", "scripted grasp")
    root = np.asarray(physics.root.position)
    camera = s.client.camera
    camera.position, camera.look_at = root + (0.06, 0.38, 0.20), root + (0.01, 0.0, 0.11)
    page.get_by_role("button", name="play", exact=True).click()
    wait_for(lambda: player.episode is not None and player.episode.env.t[0] >= 3,
             60, "the episode's first frames")
    player.hold(True)  # the scene stands still while we look
    try:
        ep = player.episode
        assert ep is not None and ep.config == TaskConfig(level="poses", pose="vertical")
        ghost = player.ghost
        # Server side: the ghost is the palm-frame goal moved by the palm's pose drawn now.
        model, data = physics.model, physics.data
        site = model.site("palm_center").id
        pos, quat = palm_to_world(data.site_xpos[site], data.site_xmat[site],
                                  ep.env.goal_pos[0], ep.env.goal_quat[0])
        assert ghost.frame.name == "/sim/goal" and ghost.visible
        assert np.asarray(ghost.frame.position) == pytest.approx(pos, abs=1e-6)
        assert abs(abs(float(np.dot(ghost.frame.wxyz, quat))) - 1.0) < 1e-6
        assert ghost.meshes and all(m.opacity == GHOST_OPACITY for m in ghost.meshes)
        assert ghost.label.visible and ghost.label.text == "goal: vertical"
        page.get_by_text("Translucent ghost: the goal", exact=False).first.wait_for(timeout=10000)

        # In the page: hiding the ghost changes the pixels around where it projects. Each shot
        # waits for the view to settle; the control panel's pixels do not count, and neither
        # do thin lines: a CI run saw every edge of the scene change by its anti-aliasing
        # when the ghost was hidden, so only solid areas (5 x 5 px all changed) count.
        with_ghost = settled_screenshot(page)
        ghost.frame.visible = False
        without = settled_screenshot(page, unlike=with_ghost)
        ghost.frame.visible = True
        changed = solid(np.abs(with_ghost - without).max(axis=2) > 20)
        for x, y, w, h in overlay_boxes(page):
            changed[max(int(y), 0):int(y + h) + 1, max(int(x), 0):int(x + w) + 1] = False
        ys, xs = np.nonzero(changed)
        assert xs.size > 300, f"only {xs.size} pixels changed"
        # The hand stands still, so only the ghost's pixels changed (the label stays).
        u, v = project(camera, np.asarray(SIM_OFFSET) + pos, WIDTH, HEIGHT)
        # The pen's frame is its centre: the changed pixels centre on its projection (a
        # run gave x 192-523, y 247-293 px around (371, 270)).
        for lo, hi, at in ((xs.min(), xs.max(), u), (ys.min(), ys.max(), v)):
            assert abs(at - 0.5 * (lo + hi)) < 0.25 * (hi - lo) + 10, (lo, hi, at)
        green_minus_red = [img[ys, xs, 1] - img[ys, xs, 0] for img in (with_ghost, without)]
        greener = green_minus_red[0] > green_minus_red[1]
        assert greener.mean() > 0.9  # where it changed, the ghost made it greener
    finally:
        player.hold(False)
    page.get_by_role("button", name="stop", exact=True).click()
    wait_for(lambda: not player.playing and not player.ghost.visible, 10, "the stop")

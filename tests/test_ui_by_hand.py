"""Try by hand in a real browser: the gizmo moves the hand, the synergy closes it on the
board, the board comes up 3 cm and holds under a 0.5 N push drawn as an arrow."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import project, settled_screenshot, wait_for

from studio.model.hand import HOME
from studio.ui.browser import number_field, open_folder, select_option

STUDIO_OPTIONS = {"runs_dir": None}
"""The module's studio and its tab (`studio`, `page`: tests/conftest.py): no runs panel."""

PITCH_DOWN = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # palm vertical
OVER_BOARD = (0.009, 0.0, 0.194)  # palm centre 5.4 cm above the scissor pose [m]
AT_BOARD = (0.009, 0.0, 0.140)  # the middle of the heights that grip (docs/studio.md)


def drag(page, start: tuple[float, float], offset: tuple[float, float], hold=None) -> None:
    """Press at `start` [px], move by `offset` in 12 steps, run `hold()` and release."""
    page.mouse.move(*start)
    page.mouse.down()
    page.mouse.move(start[0] + offset[0], start[1] + offset[1], steps=12)
    if hold is not None:
        hold()
    page.mouse.up()


def fill(page, label: str, value: float) -> None:
    field = number_field(page, "Try by hand", label)
    field.fill(f"{value:g}")
    field.press("Enter")


def snapshot(hand, env, mount_q) -> str:
    """The by-hand episode's state in words (for a failure's message)."""
    cmd = hand.command()
    return (f"lift {hand.episode.lift * 100:.2f} cm, object at "
            f"{np.round(hand.episode.object_pos() * 100, 2).tolist()} cm, touching "
            f"{hand.contacts}, mount z {env.sim.state[0, mount_q[2]] * 100:.2f} cm, step "
            f"{int(env.t[0])}, command position {cmd.position} spread {cmd.spread} fingers "
            f"{cmd.fingers}, same episode {hand.episode.env is env}")


def test_board_lifted_by_hand_and_pushed(page, studio):
    wait_for(lambda: len(studio.sessions) == 1, what="the tab's session")
    (s,) = studio.sessions.values()
    physics, hand = s.physics, s.by_hand
    assert physics is not None and hand is not None
    open_folder(page, "Physics preview")
    select_option(page, "object", "board x1")
    open_folder(page, "Try by hand")
    page.get_by_role("button", name="start by hand", exact=True).click()
    wait_for(lambda: hand.active and physics.built == (hand.episode.design,
                                                         hand.episode.instance),
               what="the by-hand episode on board x1")
    assert hand.gizmo.visible
    env = hand.episode.env
    sc = env.scene
    mount_q = sc.offsets["qpos"] + sc.mount_qadr
    palm_frame = physics.mirror.frames[physics.model.body("palm").id]
    palm_before = np.array(palm_frame.position)

    # A mouse drag on the gizmo's z arrow raises the mount target; the hand follows.
    root = np.asarray(physics.root.position)
    camera = s.client.camera
    eye, look = root + (0.4, -0.3, 0.15), root + (0.0, 0.0, 0.05)
    # A loaded machine may draw the new view after the drag has begun (the press then misses
    # the arrow and orbits the view): set the view and drag again, up to 3 times.
    for attempt in range(3):
        camera.position, camera.look_at = eye, look
        settled_screenshot(page)  # the page has drawn the new view
        drag(page, project(camera, root + np.asarray(HOME) + (0, 0, 0.06)), (0, -50))
        try:
            wait_for(lambda: hand.command().position[2] > HOME[2] + 0.01, timeout=10.0,
                     what="the gizmo dragged up")
            break
        except AssertionError:
            if attempt == 2:
                raise
    wait_for(lambda: env.sim.state[0, mount_q[2]] > 0.01, what="the mount to rise")
    wait_for(lambda: palm_frame.position[2] > palm_before[2] + 0.01, what="the drawn palm")

    # A mouse drag on the board pulls it: a force toward the pointer, drawn from the grab
    # point, released with the button.
    def pulled() -> None:
        wait_for(lambda: hand.push.arrow.visible and abs(env.object_wrench()[0, :3]).max() > 0.05,
                   what="the drag's pull")
        # Held until the pull has moved the board (how far it goes per second depends on
        # how fast this machine steps the physics).
        wait_for(lambda: np.linalg.norm(hand.episode.object_pos()[:2]) > 0.008,
                 what="the pulled board to move")

    drag(page, project(camera, root + hand.episode.object_pos()), (-60, 0), hold=pulled)
    wait_for(lambda: not hand.push.arrow.visible and not env.object_wrench().any(),
               what="the pull released")
    assert np.linalg.norm(hand.episode.object_pos()[:2]) > 0.005  # the board moved

    # Reset: the board back at rest, the hand home.
    page.get_by_role("button", name="reset hand and object", exact=True).click()
    wait_for(lambda: np.linalg.norm(hand.episode.object_pos()[:2]) < 1e-6
               and hand.command().position == HOME, what="the reset")

    # The gizmo's pose, set from the server (exact numbers): palm vertical above the board.
    hand.move_mount(OVER_BOARD, PITCH_DOWN)
    # Each typed value is checked on the server, and typed again if the tab's field was
    # redrawn under the keystrokes (the panel updates its read-outs while the hand moves).
    for label, value, taken in (
            ("spread", 1, lambda: hand.command().spread == 1.0),  # index and ring open wide
            ("middle", 1, lambda: hand.command().fingers[1] == 1.0)):  # middle out of the way
        for _ in range(3):
            fill(page, label, value)
            try:
                wait_for(taken, timeout=5.0, what=f"{label} = {value}")
                break
            except AssertionError:
                continue
    wait_for(lambda: abs(env.sim.state[0, mount_q[4]] - math.pi / 2) < 0.02
               and abs(env.sim.state[0, mount_q[2]] - (OVER_BOARD[2] - 0.2)) < 0.003,
               what="the mount at the gizmo's pose")
    assert hand.command().spread == 1.0 and hand.command().fingers[1] == 1.0

    # Down, then the spread synergy scissors index and ring shut on the board.
    hand.move_mount(AT_BOARD, PITCH_DOWN)
    wait_for(lambda: abs(env.sim.state[0, mount_q[2]] - (AT_BOARD[2] - 0.2)) < 0.003,
               what="the hand down at the board")
    fill(page, "spread", -0.2)
    wait_for(lambda: hand.command().spread == pytest.approx(-0.2), what="the spread command")
    wait_for(lambda: {"index", "ring"} <= set(hand.contacts), what="index and ring on it")
    # The squeeze builds over some control steps: lift once it has had 0.3 s of episode time
    # (counted in the episode's steps, not the wall clock, which a loaded machine stretches).
    t0, settle = int(env.t[0]), round(0.3 / hand.episode.control_dt)
    wait_for(lambda: env.t[0] >= t0 + settle, what="the grip to settle")

    # Up 5.4 cm: the board comes along, at least 3 cm above its rest.
    rest = float(env.scene.rest_z[0])
    hand.move_mount(OVER_BOARD, PITCH_DOWN)
    try:
        wait_for(lambda: hand.episode.lift >= 0.03, timeout=60.0, what="the board lifted 3 cm")
    except AssertionError as e:  # say where everything was, for a failure seen only elsewhere
        raise AssertionError(f"{e}: {snapshot(hand, env, mount_q)}") from None
    assert hand.episode.object_pos()[2] >= rest + 0.03
    page.get_by_text("(lifted:", exact=False).first.wait_for(timeout=10000)

    # A push of 0.5 N sideways (+y: azimuth 90 deg), applied and drawn to scale.
    fill(page, "push [N]", 0.5)
    fill(page, "push azimuth [deg]", 90)
    fill(page, "push elevation [deg]", 0)
    page.get_by_role("button", name="push", exact=True).click()
    wait_for(lambda: hand.push.arrow.visible, what="the push arrow")
    assert hand.episode.env.object_wrench()[0] == pytest.approx([0, 0.5, 0, 0, 0, 0], abs=1e-9)
    start, end = np.asarray(hand.push.arrow.points[0], dtype=float)
    assert end - start == pytest.approx([0.0, 0.05, 0.0], abs=1e-6)  # 0.1 m per N
    at = np.asarray(hand.push.arrow.position) + start
    assert np.linalg.norm(at - hand.episode.object_pos()) < 0.005  # drawn from the board
    page.get_by_text("push 0.50 N", exact=False).first.wait_for(timeout=10000)
    t0 = int(env.t[0])  # held for 1 s of episode time under the push
    wait_for(lambda: env.t[0] >= t0 + round(1.0 / hand.episode.control_dt)
             or hand.episode.lift < 0.03, what="1 s of the push")
    assert hand.episode.lift >= 0.03, "the grasp let go under 0.5 N"

    page.get_by_role("button", name="release push", exact=True).click()
    wait_for(lambda: not hand.push.arrow.visible, what="the arrow to go")
    page.get_by_role("button", name="stop by hand", exact=True).click()
    wait_for(lambda: not hand.active and not hand.gizmo.visible, what="by hand to stop")

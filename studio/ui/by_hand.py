"""Try a grasp by hand in the physics preview: a gizmo on the mount, synergy and finger
sliders, a push on the object (`object_push`), stepped in real time."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
import viser

from studio.design import FINGERS, HandDesign
from studio.model.hand import HOME
from studio.model.objects import INSTANCES, ObjectInstance
from studio.policies.teleop import TELEOP_CONFIG, HandCommand, TeleopPolicy
from studio.ui.actions import guarded
from studio.ui.episode import LiveEpisode
from studio.ui.layout import panel_order
from studio.ui.object_push import Push, PushControl
from studio.ui.worker import LatestWorker

if TYPE_CHECKING:
    from studio.ui.physics_view import PhysicsView

__all__ = ["ByHandPanel", "touching"]

_READOUT_S = 0.2  # readout refresh period [s]
_PALM_DOWN = (1.0, 0.0, 0.0, 0.0)  # the mount's home orientation


def touching(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[str, ...]:
    """Which parts of the hand touch the object (`FINGERS` order, then `palm`), from the
    contacts of `data`'s pose (kinematics must be current; this runs collision)."""
    mujoco.mj_collision(model, data)
    obj = model.body("object").id
    hit: set[str] = set()
    for i in range(data.ncon):
        c = data.contact[i]
        a, b = int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])
        if obj not in (a, b):
            continue
        other = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b if a == obj else a) or ""
        hit.add(other.split("_", 1)[0])
    return tuple(p for p in (*FINGERS, "palm") if p in hit)


class ByHandPanel:
    """The "Try by hand" folder of one tab; drives the preview's scene while it runs.

    A `LiveEpisode` of the preview's design and object under `TELEOP_CONFIG` with a
    `TeleopPolicy` steps on the preview's sim thread (`PhysicsView.drivers`); the GUI
    callbacks only change the policy's command or the push. Start and design or object
    changes rebuild the episode on a worker thread.
    """

    def __init__(self, client: viser.ClientHandle, view: PhysicsView) -> None:
        from studio.ui.physics_view import SIM_ROOT

        self._client, self._view = client, view
        self._lock = threading.RLock()
        self.episode: LiveEpisode | None = None
        self.running = False
        self.contacts: tuple[str, ...] = ()
        """Parts of the hand touching the object at the last drawn frame."""
        self._applied: Push | None = None
        """The push the episode has (None: hand it the current one)."""
        self._next_readout = 0.0
        gui = client.gui
        with gui.add_folder("Try by hand", expand_by_default=False,
                            order=panel_order("Try by hand")):
            self.button = gui.add_button("start by hand", icon=viser.Icon.HAND_GRAB,
                                         hint="drive the hand yourself: the gizmo moves the "
                                              "mount, the sliders close the fingers")
            self.reset_button = gui.add_button("reset hand and object", icon=viser.Icon.REFRESH,
                                               disabled=True)
            self.grasp = gui.add_slider("grasp", 0.0, 1.0, 0.01, 0.0,
                                        hint="synergy: flex every finger joint")
            self.spread = gui.add_slider("spread", -1.0, 1.0, 0.01, 0.0,
                                         hint="synergy: fan index and ring out (+) or close "
                                              "them like scissors (-)")
            self.fingers = {f: gui.add_slider(f, -1.0, 1.0, 0.01, 0.0,
                                              hint=f"{f}: closure added to the grasp")
                            for f in FINGERS}
            self.push = PushControl(client, view.root, f"{SIM_ROOT}/by_hand_push",
                                    lambda: self.running)
            self.readout = gui.add_markdown("Press **start by hand**: a gizmo appears on "
                                            "the mount.")
        self.gizmo = client.scene.add_transform_controls(
            f"{SIM_ROOT}/by_hand_mount", scale=0.08, depth_test=False, position=HOME,
            wxyz=_PALM_DOWN, visible=False)

        def safe(fn: Callable[[Any], None]) -> Any:
            return guarded(client, "By hand not changed", fn, self.readout)

        self.button.on_click(safe(lambda _: self.toggle()))
        self.reset_button.on_click(safe(lambda _: self.reset()))
        for slider in (self.grasp, self.spread, *self.fingers.values()):
            slider.on_update(safe(lambda _: self._send_command()))
        self.gizmo.on_update(safe(lambda _: self._send_command()))
        view.object.on_update(safe(lambda _: self._object_changed(view.object.value)))
        view.player.button.on_click(safe(lambda _: self.stop()))  # play takes the scene
        self._builder: LatestWorker[tuple[HandDesign, ObjectInstance]] = LatestWorker(
            guarded(client, "By hand not started", self._build, self.readout), "by-hand-build")
        view.drivers.append(self)

    # ---- Panel ----------------------------------------------------------------------------
    def design_changed(self, design: HandDesign) -> None:
        """A running session restarts with the new hand (the gizmo and sliders stay)."""
        if self.running:
            self._builder.submit((design, self._view.instance))

    def close(self) -> None:
        self._builder.close()
        self.stop()

    # ---- Driver ---------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self.running and self.episode is not None

    def tick(self, dt: float) -> bool:
        """Step the episode by `dt` [s] of wall time (the sim thread); draw it."""
        view = self._view
        with self._lock:
            ep = self.episode
            if ep is None or not self.running:
                return False
            push = self.push.current()
            if push != self._applied:
                ep.push(np.asarray(push.force), push.torque(ep.object_pos()))
                self._applied = push
            ep.advance(dt)
            with view.lock:
                if view.model is None or view.data is None or view.built != (
                        ep.design, ep.instance):
                    return False  # the preview is still building this design or object
                ep.pose(view.model, view.data)
                self.contacts = touching(view.model, view.data)
                com = view.data.xipos[view.model.body("object").id].copy()
            self.push.draw(push, com)
            self.push.attach(view.mirror)
            if time.monotonic() >= self._next_readout:
                self._next_readout = time.monotonic() + _READOUT_S
                self._show(ep, push, float(com[2]))
            return True

    # ---- controls -------------------------------------------------------------------------
    def toggle(self) -> None:
        if self.running:
            self.stop()
        else:
            self.start()

    def start(self) -> None:
        """Take over the preview: the player stops and an episode is built."""
        self._view.player.stop()
        self.running = True
        self.button.label = "stop by hand"
        self.button.icon = viser.Icon.PLAYER_STOP
        self.reset_button.disabled = False
        self.readout.content = "Building the episode..."
        self._builder.submit((self._view.design, self._view.instance))

    def stop(self) -> None:
        with self._lock:
            self.running = False
            if self.episode is not None:
                self.episode.close()
            self.episode = None
        self.push.detach()
        self.button.label = "start by hand"
        self.button.icon = viser.Icon.HAND_GRAB
        self.reset_button.disabled = True
        self.gizmo.visible = False
        self.push.hide()

    def reset(self) -> None:
        """Object back at rest, hand home, sliders open, no push."""
        with self._client.atomic():
            for slider in (self.grasp, self.spread, *self.fingers.values()):
                slider.value = 0.0  # type: ignore[misc]
        self.push.clear()
        with self._lock:
            self.move_mount(HOME, _PALM_DOWN)
            if self.episode is not None:
                self.episode.reset(0, 0.0)
                self._applied = None

    def move_mount(self, position: tuple[float, float, float] | np.ndarray,
                   wxyz: tuple[float, float, float, float] | np.ndarray = _PALM_DOWN,
                   ) -> None:
        """Put the gizmo (and so the mount's target) at `position` [m] turned by `wxyz` from
        palm down, in the simulation's world frame (what a drag of the gizmo does)."""
        with self._client.atomic():
            self.gizmo.position = np.asarray(position, dtype=float)
            self.gizmo.wxyz = np.asarray(wxyz, dtype=float)
        self._send_command()

    def command(self) -> HandCommand:
        """The command the GUI shows: gizmo pose, synergies and finger sliders."""
        p, q = [float(v) for v in self.gizmo.position], [float(v) for v in self.gizmo.wxyz]
        c = [float(self.fingers[f].value) for f in FINGERS]
        return HandCommand(position=(p[0], p[1], p[2]), wxyz=(q[0], q[1], q[2], q[3]),
                           grasp=float(self.grasp.value), spread=float(self.spread.value),
                           fingers=(c[0], c[1], c[2], c[3]))

    def _send_command(self) -> None:
        cmd = self.command()
        with self._lock:
            if self.episode is not None and isinstance(self.episode.policy, TeleopPolicy):
                self.episode.policy.command(cmd)

    def _object_changed(self, label: str) -> None:
        from studio.ui.physics_view import instance_label

        instance = next(i for i in INSTANCES if instance_label(i) == label)
        if self.running:
            self._builder.submit((self._view.design, instance))

    # ---- the sim thread's part ------------------------------------------------------------
    def _build(self, item: tuple[HandDesign, ObjectInstance], _t0: float) -> None:
        design, instance = item
        if not self.running:
            return
        episode = LiveEpisode(design, instance, TeleopPolicy, 0.0, config=TELEOP_CONFIG,
                              end_when_settled=False)
        with self._lock:
            if not self.running:
                episode.close()
                return
            if self.episode is not None:
                self.episode.close()
            # The gizmo shows before the episode is published: whoever sees `active` sees it.
            self.gizmo.visible = True
            self.episode, self._applied = episode, None
            self._send_command()

    def _show(self, ep: LiveEpisode, push: Push, height: float) -> None:
        """The readout: the object's height, lift and contacts, and the push."""
        lift, need = ep.lift, TELEOP_CONFIG.lift_min
        verdict = "lifted" if lift >= need else "not lifted"
        touch = ", ".join(self.contacts) if self.contacts else "nothing"
        force = (f"push **{push.magnitude:.2f} N**" + (" (drag)" if push.at is not None else "")
                 if push.magnitude > 0 else "no push")
        text = (f"Object centre {height * 100:.1f} cm above the table, **lift "
                f"{lift * 100:.1f} cm** over its rest ({verdict}: the task needs "
                f"{need * 100:.0f} cm). Touching: {touch}; {force}.")
        if ep.done:
            text += " The hour is up: press **reset hand and object**."
        if self.readout.content != text:
            self.readout.content = text

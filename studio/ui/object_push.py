"""A push on the preview's object: a chosen force from sliders, or a mouse drag on the object;
drawn as an arrow. The by-hand panel applies it to its episode."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import viser

from studio.policies.teleop import push_direction
from studio.ui.actions import guarded
from studio.ui.scene_mirror import SceneMirror

__all__ = ["ARROW_M_PER_N", "DRAG_MAX_N", "DRAG_N_PER_M", "Push", "PushControl"]

ARROW_M_PER_N = 0.1
"""Length of the drawn push arrow per newton [m/N] (0.5 N: 5 cm)."""
DRAG_N_PER_M = 10.0
"""Force of a drag on the object per metre between the grab point and the pointer [N/m]."""
DRAG_MAX_N = 2.0
"""Largest force a push or a drag applies [N]."""


@dataclass(frozen=True)
class Push:
    """An external force on the object, world frame of the simulation."""

    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Force [N]."""
    at: tuple[float, float, float] | None = None
    """Where it acts [m] (a drag's grab point); None: at the centre of mass."""

    @property
    def magnitude(self) -> float:
        return float(np.linalg.norm(self.force))

    def torque(self, com: np.ndarray) -> np.ndarray | None:
        """Torque about the centre of mass `com` [m] (3,) of a force off it [N m] (3,);
        None for a push at the centre."""
        if self.at is None:
            return None
        return np.cross(np.asarray(self.at) - com, np.asarray(self.force))


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


class PushControl:
    """The push sliders and button (added to the GUI folder open at construction), the drag
    on the object's meshes and the arrow under `root`. `enabled()` says whether a drag
    should pull (the by-hand session runs). Thread-safe: callbacks set, the sim thread reads
    `current` and calls `draw`."""

    def __init__(self, client: viser.ClientHandle, root: viser.FrameHandle, arrow_name: str,
                 enabled: Callable[[], bool], status: Any = None) -> None:
        self._client, self._root, self._enabled = client, root, enabled
        self._lock = threading.Lock()
        self._slider = Push()
        self._drag: Push | None = None
        self._drawn: tuple[float, float, float] | None = None  # the force the arrow shows
        self._mirror: SceneMirror | None = None  # whose object meshes carry our drag callback
        gui = client.gui
        self.magnitude = gui.add_slider("push [N]", 0.0, DRAG_MAX_N, 0.05, 0.5)
        self.azimuth = gui.add_slider("push azimuth [deg]", -180.0, 180.0, 5.0, 90.0,
                                      hint="0: the way the fingers point at home (+x)")
        self.elevation = gui.add_slider("push elevation [deg]", -90.0, 90.0, 5.0, 0.0,
                                        hint="90: straight up")
        self.button = gui.add_button("push", icon=viser.Icon.ARROW_BIG_RIGHT,
                                     hint="apply the force until released; or drag the object "
                                          "with the mouse")
        self.arrow = client.scene.add_arrows(
            arrow_name, np.zeros((1, 2, 3)), (220, 40, 40), shaft_radius=0.002,
            head_radius=0.005, head_length=0.01, visible=False)
        for slider in (self.magnitude, self.azimuth, self.elevation):
            slider.on_update(guarded(client, "Push not changed", lambda _: self._follow(),
                                     status))
        self.button.on_click(guarded(client, "Push not changed", lambda _: self.toggle(),
                                     status))
        self._on_drag_guarded = guarded(client, "Drag not applied", self._on_drag, status)

    def current(self) -> Push:
        """The push to apply now: a drag in progress wins over the sliders' push."""
        with self._lock:
            return self._drag if self._drag is not None else self._slider

    def toggle(self) -> None:
        """Push with the sliders' force, or release it."""
        with self._lock:
            self._slider = Push() if self._slider.magnitude > 0 else self._slider_push()
            on = self._slider.magnitude > 0
        self.button.label = "release push" if on else "push"

    def clear(self) -> None:
        """No push, no drag."""
        with self._lock:
            self._slider, self._drag = Push(), None
        self.button.label = "push"

    def _slider_push(self) -> Push:
        f = float(self.magnitude.value) * push_direction(float(self.azimuth.value),
                                                         float(self.elevation.value))
        return Push(_vec(f))

    def _follow(self) -> None:
        with self._lock:
            if self._slider.magnitude > 0:  # a push in progress follows its sliders
                self._slider = self._slider_push()

    # ---- drag on the object ---------------------------------------------------------------
    def attach(self, mirror: SceneMirror | None) -> None:
        """Put the drag callback on the object's meshes of `mirror` (once per mirror)."""
        if mirror is None or mirror is self._mirror:
            return
        self._mirror = mirror
        for mesh in mirror.meshes.get(mirror.model.body("object").id, []):
            mesh.on_drag("left")(self._on_drag_guarded)

    def detach(self) -> None:
        """Give the object's meshes back to the camera (a left drag orbits again)."""
        mirror, self._mirror = self._mirror, None
        with self._lock:
            self._drag = None
        if mirror is None:
            return
        for mesh in mirror.meshes.get(mirror.model.body("object").id, []):
            try:
                mesh.remove_drag_callback("all")
            except RuntimeError:  # the mirror was rebuilt: its meshes are gone
                pass

    def _on_drag(self, event: viser.SceneNodeDragEvent[Any]) -> None:
        """Pull the object toward the pointer: `DRAG_N_PER_M` per metre of stretch, at most
        `DRAG_MAX_N`, at the grab point; released at the end of the drag."""
        if not self._enabled() or event.phase == "end":
            with self._lock:
                self._drag = None
            return
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.asarray(self._root.wxyz, dtype=float))
        to_sim = rot.reshape(3, 3).T  # world -> simulation frame
        grab = to_sim @ (np.asarray(event.start_position) - np.asarray(self._root.position))
        force = DRAG_N_PER_M * to_sim @ (np.asarray(event.end_position)
                                         - np.asarray(event.start_position))
        norm = float(np.linalg.norm(force))
        if norm > DRAG_MAX_N:
            force *= DRAG_MAX_N / norm
        with self._lock:
            self._drag = Push(_vec(force), _vec(grab))

    # ---- drawing (the sim thread) ---------------------------------------------------------
    def draw(self, push: Push, com: np.ndarray) -> None:
        """The arrow of `push` from where it acts (`com` [m], the object's centre of mass, for
        a slider push): its shape changes with the push, its position follows the object."""
        if push.magnitude == 0:
            self.hide()
            return
        with self._client.atomic():
            if push.force != self._drawn:
                self.arrow.points = np.array(
                    [[(0.0, 0.0, 0.0), ARROW_M_PER_N * np.asarray(push.force)]], dtype=np.float32)
                self._drawn = push.force
            self.arrow.position = com if push.at is None else np.asarray(push.at)
            self.arrow.visible = True

    def hide(self) -> None:
        if self.arrow.visible:
            self.arrow.visible = False

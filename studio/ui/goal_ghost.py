"""The goal drawn in the physics preview: a translucent green copy of the played object at the
goal pose, which the task states in the palm frame (`palm_center` site), with a label."""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh
import viser

from studio.ui.mj_meshes import body_meshes

__all__ = ["GHOST_COLOR", "GHOST_COLOR_ON_GREEN", "GHOST_OPACITY", "GoalGhost", "ghost_color",
           "object_meshes", "palm_to_world"]

GHOST_COLOR = (20, 160, 60)
"""The ghost's colour: green, apart from the hand's blues and greys and the table's brown."""
GHOST_COLOR_ON_GREEN = (200, 40, 190)
"""The ghost's colour for a green object (cross3d): magenta."""
GHOST_OPACITY = 0.35
"""The ghost's opacity: the object and the fingers stay visible through it."""
_LABEL_RISE = 0.03
"""The label sits this far above the goal [m]."""


def palm_to_world(site_pos: np.ndarray, site_mat: np.ndarray, pos: np.ndarray,
                  quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A pose in the palm frame as a world pose.

    Args:
      site_pos: the `palm_center` site's world position [m] (3,) (`data.site_xpos`).
      site_mat: its world rotation, (9,) or (3, 3) (`data.site_xmat`).
      pos: position in the palm frame [m] (3,) (`TaskEnv.goal_pos` row).
      quat: orientation in the palm frame (w, x, y, z) (4,) (`TaskEnv.goal_quat` row).

    Returns:
      World position `site_pos + R @ pos` [m] (3,) and orientation `q_site * quat` (4,),
      w >= 0.
    """
    rot = np.asarray(site_mat, dtype=float).reshape(3, 3)
    world_pos = np.asarray(site_pos, dtype=float) + rot @ np.asarray(pos, dtype=float)
    q_site, q = np.zeros(4), np.zeros(4)
    mujoco.mju_mat2Quat(q_site, rot.ravel())
    mujoco.mju_mulQuat(q, q_site, np.asarray(quat, dtype=float))
    q /= np.linalg.norm(q)
    return world_pos, q if q[0] >= 0 else -q


def ghost_color(rgb: tuple[int, ...]) -> tuple[int, int, int]:
    """The ghost's colour for an object of colour `rgb` (0-255): `GHOST_COLOR`, or
    `GHOST_COLOR_ON_GREEN` where green is the object's strongest channel."""
    r, g, b = rgb[:3]
    return GHOST_COLOR_ON_GREEN if g > r and g > b else GHOST_COLOR


def object_meshes(model: mujoco.MjModel) -> list[tuple[trimesh.Trimesh, tuple[int, ...]]]:
    """The visible geoms of body `object` as (mesh in its body frame [m], rgb 0-255): what
    the scene mirror draws of it (`body_meshes`)."""
    return body_meshes(model).get(model.body("object").id, [])


class GoalGhost:
    """Scene nodes `ROOT/goal` (a frame with the object's meshes, `ROOT/goal/g<k>`) and
    `ROOT/goal_label`, hidden until `show`. Not thread-safe: its owner serializes calls."""

    def __init__(self, client: viser.ClientHandle, root: str) -> None:
        self._client, self.root = client, root
        scene = client.scene
        self.frame = scene.add_frame(f"{root}/goal", show_axes=False, visible=False)
        self.meshes: list[viser.MeshHandle] = []
        self.label = self._add_label("goal", (0.0, 0.0, 0.0), False)

    def show(self, model: mujoco.MjModel, caption: str) -> None:
        """Draw the object of `model` (a scene with a body `object`) as the ghost, labelled
        `goal: <caption>`; it appears at the first `move`."""
        with self._client.atomic():
            for mesh in self.meshes:
                mesh.remove()
            self.meshes = [
                self._client.scene.add_mesh_simple(
                    f"{self.root}/goal/g{k}", m.vertices.astype(np.float32),
                    m.faces.astype(np.uint32), color=ghost_color(rgb), opacity=GHOST_OPACITY,
                    cast_shadow=False, receive_shadow=False)
                for k, (m, rgb) in enumerate(object_meshes(model))]
        self.caption(caption)

    def _add_label(self, text: str, position: np.ndarray | tuple[float, float, float],
                   visible: bool) -> viser.LabelHandle:
        return self._client.scene.add_label(f"{self.root}/goal_label", text,
                                            position=position, visible=visible,
                                            anchor="bottom-center", font_screen_scale=0.9)

    def caption(self, caption: str) -> None:
        """Label the ghost `goal: <caption>` (the pose of the next episode)."""
        text = f"goal: {caption}"
        if self.label.text != text:
            # A new node rather than a new text: a label's text sent while it was hidden was
            # seen not to show in Chromium until a later update.
            self.label = self._add_label(text, self.label.position, self.label.visible)

    def move(self, pos: np.ndarray, wxyz: np.ndarray) -> None:
        """Put the ghost at world pose (`pos` [m], `wxyz`) of the preview (the frame of
        `root`) and show it."""
        with self._client.atomic():
            self.frame.position = pos
            self.frame.wxyz = wxyz
            self.label.position = np.asarray(pos) + np.array([0.0, 0.0, _LABEL_RISE])
            if not self.frame.visible:
                self.frame.visible = True
                self.label.visible = True

    def hide(self) -> None:
        with self._client.atomic():
            self.frame.visible = False
            self.label.visible = False

    @property
    def visible(self) -> bool:
        return bool(self.frame.visible)

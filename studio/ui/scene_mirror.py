"""A MuJoCo model drawn in a tab's scene: one viser frame per body, named after the body
(`ROOT/<body name>`), its visible geoms as meshes; `update` moves the frames to a state."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import viser

from studio.ui.mj_meshes import body_meshes

__all__ = ["SceneMirror", "node_name"]


def node_name(model: mujoco.MjModel, body: int) -> str:
    """The scene node name of `body`: its MuJoCo name (`index_proximal`, `object`), made safe
    for a scene path; `body<id>` when it has none."""
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


class SceneMirror:
    """Draws `model` under `root` in `client`'s scene and follows `data`.

    Build it with the data at its first pose; call `update(data)` after each step (from any one
    thread) and `remove()` when done. Every change is one atomic batch for the tab.
    """

    def __init__(self, client: viser.ClientHandle, root: str, model: mujoco.MjModel,
                 data: mujoco.MjData, *, world_extent: float = 0.16) -> None:
        self._client, self.root, self.model = client, root, model
        self.frames: dict[int, viser.FrameHandle] = {}
        """Body id -> its frame."""
        self.meshes: dict[int, list[viser.MeshHandle]] = {}
        """Body id -> the meshes of its geoms (click and drag callbacks go on these)."""
        self.updates = 0
        """Pose updates sent (tests and benchmarks read it)."""
        meshes = body_meshes(model, world_extent=world_extent)
        self.box: np.ndarray | None = None
        """Bounding box (2, 3) of every mesh at the first pose, in `root`'s frame [m]."""
        if any(meshes.values()):
            world = np.concatenate([
                mesh.vertices @ _rotation(data.xquat[body]).T + data.xpos[body]
                for body, items in meshes.items() for mesh, _ in items])
            self.box = np.stack([world.min(axis=0), world.max(axis=0)])
        scene = client.scene
        with client.atomic():
            for body, items in meshes.items():
                path = f"{root}/{node_name(model, body)}"
                self.frames[body] = scene.add_frame(path, show_axes=False,
                                                    position=data.xpos[body],
                                                    wxyz=data.xquat[body])
                self.meshes[body] = [
                    scene.add_mesh_simple(f"{path}/g{k}", mesh.vertices.astype(np.float32),
                                          mesh.faces.astype(np.uint32), color=rgb)
                    for k, (mesh, rgb) in enumerate(items)]

    def update(self, data: mujoco.MjData) -> None:
        """Move every body frame to `data`'s pose (xpos, xquat: run kinematics first)."""
        with self._client.atomic():
            for body, frame in self.frames.items():
                frame.position = data.xpos[body]
                frame.wxyz = data.xquat[body]
        self.updates += 1

    def remove(self) -> None:
        """Take the model's nodes out of the scene."""
        with self._client.atomic():
            for frame in self.frames.values():
                frame.remove()
        self.frames, self.meshes = {}, {}


def _rotation(wxyz: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(wxyz, dtype=float))
    return out.reshape(3, 3)

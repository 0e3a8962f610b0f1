"""Draw the named goal poses of level `poses` and a place start, offscreen with MuJoCo.

`pen_<pose>.png`, one per pose of `studio.task.poses.POSES`: the v5 hand upright (fingers
up, the palm face turned toward the camera, table and floor hidden), fingers at their home
(straight) values, the pen (drawn yellow) at its goal pose: `POSE_CENTERS[("pen_1", pose)]`
and `pose_quat("pen", pose)`, both in the palm frame, taken to the world through the
`palm_center` site. The palm axes (x red, y green, z blue) start at the palm centre, and a
shorter copy at the pen's centre; a caption names the pose and its direction.
`place_start_v5_pen.png`: the first state of v5's place episode with the pen
(`task.place.state`): hand, pen and table. Kinematic pictures: `mj_forward`, no stepping.

Run: `python scripts/pose_pictures.py [--out DIR] [--width W --height H]`; it writes
docs/images/poses/*.png and prints the paths. Offscreen GL: MUJOCO_GL if set, else egl,
else osmesa.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "poses"
UPRIGHT = {"mount_pitch": -0.5 * math.pi}
"""Mount joint values [rad] that stand the hand up: palm +y (fingers) is world +z, palm +z
(the palm face) world +x, palm +x (index side) world +y; the palm centre stays at HOME."""
POSE_CAMERA = {"lookat": (0.0, 0.0, 0.29), "distance": 0.43, "azimuth": 225.0,
               "elevation": -30.0}
"""Free camera of the pose pictures [m, deg]: in front of the palm, from the index side."""
PLACE_CAMERA = {"distance": 0.5, "azimuth": 55.0, "elevation": -20.0}
"""Free camera of the place picture [m, deg]: hand, object and table; it looks at the point
above the table top under the object, at 0.6 times the palm centre's height."""
PEN_RGBA = (0.95, 0.75, 0.1, 1.0)
"""The pen's colour in the pose pictures (its own blue would read as the palm's z axis)."""
AXIS_LENGTH = 0.07
"""Length of the drawn palm axes [m]."""
_AXIS_RGBA = ((0.9, 0.1, 0.1, 1.0), (0.1, 0.75, 0.1, 1.0), (0.15, 0.3, 1.0, 1.0))
_DIRECTION = {"horizontal": "palm x (across the palm)",
              "tilt45": "(y - z)/sqrt 2",
              "cigarette": "palm z (the palm normal)",
              "vertical": "palm y (along the fingers)"}


def _gl_works(backend: str) -> bool:
    """True when MuJoCo can make an offscreen GL context with `backend` (tried in a child
    process: MuJoCo reads MUJOCO_GL once, at import)."""
    probe = "import mujoco; mujoco.GLContext(8, 8).make_current()"
    env = {**os.environ, "MUJOCO_GL": backend}
    try:
        return subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                              check=False, timeout=60).returncode == 0
    except subprocess.TimeoutExpired:
        return False


def _mujoco():
    """mujoco, imported with an offscreen GL: MUJOCO_GL if set, else egl, else osmesa."""
    if "MUJOCO_GL" not in os.environ:
        os.environ["MUJOCO_GL"] = "egl" if _gl_works("egl") else "osmesa"
    import mujoco

    return mujoco


def _camera(mujoco, spec: dict) -> object:
    """A free mjvCamera from `spec` (lookat [m], distance [m], azimuth and elevation [deg])."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = spec["lookat"]  # (3,) [m]
    cam.distance = spec["distance"]
    cam.azimuth = spec["azimuth"]
    cam.elevation = spec["elevation"]
    return cam


def _add_line(mujoco, scene, start: np.ndarray, end: np.ndarray, rgba, radius: float) -> None:
    """Append a capsule user geom from `start` to `end` [m] to an mjvScene. (Capsules, not
    mjGEOM_ARROW: MuJoCo draws an arrow at about half the length mjv_connector gives it.)"""
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        np.zeros(9), np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, start, end)
    scene.ngeom += 1


def _palm_axes(mujoco, renderer, data, origin: np.ndarray | None = None,
               scale: float = 1.0) -> None:
    """Draw the palm_center frame's axes (x red, y green, z blue) at the site, or at `origin`
    [m] (a copy of the palm's directions), `scale` times `AXIS_LENGTH`."""
    site = data.site("palm_center")
    rot = site.xmat.reshape(3, 3)
    start = site.xpos.copy() if origin is None else np.asarray(origin, dtype=float)
    for k in range(3):
        _add_line(mujoco, renderer.scene, start, start + scale * AXIS_LENGTH * rot[:, k],
                  _AXIS_RGBA[k], 0.003 * scale)


def _caption(pixels: np.ndarray, lines: list[str]):
    """The rendered `pixels` as a PIL image with `lines` written top left."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(pixels)
    draw = ImageDraw.Draw(img)
    size = max(8, img.height // 30)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        font = ImageFont.load_default()
    y = 6
    for line in lines:
        draw.text((9, y + 1), line, fill=(0, 0, 0), font=font)
        draw.text((8, y), line, fill=(255, 255, 255), font=font)
        y += size + 4
    return img


def _hide(model, names: tuple[str, ...]) -> None:
    for name in names:
        model.geom(name).rgba[3] = 0.0


def pose_images(width: int, height: int) -> dict[str, object]:
    """The four pen pictures, pose -> PIL image."""
    mujoco = _mujoco()
    from studio.design import PRESETS
    from studio.model.objects import get_instance
    from studio.model.scene import scene_spec
    from studio.task.pose_goals import POSE_CENTERS
    from studio.task.poses import POSE_LABELS, POSES, pose_quat

    instance = get_instance("pen", 1.0)
    spec = scene_spec(PRESETS["v5"], instance)
    sky = spec.texture("skybox")
    sky.rgb1, sky.rgb2 = [0.75, 0.78, 0.82], [0.35, 0.38, 0.42]  # a plain backdrop
    model = spec.compile()
    _hide(model, ("table", "table_body", "floor"))
    for k in range(len(instance.parts)):
        model.geom(f"object_{k}").rgba[:] = PEN_RGBA
    data = mujoco.MjData(model)
    for joint, value in UPRIGHT.items():
        data.qpos[model.joint(joint).qposadr[0]] = value
    mujoco.mj_forward(model, data)  # the palm's world pose with the hand upright
    site = data.site("palm_center")
    palm_pos, palm_rot = site.xpos.copy(), site.xmat.reshape(3, 3).copy()
    palm_quat = np.zeros(4)
    mujoco.mju_mat2Quat(palm_quat, palm_rot.ravel())
    qadr = model.joint("object_free").qposadr[0]
    cam = _camera(mujoco, POSE_CAMERA)
    opt = mujoco.MjvOption()
    out = {}
    with mujoco.Renderer(model, height, width) as renderer:
        for pose in POSES:
            quat = np.zeros(4)
            mujoco.mju_mulQuat(quat, palm_quat, pose_quat("pen", pose))
            data.qpos[qadr: qadr + 3] = palm_pos + palm_rot @ np.array(
                POSE_CENTERS[(instance.key, pose)])
            data.qpos[qadr + 3: qadr + 7] = quat
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, cam, opt)
            _palm_axes(mujoco, renderer, data)
            _palm_axes(mujoco, renderer, data, data.body("object").xpos, 0.6)
            out[pose] = _caption(renderer.render(), [
                f"pen, {POSE_LABELS[pose]}: axis along {_DIRECTION[pose]}",
                "palm axes x red (index side), y green (fingers), z blue (out of palm),",
                "at the palm centre and, shorter, at the pen centre"])
    return out


def place_image(width: int, height: int):
    """v5's place start with the pen, a PIL image."""
    mujoco = _mujoco()
    from studio.design import PRESETS
    from studio.policies.place import task_for
    from studio.task.definition import TaskConfig

    task = task_for(PRESETS["v5"], TaskConfig(level="place"), objects=["pen"], scales=[1.0])
    model = task.scene.models[0]
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, task.place.state[0],
                       mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    obj, palm = data.body("object").xpos, data.site("palm_center").xpos
    cam = _camera(mujoco, {**PLACE_CAMERA, "lookat": (obj[0], obj[1], 0.6 * palm[2])})
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, cam)
        lift = float(task.place.lift[0]) if task.place.lift is not None else float("nan")
        return _caption(renderer.render(), [
            f"place start, v5, pen: {task.place.grasp[0]}, lifted {100 * lift:.1f} cm, "
            f"held {bool(task.place.held[0])}"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    images = {f"pen_{p}.png": img for p, img in pose_images(args.width, args.height).items()}
    images["place_start_v5_pen.png"] = place_image(args.width, args.height)
    for name, img in images.items():
        path = args.out / name
        img.save(path)
        print(path)


if __name__ == "__main__":
    main()

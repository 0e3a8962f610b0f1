"""The task scene: table, floor, light, the mounted hand and one benchmark object [m].

Conventions: world z up; the table top is the plane z = 0 (infinite for contact, drawn
0.6 x 0.6 m); the floor lies `TABLE_HEIGHT` below it. The hand hangs palm-down on its mount
with the palm centre at `hand.HOME`; fingers curl down toward the table. One compiled
model per object instance (`scene_spec(design, instance)`): the object is the free body
`object` (joint `object_free`), resting at the origin at identity; the task moves it by
writing its free joint's qpos. Table-object contacts use the table's friction (priority 1).
"""

from __future__ import annotations

import mujoco

from studio.design import HandDesign
from studio.model.hand import Actuation, hand_spec
from studio.model.objects import ObjectInstance, add_object

__all__ = ["TABLE_FRICTION", "TABLE_HEIGHT", "add_scene", "scene_spec"]

TABLE_HEIGHT = 0.4
"""Height of the table top above the floor [m] (drawn only; the floor has no contact)."""
TABLE_FRICTION = (1.0, 0.005, 0.0001)
"""Table friction (sliding, torsional, rolling); it wins over the object's by priority.
Sliding 1.0: grip-taped objects on the benchmark table (the paper's real setup)."""


def add_scene(spec: mujoco.MjSpec, instance: ObjectInstance | None = None) -> mujoco.MjSpec:
    """Add table, floor, lights, camera (and the object) to `spec`, in place; returns it."""
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    spec.visual.global_.azimuth = 150.0
    spec.visual.global_.elevation = -25.0
    spec.stat.center = [0.03, 0.0, 0.1]
    spec.stat.extent = 0.4
    spec.add_texture(name="skybox", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.3, 0.5, 0.7],
                     rgb2=[0.0, 0.0, 0.0], width=512, height=3072)
    spec.add_texture(name="floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.2, 0.3, 0.4],
                     rgb2=[0.1, 0.2, 0.3], mark=mujoco.mjtMark.mjMARK_EDGE,
                     markrgb=[0.8, 0.8, 0.8], width=300, height=300)
    mat = spec.add_material(name="floor", texrepeat=[5, 5], texuniform=True, reflectance=0.2)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    world = spec.worldbody
    world.add_light(name="top", pos=[0.0, 0.0, 1.5], dir=[0.0, 0.0, -1.0], diffuse=[0.7] * 3,
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05],
                   pos=[0.0, 0.0, -TABLE_HEIGHT], material="floor", contype=0,
                   conaffinity=0)
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.3, 0.3, 0.01],
                   rgba=[0.55, 0.45, 0.35, 1.0], friction=list(TABLE_FRICTION), priority=1)
    world.add_geom(name="table_body", type=mujoco.mjtGeom.mjGEOM_BOX,
                   size=[0.3, 0.3, 0.5 * TABLE_HEIGHT - 0.001],
                   pos=[0.0, 0.0, -0.5 * TABLE_HEIGHT - 0.001], rgba=[0.45, 0.36, 0.28, 1.0],
                   contype=0, conaffinity=0, group=2)
    world.add_camera(name="overview", pos=[0.45, -0.45, 0.4], xyaxes=[0.7, 0.7, 0, -0.35, 0.35,
                                                                         0.87])
    if instance is not None:
        add_object(world, instance)
    return spec


def scene_spec(design: HandDesign, instance: ObjectInstance | None = None,
               actuation: Actuation = "joint") -> mujoco.MjSpec:
    """Hand on its mount over the table, with `instance` resting at the origin if given."""
    spec = hand_spec(design, actuation, mount=True)
    spec.modelname = f"dash_{design.name}_scene"
    return add_scene(spec, instance)

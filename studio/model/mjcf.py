"""MJCF export: `hand.xml` (the mounted hand) and `scene.xml` (includes it), Menagerie style.

Both files load with plain `mujoco.MjModel.from_xml_path` and MuJoCo's viewer, and compile to
the same model as `scene_spec` (tested). Everything is inline (the wedge tip's convex mesh is
written as vertices), so the folder needs no asset files.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from studio.atomic import replace_folder, write_bytes_atomic
from studio.design import HandDesign
from studio.errors import ExportError
from studio.model.hand import Actuation, hand_spec
from studio.model.objects import ObjectInstance
from studio.model.scene import add_scene

__all__ = ["hand_xml", "scene_xml", "write_mjcf", "write_mjcf_files"]

HAND_FILE = "hand.xml"
SCENE_FILE = "scene.xml"


def hand_xml(design: HandDesign, actuation: Actuation = "joint") -> str:
    """The mounted hand as MJCF text."""
    return hand_spec(design, actuation, mount=True).to_xml()


def scene_xml(design: HandDesign, instance: ObjectInstance | None = None,
              hand_file: str = HAND_FILE) -> str:
    """The scene as MJCF text that includes `hand_file` for the hand."""
    spec = mujoco.MjSpec()
    spec.modelname = f"dash_{design.name}_scene"
    spec.compiler.degree = False
    add_scene(spec, instance)
    text = spec.to_xml()
    head, sep, rest = text.partition(">\n")
    if not sep or not head.startswith("<mujoco"):
        raise ExportError("scene MJCF does not start with a <mujoco> element")
    return f'{head}>\n  <include file="{hand_file}"/>\n\n{rest}'


def write_mjcf(design: HandDesign, out_dir: str | Path, actuation: Actuation = "joint",
               instance: ObjectInstance | None = None) -> tuple[Path, Path]:
    """Write the folder `out_dir` holding `hand.xml` and `scene.xml`, whole or not at all;
    returns both paths.

    Both files are written into a temporary sibling folder that then takes `out_dir`'s name
    (`studio.atomic.replace_folder`): a full disk or a kill leaves no half export, and a
    previous MJCF export there stays whole until the new one replaces it. An existing
    `out_dir` holding other files is refused (replacing it would delete them)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ExportError(f"MJCF output {str(out)!r} exists and is not a folder")
    hand, scene = hand_xml(design, actuation).encode(), scene_xml(design, instance).encode()
    with replace_folder(out, lambda e: e.name in (HAND_FILE, SCENE_FILE)) as tmp:
        write_bytes_atomic(tmp / HAND_FILE, hand)
        write_bytes_atomic(tmp / SCENE_FILE, scene)
    return out / HAND_FILE, out / SCENE_FILE


def write_mjcf_files(design: HandDesign, folder: str | Path, actuation: Actuation = "joint",
                     instance: ObjectInstance | None = None) -> tuple[Path, Path]:
    """Write `hand.xml` and `scene.xml` into `folder`, a folder the caller is building whole
    itself (a temporary of `replace_folder`, a temporary directory); returns both paths."""
    folder = Path(folder)
    hand = write_bytes_atomic(folder / HAND_FILE, hand_xml(design, actuation).encode())
    scene = write_bytes_atomic(folder / SCENE_FILE, scene_xml(design, instance).encode())
    return hand, scene

"""The task level a panel plays or evaluates at: a `level` dropdown (grasp, poses) and, at
level poses, a `pose` dropdown (any: the four in turn, or one of `studio.task.poses.POSES`)."""

from __future__ import annotations

from collections.abc import Callable

import viser

from studio.task.definition import TaskConfig
from studio.task.poses import POSE_LABELS, POSES

__all__ = ["ANY_POSE", "UI_LEVELS", "LevelMenu", "pose_label", "task_config"]

UI_LEVELS: tuple[str, ...] = ("grasp", "poses")
"""The task levels the studio plays and evaluates (reorient has no UI yet)."""
ANY_POSE = "any"
"""The pose entry that cycles through the four poses, one episode (or goal) after another."""
_BY_LABEL = {POSE_LABELS[p]: p for p in POSES}


def task_config(level: str, pose_entry: str = ANY_POSE) -> TaskConfig:
    """The task rules of a level and a `pose` dropdown entry (a `POSE_LABELS` value or
    `ANY_POSE`; ignored at level grasp): `task_config("poses", "tilt 45 deg")` is
    `TaskConfig(level="poses", pose="tilt45")`. SimError names an unknown level or pose."""
    if level != "poses" or pose_entry == ANY_POSE:
        return TaskConfig(level=level)
    return TaskConfig(level=level, pose=_BY_LABEL.get(pose_entry, pose_entry))


def pose_label(config: TaskConfig, pose: int = -1) -> str:
    """What the goal of an episode is, for a label: `tilt 45 deg` (the episode's pose
    index `pose`, else the config's pose), `any pose` at poses without one, `hold` at
    level grasp (the hold at the force's onset), `position` at level reorient."""
    if config.level == "grasp":
        return "hold"
    if config.level != "poses":
        return "position"
    if pose >= 0:
        return POSE_LABELS[POSES[pose]]
    return POSE_LABELS[config.pose] if config.pose is not None else "any pose"


class LevelMenu:
    """Two dropdowns in the folder open in `gui`: `level`, and `pose`, shown at level poses
    only. `on_change` runs (on viser's callback thread) after either changes."""

    def __init__(self, gui: viser.GuiApi, on_change: Callable[[], None],
                 prefix: str = "") -> None:
        """`prefix`: put before both labels (the evaluate panel's are `eval level`, `eval
        pose`, so a page has one control of each label)."""
        self.level = gui.add_dropdown(f"{prefix}level", UI_LEVELS, initial_value="grasp",
                                      hint="grasp: hold the object at a goal position; poses: "
                                           "at a goal position and one of the paper's four "
                                           "held orientations")
        self.pose = gui.add_dropdown(f"{prefix}pose", (ANY_POSE, *POSE_LABELS.values()),
                                     initial_value=ANY_POSE, visible=False,
                                     hint="any: the four poses in turn")
        self._on_change = on_change
        self.level.on_update(lambda _: self._changed())
        self.pose.on_update(lambda _: self._on_change())

    def _changed(self) -> None:
        self.pose.visible = self.level.value == "poses"
        self._on_change()

    @property
    def value(self) -> str:
        """The level selected."""
        return str(self.level.value)

    def config(self) -> TaskConfig:
        """The task rules selected."""
        return task_config(self.value, str(self.pose.value))

    def describe(self) -> str:
        """`grasp`, `poses (any pose)` or `poses (tilt 45 deg)`: for result lines."""
        if self.value != "poses":
            return self.value
        entry = str(self.pose.value)
        return f"poses ({'any pose' if entry == ANY_POSE else entry})"

"""Level `place` (the paper's pose 6): the held starts and the scripted set-down.

`held_starts` picks every instance up with the design's own scripted grasp (its power wrap
where the planner kept one that lifts, else its best grasp), at the object's home pose, and
keeps the state after the lift and a short hold: the place episodes start there, the object
about 12 cm above the table. `task_for` builds a task of any level, with these starts at
`place`. `PlaceScript` is the scripted baseline: lower the hand until the object's centre
is `PLACE_CLEARANCE` above its rest height (by the start's measured lift), open the
fingers, raise the hand.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import mujoco
import numpy as np
from mujoco import rollout

from studio.design import HandDesign
from studio.errors import SimError
from studio.task.definition import TaskConfig
from studio.task.env import PlaceStarts, Task

if TYPE_CHECKING:
    from studio.model.hand import Actuation

__all__ = ["PLACE_CLEARANCE", "PLACE_TIMELINE", "PlaceScript", "held_starts", "task_for"]

HOLD_S = 0.5
"""Quiet hold after the scripted timeline's end before the place start is taken [s]."""
PLACE_CLEARANCE = 0.005
"""The set-down stops this much above the height the object was picked from [m]."""
PLACE_TIMELINE = (1.5, 2.0, 2.8)
"""End of the set-down's phases [s]: lower the hand, open the fingers, raise the hand."""
RISE = 0.10
"""How far the hand rises after letting go [m]."""


def _power_row(script, k: int) -> int:
    """The table row of instance k's start grasp: the best kept wrap that lifted, else the
    instance's best kept grasp."""
    rows = script.rows_of[k]
    choice = script.choices[k]
    by_label = {t.label: t for t in choice.trials}
    wraps = [r for r in rows if script.poses[r].kind == "wrap"
             and by_label[script.poses[r].label].lifted]
    if wraps:
        return max(wraps, key=lambda r: by_label[script.poses[r].label].score)
    return int(script.default[k])


def held_starts(task: Task) -> PlaceStarts:
    """The start of each of the task's instances at level place: the scripted grasp's
    pick-up and lift, then `HOLD_S` of hold, from the task's settled start (object at its
    home pose)."""
    from studio.model.hand import actuator_names
    from studio.model.objects import INSTANCES
    from studio.policies.scripted import ScriptedGrasp, finger_ctrl, timed_targets

    if task.design is None:
        raise SimError("level place needs a task of a design (task_for)")
    scene, cfg = task.scene, task.config
    script = ScriptedGrasp.plan(task.design)
    keys = [i.key for i in INSTANCES]
    out_states: list[np.ndarray] = []
    ctrls: list[np.ndarray] = []
    held: list[bool] = []
    labels: list[str] = []
    lifts: list[float] = []
    for k, (model, inst) in enumerate(zip(scene.models, scene.instances, strict=True)):
        g = keys.index(inst.name)
        row = _power_row(script, g)
        data = mujoco.MjData(model)
        dt = model.opt.timestep
        t = np.arange(int(round((script.timeline.end + HOLD_S) / dt))) * dt
        # The targets as the task applies them (per control step, the mount rate-limited).
        mount, fingers = timed_targets(script.poses[row], script.timeline, t)
        ctrl = np.zeros((t.size, model.nu))
        mode = cast("Actuation", cfg.actuation)  # TaskConfig checked it
        act = np.array([model.actuator(n).id for n in actuator_names(mode)])
        ctrl[:, act] = np.concatenate([mount, finger_ctrl(fingers, mode)], axis=1)
        with rollout.Rollout(nthread=0) as pool:
            states, sensors = pool.rollout([model], [data], scene.initial_state[k][None],
                                           ctrl[None], nstep=t.size)
        state = states[0, -1].copy()
        state[0] = 0.0  # the episode's clock starts here
        lift = float(state[scene.offsets["qpos"] + scene.object_qadr + 2] - scene.rest_z[k])
        touching = bool(sensors[0, -1, scene.sensor_adr["task_object_hand"]] > 0)
        out_states.append(state)
        ctrls.append(ctrl[-1, scene.actuator_order].copy())
        held.append(touching and lift >= cfg.lift_min)
        labels.append(script.poses[row].label)
        lifts.append(lift)
    return PlaceStarts(np.array(out_states), np.array(ctrls), np.array(held, dtype=bool),
                       tuple(labels), np.array(lifts))


def task_for(design: HandDesign, config: TaskConfig | None = None, *,
             objects: Sequence[str] | None = None,
             scales: Sequence[float] | None = None) -> Task:
    """The task of a design at any level: the one way to build one. `Task.for_design`'s
    scenes, with the held starts (`held_starts`) at level place."""
    task = Task.for_design(design, config, objects=objects, scales=scales)
    if task.config.level == "place":
        task.set_place_starts(held_starts(task))
    return task


class PlaceScript:
    """The scripted set-down of level place, per row: from the start's targets, lower the
    mount by the start's lift less `PLACE_CLEARANCE` until `PLACE_TIMELINE[0]`, open the
    fingers to the start grasp's open pose until `[1]`, raise the hand by `RISE` until
    `[2]`, then hold. Returns mount targets (B, 6) and finger joint targets (B, 16)."""

    def __init__(self, task: Task) -> None:
        from studio.model.objects import INSTANCES
        from studio.policies.scripted import ScriptedGrasp

        if task.place is None or task.design is None:
            raise SimError("the scripted set-down needs a place task (studio.policies."
                           "place.task_for)")
        self.script = ScriptedGrasp.plan(task.design)
        keys = [i.key for i in INSTANCES]
        self._row = np.zeros(len(INSTANCES), dtype=int)
        self._lower = np.zeros(len(INSTANCES))
        self._open = np.zeros((len(INSTANCES), 16))
        self._closed = np.zeros((len(INSTANCES), 16))
        lifts = (task.place.lift if task.place.lift is not None
                 else np.full(len(task.scene.instances), self.script.timeline.lift_height))
        for inst, label, lift in zip(task.scene.instances, task.place.grasp, lifts,
                                     strict=True):
            g = keys.index(inst.name)
            self._row[g] = next(r for r in self.script.rows_of[g]
                                if self.script.poses[r].label == label)
            self._lower[g] = max(0.0, float(lift) - PLACE_CLEARANCE)
            pose = self.script.poses[self._row[g]]
            self._open[g], self._closed[g] = pose.open, pose.closed

    def targets(self, index: np.ndarray, start_mount: np.ndarray, t: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Targets at time `t` (B,) [s] for instances `index` (B,) whose episode started with
        mount targets `start_mount` (B, 6)."""
        from studio.policies.scripted import smoothstep

        t1, t2, t3 = PLACE_TIMELINE
        index = np.asarray(index, dtype=int)
        mount = np.array(start_mount, dtype=float, copy=True)
        mount[:, 2] += (-self._lower[index] * smoothstep(t / t1)
                        + RISE * smoothstep((t - t2) / (t3 - t2)))
        shut = 1.0 - smoothstep((t - t1) / (t2 - t1))[:, None]
        fingers = shut * self._closed[index] + (1.0 - shut) * self._open[index]
        return mount, fingers

"""Level `poses`: the paper's named goal poses, their symmetry, episodes, script and scores."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError
from studio.model.objects import INSTANCES, get_instance, symmetry_quats
from studio.task.definition import TaskConfig
from studio.task.env import Task, TaskEnv
from studio.task.pose_goals import POSE_CENTERS
from studio.task.poses import (
    POSES,
    episode_pose,
    pose_direction,
    pose_quat,
    pose_symmetry,
)
from studio.task.rotations import quat_from_axis_angle, quat_mul, symmetric_rotation_error


def _rotate(q: np.ndarray, v) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, dtype=float), np.asarray(q, dtype=float))
    return out


def _error(obj: str, q: np.ndarray, goal: np.ndarray) -> float:
    sym = pose_symmetry(obj, symmetry_quats(get_instance(obj)))
    if sym.free:
        return 0.0
    return float(symmetric_rotation_error(q[None], goal[None], sym.symmetries, sym.axis)[0])


@pytest.mark.parametrize("obj,u", [("pen", (1, 0, 0)), ("barbell", (1, 0, 0)),
                                   ("board", (0, 0, 1)), ("ring", (0, 0, 1))])
def test_each_pose_turns_the_principal_line_onto_its_direction(obj, u):
    dirs = []
    for pose in POSES:
        d = pose_direction(obj, pose)
        np.testing.assert_allclose(_rotate(pose_quat(obj, pose), u), d, atol=1e-9)
        dirs.append(d)
    # The four poses are four different lines, at least 45 deg apart.
    for i in range(4):
        for j in range(i + 1, 4):
            assert abs(float(np.dot(dirs[i], dirs[j]))) < math.cos(math.radians(44))


def test_the_pose_error_ignores_the_lines_sign_and_the_turn_about_it():
    goal = pose_quat("pen", "horizontal")
    spun = quat_mul(goal, quat_from_axis_angle(np.array([1.0, 0, 0]), 1.1))
    flipped = quat_mul(goal, quat_from_axis_angle(np.array([0.0, 0, 1]), math.pi))
    assert _error("pen", spun, goal) < 1e-6
    assert _error("pen", flipped, goal) < 1e-6
    # The pen along the fingers is 90 deg from horizontal, 45 deg from tilt45.
    along_y = pose_quat("pen", "vertical")
    assert _error("pen", along_y, goal) == pytest.approx(math.pi / 2, abs=1e-6)
    assert _error("pen", along_y, pose_quat("pen", "tilt45")) == pytest.approx(
        math.pi / 4, abs=1e-6)
    # The board by its normal: a turn about the normal is free.
    g = pose_quat("board", "vertical")
    assert _error("board", quat_mul(g, quat_from_axis_angle(np.array([0, 0, 1.0]), 0.7)),
                  g) < 1e-6
    # cross3d keeps its cube group: three poses are one class, tilt45 is 45 deg away.
    ident = pose_quat("cross3d", "horizontal")
    assert _error("cross3d", pose_quat("cross3d", "vertical"), ident) < 1e-6
    assert _error("cross3d", pose_quat("cross3d", "tilt45"), ident) == pytest.approx(
        math.pi / 4, abs=1e-6)
    assert _error("sphere", pose_quat("pen", "tilt45"), ident) == 0.0


def test_episodes_cycle_through_the_poses_unless_one_is_chosen():
    assert [episode_pose(k, 0) for k in range(5)] == [0, 1, 2, 3, 0]
    assert [episode_pose(7, e) for e in range(4)] == [3, 0, 1, 2]
    assert {episode_pose(k, 0, "vertical") for k in range(6)} == {POSES.index("vertical")}
    with pytest.raises(SimError, match="allowed: horizontal, tilt45, cigarette, vertical"):
        episode_pose(0, 0, "upside-down")


def test_the_config_checks_the_pose_and_names_it_in_the_metric_version():
    assert TaskConfig(level="poses").metric_version.startswith("poses-v3:")
    assert TaskConfig(level="poses", pose="cigarette").metric_version.endswith(
        ",pose-cigarette")
    with pytest.raises(SimError, match="needs level 'poses'"):
        TaskConfig(level="grasp", pose="vertical")
    with pytest.raises(SimError, match="goal pose 'sideways' is unknown"):
        TaskConfig(level="poses", pose="sideways")


def test_every_instance_and_pose_has_a_fixed_goal_centre():
    assert set(POSE_CENTERS) == {(i.key, p) for i in INSTANCES for p in POSES}
    for centre in POSE_CENTERS.values():
        assert all(math.isfinite(v) and abs(v) < 0.2 for v in centre)


def test_a_poses_episode_draws_the_pose_goal_and_keeps_the_force_of_the_grasp_level():
    design = PRESETS["v5"]
    poses_task = Task.for_design(design, TaskConfig(level="poses"), objects=["pen"],
                                 scales=[1.0])
    grasp_task = Task.for_design(design, TaskConfig(), objects=["pen"], scales=[1.0])
    keys = np.arange(8)
    with TaskEnv(poses_task, np.zeros(8, int), 0.5, keys=keys, auto_reset=False) as env, \
            TaskEnv(grasp_task, np.zeros(8, int), 0.5, keys=keys, auto_reset=False) as ref:
        assert env.pose.tolist() == [0, 1, 2, 3, 0, 1, 2, 3]
        for r in range(8):
            name = POSES[env.pose[r]]
            np.testing.assert_allclose(env.goal_quat[r], pose_quat("pen", name))
            centre = np.asarray(POSE_CENTERS[("pen_1", name)])
            assert np.all(np.abs(env.goal_pos[r] - centre) <= 0.01 + 1e-12)
        # The same start and force direction as the grasp level: paired episodes.
        np.testing.assert_allclose(env.object_wrench(), ref.object_wrench())
        np.testing.assert_allclose(env.sim.state, ref.sim.state)
        # At the start the pen lies on the table, far from every pose: no success.
        assert not env.terms().success.any()


def test_the_goal_pose_planner_picks_grasps_that_hold_the_pose():
    from studio.policies.scripted import POSE_ROT_TOL, ScriptedGrasp, pose_errors

    script = ScriptedGrasp.plan(PRESETS["v5"], level="poses")
    keys = [i.key for i in INSTANCES]

    def chosen(key: str, pose: str):
        k = keys.index(key)
        row = script.pose_rows[k][POSES.index(pose)]
        trials = script.choices[k].trials
        i = [t.label for t in trials].index(script.poses[row].label)
        return script.poses[row], trials[i], pose_errors(INSTANCES[k], trials)[
            i, POSES.index(pose)]

    pose, trial, err = chosen("pen_1", "cigarette")
    assert pose.kind == "scissor" and trial.lifted and err < POSE_ROT_TOL
    pose, trial, err = chosen("barbell_1", "horizontal")
    assert pose.kind == "wrap" and trial.lifted and err < POSE_ROT_TOL
    pose, trial, err = chosen("pen_1", "tilt45")
    assert pose.label == "scissor pitch45" and trial.lifted and err < POSE_ROT_TOL
    # The scripted controller runs that row for that pose.
    k = keys.index("pen_1")
    assert script.pick(np.array([k, k]), pose=np.array([2, 1])).tolist() == [
        script.pose_rows[k][2], script.pose_rows[k][1]]


@pytest.mark.slow
def test_the_scripted_v5_is_a_real_baseline_on_every_pose():
    from studio.policies.builtin import ScriptedPolicy
    from studio.task.metric import evaluate

    task = Task.for_design(PRESETS["v5"], TaskConfig(level="poses"))
    ev = evaluate(task, ScriptedPolicy(task), goals=4, forces=[0.0, 0.5, 1.0])
    assert set(ev.per_pose) == set(POSES)
    for name, row in ev.per_pose.items():
        assert row["success_at_zero"] >= 0.2, name
    # Four goals: every instance runs each pose once, so the poses average to M.
    assert np.mean([r["auc"] for r in ev.per_pose.values()]) == pytest.approx(ev.auc,
                                                                             abs=1e-3)
    assert ev.to_json()["per_pose"] == ev.per_pose

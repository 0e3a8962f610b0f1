"""Level poses per cell (an instance and a goal pose): the cells an observation tells apart,
rows with fixed poses, focus and gate per cell, and a residual gated per cell."""

from __future__ import annotations

import json

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError
from studio.task.definition import TaskConfig
from studio.task.env import Task, TaskEnv
from studio.task.poses import POSES, observed_pose, pose_classes, pose_quat


@pytest.fixture(scope="module")
def poses_task() -> Task:
    return Task.for_design(PRESETS["v5"], TaskConfig(level="poses"))


def test_cells_are_the_poses_a_goal_orientation_tells_apart(poses_task):
    def classes(obj):
        return pose_classes(np.array([pose_quat(obj, p) for p in POSES])).tolist()

    assert classes("pen") == [0, 1, 2, 3] and classes("board") == [0, 1, 2, 3]
    assert classes("cross3d") == [0, 1, 0, 0]  # its cube group: three poses look alike
    assert classes("sphere") == [0, 0, 0, 0]
    table = poses_task.pose_table()
    pen, cross = (poses_task.objects.index(n) for n in ("pen_1", "cross3d_1"))
    index = np.array([pen, pen, cross, cross])
    goal = np.array([table[pen, 3], table[pen, 1], table[cross, 2], table[cross, 1]])
    assert observed_pose(table, index, goal).tolist() == [3, 1, 0, 1]


def test_cell_scores_group_an_evaluation_s_goals_by_observed_pose(poses_task):
    from studio.task.metric import cell_goal_scores

    per_goal = {name: tuple(float(g) for g in range(8)) for name in poses_task.scene.names}
    cells = cell_goal_scores(poses_task, per_goal)
    # 12 axial or flat instances x 4 poses, cross3d x 2 classes, the sphere x 1.
    assert len(cells) == 12 * 4 + 3 * 2 + 3
    assert len(cells["pen_1/vertical"]) == 2 and len(cells["cross3d_1/horizontal"]) == 6
    assert len(cells["sphere_1/horizontal"]) == 8 and "cross3d_1/vertical" not in cells
    assert sorted(v for p in POSES for v in cells[f"pen_1/{p}"]) == sorted(per_goal["pen_1"])
    one = Task.for_design(PRESETS["v5"], TaskConfig(level="poses", pose="vertical"))
    assert cell_goal_scores(one, per_goal) == per_goal  # one pose: the instances as they are


def test_rows_with_fixed_poses_keep_them_through_resets(poses_task):
    k = poses_task.scene.index("pen_1")
    rows = np.array([3, 1, 3, 0])
    with TaskEnv(poses_task, np.full(4, k), 0.0, seed=2, poses=rows) as env:
        for _ in range(3):
            env.reset()
            assert env.pose.tolist() == rows.tolist()
            assert np.allclose(env.goal_quat, poses_task.pose_quat[k, rows])
    grasp = Task.for_design(PRESETS["v5"])
    with pytest.raises(SimError, match="need level 'poses'"):
        TaskEnv(grasp, np.zeros(2, dtype=int), poses=np.zeros(2, dtype=int))
    with pytest.raises(SimError, match="pose indices in 0..3"):
        TaskEnv(poses_task, np.zeros(2, dtype=int), poses=np.array([0, 4]))


def test_cell_rows_cycle_a_merged_cell_through_its_poses(poses_task):
    from studio.learn.rows import cell_rows

    instance, poses = cell_rows(poses_task, {"cross3d_1/horizontal": 4, "pen_1/vertical": 2})
    k = poses_task.scene.index("cross3d_1")
    assert instance.tolist() == [k] * 4 + [poses_task.scene.index("pen_1")] * 2
    assert poses.tolist() == [0, 2, 3, 0, 3, 3]
    with pytest.raises(SimError, match="INSTANCE/POSE"):
        cell_rows(poses_task, {"pen_1/sideways": 1})
    with pytest.raises(SimError, match="not a pose its goal tells apart"):
        cell_rows(poses_task, {"cross3d_1/vertical": 1})


def test_a_gate_of_cells_applies_the_correction_only_on_its_cells(poses_task):
    from studio.policies.checkpoint import gate_mask
    from studio.policies.residual import ResidualPolicy

    layout = poses_task.layout
    mask = gate_mask(layout, {"on": ["pen_1/vertical", "cross3d_1/horizontal", "ring_1"]})
    assert mask.shape == (len(layout.objects), 4)
    assert mask[layout.objects.index("ring_1")].all()
    assert mask.sum() == 1 + 1 + 4
    with pytest.raises(SimError, match="sideways"):
        gate_mask(layout, {"on": ["pen_1/sideways"]})
    with pytest.raises(SimError, match="no pose at this level"):
        gate_mask(Task.for_design(PRESETS["v5"]).layout, {"on": ["pen_1/vertical"]})

    class Zero:
        def act(self, obs):
            return np.zeros((obs.shape[0], layout.act_dim))

    class One(Zero):
        def act(self, obs):
            return np.ones((obs.shape[0], layout.act_dim))

    policy = ResidualPolicy(Zero(), One(), np.full(layout.act_dim, 0.1), mask,
                            layout.obs_slice("object_id"))
    policy.observe_poses(poses_task.pose_table(), layout.obs_slice("goal_quat"))
    names = ["pen_1", "pen_1", "cross3d_1", "cross3d_1", "ring_1"]
    poses = np.array([3, 1, 2, 1, 0])  # pen vertical on, tilt off; cross3d cigarette = its
    inst = np.array([poses_task.scene.index(n) for n in names])  # horizontal: on; tilt off
    with TaskEnv(poses_task, inst, 0.0, seed=3, poses=poses) as env:
        acted = policy.act(env.observe())[:, 0]
    assert np.allclose(acted, [0.1, 0.0, 0.1, 0.0, 0.1])


@pytest.mark.sim
def test_a_focused_poses_training_gives_rows_to_cells_and_resumes_with_them(tmp_path,
                                                                            monkeypatch):
    from studio.learn import trainer

    monkeypatch.setattr(trainer, "FOCUS_CELL_GOALS", 4)  # one goal per pose
    made = []
    real = trainer.make_env

    def spy(*args, **kw):
        made.append(kw.get("rows_per_cell"))
        return real(*args, **kw)

    monkeypatch.setattr(trainer, "make_env", spy)
    result = trainer.train_design(PRESETS["v5"], tmp_path / "p.pt", "tiny", focus=True,
                                  level="poses")
    focus = json.loads((result.folder / "config.json").read_text())["focus"]
    cells = focus["rows_per_cell"]
    # 57 cells, more than the tiny budget's 36 rows: one row each.
    assert len(cells) == 57 and sum(cells.values()) == 57 and min(cells.values()) == 1
    assert list(cells.values()) == trainer.focus_rows(focus["base_per_cell"], 2, total=57)
    assert "rows_per_instance" not in focus
    trainer.resume(result.folder)
    assert made == [cells, cells]

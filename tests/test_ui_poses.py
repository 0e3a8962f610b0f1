"""Level poses in the studio without a browser: the goal ghost's palm-to-world transform
(worked numbers, then MuJoCo's own frame sensors), the policies offered at each level, and
the Play and Evaluate panels at level poses (a viser server stands in for a tab)."""

from __future__ import annotations

import math
import queue
import threading
from pathlib import Path

import mujoco
import numpy as np
import pytest
import viser
from conftest import wait_for

from studio.design import PRESETS
from studio.model.objects import INSTANCES
from studio.search.snapshot import Elite, RunSnapshot
from studio.task.definition import TaskConfig
from studio.ui.goal_ghost import (
    GHOST_COLOR,
    GHOST_COLOR_ON_GREEN,
    GHOST_OPACITY,
    ghost_color,
    object_meshes,
    palm_to_world,
)
from studio.ui.level_menu import ANY_POSE, task_config
from studio.ui.policy_menu import OwnPolicy, metric_level, policy_choices

V5 = PRESETS["v5"]
PEN = next(i for i in INSTANCES if i.name == "pen" and i.scale == 1.0)
BOARD = next(i for i in INSTANCES if i.name == "board" and i.scale == 1.0)
R2 = 1.0 / math.sqrt(2.0)


def same_rotation(q1, q2) -> bool:
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < 1e-9


# ---- the palm -> world transform ---------------------------------------------------------
def test_palm_to_world_worked_example():
    # The palm centre at (1, 2, 3) m, turned 90 deg about world z: palm x points along
    # world y, palm y along world -x.
    site_quat = np.array([R2, 0.0, 0.0, R2])
    site_mat = np.zeros(9)
    mujoco.mju_quat2Mat(site_mat, site_quat)
    # 10 cm along palm x and 2 cm out of the palm (z): 10 cm along world y, 2 cm up.
    pos, quat = palm_to_world((1.0, 2.0, 3.0), site_mat, (0.1, 0.0, 0.02), (1.0, 0, 0, 0))
    assert pos == pytest.approx([1.0, 2.1, 3.02], abs=1e-12)
    assert same_rotation(quat, site_quat)  # identity in the palm: the palm's orientation
    # A quarter turn about palm x, then the palm's quarter turn about z:
    # (c, 0, 0, s) * (c, s, 0, 0) = (c^2, c s, s^2, s c) = (1/2, 1/2, 1/2, 1/2), which takes
    # x to y, y to z and z to x.
    pos, quat = palm_to_world((1.0, 2.0, 3.0), site_mat, (0.0, -0.05, 0.0), (R2, R2, 0, 0))
    assert pos == pytest.approx([1.05, 2.0, 3.0], abs=1e-12)  # palm -y is world +x
    assert quat == pytest.approx([0.5, 0.5, 0.5, 0.5], abs=1e-12)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    assert mat.reshape(3, 3) @ np.array([1.0, 0, 0]) == pytest.approx([0, 1.0, 0], abs=1e-12)


@pytest.fixture(scope="module")
def pen_episode():
    from studio.ui.episode import LiveEpisode

    with LiveEpisode(V5, PEN, "scripted", 0.0, seed=3,
                     config=TaskConfig(level="poses", pose="tilt45")) as ep:
        ep.advance(1.5)  # the hand has moved: the palm is no longer at its start pose
        yield ep


def test_the_ghost_pose_is_the_goal_in_mujocos_own_palm_frame(pen_episode):
    """Put the object at the ghost's world pose: MuJoCo's frame sensors, which measure the
    object relative to the `palm_center` site, then read the palm-frame goal back."""
    ep = pen_episode
    model = ep.env.scene.models[0]
    data = mujoco.MjData(model)
    ep.pose(model, data)
    pos, quat = ep.goal_pose(model, data)
    assert not np.allclose(ep.env.goal_quat[0], [1, 0, 0, 0])  # tilt45 turns the pen
    s = ep.env.scene
    qo = int(s.object_qadr)
    data.qpos[qo: qo + 3] = pos
    data.qpos[qo + 3: qo + 7] = quat
    mujoco.mj_forward(model, data)
    adr = {n: model.sensor(n).adr[0] for n in ("task_object_pos", "task_object_quat")}
    got_pos = data.sensordata[adr["task_object_pos"]: adr["task_object_pos"] + 3]
    got_quat = data.sensordata[adr["task_object_quat"]: adr["task_object_quat"] + 4]
    assert got_pos == pytest.approx(ep.env.goal_pos[0], abs=1e-9)
    assert same_rotation(got_quat, ep.env.goal_quat[0])


def test_at_level_grasp_the_ghost_takes_the_objects_orientation():
    from studio.ui.episode import LiveEpisode

    with LiveEpisode(V5, BOARD, "none", 0.0) as ep:
        model = ep.env.scene.models[0]
        data = mujoco.MjData(model)
        ep.pose(model, data)
        pos, quat = ep.goal_pose(model, data)
        site = model.site("palm_center").id
        want, _ = palm_to_world(data.site_xpos[site], data.site_xmat[site],
                                ep.env.goal_pos[0], (1.0, 0, 0, 0))
        assert pos == pytest.approx(want, abs=1e-12)
        assert np.array_equal(quat, data.xquat[model.body("object").id])


def test_the_ghost_is_the_mesh_the_scene_mirror_draws_in_a_colour_unlike_the_objects(
        pen_episode):
    from studio.model.scene import scene_spec
    from studio.ui.mj_meshes import body_meshes

    model = pen_episode.env.scene.models[0]
    ghost = object_meshes(model)
    mirror = body_meshes(model)[model.body("object").id]
    assert len(ghost) == len(mirror) >= 1
    for (a, rgb_a), (b, rgb_b) in zip(ghost, mirror, strict=True):
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
        assert rgb_a == rgb_b
    colours = {}
    for inst in INSTANCES:
        if inst.scale == 1.0:
            (_, rgb), *_ = object_meshes(scene_spec(V5, inst).compile())
            colours[inst.name] = ghost_color(rgb)
    # Green, but magenta for the one green object: never the object's own colour.
    assert colours == {"barbell": GHOST_COLOR, "board": GHOST_COLOR,
                       "cross3d": GHOST_COLOR_ON_GREEN, "pen": GHOST_COLOR,
                       "ring": GHOST_COLOR, "sphere": GHOST_COLOR}


# ---- levels and the policies offered -----------------------------------------------------
def test_level_menu_entries_make_the_task_config():
    assert task_config("grasp") == TaskConfig()
    assert task_config("grasp", "vertical") == TaskConfig()  # the pose menu is hidden there
    assert task_config("poses", ANY_POSE) == TaskConfig(level="poses")
    assert task_config("poses", "tilt 45 deg") == TaskConfig(level="poses", pose="tilt45")
    assert metric_level("poses-v2:pos0.02,rot0.4,lift0.03,ep5s,pose-tilt45") == "poses"
    assert metric_level("grasp-v2:pos0.02") == "grasp"
    assert metric_level(None) == "grasp"  # recorded before versions were: grasp-v1


def _run(tmp_path: Path, name: str, metric: str) -> RunSnapshot:
    elite = Elite(id=1, name="v5", kind="seed", candidate_id=None, stone=0, source_id=None,
                  lineage=(), auc=40.0, success_at_zero=0.9, per_object={},
                  parameters=V5.parameters(), policy="p0.pt", env_steps=0, fine_tuned=False,
                  vector=tuple(V5.normalized()))
    return RunSnapshot(name=name, run_dir=tmp_path / name, status="finished", elites=(elite,),
                       metric_version=metric, verified=frozenset({1}))


def test_checkpoints_are_offered_only_at_their_level(tmp_path, current_experts):
    POLICY_DIR = current_experts  # the shipped experts as if trained under today's metric
    runs = {"g": _run(tmp_path, "g", "grasp-v2:pos0.02"),
            "p": _run(tmp_path, "p", "poses-v2:pos0.02,rot0.4")}
    grasp = policy_choices(V5, lambda: runs)
    poses = policy_choices(V5, lambda: runs, level="poses")
    # The scripted grasp and the held-still hand run at both levels.
    for choices in (grasp, poses):
        assert choices["scripted grasp"] == "scripted" and choices["hold still"] == "none"
    # Each shipped expert at its own level only: experts/<preset>.pt at grasp,
    # experts/poses/<preset>.pt at poses.
    assert grasp["expert v5"] == str(POLICY_DIR / "v5.pt")
    assert poses["expert v5"] == str(POLICY_DIR / "poses" / "v5.pt")
    assert poses["expert of nearest seed (v5)"] == poses["expert v5"]
    assert not any(v == str(POLICY_DIR / "v5.pt") for v in poses.values())
    # A run's elites at its metric's level only.
    assert [k for k in grasp if k.startswith("run")] == [
        "run g: nearest elite, rank 1 · design 1 (M 40.0 % screened)"]
    assert [k for k in poses if k.startswith("run")] == [
        "run p: nearest elite, rank 1 · design 1 (M 40.0 % screened)"]
    # A loaded elite's own policy at its run's level only.
    own = OwnPolicy(V5, "own policy of design #1 (run p)", str(tmp_path / "p" / "p0.pt"),
                    "poses")
    assert next(iter(policy_choices(V5, None, own, "poses"))) == own.label
    assert own.label not in policy_choices(V5, None, own)


# ---- the Play and Evaluate panels at level poses ------------------------------------------
@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


class _View:
    """The physics preview as the player reads it, built for the pen."""

    def __init__(self) -> None:
        from studio.model.scene import scene_spec

        self.design, self.instance = V5, PEN
        self.model = scene_spec(V5, PEN).compile()
        self.data = mujoco.MjData(self.model)
        self.built = (V5, PEN)
        self.lock = threading.RLock()


def test_play_at_level_poses_draws_the_goal_ghost_at_the_palm_frame_goal(server, current_experts):
    POLICY_DIR = current_experts  # the shipped experts as if trained under today's metric
    from studio.ui.playback import Player

    view = _View()
    player = Player(server, view, V5)  # type: ignore[arg-type]
    assert any(k.startswith("expert v5") for k in player.policy_menu.options)
    player.level.level.value = "poses"
    assert player.level.pose.visible
    # at poses, the poses expert (experts/poses/), never the grasp one
    assert player._choices["expert v5"] == str(POLICY_DIR / "poses" / "v5.pt")
    assert str(POLICY_DIR / "v5.pt") not in player._choices.values()
    player.level.pose.value = "vertical"
    player.policy_menu.value = "scripted grasp"
    player.start()
    try:
        for _ in range(20):
            assert player.tick(1 / 30)
        ep = player.episode
        assert ep is not None and ep.config == TaskConfig(level="poses", pose="vertical")
        ghost = player.ghost
        assert ghost.visible and ghost.label.visible
        assert ghost.label.text == "goal: vertical"
        assert ghost.meshes and all(m.opacity == GHOST_OPACITY for m in ghost.meshes)
        site = view.model.site("palm_center").id
        want_pos, want_quat = palm_to_world(view.data.site_xpos[site],
                                            view.data.site_xmat[site], ep.env.goal_pos[0],
                                            ep.env.goal_quat[0])
        assert np.asarray(ghost.frame.position) == pytest.approx(want_pos, abs=1e-6)
        assert same_rotation(np.asarray(ghost.frame.wxyz), want_quat)
        assert "orientation within 23 deg" in player.legend.content
        assert all(m.color == GHOST_COLOR for m in ghost.meshes)
        player.level.level.value = "grasp"  # other rules: the episode stops
        assert not player.playing and not ghost.visible
        assert "the hold" in player.legend.content and "never leave the hand" in player.legend.content
    finally:
        player.close()


def test_play_at_any_pose_takes_the_four_poses_in_turn(server):
    from studio.task.poses import POSE_LABELS, POSES
    from studio.ui.playback import Player

    view = _View()
    player = Player(server, view, V5)  # type: ignore[arg-type]
    player.level.level.value = "poses"  # pose: any
    player.policy_menu.value = "hold still"
    player.start()
    try:
        seen = []
        for _ in range(4):
            ep = player.episode
            assert ep is not None
            seen.append(ep.goal_pose_index)
            assert player.ghost.label.text == f"goal: {POSE_LABELS[POSES[seen[-1]]]}"
            assert player.tick(6.0)  # past the episode's 5 s: it ends
            assert "(goal pose " in player.result.content
            assert player.tick(1.5)  # past the pause: the next episode starts
        assert sorted(seen) == [0, 1, 2, 3]
        assert "0/4 succeeded" in player.result.content and "at level poses (any pose)" in \
            player.result.content
    finally:
        player.close()


DOC = {"curve": [{"force": 0.0, "success": 1.0}, {"force": 1.0, "success": 0.0}],
       "per_object": {"pen": 50.0}, "auc": 50.0, "auc_se": 1.5, "success_at_zero": 1.0,
       "episodes": 8, "metric_version": "poses-v2:test",
       "per_pose": {"horizontal": {"auc": 61.25, "auc_se": 2.5, "success_at_zero": 0.75,
                                   "episodes": 2},
                    "tilt45": {"auc": 38.75, "auc_se": None, "success_at_zero": 0.5,
                               "episodes": 2}}}


class _Context:
    """Stands in for multiprocessing: records the evaluation's arguments, answers DOC."""

    def __init__(self) -> None:
        self.args: list[tuple] = []

    def Queue(self):  # multiprocessing's spelling
        return queue.Queue()

    def Process(self, target, args, daemon):
        self.args.append(args[:-1])
        out = args[-1]

        class _Proc:
            def start(self):
                out.put(("done", DOC))

            def is_alive(self):
                return False

            def join(self, timeout=None):
                pass

        return _Proc()


def test_evaluate_at_level_poses_passes_the_level_and_lists_m_per_pose(server, current_experts):
    POLICY_DIR = current_experts  # the shipped experts as if trained under today's metric
    from studio.ui.evaluate_panel import EvaluatePanel
    from studio.ui.job_queue import JobQueue

    panel = EvaluatePanel(server, lambda: V5, None, jobs=JobQueue(1))
    ctx = _Context()
    panel._ctx = ctx  # type: ignore[assignment]
    panel.goals.value = "2"
    panel.level.level.value = "poses"
    # Every pose at once: goals in fours, so each instance has a goal of each pose.
    assert panel.goals.options == ("4", "8", "16", "32") and panel.goals.value == "4"
    assert panel._choices["expert v5"] == str(POLICY_DIR / "poses" / "v5.pt")
    assert str(POLICY_DIR / "v5.pt") not in panel._choices.values()
    panel.level.pose.value = "tilt 45 deg"  # one pose: any number of goals
    assert "2" in panel.goals.options
    panel.policy_menu.value = "scripted grasp"
    panel.start()
    wait_for(lambda: panel.last is not None, 20, "the evaluation's result")
    assert ctx.args[0][1:] == ("scripted", 4, "poses", "tilt45")
    text = panel.result.content
    assert "| goal pose | M [%] | S(0) | episodes |" in text
    assert "| horizontal | 61.2 ± 2.5 | 0.75 | 2 |" in text
    assert "| tilt 45 deg | 38.8 | 0.50 | 2 |" in text  # no SE from one replicate
    panel.close()

"""The batched task: rotations, layout, batched stepping, episodes, force, success and reward."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError
from studio.task import rotations as R
from studio.task.backend import STATE_SPEC, BatchedSim
from studio.task.definition import TaskConfig, reward, success_terms
from studio.task.env import Task, TaskEnv
from studio.task.goal_region import GOAL_CENTERS
from studio.task.instances import InstanceSpec, SceneModels
from studio.task.spaces import TaskLayout, check_layout

Z = np.array([0.0, 0.0, 1.0])
X = np.array([1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def task() -> Task:
    return Task.for_design(PRESETS["v5"], objects=["sphere", "pen"], scales=[1.0])


# ---- rotations ---------------------------------------------------------------------------
def test_quaternion_maths() -> None:
    q = R.quat_from_axis_angle(Z, math.pi / 2)
    np.testing.assert_allclose(R.quat_rotate(q, X), [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(R.quat_mul(q, R.quat_conj(q)), [1, 0, 0, 0], atol=1e-12)
    assert R.rotation_angle(R.quat_mul(q, q)) == pytest.approx(math.pi)
    rng = np.random.default_rng(0)
    qs = R.random_quat(rng, 2000)
    np.testing.assert_allclose(np.linalg.norm(qs, axis=1), 1.0)
    # Uniform on SO(3): the mean rotation angle is pi/2 + 2/pi = 2.2074 rad.
    assert R.rotation_angle(qs).mean() == pytest.approx(math.pi / 2 + 2 / math.pi, abs=0.03)
    v = R.random_unit_vectors(rng, 4000)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    assert np.abs(v.mean(axis=0)).max() < 0.05


def test_symmetric_rotation_error() -> None:
    ident = np.array([[1.0, 0, 0, 0]])
    quarter = R.quat_from_axis_angle(Z, math.pi / 2)[None]
    half = R.quat_from_axis_angle(Z, math.pi)[None]
    assert R.symmetric_rotation_error(quarter, ident)[0] == pytest.approx(math.pi / 2)
    # A half turn about z is no error for an object with that symmetry (the board).
    sym = np.vstack([ident, half])
    assert R.symmetric_rotation_error(half, ident, sym)[0] == pytest.approx(0.0, abs=1e-9)
    assert R.symmetric_rotation_error(quarter, ident, sym)[0] == pytest.approx(math.pi / 2)
    # Axial symmetry about x (the pen): spinning about x is free, tilting x by 0.3 rad is not.
    spin = R.quat_from_axis_angle(X, 1.0)[None]
    assert R.symmetric_rotation_error(spin, ident, axis=X)[0] == pytest.approx(0.0, abs=1e-7)
    tilt = R.quat_mul(R.quat_from_axis_angle(Z, 0.3), spin)[None]
    assert R.symmetric_rotation_error(tilt, ident, axis=X)[0] == pytest.approx(0.3)
    # With the end-for-end flip, pointing backwards is no error either.
    flip = R.quat_from_axis_angle(Z, math.pi)[None]
    assert R.symmetric_rotation_error(flip, ident, sym, axis=X)[0] == pytest.approx(0.0,
                                                                                     abs=1e-7)


# ---- layout ------------------------------------------------------------------------------
def test_layout(task: Task) -> None:
    lay = task.layout
    names = [n for n, _ in lay.obs]
    assert names == ["finger_qpos", "finger_qvel", "mount_qpos", "mount_qvel", "mount_target",
                     "object_pos", "object_quat", "object_linvel", "goal_pos", "goal_quat",
                     "tip_pos", "object_id", "time"]
    assert lay.obs_dim == 16 + 16 + 6 + 6 + 6 + 3 + 4 + 3 + 3 + 4 + 12 + 18 + 1 == 98
    assert lay.act == (("mount", 6), ("hand", 16)) and lay.act_dim == 22
    assert lay.actuators[:3] == ("mount_x_act", "mount_y_act", "mount_z_act")
    assert set(lay.actuators[3:6]) == {"mount_roll_act", "mount_pitch_act", "mount_yaw_act"}
    assert lay.actuators[6:10] == ("index_abd_act", "index_mcp_act", "index_pip_act",
                                   "index_dip_act")
    assert len(lay.objects) == 18 and lay.objects[0] == "barbell_0.75"
    assert lay.obs_slice("object_id") == slice(79, 97)
    assert TaskLayout.from_json(lay.to_json()) == lay
    with pytest.raises(SimError, match="no observation block 'bogus'; blocks: finger_qpos"):
        lay.obs_slice("bogus")


def test_check_layout_names_the_difference(task: Task) -> None:
    lay = task.layout
    check_layout(lay, lay)
    doc = lay.to_json()
    doc["level"] = "reorient"
    with pytest.raises(SimError, match="built for level 'reorient' but the task level is "
                                       "'grasp'"):
        check_layout(lay, TaskLayout.from_json(doc))
    doc = lay.to_json()
    doc["obs"] = doc["obs"][:-1]
    with pytest.raises(SimError, match="observation layout differs from the task's: 12 "
                                       "entries, the task has 13"):
        check_layout(lay, TaskLayout.from_json(doc))
    doc = lay.to_json()
    doc["objects"] = list(reversed(doc["objects"]))
    with pytest.raises(SimError, match="object order differs from the task's: entry 0 is "
                                       "'sphere_1.25', the task has 'barbell_0.75'"):
        check_layout(lay, TaskLayout.from_json(doc))
    with pytest.raises(SimError, match="lacks 'act'"):
        TaskLayout.from_json({"level": "grasp", "action_mode": "joint", "obs": []})


def test_tendon_layout() -> None:
    t = Task.for_design(PRESETS["v5"], TaskConfig(actuation="tendon"), objects=["sphere"],
                        scales=[1.0])
    assert t.layout.action_mode == "tendon"
    assert t.layout.act == (("mount", 6), ("hand", 12))
    assert t.layout.obs_dim == 98


# ---- config ------------------------------------------------------------------------------
def test_config_and_metric_version() -> None:
    c = TaskConfig()
    assert c.episode_steps == 125
    assert c.metric_version == \
        "grasp-v3:hold,pos0.02,rot0.4,lift0.03,ep5s,onset3s,ramp0.1s,F30N/31"
    assert TaskConfig(level="reorient", pos_tol=0.01).metric_version.startswith(
        "reorient-v3:pos0.01,rot0.4")
    # The paper-literal force (on from the first step, no ramp) is a variant of its own.
    assert TaskConfig(force_onset_s=0).metric_version == (
        "grasp-v3:hold,pos0.02,rot0.4,lift0.03,ep5s,onset0s,F30N/31")
    assert TaskConfig(force_ramp_s=0.2).metric_version.endswith(",onset3s,ramp0.2s,F30N/31")
    # A moved goal region (level reorient: grasp has no goal region) and an ablation are
    # named in the version.
    assert TaskConfig(level="reorient", goal_center=(0.0, 0.03, 0.0)).metric_version.endswith(
        ",goal0/30/0+-10/10/10mm")
    assert TaskConfig(goal_center=(0.0, 0.03, 0.0)).metric_version == c.metric_version
    assert TaskConfig(ablate=("thumb",)).metric_version.endswith(",F30N/31,ablate-thumb")
    with pytest.raises(SimError, match=r"force_onset_s = 5.0; must lie in \[0, episode_s = 5\)"):
        TaskConfig(force_onset_s=5.0)
    with pytest.raises(SimError, match="force_ramp_s = -0.1; must be >= 0 s"):
        TaskConfig(force_ramp_s=-0.1)
    with pytest.raises(SimError, match="ablation 'index' is unknown; allowed: thumb"):
        TaskConfig(ablate=("index",))
    with pytest.raises(SimError, match="goal_center = \\(0.0, 0.1\\); needs three"):
        TaskConfig(goal_center=(0.0, 0.1))  # type: ignore[arg-type]
    with pytest.raises(SimError, match="level 'spin' is unknown; allowed: grasp, reorient"):
        TaskConfig(level="spin")
    with pytest.raises(SimError, match="actuation 'cable' is unknown; allowed: joint, tendon"):
        TaskConfig(actuation="cable")
    with pytest.raises(SimError, match="pos_tol = -1"):
        TaskConfig(pos_tol=-1)


def test_force_factor_onset_and_ramp() -> None:
    """Worked numbers: 0.04 s steps sampled at their midpoints; onset 3 s, ramp 0.1 s."""
    c = TaskConfig()
    steps = np.array([0, 74, 75, 76, 77, 124])  # starts 0, 2.96, 3.00, 3.04, 3.08, 4.96 s
    # midpoints 0.02, 2.98 (before the onset), 3.02 -> 0.02 / 0.1 = 0.2, 3.06 -> 0.6,
    # 3.10 -> 1 (ramped in), 4.98 -> 1 (constant to the end)
    np.testing.assert_allclose(c.force_factor(steps), [0, 0, 0.2, 0.6, 1, 1], atol=1e-12)
    # Onset 0 (the paper): the full force from the first step, no ramp.
    np.testing.assert_array_equal(TaskConfig(force_onset_s=0).force_factor(steps), 1.0)
    # No ramp: a step function at the onset.
    np.testing.assert_array_equal(TaskConfig(force_ramp_s=0).force_factor(steps),
                                  [0, 0, 1, 1, 1, 1])


def test_success_terms_and_reward() -> None:
    c = TaskConfig()
    pos = np.array([0.01, 0.03, 0.01, 0.01])
    rot = np.array([0.1, 0.1, 0.1, 1.0])
    lift = np.array([0.05, 0.05, 0.02, 0.05])
    t = success_terms(c, pos, rot, lift)
    # Grasp level (to the hold): row 1 is too far, row 2 too low, row 3 turned too far.
    assert t.success.tolist() == [True, False, False, False]
    t6 = success_terms(TaskConfig(level="reorient"), pos, rot, lift)
    assert t6.success.tolist() == [True, False, False, False]
    # Rows that were not lifted at the hold time, or left the hand, fail whatever the errors.
    valid = np.array([False, True, True, True])
    assert success_terms(c, pos, rot, lift, valid).success.tolist() == [False] * 4
    a = np.zeros((4, 22))
    r = reward(c, t, np.full(4, 0.02), a)
    # Row 0: 0.5 (1 - tanh .2) + 1 + 2 (1 - tanh .1) + (1 - tanh .2) + 5
    expect0 = (0.5 * (1 - math.tanh(0.2)) + 1.0 + 2.0 * (1 - math.tanh(0.1))
               + (1 - math.tanh(0.2)) + 5.0)
    assert r[0] == pytest.approx(expect0)
    # Row 2 lifted 2 of 3 cm: lift term 2/3, goal terms scaled by 2/3, no bonus.
    expect2 = (0.5 * (1 - math.tanh(0.2)) + 2 / 3 + 2.0 * 2 / 3 * (1 - math.tanh(0.1))
               + 2 / 3 * (1 - math.tanh(0.2)))
    assert r[2] == pytest.approx(expect2)
    assert reward(c, t, np.full(4, 0.1), a)[0] < r[0]
    assert reward(c, t, np.full(4, 0.02), np.ones((4, 22)))[0] == pytest.approx(r[0] - 0.22)


# ---- batched stepping --------------------------------------------------------------------
def test_batched_stepping_matches_a_plain_mujoco_loop(task: Task) -> None:
    """Rollout with held controls and xfrc equals mj_step with the same inputs (the force on
    from the first step: onset 0)."""
    task = Task(task.scene, TaskConfig(force_onset_s=0.0), task.objects)
    env = TaskEnv(task, np.array([0, 1, 0]), force=np.array([0.0, 0.7, 1.0]), seed=3,
                  nthread=2, auto_reset=False)
    rng = np.random.default_rng(0)
    start = env.sim.state.copy()
    ctrls, xfrc = [], env._xfrc.copy()
    for _ in range(4):
        env.step(rng.uniform(-1, 1, (3, task.layout.act_dim)))
        ctrls.append(env._sim_ctrl.copy())
    for r in range(3):
        m = task.scene.models[env.instance[r]]
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, start[r], STATE_SPEC)
        d.xfrc_applied[:] = xfrc[r]
        for c in ctrls:
            d.ctrl[:] = c[r]
            d.qacc_warmstart[:] = 0.0  # rollout starts every call cold
            for _ in range(task.nstep):
                mujoco.mj_step(m, d)
        s = np.zeros(start.shape[1])
        mujoco.mj_getState(m, d, s, STATE_SPEC)
        np.testing.assert_allclose(env.sim.state[r], s, atol=1e-9)
    assert abs(env.sim.state[0, 0] - 4 * task.nstep * m.opt.timestep) < 1e-12  # time
    env.close()


def test_batched_sim_is_the_same_on_any_thread_count_and_row_order(task: Task) -> None:
    """Rows of two models interleaved, stepped on 2 worker threads (tasks pulled as they
    free up), equal bit for bit the same rows sorted and stepped serially; one model's 9 rows
    are split into pieces over the threads and equal them too."""
    rng = np.random.default_rng(1)
    interleaved = np.array([1, 0, 0, 1, 0, 1, 1, 0, 1])
    order = np.argsort(interleaved, kind="stable")
    a = BatchedSim(task.scene.models, interleaved, task.nstep, nthread=2)
    b = BatchedSim(task.scene.models, interleaved[order], task.nstep, nthread=1)
    c = BatchedSim(task.scene.models, np.zeros(9, dtype=int), task.nstep, nthread=2)
    assert len(c._tasks) > 1  # one model's rows spread over both threads
    c.state[:] = b.state[0]
    d = BatchedSim(task.scene.models, np.zeros(9, dtype=int), task.nstep, nthread=1)
    d.state[:] = c.state
    nu = task.scene.models[0].nu
    for _ in range(3):
        ctrl = rng.uniform(-1, 1, (9, nu))
        xfrc = np.zeros((9, a.nbody, 6))
        xfrc[:, -1, :3] = rng.normal(0, 0.3, (9, 3))
        a.step(ctrl, xfrc)
        b.step(ctrl[order], xfrc[order])
        c.step(ctrl, xfrc)
        d.step(ctrl, xfrc)
    assert np.array_equal(a.state[order], b.state)
    assert np.array_equal(a.sensordata[order], b.sensordata)
    assert np.array_equal(c.state, d.state) and np.array_equal(c.sensordata, d.sensordata)
    assert not np.array_equal(c.state[0], c.state[1])  # different controls, different rows
    for sim in (a, b, c, d):
        sim.close()
    with pytest.raises(SimError, match="closed"):
        a.step(ctrl, xfrc)


def test_batched_sim_rejects_bad_input(task: Task) -> None:
    with pytest.raises(SimError, match="refers to models outside 0..1"):
        BatchedSim(task.scene.models, np.array([0, 2]), 5)
    with pytest.raises(SimError, match="nstep = 0"):
        BatchedSim(task.scene.models, np.array([0]), 0)


def test_episodes_are_deterministic_and_keyed(task: Task) -> None:
    task = Task(task.scene, TaskConfig(level="reorient"), task.objects)  # goals from the draw
    a = TaskEnv(task, np.array([0, 0, 1]), force=[0.0, 1.0, 0.5], seed=7, keys=[5, 5, 6])
    b = TaskEnv(task, np.array([0, 0, 1]), force=[0.0, 1.0, 0.5], seed=7, keys=[5, 5, 6])
    c = TaskEnv(task, np.array([0, 0, 1]), force=[0.0, 1.0, 0.5], seed=8, keys=[5, 5, 6])
    np.testing.assert_array_equal(a.observe(), b.observe())
    assert not np.array_equal(a.goal_pos, c.goal_pos)
    # Same key: same goal, same start, same force direction at another magnitude.
    np.testing.assert_array_equal(a.goal_pos[0], a.goal_pos[1])
    np.testing.assert_array_equal(a.sim.state[0], a.sim.state[1])
    f0, f1 = a._xfrc[0, task.scene.object_body, :3], a._xfrc[1, task.scene.object_body, :3]
    assert np.linalg.norm(f0) == 0.0 and np.linalg.norm(f1) == pytest.approx(1.0)
    d2 = a._xfrc[2, task.scene.object_body, :3]
    assert np.linalg.norm(d2) == pytest.approx(0.5)
    act = np.random.default_rng(1).uniform(-1, 1, (3, task.layout.act_dim))
    for _ in range(3):
        ra, rb = a.step(act), b.step(act)
    np.testing.assert_array_equal(ra.obs, rb.obs)
    np.testing.assert_array_equal(ra.reward, rb.reward)
    for e in (a, b, c):
        e.close()


def test_start_pose_and_goal_ranges(task: Task) -> None:
    cfg = task.config
    s = task.scene
    k = s.index("sphere_1")
    env = TaskEnv(task, np.full(64, k), seed=1)
    qo = s.offsets["qpos"] + s.object_qadr
    home = s.initial_state[k][qo: qo + 2]
    off = env.sim.state[:, qo: qo + 2] - home
    assert np.abs(off).max() <= cfg.object_xy_range + 1e-12
    assert np.abs(off).max() > 0.5 * cfg.object_xy_range  # actually randomized
    rest_h = s.rest_z[k] - s.table_z[k]
    assert rest_h == pytest.approx(0.030, abs=0.002)  # the 30 mm sphere on the table
    # The goal region is fixed in the palm frame, whatever the design grasps: the instance's
    # entry of the goal-region table (a point variant: moved out of the palm face by the
    # sphere's rest half-height, its radius).
    # Level reorient keeps it (level grasp has no goal until the hold time: zero).
    np.testing.assert_array_equal(env.goal_pos, np.zeros((64, 3)))
    np.testing.assert_array_equal(env.goal_quat, np.tile([1.0, 0, 0, 0], (64, 1)))
    reo = Task(task.scene, TaskConfig(level="reorient"), task.objects)
    np.testing.assert_allclose(reo.goal_center[k], GOAL_CENTERS["sphere_1"])
    point = TaskConfig(goal_center=(0.0, 0.02, 0.005))
    np.testing.assert_allclose(point.instance_goal_center("sphere_1", rest_h),
                               [0.0, 0.02, 0.005 + rest_h])
    with TaskEnv(reo, np.full(64, k), seed=1) as renv:
        off = renv.goal_pos - reo.goal_center[k]
    assert np.all(np.abs(off) <= np.asarray(cfg.goal_range))
    assert np.all(np.abs(off).max(axis=0) > 0.5 * np.asarray(cfg.goal_range))
    obs = env.observe()
    lay = task.layout
    np.testing.assert_array_equal(obs[:, lay.obs_slice("goal_pos")], env.goal_pos)
    onehot = obs[:, lay.obs_slice("object_id")]
    assert onehot.sum(axis=1).tolist() == [1.0] * 64
    assert lay.objects[int(onehot[0].argmax())] == "sphere_1"
    # The object starts below the palm: palm frame z (out of the palm face) is positive.
    assert np.all(obs[:, lay.obs_slice("object_pos")][:, 2] > 0.1)
    env.close()


def test_reorient_goals_are_random_rotations() -> None:
    t = Task.for_design(PRESETS["v5"], TaskConfig(level="reorient"), objects=["board"],
                        scales=[1.0])
    env = TaskEnv(t, np.zeros(32, dtype=int), seed=2)
    angles = R.rotation_angle(env.goal_quat)
    assert angles.std() > 0.2 and np.all(angles <= math.pi)
    terms = env.terms()
    assert np.all(terms.rot_err > 0) and not terms.success.any()
    env.close()


def test_external_force_moves_the_object(task: Task) -> None:
    """The force is in the physics: 1 N from the first step (onset 0) rolls the 47 g sphere
    along its horizontal part."""
    literal = Task(task.scene, TaskConfig(force_onset_s=0.0), task.objects)
    hold = np.tile(task.hold_action(), (8, 1))
    k = task.scene.index("sphere_1")
    pushed = TaskEnv(literal, np.full(8, k), force=1.0, seed=4)
    free = TaskEnv(literal, np.full(8, k), force=0.0, seed=4)
    s = task.scene
    qo = s.offsets["qpos"] + s.object_qadr
    start = pushed.sim.state[:, qo: qo + 3].copy()
    for _ in range(5):
        pushed.step(hold)
        free.step(hold)
    moved = pushed.sim.state[:, qo: qo + 3] - start
    still = free.sim.state[:, qo: qo + 3] - start
    assert np.abs(still).max() < 1e-3
    direction = pushed._xfrc[:, s.object_body, :3]
    side = np.linalg.norm(direction[:, :2], axis=1) > 0.3  # rows pushed sideways enough
    assert side.sum() >= 3
    flat = moved[side, :2]
    cos = np.sum(flat * direction[side, :2], axis=1) / (
        np.linalg.norm(flat, axis=1) * np.linalg.norm(direction[side, :2], axis=1))
    assert np.all(np.linalg.norm(flat, axis=1) > 0.002)
    assert np.all(cos > 0.5)  # along the force's horizontal part
    pushed.close()
    free.close()


def test_force_switches_on_at_the_onset_and_ramps_in(task: Task) -> None:
    """Before the onset the object feels no force and stays; then the applied force is the
    drawn one times 0.2, 0.6, 1 and the object moves along it."""
    cfg = TaskConfig(force_onset_s=0.2, force_ramp_s=0.1)
    late = Task(task.scene, cfg, task.objects)
    k = task.scene.index("sphere_1")
    env = TaskEnv(late, np.full(4, k), force=1.0, seed=4)
    applied: list[np.ndarray] = []
    step = env.sim.step

    def spy(ctrl: np.ndarray, xfrc: np.ndarray) -> None:
        applied.append(xfrc[:, task.scene.object_body, :3].copy())
        step(ctrl, xfrc)

    env.sim.step = spy  # type: ignore[method-assign]
    qo = task.scene.offsets["qpos"] + task.scene.object_qadr
    start = env.sim.state[:, qo: qo + 3].copy()
    hold = np.tile(late.hold_action(), (4, 1))
    for _ in range(5):  # steps from 0 to 0.16 s: midpoints before 0.2 s
        env.step(hold)
    assert np.abs(env.sim.state[:, qo: qo + 3] - start).max() < 1e-3
    for _ in range(5):
        env.step(hold)
    drawn = env._xfrc[:, task.scene.object_body, :3]
    factors = [np.linalg.norm(a, axis=1) / np.linalg.norm(drawn, axis=1) for a in applied]
    np.testing.assert_allclose(np.array(factors)[:, 0], [0, 0, 0, 0, 0, 0.2, 0.6, 1, 1, 1],
                               atol=1e-9)
    np.testing.assert_allclose(applied[-1], drawn)  # same direction, full magnitude
    env.close()


def test_goals_starts_and_forces_are_the_same_for_every_design() -> None:
    """Paired evaluation: at a seed, two different designs (v5 and v7: other thumb, other
    fingers) get identical goals, object starts and force directions."""
    rows = np.array([0, 0, 1, 1, 1])
    keys = np.array([3, 4, 3, 7, 9])
    envs, starts = [], []
    for name in ("v5", "v7"):
        t = Task.for_design(PRESETS[name], objects=["sphere", "pen"], scales=[1.0])
        env = TaskEnv(t, rows, force=0.7, seed=11, keys=keys)
        qo = t.scene.offsets["qpos"] + t.scene.object_qadr
        starts.append(env.sim.state[:, qo: qo + 7].copy())
        envs.append(env)
    a, b = envs
    np.testing.assert_array_equal(a.goal_pos, b.goal_pos)
    np.testing.assert_array_equal(a.goal_quat, b.goal_quat)
    np.testing.assert_array_equal(a._xfrc[:, a.scene.object_body],
                                  b._xfrc[:, b.scene.object_body])
    np.testing.assert_allclose(starts[0], starts[1], atol=1e-6)
    assert not np.array_equal(a.scene.grasp_center, b.scene.grasp_center)  # designs differ
    for e in envs:
        e.close()


def test_thumb_ablation_turns_off_only_the_thumb_collisions() -> None:
    cfg = TaskConfig(ablate=("thumb",))
    t = Task.for_design(PRESETS["v5"], cfg, objects=["sphere"], scales=[1.0])
    plain = Task.for_design(PRESETS["v5"], objects=["sphere"], scales=[1.0])
    m, m0 = t.scene.models[0], plain.scene.models[0]
    thumb = {i for i in range(m.nbody) if m.body(i).name.startswith("thumb_")}
    assert len(thumb) == 3
    collide = [(m.geom_contype[g] | m.geom_conaffinity[g]) > 0 for g in range(m.ngeom)]
    collide0 = [(m0.geom_contype[g] | m0.geom_conaffinity[g]) > 0 for g in range(m0.ngeom)]
    on_thumb = [int(m.geom_bodyid[g]) in thumb for g in range(m.ngeom)]
    assert any(c for c, th in zip(collide0, on_thumb, strict=True) if th)  # it had some
    assert not any(c for c, th in zip(collide, on_thumb, strict=True) if th)
    assert [c for c, th in zip(collide, on_thumb, strict=True) if not th] == [
        c for c, th in zip(collide0, on_thumb, strict=True) if not th]
    assert t.config.metric_version.endswith(",ablate-thumb")
    with pytest.raises(SimError, match=r"the task config ablates \['thumb'\] but the scene of "
                                       r"'sphere_1' was built with \[\]"):
        Task(plain.scene, cfg, plain.objects)


def test_hold_still_and_mount_deltas(task: Task) -> None:
    env = TaskEnv(task, np.zeros(2, dtype=int), seed=0)
    lay, s = task.layout, task.scene
    obs0 = env.observe()
    hold = np.tile(task.hold_action(), (2, 1))
    for _ in range(5):
        out = env.step(hold)
    sl = lay.obs_slice("finger_qpos")
    np.testing.assert_allclose(out.obs[:, sl], obs0[:, sl], atol=0.02)
    # Mount deltas: +1 on mount_z for one step raises its target by mount_speed * dt.
    before = env.ctrl[:, 2].copy()
    act = hold.copy()
    act[:, 2] = 1.0
    env.step(act)
    dz = task.config.mount_speed * task.config.control_dt
    np.testing.assert_allclose(env.ctrl[:, 2] - before, dz)
    # Hand actions are absolute: -1 and 1 are the ends of the ctrlrange.
    act[:, 6:] = 1.0
    env.step(act)
    np.testing.assert_allclose(env.ctrl[:, 6:], np.tile(s.ctrlrange[6:, 1], (2, 1)))
    with pytest.raises(SimError, match=r"action has shape \(2, 5\); the task expects"):
        env.step(np.zeros((2, 5)))
    env.close()


def test_auto_reset_starts_the_next_episode(task: Task) -> None:
    cfg = TaskConfig(level="reorient", episode_s=0.12, force_onset_s=0.0)
    short = Task(task.scene, cfg, task.objects)
    env = TaskEnv(short, np.array([0, 1]), seed=0)
    goal0 = env.goal_pos.copy()
    hold = np.tile(short.hold_action(), (2, 1))
    dones = [env.step(hold).done.tolist() for _ in range(cfg.episode_steps)]
    assert dones[-1] == [True, True] and not any(any(d) for d in dones[:-1])
    assert env.t.tolist() == [0, 0] and env.episode.tolist() == [1, 1]
    assert not np.array_equal(env.goal_pos, goal0)
    obs = env.observe()
    assert obs[0, short.layout.obs_slice("time")][0] == 0.0
    env.close()


def test_a_scene_without_the_task_names_is_refused() -> None:
    from studio.model.scene import scene_spec

    empty = InstanceSpec(name="empty", build=lambda: scene_spec(PRESETS["v5"], None),
                         symmetries=np.eye(1, 4))
    with pytest.raises(SimError, match="the scene model has no body 'object'; the task needs it"):
        SceneModels([empty])

"""The AUC metric: worked examples by hand, force grids, bad input, a held-still hand scores 0."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError, StudioError
from studio.policies.builtin import HoldStill, ScriptedPolicy
from studio.policies.checkpoint import MLPPolicy
from studio.policies.factory import make_policy
from studio.task.auc import auc, check_force_grid, force_grid, mean_se
from studio.task.definition import TaskConfig
from studio.task.env import Task, TaskEnv
from studio.task.instances import InstanceSpec
from studio.task.metric import Evaluation, evaluate, goal_scores, paired_difference, score
from studio.task.spaces import TaskLayout


def test_auc_worked_example_three_levels() -> None:
    # F = 0, 0.5, 1 N with S = 1, 0.5, 0:
    #   trapezoids 0.5 * (1 + 0.5) * 0.5 = 0.375 and 0.5 * (0.5 + 0) * 0.5 = 0.125
    #   M = (0.375 + 0.125) / 1 N = 0.5
    assert auc([0.0, 0.5, 1.0], [1.0, 0.5, 0.0]) == pytest.approx(0.5)


def test_auc_worked_example_default_grid() -> None:
    # 11 levels 0, 0.1, ..., 1 N; S steps down by 0.25 every two levels:
    #   S = 1, 1, .75, .75, .5, .5, .25, .25, 0, 0, 0
    #   pair means 1, .875, .75, .625, .5, .375, .25, .125, 0, 0 sum to 4.5
    #   M = 0.1 N * 4.5 / 1 N = 0.45
    s = [1, 1, 0.75, 0.75, 0.5, 0.5, 0.25, 0.25, 0, 0, 0]
    assert auc(force_grid(11), s) == pytest.approx(0.45)
    assert auc(force_grid(11), np.ones(11)) == pytest.approx(1.0)
    assert auc(force_grid(11), np.zeros(11)) == 0.0


def test_auc_divides_by_fmax() -> None:
    # On [0, 2] N with S = 1 then 0: area 0.5 * 1 * 2 = 1, divided by Fmax = 2 N -> 0.5.
    assert auc([0.0, 2.0], [1.0, 0.0]) == pytest.approx(0.5)


def test_force_grid_default() -> None:
    np.testing.assert_allclose(force_grid(), np.arange(11) / 10.0)
    np.testing.assert_allclose(force_grid(3), [0.0, 0.5, 1.0])


@pytest.mark.parametrize(("grid", "message"), [
    ([0.0, -0.5, 1.0], "has a negative force"),
    ([0.0, 0.5, 0.5, 1.0], "is not strictly increasing"),
    ([0.0, 1.0, 0.5], "is not strictly increasing"),
    ([0.1, 0.5, 1.0], "must start at 0 N"),
    ([0.0], "needs at least two levels"),
    ([0.0, float("nan")], "not finite"),
])
def test_bad_force_grid(grid: list[float], message: str) -> None:
    with pytest.raises(SimError, match=message):
        check_force_grid(grid)
    with pytest.raises(SimError, match=message):
        auc(grid, np.zeros(len(grid)))


def test_bad_levels_and_success() -> None:
    with pytest.raises(SimError, match="need an integer >= 2"):
        force_grid(1)
    with pytest.raises(SimError, match=r"must lie in \[0, 1\]"):
        auc([0.0, 1.0], [0.5, 1.5])
    with pytest.raises(SimError, match="shape"):
        auc([0.0, 1.0], [0.5])


def _spec(name: str, obj: str, scale: float) -> InstanceSpec:
    return InstanceSpec(name=name, build=lambda: None, symmetries=np.eye(1, 4),  # type: ignore
                        object=obj, scale=scale)


def test_score_worked_example() -> None:
    # Two instances of one object, grid 0, 0.5, 1 N, two goals each:
    #   a: successes (1, 1), (1, 0), (0, 0) -> S = 1, .5, 0 -> M = 50 %  (first example)
    #   b: successes (1, 0), (0, 0), (0, 0) -> S = .5, 0, 0 -> M = 0.5 * .5 * .5 = 12.5 %
    #   mean over instances 31.25 %; the mean curve .75, .25, 0 has the same AUC:
    #   0.5 * (.75 + .25) * .5 + 0.5 * .25 * .5 = .25 + .0625 = .3125
    specs = [_spec("pen_1", "pen", 1.0), _spec("pen_1.25", "pen", 1.25)]
    inst = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1])
    force = np.array([0, 0, 1, 1, 2, 2] * 2)
    ok = np.array([1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0], dtype=bool)
    curves, per_instance, per_object, m = score(specs, [0.0, 0.5, 1.0], inst, force, ok)
    assert per_instance == pytest.approx({"pen_1": 50.0, "pen_1.25": 12.5})
    assert per_object == pytest.approx({"pen": 31.25})
    assert m == pytest.approx(31.25)
    mean_curve = curves.groupby("force")["success"].mean().to_numpy()
    np.testing.assert_allclose(mean_curve, [0.75, 0.25, 0.0])
    assert 100 * auc([0.0, 0.5, 1.0], mean_curve) == pytest.approx(m)
    assert list(curves.columns) == ["instance", "object", "scale", "force", "success",
                                    "episodes"]
    assert curves["episodes"].tolist() == [2] * 6


def test_standard_error_worked_example() -> None:
    # Values 40, 50, 60, 70: mean 55, deviations -15 -5 5 15, squares sum 500,
    # sample variance 500 / 3 = 166.67, sd 12.910, SE = 12.910 / sqrt(4) = 6.455.
    m, se = mean_se([40.0, 50.0, 60.0, 70.0])
    assert m == pytest.approx(55.0)
    assert se == pytest.approx(6.4550, abs=1e-4)
    assert mean_se([3.0])[0] == 3.0 and np.isnan(mean_se([3.0])[1])
    with pytest.raises(SimError, match="at least one finite value"):
        mean_se([])


def test_goal_scores_worked_example() -> None:
    # The two instances of test_score_worked_example, now split by goal (grid 0, 0.5, 1 N):
    #   goal 0: a succeeds at 0, .5 N -> S = 1, 1, 0 -> AUC .5 (1 + 1) .5 + .5 (1 + 0) .5 = .75
    #           b succeeds at 0 N     -> S = 1, 0, 0 -> AUC .25;  M_0 = (75 + 25) / 2 = 50 %
    #   goal 1: a succeeds at 0 N     -> S = 1, 0, 0 -> AUC .25
    #           b fails everywhere    -> AUC 0;                   M_1 = 12.5 %
    #   mean 31.25 % (the evaluation's M); SE = sd(50, 12.5) / sqrt 2 = 26.517 / 1.414 = 18.75
    inst = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1])
    force = np.array([0, 0, 1, 1, 2, 2] * 2)
    goal = np.array([0, 1] * 6)
    ok = np.array([1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0], dtype=bool)
    per_goal = goal_scores([0.0, 0.5, 1.0], inst, force, goal, ok)
    np.testing.assert_allclose(per_goal, [50.0, 12.5])
    assert mean_se(per_goal) == pytest.approx((31.25, 18.75))
    with pytest.raises(SimError, match="one episode per instance, goal and force level"):
        goal_scores([0.0, 0.5, 1.0], inst[:-1], force[:-1], goal[:-1], ok[:-1])


def _ev(per_goal: list[float], **kw: object) -> Evaluation:
    doc: dict = dict(curves=None, auc=float(np.mean(per_goal)), per_instance={"pen_1": 0.0},
                     per_object={}, forces=(0.0, 1.0), episodes=2 * len(per_goal), wall_s=0.0,
                     level="grasp", metric_version="grasp-v2:x", goals=len(per_goal), seed=0,
                     per_goal=tuple(per_goal))
    doc.update(kw)
    return Evaluation(**doc)


def test_paired_difference_worked_example() -> None:
    # A per goal 40, 50, 60, 70 (M 55); B 45, 53, 66, 72 (M 59). Paired d = 5, 3, 6, 2:
    # mean 4, deviations 1 -1 2 -2, squares 10, variance 10 / 3, sd 1.8257, SE 0.9129.
    # Unpaired the SEs (6.45 and 6.08) would hide the 4-point difference.
    a, b = _ev([40.0, 50.0, 60.0, 70.0]), _ev([45.0, 53.0, 66.0, 72.0])
    pair = paired_difference(a, b)
    assert pair["auc_a"] == 55.0 and pair["auc_b"] == 59.0
    assert pair["diff"] == pytest.approx(4.0)
    assert pair["diff_se"] == pytest.approx(0.9129, abs=1e-4)
    assert pair["episodes"] == 8 and pair["goals"] == 4
    assert a.auc_se == pytest.approx(6.4550, abs=1e-4)
    assert a.auc_ci95 == pytest.approx((55 - 1.96 * 6.4550, 55 + 1.96 * 6.4550), abs=1e-3)
    with pytest.raises(SimError, match="paired comparison needs the same seed: 0 vs 1"):
        paired_difference(a, _ev([1.0, 2.0, 3.0, 4.0], seed=1))
    with pytest.raises(SimError, match="needs the same metric_version"):
        paired_difference(a, _ev([1.0, 2.0, 3.0, 4.0], metric_version="grasp-v1:x"))
    with pytest.raises(SimError, match=r"needs the same physics: MuJoCo 4\.1\.0 vs 4\.2\.0"):
        paired_difference(_ev([1.0, 2.0], physics="4.1.0"), _ev([1.0, 2.0], physics="4.2.0"))
    assert paired_difference(_ev([1.0, 2.0], physics="4.1.0"), _ev([2.0, 3.0]))["diff"] == 1.0


@pytest.fixture(scope="module")
def small_task() -> Task:
    return Task.for_design(PRESETS["v5"], objects=["sphere", "pen"], scales=[1.0])


def test_held_still_hand_scores_zero(small_task: Task) -> None:
    ev = evaluate(small_task, HoldStill(small_task.hold_action()), forces=[0.0, 0.5, 1.0],
                  goals=3, nthread=2)
    assert ev.auc == 0.0
    assert ev.success_at_zero == 0.0
    assert ev.episodes == 2 * 3 * 3
    assert set(ev.per_instance) == {"sphere_1", "pen_1"}
    doc = ev.to_json()
    for key in ("auc", "success_at_zero", "per_object", "curve", "episodes", "wall_s",
                "level", "metric_version"):
        assert key in doc
    assert doc["curve"] == [{"force": 0.0, "success": 0.0}, {"force": 0.5, "success": 0.0},
                            {"force": 1.0, "success": 0.0}]
    assert doc["level"] == "grasp"
    # The grid measured (to 1 N, 3 levels) is named, not the config's default range.
    assert doc["metric_version"] == \
        "grasp-v3:hold,pos0.02,rot0.4,lift0.03,ep5s,onset3s,ramp0.1s,F1N/3"
    assert doc["per_goal"] == [0.0, 0.0, 0.0]
    assert doc["auc_se"] == 0.0 and doc["auc_ci95"] == [0.0, 0.0]
    assert doc["force_onset_s"] == 3.0 and doc["ablate"] == []
    import mujoco

    assert doc["mujoco"] == ev.physics == mujoco.__version__  # the physics it ran on


def test_evaluate_is_deterministic_and_reports_progress(small_task: Task) -> None:
    calls: list[tuple[int, int]] = []
    policy = MLPPolicy(small_task.layout, hidden=(16,), seed=3)
    a = evaluate(small_task, policy, forces=[0.0, 1.0], goals=2, seed=5, nthread=2,
                 progress_fn=lambda p: calls.append((p.done, p.total)))
    b = evaluate(small_task, policy, forces=[0.0, 1.0], goals=2, seed=5, nthread=1)
    assert a.curves.equals(b.curves)
    cells = 2 * 2 * 2  # instances x forces x goals
    assert calls[-1] == (cells, cells)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)  # never backwards


def test_bad_evaluation_input(small_task: Task) -> None:
    hold = HoldStill(small_task.hold_action())
    with pytest.raises(SimError, match="negative force"):
        evaluate(small_task, hold, forces=[0.0, -1.0, 1.0])
    with pytest.raises(SimError, match="not strictly increasing"):
        evaluate(small_task, hold, forces=[0.0, 1.0, 0.5])
    with pytest.raises(SimError, match="goals = 0"):
        evaluate(small_task, hold, goals=0)
    with pytest.raises(SimError, match="unknown object instance 'ring_1'; allowed: pen_1, sphere_1"):
        evaluate(small_task, hold, instances=["ring_1"])


def test_unknown_object_or_scale() -> None:
    with pytest.raises(SimError, match="unknown object 'banana'; allowed: barbell, board"):
        Task.for_design(PRESETS["v5"], objects=["banana"])
    with pytest.raises(SimError, match="object scale 2.0 is not allowed; allowed: 0.75, 1, 1.25"):
        Task.for_design(PRESETS["v5"], scales=[2.0])


def test_policy_for_another_action_mode_is_refused(small_task: Task) -> None:
    tendon = Task.for_design(PRESETS["v5"], TaskConfig(actuation="tendon"),
                             objects=["sphere"], scales=[1.0])
    policy = MLPPolicy(tendon.layout, hidden=(8,))
    with pytest.raises(SimError, match="built for action mode 'tendon' but the task uses "
                                       "'joint'") as err:
        evaluate(small_task, policy, goals=1)
    assert isinstance(err.value, StudioError)
    assert isinstance(policy.layout, TaskLayout)



def test_scripted_controller_shows_that_force_matters() -> None:
    """The scripted grasp lifts pens at 0 N; 1 N in a random direction (from the onset, 3 s)
    defeats some. The goal region is put where this design's planned grasp holds the pen,
    so the test measures the force, not where the goal region sits."""
    plain = Task.for_design(PRESETS["v5"], objects=["pen"], scales=[1.0])
    k = plain.scene.index("pen_1")
    centre = plain.scene.grasp_center[k] - [0.0, 0.0, plain.scene.instances[k].rest_height]
    cfg = TaskConfig(goal_center=tuple(float(v) for v in centre))  # type: ignore[arg-type]
    task = Task.for_design(PRESETS["v5"], cfg, objects=["pen"])
    ev = evaluate(task, make_policy("scripted", task), forces=[0.0, 1.0], goals=8, nthread=2)
    curves = ev.curves.pivot(index="instance", columns="force", values="success")
    drop = curves[0.0] - curves[1.0]
    assert (drop > 0).any(), curves
    assert ev.success_at_zero > 0.0
    assert 0.0 < ev.auc < 100.0 * ev.success_at_zero


def test_scripted_adapter_maps_targets_to_actions() -> None:
    task = Task.for_design(PRESETS["v5"], objects=["sphere"], scales=[1.0])
    policy = make_policy("scripted", task)
    assert isinstance(policy, ScriptedPolicy)
    env = TaskEnv(task, np.zeros(3, dtype=int), seed=0, auto_reset=False)
    obs = env.observe()
    hold_mount = env.ctrl[:, :6].copy()
    for _ in range(20):  # into the descent: the hand has moved toward the object
        obs = env.step(policy.act(obs)).obs
    index = np.full(3, task.objects.index("sphere_1"))
    t = np.full(3, 21 * task.config.control_dt)
    mount, fingers = policy.script.targets(index, policy._xy, policy._yaw, t, policy._rows)
    a = policy.act(obs)
    env.apply_action(a)
    lo, hi = task.scene.ctrlrange[6:, 0], task.scene.ctrlrange[6:, 1]
    np.testing.assert_allclose(env.ctrl[:, 6:], np.clip(fingers, lo, hi), atol=1e-9)
    # Mount: a delta toward the script's target, saturating at the task's mount rates.
    rate = np.where(task.scene.mount_is_slide, task.config.mount_speed,
                    task.config.mount_turn_rate) * task.config.control_dt
    start = obs[:, task.layout.obs_slice("mount_target")]
    np.testing.assert_allclose(env.ctrl[:, :6], start + np.clip(mount - start, -rate, rate),
                               atol=1e-9)
    assert np.abs(env.ctrl[:, :6] - hold_mount).max() > 0.02  # it moved (m or rad)
    # The remembered start position is the object's world position (it rests near 0, 0).
    assert np.abs(policy._xy[:, :2]).max() <= task.config.object_xy_range + 2e-3
    env.close()


def test_a_paired_difference_is_a_gain_only_beyond_2_se():
    from studio.task.auc import difference_verdict

    assert difference_verdict(2.92, 0.97) == "a gain beyond 2 SE"  # 3.0 SE
    assert difference_verdict(-0.96, 1.29) == "inside the noise"
    assert difference_verdict(-2.0, 1.0) == "inside the noise"  # exactly 2 SE: not beyond
    assert difference_verdict(-2.3, 1.0) == "a loss beyond 2 SE"
    assert difference_verdict(1.5, 1.0, z=1.0) == "a gain beyond 1 SE"
    assert difference_verdict(5.0, float("nan")) == "no SE"

"""Benchmark v3 (metric `grasp-v3`): success at level grasp is a stable hold, the force
range reaches the grasps' limits, and the force sweep is fast where it can be exact."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError
from studio.policies.builtin import ScriptedPolicy
from studio.task.definition import FORCE_LEVELS, FORCE_MAX_N, LEFT_HAND_DIST, TaskConfig
from studio.task.env import Task, TaskEnv
from studio.task.metric import evaluate
from studio.task.sweep import ForceSweep


# ---- the rules ---------------------------------------------------------------------------
def test_the_metric_version_names_the_hold_rule_and_the_force_range() -> None:
    assert TaskConfig().metric_version == \
        "grasp-v3:hold,pos0.02,rot0.4,lift0.03,ep5s,onset3s,ramp0.1s,F30N/31"
    assert (FORCE_MAX_N, FORCE_LEVELS) == (30.0, 31)
    paper = TaskConfig(force_max=1.0, force_levels=11)
    assert paper.metric_version.endswith(",F1N/11")
    assert paper.metric_version != TaskConfig().metric_version
    # The hold is taken at the force's onset; at onset 0 (force from the first step) at 3 s.
    assert TaskConfig().hold_steps == 75 == TaskConfig(force_onset_s=0.0).hold_steps
    for bad, match in (({"force_max": 0.0}, "force_max = 0.0"),
                       ({"force_max": float("inf")}, "force_max = inf"),
                       ({"force_levels": 1}, "force_levels = 1")):
        with pytest.raises(SimError, match=match):
            TaskConfig(**bad)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def sphere() -> Task:
    return Task.for_design(PRESETS["v5"], objects=["sphere"], scales=[1.0])


def _to_hold(task: Task, force: float = 0.0, n: int = 2) -> tuple[TaskEnv, ScriptedPolicy]:
    """An env of `n` episodes run by the script up to the hold time (the force's onset)."""
    env = TaskEnv(task, np.zeros(n, dtype=int), force, seed=3, auto_reset=False)
    pol = ScriptedPolicy(task)
    obs = env.observe()
    goal = task.layout.obs_slice("goal_pos")
    assert np.all(obs[:, goal] == 0.0)  # no goal before the hold time
    for _ in range(task.config.hold_steps):
        obs = env.step(pol.act(obs)).obs
    return env, pol


def _place_object(env: TaskEnv, row: int, offset_palm: np.ndarray) -> None:
    """Move row's object by `offset_palm` [m] (palm frame) from its hold, at rest."""
    import mujoco

    s, k = env.scene, int(env.instance[row])
    m, d = s.models[k], env._scratch[k]
    state = env.sim.state[row].copy()
    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(m, d)
    rot = d.site("palm_center").xmat.reshape(3, 3)
    qo = s.offsets["qpos"] + s.object_qadr
    state[qo: qo + 3] = d.site("palm_center").xpos + rot @ (env.hold_pos[row] + offset_palm)
    state[s.offsets["qvel"] + s.object_vadr: s.offsets["qvel"] + s.object_vadr + 6] = 0.0
    env.sim.state[row] = state
    env._forward(row, k, state)


def test_the_hold_at_the_onset_becomes_the_goal(sphere: Task) -> None:
    env, pol = _to_hold(sphere)
    with env:
        assert env.held.all()  # the script has lifted the sphere by 3 s
        obs = env.observe()
        np.testing.assert_allclose(obs[:, sphere.layout.obs_slice("goal_pos")], env.hold_pos)
        np.testing.assert_allclose(env.hold_pos, env._sens("task_object_pos", 3))
        terms = env.terms()
        assert terms.success.all() and np.all(terms.pos_err < 1e-9)


def test_a_held_object_pushed_3_cm_off_its_hold_fails(sphere: Task) -> None:
    env, _ = _to_hold(sphere)
    with env:
        _place_object(env, 0, np.array([0.03, 0.0, 0.0]))
        _place_object(env, 1, np.array([0.01, 0.0, 0.0]))  # within the 2 cm tolerance
        terms = env.terms()
        np.testing.assert_allclose(terms.pos_err, [0.03, 0.01], atol=2e-4)
        assert terms.success.tolist() == [False, True]


def test_an_object_that_left_the_hand_fails_for_good(sphere: Task) -> None:
    env, pol = _to_hold(sphere, n=1)
    with env:
        _place_object(env, 0, np.array([LEFT_HAND_DIST + 0.1, 0.0, 0.0]))  # beside the hand
        obs = env.observe()
        for _ in range(6):  # 0.24 s untouched, 15 cm off its hold
            obs = env.step(pol.act(obs)).obs
        assert env.left_at[0] > 0 and env.settled[0]
        _place_object(env, 0, np.zeros(3))  # even back at its hold it stays a failure
        assert not env.terms().success[0]


def test_a_hand_that_holds_away_from_every_goal_region_succeeds() -> None:
    """v2 scored v5 with a longer proximal phalanx as missing board 1 (held 4.9 cm from the
    presets' goal region, never dropped); v3 scores the hold the hand achieved."""
    from studio.task.goal_region import GOAL_CENTERS

    design = replace(PRESETS["v5"], proximal_length=48.0, name="long")
    task = Task.for_design(design, objects=["board"], scales=[1.0])
    env, pol = _to_hold(task, n=4)
    with env:
        obs = env.observe()
        for _ in range(task.config.episode_steps - task.config.hold_steps):
            out = env.step(pol.act(obs))
            obs = out.obs
        far = np.linalg.norm(env.hold_pos - np.asarray(GOAL_CENTERS["board_1"]), axis=1)
        assert np.all(far > 0.02)  # every hold lies outside the v2 goal's tolerance
        assert out.success.all()


# ---- the force sweep ---------------------------------------------------------------------
class _Table(ForceSweep):
    """A sweep whose episodes are looked up in a table of outcomes [U, K]."""

    def __init__(self, table: np.ndarray, exact: bool = False) -> None:
        self.table = table
        self.grid, self.exact, self.shared = np.arange(table.shape[1], dtype=float), exact, 0
        self.simulated = self.steps = self.non_monotone = self.diverged = 0
        self.max_batch, self.progress_fn, self.task = 4096, None, None
        self._known = self._total = 0

    def run(self, instance, goal):  # type: ignore[override]
        self._total = len(instance) * self.grid.size
        return self._chunk(np.asarray(instance), np.asarray(goal))

    def _round(self, pre, memory, inst, keys, cu, cl):  # type: ignore[override]
        self.simulated += cu.size
        return self.table[cu, cl]


def _monotone_table(k: int = 11) -> np.ndarray:
    rows = [np.arange(k) < t for t in range(k + 1)]  # holds up to level t - 1
    return np.array(rows, dtype=bool)


def test_bisection_equals_exact_on_monotone_cells() -> None:
    table = _monotone_table()
    fast = _Table(table)
    out = fast.run(np.arange(len(table)), np.zeros(len(table), dtype=int))
    np.testing.assert_array_equal(out, table)
    assert fast.non_monotone == 0
    # Two end levels per cell plus at most ceil(log2(10)) = 4 for the ones that give way.
    assert fast.simulated <= 2 * len(table) + 4 * (len(table) - 2)
    exact = _Table(table, exact=True)
    np.testing.assert_array_equal(exact.run(np.arange(len(table)), np.zeros(12, int)), table)
    assert exact.simulated == table.size > 2 * fast.simulated


def test_a_cell_that_fails_at_0_and_holds_at_fmax_runs_every_level() -> None:
    odd = np.array([[False, True, False, True, True, True, False, True, True, True, True]])
    sweep = _Table(odd)
    np.testing.assert_array_equal(sweep.run(np.zeros(1, int), np.zeros(1, int)), odd)
    assert sweep.non_monotone == 1 and sweep.simulated == odd.size
    exact = _Table(odd, exact=True)
    exact.run(np.zeros(1, int), np.zeros(1, int))
    assert exact.non_monotone == 1


def test_fast_and_exact_sweeps_agree_on_real_episodes() -> None:
    task = Task.for_design(PRESETS["v5"], objects=["pen", "sphere"], scales=[0.75, 1.25])
    kw = dict(goals=3, seed=2, forces=np.linspace(0.0, 30.0, 11))
    fast = evaluate(task, ScriptedPolicy(task), **kw)  # type: ignore[arg-type]
    exact = evaluate(task, ScriptedPolicy(task), exact=True, **kw)  # type: ignore[arg-type]
    assert exact.non_monotone == 0
    assert fast.per_instance_goal == exact.per_instance_goal and fast.auc == exact.auc
    assert fast.steps < exact.steps and fast.simulated < exact.simulated == exact.episodes
    # Not a vacuous match: the force changes outcomes within the range.
    curve = exact.curve["success"].to_numpy()
    assert curve[0] == 1.0 and 0.0 < curve[-1] < 0.9
    assert exact.metric_version.endswith(",F30N/11")


# ---- the recorded re-score -----------------------------------------------------------------
def _score_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "score_v3.py"
    spec = importlib.util.spec_from_file_location("score_v3", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_recorded_presets_show_a_force_that_matters_and_no_ceiling() -> None:
    """benchmarks/results/metric_v3.json (scripts/score_v3.py): for every preset the force
    costs at least 15 points (M - 100 S(0) <= -15) and at most 4 of 18 instances sit at
    M >= 95 %, at every seed; it was measured under today's metric version."""
    import json

    doc = json.loads(_score_script().OUT.read_text(encoding="utf-8"))
    assert doc["metric_version"] == TaskConfig().metric_version
    for name, rows in doc["presets"].items():
        for seed, row in rows.items():
            assert row["auc_minus_100_s0"] <= -15.0, (name, seed)
            assert len(row["instances_at_95"]) <= 4, (name, seed, row["instances_at_95"])
            assert row["auc_se"] <= 1.0, (name, seed)
        # the thumb matters: its ablation costs grasps
        assert doc["ablate_thumb"][name]["minus_full"] < -10.0


def test_the_docs_table_is_the_recorded_one() -> None:
    import json
    from pathlib import Path

    script = _score_script()
    doc = json.loads(script.OUT.read_text(encoding="utf-8"))
    page = (Path(__file__).resolve().parents[1] / "docs" / "task-and-metric.md").read_text()
    assert script.tables(doc) in page


def test_the_readme_tour_quotes_the_recorded_figures() -> None:
    import json
    from pathlib import Path

    doc = json.loads(_score_script().OUT.read_text(encoding="utf-8"))
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    v5 = doc["presets"]["v5"]["0"]
    assert f"# M = {v5['auc']:.1f} +- {v5['auc_se']:.1f} %" in readme
    pair = doc["paired"]["fabricated"]["v6-v5"]["per_seed"]["0"]
    assert f"# M(v6) - M(v5) = {pair['diff']:+.1f} +- {pair['diff_se']:.1f}" in readme
    assert f"# no thumb: {doc['ablate_thumb']['v5']['auc']:.1f} %" in readme
    assert f"# the paper's 0-1 N: {doc['paper_range']['v5']['auc']:.1f} %" in readme

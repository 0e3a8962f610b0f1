"""A search from a preset whose shipped expert predates the metric starts from its script."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import PRESETS
from studio.policies.builtin import ScriptedPolicy
from studio.policies.checkpoint import load_checkpoint, load_policy
from studio.policies.experts import POLICY_DIR, expert_metric_version, is_current
from studio.search import PoolEntry, SearchConfig
from studio.search.pool import create_run, entry_policy
from studio.search.store import sha256_file
from studio.task.definition import TaskConfig
from studio.task.env import Task, TaskEnv


@pytest.mark.sim
def test_an_untrained_residual_plays_its_script_exactly(tmp_path):
    from studio.learn.trainer import untrained_residual

    design = PRESETS["v3"]
    path = untrained_residual(design, tmp_path / "v3.pt")
    doc = load_checkpoint(path)[1]
    assert doc["base"] == "scripted" and doc["training"]["steps"] == 0
    assert expert_metric_version(path) == TaskConfig().metric_version
    task = Task.for_design(design)
    policy, script = load_policy(path, task), ScriptedPolicy(task)
    with TaskEnv(task, np.arange(18), np.full(18, 0.5), seed=1, auto_reset=False) as env:
        obs = env.observe()
        for _ in range(30):  # approach and descent: the script moves every action
            a = policy.act(obs)
            assert np.array_equal(a, script.act(obs))
            obs = env.step(a).obs


def test_a_stale_shipped_expert_seeds_the_run_with_its_script(tmp_path, stale_v3):
    shipped_v5 = stale_v3.parent / "v5.pt"
    assert not is_current(stale_v3) and is_current(shipped_v5)
    # the shipped v3 and v5 experts are trained under benchmark v3 (the fixture's copy of
    # v3's is stale)
    assert is_current(POLICY_DIR / "v3.pt") and is_current(POLICY_DIR / "v5.pt")
    assert entry_policy(PoolEntry("v3")) is None
    assert entry_policy(PoolEntry("v5")) == shipped_v5
    config = SearchConfig.for_budget("tiny", initial_pool=(PoolEntry("v3"), PoolEntry("v5")))
    with create_run(tmp_path / "run", config) as store:
        seeds = store.designs().sort_values("key")
        events = " | ".join(store.events().message)
    v3, v5 = (tmp_path / "run" / p for p in seeds.policy)
    assert sha256_file(v5) == sha256_file(shipped_v5)  # a current expert: copied
    assert load_checkpoint(v3)[1]["training"]["untrained"] is True
    assert is_current(v3)
    assert "seed v3 from its script" in events

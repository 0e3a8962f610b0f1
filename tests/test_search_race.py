"""Racing (studio/search/race.py): goal batches joined into one evaluation, the paired drop
rule, and a raced search loop with the stand-in simulation of test_search_run.py."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_search_run import FAKE, RACED, _config, fake_worker, seed_policies  # noqa: F401

from studio.errors import SearchError, SimError
from studio.search.algorithm import run_search
from studio.search.race import race
from studio.search.store import RunStore
from studio.search.transfer import TransferConfig
from studio.task.metric import Evaluation, combine


def _ev(per_goal, offset: int = 0) -> Evaluation:
    """An evaluation of one instance at two forces whose goals score `per_goal` [%]."""
    per_goal = tuple(float(v) for v in per_goal)
    m = float(np.mean(per_goal))
    curves = pd.DataFrame({"instance": ["x", "x"], "object": ["x", "x"], "scale": [1.0, 1.0],
                           "force": [0.0, 1.0], "success": [m / 100, m / 100],
                           "episodes": [len(per_goal)] * 2})
    return Evaluation(curves=curves, auc=m, per_instance={"x": m}, per_object={"x": m},
                      forces=(0.0, 1.0), episodes=2 * len(per_goal), wall_s=1.0, level="grasp",
                      metric_version="test", goals=len(per_goal), seed=0, per_goal=per_goal,
                      per_instance_goal={"x": per_goal}, goal_offset=offset)


def _batches(values):
    calls = []

    def score(offset: int, n: int) -> Evaluation:
        calls.append((offset, n))
        return _ev(values[offset:offset + n], offset)
    return score, calls


def test_a_design_clearly_worse_than_its_reference_is_dropped_after_few_batches():
    rng = np.random.default_rng(0)
    ref = 60 + rng.normal(0, 5, 32)
    worse = ref - 12 + rng.normal(0, 2, 32)  # paired: the same episodes, 12 points lower
    score, calls = _batches(worse)
    ev, result = race(_ev(worse[:4]), score, ref, batch=4, goals=32, against_id=7)
    assert result.dropped and result.goals == ev.goals < 32 and result.against == 7
    assert result.diff + 2 * result.diff_se < 0
    assert ev.per_goal == pytest.approx(worse[:ev.goals])
    assert calls == [(g, 4) for g in range(4, ev.goals, 4)]  # consecutive batches, no repeat


def test_an_equal_or_better_design_runs_to_the_full_count_and_its_m_is_that_of_all_goals():
    rng = np.random.default_rng(1)
    ref = 60 + rng.normal(0, 5, 32)
    for shift in (0.0, 3.0):
        better = ref + shift + rng.normal(0, 0.5, 32)
        score, calls = _batches(better)
        ev, result = race(_ev(better[:4]), score, ref, batch=4, goals=30)
        assert not result.dropped and result.goals == ev.goals == 30
        assert calls[-1] == (28, 2)  # the last batch is cut to the full count
        assert ev.auc == pytest.approx(np.mean(better[:30]))
        assert ev.per_goal == pytest.approx(better[:30])
        assert ev.episodes == 60 and ev.wall_s == pytest.approx(1.0 + len(calls))


def test_a_race_needs_the_reference_s_goals_and_batches_in_order():
    with pytest.raises(SearchError, match="needs the reference's M at 32 goals"):
        race(_ev([50] * 4), _batches([50] * 32)[0], [50] * 8, batch=4, goals=32)
    with pytest.raises(SimError, match="consecutive goals"):
        combine(_ev([50] * 4), _ev([50] * 4, offset=8))
    with pytest.raises(SearchError, match="race_goals = 2; must be an integer in \\[4, "):
        TransferConfig(eval_goals=4, race_goals=2)


@pytest.mark.sim
def test_goal_batches_combine_into_the_evaluation_of_all_their_goals():
    """Real episodes: goals 0-1 and 2-3 run apart, joined, are goals 0-3 run at once."""
    from studio.design import PRESETS
    from studio.policies.factory import make_policy
    from studio.policies.place import task_for
    from studio.task.metric import evaluate

    task = task_for(PRESETS["v5"])
    policy = make_policy("scripted", task)
    kw = {"instances": ["board_1", "pen_0.75"], "seed": 5, "nthread": 1}
    whole = evaluate(task, policy, goals=4, **kw)
    joined = combine(evaluate(task, policy, goals=2, **kw),
                     evaluate(task, policy, goals=2, goal_offset=2, **kw))
    assert joined.per_goal == pytest.approx(whole.per_goal)
    assert joined.per_instance == pytest.approx(whole.per_instance)
    assert joined.auc == pytest.approx(whole.auc) and joined.auc_se == pytest.approx(whole.auc_se)
    assert joined.curves.success.to_numpy() == pytest.approx(whole.curves.success.to_numpy())
    assert joined.episodes == whole.episodes and joined.goals == 4


def test_a_raced_search_pools_survivors_confirmed_by_their_race(tmp_path, seed_policies):  # noqa: F811
    RACED.clear()
    config = _config(seed_policies, **{**FAKE, "race": True, "eval_goals": 2,
                                       "confirm_goals": 8, "confirm_top": 3})
    summary = run_search(tmp_path / "run", config, worker_fn=fake_worker)
    assert summary["status"] == "finished"
    with RunStore.open(tmp_path / "run") as store:
        designs = store.designs().set_index("id", drop=False)
        stones = designs[designs.kind == "stone"]
        races = {int(s.id): store.event_data(f"design:{s.key}") for s in stones.itertuples()}
        # every stone raced against a confirmed pool design (the seeds are confirmed first)
        assert RACED and len(RACED) == len(stones)
        assert all(designs.loc[ref, "confirmed"] for ref, _ in RACED)
        dropped = [i for i, d in races.items() if d["race"]["dropped"]]
        kept = [i for i, d in races.items() if not d["race"]["dropped"]]
        assert dropped and kept
        assert not designs.loc[dropped, "in_pool"].any()
        assert (designs.loc[dropped, "status"] == "failed").all()
        for i in kept:  # a survivor's race is its confirmation: 8 goals at the run's seed
            row = designs.loc[i]
            assert row.confirmed and row.confirmed_goals == 8 and row.confirmed_seed == FAKE["seed"]
            assert row.confirmed_auc == pytest.approx(row.auc)
        for i in dropped:
            assert races[i]["goals"] == 2 and not designs.loc[i, "confirmed"]
    # the run's report counts them, and the goals each kind cost
    import argparse

    from studio.bench import search as bench_search

    doc = bench_search.run(argparse.Namespace(run_dir=str(tmp_path / "run"), top=3, presets="",
                                              plot=str(tmp_path / "p.png")))
    r = doc["racing"]
    assert (r["stones_raced"], r["dropped"], r["kept"]) == (len(races), len(dropped), len(kept))
    assert (r["goals_per_dropped"], r["goals_per_kept"]) == (2.0, 8.0)
    assert r["episodes_per_kept"] == 8 * r["episodes_per_goal"]
    assert doc["config"]["race"] is True and doc["algorithm"] == "ga"
    assert r["seconds_per_kept"] is not None and r["seconds_per_dropped"] is not None
    # wall time is the run's working time; work time the sum of its tasks' times
    with RunStore.open(tmp_path / "run") as store:
        assert doc["wall_s"] == pytest.approx(store.working_time(), abs=0.1)
        with store.transaction() as c:  # the stand-in's tasks take no time: 5 s a stone
            c.execute("UPDATE designs SET wall_s = 5.0 WHERE kind = 'stone'")
    args = argparse.Namespace(run_dir=str(tmp_path / "run"), top=3, presets="",
                              plot=str(tmp_path / "p.png"))
    doc = bench_search.run(args)
    assert doc["work_s"] >= 5.0 * len(races) and doc["designs_per_work_hour"] > 0
    # a store from before survivors' confirmations were recorded as 0 s held the stone's
    # time there again: it is still counted once
    with RunStore.open(tmp_path / "run") as store, store.transaction() as c:
        c.executemany("UPDATE designs SET confirmed_wall_s = wall_s WHERE id = ?",
                      [(i,) for i in kept])
    assert bench_search.run(args)["work_s"] == doc["work_s"]
    assert all(set(t["distance_to_presets"]) == {"v3", "v5", "v6", "v7"} for t in doc["top"])

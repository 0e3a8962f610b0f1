"""Search runs: the loop with a stand-in simulation (fast), a real tiny run in-process, SIGTERM
and resume of a run process, and the `studio search` / `studio runs` command lines.

The stand-in replaces only `studio.search.transfer.transfer` and the evaluation inside a worker
(a made-up M that grows toward v7), so everything else (sampling, messages, store, retries,
resume) runs as in a real search.
"""

from __future__ import annotations

import argparse
import json
import re
import sqlite3
import time
from pathlib import Path
from types import SimpleNamespace
from unittest import mock

import numpy as np
import pandas as pd
import pytest

from studio.cli import main
from studio.design import PRESETS, HandDesign
from studio.errors import SearchError
from studio.progress import Progress
from studio.search import (
    SEARCH_BUDGETS,
    PoolEntry,
    RunStore,
    SearchConfig,
    create_run,
    run_search,
    start_run,
    stop_run,
)
from studio.search.chain import run_task
from studio.search.store import sha256_file
from studio.search.transfer import StoneRecord, stepping_stones

OPTIMUM = PRESETS["v7"].normalized()


# ---- the stand-in simulation ---------------------------------------------------------------
def _fake_auc(x: np.ndarray) -> float:
    return float(60.0 - 100.0 * np.linalg.norm(np.asarray(x) - OPTIMUM))


class _FakeEval:
    """An Evaluation's fields: M_g spread evenly over +-1 % about M (its SE known)."""

    def __init__(self, auc: float, goals: int = 1, seed: int = 0) -> None:
        self.auc, self.success_at_zero, self.wall_s = auc, 0.5, 0.0
        self.goals, self.seed = goals, seed
        self.per_goal = tuple(auc + np.linspace(-1.0, 1.0, goals)) if goals > 1 else (auc,)
        self.auc_se = float(np.std(self.per_goal, ddof=1) / np.sqrt(goals)) if goals > 1 \
            else None

    def to_json(self) -> dict:
        return {"per_object": {"sphere": self.auc}, "curve": [{"force": 0.0, "success": 0.5}],
                "auc_se": self.auc_se}


DROP: dict[str, float] = {}
"""Design name -> how much lower its true M is than its screened M: what an evaluation of
DROP_AT goals or more shows (screens here run 1 goal, tiny confirmations 2)."""
DROP_AT = 4
CONFIRMING: list[str] = []
"""Names of the designs whose confirmation (an evaluation given should_stop) started."""
LUCK: dict[str, float] = {}
"""Design name -> how much higher its screens and confirmations read than the held-out
episodes of a validation show (a design chosen for its luck)."""
VALIDATING: list[str] = []
"""Names of the designs whose validation (an evaluation at FAKE's seed + 1) started."""


def _fake_evaluate(design: dict, policy: str, goals: int, seed: int,
                   should_stop=None) -> _FakeEval:
    from studio.search.chain import EvaluationCut

    assert Path(policy).is_file()
    d = HandDesign.from_json(design)
    held_out = seed == FAKE["seed"] + 1
    if should_stop is not None:
        (VALIDATING if held_out else CONFIRMING).append(d.name)
        if should_stop():
            raise EvaluationCut("evaluation stopped on request")
    drop = DROP.get(d.name, 0.0) if goals >= DROP_AT else 0.0
    luck = 0.0 if held_out else LUCK.get(d.name, 0.0)
    return _FakeEval(_fake_auc(d.normalized()) - drop + luck, goals, seed)


RACED: list[tuple[int | None, float]] = []
"""(reference id, reference M) of every stone raced by the stand-in."""


def _fake_race(auc: float, config, race_against, race_ref) -> tuple[dict | None, int, list]:
    """A race's record without the physics: dropped when M is more than a point below the
    reference's mean (after the screen), else scored to `race_goals`."""
    if config.race_goals is None or race_against is None:
        goals = config.eval_goals
        return None, goals, list(_FakeEval(auc, goals).per_goal)
    ref = float(np.mean(race_against[:config.race_goals]))
    RACED.append((race_ref, ref))
    dropped = auc < ref - 1.0
    goals = config.eval_goals if dropped else config.race_goals
    race = {"dropped": dropped, "goals": goals, "diff": auc - ref, "diff_se": 0.3,
            "against": race_ref}
    return race, goals, list(_FakeEval(auc, goals).per_goal)


def _fake_transfer(source, source_policy, target, out_dir, config, *, progress_fn=None,
                   should_stop=None, race_against=None, race_ref=None):
    """transfer()'s contract without the physics: same stones, stop rules and records."""
    from studio.learn.budgets import BUDGETS

    out, failed, records = Path(out_dir), 0, []
    out.mkdir(parents=True, exist_ok=True)
    assert Path(source_policy).is_file()
    stones = stepping_stones(source.normalized(), target.normalized(), config.xi, config.epsilon)
    for k, x in enumerate(stones, start=1):
        design = HandDesign.from_normalized(x, fingertip=target.fingertip)
        auc = _fake_auc(design.normalized())
        policy = out / f"stone_{k:02d}.pt"
        policy.write_bytes(f"{out.name}/{k}".encode())
        passed = auc >= config.q
        steps = 0 if passed else BUDGETS[config.stone_budget].total_steps
        if not passed and should_stop is not None and should_stop():
            steps //= 2  # fine-tuning cut short by a stop request
        race, goals, per_goal = _fake_race(auc, config, race_against, race_ref)
        tuned = not passed
        passed = passed and not (race is not None and race["dropped"])
        failed = 0 if passed else failed + 1
        rec = StoneRecord(k, design.parameters(), float(np.linalg.norm(target.normalized() - x)),
                          auc, 0.5, tuned, passed, steps, 0.0, str(policy), q=config.q,
                          zero_shot_auc=auc - (0.5 if tuned else 0.0), goals=goals,
                          seed=config.seed, per_goal=per_goal, race=race,
                          auc_se=_FakeEval(auc, goals).auc_se)
        records.append(rec)
        if progress_fn is not None:
            progress_fn(Progress(k, len(stones), "stones", result=rec))
        if failed >= config.max_failed or (should_stop is not None and should_stop()):
            break
    return records


CRASH = {"chain:3": 0}
"""Candidates whose first try raises (an unexpected error, like a dead worker)."""


def fake_worker(task, emit, should_stop):
    if CRASH.get(task.key) == 1:
        CRASH[task.key] = 2
        raise RuntimeError("worker lost")
    with mock.patch("studio.search.transfer.transfer", _fake_transfer), \
            mock.patch("studio.search.chain._evaluate", _fake_evaluate):
        run_task(task, emit, should_stop)


@pytest.fixture(scope="module")
def seed_policies(tmp_path_factory):
    """Untrained ppo policies for v3 and v5, in the `studio train` format (1 s, not 15 s:
    the runs below never need a policy that has learned anything)."""
    from fault_helpers import seed_policies as make

    return make(tmp_path_factory.mktemp("policies"))


def _config(policies, **changes) -> SearchConfig:
    pool = (PoolEntry("v3", policies["v3"]), PoolEntry("v5", policies["v5"]))
    return SearchConfig.for_budget("tiny", **{"initial_pool": pool, "executor": "inline",
                                              **changes})


def _no_duplicates_and_sound(store: RunStore) -> None:
    assert store.integrity_check() == []
    d = store.designs()
    assert d.key.is_unique
    assert not d[d.kind == "stone"].duplicated(["candidate_id", "stone"]).any()


# ---- the loop, with the stand-in -----------------------------------------------------------
FAKE = {"N": 6, "xi": 0.05, "q": -18.0, "theta_M": 0.1, "seed": 3}


def test_algorithm_1_with_a_stand_in_simulation(tmp_path, seed_policies):
    summary = run_search(tmp_path / "run", _config(seed_policies, **FAKE), worker_fn=fake_worker)
    assert summary["status"] == "finished"
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)
        designs, cands = store.designs().set_index("id", drop=False), store.candidates()
        stones = designs[designs.kind == "stone"]
        assert len(cands) == 6 and set(cands.status) <= {"done", "abandoned", "infeasible"}
        # every stone with M > q joins the pool; bad ones are kept with their scores
        assert (stones.in_pool == (stones.auc >= FAKE["q"])).all()
        cands = cands[cands.status != "infeasible"]  # never run (test_infeasible_candidates...)
        assert 0 < stones.in_pool.sum() < len(stones)
        assert summary["pool_size"] == 2 + stones.in_pool.sum()
        for c in cands.itertuples():
            chain = stones[stones.candidate_id == c.id].sort_values("stone")
            assert chain.stone.tolist() == list(range(1, len(chain) + 1))
            # parents and source were pool members created before the candidate
            for ref in (c.parent_a, c.parent_b, c.source_id):
                assert designs.loc[ref, "in_pool"] and designs.loc[ref, "created_at"] <= c.created_at
            src = np.asarray(designs.loc[c.source_id, "vector"])
            assert c.stones_planned == len(stepping_stones(src, np.asarray(c.vector), 0.05))
            # the source is the nearest pool design at sampling time
            pool_then = designs[(designs.in_pool == 1) & (designs.created_at <= c.created_at)]
            dists = [np.linalg.norm(np.asarray(v) - np.asarray(c.vector)) for v in pool_then.vector]
            assert designs.loc[c.source_id, "id"] == pool_then.id.iloc[int(np.argmin(dists))]
            # lineage: each stone descends from the one before, the first from the source
            lineage = [c.source_id]
            for s in chain.itertuples():
                assert s.lineage[-len(lineage):] == lineage
                lineage = [*lineage, s.id]
            if c.status == "done":
                assert len(chain) == c.stones_planned
                assert np.allclose(chain.vector.iloc[-1], c.vector)  # the last stone is the candidate
            else:
                assert (chain.status.iloc[-2:] == "failed").all()  # 2 failures in a row
        assert summary["best"]["score"] == pytest.approx(designs.score.max())


def test_a_relative_threshold_pools_the_stones_that_keep_their_source_s_m(tmp_path,
                                                                            seed_policies):
    q_frac = 1.02
    summary = run_search(tmp_path / "run", _config(seed_policies, **{**FAKE, "q_frac": q_frac}),
                         worker_fn=fake_worker)
    assert summary["status"] == "finished"
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)
        designs = store.designs().set_index("id", drop=False)
        stones = designs[designs.kind == "stone"]
        assert not designs[designs.kind == "seed"].auc.isna().any()  # scored before any chain
        # (no confirmation moves a score here: the stand-in's confirmed M is its screened M)
        source_m = designs.loc[stones.source_id, "auc"].to_numpy()
        assert (stones.in_pool == (stones.auc >= q_frac * source_m)).all()
        recorded = [store.event_data(f"candidate:{int(c)}")["q"] for c in stones.candidate_id]
        assert recorded == pytest.approx(list(q_frac * source_m))
        # the stand-in's M falls and rises across the space: some stones keep 102 % of their
        # source's M, some do not (FAKE's absolute q of -18 % would pass them all)
        assert 0 < stones.in_pool.sum() < len(stones) and (stones.auc >= FAKE["q"]).all()
        abandoned = store.candidates().query("status == 'abandoned'")
        for c in abandoned.itertuples():  # the reason names the chain's own threshold
            q = q_frac * designs.loc[c.source_id, "auc"]
            assert f"scored below q = {q:.4g} %" in c.error


def test_a_chain_s_relative_threshold_comes_from_its_source_s_confirmed_m(tmp_path,
                                                                          seed_policies):
    # v5's screened M is 6 points above its true one (what its confirmation shows): chains
    # sampled from v5 after its confirmation must keep the confirmed M, not the lucky screen.
    q_frac = 1.0
    DROP["v5"] = 6.0
    try:
        summary = run_search(tmp_path / "run", _config(seed_policies, **{
            **CONFIRM, "q_frac": q_frac}), worker_fn=fake_worker)
    finally:
        DROP.clear()
    assert summary["status"] == "finished"
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)
        designs = store.designs().set_index("id", drop=False)
        cands = store.candidates().set_index("id", drop=False)
        cands = cands[cands.status != "infeasible"]
        sources = {"confirmed": 0, "screened": 0}
        for c in cands.itertuples():
            src = designs.loc[int(c.source_id)]
            # the chain's q, recorded when the candidate was sampled
            q = store.event_data(f"candidate:{c.id}")["q"]
            if pd.notna(src.confirmed_at) and src.confirmed_at <= c.created_at:
                assert q == pytest.approx(q_frac * src.confirmed_auc)
                sources["confirmed"] += 1
            else:  # its source was not confirmed yet: its screened M
                assert q == pytest.approx(q_frac * src.auc)
                sources["screened"] += 1
            chain = designs[designs.candidate_id == c.id]
            assert (chain.in_pool == (chain.auc >= q)).all()  # pooled when it keeps q
            stone_q = [store.event_data(f"design:{k}")["q"] for k in chain.key]
            assert stone_q == pytest.approx([q] * len(chain))  # each stone judged on it
        assert sources["confirmed"] and sources["screened"]  # both cases happened
        v5 = designs[designs.name == "v5"].iloc[0]
        assert v5.confirmed_auc == pytest.approx(v5.auc - 6.0)
        from_v5 = cands[cands.source_id == v5.id]
        assert len(from_v5) and all(  # the lucky screen never set a chain's bar
            store.event_data(f"candidate:{int(c)}")["q"] == pytest.approx(q_frac * v5.confirmed_auc)
            for c in from_v5.id)


def test_infeasible_candidates_are_recorded_and_never_pooled(tmp_path, seed_policies):
    from studio.geometry.interference import Interference, Overlap, interference

    # Near v3/v5, fingers whose yaws turn toward each other overlap: with FAKE's seed some
    # candidates are infeasible by the real check.
    summary = run_search(tmp_path / "run", _config(seed_policies, **FAKE), worker_fn=fake_worker)
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)
        cands, designs = store.candidates(), store.designs()
        bad = cands[cands.status == "infeasible"]
        assert 0 < len(bad) < len(cands)
        assert summary["candidates"]["infeasible"] == len(bad)
        for c in bad.itertuples():
            check = interference(HandDesign.from_parameters(c.parameters))
            assert not check.feasible and c.error == check.describe()
            assert c.error.startswith("fingers ") and " overlap by " in c.error
            assert store.stones(c.id).empty  # no chain was run for it
        for c in cands[cands.status != "infeasible"].itertuples():
            assert interference(HandDesign.from_parameters(c.parameters)).feasible
        for d in designs[designs.in_pool == 1].itertuples():
            assert interference(HandDesign.from_parameters(d.parameters)).feasible

    # A stone on the way whose fingers overlap is kept with its score but never pooled, even
    # when it scores above q (a stand-in check passes candidates, named c<i>, and fails
    # every stone, named c<i>s<k>).
    def check(design):
        if "s" not in design.name:
            return interference(design)
        return Interference((Overlap("index", "middle", 100.0, 0.0),))

    with mock.patch("studio.search.algorithm.interference", check):
        run_search(tmp_path / "run2", _config(seed_policies, **FAKE), worker_fn=fake_worker)
    with RunStore.open(tmp_path / "run2") as store:
        designs = store.designs()
        stones = designs[designs.kind == "stone"]
        assert len(stones) and (stones.auc >= FAKE["q"]).any()
        assert not stones.in_pool.any()
        assert store.summary()["pool_size"] == 2  # the seeds only
        assert "fingers overlap: not pooled" in " ".join(store.events().message)


def test_stop_and_resume_give_the_uninterrupted_run(tmp_path, seed_policies):
    config = _config(seed_policies, **FAKE)
    run_search(tmp_path / "a", config, worker_fn=fake_worker)
    flag = {"stop": False, "stones": 0}

    def progress(p):
        flag["stones"] += "stone" in p.message
        flag["stop"] = flag["stones"] >= 1  # stop after the first stone is recorded

    s = run_search(tmp_path / "b", config, worker_fn=fake_worker, progress_fn=progress,
                   should_stop=lambda: flag["stop"])
    assert (s["status"], s["candidates"]["running"]) == ("stopped", 1)
    assert len(RunStore.open(tmp_path / "b").stones(1)) == 1
    s = run_search(tmp_path / "b", resume=True, worker_fn=fake_worker)
    assert s["status"] == "finished"
    with RunStore.open(tmp_path / "a") as a, RunStore.open(tmp_path / "b") as b:
        _no_duplicates_and_sound(b)
        da, db = a.designs(), b.designs()
        assert da.key.tolist() == db.key.tolist()
        assert np.allclose(np.vstack(da.vector.to_list()), np.vstack(db.vector.to_list()))
        assert np.allclose(da.auc, db.auc) and (da.in_pool == db.in_pool).all()
        ca, cb = a.candidates(), b.candidates()
        # same generator state on resume (the resumed chain's stones differ by rounding only)
        assert np.allclose(np.vstack(ca.vector.to_list()), np.vstack(cb.vector.to_list()),
                           rtol=0, atol=1e-12)
        assert ca.status.tolist() == cb.status.tolist()
        assert a.meta("rng_state") == b.meta("rng_state")
        assert b.stones(1).policy.iloc[1].startswith("policies/c0001/from01/")


def test_a_crashed_chain_is_retried_from_its_last_stone(tmp_path, seed_policies):
    CRASH["chain:3"] = 1
    s = run_search(tmp_path / "run", _config(seed_policies, **FAKE), worker_fn=fake_worker)
    assert CRASH["chain:3"] == 2 and s["status"] == "finished"
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)
        retries = store.events().query("kind == 'retry'").message.tolist()
        assert retries == ["chain:3: RuntimeError: worker lost; try 2 of 3"]


def test_a_stone_cut_short_by_a_stop_is_done_again_on_resume(tmp_path, seed_policies):
    from studio.learn.budgets import BUDGETS

    # q = 99: every stone is fine-tuned and fails; the chain is abandoned after 2 in a row
    config = _config(seed_policies, **{**FAKE, "N": 1, "q": 99.0})
    flag = {"stop": False}
    s = run_search(tmp_path / "run", config, worker_fn=fake_worker,
                   progress_fn=lambda p: flag.update(stop="stone" in p.message),
                   should_stop=lambda: flag["stop"])
    store = RunStore.open(tmp_path / "run")
    assert s["status"] == "stopped"
    assert store.stones(1).stone.tolist() == [1]  # stone 2 was cut short: not recorded
    s = run_search(tmp_path / "run", resume=True, worker_fn=fake_worker)
    stones = store.stones(1)
    assert stones.stone.tolist() == [1, 2]
    assert (stones.env_steps == BUDGETS["tiny"].total_steps).all()
    assert not stones.in_pool.any() and (stones.status == "failed").all()
    assert store.candidates().status.tolist() == ["abandoned"]
    assert store.candidates().error.iloc[0] == "2 stones in a row scored below q = 99 %"
    assert s["pool_size"] == 2 and s["designs_evaluated"] == 4


# ---- confirmed scores ----------------------------------------------------------------------
CONFIRM = {**FAKE, "confirm_top": 3, "confirm_goals": DROP_AT}


def _confirmed_top_is_sound(store: RunStore, k: int, goals: int, seed: int) -> None:
    top = store.top(k, pool_only=True)
    assert len(top) == k and top.confirmed.all()
    d = store.designs()
    done = d[d.confirmed]
    assert (done.confirmed_goals == goals).all() and (done.confirmed_seed == seed).all()
    assert done.confirmed_per_goal.map(len).eq(goals).all()
    assert np.allclose(done.confirmed_per_goal.map(np.mean), done.confirmed_auc)
    confirms = store.events().query("kind == 'confirm'")
    assert confirms.key.is_unique and len(confirms) == len(done)  # each design once


def test_a_screened_high_design_confirmed_lower_drops_in_the_ranking(tmp_path, seed_policies,
                                                                   capsys):
    from studio.commands.runs import top_json
    from studio.search.confirm import paired_difference
    from studio.ui.gallery import elite_markdown

    # Without confirmation the pool ranks by its screened scores.
    run_search(tmp_path / "a", _config(seed_policies, **{**CONFIRM, "confirm_top": 0}),
               worker_fn=fake_worker)
    with RunStore.open(tmp_path / "a") as a:
        screened = a.top(10, pool_only=True)
        assert not screened.confirmed.any() and a.summary()["designs_confirmed"] == 0
    stones = screened[screened.kind == "stone"]
    high = stones.iloc[0]  # the best screened stone: its true M is 30 points lower
    DROP[high["name"]] = 30.0
    try:
        summary = run_search(tmp_path / "b", _config(seed_policies, **CONFIRM),
                             worker_fn=fake_worker)
    finally:
        DROP.clear()
    assert summary["status"] == "finished"
    with RunStore.open(tmp_path / "b") as b:
        _no_duplicates_and_sound(b)
        _confirmed_top_is_sound(b, 3, DROP_AT, FAKE["seed"])
        d = b.designs().set_index("key")
        # confirmations change no pool membership: the GA sampled the same designs
        assert d.index.tolist() == a_keys(tmp_path / "a")
        row = d.loc[high["key"]]
        assert row.confirmed and row.auc == pytest.approx(high["auc"])
        assert row.confirmed_auc == pytest.approx(high["auc"] - 30.0) == row.score
        assert row.in_pool  # still an elite, ranked by its confirmed score
        top = b.top(10, pool_only=True)
        assert high["key"] not in top.key.tolist()[:3]
        ranked = b.pool().sort_values(["score", "id"], ascending=[False, True])
        assert top.id.tolist() == ranked.id.tolist()[:10]
        assert summary["best"]["confirmed"] and summary["best"]["id"] == top.id.iloc[0]
        assert summary["best"]["score"] == pytest.approx(top.score.iloc[0])
        assert summary["designs_confirmed"] == int(d.confirmed.sum()) > 3
        # the snapshot (the gallery's) ranks the same way and marks each score
        snap = b.snapshot()
        assert [e.id for e in snap.elites[:10]] == top.id.tolist()
        assert snap.best_auc == pytest.approx(top.score.iloc[0])
        names = {e.id: e.name for e in snap.elites}
        e_high = snap.elite(int(row.id))
        assert e_high is not None and e_high.confirmed and e_high.score == row.confirmed_auc
        text = elite_markdown(7, e_high, names)
        assert text.startswith(f"**rank 7 · M {row.confirmed_auc:.1f} %** ± "
                               f"{row.confirmed_auc_se:.1f} confirmed · design {row.id} ")
        assert f"confirmed at {DROP_AT} goals; screened M {row.auc:.1f} %" in text
        unconfirmed = next(e for e in snap.elites if not e.confirmed and e.auc is not None)
        assert f"M {unconfirmed.auc:.1f} %** screened · " in elite_markdown(9, unconfirmed, names)
        # `studio runs top` (text and JSON) ranks by the score and marks it
        rows = top_json(b, 10, pool_only=True)
        assert [r["id"] for r in rows] == top.id.tolist()
        assert all(r["confirmed"] for r in rows[:3])
        assert all({"score", "score_se", "confirmed", "auc", "auc_se"} <= set(r) for r in rows)
        # two confirmed designs compare paired (the same episodes): B - A of their M_g
        first, second = (int(i) for i in top.id.iloc[:2])
        pd_ = paired_difference(b, first, second)
        assert pd_["diff"] == pytest.approx(d.set_index("id").loc[second, "confirmed_auc"]
                                            - d.set_index("id").loc[first, "confirmed_auc"],
                                            abs=1e-4)
        assert pd_["diff_se"] == pytest.approx(0.0, abs=1e-9)  # the same spread of M_g
        assert (pd_["goals"], pd_["seed"]) == (DROP_AT, FAKE["seed"])
        never = int(d[~d.confirmed].id.iloc[0])
        with pytest.raises(SearchError, match=f"design #{never} has no confirmed score"):
            paired_difference(b, first, never)
    assert main(["runs", "top", str(tmp_path / "b"), "-k", "5", "--pool"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 5 and all(" % confirmed  pool" in line for line in lines[:3])
    assert main(["runs", "show", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    best = next(line for line in out.splitlines() if "best: design " in line)
    assert f"best: design {summary['best']['name']} (#{summary['best']['id']}) M " in best
    assert " % confirmed" in best
    assert f"confirmed {summary['designs_confirmed']}" in out


def a_keys(run: Path) -> list[str]:
    with RunStore.open(run) as store:
        return store.designs().key.tolist()


def test_a_stop_mid_confirmation_is_confirmed_again_on_resume(tmp_path, seed_policies):
    config = _config(seed_policies, **CONFIRM)
    run_search(tmp_path / "a", config, worker_fn=fake_worker)
    CONFIRMING.clear()
    # stop the run as its third confirmation starts: it is cut, not recorded
    s = run_search(tmp_path / "b", config, worker_fn=fake_worker,
                   should_stop=lambda: len(CONFIRMING) >= 3)
    cut = CONFIRMING[2]
    assert s["status"] == "stopped"
    with RunStore.open(tmp_path / "b") as b:
        d = b.designs()
        assert not d[d.name == cut].confirmed.any()
        assert int(d.confirmed.sum()) == 2
    CONFIRMING.clear()
    s = run_search(tmp_path / "b", resume=True, worker_fn=fake_worker)
    assert s["status"] == "finished"
    assert CONFIRMING[0] == cut  # the first thing the resumed run did again
    with RunStore.open(tmp_path / "a") as a, RunStore.open(tmp_path / "b") as b:
        _no_duplicates_and_sound(b)
        _confirmed_top_is_sound(b, 3, DROP_AT, FAKE["seed"])
        da, db = a.designs(), b.designs()
        assert da.key.tolist() == db.key.tolist()
        assert (da.confirmed == db.confirmed).all()
        assert np.allclose(da.score, db.score)
        assert b.top(3, pool_only=True).id.tolist() == a.top(3, pool_only=True).id.tolist()


def test_a_run_is_complete_only_when_its_top_k_is_confirmed(tmp_path, seed_policies):
    # a finished run without confirmations, whose config then asks for them
    run = tmp_path / "run"
    run_search(run, _config(seed_policies, **{**CONFIRM, "N": 2, "confirm_top": 0}),
               worker_fn=fake_worker)
    with RunStore.open(run) as store:
        store.set_meta(config={**store.meta("config"), "confirm_top": 3})
    # every candidate has ended, but a stop during the first confirmation leaves it stopped
    CONFIRMING.clear()
    s = run_search(run, resume=True, worker_fn=fake_worker,
                   should_stop=lambda: len(CONFIRMING) >= 1)
    assert s["status"] == "stopped" and s["designs_confirmed"] == 0
    assert s["candidates"]["running"] == 0
    # confirmations that keep failing as if their worker died fail the run, past the retries
    def no_confirmations(task, emit, should_stop):
        if task.key.startswith("confirm:"):
            raise RuntimeError("worker lost")
        fake_worker(task, emit, should_stop)

    with pytest.raises(SearchError, match=r"confirming design #\d+ failed: RuntimeError: "
                                          r"worker lost"):
        run_search(run, resume=True, worker_fn=no_confirmations)
    with RunStore.open(run) as store:
        assert store.summary()["status"] == "failed"
        retries = store.events().query("kind == 'retry'").message.tolist()
        assert retries[-1].startswith("confirm:") and retries[-1].endswith("try 3 of 3")
    s = run_search(run, resume=True, worker_fn=fake_worker)
    assert s["status"] == "finished"
    with RunStore.open(run) as store:
        _confirmed_top_is_sound(store, 3, DROP_AT, FAKE["seed"])


def test_a_run_of_an_old_store_resumes_migrated_and_confirms_its_top_k(tmp_path,
                                                                       seed_policies):
    from fault_helpers import as_version_1

    from studio.search.config import SearchConfig
    from studio.task.metric import DEFAULT_GOALS

    run = tmp_path / "run"
    run_search(run, _config(seed_policies, **{**CONFIRM, "confirm_top": 0}),
               worker_fn=fake_worker)
    with RunStore.open(run) as store:  # its config as an older studio stored it
        old = {k: v for k, v in store.meta("config").items() if not k.startswith("confirm_")}
        store.set_meta(config=old)
        keys = store.designs().key.tolist()
    as_version_1(run)
    s = run_search(run, resume=True, worker_fn=fake_worker)
    assert s["status"] == "finished"
    with RunStore.open(run) as store:
        assert store.meta("schema_version") == 3
        assert store.designs().key.tolist() == keys  # nothing new sampled, nothing lost
        _no_duplicates_and_sound(store)
        # the defaults of a config without the fields: the top 10 at the reporting goals
        assert (SearchConfig().confirm_top, SearchConfig().confirm_goals) == (10, DEFAULT_GOALS)
        _confirmed_top_is_sound(store, 10, DEFAULT_GOALS, FAKE["seed"])


# ---- validated scores ----------------------------------------------------------------------
VALIDATE = {**CONFIRM, "validate_top": 2}


def _validated_is_sound(store: RunStore) -> None:
    """The best 2 by confirmed M and both seeds validated once, at the held-out seed, after
    every chain and confirmation."""
    top = store.top(2, pool_only=True)
    d = store.designs()
    want = set(top.id) | set(d[d.kind == "seed"].id)
    done = d[d.validated]
    assert set(done.id) == want
    assert (done.validated_seed == FAKE["seed"] + 1).all() and \
        (done.validated_goals == DROP_AT).all()
    assert np.allclose(done.validated_per_goal.map(np.mean), done.validated_auc)
    assert done.validated_at.min() >= max(d.confirmed_at.max(),
                                          store.candidates().finished_at.max())
    validations = store.events().query("kind == 'validate'")
    assert validations.key.is_unique and len(validations) == len(want)


def test_a_finished_run_validates_its_best_and_its_seeds_on_held_out_episodes(
        tmp_path, seed_policies, capsys):
    from studio.bench.search import run as bench_search
    from studio.search.confirm import paired_difference, validation_set
    from studio.ui.compare import parameter_differences
    from studio.ui.gallery import elite_markdown

    run_search(tmp_path / "a", _config(seed_policies, **CONFIRM), worker_fn=fake_worker)
    with RunStore.open(tmp_path / "a") as a:
        top = a.top(10, pool_only=True)
        lucky = top[top.kind == "stone"].iloc[0]  # the best stone, by 6 points of luck
        assert not a.designs().validated.any()  # validate_top 0 (the tiny budget's)
    LUCK[lucky["name"]] = 6.0
    try:
        s = run_search(tmp_path / "b", _config(seed_policies, **VALIDATE), worker_fn=fake_worker)
    finally:
        LUCK.clear()
    assert s["status"] == "finished"
    with RunStore.open(tmp_path / "b") as b:
        n = len(validation_set(b, 2))
        assert s["designs_validated"] == n >= 3  # the best two and the seeds (one may be both)
        _no_duplicates_and_sound(b)
        _confirmed_top_is_sound(b, 3, DROP_AT, FAKE["seed"])
        _validated_is_sound(b)
        row = b.design(int(b.designs().query(f"key == '{lucky['key']}'").id.iloc[0]))
        assert int(row.id) in b.top(2, pool_only=True).id.tolist()  # ranked by its luck ...
        assert row.validated_auc == pytest.approx(row.confirmed_auc - 6.0)  # ... not held out
        v5 = int(b.designs().query("name == 'v5'").id.iloc[0])
        pair = paired_difference(b, v5, int(row.id), held_out=True)
        assert pair["seed"] == FAKE["seed"] + 1
        assert pair["diff"] == pytest.approx(row.validated_auc - b.design(v5).validated_auc,
                                             abs=1e-4)
        # the gallery's card says it, against the best validated seed
        snap = b.snapshot()
        best = snap.elite(int(row.id))
        assert best is not None and best.validated
        ref = snap.reference
        assert ref is not None and ref.kind == "seed"
        assert ref.validated_auc == max(e.validated_auc for e in snap.elites
                                        if e.kind == "seed")
        text = elite_markdown(1, best, {e.id: e.name for e in snap.elites}, ref)
        d, _ = best.validated_vs(ref)
        assert f"**validated M {row.validated_auc:.1f} ± " in text
        assert f"(seed {FAKE['seed'] + 1}) · vs seed `{ref.name}` {d:+.1f} ± 0.0: a " in text
        head, _ = parameter_differences(ref, best)  # the compare tab, A the seed
        assert (f"Validated on held-out episodes (seed {FAKE['seed'] + 1}): A "
                f"{ref.validated_auc:.1f} %, B {best.validated_auc:.1f} %, B − A paired "
                f"{d:+.1f} ± 0.0: a ") in head
        assert "Validated" not in parameter_differences(ref, snap.elites[-1])[0] or \
            snap.elites[-1].validated
        report = bench_search(argparse.Namespace(run_dir=str(tmp_path / "b"), top=3, presets="",
                                                 plot=str(tmp_path / "p.png")))
    first = report["top"][0]
    assert first["validated"]["auc"] == pytest.approx(row.validated_auc, abs=1e-3)
    assert first["validated"]["vs_seeds"]["v5"]["diff"] == pytest.approx(pair["diff"])
    assert report["designs_validated"] == n and report["validation_seeds"] == [FAKE["seed"] + 1]
    assert main(["runs", "show", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert f"validated {n}" in out and f"; validated {row.validated_auc:.2f} +- " in out


def test_a_stop_mid_validation_is_validated_again_on_resume(tmp_path, seed_policies):
    from studio.search.confirm import validation_set

    config = _config(seed_policies, **VALIDATE)
    VALIDATING.clear()
    s = run_search(tmp_path / "run", config, worker_fn=fake_worker,
                   should_stop=lambda: len(VALIDATING) >= 2)
    assert s["status"] == "stopped" and s["designs_validated"] == 1
    cut = VALIDATING[1]
    VALIDATING.clear()
    s = run_search(tmp_path / "run", resume=True, worker_fn=fake_worker)
    assert s["status"] == "finished"
    assert VALIDATING[0] == cut
    with RunStore.open(tmp_path / "run") as store:
        assert s["designs_validated"] == len(validation_set(store, 2))
        _no_duplicates_and_sound(store)
        _validated_is_sound(store)


def test_local_worker_processes(tmp_path, seed_policies):
    config = _config(seed_policies, **{**FAKE, "N": 3}, executor="local", workers=2)
    s = run_search(tmp_path / "run", config, worker_fn=fake_worker)
    assert s["status"] == "finished" and s["candidates"]["sampled"] == 3
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)


def test_missing_or_corrupted_policies_are_reported_not_loaded(tmp_path, seed_policies,
                                                               monkeypatch):
    monkeypatch.setattr("studio.policies.experts.POLICY_DIR", tmp_path / "no-experts")
    with pytest.raises(SearchError, match="initial pool entry 'v5' has no policy: there is no "
                                          "shipped expert"):
        create_run(tmp_path / "r0", SearchConfig(initial_pool=(PoolEntry("v5"),)))
    with pytest.raises(SearchError, match="policy file 'nope.pt' does not exist"):
        create_run(tmp_path / "r1", SearchConfig(initial_pool=(PoolEntry("v5", "nope.pt"),)))
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00garbage")
    with pytest.raises(SearchError, match="is not a readable torch checkpoint.*not loaded"):
        create_run(tmp_path / "r2", SearchConfig(initial_pool=(PoolEntry("v5", str(junk)),)))
    assert not (tmp_path / "r2").exists()  # nothing written for a bad pool
    # a stone's policy corrupted while the run was stopped: the resume refuses to use it
    flag = {"stop": False}
    run_search(tmp_path / "run", _config(seed_policies, **FAKE), worker_fn=fake_worker,
               progress_fn=lambda p: flag.update(stop="stone" in p.message),
               should_stop=lambda: flag["stop"])
    store = RunStore.open(tmp_path / "run")
    policy = tmp_path / "run" / store.stones(1).policy.iloc[-1]
    policy.write_bytes(b"flipped bits")
    with pytest.raises(SearchError, match="does not match the sha256 recorded when it was "
                                          "written .changed or corrupted.; it was not loaded"):
        run_search(tmp_path / "run", resume=True, worker_fn=fake_worker)
    s = store.summary()
    assert s["status"] == "failed" and "does not match the sha256" in s["reason"]


# ---- real simulation -----------------------------------------------------------------------
@pytest.mark.sim
def test_tiny_search_end_to_end_in_process(tmp_path, seed_policies):
    # q = -1: the (untrained) policy passes every stone, so nothing is fine-tuned
    config = _config(seed_policies, N=1, q=-1.0)
    s = run_search(tmp_path / "run", config)
    assert (s["status"], s["designs_evaluated"], s["pool_size"]) == ("finished", 3, 3)
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)
        d = store.designs()
        stone = d[d.kind == "stone"].iloc[0]
        assert stone.auc == 0.0 and stone.in_pool and not stone.fine_tuned
        assert set(stone.per_object) == {"barbell", "board", "cross3d", "pen", "ring", "sphere"}
        assert [p["force"] for p in stone.curve] == pytest.approx(np.linspace(0, 30, 31).tolist())
        assert d.loc[d.kind == "seed", "auc"].tolist() == [0.0, 0.0]
        assert np.allclose(stone.vector, store.candidates().vector.iloc[0])
        # the tiny budget confirms the best at 2 goals, by a real evaluation
        _confirmed_top_is_sound(store, 1, 2, 0)
        confirmed = d[d.confirmed].iloc[0]
        assert confirmed.confirmed_auc == 0.0 and confirmed.confirmed_per_goal == [0.0, 0.0]
        assert set(confirmed.confirmed_per_object) == set(stone.per_object)
        assert len(confirmed.confirmed_curve) == 31


def test_a_real_confirmation_cut_by_a_stop_reports_nothing(seed_policies):
    from studio.search.chain import ConfirmTask

    design = PRESETS["v5"].to_json()
    task = ConfirmTask(7, design, seed_policies["v5"], sha256_file(seed_policies["v5"]), 2, 5)
    assert task.key == "confirm:7"
    polls = {"n": 0}

    def stop_soon() -> bool:
        polls["n"] += 1
        return polls["n"] > 3  # a few control steps in

    out: list = []
    run_task(task, out.append, stop_soon)
    assert out == [] and polls["n"] == 4  # cut at once, not reported


def test_a_run_records_its_metric_and_one_of_another_metric_is_not_resumed(tmp_path,
                                                                           seed_policies):
    from studio.search.pool import current_metric_version

    config = _config(seed_policies, **{**FAKE, "N": 1})
    run_search(tmp_path / "run", config, worker_fn=fake_worker)
    with RunStore.open(tmp_path / "run") as store:
        assert store.meta("metric_version") == current_metric_version()
        assert store.summary()["metric_version"] == current_metric_version()
        assert store.snapshot().metric_version == current_metric_version()
        store.set_meta(metric_version="grasp-v1:pos0.02,rot0.4,lift0.03,ep2s")
    with pytest.raises(SearchError, match="was scored under metric grasp-v1.*start a new run"):
        run_search(tmp_path / "run", resume=True, worker_fn=fake_worker)


def _wait_for_stones(run: Path, proc, n: int) -> None:
    db = sqlite3.connect(run / "run.sqlite")
    deadline = time.monotonic() + 120
    while db.execute("SELECT COUNT(*) FROM designs WHERE kind = 'stone'").fetchone()[0] < n:
        assert proc.poll() is None and time.monotonic() < deadline, (run / "run.log").read_text()
        time.sleep(0.1)
    db.close()


@pytest.mark.slow
def test_sigterm_kill_and_resume_of_a_run_process(tmp_path, seed_policies):
    config = _config(seed_policies, N=2, xi=0.04, q=-1.0, executor="local", workers=1,
                     evaluate_seeds=False)
    run = tmp_path / "run"
    # SIGTERM after the first stone is recorded: the run stops at a stone boundary
    proc = start_run(run, config)
    _wait_for_stones(run, proc, 1)
    assert stop_run(run)  # SIGTERM to the pid the run recorded
    assert proc.wait(timeout=120) == 0, (run / "run.log").read_text()
    assert not stop_run(run)  # nothing runs there any more
    with RunStore.open(run) as store:
        s = store.summary()
        assert s["status"] == "stopped" and s["candidates"]["done"] < 2, s
        stopped_at = len(store.designs())
    # resumed, then killed with SIGKILL while its next stone is being scored
    proc = start_run(run, resume=True)
    _wait_for_stones(run, proc, stopped_at - 1)
    proc.kill()
    proc.wait(timeout=30)
    with RunStore.open(run) as store:
        s = store.summary()
        assert s["status"] == "failed" and "ended without closing the run" in s["reason"]
        assert store.integrity_check() == []
        pool_before = set(store.pool().key)
    # resumed again, to the end
    proc = start_run(run, resume=True)
    assert proc.wait(timeout=240) == 0, (run / "run.log").read_text()
    with RunStore.open(run) as store:
        s = store.summary()
        assert s["status"] == "finished" and s["candidates"]["done"] == 2, s
        _no_duplicates_and_sound(store)
        d, c = store.designs(), store.candidates()
        assert pool_before <= set(store.pool().key)  # no elite lost
        for cand in c.itertuples():  # every chain ends at its candidate
            chain = store.stones(cand.id)
            assert len(chain) == cand.stones_planned
            assert np.allclose(chain.vector.iloc[-1], cand.vector)
        messages = store.events().message.tolist()
        assert "run stopped: stopped on request; `studio search --resume` continues it" in messages
        assert messages[-1] == "run finished"
        for p, sha in zip(d.policy, d.policy_sha256, strict=True):
            assert sha256_file(run / p) == sha
    assert "[1/2] candidate" in (run / "run.log").read_text()


# ---- command lines -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fake_run(tmp_path_factory, seed_policies):
    run = tmp_path_factory.mktemp("runs") / "fake"
    run_search(run, _config(seed_policies, **FAKE), worker_fn=fake_worker)
    return run


def test_runs_show_and_top_json(fake_run, capsys):
    assert main(["runs", "show", str(fake_run), "--json"]) == 0
    show = json.loads(capsys.readouterr().out)
    assert show["status"] == "finished"
    assert {"status", "designs_evaluated", "pool_size", "best"} <= set(show)
    assert set(show["best"]) >= {"auc", "parameters"}
    assert show["best"]["parameters"]["fingertip"] in ("wedge", "flat")
    assert main(["runs", "top", str(fake_run), "-k", "3", "--json"]) == 0
    top = json.loads(capsys.readouterr().out)
    assert len(top) == 3
    assert all({"id", "auc", "parameters", "source_id", "stones", "in_pool"} <= set(r) for r in top)
    assert [r["score"] for r in top] == sorted((r["score"] for r in top), reverse=True)
    assert top[0]["score"] == show["best"]["score"] and top[0]["id"] == show["best"]["id"]
    assert main(["runs", "list", str(fake_run.parent), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["status"], r["N"]) for r in rows] == [("finished", 6)]


def test_runs_text_output(fake_run, capsys):
    assert main(["runs", "show", str(fake_run)]) == 0
    out = capsys.readouterr().out
    assert "finished" in out and "candidates 6/6 sampled" in out and "best: design " in out and " (#" in out
    assert main(["runs", "top", str(fake_run), "-k", "2"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2


def test_runs_export(fake_run, tmp_path, capsys):
    assert main(["runs", "export", str(fake_run), "--top", "2", "--format", "mjcf",
                 "--out", str(tmp_path / "mj")]) == 0
    folders = sorted(p.name for p in (tmp_path / "mj").iterdir())
    assert len(folders) == 2 and folders[0].startswith("rank01_design")
    assert (tmp_path / "mj" / folders[0] / "hand.xml").is_file()
    assert main(["runs", "export", str(fake_run), "--top", "1", "--format", "3mf",
                 "--out", str(tmp_path / "p")]) == 0
    (folder,) = (tmp_path / "p").iterdir()
    assert (folder / "hand.3mf").stat().st_size > 1000
    doc = json.loads((folder / "design.json").read_text())
    with RunStore.open(fake_run) as store:
        assert doc["parameters"] == store.top(1, pool_only=True).parameters.iloc[0]


def test_command_line_errors(fake_run, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("studio.policies.experts.POLICY_DIR", tmp_path / "no-experts")
    assert main(["runs", "show", str(tmp_path / "none")]) == 2
    assert "is not a run folder: run.sqlite is missing" in capsys.readouterr().err
    assert main(["search", "--run-dir", str(fake_run), "--resume", "--budget", "tiny"]) == 2
    assert "--resume keeps the run's stored config" in capsys.readouterr().err
    assert main(["runs", "stop", str(fake_run), "--wait", "0"]) == 2
    assert "is not running; nothing to stop" in capsys.readouterr().err
    assert main(["search", "--run-dir", str(tmp_path / "new"), "--budget", "tiny"]) == 2
    assert "initial pool entry 'v3' has no policy" in capsys.readouterr().err
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"N": 0}))
    assert main(["search", "--run-dir", str(tmp_path / "new"), "--config", str(cfg)]) == 2
    assert "c.json: N = 0; must be an integer >= 1" in capsys.readouterr().err


def test_search_defaults_to_the_quick_budget(tmp_path, capsys, monkeypatch):
    seen = {}

    def foreground(run_dir, config, **kwargs):
        seen["config"] = config
        return {"status": "finished", "designs_evaluated": 0, "pool_size": 0, "best": None}

    monkeypatch.setattr("studio.search.runner.run_foreground", foreground)
    assert main(["search", "--run-dir", str(tmp_path / "run")]) == 0
    assert seen["config"] == SearchConfig.for_budget("quick")
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"q": 30.0}))
    assert main(["search", "--run-dir", str(tmp_path / "run"), "--config", str(cfg)]) == 0
    assert seen["config"] == SearchConfig.for_budget("quick", q=30.0)


def test_search_help_gives_each_budgets_size(capsys):
    from studio.search.config import BUDGET_WALL_TIME

    with pytest.raises(SystemExit):
        main(["search", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default quick)" in text
    for name, fields in SEARCH_BUDGETS.items():
        c = SearchConfig.for_budget(name)
        assert c.N == fields.get("N", SearchConfig().N)
        assert f"{name} ({c.N} candidates (mutation {c.theta_M:g} of each range" in text
        assert f"stones {c.transfer.xi:g} apart" in text
        assert f"{BUDGET_WALL_TIME[name]} on 2 cores)" in text
    assert "up to 5,400 fine-tuning steps a stone" in text  # tiny's stone budget
    assert "raced to 32 goals against the pool's K-th design (K 10), no fine-tuning" in text


def test_runs_list_of_an_empty_folder_says_where_it_looked(tmp_path, capsys):
    assert main(["runs", "list", str(tmp_path)]) == 0
    assert capsys.readouterr().out == f"No runs yet in {tmp_path.resolve()}\n"
    assert main(["runs", "list", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == []


def test_runs_top_calls_a_seed_a_seed(fake_run, capsys):
    assert main(["runs", "top", str(fake_run), "-k", "100"]) == 0
    lines = capsys.readouterr().out.splitlines()
    seeds = [line for line in lines if "seed" in line]
    assert len(seeds) == 2 and "from design" not in " ".join(seeds)
    assert "None" not in "\n".join(lines)
    assert any("from design" in line for line in lines if "candidate" in line)
    # Ranks and ids read differently: `rank 1 · design 26`.
    assert all(re.match(r"rank \d+ +· design \d+ ", line) for line in lines)
    assert [int(line.split()[1]) for line in lines] == list(range(1, len(lines) + 1))


@pytest.mark.slow
def test_a_quick_search_from_the_shipped_v3_and_v5_experts(tmp_path, capsys):
    """The quick budget from the shipped experts: 4 candidates, real transfer chains, scored
    by MuJoCo rollouts; it finishes, keeps every stone once, and its pool grows."""
    from studio.policies.experts import shipped

    assert {"v3", "v5"} <= set(shipped())
    rc = main(["search", "--run-dir", str(tmp_path / "run"), "--budget", "quick", "--json"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == "finished" and s["candidates"]["sampled"] == 4
    assert {seed["name"] for seed in s["seeds"]} == {"v3", "v5"}
    c = s["candidates"]
    # Every candidate ends done or refused as infeasible (fingers that overlap: sampled, never
    # simulated); each done one adds at least one stone to the two seeds.
    assert c["done"] + c["infeasible"] == 4 and c["done"] >= 2
    assert s["designs_evaluated"] >= 2 + c["done"] and s["pool_size"] >= 2
    with RunStore.open(tmp_path / "run") as store:
        _no_duplicates_and_sound(store)
        stones = store.designs().query("kind == 'stone'")
        assert (stones.auc > 0).all() and stones.curve.map(len).eq(31).all()


def test_bench_search_reports_cost_top_designs_and_preset_ranks(fake_run, tmp_path, capsys):
    plot = tmp_path / "progress.png"
    assert main(["bench", "search", "--run-dir", str(fake_run), "--top", "3", "--presets", "",
                 "--plot", str(plot), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    with RunStore.open(fake_run) as store:
        designs = store.designs()
        top = store.top(3, pool_only=True)
    stones = designs[designs.kind == "stone"]
    assert doc["designs"] == int(designs.auc.notna().sum()) and doc["stones"] == len(stones)
    assert doc["stones_fine_tuned"] == int(stones.fine_tuned.sum())
    assert doc["fine_tune_steps"] == int(stones.env_steps.sum())
    assert doc["metric_version"] and doc["config"]["N"] == FAKE["N"]
    assert [r["id"] for r in doc["top"]] == top.id.tolist()
    best = doc["top"][0]
    assert best["score"] == ("confirmed" if top.iloc[0].confirmed else "screened")
    assert set(best["placement"]) == {"thumb_x", "thumb_y", "thumb_yaw", "index_x", "index_y",
                                      "index_yaw", "middle_x", "middle_y", "middle_yaw",
                                      "ring_x", "ring_y", "ring_yaw"}
    assert set(best["vs_seeds"]) == {"v3", "v5"}  # None where a side is not confirmed
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and doc["plot"] == str(plot)
    # the stand-in's fine-tuning adds 0.5 points to a stone that fails
    tuned = doc["fine_tuning"]
    assert tuned["stones_trained"] == tuned["with_zero_shot_m"] == doc["stones_fine_tuned"] > 0
    assert tuned["gain_mean"] == pytest.approx(0.5) and tuned["passed_after"] == 0
    assert main(["bench", "search", "--run-dir", str(tmp_path)]) == 2  # a usage error
    assert "holds no run.sqlite" in capsys.readouterr().err


@pytest.mark.sim
def test_a_preset_ranks_on_its_shipped_scores_when_they_are_the_run_s_episodes():
    import pandas as pd

    from studio.bench.search import _preset
    from studio.policies.experts import POLICY_DIR

    shipped = json.loads((POLICY_DIR / "v6.metric.json").read_text())

    class Store:
        def meta(self, key):
            return {"metric_version": shipped["metric_version"]}[key]

    per_goal = np.asarray(shipped["per_goal"])
    pool = pd.DataFrame({"name": ["a", "b"], "confirmed": [True, True],
                         "confirmed_auc": [shipped["auc"] + 1.0, shipped["auc"] - 1.0],
                         "confirmed_per_goal": [list(per_goal + 1.0), list(per_goal - 1.0)]})
    out = _preset("v6", Store(), pool, {"confirm_goals": shipped["goals"],
                                        "seed": shipped["seed"]})
    assert out["scores_from"] == "v6.metric.json"  # no new episodes
    assert out["auc"] == pytest.approx(shipped["auc"], abs=1e-3)
    assert out["rank_among_confirmed"] == 2 and out["confirmed_in_pool"] == 2
    assert out["vs_best"] == {"best": "a", "diff": pytest.approx(-1.0), "diff_se": 0.0}

    # Measured on another MuJoCo: the shipped scores are not these episodes' (they are
    # played again, here by a stand-in evaluation).
    replayed = SimpleNamespace(per_goal=tuple(per_goal - 2.0))
    with mock.patch("mujoco.__version__", "9.9.9"), \
            mock.patch("studio.task.metric.evaluate", lambda *a, **k: replayed):
        out = _preset("v6", Store(), pool, {"confirm_goals": shipped["goals"],
                                            "seed": shipped["seed"]})
    assert out["scores_from"] == "evaluated"
    assert out["auc"] == pytest.approx(shipped["auc"] - 2.0, abs=1e-3)


def test_a_packed_demo_is_installed_once_into_an_empty_runs_folder(fake_run, tmp_path, capsys):
    from studio.policies.experts import POLICY_DIR
    from studio.search.demo import DEMO_MARK, install_demo, pack_demo
    from studio.search.store import policy_problem

    demos = tmp_path / "demos"
    doc = pack_demo(fake_run, demos / "demo-standard", top=2)
    packed = demos / "demo-standard"
    shipped = sorted(p.relative_to(packed).as_posix() for p in packed.rglob("*.pt"))
    # only the policies of the top designs and the seeds
    assert shipped == sorted(t["policy"] for t in [*doc["top"], *doc["seeds"]])
    assert {t["name"] for t in doc["seeds"]} <= {"v3", "v5"}
    assert not (packed / "run.sqlite-wal").exists()
    import sqlite3

    with sqlite3.connect(packed / "run.sqlite") as conn:  # a log line naming a shipped expert
        conn.execute("INSERT INTO events(time, kind, message) VALUES (0, 'seed', ?)",
                     (f"seed v5 from {POLICY_DIR / 'v5.pt'}",))
    again = tmp_path / "other" / "again"
    pack_demo(packed, again, top=2)
    with sqlite3.connect(again / "run.sqlite") as conn:
        logged = [m for (m,) in conn.execute("SELECT message FROM events")]
    assert "seed v5 from studio/policies/experts/v5.pt" in logged
    assert not any(str(POLICY_DIR) in m for m in logged)
    with RunStore.open(fake_run) as src, RunStore.open(packed, readonly=True) as copy:
        assert copy.integrity_check(check_files=False) == []
        assert len(copy.designs()) == len(src.designs())  # every design and score
        assert copy.top(2, pool_only=True).id.tolist() == [t["id"] for t in doc["top"]]
        for _, r in copy.top(2, pool_only=True).iterrows():
            assert policy_problem(packed / r["policy"], r["policy_sha256"]) is None
    # a runs folder with runs of its own is left alone
    own = tmp_path / "own"
    (own / "mine").mkdir(parents=True)
    (own / "mine" / "run.sqlite").write_bytes(b"")
    assert install_demo(own, root=demos) == [] and not (own / DEMO_MARK).exists()
    # an empty one gets the demo once; deleted, it does not come back
    runs = tmp_path / "runs"
    assert install_demo(runs, root=demos) == [runs / "demo-standard"]
    assert main(["runs", "show", str(runs / "demo-standard"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["designs_evaluated"] == doc["designs"]
    import shutil

    shutil.rmtree(runs / "demo-standard")
    assert install_demo(runs, root=demos) == [] and not (runs / "demo-standard").exists()
    with pytest.raises(SearchError, match="at least 1 design"):
        pack_demo(fake_run, demos / "x", top=0)


def test_the_shipped_demo_is_a_finished_run_ranked_by_confirmed_scores(tmp_path):
    """`studio/demo/demo-standard` (what a fresh install's studio shows first): a finished run
    whose top five are confirmed and whose top designs' policies ship and match their hash."""
    from studio.search.demo import install_demo, shipped_demos
    from studio.search.store import policy_problem

    assert [p.name for p in shipped_demos()] == ["demo-standard"]
    (folder,) = install_demo(tmp_path / "runs")
    with RunStore.open(folder, readonly=True) as store:
        assert store.summary()["status"] == "finished"
        assert store.integrity_check(check_files=False) == []
        top = store.top(5, pool_only=True)
        assert top.confirmed.all() and (top.confirmed_goals == 32).all()
        assert top.score.tolist() == sorted(top.score, reverse=True)
        for _, r in top.iterrows():
            assert policy_problem(folder / r["policy"], r["policy_sha256"]) is None

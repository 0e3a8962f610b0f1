"""The Ray executor on a private local Ray instance: the tiny search gives the local executor's
store and results; a Ray worker killed mid-chain has its chain retried from its last committed
stone, nothing lost; SIGTERM stops a Ray run at a stone boundary. Real simulation throughout,
from v3 and v5 experts trained here with the `tiny` budget.

Skipped where ray is not installed (`pip install '.[ray]'`), except the test of the message
that says how to install it.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SearchError
from studio.search import (
    PoolEntry,
    RunStore,
    SearchConfig,
    run_foreground,
    run_search,
    start_run,
)
from studio.search.chain import ChainTask, run_task
from studio.search.messages import StoneDone


@pytest.fixture(scope="module")
def ray_module():
    ray = pytest.importorskip("ray")
    # The stand-in workers below live in this test module, which Ray's workers cannot
    # import: send them by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    return ray


@pytest.fixture(scope="module")
def experts(ray_module, tmp_path_factory):
    """v3 and v5 policies trained with the `tiny` budget (residuals over the scripted grasp)."""
    from studio.learn.trainer import train_design

    folder = tmp_path_factory.mktemp("experts")
    return {name: str(train_design(PRESETS[name], folder / f"{name}.pt", "tiny").policy_path)
            for name in ("v3", "v5")}


def _config(experts: dict[str, str], **changes: object) -> SearchConfig:
    pool = (PoolEntry("v3", experts["v3"]), PoolEntry("v5", experts["v5"]))
    # One chain at a time: the loop is Algorithm 1 exactly, so two runs can be compared.
    return SearchConfig.for_budget("tiny", initial_pool=pool, **{"workers": 1, **changes})


def _schema(run: Path) -> dict[str, list[tuple]]:
    db = sqlite3.connect(run / "run.sqlite")
    try:
        tables = [r[0] for r in db.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
        schema = {t: db.execute(f"PRAGMA table_info({t})").fetchall() for t in tables}
        schema["sql"] = db.execute("SELECT type, name, sql FROM sqlite_master "
                                   "ORDER BY type, name").fetchall()
    finally:
        db.close()
    return schema


def _sound(store: RunStore) -> None:
    assert store.integrity_check() == []
    d = store.designs()
    assert d.key.is_unique
    assert not d[d.kind == "stone"].duplicated(["candidate_id", "stone"]).any()


def _ray_down(ray) -> None:
    """The run's private Ray instance was shut down, and SIGTERM's handler is the one it had
    before (ray.init replaces it)."""
    assert not ray.is_initialized()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# ---- the same search, local and Ray ---------------------------------------------------------
@pytest.mark.slow
def test_tiny_search_on_ray_matches_local(ray_module, experts, tmp_path):
    import torch

    # q = 99: every stone is fine-tuned (and fails), so training is compared too
    config = _config(experts, q=99.0)
    t0 = time.monotonic()
    local = run_search(tmp_path / "local", config)
    t1 = time.monotonic()
    on_ray = run_search(tmp_path / "ray", config, executor="ray")
    t2 = time.monotonic()
    print(f"tiny search: local {t1 - t0:.0f} s, ray {t2 - t1:.0f} s")
    _ray_down(ray_module)
    assert local["status"] == on_ray["status"] == "finished"
    assert _schema(tmp_path / "local") == _schema(tmp_path / "ray")
    with RunStore.open(tmp_path / "local") as a, RunStore.open(tmp_path / "ray") as b:
        _sound(a)
        _sound(b)
        assert a.meta("rng_state") == b.meta("rng_state")
        ca, cb = a.candidates(), b.candidates()
        same = ["id", "parent_a", "parent_b", "source_id", "stones_planned", "status"]
        assert ca[same].equals(cb[same])
        assert np.array_equal(np.vstack(ca.vector.to_list()), np.vstack(cb.vector.to_list()))
        da, db = a.designs(), b.designs()
        assert da.key.tolist() == db.key.tolist()
        assert np.array_equal(np.vstack(da.vector.to_list()), np.vstack(db.vector.to_list()))
        assert da.parameters.tolist() == db.parameters.tolist()
        # episodes are deterministic given their seeds, and so is fine-tuning (fixed seeds and
        # thread counts): the scores agree exactly, not just within a tolerance
        same = ["kind", "candidate_id", "stone", "source_id", "lineage", "in_pool", "status",
                "fine_tuned", "env_steps", "policy"]
        assert da[same].equals(db[same])
        assert da.fine_tuned.sum() == 2  # one stone per candidate
        # the same weights (a fine-tuned policy file also records its wall time and init path,
        # so the files and their sha256 differ there)
        for pa, pb in zip(da.policy, db.policy, strict=True):
            wa = torch.load(a.run_dir / pa, weights_only=False)["state_dict"]
            wb = torch.load(b.run_dir / pb, weights_only=False)["state_dict"]
            assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
        assert da.auc.tolist() == db.auc.tolist()
        assert da.success_at_zero.tolist() == db.success_at_zero.tolist()
        assert da.per_object.tolist() == db.per_object.tolist()
        assert da.curve.tolist() == db.curve.tolist()
        # the same designs confirmed, to the same scores (the top K: tiny's 1)
        assert da.confirmed.equals(db.confirmed) and da.confirmed.sum() >= 1
        assert np.array_equal(da.score, db.score, equal_nan=True)
        assert da.confirmed_per_goal.tolist() == db.confirmed_per_goal.tolist()
        assert (a.events().kind.value_counts().to_dict()
                == b.events().kind.value_counts().to_dict())
    assert local["pool_size"] == on_ray["pool_size"]
    assert local["best"] == on_ray["best"]


# ---- a Ray worker killed mid-chain ------------------------------------------------------------
def _wait_committed(run: Path, key: str, timeout: float = 120.0) -> None:
    """Until the run process has committed design `key` to the store (read-only)."""
    db = sqlite3.connect(f"file:{run / 'run.sqlite'}?mode=ro", uri=True, timeout=30)
    deadline = time.monotonic() + timeout
    try:
        while not db.execute("SELECT 1 FROM designs WHERE key = ?", (key,)).fetchone():
            assert time.monotonic() < deadline, f"{key} was never committed"
            time.sleep(0.2)
    finally:
        db.close()


def dies_after_its_first_stone(task, emit, should_stop):
    """run_task, but the first chain to record a stone kills its own Ray worker (SIGKILL) as
    soon as the run process has committed that stone (seeds and confirmations run as they
    are)."""
    if not isinstance(task, ChainTask):
        run_task(task, emit, should_stop)
        return
    run = Path(task.out_dir).parents[2]  # DIR/policies/cNNNN/fromKK
    marker = run / "killed-worker.pid"

    def emit_then_die(msg):
        emit(msg)
        if isinstance(msg, StoneDone) and not marker.exists():
            marker.write_text(str(os.getpid()))
            _wait_committed(run, f"c{msg.candidate_id}:s{msg.stone}")
            os.kill(os.getpid(), signal.SIGKILL)

    run_task(task, emit_then_die, should_stop)


CHAIN = {"N": 1, "xi": 0.06, "q": -100.0, "evaluate_seeds": False, "seed": 3}
"""One candidate 3 stones from its source; q = -100: every stone passes and joins the pool
without fine-tuning (a stone is one evaluation)."""


@pytest.mark.slow
def test_a_killed_ray_worker_has_its_chain_retried_from_its_last_stone(ray_module, experts,
                                                                        tmp_path):
    run = tmp_path / "run"
    s = run_search(run, _config(experts, **CHAIN), executor="ray",
                   worker_fn=dies_after_its_first_stone)
    _ray_down(ray_module)
    assert s["status"] == "finished", s
    killed = int((run / "killed-worker.pid").read_text())
    assert killed != os.getpid()  # a Ray worker died, not the run process
    with RunStore.open(run) as store:
        _sound(store)
        (cand,) = store.candidates().itertuples()
        assert cand.status == "done" and cand.stones_planned >= 2
        chain = store.stones(cand.id)
        assert chain.stone.tolist() == list(range(1, cand.stones_planned + 1))
        assert np.allclose(chain.vector.iloc[-1], cand.vector)  # the chain reached it
        # stone 1 came from the killed task; the retry went on from it, not from the start
        assert chain.policy.iloc[0] == "policies/c0001/from00/stone_01.pt"
        assert all(p.startswith("policies/c0001/from01/") for p in chain.policy.iloc[1:])
        assert chain.in_pool.all() and s["pool_size"] == 2 + len(chain)  # no elite lost
        (retry,) = store.events().query("kind == 'retry'").message
        assert retry.startswith("chain:1: ray task failed: ") and retry.endswith("try 2 of 3")


# ---- SIGTERM -----------------------------------------------------------------------------
@pytest.mark.slow
def test_sigterm_stops_a_ray_run_at_a_stone_boundary_and_resume_finishes(ray_module, experts,
                                                                          tmp_path):
    run = tmp_path / "run"

    def progress(p):  # what `studio runs stop` sends, once the first stone is committed
        if "stone 1/" in p.message:
            os.kill(os.getpid(), signal.SIGTERM)

    s = run_foreground(run, _config(experts, **CHAIN, executor="ray"), progress_fn=progress)
    _ray_down(ray_module)
    assert s["status"] == "stopped" and s["candidates"]["running"] == 1, s
    with RunStore.open(run) as store:
        _sound(store)
        # the chain ended at a stone boundary: after stone 1, or after the stone it had begun
        n, planned = len(store.stones(1)), store.candidates().stones_planned.iloc[0]
        assert planned == 3 and 1 <= n < planned
        assert store.stones(1).stone.tolist() == list(range(1, n + 1))
    s = run_search(run, resume=True)
    _ray_down(ray_module)
    assert s["status"] == "finished" and s["candidates"]["done"] == 1, s
    with RunStore.open(run) as store:
        _sound(store)
        assert len(store.stones(1)) == 3
        assert store.events().message.iloc[-1] == "run finished"


# ---- without ray -------------------------------------------------------------------------
HOW = ("executor 'ray' needs the ray package: pip install 'dash-studio[ray]' (in a checkout: "
       "pip install '.[ray]'), or use --executor local")


def test_executor_ray_without_ray_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    from studio.cli import main
    from studio.search.executors import make_executor

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(SearchError) as err:
        make_executor("ray", 2, lambda: False)
    assert str(err.value) == HOW
    # a run in the background or in the foreground fails at once and makes no run folder
    config = SearchConfig.for_budget("tiny", executor="ray")
    with pytest.raises(SearchError) as err:
        start_run(tmp_path / "bg", config)
    assert str(err.value) == HOW and not (tmp_path / "bg").exists()
    assert main(["search", "--run-dir", str(tmp_path / "fg"), "--budget", "tiny",
                 "--executor", "ray"]) == 2
    assert HOW in capsys.readouterr().err and not (tmp_path / "fg").exists()

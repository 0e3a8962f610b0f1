"""`studio bench search-quality` and the search v2 figures of `studio bench search`, on the
stand-in simulation of test_search_run.py."""

from __future__ import annotations

import argparse
import json

import pytest
from test_search_run import FAKE, _config, fake_worker, seed_policies  # noqa: F401

from studio.bench import search_quality
from studio.errors import SearchError
from studio.search.algorithm import run_search
from studio.search.store import RunStore


def _args(tmp_path, **kw) -> argparse.Namespace:
    return argparse.Namespace(**{"wall_min": 30.0, "algorithms": "ga,bo", "seeds": "0",
                                 "budget": "standard", "out_dir": str(tmp_path / "runs"),
                                 "plot": str(tmp_path / "q.png"), **kw})


@pytest.mark.slow
def test_search_quality_runs_each_algorithm_and_reports_held_out_gains(tmp_path,
                                                                        seed_policies):  # noqa: F811
    pool = _config(seed_policies).initial_pool
    changes = {"initial_pool": pool, "executor": "inline", "N": 4, "xi": 0.3, "eval_goals": 2,
               "confirm_goals": 8, "confirm_top": 3, "validate_top": 2}
    doc = search_quality.run(_args(tmp_path), worker_fn=fake_worker, changes=changes)
    assert [(r["algorithm"], r["seed"]) for r in doc["runs"]] == [("ga", 0), ("bo", 0)]
    for r in doc["runs"]:
        assert r["status"] == "finished" and r["designs"] >= 3 and r["designs_per_hour"] > 0
        assert r["goals_per_design"] >= 2 and r["episodes_per_design"] > 0
        if r["best"] is not None:  # the best stone, paired with v5 on held-out episodes
            assert r["best"]["held_out"] is not None and r["best"]["confirmed"] is not None
            assert set(r["best"]["distance_to_presets"]) == {"v3", "v5", "v6", "v7"}
        assert [p["diff"] for p in r["curve"]] == sorted(p["diff"] for p in r["curve"])
        # within its 30 min budget the whole curve (these runs end long before)
        assert r["best_confirmed_in_budget"] == (r["curve"][-1] if r["curve"] else None)
        assert r["best_confirmed_at_common"] == search_quality.best_at(r["curve"],
                                                                       doc["common_time_s"])
    assert doc["common_time_s"] == min(r["wall_s"] for r in doc["runs"])
    assert set(doc["by_algorithm"]) == {"ga", "bo"}
    for a in doc["by_algorithm"].values():  # a run without a held-out best is counted
        assert a["best_held_out_missing"] + len(a["best_held_out_diffs"]) == a["runs"] == 1
    assert (tmp_path / "q.png").read_bytes()[:4] == b"\x89PNG"
    # a second call reads the finished runs as they are
    again = search_quality.run(_args(tmp_path), worker_fn=fake_worker, changes=changes)
    assert json.dumps(again["runs"]) == json.dumps(doc["runs"])
    # --report-only with a seed not run yet: the finished runs, the others pending, none started
    report = search_quality.run(_args(tmp_path, seeds="0,1", report_only=True),
                                worker_fn=fake_worker, changes=changes)
    assert json.dumps(report["runs"]) == json.dumps(doc["runs"])
    assert [(p["algorithm"], p["seed"], p["status"]) for p in report["pending"]] == [
        ("ga", 1, "missing"), ("bo", 1, "missing")]
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["bo-s0", "ga-s0"]


def test_report_only_without_a_finished_run_is_an_error_that_starts_nothing(tmp_path):
    with pytest.raises(SearchError, match="no finished run"):
        search_quality.run(_args(tmp_path, report_only=True))
    assert not (tmp_path / "runs").exists()


def test_best_at_is_the_best_confirmed_design_by_a_time():
    curve = [{"t_s": 10.0, "diff": 1.0}, {"t_s": 50.0, "diff": 3.0}, {"t_s": 90.0, "diff": 7.0}]
    assert search_quality.best_at(curve, 5.0) is None  # nothing confirmed yet
    assert search_quality.best_at(curve, 50.0)["diff"] == 3.0  # a point at the time counts
    assert search_quality.best_at(curve, 89.9)["diff"] == 3.0  # not the tail's later gain
    assert search_quality.best_at(curve, 1e9)["diff"] == 7.0


def test_candidate_spacing_counts_twins_of_earlier_candidates():
    import numpy as np
    import pandas as pd

    d = 19
    v = [np.zeros(d), np.full(d, 0.5), np.full(d, 0.5) + 0.01, np.zeros(d) + 0.2]
    cands = pd.DataFrame({"id": [3, 0, 1, 2], "vector": [v[3], v[0], v[1], v[2]]})
    got = search_quality.candidate_spacing(cands)  # by id: v0, v1, v1 + 0.01 (a twin), v0 + 0.2
    assert got["twins"] == 1 and got["of"] == 3
    assert got["min"] == pytest.approx(0.01 * np.sqrt(d), abs=1e-4)
    assert search_quality.candidate_spacing(cands.iloc[:1])["min"] is None


def test_a_spent_wall_budget_samples_no_more_candidates(tmp_path, seed_policies):  # noqa: F811
    config = _config(seed_policies, **{**FAKE, "wall_s": 1e-3})
    s = run_search(tmp_path / "run", config, worker_fn=fake_worker)
    assert s["status"] == "finished" and s["candidates"]["sampled"] == 0
    with RunStore.open(tmp_path / "run") as store:
        assert (store.designs().kind == "seed").all()


def test_a_wall_budget_counts_working_time_not_the_pause_before_a_resume(tmp_path,
                                                                       seed_policies):  # noqa: F811
    config = _config(seed_policies, **{**FAKE, "wall_s": 600.0, "N": 2})
    s = run_search(tmp_path / "run", config, worker_fn=fake_worker, should_stop=lambda: True)
    assert s["status"] == "stopped" and 0.0 <= s["active_s"] < 60.0
    with RunStore.open(tmp_path / "run") as store:  # the run paused for an hour
        store.set_meta(created_at=store.meta("created_at") - 3600.0)
    progress = []
    s = run_search(tmp_path / "run", resume=True, worker_fn=fake_worker,
                   progress_fn=progress.append)
    assert s["status"] == "finished" and s["candidates"]["sampled"] == 2  # N, not the clock
    assert 0.0 < s["active_s"] < 120.0
    assert {p.unit for p in progress} == {"seconds"} and progress[-1].total == 600
    with RunStore.open(tmp_path / "run") as store:
        (_, before), (began, worked) = store.meta("sessions")
        assert before == 0.0 and worked == pytest.approx(s["active_s"], abs=20.0)
        assert store.working_time() == s["active_s"]
        assert store.working_time(began + 5.0) == pytest.approx(worked + 5.0)  # not + 3600


def test_search_quality_refuses_bad_arguments(tmp_path):
    with pytest.raises(SearchError, match="--algorithms 'ga,cmaes'; allowed: ga, bo"):
        search_quality.run(_args(tmp_path, algorithms="ga,cmaes"))
    with pytest.raises(SearchError, match="--seeds 'x'"):
        search_quality.run(_args(tmp_path, seeds="x"))
    with pytest.raises(SearchError, match="--wall-min 0"):
        search_quality.run(_args(tmp_path, wall_min=0.0))


def test_a_wall_budget_run_shows_its_minutes_not_candidates_of_n(tmp_path):
    from pathlib import Path

    from studio.search.snapshot import RunSnapshot
    from studio.ui.runs_panel import runs_table

    snap = RunSnapshot("q", Path("runs/q"), "running", N=100000, candidates_done=12,
                       active_s=900.0, config={"N": 100000, "wall_s": 2700.0})
    assert snap.fraction_done == pytest.approx(1 / 3)  # 15 of 45 min, not 12 of 100000
    assert "| 12 (15/45 min) |" in runs_table({"q": snap}, Path("runs"))
    plain = RunSnapshot("p", Path("runs/p"), "running", N=48, candidates_done=12)
    assert plain.fraction_done == 0.25 and "| 12/48 |" in runs_table({"p": plain}, Path("runs"))
    assert RunSnapshot("f", Path("runs/f"), "finished", N=48, candidates_done=3,
                       config={"wall_s": 60.0}).fraction_done == 1.0


def test_a_stopped_search_quality_run_stops_the_benchmark_and_resumes(tmp_path,
                                                                      seed_policies):  # noqa: F811
    import os
    import signal

    pool = _config(seed_policies).initial_pool
    changes = {"initial_pool": pool, "executor": "inline", "N": 3, "xi": 0.3, "eval_goals": 2,
               "confirm_goals": 8, "confirm_top": 3, "validate_top": 2}
    sent = []

    def stopped_once(task, *a, **kw):  # SIGTERM, as `kill` would, during the first task
        if not sent:
            sent.append(True)
            os.kill(os.getpid(), signal.SIGTERM)
        return fake_worker(task, *a, **kw)

    args = _args(tmp_path, algorithms="ga")
    with pytest.raises(SearchError, match=r"ga-s0' stopped; run `studio bench search-quality` "
                                          r"with the same --out-dir again to resume it"):
        search_quality.run(args, worker_fn=stopped_once, changes=changes)
    doc = search_quality.run(args, worker_fn=fake_worker, changes=changes)  # resumed
    assert [r["status"] for r in doc["runs"]] == ["finished"]

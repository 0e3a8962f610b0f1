"""The search's proposers in the loop (stand-in simulation of test_search_run.py): Bayesian
optimization (`algorithm: bo`) and the GA's repaired children."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_search_run import FAKE, _config, fake_worker, seed_policies  # noqa: F401

from studio.errors import SearchError
from studio.search.algorithm import run_search
from studio.search.config import SearchConfig
from studio.search.store import RunStore

BO = {**FAKE, "algorithm": "bo", "N": 4, "xi": 0.4, "q": -100.0}


def slow_fake_worker(task, emit, should_stop):
    """`fake_worker` after 0.5 s (module level: the local executor's processes import it)."""
    time.sleep(0.5)
    fake_worker(task, emit, should_stop)


@pytest.mark.slow
def test_a_bo_search_proposes_from_every_score_and_resumes_to_the_same_candidates(
        tmp_path, seed_policies):  # noqa: F811
    config = _config(seed_policies, **BO)
    a = run_search(tmp_path / "a", config, worker_fn=fake_worker)
    assert a["status"] == "finished"
    flag = {"stop": False}
    b = run_search(tmp_path / "b", config, worker_fn=fake_worker,
                   progress_fn=lambda p: flag.update(stop="candidate 2" in p.message),
                   should_stop=lambda: flag["stop"])
    assert b["status"] == "stopped"
    b = run_search(tmp_path / "b", resume=True, worker_fn=fake_worker)
    assert b["status"] == "finished"
    with RunStore.open(tmp_path / "a") as sa, RunStore.open(tmp_path / "b") as sb:
        ca, cb = sa.candidates(), sb.candidates()
        assert len(ca) == BO["N"]
        # a proposal's source is the nearest pool design, its "parents" that same design
        assert (ca.parent_a == ca.source_id).all() and (ca.parent_b == ca.source_id).all()
        # stateless proposals: the resumed run proposed what the uninterrupted one did
        assert np.allclose(np.vstack(ca.vector.to_list()), np.vstack(cb.vector.to_list()))
        assert [p["fingertip"] for p in ca.parameters] == [p["fingertip"] for p in cb.parameters]
        # the proposals are not the GA's small steps from the seeds
        seeds = np.vstack(sa.designs().query("kind == 'seed'").vector.to_list())
        far = [min(np.linalg.norm(seeds - np.asarray(v), axis=1)) for v in ca.vector]
        assert max(far) > 0.3


def test_the_algorithm_is_named_and_checked():
    assert SearchConfig().algorithm == "ga"
    assert SearchConfig.for_budget("tiny", algorithm="bo").algorithm == "bo"
    with pytest.raises(SearchError, match="algorithm = 'cmaes' is unknown; allowed: ga, bo"):
        SearchConfig(algorithm="cmaes")


def test_a_ga_with_repair_runs_every_child_and_records_each_repair(tmp_path,
                                                                   seed_policies):  # noqa: F811
    from studio.design import HandDesign
    from studio.geometry.interference import interference

    config = _config(seed_policies, **{**FAKE, "theta_M": 0.2, "repair": True, "N": 6})
    run_search(tmp_path / "run", config, worker_fn=fake_worker)
    with RunStore.open(tmp_path / "run") as store:
        cands = store.candidates()
        records = [store.event_data(f"candidate:{int(c)}")["repair"] for c in cands.id]
        assert not (cands.status == "infeasible").any()
        assert all(r["feasible"] for r in records)
        assert any(r["method"] != "none" for r in records)  # at 0.2, most children overlap
        for c in cands.itertuples():
            assert interference(HandDesign.from_parameters(c.parameters, "c")).feasible


def test_a_model_that_proposes_only_overlapping_hands_hands_the_candidate_to_the_ga(
        tmp_path, seed_policies, monkeypatch):  # noqa: F811
    from studio.search import bo

    seen: list[list[bo.Observation]] = []

    def exhausted(observed, **kw):
        seen.append(list(observed))
        tries = (bo.Observation(np.full(len(observed[0].vector), 0.5), "flat", None, False),)
        raise bo.ProposalsExhausted("Bayesian optimization proposed 1 infeasible designs", tries)

    monkeypatch.setattr(bo, "propose_bo", exhausted)
    config = _config(seed_policies, **{**BO, "N": 2, "repair": True})
    s = run_search(tmp_path / "run", config, worker_fn=fake_worker)
    assert s["status"] == "finished" and s["candidates"]["sampled"] == 2
    with RunStore.open(tmp_path / "run") as store:
        for c in store.candidates().id:
            data = store.event_data(f"candidate:{int(c)}")
            assert data["proposed_by"] == "ga" and "repair" in data
            assert len(data["infeasible_tries"]) == 1
        assert store.events().message.str.contains("proposed by the GA").sum() == 2
    # the second proposal saw the first one's refused try as an infeasible observation
    assert sum(not o.feasible for o in seen[1]) == sum(not o.feasible for o in seen[0]) + 1


def test_a_scored_stone_whose_fingers_overlap_is_an_infeasible_observation(
        tmp_path, seed_policies, monkeypatch):  # noqa: F811
    import re

    from studio.geometry.interference import Interference, Overlap
    from studio.search import algorithm, bo

    real = algorithm.interference
    overlap = Interference((Overlap("index", "middle", 5.0, 0.0),))
    # every stone's check at its commit (named c<i>s<k>) overlaps; the candidates' pass
    monkeypatch.setattr(algorithm, "interference",
                        lambda d: overlap if re.fullmatch(r"c\d+s\d+", d.name) else real(d))
    seen: list[list[bo.Observation]] = []
    propose = bo.propose_bo

    def spy(observed, **kw):
        seen.append(list(observed))
        return propose(observed, **kw)

    monkeypatch.setattr(bo, "propose_bo", spy)
    run_search(tmp_path / "run", _config(seed_policies, **{**BO, "N": 2}), worker_fn=fake_worker)
    with RunStore.open(tmp_path / "run") as store:
        stones = store.designs().query("kind == 'stone'")
        assert len(stones) and not stones.in_pool.astype(bool).any()
    # candidate 2's model saw the seeds as scored, candidate 1's scored stones as infeasible
    first = [o for o in seen[-1] if o.feasible]
    assert len(first) == 2 and sum(not o.feasible for o in seen[-1]) >= 1


@pytest.mark.slow
def test_the_candidates_still_running_are_told_to_the_model(
        tmp_path, seed_policies, monkeypatch):  # noqa: F811
    # with nothing new scored between two proposals, a model that did not know of the first
    # would propose the second beside it (measured: 0.004 apart, 2 workers, search-quality)
    from studio.search import bo

    calls: list[tuple[int, list[np.ndarray]]] = []
    propose = bo.propose_bo

    def spy(observed, **kw):
        calls.append((kw["index"], [np.asarray(v) for v, _ in kw["running"]]))
        return propose(observed, **kw)

    monkeypatch.setattr(bo, "propose_bo", spy)
    # two worker processes, each task a little slow: a worker frees while the other's chain
    # still runs, and the loop proposes then
    config = _config(seed_policies, **BO, executor="local", workers=2)
    run_search(tmp_path / "run", config, worker_fn=slow_fake_worker)
    with RunStore.open(tmp_path / "run") as store:
        vectors = {int(r.id): np.asarray(r.vector) for r in store.candidates().itertuples()}
    assert [i for i, _ in calls] == sorted(vectors)
    assert any(running for _, running in calls), calls  # the loop samples ahead of the scores
    for i, running in calls:  # each running design is an earlier candidate's
        assert all(any(np.allclose(v, vectors[j]) for j in vectors if j < i) for v in running)

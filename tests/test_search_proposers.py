"""The search's proposers in the loop (stand-in simulation of test_search_run.py): Bayesian
optimization (`algorithm: bo`) and the GA's repaired children."""

from __future__ import annotations

import numpy as np
import pytest
from test_search_run import FAKE, _config, fake_worker, seed_policies  # noqa: F401

from studio.errors import SearchError
from studio.search.algorithm import run_search
from studio.search.config import SearchConfig
from studio.search.store import RunStore

BO = {**FAKE, "algorithm": "bo", "N": 4, "xi": 0.4, "q": -100.0}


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

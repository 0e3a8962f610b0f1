"""The run store: WAL mode, keyed idempotent inserts, integrity check, DataFrame reads, lock."""

from __future__ import annotations

import sqlite3

import numpy as np
import pandas as pd
import pytest

from studio.design import PRESETS
from studio.errors import SearchError
from studio.search.lock import is_running, run_lock
from studio.search.store import RunStore, sha256_file


def _design(key: str, policy: str, auc: float | None, **extra):
    d = PRESETS["v5"]
    row = {"key": key, "kind": "seed", "name": key, "stone": 0, "lineage": [],
           "vector": d.normalized().tolist(), "parameters": d.parameters(), "auc": auc,
           "policy": policy, "policy_sha256": "", "status": "seed", "in_pool": True}
    row.update(extra)
    return row


@pytest.fixture
def store(tmp_path):
    run = tmp_path / "run"
    s = RunStore.create(run, {"N": 2, "q": 20.0})
    (run / "p0.pt").write_bytes(b"policy zero")
    s.add_design({**_design("seed:0", "p0.pt", None),
                  "policy_sha256": sha256_file(run / "p0.pt")})
    yield s
    s.close()


def _stone(cid: int, k: int, auc: float, run) -> dict:
    name = f"c{cid}s{k}.pt"
    (run / name).write_bytes(name.encode())
    return _design(f"c{cid}:s{k}", name, auc, kind="stone", candidate_id=cid, stone=k,
                   source_id=1, parent_a=1, parent_b=1, lineage=[1], status="passed",
                   in_pool=auc > 20, policy_sha256=sha256_file(run / name), env_steps=10,
                   per_object={"sphere": auc}, curve=[{"force": 0.0, "success": 0.5}])


def _candidate(cid: int) -> dict:
    return {"id": cid, "parent_a": 1, "parent_b": 1, "source_id": 1,
            "vector": [0.5] * 19, "parameters": PRESETS["v5"].parameters(), "distance": 0.1,
            "stones_planned": 2, "status": "running"}


def test_wal_mode_and_readers_while_a_write_is_open(store):
    mode = sqlite3.connect(store.path).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"
    reader = RunStore.open(store.run_dir)
    with store.transaction() as c:  # an open write transaction does not block a reader
        c.execute("UPDATE designs SET auc = 50 WHERE id = 1")
        assert reader.designs().auc.isna().all()  # it sees the last commit
    assert reader.designs().auc.tolist() == [50.0]
    reader.close()


def test_inserts_are_idempotent(store):
    rng_state = dict(np.random.default_rng(3).bit_generator.state)
    for _ in range(3):  # a resumed run commits the same results again
        store.add_candidate(_candidate(1), rng_state)
        rid, _ = store.add_design(_stone(1, 1, 30.0, store.run_dir), event="stone 1")
        store.finish_candidate(1, "done")
        store.set_scores(1, {"auc": 12.5, "success_at_zero": 0.5, "per_object": {},
                             "curve": [], "wall_s": 1.0})
    assert store.add_design(_stone(1, 1, 99.0, store.run_dir)) == (rid, False)
    designs, events = store.designs(), store.events()
    assert designs.key.tolist() == ["seed:0", "c1:s1"]
    assert designs.auc.tolist() == [12.5, 30.0]  # the first commit stands
    assert len(store.candidates()) == 1
    assert store.candidates().status.tolist() == ["done"]
    assert events.key.dropna().is_unique
    assert sorted(events.kind.tolist()) == ["candidate", "candidate", "design", "seed"]
    assert store.meta("rng_state") == rng_state
    assert store.meta("next_candidate") == 2


def test_dataframe_reads_decode_json(store):
    run = store.run_dir
    store.add_candidate(_candidate(1), {})
    store.add_design(_stone(1, 1, 10.0, run))
    store.add_design(_stone(1, 2, 40.0, run))
    df = store.designs()
    assert isinstance(df.vector.iloc[0], list) and len(df.vector.iloc[0]) == 19
    assert df.parameters.iloc[0]["fingertip"] == "flat"
    assert df.per_object.iloc[2] == {"sphere": 40.0}
    assert store.top(5).key.tolist() == ["c1:s2", "c1:s1"]  # unscored seed left out
    assert store.pool().key.tolist() == ["seed:0", "c1:s2"]
    assert store.stones(1).stone.tolist() == [1, 2]
    s = store.summary()
    assert (s["status"], s["designs_evaluated"], s["pool_size"]) == ("stopped", 2, 2)
    assert s["best"]["auc"] == 40.0 and s["best"]["id"] == 3
    assert s["candidates"] == {"total": 2, "sampled": 1, "running": 1, "done": 0,
                               "abandoned": 0, "failed": 0, "infeasible": 0}


def test_integrity_check(store):
    run = store.run_dir
    assert store.integrity_check() == []
    store.add_candidate(_candidate(1), {})
    store.add_design(_stone(1, 2, 40.0, run))  # stone 1 never recorded
    (run / "p0.pt").write_bytes(b"tampered")
    problems = store.integrity_check()
    assert "candidate 1 has 1 stones recorded but the last is 2" in problems
    assert "policy file 'p0.pt' of design #1 does not match the sha256 recorded when it was written (changed or corrupted)" in problems
    (run / "p0.pt").unlink()
    assert "policy file 'p0.pt' of design #1 is missing" in store.integrity_check()
    assert store.integrity_check(check_files=False) == [
        "candidate 1 has 1 stones recorded but the last is 2"]


def test_open_create_and_status_errors(tmp_path, store):
    with pytest.raises(SearchError, match="is not a run folder: run.sqlite is missing"):
        RunStore.open(tmp_path / "nowhere")
    with pytest.raises(SearchError, match="already holds a run"):
        RunStore.create(store.run_dir, {})
    with pytest.raises(SearchError, match="run status 'paused'; allowed: running, stopped"):
        store.set_status("paused")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "run.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(SearchError, match="is not a readable run store"):
        RunStore.open(tmp_path / "junk")


def test_a_running_status_without_its_process_reads_failed(store):
    store.set_status("running")
    assert not is_running(store.run_dir)
    s = store.summary()
    assert s["status"] == "failed" and "ended without closing the run" in s["reason"]
    with run_lock(store.run_dir):
        assert is_running(store.run_dir)
        assert store.summary()["status"] == "running"
        with pytest.raises(SearchError, match="is already running in another process"):
            with run_lock(store.run_dir, wait_s=0.2):
                pass
    assert not is_running(store.run_dir)


def test_the_studio_offers_each_runs_nearest_and_best_elites(store, tmp_path):
    from studio.ui.policy_menu import policy_choices
    from studio.ui.run_watch import RunsWatcher

    run = store.run_dir
    store.add_candidate(_candidate(1), {})
    for k, auc in enumerate([30.0, 45.0, 10.0], start=1):
        store.add_design(_stone(1, k, auc, run))
    (run / "c1s2.pt").write_bytes(b"tampered")  # the best elite's file changed: never offered
    store.set_scores(1, {"auc": 25.0})
    watcher = RunsWatcher(tmp_path, period_s=3600)  # it checks the files, off the UI thread
    try:
        watcher.poll()
        choices = policy_choices(PRESETS["v5"], watcher.snapshots)
    finally:
        watcher.close()
    runs = {k: v for k, v in choices.items() if k.startswith("run run:")}
    # the seed (M 25) is the nearest elite; c1s1 (M 30) is offered too; c1s3 is not in the
    # pool (M 10 < q) and c1s2 fails its sha256 check
    # (ranks as in the gallery: c1s2 M 45 is rank 1, c1s1 rank 2, the seed rank 3)
    assert runs == {"run run: nearest elite, rank 3 · design 1 (M 25.0 % screened)":
                    str(run / "p0.pt"),
                    "run run: rank 2 · design 2 (M 30.0 % screened)": str(run / "c1s1.pt")}
    assert "scripted grasp" in choices
    assert policy_choices(PRESETS["v5"], dict) == policy_choices(PRESETS["v5"])


# ---- confirmed scores and schema version 2 --------------------------------------------------
def _confirmation(auc: float, goals: int = 4, seed: int = 0) -> dict:
    per_goal = [auc - 1.5, auc - 0.5, auc + 0.5, auc + 1.5][:goals]
    return {"auc": auc, "auc_se": float(np.std(per_goal, ddof=1) / np.sqrt(goals)),
            "success_at_zero": 0.6, "per_object": {"sphere": auc}, "curve": [],
            "per_goal": per_goal, "goals": goals, "seed": seed, "wall_s": 2.0}


def test_confirmed_scores_rank_the_designs_and_compare_paired(store):
    from studio.search.confirm import paired_difference, unconfirmed_top

    run = store.run_dir
    store.add_candidate(_candidate(1), {})
    for k, auc in enumerate([30.0, 45.0, 40.0], start=1):
        store.add_design(_stone(1, k, auc, run))
    store.set_scores(1, {"auc": 25.0, "auc_se": 3.0})
    assert store.top(3).key.tolist() == ["c1:s2", "c1:s3", "c1:s1"]  # screened
    assert unconfirmed_top(store, 2).key.tolist() == ["c1:s2", "c1:s3"]
    # c1s2 screened 45 but is confirmed at 28: it drops below c1s3 and c1s1
    for _ in range(2):  # a resumed run commits it again: the first stands
        store.set_confirmed(3, _confirmation(28.0))
    store.set_confirmed(3, _confirmation(99.0))
    top = store.top(4)
    assert top.key.tolist() == ["c1:s3", "c1:s1", "c1:s2", "seed:0"]
    assert top.score.tolist() == [40.0, 30.0, 28.0, 25.0]
    assert top.confirmed.tolist() == [False, False, True, False]
    s2 = store.design(3)
    assert s2.auc == 45.0 and s2.confirmed_auc == 28.0 and s2.confirmed_goals == 4
    assert s2.score_se == pytest.approx(np.std([26.5, 27.5, 28.5, 29.5], ddof=1) / 2)
    assert s2.confirmed_per_goal == [26.5, 27.5, 28.5, 29.5]
    assert store.design(1).score_se == 3.0  # a screened score keeps its own SE
    assert unconfirmed_top(store, 2).key.tolist() == ["c1:s3", "c1:s1"]
    assert unconfirmed_top(store, 0).empty
    confirms = store.events().query("kind == 'confirm'").message.tolist()
    assert confirms == ["design #3 confirmed: M 28.00 +- 0.65 % at 4 goals (screened 45.00 %)"]
    s = store.summary()
    assert s["best"]["id"] == 4 and (s["best"]["score"], s["best"]["confirmed"]) == (40.0, False)
    assert s["designs_confirmed"] == 1
    assert s["seeds"] == [{"id": 1, "name": "seed:0", "auc": 25.0, "score": 25.0,
                           "score_se": 3.0, "confirmed": False, "validated_auc": None,
                           "validated_auc_se": None}]
    snap = store.snapshot()
    assert [e.id for e in snap.elites] == [4, 2, 3, 1]  # the gallery's order
    assert [e.confirmed for e in snap.elites] == [False, False, True, False]
    assert (snap.elites[2].score, snap.elites[2].auc, snap.best_auc) == (28.0, 45.0, 40.0)
    assert snap.progress.best.tolist() == [25.0, 30.0, 30.0, 40.0]  # by the ranking score
    # paired difference of two confirmed designs: worked numbers. A: M_g = 26.5 27.5 28.5 29.5;
    # B: 39.0 40.0 41.0 42.5 -> d = 12.5 12.5 12.5 13.0, mean 12.625, sd 0.25, SE 0.125
    store.set_confirmed(4, {**_confirmation(40.0), "auc": 40.625,
                            "per_goal": [39.0, 40.0, 41.0, 42.5]})
    diff = paired_difference(store, 3, 4)
    assert (diff["a"], diff["b"], diff["auc_a"], diff["auc_b"]) == (3, 4, 28.0, 40.625)
    assert diff["diff"] == 12.625 and diff["diff_se"] == 0.125
    assert diff["diff_ci95"] == [round(12.625 - 1.959964 * 0.125, 4),
                                 round(12.625 + 1.959964 * 0.125, 4)]
    assert (diff["goals"], diff["seed"]) == (4, 0)
    store.set_confirmed(2, _confirmation(30.0, goals=2))
    with pytest.raises(SearchError, match=r"designs #3 and #2 were confirmed on other episodes "
                                          r"\(goals 4 vs 2, seed 0 vs 0\)"):
        paired_difference(store, 3, 2)
    with pytest.raises(SearchError, match="design #1 has no confirmed score"):
        paired_difference(store, 1, 3)
    with pytest.raises(SearchError, match="has no design #77"):
        paired_difference(store, 77, 3)


def _v1_run(tmp_path):
    """A run folder whose store schema version 1 wrote: a seed, two stones, events."""
    from fault_helpers import as_version_1

    run = tmp_path / "old"
    s = RunStore.create(run, {"N": 2, "q": 20.0})
    (run / "p0.pt").write_bytes(b"policy zero")
    s.add_design({**_design("seed:0", "p0.pt", None), "policy_sha256": sha256_file(run / "p0.pt")})
    s.set_scores(1, {"auc": 25.0})
    s.add_candidate(_candidate(1), {})
    s.add_design(_stone(1, 1, 30.0, run), event="stone 1")
    s.add_design(_stone(1, 2, 45.0, run), event="stone 2")
    s.set_status("finished")
    s.close()
    return run, as_version_1(run)


def _columns(db) -> list[tuple]:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("PRAGMA table_info(designs)").fetchall()
    finally:
        conn.close()


def test_an_old_store_reads_read_only_without_a_write(tmp_path):
    import hashlib

    run, db = _v1_run(tmp_path)
    before, columns = hashlib.sha256(db.read_bytes()).hexdigest(), _columns(db)
    assert "confirmed_auc" not in {c[1] for c in columns}
    with RunStore.open(run, readonly=True) as reader:
        assert reader.meta("schema_version") == 1
        d = reader.designs()
        assert d.key.tolist() == ["seed:0", "c1:s1", "c1:s2"]
        assert d.confirmed_auc.isna().all() and not d.confirmed.any()
        assert d.score.tolist() == d.auc.tolist() == [25.0, 30.0, 45.0]
        assert reader.top(2, pool_only=True).key.tolist() == ["c1:s2", "c1:s1"]
        s = reader.summary()
        assert (s["status"], s["designs_confirmed"], s["best"]["score"]) == ("finished", 0, 45.0)
        snap = reader.snapshot()
        assert [e.id for e in snap.elites] == [3, 2, 1] and not any(e.confirmed for e in snap.elites)
        assert reader.integrity_check() == []
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before and _columns(db) == columns
    # a writable opening where the file cannot be written (as a reader without the right to)
    # reads it the same way
    from unittest import mock

    from studio.search import store as store_mod

    def refused(conn, version):
        raise sqlite3.OperationalError("attempt to write a readonly database")

    with mock.patch.object(store_mod, "migrate", refused), RunStore.open(run) as s:
        assert s.top(1).key.tolist() == ["c1:s2"] and s.meta("schema_version") == 1
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before


def test_an_old_store_is_migrated_by_a_writable_opening(tmp_path):
    run, db = _v1_run(tmp_path)
    with RunStore.open(run, readonly=True) as reader:
        old = reader.designs()
    with RunStore.open(run) as store:
        assert store.meta("schema_version") == 3
        migrated = store.designs()
        pd.testing.assert_frame_equal(migrated, old)  # every row and value kept
        store.set_confirmed(3, _confirmation(28.0))
        assert store.top(1).key.tolist() == ["c1:s1"]
    fresh = tmp_path / "fresh"
    RunStore.create(fresh, {}).close()
    assert _columns(db) == _columns(fresh / "run.sqlite")  # the schema of a new store
    with RunStore.open(run) as store:  # once only
        events = store.events()
        assert events.query("kind == 'store'").message.tolist() == [
            "run store migrated from schema version 1 to 3 (confirmed and validated scores)"]
        assert store.integrity_check() == []


def test_a_version_2_store_gains_the_validated_columns_and_keeps_its_confirmed_scores(
        tmp_path, store):
    from studio.search.schema import ADDED_IN_3

    store.set_confirmed(1, _confirmation(28.0))
    db = store.path
    store.close()
    conn = sqlite3.connect(db)
    for name, _ in ADDED_IN_3:  # the store as version 2 wrote it
        conn.execute(f"ALTER TABLE designs DROP COLUMN {name}")
    conn.execute("UPDATE meta SET value = '2' WHERE key = 'schema_version'")
    conn.commit()
    conn.close()
    with RunStore.open(db.parent, readonly=True) as reader:  # read as current, not written
        assert reader.meta("schema_version") == 2 and not reader.designs().validated.any()
        assert reader.design(1).confirmed_auc == 28.0
    with RunStore.open(db.parent) as s:
        assert s.meta("schema_version") == 3 and s.design(1).confirmed_auc == 28.0
        s.set_validated(1, {**_confirmation(25.0), "seed": 8})
        row = s.design(1)
        assert (row.validated_auc, row.validated_seed, row.confirmed_auc) == (25.0, 8, 28.0)
        assert s.events().query("kind == 'validate'").message.tolist() == [
            "design #1 validated: M 25.00 +- 0.65 % at 4 goals, held-out seed 8 "
            "(confirmed 28.00 %)"]
        s.set_validated(1, {**_confirmation(20.0), "seed": 8})  # once only
        assert s.design(1).validated_auc == 25.0


def test_a_store_of_a_newer_schema_is_refused(tmp_path, store):
    store.set_meta(schema_version=4)
    with pytest.raises(SearchError, match=r"has schema_version 4; this studio reads 1, 2, 3"):
        RunStore.open(store.run_dir)


def test_a_seed_from_a_shipped_expert_is_logged_by_its_place_in_the_package(tmp_path):
    from studio.policies.experts import POLICY_DIR
    from studio.search.pool import _where

    assert _where(POLICY_DIR / "v5.pt") == "the shipped expert studio/policies/experts/v5.pt"
    assert _where(tmp_path / "mine.pt") == str(tmp_path / "mine.pt")


def test_a_survivor_is_recorded_with_its_confirmed_score_in_one_write(store, monkeypatch):
    store.add_candidate(_candidate(1), {})
    confirmed = {**_confirmation(31.0), "wall_s": 0.0}
    rid, inserted = store.add_design(_stone(1, 1, 31.0, store.run_dir), event="stone 1",
                                     confirmed=confirmed)
    row = store.designs().set_index("id").loc[rid]
    assert inserted and row.confirmed and row.confirmed_auc == 31.0 and row.confirmed_goals == 4
    # a write that fails part-way leaves neither the row nor its confirmation
    monkeypatch.setattr(store, "_rescored_in", lambda *a: (_ for _ in ()).throw(OSError("disk")))
    with pytest.raises(OSError):
        store.add_design(_stone(1, 2, 35.0, store.run_dir), confirmed=confirmed)
    assert store.designs().key.tolist() == ["seed:0", "c1:s1"]


def test_the_working_time_of_a_run_from_before_it_was_recorded_is_its_processes_spans(store):
    with store.transaction() as c:  # two processes: 0-100 s, then after a pause 1000-1030 s
        c.execute("DELETE FROM events")
        for when, kind, message in [(0.0, "status", "run started"), (100.0, "design", "x"),
                                    (1000.0, "status", "run started"), (1030.0, "run", "y")]:
            c.execute("INSERT INTO events(time, kind, message) VALUES (?, ?, ?)",
                      (when, kind, message))
        c.execute("UPDATE meta SET value = '1030.0' WHERE key = 'updated_at'")
    assert store.meta("active_s") is None and store.meta("sessions") is None
    assert store.working_time() == pytest.approx(130.0)
    assert store.working_time(50.0) == pytest.approx(50.0)
    assert store.working_time(500.0) == pytest.approx(100.0)  # the pause is not work
    assert store.working_time(1010.0) == pytest.approx(110.0)

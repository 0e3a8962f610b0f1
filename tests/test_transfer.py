"""Stepping stones: spacing, the last stone is the target; a tiny transfer chain runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SearchError
from studio.search.transfer import TransferConfig, stepping_stones


def test_stones_are_xi_apart_and_end_at_the_target():
    rng = np.random.default_rng(3)
    a, b = rng.random(19), rng.random(19)
    dist = float(np.linalg.norm(b - a))
    stones = stepping_stones(a, b, xi=0.1)
    assert len(stones) == int(np.ceil(dist / 0.1))
    gaps = np.linalg.norm(np.diff(np.vstack([a, *stones]), axis=0), axis=1)
    assert gaps[:-1] == pytest.approx(0.1)
    assert 0 < gaps[-1] <= 0.1 + 1e-12
    assert np.array_equal(stones[-1], b)
    # every stone lies on the segment from a to b
    for s in stones:
        t = np.dot(s - a, b - a) / dist**2
        assert s == pytest.approx(a + t * (b - a))


def test_no_stones_for_the_same_design_and_one_for_a_short_hop():
    a = PRESETS["v5"].normalized()
    assert stepping_stones(a, a, 0.1) == []
    b = PRESETS["v3"].normalized()  # v3 differs from v5 in the thumb yaw only
    assert len(stepping_stones(a, b, 0.5)) == 1


def test_bad_config():
    with pytest.raises(SearchError, match="xi = 0"):
        TransferConfig(xi=0)


@pytest.mark.sim
def test_tiny_transfer_chain(tmp_path):
    from studio.learn.gate import gate_policy
    from studio.learn.trainer import train_design
    from studio.policies.checkpoint import load_checkpoint
    from studio.search.transfer import transfer

    src = PRESETS["v5"]
    policy = train_design(src, tmp_path / "v5.pt", "tiny").policy_path
    target = src.from_normalized(np.clip(src.normalized() + 0.03, 0, 1), fingertip="flat")
    # q = 101 % cannot pass: every stone fine-tunes, and the chain stops after 2 failures.
    cfg = TransferConfig(xi=0.1, q=101.0, stone_budget="tiny", eval_goals=1, max_failed=2)
    gate_policy(policy, {"on": ["board_1"], "seed": 1009, "goals": 16, "margin_se": 2.0})
    recs = transfer(src, policy, target, tmp_path / "chain", cfg)
    assert [r.index for r in recs] == [1, 2]
    # A stone fine-tuned from a gated parent keeps the parent's gate, marked inherited; the
    # parent is named relative to the stone's folder (no machine path in the file).
    # A fine-tune that scored worse than its parent on the same episodes is undone: the stone
    # is then its parent's file, gate and all (which of the two happens depends on the tiny
    # budget's luck, so the test takes each as it comes).
    from studio.search.store import sha256_file

    for rec, parent in zip(recs, ["../v5.pt", "stone_01.pt"]):
        doc = load_checkpoint(rec.policy)[1]
        gate = doc["gate"]
        assert gate["on"] == ["board_1"]
        parent_path = (Path(rec.policy).parent / parent).resolve()
        assert parent_path in (Path(policy).resolve(), Path(recs[0].policy).resolve())
        if rec.fine_tuned:
            assert gate["inherited_from"] == parent and doc["training"]["init"] == parent
        else:
            assert sha256_file(rec.policy) == sha256_file(parent_path)
    assert all(not r.passed and r.env_steps == 5400 for r in recs)
    # Each record carries the stone's S(F) and per-object scores (no second evaluation).
    assert [c["force"] for c in recs[0].curve] == pytest.approx([float(k) for k in range(31)])
    assert set(recs[0].per_object) == {"barbell", "board", "cross3d", "pen", "ring", "sphere"}
    assert recs[0].distance_to_target == pytest.approx(
        np.linalg.norm(target.normalized() - src.normalized()) - 0.1, abs=1e-9)
    # q = 0 always passes: no fine-tuning, the inherited policy is kept.
    cfg = TransferConfig(xi=0.2, q=0.0, stone_budget="tiny", eval_goals=1)
    recs = transfer(src, policy, target, tmp_path / "chain0", cfg)
    assert all(r.passed and not r.fine_tuned and r.env_steps == 0 for r in recs)
    assert recs[-1].distance_to_target == pytest.approx(0.0, abs=1e-9)


def test_the_transfer_benchmark_takes_one_threshold_rule():
    import argparse

    from studio.bench.transfer import add_arguments, run
    from studio.errors import SimError

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    with pytest.raises(SimError, match="--q or --q-frac, not both"):
        run(parser.parse_args(["--q", "20", "--q-frac", "0.9"]))
    with pytest.raises(SimError, match=r"allowed \(0, 1\]"):
        run(parser.parse_args(["--q-frac", "1.5"]))


def test_the_transfer_benchmark_counts_steps_stones_and_ratios(tmp_path, capsys):
    """The benchmark's document from stubbed chains and scratch runs: transfer steps are the
    stones' fine-tuning steps, a scratch run that never reaches q gives a lower bound, a
    chain that does not reach its target gives no ratio, and each stage shows a bar."""
    import argparse
    from types import SimpleNamespace
    from unittest import mock

    from studio.bench.transfer import add_arguments, run
    from studio.learn.threshold import ThresholdResult
    from studio.progress import Progress

    def stone(k, tuned, steps, passed, last):
        return SimpleNamespace(index=k, fine_tuned=tuned, env_steps=steps, passed=passed,
                               distance_to_target=0.0 if last else 0.3, auc=80.0 + k,
                               auc_se=1.0, zero_shot_auc=79.0 + k,
                               tuned_auc=80.0 + k if tuned else None)

    chains = {"v6": [stone(1, True, 302_400, True, False), stone(2, False, 0, True, True)],
              "v7": [stone(1, True, 302_400, False, False), stone(2, True, 302_400, False,
                                                                   False)]}
    scratch = {"v6": ThresholdResult(False, 1_500_000, 9.0, [{"steps": 0.0, "auc": 70.0,
                                                              "success_at_zero": 0.5}]),
               "v7": ThresholdResult(True, 216_000, 3.0, [{"steps": 216_000.0, "auc": 90.0,
                                                           "success_at_zero": 0.9}])}

    def transfer(source, policy, target, out, cfg, progress_fn=None):
        recs = chains[target.name]
        for k, rec in enumerate(recs, start=1):
            progress_fn(Progress(k, len(recs), "stones", {}, f"stone {k}: M {rec.auc:.1f} %"))
        return recs

    def to_threshold(target, q, progress_fn=None, **kw):
        progress_fn(Progress(10, 20, "steps", {}, "M 70.0 % at 10 steps"))
        return scratch[target.name]

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--targets", "v6,v7", "--q", "75", "--out-dir", str(tmp_path)])
    with mock.patch("studio.search.transfer.transfer", transfer), \
            mock.patch("studio.learn.threshold.train_to_threshold", to_threshold):
        doc = run(args)
    v6, v7 = doc["targets"]
    assert (v6["transfer_steps"], v6["stones_fine_tuned"], v6["transfer_reached"]) == (
        302_400, 1, True)
    assert v6["step_ratio"] == pytest.approx(1_500_000 / 302_400, abs=0.01)  # a lower bound
    assert not v6["scratch_reached"]
    assert not v7["transfer_reached"] and v7["step_ratio"] is None
    assert v6["stone_records"][0] == {"index": 1, "distance_to_target": 0.3,
                                      "zero_shot_auc": 80.0, "tuned_auc": 81.0, "auc": 81.0,
                                      "auc_se": 1.0, "fine_tuned": True, "passed": True,
                                      "env_steps": 302_400}
    assert (doc["stones"], doc["stones_fine_tuned"]) == (4, 3)
    assert doc["median_step_ratio"] == v6["step_ratio"] and doc["policy"] == "experts/v5.pt"
    err = capsys.readouterr().err
    assert "v6: transfer" in err and "v7: scratch to q 75 %" in err and "stone 2: M 82.0 %" in err




def _stubbed_transfer(tmp_path, auc, config, gate=None, trained=None, **kwargs):
    """transfer() from v5 to v6 with the physics stubbed: stone k (0-based) scores
    `auc(k, tuned)`, `tuned` when the policy it plays came out of a fine-tuning (which
    writes b"tuned" to the stone's policy file). `gate`: what the policies' gate has on
    (None: ungated); `trained` collects each fine-tuning's `gate_focus`."""
    from pathlib import Path
    from types import SimpleNamespace
    from unittest import mock

    from studio.search import transfer as tr

    seen: list[int] = []

    def task_for(design):
        seen.append(len(seen))
        return SimpleNamespace(k=seen[-1])

    def evaluate(task, policy, goals, seed, goal_offset=0):
        tuned = Path(policy.path).read_bytes() == b"tuned"
        m = auc(task.k, tuned)
        return SimpleNamespace(auc=m, success_at_zero=0.5, per_object={}, goals=goals,
                               seed=seed, per_goal=(m,) * goals,
                               to_json=lambda: {"curve": [], "auc_se": None})

    def train_design(design, out, budget, init, seed, should_stop, gate_focus):
        if trained is not None:
            trained.append(gate_focus)
        Path(out).write_bytes(b"tuned")
        return SimpleNamespace(steps=300)

    src = tmp_path / "src.pt"
    src.write_bytes(b"source")
    with mock.patch("studio.task.metric.evaluate", evaluate), \
            mock.patch("studio.policies.checkpoint.load_policy",
                       lambda path, task: SimpleNamespace(path=path)), \
            mock.patch("studio.learn.trainer.train_design", train_design), \
            mock.patch("studio.policies.place.task_for", task_for), \
            mock.patch.object(tr, "inherit_gate", lambda parent, child: None), \
            mock.patch.object(tr, "gate_on", lambda policy: gate):
        return tr.transfer(PRESETS["v5"], src, PRESETS["v6"], tmp_path / "chain", config,
                           **kwargs)


def test_a_stone_is_fine_tuned_only_within_the_margin_and_records_its_zero_shot_m(tmp_path):
    """The source scored 80, q_frac 1 (q = 80), margin 1.5 points; a fine-tuned policy
    scores 3 points more on every later stone too."""
    base = [79.0, 75.0, 80.0]  # stone k's M with the untuned policy
    cfg = TransferConfig(xi=0.3, q_frac=1.0, tune_margin=1.5, max_failed=5)
    recs = _stubbed_transfer(tmp_path, lambda k, tuned: base[k] + (3.0 if tuned else 0.0),
                             cfg, source_auc=80.0)
    assert len(recs) == 3 and all(r.q == pytest.approx(80.0) for r in recs)
    one, two, three = recs
    # 1 point short: fine-tuned, then passes
    assert (one.zero_shot_auc, one.fine_tuned, one.auc, one.passed) == (79.0, True, 82.0, True)
    # 2 points short (78 with the tuned policy it inherited): beyond the margin, fails untuned
    assert (two.zero_shot_auc, two.fine_tuned, two.auc, two.passed) == (78.0, False, 78.0, False)
    assert two.env_steps == 0
    assert (three.fine_tuned, three.auc, three.passed) == (False, 83.0, True)
    assert one.tuned_auc == 82.0 and two.tuned_auc is None


def test_a_fine_tuning_that_lowers_m_is_undone(tmp_path):
    """The fine-tuned policy scores 2 points less than the inherited one on the same
    episodes: the stone keeps the inherited policy (its file, its M), the steps counted."""
    from pathlib import Path

    cfg = TransferConfig(xi=1.0, q=80.0, max_failed=5)
    (rec,) = _stubbed_transfer(tmp_path, lambda k, tuned: 79.0 - (2.0 if tuned else 0.0), cfg)
    assert (rec.zero_shot_auc, rec.tuned_auc, rec.auc) == (79.0, 77.0, 79.0)
    assert not rec.fine_tuned and rec.env_steps == 300 and not rec.passed
    assert Path(rec.policy).read_bytes() == b"source"


@pytest.mark.parametrize(("tune_rows", "gate", "want"), [
    ("all", ["cross3d_1"], [False]),  # every instance's rows, gated or not
    ("gate", ["cross3d_1"], [True]),  # the rows on the gate-on instances
    ("gate", None, [False]),  # an ungated policy plays its correction everywhere
    ("gate", [], []),  # nothing on: no fine-tuning could change the play
])
def test_a_stone_s_fine_tuning_puts_its_rows_where_the_gate_plays(tmp_path, tune_rows, gate,
                                                                  want):
    trained: list[bool] = []
    cfg = TransferConfig(xi=1.0, q=80.0, max_failed=5, tune_rows=tune_rows)
    (rec,) = _stubbed_transfer(tmp_path, lambda k, tuned: 79.0 + (2.0 if tuned else 0.0), cfg,
                               gate=gate, trained=trained)
    assert trained == want
    assert rec.fine_tuned == bool(want) and rec.env_steps == (300 if want else 0)
    assert rec.passed == bool(want)


def test_gate_rows_give_the_gate_on_instances_the_rows():
    from studio.errors import SimError
    from studio.learn.rows import gate_rows

    names = ["a", "b", "c", "d"]
    assert gate_rows(names, ["b", "d"], 8) == [1, 15, 1, 15]  # 32 rows, 1 on each off one
    assert gate_rows(names, ["a", "b", "c"], 3) == [4, 4, 3, 1]  # the remainder to the first
    assert sum(gate_rows(names, ["c"], 8)) == 32
    with pytest.raises(SimError, match="on nowhere"):
        gate_rows(names, [], 8)
    with pytest.raises(SearchError, match="tune_rows = 'most'; allowed: all, gate"):
        TransferConfig(tune_rows="most")


def test_portable_ref_names_a_source_policy_without_a_machine_path(tmp_path):
    from studio.policies.experts import POLICY_DIR, portable_ref

    assert portable_ref(POLICY_DIR / "v5.pt", tmp_path / "run") == "experts/v5.pt"
    assert portable_ref(POLICY_DIR / "poses" / "v5.pt", tmp_path) == "experts/poses/v5.pt"
    run = tmp_path / "run" / "policies" / "c0002"
    assert portable_ref(run / "from00" / "stone_01.pt", run / "from00") == "stone_01.pt"
    assert portable_ref(tmp_path / "v5.pt", run) == "../../../v5.pt"


def test_a_target_that_differs_only_in_its_fingertip_is_one_stone():
    from studio.search.transfer import stepping_stones

    u = np.full(4, 0.5)
    assert stepping_stones(u, u.copy(), 0.1) == []
    (only,) = stepping_stones(u, u.copy(), 0.1, tip_changes=True)
    assert np.array_equal(only, u)
    assert len(stepping_stones(u, u + 0.1, 0.1, tip_changes=True)) == 2  # 0.2 apart: as before

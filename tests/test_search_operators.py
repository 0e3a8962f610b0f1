"""Algorithm 1's operators: crossover, mutation, clamping, nearest source, stones; the config."""

from __future__ import annotations

import json

import numpy as np
import pytest

from studio.design import PRESETS, SEARCH_NAMES, HandDesign, bounds, denormalize
from studio.errors import SearchError
from studio.search import (
    PoolEntry,
    SearchConfig,
    clamp,
    config_from_json,
    crossover,
    load_config,
    mutate,
    nearest_source,
    propose,
    sample_parents,
    save_config,
)
from studio.search.transfer import stepping_stones

D = len(SEARCH_NAMES)


def test_crossover_takes_every_element_from_one_parent():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = rng.random(D), rng.random(D) + 2.0  # disjoint ranges: the source is visible
        child = crossover(a, b, rng)
        assert child.shape == (D,)
        assert np.all((child == a) | (child == b))
    # over many draws both parents contribute to every element (p = 1/2 each)
    picks = np.array([crossover(np.zeros(D), np.ones(D), rng) for _ in range(400)])
    assert np.all((picks.mean(axis=0) > 0.35) & (picks.mean(axis=0) < 0.65))


def test_crossover_of_mismatched_shapes_is_refused():
    with pytest.raises(SearchError, match=r"crossover of vectors of shapes \(3,\) and \(4,\)"):
        crossover(np.zeros(3), np.zeros(4), np.random.default_rng(0))


def test_mutation_stays_within_theta_before_clamping():
    rng = np.random.default_rng(1)
    theta = np.linspace(0.0, 0.2, D)  # per element; the first is not mutated at all
    x = np.full(D, 0.5)
    noise = np.array([mutate(x, theta, rng) - x for _ in range(2000)])  # (2000, D)
    assert np.all(np.abs(noise) <= theta + 1e-15)
    assert np.all(noise[:, 0] == 0.0)
    # uniform: it reaches close to both ends of each range
    assert np.all(noise[:, 1:].max(axis=0) > 0.9 * theta[1:])
    assert np.all(noise[:, 1:].min(axis=0) < -0.9 * theta[1:])
    with pytest.raises(SearchError, match="theta_M = -0.1; must be finite and >= 0"):
        mutate(x, -0.1, rng)


def test_clamp_is_the_design_bounds():
    x = np.array([-0.3, 0.0, 0.4, 1.0, 1.7] + [0.5] * (D - 5))
    c = clamp(x)
    assert c[:5].tolist() == [0.0, 0.0, 0.4, 1.0, 1.0]
    lo, hi = bounds()
    # in design units: exactly max(min(theta, theta_U), theta_L)
    assert np.allclose(denormalize(c), np.maximum(np.minimum(denormalize(x), hi), lo))


def test_nearest_source_by_normalized_distance():
    pool = np.vstack([PRESETS[k].normalized() for k in ("v3", "v5", "v6", "v7")])
    assert nearest_source(pool, PRESETS["v7"].normalized() + 0.01) == 3
    assert nearest_source(pool, PRESETS["v3"].normalized()) == 0
    # v6 and v7 differ by little; a point just off v6 toward v7 is still v6's
    mid = 0.9 * pool[2] + 0.1 * pool[3]
    assert nearest_source(pool, mid) == 2
    # ties go to the first row
    assert nearest_source(np.vstack([pool[1], pool[1]]), pool[1]) == 0
    with pytest.raises(SearchError, match="the pool is empty"):
        nearest_source(np.zeros((0, D)), pool[0])


def test_parents_are_distinct_when_the_pool_allows():
    rng = np.random.default_rng(2)
    assert sample_parents(1, rng) == (0, 0)
    pairs = [sample_parents(3, rng) for _ in range(100)]
    assert all(i != j for i, j in pairs)
    assert {i for p in pairs for i in p} == {0, 1, 2}


def test_propose_is_algorithm_1_lines_4_to_8():
    pool = np.vstack([PRESETS["v3"].normalized(), PRESETS["v6"].normalized()])
    rng, check = np.random.default_rng(5), np.random.default_rng(5)
    prop = propose(pool, 0.05, rng)
    # the same draws in the same order, by hand
    i, j = sample_parents(2, check)
    child = clamp(mutate(crossover(pool[i], pool[j], check), 0.05, check))
    assert prop.parents == (i, j)
    assert np.array_equal(prop.vector, child)
    assert prop.source == nearest_source(pool, child)
    assert np.all((prop.vector >= 0) & (prop.vector <= 1))


def test_stones_xi_apart_and_the_last_is_the_candidate():
    rng = np.random.default_rng(7)
    pool = np.vstack([PRESETS["v3"].normalized(), PRESETS["v7"].normalized()])
    prop = propose(pool, 0.1, rng)
    src, new = pool[prop.source], prop.vector
    stones = stepping_stones(src, new, xi=0.05)
    gaps = np.linalg.norm(np.diff(np.vstack([src, *stones]), axis=0), axis=1)
    assert len(stones) == int(np.ceil(np.linalg.norm(new - src) / 0.05))
    assert gaps[:-1] == pytest.approx(0.05)
    assert np.array_equal(stones[-1], new)


def test_config_defaults_budgets_and_json_round_trip(tmp_path):
    c = SearchConfig()
    assert (c.N, c.transfer.xi, c.transfer.q, c.theta_M, c.transfer.epsilon) == (40, 0.1, 20.0,
                                                                            0.05, 1e-6)
    assert [e.design for e in c.initial_pool] == ["v3", "v5"]
    tiny = SearchConfig.for_budget("tiny", q=-1.0)
    t = tiny.transfer
    assert (tiny.N, t.xi, t.stone_budget, t.eval_goals, t.q) == (2, 0.5, "tiny", 1, -1.0)
    # confirmed scores: the top 10 at the reporting goal count; small budgets confirm less
    from studio.task.metric import DEFAULT_GOALS

    assert (c.confirm_top, c.confirm_goals) == (10, DEFAULT_GOALS)
    assert (tiny.confirm_top, tiny.confirm_goals) == (1, 2)
    quick = SearchConfig.for_budget("quick")
    assert (quick.confirm_top, quick.confirm_goals) == (3, 8)
    assert SearchConfig(confirm_top=0).confirm_top == 0  # nothing confirmed
    # validated scores: the standard budget's best 3 on held-out episodes, none in the small
    assert (c.validate_top, c.validated_top, c.validation_seed) == (3, 3, 1)
    assert (tiny.validated_top, quick.validated_top) == (0, 0)
    assert SearchConfig(confirm_top=2).validated_top == 2  # only confirmed designs
    assert SearchConfig(seed=7).validation_seed == 8
    assert config_from_json(c.to_json()) == c and c.to_json()["confirm_goals"] == DEFAULT_GOALS
    per = SearchConfig(theta_M={"thumb_yaw": 0.2})
    r = per.mutation_range()
    assert r[SEARCH_NAMES.index("thumb_yaw")] == 0.2 and r.sum() == pytest.approx(0.2)
    path = save_config(per, tmp_path / "c.json")
    assert load_config(path) == per
    # a file's relative paths are taken from its folder; bare preset names stay presets
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.json").write_text(json.dumps(
        {"N": 3, "initial_pool": ["v5", {"design": "d.json", "policy": "p.pt"}]}))
    loaded = load_config(tmp_path / "sub" / "c.json", base=tiny)
    assert loaded.N == 3 and loaded.transfer.stone_budget == "tiny"
    assert loaded.initial_pool == (PoolEntry("v5"), PoolEntry(str(tmp_path / "sub" / "d.json"),
                                                              str(tmp_path / "sub" / "p.pt")))


@pytest.mark.parametrize(("doc", "message"), [
    ({"N": 0}, "N = 0; must be an integer >= 1"),
    ({"xi": 0}, r"xi = 0; must be a normalized distance in \(0, 4.36\]"),
    ({"q": 150}, r"q = 150; must be an AUC threshold in \[-100, 100\] %"),
    ({"theta_M": 2}, r"theta_M = 2; must be a fraction of the range in \[0, 1\]"),
    ({"theta_M": {"palm_size": 0.1}}, "theta_M names unknown parameter 'palm_size'; allowed: "
                                      "palm_width, palm_height"),
    ({"epsilon": 0.5}, r"epsilon = 0.5; must be a normalized distance in \(0, xi\)"),
    ({"stone_budget": "huge"}, "stone_budget = 'huge' is unknown; allowed: tiny, stone"),
    ({"executor": "slurm"}, "executor = 'slurm' is unknown; allowed: local, inline, ray"),
    ({"fingertip": "pointy"}, "fingertip = 'pointy' is not allowed; allowed: rounded, wedge"),
    ({"tip_mutation": 1.5}, r"tip_mutation = 1.5; must be a probability in \[0, 1\]"),
    ({"initial_pool": []}, "initial_pool must be a non-empty list"),
    ({"initial_pool": [{"design": "v5", "expert": "x"}]}, r"initial_pool\[0\] = "),
    ({"workers": 0}, "workers = 0; must be an integer >= 1"),
    ({"generations": 3}, "unknown key 'generations'; allowed: N, algorithm, confirm_goals, "
                         "confirm_top, epsilon"),
    ({"confirm_top": -1}, r"confirm_top = -1; must be an integer in \[0, 1000\]$"),
    ({"confirm_top": True}, r"confirm_top = True; must be an integer in \[0, 1000\]$"),
    ({"validate_top": -1}, r"validate_top = -1; must be an integer in \[0, 1000\]$"),
    ({"validate_top": 1.5}, r"validate_top = 1.5; must be an integer in \[0, 1000\]$"),
    ({"confirm_goals": 1}, r"confirm_goals = 1; must be an integer in \[4, 1024\] \(at least "
                           r"2 for a standard error, and at least eval_goals \(4\): a "
                           r"confirmation is the finer score\)$"),
    ({"confirm_goals": 8, "eval_goals": 16}, r"confirm_goals = 8; must be an integer in "
                                             r"\[16, 1024\]"),
    ({"confirm_goals": 4096}, r"confirm_goals = 4096; must be an integer in \[4, 1024\]"),
    ({"confirm_goals": 2.5}, r"confirm_goals = 2.5; must be an integer in \[4, 1024\]"),
    ({"q_frac": 0}, r"q_frac = 0; must be a fraction of the source's M in \(0, 2\], or null "
                    r"for the absolute q$"),
    ({"q_frac": "0.9"}, r"q_frac = '0.9'; must be a fraction"),
    ({"q_frac": 1.0, "evaluate_seeds": False}, "q_frac needs evaluate_seeds = true"),
    ({"tune_margin": -1}, r"tune_margin = -1; must be points of M in \[0, 100\], or null"),
])
def test_bad_config_names_the_field(doc, message):
    with pytest.raises(SearchError, match=f"^cfg.json: {message}"):
        config_from_json(doc, "cfg.json")


def test_the_standard_budget_is_search_v2_and_older_configs_read_as_written():
    from studio.search.config import budget_summary
    from studio.search.transfer import TransferConfig

    standard = SearchConfig.for_budget("standard")
    assert (standard.theta_M, standard.repair, standard.race) == (0.1, True, True)
    assert (standard.transfer.q, standard.transfer.q_frac, standard.transfer.tune_margin) == (
        0.0, None, 0.0)
    assert standard.validate_top == 5 and standard.algorithm == "ga"
    assert ("raced to 32 goals against the pool's K-th design (K 10), no fine-tuning"
            in budget_summary("standard"))
    # a stored config without the new fields (older runs) reads as written: the paper's GA
    old = SearchConfig().to_json()
    for key in ("race", "repair", "algorithm", "wall_s", "race_z", "tune_margin"):
        del old[key]
    older = config_from_json(old)
    assert (older.race, older.repair, older.algorithm, older.theta_M) == (False, False, "ga",
                                                                          0.05)
    assert older.transfer.tune_margin is None
    assert config_from_json(standard.to_json()) == standard
    assert SearchConfig.for_budget("quick").transfer.q_frac is None
    assert "M >= 20 %" not in budget_summary("quick")  # raced: the race is the bar
    assert "the best 5 and the seeds validated on held-out episodes" in budget_summary("standard")
    assert "validated" not in budget_summary("quick")
    t = TransferConfig(q=20.0, q_frac=0.95)
    assert t.threshold(80.0) == pytest.approx(76.0)
    assert TransferConfig(q=20.0).threshold(None) == 20.0
    with pytest.raises(SearchError, match="q_frac needs the M of the chain's source"):
        t.threshold(None)


def test_unreadable_config_files(tmp_path):
    with pytest.raises(SearchError, match="cannot read search config"):
        load_config(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{\"N\": ")
    with pytest.raises(SearchError, match="malformed JSON at line 1 column 7"):
        load_config(tmp_path / "bad.json")


def test_candidate_designs_are_valid_hands():
    rng = np.random.default_rng(11)
    pool = np.vstack([PRESETS["v3"].normalized(), PRESETS["v5"].normalized()])
    for _ in range(50):
        prop = propose(pool, 0.3, rng)
        d = HandDesign.from_normalized(prop.vector)
        assert np.allclose(d.normalized(), prop.vector)


@pytest.mark.parametrize("text,words", [
    (b"[" * 100_000, "JSON nested too deeply"),
    (b'{"N": ' + b"9" * 5000 + b"}", "not a valid search config"),
    (b'{"N": "\xff"}', "not UTF-8 text"),
])
def test_a_hostile_config_file_is_one_clear_error(tmp_path, text, words):
    path = tmp_path / "c.json"
    path.write_bytes(text)
    with pytest.raises(SearchError, match=words):
        load_config(path)


def test_the_fingertip_is_a_categorical_gene_of_the_search() -> None:
    """A child takes one parent's tip, sometimes another shape (tip_mutation); the draws are
    the candidate's own, so the same candidate draws the same tip, and a fixed fingertip
    overrides the gene."""
    from types import SimpleNamespace

    import pandas as pd

    from studio.design import FINGERTIPS, SEARCH_CHOICES
    from studio.search.algorithm import _Search

    assert SEARCH_CHOICES == ("fingertip",)
    pool = pd.DataFrame({"parameters": [{"fingertip": "wedge"}, {"fingertip": "flat"}]})

    def tips(**config: object) -> list[str]:
        run = SimpleNamespace(config=SearchConfig(**config))  # type: ignore[arg-type]
        return [_Search._fingertip(run, pool, (0, 1), i) for i in range(400)]  # type: ignore[arg-type]

    drawn = tips()
    assert drawn == tips()  # per candidate, reproducible (a resumed run draws the same)
    share = {t: drawn.count(t) / len(drawn) for t in FINGERTIPS}
    # each parent's tip 0.5 x 0.8 + 0.5 x 0.2 x 0.5 = 0.45 of the time, rounded 0.2 x 0.5
    assert 0.38 < share["wedge"] < 0.52 and 0.38 < share["flat"] < 0.52
    assert 0.05 < share["rounded"] < 0.16
    assert set(tips(tip_mutation=0.0)) == {"wedge", "flat"}
    assert set(tips(fingertip="rounded")) == {"rounded"}

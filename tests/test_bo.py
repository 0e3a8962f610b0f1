"""The Bayesian-optimization proposer (studio/search/bo.py): determinism, a fixed fingertip,
an infeasible region avoided and its tries reported, errors, and better than random on a
noisy quadratic bowl."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import FINGERTIPS, SEARCH_NAMES
from studio.errors import SearchError
from studio.search.bo import BOProposal, Observation, ProposalsExhausted, propose_bo

D = len(SEARCH_NAMES)
CENTER = np.linspace(0.3, 0.7, D)  # (D,) the bowl's optimum
TIP_BONUS = {"rounded": 0.0, "wedge": 0.2, "flat": -0.2}


def _always(vector: np.ndarray, tip: str) -> bool:
    return True


def _bowl(vector: np.ndarray, tip: str, rng: np.random.Generator) -> float:
    """A noisy quadratic bowl over [0, 1]^D with a bonus per fingertip (max 0.2 at CENTER)."""
    return float(-np.sum((vector - CENTER) ** 2) + TIP_BONUS[tip] + rng.normal(0.0, 0.05))


def _observed(n: int, seed: int = 0, infeasible: int = 0) -> list[Observation]:
    """`n` random scored designs of random tips, then `infeasible` unscored ones."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        v, tip = rng.random(D), FINGERTIPS[rng.integers(len(FINGERTIPS))]
        out.append(Observation(v, tip, _bowl(v, tip, rng)))
    out += [Observation(rng.random(D), "flat", None, feasible=False) for _ in range(infeasible)]
    return out


def _same(a: BOProposal, b: BOProposal) -> bool:
    return (np.array_equal(a.vector, b.vector) and a.fingertip == b.fingertip
            and len(a.tries) == len(b.tries)
            and all(np.array_equal(x.vector, y.vector) and x.fingertip == y.fingertip
                    for x, y in zip(a.tries, b.tries, strict=True)))


# ---- determinism ------------------------------------------------------------------------------
def test_the_same_inputs_give_the_same_proposal(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    observed = _observed(8, infeasible=2)  # past n_startup: the GP's proposal
    first = propose_bo(observed, seed=3, index=10, feasible=_always)
    again = propose_bo(observed, seed=3, index=10, feasible=_always)
    assert _same(first, again)
    assert first.vector.shape == (D,) and 0.0 <= first.vector.min() <= first.vector.max() <= 1.0
    assert first.fingertip in FINGERTIPS
    assert not first.vector.flags.writeable
    other = propose_bo(observed, seed=3, index=11, feasible=_always)
    assert not np.array_equal(first.vector, other.vector)
    assert list(tmp_path.iterdir()) == []  # an in-memory study: no database file


def test_a_random_startup_is_seeded_by_seed_and_index():
    a = propose_bo([], seed=0, index=0, feasible=_always)
    assert _same(a, propose_bo([], seed=0, index=0, feasible=_always))
    assert not np.array_equal(a.vector, propose_bo([], seed=0, index=1, feasible=_always).vector)
    assert not np.array_equal(a.vector, propose_bo([], seed=1, index=0, feasible=_always).vector)


# ---- fingertip --------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [0, 8])  # random startup, and the GP
def test_a_fixed_fingertip_is_every_proposals(n):
    observed = _observed(n)
    for index in range(3):
        assert propose_bo(observed, seed=0, index=index, feasible=_always,
                          fingertip="wedge").fingertip == "wedge"


# ---- feasibility ------------------------------------------------------------------------------
def test_refused_proposals_are_the_tries_in_order():
    refused: list[np.ndarray] = []

    def refuse_three(vector: np.ndarray, tip: str) -> bool:
        if len(refused) < 3:
            refused.append(vector.copy())
            return False
        return True

    prop = propose_bo(_observed(8), seed=0, index=0, feasible=refuse_three)
    assert len(prop.tries) == 3
    for t, r in zip(prop.tries, refused, strict=True):
        assert np.array_equal(t.vector, r) and t.score is None and not t.feasible
    assert not any(np.array_equal(prop.vector, r) for r in refused)


def test_an_infeasible_region_is_avoided_and_its_tries_reported():
    # vector[0] > 0.5 is infeasible, and the bowl's optimum lies inside it (at 0.9): each
    # proposal is feasible, each try infeasible, and the GP learns the constraint. A sampler
    # that ignored it would be refused once per proposal on average (half the cube).
    def feasible(vector: np.ndarray, tip: str) -> bool:
        return bool(vector[0] <= 0.5)

    center = np.full(D, 0.5)
    center[0] = 0.9
    observed: list[Observation] = []
    tries = []
    for index in range(15):
        prop = propose_bo(observed, seed=0, index=index, feasible=feasible, n_startup=5)
        assert prop.vector[0] <= 0.5
        assert all(t.vector[0] > 0.5 and not t.feasible and t.score is None for t in prop.tries)
        observed += prop.tries
        tries.append(len(prop.tries))
        observed.append(Observation(prop.vector, prop.fingertip,
                                    float(-np.sum((prop.vector - center) ** 2))))
    assert sum(tries) >= 1, "no proposal was refused: the region was never tried"
    assert sum(tries[5:]) <= 5, f"the GP's proposals were refused {tries[5:]} times"


def test_only_infeasible_proposals_stop_with_a_clear_error_and_their_tries():
    with pytest.raises(ProposalsExhausted, match=r"^Bayesian optimization proposed 4 infeasible "
                       r"designs in a row \(fingers overlap\) at proposal 7$") as info:
        propose_bo(_observed(3), seed=0, index=7, feasible=lambda v, t: False, max_tries=4)
    assert len(info.value.tries) == 4 and not any(t.feasible for t in info.value.tries)
    assert isinstance(info.value, SearchError)  # the search catches it: the GA proposes


def test_observations_that_are_all_infeasible_still_give_a_proposal():
    observed = _observed(0, infeasible=6)
    prop = propose_bo(observed, seed=0, index=0, feasible=_always)
    assert prop.vector.shape == (D,) and prop.tries == ()


# ---- errors -----------------------------------------------------------------------------------
@pytest.mark.parametrize(("kwargs", "message"), [
    ({"vector": np.zeros(3), "fingertip": "flat", "score": 1.0},
     f"observation vector has shape (3,); expected ({D},)"),
    ({"vector": np.full(D, 1.5), "fingertip": "flat", "score": 1.0},
     "observation vector [1.5, "),
    ({"vector": np.zeros(D), "fingertip": "spoon", "score": 1.0},
     "observation fingertip 'spoon'; expected one of rounded, wedge, flat"),
    ({"vector": np.zeros(D), "fingertip": "flat", "score": None},
     "a feasible observation has score None; must be a finite M [%]"),
    ({"vector": np.zeros(D), "fingertip": "flat", "score": float("nan")},
     "a feasible observation has score nan; must be a finite M [%]"),
    ({"vector": np.zeros(D), "fingertip": "flat", "score": 3.0, "feasible": False},
     "an infeasible observation has score 3.0; must be None (an infeasible design is never run)"),
])
def test_a_bad_observation_says_what_is_wrong(kwargs, message):
    with pytest.raises(SearchError) as err:
        Observation(**kwargs)
    assert str(err.value).startswith(message)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"fingertip": "spoon"}, "fingertip 'spoon'; expected one of rounded, wedge, flat"),
    ({"seed": -1}, "seed -1 and index 0; both must be >= 0"),
    ({"max_tries": 0}, "max_tries = 0; must be >= 1"),
    ({"n_startup": 0}, "n_startup = 0; must be >= 1"),
])
def test_a_bad_argument_says_what_is_wrong(kwargs, message):
    args = {"seed": 0, "index": 0, "feasible": _always, **kwargs}
    with pytest.raises(SearchError) as err:
        propose_bo([], **args)
    assert str(err.value) == message


def test_an_observation_holds_a_read_only_copy():
    v = np.full(D, 0.5)
    obs = Observation(v, "flat", 1.0)
    v[0] = 0.0
    assert obs.vector[0] == 0.5 and not obs.vector.flags.writeable


# ---- logging ----------------------------------------------------------------------------------
def test_optuna_is_quiet_for_the_call_only(capfd):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.INFO)
    try:
        propose_bo(_observed(6), seed=0, index=0, feasible=lambda v, t: bool(v[0] < 0.9))
        assert optuna.logging.get_verbosity() == optuna.logging.INFO
    finally:
        optuna.logging.set_verbosity(optuna.logging.INFO)
    out, err = capfd.readouterr()
    assert "Trial" not in err + out and "study" not in err + out


# ---- better than random -----------------------------------------------------------------------
@pytest.mark.slow  # 27 s of CPU (40-70 s on 2 loaded cores): the fast tier is for unit tests
def test_bo_beats_random_sampling_on_a_noisy_bowl():
    # From 2 random seed designs, 20 sequential proposals against 20 uniform random designs
    # (fingertip too), best observed value over seeds and new designs, mean over 3 seeds; each
    # side draws its own noise from the seed's generator. 20, not 30: 30 took 15-40 s a seed.
    # Measured (seeds 0-4): BO's best -0.18 to -0.62, random's -0.87 to -1.17, each seed.
    n, best_bo, best_random = 20, [], []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        seeds = [(rng.random(D), "flat"), (rng.random(D), "wedge")]
        observed = [Observation(v, tip, _bowl(v, tip, rng)) for v, tip in seeds]
        for index in range(n):
            prop = propose_bo(observed, seed=seed, index=index, feasible=_always)
            observed.append(Observation(prop.vector, prop.fingertip,
                                        _bowl(prop.vector, prop.fingertip, rng)))
        best_bo.append(max(o.score for o in observed if o.score is not None))
        randoms = [(rng.random(D), FINGERTIPS[rng.integers(len(FINGERTIPS))]) for _ in range(n)]
        best_random.append(max(_bowl(v, tip, rng) for v, tip in seeds + randoms))
    assert np.mean(best_bo) > np.mean(best_random) + 0.2, (best_bo, best_random)


# ---- designs under evaluation -----------------------------------------------------------------
def test_a_running_design_moves_the_proposal_away_from_it():
    observed = _observed(8)
    first = propose_bo(observed, seed=3, index=10, feasible=_always)
    again = propose_bo(observed, seed=3, index=10, feasible=_always)
    beside = propose_bo(observed, seed=3, index=10, feasible=_always,
                        running=[(first.vector, first.fingertip)])
    assert np.array_equal(first.vector, again.vector)  # unaware: the same design twice
    assert np.linalg.norm(beside.vector - first.vector) > 0.05


def test_a_bad_running_design_says_what_is_wrong():
    with pytest.raises(SearchError, match=r"running vector .* is outside \[0, 1\]"):
        propose_bo(_observed(8), seed=0, index=0, feasible=_always,
                   running=[(np.full(D, 1.5), "flat")])
    with pytest.raises(SearchError, match="running fingertip 'spoon'; expected one of"):
        propose_bo(_observed(8), seed=0, index=0, feasible=_always,
                   running=[(np.full(D, 0.5), "spoon")])

"""Bayesian-optimization proposals: a Gaussian process over normalized designs, fingers that
overlap as a constraint (Optuna's GPSampler), beside the GA of `operators.py`.

Each call is stateless: it builds a fresh in-memory study from every design evaluated so far
(infeasible ones with the constraint violated), the designs still being evaluated as running
trials (the sampler's batch acquisition, qLogCEI, then proposes away from them instead of
beside them), and a sampler seeded by (seed, index), so the same inputs give the same proposal
*(ours: docs/search.md)*. The GP learns a
homoscedastic noise variance from the scores (M is noisy); it is not given their standard
errors. Optuna is imported inside the calls: importing `studio.search` stays fast.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from studio.design import FINGERTIPS, SEARCH_NAMES
from studio.errors import SearchError

if TYPE_CHECKING:
    from optuna.distributions import BaseDistribution
    from optuna.trial import FrozenTrial

__all__ = ["BOProposal", "Observation", "ProposalsExhausted", "propose_bo"]

_CONSTRAINT = "overlap"
"""Name of the one constraint: > 0 when the fingers overlap (Optuna: feasible iff <= 0)."""
_VIOLATED, _SATISFIED = 1.0, -1.0
_BO_STREAM = 0xB0
"""Third word of the seed of a proposal's sampler, apart from the GA's streams."""


@dataclass(frozen=True, eq=False)
class Observation:
    """One evaluated design, as the model sees it (compare fields, not observations)."""

    vector: np.ndarray
    """The design normalized to [0, 1] per parameter, `SEARCH_NAMES` order, (D,)."""
    fingertip: str
    """Its fingertip, one of `FINGERTIPS`."""
    score: float | None
    """M [%], higher is better; None for an infeasible design (never run)."""
    feasible: bool = True
    """False when its fingers overlap (`studio.geometry.interference`)."""

    def __post_init__(self) -> None:
        vector = _unit_vector(self.vector, "observation vector")
        object.__setattr__(self, "vector", vector)
        _check_tip(self.fingertip, "observation fingertip")
        if self.feasible and (self.score is None or not math.isfinite(self.score)):
            raise SearchError(f"a feasible observation has score {self.score!r}; "
                              "must be a finite M [%]")
        if not self.feasible and self.score is not None:
            raise SearchError(f"an infeasible observation has score {self.score!r}; "
                              "must be None (an infeasible design is never run)")


class ProposalsExhausted(SearchError):
    """`max_tries` proposals in a row were infeasible; `tries` are they (to record)."""

    def __init__(self, message: str, tries: tuple[Observation, ...]) -> None:
        super().__init__(message)
        self.tries = tries


@dataclass(frozen=True, eq=False)
class BOProposal:
    """The next design to evaluate, and the infeasible ones proposed before it."""

    vector: np.ndarray
    """The design normalized to [0, 1] per parameter, `SEARCH_NAMES` order, (D,)."""
    fingertip: str
    """Its fingertip, one of `FINGERTIPS`."""
    tries: tuple[Observation, ...]
    """Proposals of this call that `feasible` refused, in order (score None, feasible False):
    the caller records them and passes them back with the next call's observations."""


def propose_bo(observed: Sequence[Observation], *, seed: int, index: int,
               feasible: Callable[[np.ndarray, str], bool], fingertip: str | None = None,
               running: Sequence[tuple[np.ndarray, str]] = (), max_tries: int = 20,
               n_startup: int = 5) -> BOProposal:
    """The design that maximizes the GP's constrained log expected improvement of M.

    Args:
      observed: every design evaluated so far, infeasible ones included (score None).
      seed: the search's seed.
      index: the proposal's number in the search; with `seed` it seeds the sampler, so the
        same inputs give the same proposal.
      feasible: `feasible(vector, fingertip)`, whether a proposal can be built (vector (D,)
        normalized); a refused one is told to the study as constraint-violating, and it asks
        again.
      fingertip: the fingertip of every proposal (not a dimension of the model: observations
        of any tip count alike, as the GA's pool does); None: searched, a categorical.
      running: (vector (D,) normalized, fingertip) of each design proposed earlier and not
        scored yet (another worker evaluates it); told to the study as running trials, so the
        proposal is chosen for the batch of them and itself, not next to one of them.
      max_tries: proposals `feasible` may refuse before giving up.
      n_startup: below this many observations (tries included) the sampler draws uniformly
        at random instead of fitting the GP.

    Returns:
      The first feasible proposal, with the refused ones before it.

    Raises:
      SearchError: a bad argument; ProposalsExhausted: `max_tries` proposals in a row were
        infeasible (the search then proposes that candidate by the GA).
    """
    import optuna

    if seed < 0 or index < 0:
        raise SearchError(f"seed {seed} and index {index}; both must be >= 0")
    if max_tries < 1:
        raise SearchError(f"max_tries = {max_tries}; must be >= 1")
    if n_startup < 1:
        raise SearchError(f"n_startup = {n_startup}; must be >= 1")
    if fingertip is not None:
        _check_tip(fingertip, "fingertip")
    distributions = _distributions(fingertip)
    scores = [o.score for o in observed if o.score is not None]
    fill = min(scores) if scores else 0.0  # an infeasible design's M: the worst feasible one
    with _quiet_optuna():
        sampler = optuna.samplers.GPSampler(seed=_sampler_seed(seed, index),
                                            n_startup_trials=n_startup,
                                            warn_independent_sampling=False)
        study = optuna.create_study(direction="maximize", sampler=sampler)
        study.add_trials([_frozen(o, distributions, fill) for o in observed])
        study.add_trials([_running(_unit_vector(v, "running vector"), tip, distributions)
                          for v, tip in running])
        tries: list[Observation] = []
        for _ in range(max_tries):
            trial = study.ask(distributions)
            vector = np.array([trial.params[n] for n in SEARCH_NAMES], dtype=float)  # (D,)
            tip = fingertip if fingertip is not None else str(trial.params["fingertip"])
            if feasible(vector, tip):
                return BOProposal(_unit_vector(vector, "proposal"), tip, tuple(tries))
            trial.set_constraint(_CONSTRAINT, _VIOLATED)
            study.tell(trial, fill)
            tries.append(Observation(vector, tip, None, feasible=False))
    raise ProposalsExhausted(
        f"Bayesian optimization proposed {max_tries} infeasible designs in a row (fingers "
        f"overlap) at proposal {index}", tuple(tries))


def _distributions(fingertip: str | None) -> dict[str, BaseDistribution]:
    """The study's parameters: [0, 1] per `SEARCH_NAMES` entry, and the fingertip when
    searched."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    out: dict[str, BaseDistribution] = {n: FloatDistribution(0.0, 1.0) for n in SEARCH_NAMES}
    if fingertip is None:
        out["fingertip"] = CategoricalDistribution(FINGERTIPS)
    return out


def _frozen(obs: Observation, distributions: dict[str, BaseDistribution],
            fill: float) -> FrozenTrial:
    """`obs` as a completed trial; an infeasible one scores `fill` and violates the
    constraint (every trial carries it: Optuna wants the same constraints on all)."""
    from optuna.trial import create_trial

    params = _params(obs.vector, obs.fingertip, distributions)
    score = fill if obs.score is None else obs.score
    return create_trial(value=score, params=params, distributions=distributions,
                        constraints={_CONSTRAINT: _SATISFIED if obs.feasible else _VIOLATED})


def _running(vector: np.ndarray, tip: str, distributions: dict[str, BaseDistribution]
             ) -> FrozenTrial:
    """A design under evaluation as a running trial (parameters only: no value, no
    constraint)."""
    from optuna.trial import TrialState, create_trial

    _check_tip(tip, "running fingertip")
    return create_trial(state=TrialState.RUNNING, params=_params(vector, tip, distributions),
                        distributions=distributions)


def _params(vector: np.ndarray, tip: str, distributions: dict[str, BaseDistribution]
            ) -> dict[str, object]:
    """A trial's parameters: the vector by `SEARCH_NAMES`, and the tip when searched."""
    params: dict[str, object] = dict(zip(SEARCH_NAMES, vector.tolist(), strict=True))
    if "fingertip" in distributions:
        params["fingertip"] = tip
    return params


@contextmanager
def _quiet_optuna() -> Iterator[None]:
    """Optuna at WARNING (it logs each study and trial at INFO) and its experimental warnings
    ignored, for the block only (the previous verbosity is restored). Both settings are the
    process's: another thread's Optuna is quiet meanwhile too."""
    import optuna

    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield
    finally:
        optuna.logging.set_verbosity(verbosity)


def _sampler_seed(seed: int, index: int) -> int:
    """The sampler's seed for proposal `index` of the search seeded `seed` (32 bits)."""
    return int(np.random.SeedSequence([seed, index, _BO_STREAM]).generate_state(1)[0])


def _unit_vector(vector: np.ndarray, what: str) -> np.ndarray:
    """`vector` as a read-only float copy, checked: (D,), finite, within [0, 1]."""
    arr = np.array(vector, dtype=float)  # (D,)
    if arr.shape != (len(SEARCH_NAMES),):
        raise SearchError(f"{what} has shape {arr.shape}; expected ({len(SEARCH_NAMES)},)")
    if not np.all(np.isfinite(arr)) or arr.min() < 0.0 or arr.max() > 1.0:
        raise SearchError(f"{what} {arr.round(4).tolist()} is outside [0, 1]; "
                          "expected a normalized design vector")
    arr.flags.writeable = False
    return arr


def _check_tip(tip: str, what: str) -> None:
    if tip not in FINGERTIPS:
        raise SearchError(f"{what} {tip!r}; expected one of {', '.join(FINGERTIPS)}")

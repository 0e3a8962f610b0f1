"""SearchConfig: Algorithm 1's parameters, the initial pool, budgets and executor, as JSON.

A config file is a JSON object with any of SearchConfig's field names (others are refused);
`initial_pool` is a list of `{"design": PRESET_OR_FILE, "policy": FILE}` entries (or bare
preset names, which use the shipped expert). Budgets (`SEARCH_BUDGETS`) are named sets of
fields applied first; a file's keys then replace them.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from studio.design import FINGERTIPS, SEARCH_NAMES
from studio.errors import SearchError
from studio.search.checks import check_int, check_number
from studio.search.executors import EXECUTORS, ExecutorName
from studio.search.transfer import MAX_EVAL_GOALS, TransferConfig
from studio.text import check_text

__all__ = ["ALGORITHMS", "BUDGET_WALL_TIME", "DEFAULT_BUDGET", "EXECUTORS", "SEARCH_BUDGETS",
           "TRANSFER_FIELDS", "PoolEntry", "SearchConfig", "budget_summary", "config_from_json",
           "load_config", "save_config"]

ALGORITHMS = ("ga", "bo")
"""Candidate proposers (`SearchConfig.algorithm`)."""
MAX_CONFIRM_TOP = 1000
"""Largest `confirm_top` (K)."""
MAX_CONFIRM_GOALS = MAX_EVAL_GOALS
"""Largest `confirm_goals` (the paper's evaluation used 256)."""


@dataclass(frozen=True)
class PoolEntry:
    """One design of the initial pool with its expert policy."""

    design: str
    """Preset name (v3, v5, v6, v7) or the path of a design JSON file."""
    policy: str | None = None
    """Expert policy file; None: the shipped expert `studio/policies/experts/<preset>.pt`."""

    def to_json(self) -> dict[str, Any]:
        return {"design": self.design, "policy": self.policy}


@dataclass(frozen=True)
class SearchConfig:
    """Algorithm 1 (docs/search.md) with our defaults; the `standard` budget, but for its
    relative threshold (`SEARCH_BUDGETS`).

    Its JSON is flat: the stepping-stone fields of `transfer` (xi, q, epsilon, stone_budget,
    eval_goals, max_failed) sit beside the others (`to_json`, `with_fields`).
    """

    N: int = 40
    """Candidates to sample (Algorithm 1's loop count)."""
    wall_s: float | None = None
    """Stop sampling candidates once the run is this old [s] (wall clock since it was
    created), even before N: its chains then end, its top K is confirmed and validated as
    usual; None: N alone decides (`studio bench search-quality` races algorithms this way)."""
    algorithm: str = "ga"
    """Who proposes each candidate: `ga`, Algorithm 1's crossover and mutation of two pool
    designs, or `bo`, Gaussian-process Bayesian optimization of M over every design scored so
    far with the fingers' overlap as a constraint (`studio.search.bo`); either way the
    candidate's policy is transferred from its nearest pool design."""
    transfer: TransferConfig = field(default_factory=TransferConfig)
    """How each candidate's chain transfers its policy: stone spacing xi, pool threshold q
    (a stone with M >= q passes and joins the pool), epsilon, the stone budget, the goals of
    a stone's evaluation, max_failed. Its seed is the search's `seed`."""
    theta_M: float | dict[str, float] = 0.05
    """Mutation range, a fraction of each parameter's range: one number for all, or
    {parameter: fraction} (parameters not named are not mutated)."""
    repair: bool = False
    """A GA child whose fingers overlap is repaired to a feasible design near it
    (`studio.search.repair`: its finger bases spread apart, else a point toward the nearest
    pool design), recorded with the candidate; False: it is recorded infeasible and never
    run (the paper's GA)."""
    initial_pool: tuple[PoolEntry, ...] = (PoolEntry("v3"), PoolEntry("v5"))
    """The designs with expert policies the search starts from."""
    fingertip: str | None = None
    """Fingertip of every candidate; None: a categorical gene of the search, crossed over
    from the two parents (each with probability 1/2) and mutated with `tip_mutation`."""
    tip_mutation: float = 0.2
    """Probability that a child's fingertip changes to another shape, chosen uniformly
    (with `fingertip` None)."""
    evaluate_seeds: bool = True
    """Score the initial pool's experts first (the reference M of the run)."""
    seed: int = 0
    """Seed of the search's generator (parents, crossover, mutation) and of training."""
    executor: ExecutorName = "local"
    """Where chains run: `local` worker processes, `inline` in the run process, `ray`."""
    workers: int = 2
    """Chains that run at once (local: processes; ray: tasks in flight)."""
    ray_address: str | None = None
    """Ray cluster address (`ray.init(address=...)`, `auto`: the cluster `ray start` began);
    None starts a private local Ray for the run."""
    retries: int = 2
    """Times a chain whose worker died is started again from its last recorded stone."""
    confirm_top: int = 10
    """K: before a pool design ranks among the pool's best K it is re-scored at
    `confirm_goals` (its confirmed score); 0: nothing is confirmed, the pool ranks by the
    screened scores of `eval_goals`."""
    confirm_goals: int = 32
    """Goals per instance and force level of a confirmation, with the run's `seed` for every
    design (the same episodes: paired scores); the reporting goal count by default
    (`studio.task.metric.DEFAULT_GOALS`, not imported here: it would load MuJoCo)."""
    race: bool = False
    """Race every stone (docs/search.md#racing, `studio.search.race`): after its screen it is
    scored on in batches of `eval_goals` to `confirm_goals` on the run's episodes and dropped
    as soon as its paired bound (`race_z` SE) is below the pool's K-th confirmed design; a
    survivor's score is its confirmed score. Needs `confirm_top` >= 1. False: every stone is
    screened at `eval_goals` and the top K confirmed afterwards."""
    validate_top: int = 3
    """V: once every chain has ended and the top K is confirmed, the best V by confirmed M
    and every seed are re-scored at `confirm_goals` on held-out episodes
    (`validation_seed`), which nothing in the run was chosen on (their validated scores,
    docs/search.md#validated-scores); 0: no validation. Only confirmed designs are
    validated: the best min(V, K) (`validated_top`)."""

    def __post_init__(self) -> None:
        check_int("N", self.N, 1)
        if not isinstance(self.transfer, TransferConfig):
            raise SearchError("transfer must be a TransferConfig")
        check_number("q", self.transfer.q, "an AUC threshold in [-100, 100] %", -100.0, 100.0)
        check_int("seed", self.seed, 0)
        if self.transfer.seed != self.seed:  # one seed: the search's
            object.__setattr__(self, "transfer", replace(self.transfer, seed=self.seed))
        _check_theta_m(self.theta_M)
        object.__setattr__(self, "initial_pool", tuple(self.initial_pool))
        if not self.initial_pool or not all(isinstance(e, PoolEntry) for e in self.initial_pool):
            raise SearchError("initial_pool must list at least one {design, policy} entry")
        if self.fingertip is not None and self.fingertip not in FINGERTIPS:
            raise SearchError(f"fingertip = {self.fingertip!r} is not allowed; allowed: "
                              f"{', '.join(FINGERTIPS)} or null (searched)")
        check_number("tip_mutation", self.tip_mutation, "a probability in [0, 1]", 0.0, 1.0)
        if self.executor not in EXECUTORS:
            raise SearchError(f"executor = {self.executor!r} is unknown; allowed: "
                              f"{', '.join(EXECUTORS)}")
        if self.transfer.q_frac is not None and not self.evaluate_seeds:
            raise SearchError("q_frac needs evaluate_seeds = true: a chain's threshold is a "
                              "fraction of its source's M, so the seeds must be scored")
        check_int("workers", self.workers, 1)
        check_int("retries", self.retries, 0)
        check_int("confirm_top", self.confirm_top, 0, MAX_CONFIRM_TOP)
        check_int("confirm_goals", self.confirm_goals, max(2, self.transfer.eval_goals),
                  MAX_CONFIRM_GOALS, f"at least 2 for a standard error, and at least "
                  f"eval_goals ({self.transfer.eval_goals}): a confirmation is the finer score")
        check_int("validate_top", self.validate_top, 0, MAX_CONFIRM_TOP)
        self._check_search_v2()

    def _check_search_v2(self) -> None:
        if self.wall_s is not None:
            check_number("wall_s", self.wall_s, "seconds > 0, or null", 0.0, 1e9, low_open=True)
        if self.algorithm not in ALGORITHMS:
            raise SearchError(f"algorithm = {self.algorithm!r} is unknown; allowed: "
                              f"{', '.join(ALGORITHMS)}")
        for name in ("race", "repair"):
            if not isinstance(getattr(self, name), bool):
                raise SearchError(f"{name} = {getattr(self, name)!r}; must be true or false")
        if self.race and self.confirm_top < 1:
            raise SearchError("race needs confirm_top >= 1: a stone races against the pool's "
                              "K-th confirmed design")

    @property
    def validated_top(self) -> int:
        """How many of the best confirmed designs a finished run validates: min(V, K)."""
        return min(self.validate_top, self.confirm_top)

    @property
    def validation_seed(self) -> int:
        """The episode seed of the validations: the run's `seed` + 1, never the seed its
        screens and confirmations chose on."""
        return self.seed + 1

    def mutation_range(self) -> np.ndarray:
        """theta_M per element of the design vector, normalized, (D,)."""
        if isinstance(self.theta_M, dict):
            return np.array([float(self.theta_M.get(n, 0.0)) for n in SEARCH_NAMES])
        return np.full(len(SEARCH_NAMES), float(self.theta_M))

    def with_fields(self, **changes: Any) -> SearchConfig:
        """A copy with `changes` applied, by their JSON names (the transfer's fields flat)."""
        moved = {k: changes.pop(k) for k in TRANSFER_FIELDS if k in changes}
        if "transfer" in changes:
            raise SearchError("give the transfer's fields by name (xi, q, ...), not transfer")
        transfer = replace(self.transfer, **moved) if moved else self.transfer
        return replace(self, transfer=transfer, **changes)

    def to_json(self) -> dict[str, Any]:
        doc = asdict(self)
        del doc["transfer"]
        doc.update({k: getattr(self.transfer, k) for k in TRANSFER_FIELDS})
        doc["initial_pool"] = [e.to_json() for e in self.initial_pool]
        return doc

    @classmethod
    def for_budget(cls, budget: str = "standard", **changes: Any) -> SearchConfig:
        """The config of a named budget with `changes` (JSON names) applied."""
        if budget not in SEARCH_BUDGETS:
            raise SearchError(f"budget {budget!r} is unknown; allowed: "
                              f"{', '.join(SEARCH_BUDGETS)}")
        return cls().with_fields(**{**SEARCH_BUDGETS[budget], **changes})


def _check_theta_m(theta_m: object) -> None:
    if isinstance(theta_m, dict):
        unknown = [k for k in theta_m if k not in SEARCH_NAMES]
        if unknown:
            raise SearchError(f"theta_M names unknown parameter {unknown[0]!r}; allowed: "
                              f"{', '.join(SEARCH_NAMES)}")
        for k, v in theta_m.items():
            check_number(f"theta_M[{k!r}]", v, "a fraction of the range in [0, 1]", 0.0, 1.0)
    else:
        check_number("theta_M", theta_m, "a fraction of the range in [0, 1]", 0.0, 1.0)


MAX_CONFIG_BYTES = 1 << 20
"""Largest search config file read [bytes]."""
TRANSFER_FIELDS = ("xi", "q", "q_frac", "tune_margin", "tune_rows", "epsilon", "stone_budget",
                   "eval_goals", "max_failed", "race_z")
"""TransferConfig fields a search config sets (by the same names, flat in its JSON)."""

SEARCH_BUDGETS: dict[str, dict[str, Any]] = {
    # Smoke test: a few seconds of evaluations per stone, no useful training; the best one
    # confirmed at 2 goals (the fewest an SE needs).
    "tiny": {"N": 2, "xi": 0.5, "stone_budget": "tiny", "eval_goals": 1, "confirm_top": 1,
             "confirm_goals": 2, "validate_top": 0},
    # CI-sized: a handful of candidates, one or two stones each (about 0.15 normalized
    # apart), search v2's operators (mutation 0.1 of each range, overlapping children
    # repaired) and racing; the best three confirmed at 8 goals (4x a screen), none validated
    # (a trial of the tool: the validation would add as much time again).
    "quick": {"N": 4, "xi": 0.2, "stone_budget": "stone", "eval_goals": 2, "confirm_top": 3,
              "confirm_goals": 8, "validate_top": 0, "theta_M": 0.1, "repair": True,
              "race": True},
    # Search v2 (docs/search.md#search-v2): mutation 0.1 of each range (measured:
    # docs/results/2026-12-24-theta-m.md), overlapping children repaired, every stone raced
    # against the pool's 10th confirmed design, so the race is the pool's bar (q 0: every M
    # passes q); no fine-tuning (the v2 measurement: +0.10 +- 0.60 points a stone for 35 % of
    # a run; tune_margin 0); the best five validated. (These are not SearchConfig's
    # defaults, so a stored config without them reads as written.)
    "standard": {"N": 48, "theta_M": 0.1, "repair": True, "race": True, "q": 0.0,
                 "tune_margin": 0.0, "validate_top": 5},
}
"""Named sets of SearchConfig fields (`studio search --budget NAME`)."""
DEFAULT_BUDGET = "quick"
"""The budget `studio search` and the studio's New search form start from."""
BUDGET_WALL_TIME = {"tiny": "1-2 min", "quick": "3-8 min", "standard": "about 70 min"}
"""Rough wall time of each budget on 2 cores from the shipped v3 and v5 experts (measured:
docs/search.md#measured-runs; fine-tuned stones make a run longer)."""


def budget_summary(budget: str) -> str:
    """A budget's size, read from SEARCH_BUDGETS over SearchConfig's defaults: candidates,
    stone spacing, fine-tuning steps of a stone, goals, validation, rough wall time on 2
    cores."""
    from studio.learn.budgets import BUDGETS

    c = SearchConfig.for_budget(budget)
    t = c.transfer
    steps = BUDGETS[t.stone_budget].total_steps
    if c.race:
        passes = (f"each stone raced to {c.confirm_goals} goals against the pool's K-th "
                  f"design (K {c.confirm_top})")
    else:
        passes = (f"a stone passes at {t.q_frac:g} x its source's M" if t.q_frac is not None
                  else f"a stone passes at M >= {t.q:g} %")
    tunes = not (t.tune_margin == 0.0 or (c.race and t.q <= 0.0 and t.q_frac is None))
    if tunes and t.tune_margin is not None:
        passes += f" (fine-tuned when within {t.tune_margin:g} points)"
    theta = c.theta_M if isinstance(c.theta_M, float) else "per parameter"
    checked = (f", the best {c.validated_top} and the seeds validated on held-out episodes"
               if c.validated_top else "")
    tuning = f"up to {steps:,} fine-tuning steps a stone" if tunes else "no fine-tuning"
    return (f"{c.N} candidates (mutation {theta} of each range"
            f"{', overlaps repaired' if c.repair else ''}), stones {t.xi:g} apart, {passes}, "
            f"{tuning}, {t.eval_goals} goal{'s' if t.eval_goals != 1 else ''} a batch"
            f"{checked}, {BUDGET_WALL_TIME[budget]} on 2 cores")

_FIELDS = {f.name for f in fields(SearchConfig)} - {"transfer"} | set(TRANSFER_FIELDS)


def config_from_json(doc: object, source: str = "config",
                     base: SearchConfig | None = None) -> SearchConfig:
    """A SearchConfig from decoded JSON; keys not given keep `base`'s (default: standard)."""
    check_text(doc, source, SearchError)
    if not isinstance(doc, dict):
        raise SearchError(f"{source}: a search config is a JSON object, got "
                          f"{type(doc).__name__}")
    unknown = sorted(set(doc) - _FIELDS)
    if unknown:
        raise SearchError(f"{source}: unknown key {unknown[0]!r}; allowed: "
                          f"{', '.join(sorted(_FIELDS))}")
    changes = dict(doc)
    if "initial_pool" in changes:
        changes["initial_pool"] = _pool(changes["initial_pool"], source)
    if isinstance(changes.get("theta_M"), dict):
        changes["theta_M"] = dict(changes["theta_M"])
    try:
        return (base or SearchConfig()).with_fields(**changes)
    except SearchError as exc:
        raise SearchError(f"{source}: {exc}") from None
    except TypeError as exc:
        raise SearchError(f"{source}: {exc}") from None


def _pool(value: object, source: str) -> tuple[PoolEntry, ...]:
    if not isinstance(value, list) or not value:
        raise SearchError(f"{source}: initial_pool must be a non-empty list of "
                          f"{{\"design\": ..., \"policy\": ...}} entries")
    out = []
    for k, item in enumerate(value):
        if isinstance(item, str):
            item = {"design": item}
        if not isinstance(item, dict) or not isinstance(item.get("design"), str) or \
                set(item) - {"design", "policy"}:
            raise SearchError(f"{source}: initial_pool[{k}] = {item!r}; expected "
                              f"{{\"design\": PRESET_OR_FILE, \"policy\": FILE_OR_NULL}}")
        policy = item.get("policy")
        if policy is not None and not isinstance(policy, str):
            raise SearchError(f"{source}: initial_pool[{k}].policy = {policy!r}; expected a "
                              f"file path or null")
        out.append(PoolEntry(item["design"], policy))
    return tuple(out)


def load_config(path: str | os.PathLike[str], base: SearchConfig | None = None
                ) -> SearchConfig:
    """Read a config file; relative design and policy paths are taken from its folder."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_CONFIG_BYTES:
            raise SearchError(f"search config {str(p)!r} is larger than {MAX_CONFIG_BYTES} "
                              f"bytes; a config is a small JSON object")
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SearchError(f"cannot read search config {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise SearchError(f"{p}: not UTF-8 text; a search config is UTF-8 JSON") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SearchError(f"{p}: malformed JSON at line {exc.lineno} column {exc.colno}: "
                          f"{exc.msg}") from None
    except RecursionError:
        raise SearchError(f"{p}: JSON nested too deeply; a search config is one object of "
                          f"fields") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise SearchError(f"{p}: not a valid search config: "
                          f"{str(exc).split(';')[0].split(':')[0]}") from None
    config = config_from_json(doc, str(p), base)
    return replace(config, initial_pool=tuple(
        PoolEntry(_rel(e.design, p.parent, is_design=True),
                  None if e.policy is None else _rel(e.policy, p.parent))
        for e in config.initial_pool))


def _rel(ref: str, folder: Path, is_design: bool = False) -> str:
    from studio.design import PRESETS

    if (is_design and ref in PRESETS) or Path(ref).is_absolute():
        return ref
    return str((folder / ref).resolve())


def save_config(config: SearchConfig, path: str | os.PathLike[str]) -> Path:
    """Write a config file atomically."""
    from studio.atomic import write_bytes_atomic

    return write_bytes_atomic(Path(path),
                              (json.dumps(config.to_json(), indent=2) + "\n").encode())

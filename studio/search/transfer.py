"""Policy transfer by robot interpolation (the paper's stepping stones, REvolveR-style).

From a source design and its policy to a target design: stones every `xi` of normalized
distance along the straight segment (the last stone is the target itself); at each stone the
policy of the previous stone is evaluated first and fine-tuned only when it scores below the
threshold `q` (Meta-Evolve / REvolveR's "skip when it already passes"). Stop rules:

- the chain reaches the target (every stone recorded);
- `max_failed` consecutive stones stay below `q` even after fine-tuning: the target region
  is judged bad and the chain is abandoned (its records are kept: they still say something);
- `should_stop()` turns true (SIGTERM, a UI stop): the current stone finishes first.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from studio.atomic import copy_file_atomic
from studio.design import SEARCH_NAMES, HandDesign
from studio.errors import SearchError
from studio.progress import Progress, ProgressFn
from studio.search.checks import check_int, check_number
from studio.search.race import race
from studio.task.auc import passes_q

__all__ = ["MAX_EVAL_GOALS", "TUNE_ROWS", "StoneRecord", "TransferConfig", "inherit_gate",
           "stepping_stones", "transfer"]

TUNE_ROWS = ("all", "gate")
"""Row allocations of a stone's fine-tuning (`TransferConfig.tune_rows`)."""
MAX_EVAL_GOALS = 1024
"""Largest `eval_goals` (a screen is never finer than the largest confirmation)."""


@dataclass(frozen=True)
class TransferConfig:
    """Interpolation, threshold and budgets of one transfer."""

    xi: float = 0.1
    """Stone spacing in the normalized design space (each parameter scaled by its range)."""
    q: float = 20.0
    """Pool threshold [%]: a stone passes, and joins the pool, when `passes_q(M, q)` (M >= q)."""
    q_frac: float | None = None
    """The threshold relative to the chain's source instead: a stone passes when its M is at
    least `q_frac` x the M of the source design with its policy, scored at the same goals and
    seed (paired: the same episodes), or the `source_auc` given to `transfer`; None: the
    absolute `q`. Replaces `q` when set. (A search gives each chain its q, from the source's
    confirmed M where it has one: docs/search.md#the-chains-threshold.)"""
    tune_margin: float | None = None
    """Fine-tune a stone only when its M is below q by at most this many points [%]; one
    further below fails at once (a stone's fine-tuning moves M by a point or so, and it costs
    minutes); None: fine-tune every stone below q."""
    tune_rows: str = "all"
    """Where a stone's fine-tuning puts its env rows: `all` (the stone budget's rows on every
    instance) or `gate` (for a gated policy, on the instances its gate has the correction on,
    `studio.learn.rows.gate_rows`; a gate with nothing on is not fine-tuned at all, since
    no instance could change)."""
    epsilon: float = 1e-6
    """Distance at which a stone counts as the target (normalized, below xi)."""
    stone_budget: str = "stone"
    """Fine-tuning budget of a stone (`studio.learn.budgets.BUDGETS`)."""
    eval_goals: int = 4
    """Goals per instance and force level in a stone's evaluation."""
    max_failed: int = 2
    """Consecutive stones below q after fine-tuning that abandon the chain."""
    seed: int = 0
    """Seed of evaluations and fine-tuning (stone k fine-tunes with seed + index_offset + k)."""
    index_offset: int = 0
    """Stones of this chain done before (a resumed chain): keeps the fine-tuning seeds of a
    resumed chain equal to those of an uninterrupted one."""
    race_goals: int | None = None
    """Race each stone (`studio.search.race`) against the reference given to `transfer`: after
    its `eval_goals` screen (and any fine-tuning) it is scored on in batches of `eval_goals`
    to `race_goals` goals, dropped (failed, not pooled) as soon as its paired bound is below
    the reference; None: no race, a stone is scored at `eval_goals` only."""
    race_z: float = 2.0
    """The race's drop bound in paired SE."""

    def threshold(self, source_auc: float | None) -> float:
        """The q a chain's stones must reach [%]: `q`, or `q_frac` x `source_auc` (the M of
        the chain's source, needed then)."""
        if self.q_frac is None:
            return float(self.q)
        if source_auc is None or not math.isfinite(source_auc):
            raise SearchError("q_frac needs the M of the chain's source design; it has none "
                              "(score the source first, or give an absolute q)")
        return float(self.q_frac) * float(source_auc)

    def __post_init__(self) -> None:
        from studio.learn.budgets import BUDGETS

        diagonal = math.sqrt(len(SEARCH_NAMES))  # the normalized space's diagonal
        check_number("xi", self.xi, f"a normalized distance in (0, {diagonal:.3g}]", 0.0,
                     diagonal, low_open=True)
        check_number("q", self.q, "a finite AUC threshold [%]", -math.inf, math.inf)
        if self.tune_margin is not None:
            check_number("tune_margin", self.tune_margin, "points of M in [0, 100], or null "
                         "to fine-tune every stone below q", 0.0, 100.0)
        if self.q_frac is not None:
            check_number("q_frac", self.q_frac, "a fraction of the source's M in (0, 2], or "
                         "null for the absolute q", 0.0, 2.0, low_open=True)
        if self.tune_rows not in TUNE_ROWS:
            raise SearchError(f"tune_rows = {self.tune_rows!r}; allowed: {', '.join(TUNE_ROWS)}")
        check_number("epsilon", self.epsilon, "a normalized distance in (0, xi)", 0.0, self.xi,
                     low_open=True, high_open=True)
        if self.stone_budget not in BUDGETS:
            raise SearchError(f"stone_budget = {self.stone_budget!r} is unknown; allowed: "
                              f"{', '.join(BUDGETS)}")
        check_int("eval_goals", self.eval_goals, 1, MAX_EVAL_GOALS)
        check_int("max_failed", self.max_failed, 1)
        check_int("seed", self.seed, 0)
        check_int("index_offset", self.index_offset, 0)
        if self.race_goals is not None:
            check_int("race_goals", self.race_goals, self.eval_goals, MAX_EVAL_GOALS,
                      f"at least eval_goals ({self.eval_goals}): a race goes on from the screen")
        check_number("race_z", self.race_z, "a bound in paired SE in [0, 10]", 0.0, 10.0)


@dataclass(frozen=True)
class StoneRecord:
    """What happened at one stone."""

    index: int
    """Stone number along the chain, 1 = first step from the source."""
    parameters: dict[str, Any]
    """The stone's design parameters."""
    distance_to_target: float
    """Normalized distance left to the target."""
    auc: float
    """M of the stone's final policy [%]."""
    success_at_zero: float
    """S(0) of the stone's final policy."""
    fine_tuned: bool
    """Whether the inherited policy was fine-tuned (False: it already passed q)."""
    passed: bool
    """`passes_q(auc, q)`."""
    env_steps: int
    """Training steps spent at this stone."""
    wall_s: float
    """Wall time of the stone (evaluations included) [s]."""
    policy: str
    """Policy file of the stone."""
    per_object: dict[str, float] = field(default_factory=dict)
    """M of each object under the stone's final policy [%]."""
    curve: list[dict[str, float]] = field(default_factory=list)
    """S(F) of the stone's final policy: [{"force", "success"}]."""
    auc_se: float | None = None
    """Standard error of `auc` over goals [%] (None at one goal)."""
    q: float | None = None
    """The threshold the stone had to reach [%] (`TransferConfig.threshold`)."""
    zero_shot_auc: float | None = None
    """M of the inherited policy on the stone before any fine-tuning [%] (= `auc` when it
    was not fine-tuned)."""
    tuned_auc: float | None = None
    """M of the fine-tuned policy [%] (None: no fine-tuning ran). The stone keeps it only if
    it scores at least the inherited policy on the same episodes; else `fine_tuned` is False
    and the stone plays the inherited policy, its steps still counted in `env_steps`."""
    goals: int = 0
    """Goals per instance and force level of `auc` (the screen's, or a race's)."""
    seed: int = 0
    """Episode seed of `auc`."""
    per_goal: list[float] = field(default_factory=list)
    """M of each goal index of `auc` [%] (pairs with any design scored at the seed)."""
    race: dict[str, Any] | None = None
    """How its race ended (`studio.search.race.RaceResult.to_json`); None: not raced. A
    dropped stone has `passed` False."""


def stepping_stones(source: np.ndarray, target: np.ndarray, xi: float,
                    eps: float = 1e-6, *, tip_changes: bool = False) -> list[np.ndarray]:
    """Normalized stones from `source` (excluded) to `target` (included), `xi` apart.

    Algorithm 1's `theta += xi * (new - theta) / |new - theta|` while `|theta - new| > eps`,
    with the last step shortened so that the last stone is the target itself. With
    `tip_changes` (the target's fingertip is not the source's) a target at the source's
    parameters is still another hand: it is the one stone.
    """
    theta, new = np.asarray(source, dtype=float).copy(), np.asarray(target, dtype=float)
    out = []
    while (dist := float(np.linalg.norm(new - theta))) > eps:
        step = min(xi, dist)
        theta = theta + step * (new - theta) / dist
        if step == dist:
            theta = new.copy()
        out.append(theta.copy())
    if not out and tip_changes:
        out.append(np.asarray(target, dtype=float).copy())
    return out


def transfer(source: HandDesign, source_policy: str | Path, target: HandDesign,
             out_dir: str | Path, config: TransferConfig | None = None, *,
             source_auc: float | None = None, progress_fn: ProgressFn | None = None,
             should_stop: Callable[[], bool] | None = None,
             race_against: Sequence[float] | None = None,
             race_ref: int | None = None) -> list[StoneRecord]:
    """Transfer `source_policy` from `source` to `target`; one record per stone visited.

    With `config.q_frac`, `source_auc` is the source's M at the config's goals and seed;
    None: the source is scored first (one more evaluation). With `config.race_goals` and
    `race_against` (the reference's per-goal M at the config's seed, `race_ref` its
    designs.id) every stone is raced against it; without `race_against` it is not."""
    from studio.policies.checkpoint import load_policy
    from studio.policies.place import task_for
    from studio.task.metric import evaluate

    config = config or TransferConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    policy = Path(source_policy)
    records: list[StoneRecord] = []
    failed = 0
    if config.q_frac is not None and source_auc is None:
        source_task = task_for(source)
        source_auc = float(evaluate(source_task, load_policy(policy, source_task),
                                    goals=config.eval_goals, seed=config.seed).auc)
    q = config.threshold(source_auc)
    stones = stepping_stones(source.normalized(), target.normalized(), config.xi, config.epsilon,
                             tip_changes=source.fingertip != target.fingertip)
    for k, unit in enumerate(stones, start=1):
        rec = _stone(k, unit, target, policy, out, config, q, should_stop, race_against,
                     race_ref)
        policy = Path(rec.policy)
        failed = 0 if rec.passed else failed + 1
        records.append(rec)
        if progress_fn is not None:
            progress_fn(Progress(k, len(stones), "stones",
                                 {"transfer/auc": rec.auc, "transfer/success_at_zero":
                                  rec.success_at_zero, "transfer/env_steps": rec.env_steps},
                                 f"stone {k}/{len(stones)}: M {rec.auc:.1f} %", result=rec))
        if failed >= config.max_failed or (should_stop is not None and should_stop()):
            break
    return records


def _stone(k: int, unit: np.ndarray, target: HandDesign, policy: Path, out: Path,
           config: TransferConfig, q: float, should_stop: Callable[[], bool] | None,
           race_against: Sequence[float] | None, race_ref: int | None) -> StoneRecord:
    """Stone `k` at `unit` (normalized) from the previous stone's `policy`: scored, fine-tuned
    below q (kept only if no worse), raced when asked; its policy file written whole."""
    from studio.learn.trainer import train_design
    from studio.policies.checkpoint import load_policy
    from studio.policies.place import task_for
    from studio.task.metric import evaluate

    t0 = time.perf_counter()
    design = HandDesign.from_normalized(unit, fingertip=target.fingertip, name=f"stone{k}")
    task = task_for(design)

    def score(path: Path, goals: int = config.eval_goals, offset: int = 0) -> Any:
        return evaluate(task, load_policy(path, task), goals=goals, seed=config.seed,
                        goal_offset=offset)

    ev, steps, tuned, tuned_auc = score(policy), 0, False, None
    zero_shot = float(ev.auc)
    stone_policy = out / f"stone_{k:02d}.pt"
    within = config.tune_margin is None or q - ev.auc <= config.tune_margin
    on = gate_on(policy) if config.tune_rows == "gate" else None  # one read a stone
    gated = on is not None
    if gated and not on:
        within = False  # the gate has nothing on: no fine-tuning can change the play
    if not passes_q(ev.auc, q) and within:
        result = train_design(design, stone_policy, config.stone_budget, init=policy,
                              seed=config.seed + config.index_offset + k,
                              should_stop=should_stop, gate_focus=gated)
        steps = result.steps
        inherit_gate(policy, stone_policy)
        tuned_ev = score(stone_policy)
        tuned_auc = float(tuned_ev.auc)
        # Kept only if it does at least as well on the same episodes: a fine-tuning that
        # made the policy worse is undone, not passed down the chain.
        if tuned_ev.auc >= ev.auc:
            ev, tuned = tuned_ev, True
        else:
            copy_file_atomic(policy, stone_policy)
    else:
        copy_file_atomic(policy, stone_policy)  # whole or not at all
    raced = None
    if config.race_goals is not None and race_against is not None:
        def batch(offset: int, n: int) -> Any:
            return score(stone_policy, goals=n, offset=offset)

        ev, ended = race(ev, batch, race_against, batch=config.eval_goals,
                         goals=config.race_goals, z=config.race_z, against_id=race_ref)
        raced = ended.to_json()
    passed = passes_q(ev.auc, q) and not (raced is not None and raced["dropped"])
    doc = ev.to_json()
    return StoneRecord(k, design.parameters(), float(np.linalg.norm(target.normalized() - unit)),
                       float(ev.auc), float(ev.success_at_zero), tuned, passed, int(steps),
                       time.perf_counter() - t0, str(stone_policy),
                       dict(ev.per_object), doc["curve"], doc["auc_se"], q, zero_shot,
                       tuned_auc, int(ev.goals), int(ev.seed),
                       [float(v) for v in ev.per_goal], raced)


def gate_on(policy: Path) -> list[str] | None:
    """The instances a gated policy's gate has the correction on (None: no gate)."""
    from studio.policies.checkpoint import gate_on as record_on
    from studio.policies.checkpoint import load_checkpoint

    return record_on(load_checkpoint(policy)[1].get("gate"), str(policy))


def inherit_gate(parent: Path, child: Path) -> None:
    """Give a stone fine-tuned from a gated `parent` its parent's gate, marked inherited.

    The parent's gate refused its correction on the instances where validation episodes
    showed it losing to the script; a few hundred thousand steps of fine-tuning from it do not
    re-validate that, so the child plays its script there too. Re-gating each stone would be
    the exact rule, at 3 minutes a stone (docs/policies.md#the-gate)."""
    from studio.learn.gate import gate_policy
    from studio.policies.checkpoint import load_checkpoint
    from studio.policies.experts import portable_ref

    gate = load_checkpoint(parent)[1].get("gate")
    if gate is not None:
        gate_policy(child, {**gate, "inherited_from": portable_ref(parent, child.parent)})


def records_json(records: list[StoneRecord]) -> list[dict[str, Any]]:
    return [asdict(r) for r in records]

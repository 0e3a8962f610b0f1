"""Work a search sends to an executor: score a seed, confirm (or validate) a design's score,
or run one candidate's transfer chain.

A task is a frozen, picklable dataclass; `run_task` runs it in a worker (a local process, the
run process itself, or a Ray task) and reports `SeedScored`, `Confirmed` and `StoneDone`
messages (`studio.search.messages`) through `emit`.

Workers never touch the run store: the run process commits every message (algorithm.py).
A stone whose fine-tuning was cut short by `should_stop` is not reported, nor is a
confirmation cut short: the resumed run does it again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studio.errors import StudioError
from studio.search.messages import Confirmed, Message, SeedScored, StoneDone

__all__ = ["ChainTask", "ConfirmTask", "Emit", "EvaluationCut", "SeedTask", "Task", "run_task"]

Emit = Callable[[Message], None]


@dataclass(frozen=True)
class SeedTask:
    """Score one initial-pool design with its expert."""

    design_id: int
    """designs.id of the seed."""
    design: dict[str, Any]
    """The design JSON."""
    policy: str
    """Its expert policy file (absolute)."""
    policy_sha256: str
    """Hash the file must have (checked before loading)."""
    eval_goals: int
    """Goals per instance and force level."""
    seed: int
    """Evaluation seed."""

    @property
    def key(self) -> str:
        return f"seed:{self.design_id}"


@dataclass(frozen=True)
class ConfirmTask:
    """Re-score one pool design at the reporting goal count with the run's seed (its
    confirmation), or with `held_out` on the run's held-out seed (its validation)."""

    design_id: int
    """designs.id."""
    design: dict[str, Any]
    """The design JSON."""
    policy: str
    """Its policy file (absolute)."""
    policy_sha256: str
    """Hash the file must have (checked before loading)."""
    goals: int
    """Goals per instance and force level (SearchConfig.confirm_goals)."""
    seed: int
    """Episode seed, the same for every design of the run (paired scores)."""
    held_out: bool = False
    """A validation: `seed` is the run's held-out one (`SearchConfig.validation_seed`)."""

    @property
    def key(self) -> str:
        return f"{'validate' if self.held_out else 'confirm'}:{self.design_id}"


@dataclass(frozen=True)
class ChainTask:
    """Transfer a policy from `start` to the candidate `target` through stepping stones."""

    candidate_id: int
    """candidates.id."""
    start: dict[str, Any]
    """Design JSON the chain starts from: the source, or the last recorded stone."""
    start_policy: str
    """That design's policy file (absolute)."""
    start_sha256: str
    """Hash the start policy must have (checked before loading)."""
    target: dict[str, Any]
    """The candidate's design JSON."""
    offset: int
    """Stones already recorded for the candidate (0 for a new chain)."""
    out_dir: str
    """Folder for this chain segment's stone policies (absolute)."""
    transfer: dict[str, Any]
    """TransferConfig fields (`dataclasses.asdict`)."""
    race_against: tuple[float, ...] | None = None
    """Per-goal M of the design its stones race against (`studio.search.race`), at the
    run's seed; None: not raced."""
    race_ref: int | None = None
    """designs.id of that design."""

    @property
    def key(self) -> str:
        return f"chain:{self.candidate_id}"


Task = SeedTask | ConfirmTask | ChainTask


class EvaluationCut(StudioError):
    """An evaluation stopped by `should_stop` before its end (nothing is reported)."""


def run_task(task: Task, emit: Emit, should_stop: Callable[[], bool]) -> None:
    """Run a task, reporting its results through `emit` as they come."""
    if isinstance(task, SeedTask):
        _check(task.policy, task.policy_sha256)
        ev = _evaluate(task.design, task.policy, task.eval_goals, task.seed)
        emit(SeedScored(task.design_id, **_scores(ev)))
        return
    if isinstance(task, ConfirmTask):
        _check(task.policy, task.policy_sha256)
        try:
            ev = _evaluate(task.design, task.policy, task.goals, task.seed, should_stop)
        except EvaluationCut:
            return  # the run is stopping: the resumed run confirms the design again
        emit(Confirmed(task.design_id, goals=int(ev.goals), seed=int(ev.seed),
                       per_goal=[float(v) for v in ev.per_goal], held_out=task.held_out,
                       **_scores(ev)))
        return
    _run_chain(task, emit, should_stop)


def _run_chain(task: ChainTask, emit: Emit, should_stop: Callable[[], bool]) -> None:
    from studio.design import HandDesign
    from studio.learn.budgets import BUDGETS
    from studio.progress import Progress
    from studio.search.store import sha256_file
    from studio.search.transfer import StoneRecord, TransferConfig, transfer

    _check(task.start_policy, task.start_sha256)
    config = TransferConfig(**task.transfer)
    total = BUDGETS[config.stone_budget].total_steps

    def on_stone(p: Progress) -> None:
        rec: StoneRecord = p.result
        if 0 < rec.env_steps < total:
            return  # fine-tuning stopped early: not a finished stone
        design = HandDesign.from_parameters(rec.parameters, name=f"c{task.candidate_id}")
        emit(StoneDone(task.candidate_id, task.offset + rec.index, task.offset, rec,
                       design.normalized().tolist(), sha256_file(rec.policy)))

    transfer(HandDesign.from_json(task.start), task.start_policy,
             HandDesign.from_json(task.target), Path(task.out_dir), config,
             progress_fn=on_stone, should_stop=should_stop, race_against=task.race_against,
             race_ref=task.race_ref)


def _check(policy: str, sha: str) -> None:
    from studio.search.store import verify_policy_file

    verify_policy_file(policy, sha, hint="it cannot be a transfer source")


def _evaluate(design: dict[str, Any], policy: str, goals: int, seed: int,
              should_stop: Callable[[], bool] | None = None) -> Any:
    """The design's Evaluation; `should_stop` (polled every control step) cuts it short
    with EvaluationCut."""
    from studio.design import HandDesign
    from studio.policies.checkpoint import load_policy
    from studio.policies.place import task_for
    from studio.progress import Progress
    from studio.task.metric import evaluate

    def poll(_: Progress) -> None:
        if should_stop is not None and should_stop():
            raise EvaluationCut("evaluation stopped on request")

    task = task_for(HandDesign.from_json(design))
    return evaluate(task, load_policy(policy, task), goals=goals, seed=seed,
                    progress_fn=None if should_stop is None else poll)


def _scores(ev: Any) -> dict[str, Any]:
    doc = ev.to_json()
    return {"auc": float(ev.auc), "auc_se": doc["auc_se"],
            "success_at_zero": float(ev.success_at_zero), "per_object": doc["per_object"],
            "curve": doc["curve"], "wall_s": float(ev.wall_s)}

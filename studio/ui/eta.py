"""The time left of an evaluation, from the rate of the work actually simulated.

The metric's progress counts episodes whose outcome is known, and the force sweep fills most
of them in at once (a goal held at both ends of the force range is known at every level), so
that count jumps, and a rate read from it promised far less time than was left. The work is
control steps (`studio.task.sweep`): per batch of units, the steps every level shares before
the force's onset (one row a unit), a round at the lowest and the highest force (two rows a
unit), then at most ceil(log2(K - 1)) bisection rounds of K levels (at most one row a unit),
each round at most the rest of an episode. The steps simulated so far, weighted by those
rows, against that plan are the work done; a round whose rows all settle early only makes
the evaluation end sooner than said. docs/studio.md gives the error on recorded runs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["ESTIMATE_AFTER", "CountedPolicy", "Eta", "Plan", "plan"]

ESTIMATE_AFTER = 0.05
"""Fraction of the planned work done before a time left is said ("estimating" until then)."""


@dataclass(frozen=True)
class Plan:
    """The control steps of an evaluation's force sweep and the rows of each, in units of
    a batch's unit count."""

    shared: int
    """Steps every level shares before the force's onset, a batch (0: a policy that cannot
    branch runs every row from the start)."""
    left: int
    """Steps of a round: the rest of an episode."""
    bisections: int
    """Bisection rounds at most: ceil(log2(K - 1)) for K force levels."""
    batches: int = 1
    """Batches of units the sweep runs one after another."""

    @property
    def per_batch(self) -> int:
        """Control steps of a batch (at most)."""
        return self.shared + (1 + self.bisections) * self.left

    @property
    def steps(self) -> int:
        """Control steps in all (at most)."""
        return self.batches * self.per_batch

    @property
    def total(self) -> float:
        """Row-weighted work in all: per batch, shared steps x 1, the end-level round x 2,
        each bisection round x 1."""
        return self.batches * (self.shared + (2 + self.bisections) * self.left)

    def work(self, steps: int) -> float:
        """Row-weighted work of the first `steps` control steps."""
        whole, i = divmod(max(0, min(int(steps), self.steps)), max(self.per_batch, 1))
        part = (min(i, self.shared) + 2.0 * min(max(i - self.shared, 0), self.left)
                + max(i - self.shared - self.left, 0))
        return whole * self.total / self.batches + part


def plan(task: Any, policy: Any, goals: int, instances: int | None = None,
         max_batch: int = 4096) -> Plan:
    """The `Plan` of `studio.task.metric.evaluate(task, policy, goals=goals)` (`instances`:
    how many of the task's are evaluated, default all; `max_batch`: its rows a batch)."""
    from studio.task.protocol import can_branch

    cfg = task.config
    k = int(cfg.force_levels)
    units = (len(task.scene.names) if instances is None else instances) * int(goals)
    shared = int(cfg.force_free_steps) if k > 1 and can_branch(policy) else 0
    return Plan(shared=shared, left=int(cfg.episode_steps) - shared,
                bisections=math.ceil(math.log2(k - 1)) if k > 2 else 0,
                batches=math.ceil(units / max(1, max_batch // 2)))


class CountedPolicy:
    """`policy` with its `act` calls (control steps) counted; everything else is its own."""

    def __init__(self, policy: Any) -> None:
        self._policy = policy
        self.steps = 0

    def act(self, obs: Any) -> Any:
        self.steps += 1
        return self._policy.act(obs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._policy, name)


class Eta:
    """Progress and time left of a `Plan`, at the rate of work measured since it began."""

    def __init__(self, plan: Plan, clock: Callable[[], float] = time.monotonic) -> None:
        self.plan = plan
        self._clock = clock
        self._t0 = clock()

    def fraction(self, steps: int) -> float:
        """Planned work done after `steps` control steps, in [0, 0.99] (never 100 % before
        the evaluation's result)."""
        return min(self.plan.work(steps) / max(self.plan.total, 1e-9), 0.99)

    def left_s(self, steps: int) -> float | None:
        """The time left [s] at the rate so far (None while less than `ESTIMATE_AFTER` of
        the work is done)."""
        elapsed = self._clock() - self._t0
        fraction = self.fraction(steps)
        if fraction < ESTIMATE_AFTER or elapsed <= 0.0:
            return None
        return elapsed * (1.0 - fraction) / fraction

    def text(self, steps: int) -> str:
        """`estimating the time left`, then `40 %, about 25 s left` (`about 3 min` from 90 s
        on; never `0 s`)."""
        left = self.left_s(steps)
        if left is None:
            return "estimating the time left"
        when = (f"about {left / 60.0:.0f} min" if left >= 90.0
                else f"about {max(5.0 * round(left / 5.0), 5.0):.0f} s")
        return f"{100.0 * self.fraction(steps):.0f} %, {when} left"

"""ForceSweep: an evaluation's episodes, run level by level where the outcome is in doubt.

An evaluation scores every (instance, goal) unit at every force level of the grid. The
episodes of a unit share everything but the force's magnitude (start, goal, direction), and
in 99-99.7 % of units the outcome falls monotonically with the magnitude (measured,
docs/task-and-metric.md). So by default the sweep runs the end levels first and fills in the
levels between by bisection:

- success at 0 N and at Fmax: success at every level; failure at both: failure at every
  level;
- success at 0 N, failure at Fmax: bisect for the last level that holds (about log2(K - 1)
  more episodes), success below it, failure above;
- failure at 0 N, success at Fmax: not monotone; every level runs (counted in
  `non_monotone`).

`exact` runs every level of every unit and counts the units whose outcome rises anywhere.
Either way a unit runs the part of its episodes that every level shares (the force-free
prefix) once, with a policy that can branch, and then goes on from that state at each level
it needs (`TaskEnv.continue_from`), each round from the policy's memory after the prefix
(`studio.task.protocol.snapshot`, `recall`). At level grasp the rules
of the metric settle a row before its end (`TaskEnv.settled`: not lifted at the hold time,
or left the hand), and settled rows are dropped from the batch as they come.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from studio.progress import Progress, ProgressFn
from studio.task.env import Task, TaskEnv
from studio.task.protocol import Policy, can_branch, recall, snapshot

__all__ = ["CHECK_EVERY", "ForceSweep", "episode_key"]

CHECK_EVERY = 5
"""Control steps between looks for settled rows (each look that finds some rebuilds the
batch without them)."""


def episode_key(onehot: Any, goal: Any) -> Any:
    """The episode key of an evaluation's row: one-hot instance index and goal index (shared
    by every force level, so the forces of a goal play the same start, goal and pose)."""
    return onehot * 1_000_003 + goal


class ForceSweep:
    """The outcomes of units (instance, goal) at every level of a force grid (module doc)."""

    def __init__(self, task: Task, policy: Policy, grid: np.ndarray, *, seed: int = 0,
                 nthread: int | None = None, max_batch: int = 4096, exact: bool = False,
                 progress_fn: ProgressFn | None = None) -> None:
        self.task, self.policy, self.grid = task, policy, np.asarray(grid, dtype=float)
        self.seed, self.nthread, self.exact = int(seed), nthread, bool(exact)
        self.max_batch = max(1, int(max_batch))
        self.progress_fn = progress_fn
        cfg = task.config
        self._branch = can_branch(policy)
        self.shared = cfg.force_free_steps if self.grid.size > 1 and self._branch else 0
        """Control steps every level shares, run once per unit (0: every row from the start)."""
        self.simulated = 0
        """Episodes simulated (rows started, the shared prefix not counted)."""
        self.steps = 0
        """Control steps simulated, summed over rows."""
        self.non_monotone = 0
        """Units whose outcome was seen to rise with the force."""
        self.diverged = 0
        """Rows whose physics raised a MuJoCo warning (they fail)."""
        self._known = 0
        self._total = 0

    def run(self, instance: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Outcomes (bool) [U, K] of units `instance` [U] (scene indices) x `goal` [U]."""
        instance, goal = np.asarray(instance, dtype=int), np.asarray(goal, dtype=int)
        k = self.grid.size
        out = np.zeros((instance.size, k), dtype=bool)
        self._total, self._known = instance.size * k, 0
        keys = episode_key(self.task.onehot_index[instance], goal)
        per = max(1, self.max_batch // (k if self.exact else 2))
        for lo in range(0, instance.size, per):
            hi = min(lo + per, instance.size)
            out[lo:hi] = self._chunk(instance[lo:hi], keys[lo:hi])
        return out

    # ---- one batch of units ----------------------------------------------------------------
    def _chunk(self, inst: np.ndarray, keys: np.ndarray) -> np.ndarray:
        n, k = inst.size, self.grid.size
        succ = np.zeros((n, k), dtype=bool)
        known = np.zeros((n, k), dtype=bool)
        pre: TaskEnv | None = None
        memory: object = None
        units = np.arange(n)
        try:
            if self.shared:
                pre = TaskEnv(self.task, inst, 0.0, seed=self.seed, keys=keys,
                              nthread=self.nthread, auto_reset=False)
                obs = pre.observe()
                for _ in range(self.shared):
                    obs = pre.step(self.policy.act(obs)).obs
                    if self.progress_fn is not None:  # a heartbeat: nothing is known yet
                        self.progress_fn(Progress(self._known, self._total, "episodes"))
                self.steps += n * self.shared
                memory = snapshot(self.policy)  # one row per unit
                gone = pre.settled  # level grasp: not lifted at the force's onset
                self.diverged += int(pre.diverged[gone].sum())
                known[gone] = True
                self._note(int(gone.sum()) * k)
                units = np.flatnonzero(~gone)
            first = np.arange(k) if self.exact else np.array(sorted({0, k - 1}))
            cu, cl = np.repeat(units, first.size), np.tile(first, units.size)
            lo = np.zeros(n, dtype=int)
            hi = np.full(n, k - 1)
            while cu.size:
                ok = self._round(pre, memory, inst, keys, cu, cl)
                succ[cu, cl], known[cu, cl] = ok, True
                self._note(cu.size)
                cu, cl = self._next(succ, known, cu, cl, lo, hi)
        finally:
            if pre is not None:
                pre.close()
        return succ

    def _next(self, succ: np.ndarray, known: np.ndarray, cu: np.ndarray, cl: np.ndarray,
              lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fill in what a round settled; the cells (unit, level) of the next round."""
        k = self.grid.size
        nu: list[int] = []
        nl: list[int] = []
        for u in np.unique(cu).tolist():
            row, seen = succ[u], known[u]
            if seen.all():
                if np.any(np.diff(row.astype(int)) > 0):
                    self.non_monotone += 1
                continue
            if seen[0] and seen[k - 1] and not row[0] and row[k - 1] and seen.sum() == 2:
                miss = np.flatnonzero(~seen)  # not monotone: every level runs
                nu += [u] * miss.size
                nl += miss.tolist()
                continue
            # Bisection: row[lo] holds, row[hi] fails; the levels run so far narrow it.
            for lvl in np.flatnonzero(seen & (np.arange(k) > lo[u]) & (np.arange(k) < hi[u])):
                if row[lvl]:
                    lo[u] = lvl
                else:
                    hi[u] = lvl
            if not row[0]:  # failure at 0 N (and at Fmax): failure at every level
                self._fill(succ, known, u, np.arange(k), False)
            elif row[k - 1]:  # success at both ends: success at every level
                self._fill(succ, known, u, np.arange(k), True)
            elif hi[u] - lo[u] > 1:
                nu.append(u)
                nl.append((int(lo[u]) + int(hi[u])) // 2)
            else:
                self._fill(succ, known, u, np.arange(lo[u] + 1), True)
                self._fill(succ, known, u, np.arange(hi[u], k), False)
        return np.array(nu, dtype=int), np.array(nl, dtype=int)

    def _fill(self, succ: np.ndarray, known: np.ndarray, u: int, levels: np.ndarray,
              value: bool) -> None:
        new = levels[~known[u, levels]]
        succ[u, new], known[u, new] = value, True
        self._note(new.size)

    def _round(self, pre: TaskEnv | None, memory: object, inst: np.ndarray,
               keys: np.ndarray, cu: np.ndarray, cl: np.ndarray) -> np.ndarray:
        """Run cells (unit `cu`, level `cl`) to their end or until settled, from the prefix
        `pre` (rows: units) and the policy's `memory` after it; returns their outcomes."""
        task, policy, cfg = self.task, self.policy, self.task.config
        env = TaskEnv(task, inst[cu], self.grid[cl], seed=self.seed, keys=keys[cu],
                      nthread=self.nthread, auto_reset=False)
        ok = np.zeros(cu.size, dtype=bool)
        alive = np.arange(cu.size)  # env row -> cell
        self.simulated += cu.size
        try:
            if pre is not None:
                obs = env.continue_from(pre, cu)
                recall(policy, memory)
                policy.branch(cu)  # type: ignore[attr-defined]
                left = cfg.episode_steps - self.shared
            else:
                obs = env.observe()
                left = cfg.episode_steps
            base = self._known
            out = None
            for step in range(1, left + 1):
                out = env.step(policy.act(obs))
                obs = out.obs
                self.steps += env.size
                if self.progress_fn is not None:
                    self.progress_fn(Progress(base + (cu.size * step) // left, self._total,
                                              "episodes"))
                if step == left or step % CHECK_EVERY or not self._branch:
                    continue
                done = env.settled
                if not done.any():
                    continue
                self.diverged += int(env.diverged[done].sum())
                keep = np.flatnonzero(~done)
                alive = alive[keep]
                if keep.size == 0:
                    out = None
                    break
                smaller = env.take(keep)
                env.close()
                env = smaller
                policy.branch(keep)  # type: ignore[attr-defined]
                obs = env.observe()
            if out is not None:
                ok[alive] = out.success
                self.diverged += int(env.diverged.sum())
        finally:
            env.close()
        return ok

    def _note(self, cells: int) -> None:
        """Count `cells` outcomes as known and report progress."""
        self._known += int(cells)
        if self.progress_fn is not None and cells:
            self.progress_fn(Progress(self._known, self._total, "episodes"))

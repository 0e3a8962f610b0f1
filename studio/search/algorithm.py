"""Algorithm 1 (design and policy co-optimization) as a resumable loop over a run store.

```
D_e = initial designs with expert policies                      # pool.create_run
for i in 1..N:
    a, b ~ D_e;  new = clamp(crossover(a, b) + U(-theta_M, theta_M))
    s = nearest(D_e, new);  transfer(s, pi_s, new) through stones xi apart
    every stone with M >= q joins D_e                            # bad ones are kept, not pooled
```

The run process is the only writer: it samples candidates, hands each candidate's chain to
an executor, and commits every message (seed scores, stones, chain ends) to the store as it
arrives. After each candidate is sampled, the generator state is stored with it, so a
resumed run samples the same next candidate. With one worker the loop is Algorithm 1
exactly; with several, candidate i+1 is sampled from the pool as it stands while earlier
chains still run (an asynchronous GA).

Confirmation (confirm.py): whenever the pool's top `confirm_top` by ranking score holds a
design without a confirmed score, a task re-scores it at `confirm_goals` (ahead of new
candidates); the run is complete only when its top K is confirmed. With an absolute q,
confirmations change no pool membership, so the GA samples what it would without them; with
`q_frac` a chain's q comes from its source's confirmed M where the source had one when the
candidate was sampled (`source_m`), so confirmations set the bar of later chains.

Validation (confirm.py): once every chain has ended and the top K is confirmed, the best
min(V, K) by confirmed M and every seed are re-scored once more on held-out episodes
(`validation_seed`): the confirmed M of the run's best is its best of K noisy scores, so it
overstates it; the validated one does not. A run with V > 0 is complete when they are.

Stopping (`should_stop`): no new candidate; running chains end at the next stone boundary
(a stone whose fine-tuning was cut is dropped and done again on resume), a running
confirmation is cut and done again on resume; the run is marked stopped. Resuming continues
each unfinished chain from its last recorded stone.
"""

from __future__ import annotations

import contextlib
import os
import socket
import sqlite3
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from studio.design import FINGERTIPS, Fingertip, HandDesign
from studio.errors import SearchError
from studio.geometry.interference import interference
from studio.progress import Progress, ProgressFn
from studio.search.chain import ChainTask, ConfirmTask, SeedTask, Task, run_task
from studio.search.config import SearchConfig, config_from_json
from studio.search.confirm import source_m, unconfirmed_top, unvalidated, validation_set
from studio.search.executors import Executor, WorkerFn, make_executor
from studio.search.lock import run_lock
from studio.search.messages import Confirmed, Message, SeedScored, StoneDone, TaskDone
from studio.search.operators import Proposal, nearest_source, propose
from studio.search.pool import check_metric_version, create_run, design_json
from studio.search.race import reference
from studio.search.repair import repair
from studio.search.snapshot import ENDED
from studio.search.store import RunStore, damaged_store_errors, verify_policy_file
from studio.search.transfer import stepping_stones
from studio.task.auc import passes_q

__all__ = ["run_search"]

_TIP_STREAM = 0x71B
"""Third word of the seed of a candidate's fingertip draws (`SearchRun._fingertip`)."""


def run_search(run_dir: str | Path, config: SearchConfig | None = None, *, resume: bool = False,
               progress_fn: ProgressFn | None = None,
               should_stop: Callable[[], bool] | None = None, executor: str | None = None,
               workers: int | None = None, address: str | None = None,
               worker_fn: WorkerFn = run_task) -> dict[str, Any]:
    """Run (or `resume`) the search in `run_dir`; returns the store's summary.

    Args:
      run_dir: the run folder (`run.sqlite`, `policies/`, `config.json`).
      config: the search config of a new run (default: the standard budget).
      resume: continue the run in `run_dir` with its stored config, pool and generator.
      progress_fn: called with a `Progress` in candidates after every committed result
        (metrics `search/designs_evaluated`, `search/pool_size`, `search/best_auc`: the
        best ranking score, confirmed M where there is one).
      should_stop: polled between results; True stops the run at a stone boundary.
      executor, workers, address: override the config's executor for this process only.
      worker_fn: what runs a task (tests pass a stand-in for the simulation).
    """
    folder = Path(run_dir)
    if resume:
        if config is not None:
            raise SearchError("a resumed run keeps its stored config; do not pass one")
        store = RunStore.open(folder)
        try:
            with damaged_store_errors(folder):  # a damaged store says so first
                problems = store.integrity_check(check_files=False)
            if problems:
                raise SearchError(f"run store {str(store.path)!r} is damaged and cannot be read "
                                  f"({problems[0]}); its run cannot be shown or continued")
            check_metric_version(store)
        except SearchError:
            store.close()
            raise
        config = config_from_json(store.meta("config"), f"{folder}/config")
    else:
        config = config or SearchConfig()
        store = create_run(folder, config)
    overrides: dict[str, Any] = {k: v for k, v in (("executor", executor), ("workers", workers),
                                   ("ray_address", address)) if v is not None}
    config = replace(config, **overrides)
    stop = should_stop or (lambda: False)
    with store, run_lock(folder):
        store.set_status("running", None, pid=os.getpid(), host=socket.gethostname())
        search = _Search(store, config, stop, progress_fn)
        try:
            search.run(make_executor(config.executor, config.workers, stop,
                                     address=config.ray_address, worker_fn=worker_fn))
        except BaseException as exc:
            from studio.atomic import is_disk_error

            if isinstance(exc, _DiskStop) or is_disk_error(exc):
                why = (f"{_disk_reason(exc, store)}; the run is stopped: free space, then "
                       f"`studio search --run-dir {folder} --resume` continues it (what the "
                       f"disk cut is done again)")
                with contextlib.suppress(sqlite3.Error, OSError):  # the disk may refuse this too
                    store.set_status("stopped", why)
                raise SearchError(why) from None
            reason = str(exc) or type(exc).__name__
            store.set_status("failed", reason)
            raise
        if search.stopping and not search.complete():
            store.set_status("stopped", "stopped on request; `studio search --resume` "
                                        "continues it")
        else:
            store.set_status("finished")
        return store.summary()


class _DiskStop(SearchError):
    """A task failed because the disk refused a write (`TaskDone.disk_error`): the run stops,
    its candidate stays running, and the resume does it again."""


def _disk_reason(exc: BaseException, store: RunStore) -> str:
    """The first half of the one line of a run stopped by the disk: what could not be
    written, and why."""
    from studio.errors import StudioError

    if isinstance(exc, sqlite3.Error):
        what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return f"run store {str(store.path)!r} cannot be written ({what})"
    if isinstance(exc, OSError) and not isinstance(exc, StudioError) and exc.strerror:
        return f"{exc.filename!r}: {exc.strerror}" if exc.filename else exc.strerror
    return str(exc) or type(exc).__name__


_DISK_WORDS = ("no space left", "disk quota exceeded", "disk is full", "input/output error",
               "read-only file system")
"""What the error of a candidate that failed for the disk says (runs of studio versions that
marked them failed; `_Search.run` reopens them)."""


class _Search:
    """The state of one run process: generator, tasks in flight, retries."""

    def __init__(self, store: RunStore, config: SearchConfig, should_stop: Callable[[], bool],
                 progress_fn: ProgressFn | None) -> None:
        self.store, self.config, self.should_stop = store, config, should_stop
        self.progress_fn, self.stopping = progress_fn, False
        self.rng = np.random.default_rng(config.seed)
        state = store.meta("rng_state")
        if state is not None:
            self.rng.bit_generator.state = state
        self.next_i = int(store.meta("next_candidate", 1))
        self.active: dict[str, Task] = {}
        self.pending: deque[Task] = deque()
        self.tries: dict[str, int] = {}
        self.theta = config.mutation_range()
        # the run's working time [s]: its earlier processes' (`RunStore.working_time`) plus
        # this process's so far
        self._active_before, self._started = store.working_time(), time.monotonic()
        self._active_saved = 0.0

    # ---- the loop ----------------------------------------------------------------------
    def run(self, executor: Executor) -> None:
        # when this process began and the working time then (`RunStore.working_time`)
        self.store.set_meta(sessions=[*(self.store.meta("sessions") or []),
                                      [time.time(), round(self._active_before, 1)]])
        designs = self.store.designs()
        if self.config.evaluate_seeds:
            for row in designs[(designs.kind == "seed") & designs.auc.isna()].itertuples():
                self.pending.append(SeedTask(int(row.id), design_json(row.parameters, row.name),
                                             self._abs(row.policy), row.policy_sha256,
                                             self.config.transfer.eval_goals, self.config.seed))
        cands = self.store.candidates()
        for row in cands[cands.status == "failed"].itertuples():
            if any(w in str(row.error or "").lower() for w in _DISK_WORDS):
                # failed for the disk by an older studio: not the candidate's fault
                self.store.reopen_candidate(int(row.id), "its failure was the disk's")
        cands = self.store.candidates()
        for cid in cands.loc[cands.status == "running", "id"]:
            self._continue(int(cid))
        try:
            while True:
                if not self.stopping and self.should_stop():
                    self.stopping = True
                    self.store.add_event("run", "stop requested: finishing the running stones")
                while not self.stopping and len(self.active) < executor.slots:
                    if not self.pending and (self._seeds_in_hand() or self._reference_in_hand()):
                        break  # no chain starts before its threshold or reference is known
                    task = self.pending.popleft() if self.pending else (
                        self._confirmation() or self._sample() or self._validation())
                    if task is None:
                        if self._sampled_all():
                            break
                        continue  # a candidate with nothing to do (it is its own source)
                    self.active[task.key] = task
                    executor.submit(task)
                if not self.active:
                    return
                executor.poll(self._sink, 0.5)
                self._save_active()
        finally:
            executor.close()
            self._save_active(force=True)

    def active_s(self) -> float:
        """The run's working time so far [s]: wall time its run processes have spent,
        every process of a resumed run added up, pauses between them left out."""
        return self._active_before + time.monotonic() - self._started

    def _save_active(self, force: bool = False) -> None:
        """Record `active_s` in the store's meta (every 10 s, or now with `force`), so a
        resumed run goes on from it and a killed one loses at most 10 s."""
        now = self.active_s()
        if force or now - self._active_saved >= 10.0:
            self.store.set_meta(active_s=round(now, 1))
            self._active_saved = now

    def _seeds_in_hand(self) -> bool:
        """Whether a seed is being scored while the threshold needs the sources' M
        (`q_frac`): a chain sampled now could start from a seed without its M."""
        return self.config.transfer.q_frac is not None and any(
            isinstance(t, SeedTask) for t in self.active.values())

    def _sampled_all(self) -> bool:
        """No candidate is sampled any more: N of them were, or the run's `wall_s` is spent
        (its working time, `active_s`: a resumed run's pause is not counted)."""
        if self.next_i > self.config.N:
            return True
        return self.config.wall_s is not None and self.active_s() >= self.config.wall_s

    def _reference_in_hand(self) -> bool:
        """Whether racing waits for its reference: no pool design is confirmed yet, and a
        seed's score or a confirmation that will give one is in hand."""
        if not self.config.race or self._race_reference() is not None:
            return False
        return any(isinstance(t, (SeedTask, ConfirmTask)) for t in self.active.values())

    def _race_reference(self) -> tuple[int, tuple[float, ...]] | None:
        return reference(self.store, self.config.confirm_top, self.config.confirm_goals,
                         self.config.seed)

    def complete(self) -> bool:
        """Every candidate sampled and ended, every seed scored (when asked for), the pool's
        top K confirmed, and its best min(V, K) and the seeds validated."""
        return self._chosen() and unvalidated(self.store, self.config.validated_top).empty

    def _chosen(self) -> bool:
        """Everything done but the validation: the run has chosen its best."""
        cands, designs = self.store.candidates(), self.store.designs()
        unscored = self.config.evaluate_seeds and bool(
            designs[designs.kind == "seed"].auc.isna().any())
        return self._sampled_all() and not (cands.status == "running").any() \
            and not unscored and unconfirmed_top(self.store, self.config.confirm_top).empty

    def _busy(self) -> set[str]:
        return set(self.active) | {t.key for t in self.pending}

    def _confirmation(self) -> ConfirmTask | None:
        """A task confirming the best design of the pool's top K that has no confirmed score
        and is not being confirmed already (None: the top K is confirmed or in hand)."""
        busy = self._busy()
        for _, row in unconfirmed_top(self.store, self.config.confirm_top).iterrows():
            if f"confirm:{int(row['id'])}" in busy:
                continue
            return self._rescore(row, self.config.seed, held_out=False)
        return None

    def _validation(self) -> ConfirmTask | None:
        """A task validating one of the best min(V, K) or a seed, once no chain runs or
        waits and the top K is confirmed (the set to validate is then fixed)."""
        if self.config.validated_top <= 0 or any(
                not isinstance(t, ConfirmTask) or not t.held_out
                for t in (*self.active.values(), *self.pending)) or not self._chosen():
            return None
        busy = self._busy()
        want = validation_set(self.store, self.config.validated_top)
        todo = want[~want.validated]
        for _, row in todo.iterrows():
            if f"validate:{int(row['id'])}" not in busy:
                task = self._rescore(row, self.config.validation_seed, held_out=True)
                started = len(want) - len(todo) + sum(k.startswith("validate:") for k in busy)
                self._progress(f"validating design #{task.design_id} {row['name']} on "
                               f"held-out episodes ({started + 1} of {len(want)})")
                return task
        return None

    def _rescore(self, row: pd.Series, seed: int, held_out: bool) -> ConfirmTask:
        path = self._abs(row["policy"])
        self._check_policy(path, row)
        return ConfirmTask(int(row["id"]), design_json(row["parameters"], str(row["name"])),
                           path, row["policy_sha256"], self.config.confirm_goals, seed,
                           held_out)

    def _sample(self) -> ChainTask | None:
        """Algorithm 1, lines 4-8, for candidate `next_i`; records it with the rng state."""
        if self._sampled_all():
            return None
        i, pool = self.next_i, self.store.pool()
        vectors = np.vstack(pool.vector.to_list())  # (P, D)
        data: dict[str, Any] = {}
        if self.config.algorithm == "bo":
            from studio.search.bo import ProposalsExhausted

            try:
                prop, tip, tries = self._propose_bo(i, vectors)
                data["infeasible_tries"] = tries
            except ProposalsExhausted as exc:
                # the model keeps proposing overlapping hands: this candidate is the GA's
                # (recorded, so the model learns from the tries and a resume does the same)
                data["infeasible_tries"] = [{"vector": t.vector.tolist(),
                                             "fingertip": t.fingertip} for t in exc.tries]
                data["proposed_by"] = "ga"
                self.store.add_event("search", f"candidate {i}: {exc}; proposed by the GA")
                prop, tip = self._propose_ga(pool, vectors, i, data)
        else:
            prop, tip = self._propose_ga(pool, vectors, i, data)
        source = pool.iloc[prop.source]
        target = HandDesign.from_normalized(prop.vector, fingertip=tip, name=f"c{i}")
        x, s = target.normalized(), np.asarray(source.vector)
        t = self.config.transfer
        planned = len(stepping_stones(s, x, t.xi, t.epsilon,
                                      tip_changes=tip != source.parameters["fingertip"]))
        if t.q_frac is not None:
            data["q"] = t.threshold(source_m(source))
        self.store.add_candidate({
            "id": i, "parent_a": int(pool.iloc[prop.parents[0]].id),
            "parent_b": int(pool.iloc[prop.parents[1]].id), "source_id": int(source.id),
            "vector": x.tolist(), "parameters": target.parameters(),
            "distance": float(np.linalg.norm(x - s)), "stones_planned": planned,
            "status": "running"}, dict(self.rng.bit_generator.state), data or None)
        self.next_i = i + 1
        return self._continue(i, queue=False)

    def _propose_ga(self, pool: pd.DataFrame, vectors: np.ndarray, i: int,
                    data: dict[str, Any]) -> tuple[Proposal, Fingertip]:
        """Candidate `i` by Algorithm 1's crossover and mutation of two pool designs, an
        overlapping child repaired (config `repair`; recorded in `data`)."""
        prop = propose(vectors, self.theta, self.rng)
        tip = self._fingertip(pool, prop.parents, i)
        if self.config.repair:
            fixed = repair(prop.vector, tip, vectors)
            if fixed.repaired:  # an overlapping child moved to a feasible design near it
                prop = Proposal(prop.parents, fixed.vector,
                                nearest_source(vectors, fixed.vector))
            data["repair"] = {"method": fixed.method, "distance": round(fixed.distance, 6),
                              "checks": fixed.checks, "feasible": fixed.feasible}
        return prop, tip

    def _propose_bo(self, i: int, vectors: np.ndarray
                    ) -> tuple[Proposal, Fingertip, list[dict[str, Any]]]:
        """Candidate `i` by Bayesian optimization (`studio.search.bo`) over every design the
        run has scored (ranking score: confirmed M where there is one), every proposal found
        infeasible and the candidates still running (another worker's, not scored: the model
        proposes away from them), from a sampler seeded by (seed, i). Its source (and both
        "parents") is the nearest pool design; returns the proposal, its tip and the
        infeasible tries to record with it."""
        from studio.search.bo import Observation, propose_bo

        designs, cands, events = self.store.designs(), self.store.candidates(), self.store.events()
        # a stone on the way whose fingers overlap was scored, but is no hand to print: the
        # model sees it as infeasible (its event says so; older runs: its message)
        overlap = {int(e.design_id) for e in events[events.design_id.notna()].itertuples()
                   if (isinstance(e.data, dict) and e.data.get("feasible") is False)
                   or "fingers overlap: not pooled" in str(e.message)}
        seen = [Observation(np.asarray(r.vector, dtype=float), str(r.parameters["fingertip"]),
                            None if int(r.id) in overlap else float(r.score),
                            int(r.id) not in overlap)
                for r in designs[designs.score.notna()].itertuples()]
        seen += [Observation(np.asarray(r.vector, dtype=float), str(r.parameters["fingertip"]),
                             None, False) for r in cands[cands.status == "infeasible"].itertuples()]
        for data in events.data:  # one read: every candidate's refused tries
            tries = data.get("infeasible_tries", []) if isinstance(data, dict) else []
            seen += [Observation(np.asarray(t["vector"]), t["fingertip"], None, False)
                     for t in tries]
        running = [(np.asarray(r.vector, dtype=float), str(r.parameters["fingertip"]))
                   for r in cands[cands.status == "running"].itertuples()]
        out = propose_bo(seen, seed=self.config.seed, index=i, fingertip=self.config.fingertip,
                         running=running,
                         feasible=lambda x, tip: interference(HandDesign.from_normalized(
                             x, fingertip=tip)).feasible)  # type: ignore[arg-type]
        src = nearest_source(vectors, out.vector)
        tries = [{"vector": t.vector.tolist(), "fingertip": t.fingertip} for t in out.tries]
        return Proposal((src, src), out.vector, src), out.fingertip, tries  # type: ignore[return-value]

    def _fingertip(self, pool: pd.DataFrame, parents: tuple[int, int], i: int) -> Fingertip:
        """Candidate `i`'s fingertip: the config's, or the categorical gene (one parent's tip
        at random, then changed to another shape with probability `tip_mutation`), drawn
        from a generator of its own seeded by (seed, i): the vector's draws stay as they
        were, and a resumed run draws the same tip."""
        if self.config.fingertip is not None:
            return self.config.fingertip  # type: ignore[return-value]
        rng = np.random.default_rng([self.config.seed, i, _TIP_STREAM])
        tips = [str(pool.iloc[p].parameters["fingertip"]) for p in parents]
        tip = tips[int(rng.integers(2))]
        if rng.random() < self.config.tip_mutation:
            others = [t for t in FINGERTIPS if t != tip]
            tip = others[int(rng.integers(len(others)))]
        return tip  # type: ignore[return-value]

    def _continue(self, cid: int, queue: bool = True) -> ChainTask | None:
        """The task that carries candidate `cid` on from its last recorded stone (None when
        its chain is over, which is then recorded)."""
        cand = self._candidate(cid)
        check = interference(HandDesign.from_parameters(cand["parameters"], f"c{cid}"))
        if not check.feasible:  # fingers overlap: recorded, never run, never pooled
            self.store.finish_candidate(cid, "infeasible", check.describe())
            return None
        stones = self.store.stones(cid)
        trailing = 0
        for status in reversed(stones.status.to_list()):
            if status != "failed":
                break
            trailing += 1
        if len(stones) >= int(cand["stones_planned"]):
            self.store.finish_candidate(cid, "done")
            return None
        q = self._chain_q(cand)
        if trailing >= self.config.transfer.max_failed:
            self.store.finish_candidate(cid, "abandoned", f"{trailing} stones in a row "
                                        f"scored below q = {q:.4g} %")
            return None
        start = self._design_row(cand["source_id"]) if stones.empty else stones.iloc[-1]
        path = self._abs(start["policy"])
        self._check_policy(path, start)
        ref = self._race_reference() if self.config.race else None
        task = ChainTask(
            cid, design_json(start["parameters"], str(start["name"])), path,
            start["policy_sha256"], design_json(cand["parameters"], f"c{cid}"), len(stones),
            str(self.store.run_dir.resolve() / "policies" / f"c{cid:04d}"
                / f"from{len(stones):02d}"),
            asdict(replace(self.config.transfer, q=q, q_frac=None,
                           max_failed=self.config.transfer.max_failed - trailing,
                           index_offset=len(stones),
                           race_goals=self.config.confirm_goals if ref else None)),
            race_against=None if ref is None else ref[1],
            race_ref=None if ref is None else ref[0])
        if queue:
            self.pending.append(task)
        return task

    # ---- committing results ------------------------------------------------------------
    def _sink(self, msg: Message) -> None:
        if isinstance(msg, SeedScored):
            self.store.set_scores(msg.design_id, msg.scores())
            self._progress(f"seed design #{msg.design_id}: M {msg.auc:.2f} %")
        elif isinstance(msg, Confirmed):
            se = "" if msg.auc_se is None else f" +- {msg.auc_se:.2f}"
            if msg.held_out:
                self.store.set_validated(msg.design_id, msg.scores())
                self._progress(f"design #{msg.design_id} validated: M {msg.auc:.2f}{se} % at "
                               f"{msg.goals} goals, held-out seed {msg.seed}")
            else:
                self.store.set_confirmed(msg.design_id, msg.scores())
                self._progress(f"design #{msg.design_id} confirmed: M {msg.auc:.2f}{se} % at "
                               f"{msg.goals} goals")
        elif isinstance(msg, StoneDone):
            self._commit_stone(msg)
        elif isinstance(msg, TaskDone):
            self._done(msg)

    def _commit_stone(self, msg: StoneDone) -> None:
        cid, k, rec = msg.candidate_id, msg.stone, msg.record
        cand = self._candidate(cid)
        prev = (self._design_row(cand["source_id"]) if k == 1
                else self.store.stones(cid).set_index("stone").loc[k - 1])
        # A stone on the way may have overlapping fingers though both ends have not.
        feasible = interference(HandDesign.from_parameters(rec.parameters, f"c{cid}s{k}")).feasible
        dropped = rec.race is not None and bool(rec.race["dropped"])
        in_pool = passes_q(rec.auc, self._chain_q(cand)) and feasible and not dropped
        raced_to_confirm = rec.goals >= self.config.confirm_goals and rec.seed == self.config.seed
        # A survivor ran the confirmation's episodes: that is its confirmed score (its time
        # is the stone's, wall_s, counted once in a run's work time), written with the row.
        confirmed = {
            "auc": rec.auc, "auc_se": rec.auc_se, "success_at_zero": rec.success_at_zero,
            "per_object": rec.per_object, "curve": rec.curve, "per_goal": rec.per_goal,
            "goals": rec.goals, "seed": rec.seed, "wall_s": 0.0,
        } if rec.race is not None and not dropped and raced_to_confirm else None
        rid, _ = self.store.add_design({
            "key": f"c{cid}:s{k}", "kind": "stone", "name": f"c{cid}s{k}", "candidate_id": cid,
            "stone": k, "source_id": int(cand["source_id"]), "parent_a": int(cand["parent_a"]),
            "parent_b": int(cand["parent_b"]), "lineage": [*prev["lineage"], int(prev["id"])],
            "vector": msg.vector, "parameters": rec.parameters, "auc": rec.auc,
            "auc_se": rec.auc_se, "success_at_zero": rec.success_at_zero,
            "per_object": rec.per_object,
            "curve": rec.curve, "env_steps": rec.env_steps, "wall_s": rec.wall_s,
            "fine_tuned": rec.fine_tuned, "distance_to_target": rec.distance_to_target,
            "policy": self._rel(rec.policy), "policy_sha256": msg.policy_sha256,
            "status": "passed" if rec.passed else "failed", "in_pool": in_pool,
        }, event_data={"q": self._chain_q(cand), "zero_shot_auc": rec.zero_shot_auc,
                       "tuned_auc": rec.tuned_auc, "goals": rec.goals, "race": rec.race,
                       "feasible": feasible},
            event=f"candidate {cid} stone {k}: M {rec.auc:.2f} %"
                 + (f" at {rec.goals} goals" if rec.race is not None else "")
                 + (" (dropped by its race)" if dropped else "")
                 + (" (joins the pool)" if in_pool else "")
                 + ("" if feasible else " (fingers overlap: not pooled)"),
            confirmed=confirmed)
        self._progress(f"candidate {cid} stone {k}/{cand['stones_planned']}: M "
                       f"{rec.auc:.2f} %{', pooled' if in_pool else ''} (design #{rid})")

    def _done(self, msg: TaskDone) -> None:
        task = self.active.pop(msg.key)
        error, crashed = msg.error, msg.crashed
        if msg.disk_error:  # not the task's fault: nothing is marked failed, the run stops
            raise _DiskStop(error or "the disk refused a write")
        if isinstance(task, (SeedTask, ConfirmTask)):
            if error is None:  # scored (or, when stopping, cut: done again on resume)
                return
            if crashed and self._retry(task, error):
                return
            what = ("scoring seed" if isinstance(task, SeedTask) else
                    "validating" if task.held_out else "confirming")
            raise SearchError(f"{what} design #{task.design_id} failed: {error}")
        cid = task.candidate_id
        if error is not None and not crashed:
            self.store.finish_candidate(cid, "failed", error)
            self._progress(f"candidate {cid} failed: {error}")
            return
        follow = self._continue(cid, queue=False)
        if follow is None:
            self._progress(f"candidate {cid} ended")
        elif not self.stopping:
            reason = error or "its chain ended before the candidate"
            if not self._retry(follow, reason):
                self.store.finish_candidate(cid, "failed", reason)

    def _retry(self, task: Task, reason: str) -> bool:
        n = self.tries[task.key] = self.tries.get(task.key, 0) + 1
        if n > self.config.retries:
            return False
        self.store.add_event("retry", f"{task.key}: {reason}; try {n + 1} of "
                             f"{self.config.retries + 1}")
        self.pending.append(task)
        return True

    # ---- helpers -----------------------------------------------------------------------
    def _progress(self, message: str) -> None:
        if self.progress_fn is None:
            return
        s = self.store.summary()
        c = s["candidates"]
        metrics = {"search/designs_evaluated": float(s["designs_evaluated"]),
                   "search/pool_size": float(s["pool_size"])}
        if s["best"] is not None:
            metrics["search/best_auc"] = float(s["best"]["score"])
        metrics["search/active_s"] = self.active_s()
        if self.config.wall_s is not None:  # the wall budget decides: progress in seconds
            p = Progress(int(self.active_s()), int(self.config.wall_s), "seconds", metrics,
                         message)
        else:
            p = Progress(sum(c[k] for k in ENDED), self.config.N, "candidates", metrics, message)
        self.progress_fn(p)

    def _candidate(self, cid: int) -> pd.Series:
        cands = self.store.candidates().set_index("id", drop=False)
        return cands.loc[cid]

    def _chain_q(self, cand: pd.Series) -> float:
        """The q candidate `cand`'s stones must reach: the config's, or with `q_frac` the one
        recorded when it was sampled (`q_frac` x its source's M as the store knew it then,
        `source_m`), so one chain keeps one q across confirmations and resumes."""
        t = self.config.transfer
        if t.q_frac is None:
            return float(t.q)
        data = self.store.event_data(f"candidate:{int(cand['id'])}")
        if isinstance(data, dict) and data.get("q") is not None:
            return float(data["q"])
        # A candidate sampled before q was recorded: the source's M at its sampling time.
        auc = source_m(self._design_row(cand["source_id"]), float(cand["created_at"]))
        return t.threshold(auc)

    def _design_row(self, design_id: int) -> pd.Series:
        designs = self.store.designs().set_index("id", drop=False)
        return designs.loc[int(design_id)]

    def _check_policy(self, path: str, row: pd.Series) -> None:
        verify_policy_file(path, row["policy_sha256"], name=f"{path}' of design #{row['id']}",
                           hint="restore it and resume, or start a new run")

    def _abs(self, policy: str) -> str:
        return str((self.store.run_dir / policy).resolve())

    def _rel(self, policy: str) -> str:
        root, path = self.store.run_dir.resolve(), Path(policy).resolve()
        return str(path.relative_to(root)) if path.is_relative_to(root) else str(path)

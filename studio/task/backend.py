"""BatchedSim: N MuJoCo simulations stepped together by `mujoco.rollout` on persistent threads.

This is the one physics backend of the task (docs/architecture.md): a GPU backend (MuJoCo Warp,
MJX) replaces this class behind the same four members: `state`, `sensordata`, `step`, `close`.
Each simulation has a compiled model (one per object instance); worker threads run the
simulations of each model in serial rollout calls, one barrier per step. Controls and the
external body force are held constant over the `nstep` physics substeps of one control step,
by passing them to rollout as `mjSTATE_CTRL | mjSTATE_XFRC_APPLIED` controls.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from studio.errors import SimError

__all__ = ["CONTROL_SPEC", "STATE_SPEC", "BatchedSim", "state_offsets"]

STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
"""The state rollout reads and writes: time, qpos, qvel, act, history, plugin state."""
CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED)
"""The inputs held over a control step: actuator controls and Cartesian body forces."""


def state_offsets(model: mujoco.MjModel) -> dict[str, int]:
    """Offsets of `time`, `qpos`, `qvel` and `act` inside a full-physics state vector."""
    out: dict[str, int] = {}
    pos = 0
    for name, bit in (("time", mujoco.mjtState.mjSTATE_TIME),
                      ("qpos", mujoco.mjtState.mjSTATE_QPOS),
                      ("qvel", mujoco.mjtState.mjSTATE_QVEL),
                      ("act", mujoco.mjtState.mjSTATE_ACT)):
        out[name] = pos
        pos += mujoco.mj_stateSize(model, int(bit))
    return out


def _signature(m: mujoco.MjModel) -> tuple[int, ...]:
    return (m.nq, m.nv, m.nu, m.na, m.nbody, m.nsensordata,
            mujoco.mj_stateSize(m, STATE_SPEC), mujoco.mj_stateSize(m, CONTROL_SPEC))


@dataclass
class _Task:
    """Rows `lo:hi` of the model-sorted batch, all of one model, run in one serial rollout
    call by whichever worker thread is free (each worker has its own MjData per model)."""

    model: int
    lo: int
    hi: int


TASKS_PER_THREAD = 4
"""A model's rows are split into pieces of at most `N / (nthread * TASKS_PER_THREAD)` rows, so
a batch of one model still spreads over the threads (a batch of many models is one task per
model: fewer rollout calls)."""


class BatchedSim:
    """N simulations, each of `models[model_index[i]]`, advanced `nstep` substeps per `step`.

    Attributes:
      state: full-physics states, [N, nstate]; write into it to reset simulations.
      sensordata: sensor values of the last substep, [N, nsensordata] (MuJoCo computes them
        at the start of that substep, so they lag the state by one physics timestep).

    The rows are sorted by model internally; `nthread` persistent workers each run serial
    rollout calls (one per model, or per piece of a large one), taking the next task as they
    finish one, so a step has one barrier, not one per model. Every row's result is that of
    stepping it alone: which thread runs a row does not change a bit of it.
    """

    def __init__(self, models: Sequence[mujoco.MjModel], model_index: np.ndarray, nstep: int,
                 nthread: int | None = None) -> None:
        if not models:
            raise SimError("a batched simulation needs at least one model")
        if nstep < 1:
            raise SimError(f"nstep = {nstep} physics substeps per control step; must be >= 1")
        if len({_signature(m) for m in models}) != 1:
            raise SimError("all models of a batch need the same state, control and sensor "
                           "sizes (one hand; each object one body)")
        self.models = list(models)
        self.model_index = np.asarray(model_index, dtype=int)  # (N,)
        if self.model_index.ndim != 1 or self.model_index.size == 0:
            raise SimError("model_index must be a non-empty 1D array of model numbers")
        if self.model_index.min() < 0 or self.model_index.max() >= len(models):
            raise SimError(f"model_index refers to models outside 0..{len(models) - 1}")
        self.nstep = int(nstep)
        self.nthread = max(1, int(nthread if nthread is not None else (os.cpu_count() or 1)))
        m0 = self.models[0]
        self.nu, self.nbody = m0.nu, m0.nbody
        self.ncontrol = mujoco.mj_stateSize(m0, CONTROL_SPEC)
        nstate = mujoco.mj_stateSize(m0, STATE_SPEC)
        n = self.model_index.size
        self.state = np.zeros((n, nstate))
        self.sensordata = np.zeros((n, m0.nsensordata))
        self._control = np.zeros((n, self.nstep, self.ncontrol))
        # Sorted by model (stable): each model's rows are one contiguous block of the sorted
        # buffers, passed to rollout as views. `_order` is None when the rows already are.
        order = np.argsort(self.model_index, kind="stable")
        self._order = None if np.array_equal(order, np.arange(n)) else order
        # Already sorted: rollout reads the caller's arrays in place (no copies per step).
        self._s0 = self.state if self._order is None else np.zeros((n, nstate))
        self._c = self._control if self._order is None else np.zeros_like(self._control)
        self._out_state = np.zeros((n, self.nstep, nstate))
        self._out_sens = np.zeros((n, self.nstep, m0.nsensordata))
        sorted_index = self.model_index[order]
        piece = max(1, -(-n // (self.nthread * TASKS_PER_THREAD)))
        self._tasks: list[_Task] = []
        for k in dict.fromkeys(sorted_index.tolist()):
            rows = np.flatnonzero(sorted_index == k)
            for lo in range(int(rows[0]), int(rows[-1]) + 1, piece):
                self._tasks.append(_Task(k, lo, min(int(rows[-1]) + 1, lo + piece)))
            self.reset_to_initial(np.flatnonzero(self.model_index == k), self.models[k])
        # One MjData per worker and model (an MjData is sized by its model: geoms differ
        # between objects); one serial Rollout per worker.
        self._data = {k: [mujoco.MjData(self.models[k]) for _ in range(self.nthread)]
                      for k in dict.fromkeys(t.model for t in self._tasks)}
        self._rollouts = [rollout.Rollout(nthread=0) for _ in range(self.nthread)]
        self._local = threading.local()
        self._workers: ThreadPoolExecutor | None = None
        self._workers_pid = 0
        self._closed = False

    @property
    def size(self) -> int:
        """Number of simulations N."""
        return int(self.model_index.size)

    def reset_to_initial(self, rows: np.ndarray, model: mujoco.MjModel) -> None:
        """Set `rows` to the model's initial state (qpos0, zero velocity, time 0)."""
        d = mujoco.MjData(model)
        s = np.zeros(mujoco.mj_stateSize(model, STATE_SPEC))
        mujoco.mj_getState(model, d, s, STATE_SPEC)
        self.state[rows] = s

    def step(self, ctrl: np.ndarray, xfrc: np.ndarray | None = None) -> None:
        """Advance every simulation by `nstep` substeps with constant inputs.

        Args:
          ctrl: actuator controls, [N, nu].
          xfrc: Cartesian force and torque per body in the world frame, [N, nbody, 6]
            (MuJoCo's `xfrc_applied`); None means no external force.
        """
        if self._closed:
            raise SimError("the batched simulation is closed")
        n = self.size
        self._control[:, :, : self.nu] = ctrl[:, None, :]
        if xfrc is None:
            self._control[:, :, self.nu:] = 0.0
        else:
            self._control[:, :, self.nu:] = xfrc.reshape(n, 1, 6 * self.nbody)
        order = self._order
        if order is not None:
            np.take(self.state, order, axis=0, out=self._s0)
            np.take(self._control, order, axis=0, out=self._c)
        if self.nthread == 1 or len(self._tasks) == 1:
            for task in self._tasks:
                self._run(task, 0)
        else:
            for _ in self._pool().map(self._run_on_worker, self._tasks):
                pass
        if order is None:
            self.state[:] = self._out_state[:, -1]
            self.sensordata[:] = self._out_sens[:, -1]
        else:
            self.state[order] = self._out_state[:, -1]
            self.sensordata[order] = self._out_sens[:, -1]

    def _pool(self) -> ThreadPoolExecutor:
        """The worker threads, started on first use (and again in a forked child, which
        inherits the executor but not its threads)."""
        if self._workers is None or self._workers_pid != os.getpid():
            counter = iter(range(self.nthread))
            lock = threading.Lock()

            def name_worker() -> None:
                with lock:
                    self._local.index = next(counter)

            self._workers = ThreadPoolExecutor(self.nthread, thread_name_prefix="batched-sim",
                                               initializer=name_worker)
            self._workers_pid = os.getpid()
        return self._workers

    def _run_on_worker(self, task: _Task) -> None:
        self._run(task, self._local.index)

    def _run(self, task: _Task, worker: int) -> None:
        lo, hi = task.lo, task.hi
        self._rollouts[worker].rollout(
            [self.models[task.model]] * (hi - lo), self._data[task.model][worker:worker + 1],
            self._s0[lo:hi], self._c[lo:hi], control_spec=CONTROL_SPEC, skip_checks=True,
            nstep=self.nstep, state=self._out_state[lo:hi], sensordata=self._out_sens[lo:hi])

    def close(self) -> None:
        """Stop the worker threads; the object is unusable afterwards."""
        self._closed = True
        if self._workers is not None and self._workers_pid == os.getpid():
            self._workers.shutdown(wait=True)
        self._workers = None
        for r in self._rollouts:
            r.close()
        self._rollouts = []

    def __enter__(self) -> BatchedSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

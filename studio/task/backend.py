"""BatchedSim: N MuJoCo simulations stepped together by `mujoco.rollout` on persistent threads.

This is the one physics backend of the task (docs/architecture.md): a GPU backend (MuJoCo Warp,
MJX) replaces this class behind the same four members: `state`, `sensordata`, `step`, `close`.
Each simulation has a compiled model (one per object instance); the simulations of one model
run in one rollout call on the pool's threads. Controls and the
external body force are held constant over the `nstep` physics substeps of one control step,
by passing them to rollout as `mjSTATE_CTRL | mjSTATE_XFRC_APPLIED` controls.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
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
class _Group:
    """The simulations of one model: rows, per-thread MjData and output buffers."""

    sel: slice | np.ndarray
    models: list[mujoco.MjModel]
    data: list[mujoco.MjData]
    out_state: np.ndarray  # (n, nstep, nstate)
    out_sens: np.ndarray  # (n, nstep, nsensordata)


class BatchedSim:
    """N simulations, each of `models[model_index[i]]`, advanced `nstep` substeps per `step`.

    Attributes:
      state: full-physics states, [N, nstate]; write into it to reset simulations.
      sensordata: sensor values of the last substep, [N, nsensordata] (MuJoCo computes them
        at the start of that substep, so they lag the state by one physics timestep).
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
        # One rollout call per model: an MjData is sized by its model (geoms differ between
        # objects), so each model gets its own per-thread MjData. Rows of one model that are
        # contiguous are passed as views, without copies.
        self._groups: list[_Group] = []
        for k in dict.fromkeys(self.model_index.tolist()):
            rows = np.flatnonzero(self.model_index == k)
            contiguous = rows[-1] - rows[0] + 1 == rows.size
            sel: slice | np.ndarray = slice(int(rows[0]), int(rows[-1]) + 1) if contiguous \
                else rows
            model = self.models[k]
            self._groups.append(_Group(
                sel=sel, models=[model] * rows.size,
                data=[mujoco.MjData(model) for _ in range(self.nthread)],
                out_state=np.zeros((rows.size, self.nstep, nstate)),
                out_sens=np.zeros((rows.size, self.nstep, m0.nsensordata))))
            self.reset_to_initial(rows, model)
        self._pool: rollout.Rollout | None = rollout.Rollout(
            nthread=self.nthread if self.nthread > 1 else 0)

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
        if self._pool is None:
            raise SimError("the batched simulation is closed")
        n = self.size
        self._control[:, :, : self.nu] = ctrl[:, None, :]
        if xfrc is None:
            self._control[:, :, self.nu:] = 0.0
        else:
            self._control[:, :, self.nu:] = xfrc.reshape(n, 1, 6 * self.nbody)
        for g in self._groups:
            state0 = self.state[g.sel]
            control = self._control[g.sel]
            self._pool.rollout(g.models, g.data, state0, control, control_spec=CONTROL_SPEC,
                               skip_checks=True, nstep=self.nstep, state=g.out_state,
                               sensordata=g.out_sens)
            self.state[g.sel] = g.out_state[:, -1]
            self.sensordata[g.sel] = g.out_sens[:, -1]

    def close(self) -> None:
        """Stop the thread pool; the object is unusable afterwards."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> BatchedSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

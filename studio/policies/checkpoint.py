"""Policy checkpoints: a torch file with the TaskLayout it was trained on, checked before use.

Format (a dict saved with `torch.save`, loaded with `weights_only=True`):

    {"format": "dash-policy", "version": 1, "layout": TaskLayout.to_json(),
     "kind": "mlp", "hidden": [256, 256], "state_dict": {...}}

`kind = "mlp"` is a plain tanh MLP from observations to actions. `kind = "ppo"` is the
trained actor-critic (`studio.policies.networks.ActorCritic`: running observation normalizer,
Gaussian actor, critic) with `{"model": {"obs_dim", "act_dim", "hidden"}, "design": design
JSON, "training": {...}, "base": "none" | "scripted", "residual_scale": {block: scale}}`; it
runs as its deterministic mean, added to its base controller's action when the base is not
`none` (`studio.policies.residual`). The layout check comes first, so a checkpoint for another
action mode, level or observation layout fails with one clear error.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from studio.errors import SimError
from studio.policies.sizes import actor_critic_shapes, check_hidden, check_shapes, mlp_shapes
from studio.task.spaces import TaskLayout, check_layout
from studio.text import short

__all__ = [
    "CHECKPOINT_FORMAT",
    "gate_on",
    "checkpoint_base",
    "MLPPolicy",
    "PPOPolicy",
    "load_checkpoint",
    "load_plain",
    "load_policy",
    "load_ppo_model",
    "save_checkpoint",
    "save_ppo_policy",
]

CHECKPOINT_FORMAT = "dash-policy"
"""Value of the `format` key of a policy checkpoint."""


class MLPPolicy:
    """A torch MLP `obs -> tanh(...) -> action`, run in float32 without gradients."""

    branchable = True
    """No memory: rows may branch (`studio.task.protocol.can_branch`)."""

    def __init__(self, layout: TaskLayout, hidden: tuple[int, ...] = (256, 256),
                 state_dict: dict[str, Any] | None = None, seed: int = 0) -> None:
        import torch

        self.layout, self.hidden = layout, tuple(int(h) for h in hidden)
        layers: list[torch.nn.Module] = []
        width = layout.obs_dim
        with torch.random.fork_rng(devices=[]):  # seeded weights, global RNG untouched
            torch.manual_seed(seed)
            for h in self.hidden:
                layers += [torch.nn.Linear(width, h), torch.nn.Tanh()]
                width = h
            layers.append(torch.nn.Linear(width, layout.act_dim))
        self.net = torch.nn.Sequential(*layers)
        if state_dict is not None:
            try:
                self.net.load_state_dict(state_dict)
            except (RuntimeError, KeyError, TypeError, ValueError, AttributeError) as exc:
                raise SimError(f"checkpoint weights do not fit an MLP {list(self.hidden)}: "
                               f"{str(exc).splitlines()[0]}") from None
        self.net.eval()

    def branch(self, index: np.ndarray) -> None:
        """Nothing to carry: the action is a function of the observation."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.inference_mode():
            x = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))
            return torch.clamp(self.net(x), -1.0, 1.0).numpy().astype(float)


def save_checkpoint(path: str | os.PathLike[str], policy: MLPPolicy, **extra: Any) -> Path:
    """Write an MLP policy checkpoint (atomically)."""
    import io

    import torch

    from studio.atomic import write_bytes_atomic

    doc = {"format": CHECKPOINT_FORMAT, "version": 1, "layout": policy.layout.to_json(),
           "kind": "mlp", "hidden": list(policy.hidden),
           "state_dict": policy.net.state_dict(), **extra}
    buf = io.BytesIO()
    torch.save(doc, buf)
    return write_bytes_atomic(Path(path), buf.getvalue())


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[TaskLayout, dict[str, Any]]:
    """Read a checkpoint; returns its layout and the whole document."""

    p = Path(path)
    try:
        doc = load_plain(p)
    except FileNotFoundError:
        raise SimError(f"policy checkpoint {str(p)!r} does not exist") from None
    except Exception as exc:  # noqa: BLE001 - any bytes that are not a checkpoint: one line
        raise SimError(f"{str(p)!r} is not a readable torch checkpoint: "
                       f"{load_failure(exc)}") from None
    if not isinstance(doc, dict) or "layout" not in doc:
        raise SimError(f"{str(p)!r} is not a policy checkpoint: it has no 'layout' entry")
    return TaskLayout.from_json(doc["layout"], source=str(p)), doc


def load_plain(path: str | os.PathLike[str]) -> Any:
    """`torch.load(path, weights_only=True)`: tensors and plain values, never code. torch's
    warnings about what it reads (a plain pickle's protocol, ...) are not shown: the caller
    refuses what does not fit in one line of its own."""
    import warnings

    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return torch.load(path, map_location="cpu", weights_only=True)


def load_failure(exc: BaseException) -> str:
    """Why torch.load(weights_only=True) refused a file, in our words (never torch's advice
    to load it unsafely)."""
    text = str(exc)
    if "weights only load failed" in text.lower() and "unsupported global" in text.lower():
        return "it holds objects other than tensors and plain values (refused unread)"
    if isinstance(exc, OSError):
        return exc.strerror or type(exc).__name__
    first = text.splitlines()[0] if text else type(exc).__name__
    if isinstance(exc, RuntimeError) and len(first) < 200 and "weights_only" not in first:
        return first  # e.g. "PytorchStreamReader failed reading zip archive"
    return "not a torch file of tensors and plain values"


class PPOPolicy:
    """A trained actor-critic run as its deterministic mean (normalizer included), on top of
    its base controller when it is a residual policy."""

    def __init__(self, layout: TaskLayout, model: Any, doc: dict[str, Any],
                 task: Any = None) -> None:
        from studio.policies.residual import ResidualPolicy, base_policy, scale_vector

        self.layout, self.model = layout, model
        self.design = doc.get("design")
        """The design JSON the policy was trained on (None if not recorded)."""
        self.training = doc.get("training", {})
        self.base = checkpoint_base(doc)
        """Base controller of a residual policy (`none`: the network acts alone)."""
        self.residual: ResidualPolicy | None = None
        """The base plus correction of a residual policy (its `gate` may be cleared to run the
        correction everywhere); None when the network acts alone."""
        if self.base != "none":
            if task is None:
                raise SimError(f"policy base {self.base!r} needs the task it runs on")
            mask = gate_mask(layout, doc.get("gate"))
            self.residual = ResidualPolicy(base_policy(self.base, task,
                                                       doc.get("grasp_choice")), model,
                                           scale_vector(layout, doc.get("residual_scale")),
                                           mask, layout.obs_slice("object_id"))
            if mask is not None and mask.ndim == 2:
                self.residual.observe_poses(task.pose_table(), layout.obs_slice("goal_quat"))
        self.gate: dict[str, Any] | None = doc.get("gate") if self.residual else None
        self.grasp_choice: dict[str, Any] | None = (doc.get("grasp_choice") if self.residual
                                                    else None)
        """The grasp-choice record its base runs with (`studio.learn.grasp_choice`), None
        when the base is the planner's script."""
        """The gate record of a residual policy (`studio.learn.gate`), None if ungated."""

    @property
    def branchable(self) -> bool:
        """Rows may branch when what acts can follow them (`studio.task.protocol.can_branch`)."""
        from studio.task.protocol import can_branch

        return can_branch(self.residual if self.residual is not None else self.model)

    def branch(self, index: np.ndarray) -> None:
        """The batch's rows become rows `index` of the current one (the base's memory)."""
        (self.residual if self.residual is not None else self.model).branch(index)

    def memory(self) -> object:
        """A snapshot of the memory of what acts (`studio.task.protocol.snapshot`)."""
        from studio.task.protocol import snapshot

        return snapshot(self.residual if self.residual is not None else self.model)

    def recall(self, memory: object) -> None:
        """Restore a `memory` snapshot."""
        from studio.task.protocol import recall

        recall(self.residual if self.residual is not None else self.model, memory)

    def act(self, obs: np.ndarray) -> np.ndarray:
        if self.residual is not None:
            return self.residual.act(obs)
        return self.model.act(obs)


def gate_on(gate: Any, path: str | None = None) -> list[str] | None:
    """The names a checkpoint's gate record (`{"on": [names], ...}`) has the correction on:
    instances, or at level `poses` also cells `instance/pose`; None when there is no gate."""
    if gate is None:
        return None
    on = gate.get("on") if isinstance(gate, dict) else None
    if not isinstance(on, list) or not all(isinstance(n, str) for n in on):
        where = f"policy {path!r}" if path else "the policy"
        raise SimError(f"{where}: its gate must list instance names under 'on'")
    return list(on)


def gate_mask(layout: TaskLayout, gate: Any, path: str | None = None) -> np.ndarray | None:
    """The gate record of a checkpoint (`{"on": [names], ...}`) as flags: one per one-hot
    instance of `layout` ([n_objects]), or at level `poses` one per instance and goal pose
    ([n_objects, 4]; a name `pen_1/vertical` is one cell, a bare instance name all four of
    its poses); None when the checkpoint has no gate."""
    from studio.task.poses import POSES

    on = gate_on(gate, path)
    if on is None:
        return None
    where = f"policy {path!r}" if path else "the policy"
    cells = layout.level == "poses"
    mask = np.zeros((len(layout.objects), len(POSES)) if cells else len(layout.objects),
                    dtype=bool)
    for name in on:
        inst, _, pose = name.partition("/")
        if inst not in layout.objects:
            raise SimError(f"{where}: its gate names instance {inst!r}, which its layout "
                           f"does not have; instances: {', '.join(layout.objects)}")
        if pose and (not cells or pose not in POSES):
            allowed = f"poses: {', '.join(POSES)}" if cells else "no pose at this level"
            raise SimError(f"{where}: its gate names cell {name!r}; {allowed}")
        k = layout.objects.index(inst)
        if pose:
            mask[k, POSES.index(pose)] = True
        else:
            mask[k] = True
    return mask


def checkpoint_base(doc: dict[str, Any]) -> str:
    """The base controller a checkpoint document declares (`none` when it declares none)."""
    from studio.policies.residual import check_base

    return check_base(str(doc.get("base", "none")))


def save_ppo_policy(path: str | os.PathLike[str], model: Any, layout_json: dict[str, Any],
                    **extra: Any) -> Path:
    """Write a trained ActorCritic as a `kind = "ppo"` checkpoint (atomically)."""
    import io

    import torch

    from studio.atomic import write_bytes_atomic

    doc = {"format": CHECKPOINT_FORMAT, "version": 1, "layout": layout_json, "kind": "ppo",
           "model": model.config(), "state_dict": model.state_dict(), **extra}
    buf = io.BytesIO()
    torch.save(doc, buf)
    return write_bytes_atomic(Path(path), buf.getvalue())


def load_ppo_model(path: str | os.PathLike[str], task_layout: TaskLayout,
                   base: str | None = None) -> Any:
    """The ActorCritic of a `ppo` checkpoint, layout (and base, if given) checked, for
    fine-tuning from it."""
    layout, doc = load_checkpoint(path)
    check_layout(task_layout, layout, source=f"policy {str(path)!r}")
    if base is not None and checkpoint_base(doc) != base:
        raise SimError(f"policy {str(path)!r} is a residual of base {checkpoint_base(doc)!r}; "
                       f"this training uses base {base!r}")
    return _ppo_model(path, doc, layout)


def _ppo_model(path: str | os.PathLike[str], doc: dict[str, Any], layout: TaskLayout) -> Any:
    from studio.policies.networks import ActorCritic

    if doc.get("kind") != "ppo":
        raise SimError(f"policy {str(path)!r} has kind {doc.get('kind')!r}; fine-tuning needs a "
                       f"ppo checkpoint (written by `studio train`)")
    obs_dim, act_dim, hidden = _declared_ppo(path, doc, layout)
    try:
        model = ActorCritic(obs_dim, act_dim, hidden)
        model.load_state_dict(doc["state_dict"])
    except (TypeError, KeyError, RuntimeError, ValueError, AttributeError, IndexError) as exc:
        raise SimError(f"policy {str(path)!r}: its weights do not load: "
                       f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                       ) from None
    model.eval()
    return model


def load_policy(path: str | os.PathLike[str], task: Any) -> MLPPolicy | PPOPolicy:
    """Load a checkpoint for `task` (a `studio.task.env.Task`, or only its TaskLayout for a
    policy without a base controller), checking the layout before building the policy."""
    task_layout = task if isinstance(task, TaskLayout) else task.layout
    layout, doc = load_checkpoint(path)
    check_layout(task_layout, layout, source=f"policy {str(path)!r}")
    kind = doc.get("kind")
    if kind == "ppo":
        return PPOPolicy(layout, _ppo_model(path, doc, layout), doc,
                         None if isinstance(task, TaskLayout) else task)
    if kind != "mlp":
        raise SimError(f"policy {str(path)!r} has kind {kind!r}; this studio runs: mlp, ppo")
    where = f"policy {str(path)!r}"
    hidden = check_hidden(doc.get("hidden"), where)
    check_shapes(doc.get("state_dict"), mlp_shapes("", layout.obs_dim, hidden, layout.act_dim),
                 where, f"an MLP {layout.obs_dim} -> {list(hidden)} -> {layout.act_dim}")
    return MLPPolicy(layout, hidden, doc.get("state_dict"))


def _declared_ppo(path: str | os.PathLike[str], doc: dict[str, Any], layout: TaskLayout
                  ) -> tuple[int, int, tuple[int, ...]]:
    """The (obs_dim, act_dim, hidden) a ppo checkpoint declares, checked against caps, its
    layout and its tensors' shapes before any network is built (`studio.policies.sizes`)."""
    from studio.policies.networks import ActorCritic

    where = f"policy {str(path)!r}"
    cfg = doc.get("model")
    if not isinstance(cfg, dict):
        raise SimError(f"{where}: it has no 'model' record of its network's sizes")
    for key, want in (("obs_dim", layout.obs_dim), ("act_dim", layout.act_dim)):
        if cfg.get(key) != want or isinstance(cfg.get(key), bool):
            raise SimError(f"{where}: its model declares {key} {short(cfg.get(key))}; its "
                           f"task layout has {want}")
    obs_dim, act_dim = layout.obs_dim, layout.act_dim
    hidden = check_hidden(cfg.get("hidden"), where)
    check_shapes(doc.get("state_dict"), actor_critic_shapes(obs_dim, act_dim, hidden), where,
                 f"an actor-critic {obs_dim} -> {list(hidden)} -> {act_dim}",
                 optional=frozenset(ActorCritic.OPTIONAL_BUFFERS))
    return obs_dim, act_dim, hidden

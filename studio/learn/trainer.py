"""Train an expert policy for a design: budgets, checkpoints as it goes, resume.

A training lives in a folder `<out>.train/` beside the policy file `<out>`:
`state.pt` (weights, normalizer, optimizer, counters, RNG; written atomically every few
iterations, `studio.learn.train_state`), `config.json`, `curve.csv` and `curve.png` (the
learning curve, `studio.learn.curve`). The policy file is written when training ends and at
every checkpoint, so a stopped training leaves a usable policy. `resume(folder)` continues
where the last checkpoint stopped.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from studio.atomic import write_bytes_atomic
from studio.design import HandDesign
from studio.errors import SimError, StudioError
from studio.learn.budgets import BUDGETS, Budget
from studio.learn.curve import evaluate_point, script_point, write_curve
from studio.learn.ppo import PPOConfig, TrainState, new_state, train
from studio.learn.ppo_defaults import default_ppo
from studio.learn.rows import (
    FOCUS_CELL_GOALS,
    FOCUS_FLOOR,
    FOCUS_GOALS,
    FOCUS_SEED,
    focus_rows,
    gate_rows,
)
from studio.learn.train_env import make_env
from studio.learn.train_state import (
    STATE_FORMAT,
    check_count,
    focus_cells,
    focus_counts,
    load_state,
    read_train_config,
    save_state,
)
from studio.policies.networks import ActorCritic
from studio.policies.residual import DEFAULT_BASE
from studio.policies.sizes import actor_critic_shapes, check_shapes
from studio.progress import ProgressFn
from studio.text import short

# Re-exported for callers that reach them through the trainer (`studio.learn.rows`,
# `.train_state`, `.ppo_defaults` hold them).
__all__ = ["BUDGETS", "FOCUS_CELL_GOALS", "FOCUS_FLOOR", "FOCUS_GOALS", "FOCUS_SEED",
           "STATE_FORMAT", "Budget", "TrainResult", "default_ppo", "focus_rows", "load_state",
           "read_train_config", "resume", "train_design", "untrained_residual"]


@dataclass
class TrainResult:
    """What a training produced."""

    policy_path: Path
    folder: Path
    steps: int
    wall_s: float
    curve: list[dict[str, float]]


def _folder(out: Path) -> Path:
    return out.with_name(out.name + ".train")


def _save(state: TrainState, folder: Path, out: Path, meta: dict[str, Any]) -> None:
    from studio.policies.checkpoint import save_ppo_policy

    save_state(state, folder / "state.pt")
    write_curve(state.curve, folder)
    save_ppo_policy(out, state.model, meta["layout"], design=meta["design"],
                    training={"steps": state.steps, "wall_s": round(state.wall_s, 1),
                              "budget": meta["budget"], "seed": meta["seed"],
                              "init": meta.get("init"),
                              "metric_version": meta.get("metric_version")},
                    base=meta.get("base", "none"), residual_scale=meta.get("residual_scale"),
                    **({"grasp_choice": meta["grasp_choice"]} if meta.get("grasp_choice")
                       else {}))


def train_design(design: HandDesign, out: str | Path, budget: str = "quick", *,
                 init: str | Path | None = None, seed: int = 0,
                 progress_fn: ProgressFn | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 ppo: PPOConfig | None = None, base: str = DEFAULT_BASE,
                 level: str = "grasp", residual_scale: dict[str, float] | None = None,
                 focus: bool = False, grasp_choice: dict[str, Any] | None = None,
                 gate_focus: bool = False, noise: dict[str, float] | None = None
                 ) -> TrainResult:
    """Train (or fine-tune from `init`, a policy file) an expert for `design`.

    `base` is the controller the policy is a residual of (`studio.policies.residual`): `scripted`
    (default) or `none` (the network acts alone). A fine-tuning keeps the base of `init`.
    `level` is the task level (`grasp` or `reorient`, `studio.task.definition.TaskConfig`).
    `residual_scale` overrides `RESIDUAL_SCALE` for a new residual (ablations); a fine-tuning
    keeps its init's. `focus` (a residual only) gives the instances its script fails on more
    of the env rows (`focus_rows`, on a pre-evaluation of the script at FOCUS_SEED); the total
    is the budget's, so a step costs what it did. `grasp_choice` (a new residual only; a
    `studio.learn.grasp_choice.select_grasps` record) sets the grasps of the script the
    residual trains on; a fine-tuning keeps its init's. `gate_focus` (a fine-tuning of a
    gated residual only) gives the instances its init's gate has on the rows (`gate_rows`).
    `noise` (a new residual only) replaces blocks of its initial exploration noise
    (`RESIDUAL_INIT_STD`, a fraction of each action's range: `{"hand": 0.05}`).
    """
    from studio.policies.experts import portable_ref
    from studio.policies.residual import RESIDUAL_SCALE, check_base
    from studio.task.definition import TaskConfig

    if budget not in BUDGETS:
        raise SimError(f"budget {budget!r} is unknown; allowed: {', '.join(BUDGETS)}")
    check_base(base)
    scale = dict(RESIDUAL_SCALE if residual_scale is None else residual_scale)
    if init is not None:
        from studio.policies.checkpoint import checkpoint_base, load_checkpoint

        init_doc = load_checkpoint(init)[1]
        base = checkpoint_base(init_doc)
        # A fine-tuning keeps the residual scale its network was trained with, and its grasps.
        scale = dict(init_doc.get("residual_scale") or scale)
        if grasp_choice is not None:
            raise SimError("a fine-tuning keeps the grasp choice of the policy it starts from; "
                           "choose grasps for a new residual only (no --init)")
        grasp_choice = init_doc.get("grasp_choice")
    out = Path(out)
    folder = _folder(out)
    b = BUDGETS[budget]
    rows, pre_task = None, None
    focus_doc: dict[str, Any] | None = None
    rows_per_cell: dict[str, int] | None = None
    if gate_focus:
        if focus:
            raise SimError("focus and gate_focus both allocate the rows; give one")
        from studio.policies.checkpoint import gate_on

        on = None if init is None else gate_on(init_doc.get("gate"), str(init))
        if on is None or any("/" in n for n in on):
            raise SimError("gate_focus fine-tunes a residual whose gate lists instances; "
                           f"{'no --init' if init is None else 'its init has none'}")
        from studio.policies.place import task_for

        pre_task = task_for(design, TaskConfig(level=level))
        names = list(pre_task.scene.names)
        rows = gate_rows(names, on, b.envs_per_instance)
        focus_doc = {"gate_on": on, "rows_per_instance": dict(zip(names, rows))}
    if grasp_choice is not None:
        if base == "none":
            raise SimError("a grasp choice picks a script's grasps; a policy with base 'none' "
                           "has no script")
        from studio.policies.residual import chosen_grasps

        chosen_grasps(grasp_choice)  # its shape, before anything trains
    if focus:
        if base == "none":
            raise SimError("focus allocates rows by a script's failures; a policy with base "
                           "'none' has no script")
        from studio.policies.place import task_for
        from studio.policies.residual import base_policy
        from studio.task.metric import evaluate

        pre_task = task_for(design, TaskConfig(level=level))
        cells = level == "poses"
        goals = FOCUS_CELL_GOALS if cells else FOCUS_GOALS
        pre = evaluate(pre_task, base_policy(base, pre_task, grasp_choice), goals=goals,
                       seed=FOCUS_SEED)
        focus_doc = {"seed": FOCUS_SEED, "goals": goals, "floor": FOCUS_FLOOR}
        if cells:
            # Per cell: an instance's poses have grasps of their own, so the rows go to the
            # (instance, pose) cells the script fails, each row keeping its pose.
            from studio.task.metric import cell_goal_scores

            per_cell = {k: float(np.mean(v)) for k, v in
                        cell_goal_scores(pre_task, pre.per_instance_goal).items()}
            # The budget's rows, or one per cell where it has fewer (the tiny budget).
            counts = focus_rows(per_cell, b.envs_per_instance,
                                total=max(len(per_cell),
                                          b.envs_per_instance * len(pre_task.scene.names)))
            rows_per_cell = dict(zip(per_cell, counts))
            focus_doc.update({"base_per_cell": {k: round(v, 2) for k, v in per_cell.items()},
                              "rows_per_cell": rows_per_cell})
        else:
            rows = focus_rows(pre.per_instance, b.envs_per_instance)
            focus_doc.update({"base_per_instance": {k: round(float(v), 2)
                                                    for k, v in pre.per_instance.items()},
                              "rows_per_instance": dict(zip(pre.per_instance, rows))})
    task, env = make_env(design, b.envs_per_instance, seed, base, TaskConfig(level=level),
                          scale, rows, task=pre_task, grasp_choice=grasp_choice,
                          rows_per_cell=rows_per_cell)
    n_rows = (sum(rows_per_cell.values()) if rows_per_cell is not None
              else sum(rows) if rows is not None
              else b.envs_per_instance * len(task.scene.names))
    config = replace(ppo or default_ppo(base, task.layout, b.total_steps, n_rows,
                                        fine_tune=init is not None, noise=noise),
                     total_steps=b.total_steps, seed=seed)
    meta = {"design": design.to_json(), "budget": budget, "seed": seed,
            "init": None if init is None else portable_ref(init, Path(out).parent),
            "ppo": asdict(config),
            "envs_per_instance": b.envs_per_instance, "checkpoint_every": b.checkpoint_every,
            "eval_every": b.eval_every, "eval_goals": b.eval_goals,
            "base": base, "residual_scale": scale if base != "none" else None,
            "level": task.config.level, "focus": focus_doc, "grasp_choice": grasp_choice}
    meta["layout"] = task.layout.to_json()
    meta["metric_version"] = task.config.metric_version
    init_model = None
    if init is not None:
        from studio.policies.checkpoint import load_ppo_model

        init_model = load_ppo_model(init, task.layout, base)
    folder.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(folder / "config.json", (json.dumps(meta, indent=2) + "\n").encode())
    state = new_state(task.layout.obs_dim, task.layout.act_dim, config, init_model)
    return _run(task, env, config, state, folder, out, meta, b, progress_fn,
                should_stop)


def untrained_residual(design: HandDesign, out: str | Path, level: str = "grasp",
                       seed: int = 0) -> Path:
    """Write a residual policy of `design` that has not trained: its actor's last layer is 0
    (`RESIDUAL_ACTOR_GAIN`), so it plays the design's scripted grasp exactly, with the
    exploration noise and units a new residual starts from. The seed of a search from a
    design with no current expert: its chains fine-tune from the script, not from a policy
    scored under an older metric. Atomic; its training record has 0 steps."""
    from studio.policies.checkpoint import save_ppo_policy
    from studio.policies.networks import ActorCritic
    from studio.policies.place import task_for
    from studio.policies.residual import RESIDUAL_SCALE
    from studio.task.definition import TaskConfig

    task = task_for(design, TaskConfig(level=level))
    c = default_ppo(DEFAULT_BASE, task.layout)
    with torch.random.fork_rng():  # its critic's start is the seed's; the caller's RNG stays
        torch.manual_seed(seed)
        model = ActorCritic(task.layout.obs_dim, task.layout.act_dim, c.hidden,
                            c.init_log_std, c.actor_gain, c.act_unit)
    return save_ppo_policy(out, model, task.layout.to_json(), design=design.to_json(),
                           training={"steps": 0, "wall_s": 0.0, "budget": None, "seed": seed,
                                     "init": None, "untrained": True,
                                     "metric_version": task.config.metric_version},
                           base=DEFAULT_BASE, residual_scale=dict(RESIDUAL_SCALE))


def resume(folder: str | Path, *, progress_fn: ProgressFn | None = None,
           should_stop: Callable[[], bool] | None = None) -> TrainResult:
    """Continue a stopped training from its folder's last checkpoint."""
    folder = Path(folder)
    cfg_path, state_path = folder / "config.json", folder / "state.pt"
    if not cfg_path.exists() or not state_path.exists():
        raise SimError(f"{str(folder)!r} is not a training folder: it needs config.json and "
                       f"state.pt (written by `studio train`)")
    meta = read_train_config(folder)
    doc = load_state(state_path)  # before anything is built: a bad state is refused at once
    try:
        design = HandDesign.from_json(meta["design"])
        ppo = meta["ppo"]
        config = PPOConfig(**{**ppo, "hidden": tuple(ppo["hidden"]),
                              "lr_range": tuple(ppo["lr_range"]),
                              **{k: tuple(ppo[k]) for k in ("init_log_std", "act_unit")
                                 if isinstance(ppo.get(k), list)}})
        for key in ("seed", "envs_per_instance", "checkpoint_every", "eval_every",
                    "eval_goals"):
            check_count(meta, key)
        b = Budget(int(meta["envs_per_instance"]), config.total_steps,
                   int(meta["checkpoint_every"]), int(meta.get("eval_every", 0)),
                   int(meta.get("eval_goals", 4)))
    except StudioError as exc:
        raise SimError(f"{str(cfg_path)!r}: {exc}; start the training again") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise SimError(f"{str(cfg_path)!r} is not a training config written by `studio "
                       f"train`: {type(exc).__name__} {short(str(exc), 80)}") from None
    from studio.task.definition import TaskConfig

    task, env = make_env(design, b.envs_per_instance, meta["seed"], meta.get("base", "none"),
                          TaskConfig(level=meta.get("level", "grasp")),
                          meta.get("residual_scale"), focus_counts(meta, cfg_path),
                          grasp_choice=meta.get("grasp_choice"),
                          rows_per_cell=focus_cells(meta, cfg_path))
    # The saved tensors fit the config's network (caps, shapes) before it is built.
    check_shapes(doc["model"], actor_critic_shapes(task.layout.obs_dim, task.layout.act_dim,
                                                   config.hidden),
                 f"training state {str(state_path)!r}",
                 f"an actor-critic {task.layout.obs_dim} -> {list(config.hidden)} -> "
                 f"{task.layout.act_dim}", optional=frozenset(ActorCritic.OPTIONAL_BUFFERS))
    state = new_state(task.layout.obs_dim, task.layout.act_dim, config)
    try:
        state.model.load_state_dict(doc["model"])
        state.optimizer.load_state_dict(doc["optimizer"])
        torch.set_rng_state(doc["torch_rng"])
    except Exception as exc:  # noqa: BLE001 - any state that does not fit is one clear error
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SimError(f"training state {str(state_path)!r} does not fit this training: "
                       f"{first}; start the training again") from None
    state.lr, state.iteration, state.steps = doc["lr"], doc["iteration"], doc["steps"]
    state.wall_s, state.curve = doc["wall_s"], doc["curve"]
    # A resumed env starts fresh episodes from a seed advanced by the iteration count.
    inner = getattr(env, "env", env)  # a ResidualEnv's TaskEnv
    inner.seed = int(meta["seed"]) + 7919 * state.iteration
    out = folder.with_name(folder.name.removesuffix(".train"))
    return _run(task, env, config, state, folder, out, meta, b, progress_fn,
                should_stop)


def _run(task, env, config, state, folder, out, meta, b, progress_fn, should_stop
         ) -> TrainResult:
    def due(st: TrainState) -> bool:
        if b.eval_every <= 0:
            return False
        done = [m["global_step"] for m in st.curve if "eval/auc" in m]
        return not done or st.steps - max(done) >= b.eval_every or \
            (st.steps >= config.total_steps and max(done) < st.steps)

    script: list[Any] = []  # the base's scores on the curve's episodes, measured once

    def point(st: TrainState) -> dict[str, float]:
        if not script:
            script.append(script_point(task, meta, b.eval_goals))
        return evaluate_point(task, st.model, meta, st.steps, b.eval_goals, script[0])

    def on_iter(st: TrainState) -> None:
        if due(st):
            st.curve[-1].update(point(st))
        if st.iteration % b.checkpoint_every == 0:
            _save(st, folder, out, meta)

    if b.eval_every > 0 and not state.curve:
        # The start of the curve: the untrained policy (a residual's is its base).
        state.curve.append(point(state))
    state = train(env, config, state, progress_fn=progress_fn, on_iteration=on_iter,
                  should_stop=should_stop)
    _save(state, folder, out, meta)
    env.close()
    return TrainResult(out, folder, state.steps, state.wall_s, state.curve)



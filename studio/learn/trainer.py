"""Train an expert policy for a design: budgets, checkpoints as it goes, resume, learning curve.

A training lives in a folder `<out>.train/` beside the policy file `<out>`:
`state.pt` (weights, normalizer, optimizer, counters, RNG; written atomically every few
iterations), `config.json`, `curve.csv` and `curve.png` (the learning curve). The policy file
is written when training ends and at every checkpoint, so a stopped training leaves a usable
policy. `resume(folder)` continues where the last checkpoint stopped.
"""

from __future__ import annotations

import io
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
from studio.learn.ppo import PPOConfig, TrainState, new_state, train
from studio.policies.networks import ActorCritic
from studio.policies.residual import DEFAULT_BASE
from studio.policies.sizes import actor_critic_shapes, check_shapes
from studio.progress import Progress, ProgressFn
from studio.text import check_text, short

__all__ = ["BUDGETS", "FOCUS_CELL_GOALS", "FOCUS_FLOOR", "FOCUS_GOALS", "FOCUS_SEED",
           "STATE_FORMAT", "Budget", "ThresholdResult", "TrainResult", "cell_rows", "default_ppo",
           "focus_rows", "load_state", "measure_throughput", "read_train_config", "resume",
           "train_design", "train_to_threshold", "untrained_residual"]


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


FOCUS_SEED = 2003
"""Episode seed of the script's pre-evaluation that `focus` allocates rows by (no report or
gate uses it)."""
FOCUS_GOALS = 2
"""Goals per instance and force level of that pre-evaluation (18 x 11 x 2 = 396 episodes)."""
FOCUS_CELL_GOALS = 8
"""Goals of that pre-evaluation at level `poses`, where rows go to cells (instance and goal
pose): 2 per pose (18 x 11 x 8 = 1,584 episodes)."""
FOCUS_FLOOR = 0.25
"""Row weight of an instance its script always solves; one it never solves weighs
FOCUS_FLOOR + 1 (5x). Every instance keeps rows, so the policy still sees all of them."""


def focus_rows(per_instance: dict[str, float], envs_per_instance: int,
               total: int | None = None) -> list[int]:
    """Env rows per instance, in `per_instance`'s order, for a residual training that spends
    its samples where its script fails: weight FOCUS_FLOOR + (1 - M_i / 100) from the
    script's M_i [%], the same total as `envs_per_instance` rows each (or `total`), at
    least 1 each. At level `poses` the keys are cells (instance and goal pose)."""
    m = np.array([float(v) for v in per_instance.values()])
    total = envs_per_instance * len(m) if total is None else int(total)
    w = FOCUS_FLOOR + 1.0 - np.clip(m, 0.0, 100.0) / 100.0
    rows = np.maximum(1, np.floor(total * w / w.sum())).astype(int)
    order = np.argsort(-(total * w / w.sum() - rows))  # largest remainders first
    for k in range(total - int(rows.sum())):
        rows[order[k % len(rows)]] += 1
    return [int(r) for r in rows]


def gate_rows(names: list[str], on: list[str], envs_per_instance: int) -> list[int]:
    """Env rows per instance, in `names`' order, for fine-tuning a gated residual where its
    gate has the correction on: one row on each other instance (it plays its script there,
    so what it learns there is thrown away), the rest of `envs_per_instance` rows each shared
    evenly by the `on` instances (largest first on a remainder: the earliest)."""
    total, keep = envs_per_instance * len(names), [n in set(on) for n in names]
    if not any(keep):
        raise SimError("the gate has the correction on nowhere: fine-tuning cannot change what "
                       "the policy plays")
    off = len(names) - sum(keep)
    share, extra = divmod(total - off, sum(keep))
    rows, k = [], 0
    for on_here in keep:
        rows.append(share + (1 if k < extra else 0) if on_here else 1)
        k += on_here
    return rows


def cell_rows(task: Any, rows_per_cell: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Env rows of a training focused per cell (level `poses`): (scene instance index, goal
    pose index) per row, from {`instance/pose`: rows} (`cell_goal_scores`' cells). A cell
    that stands for several poses (cross3d's axis-aligned three, the sphere's four) cycles
    its rows through them, so every pose keeps its goal position."""
    from studio.task.poses import POSES, pose_classes

    instance: list[int] = []
    poses: list[int] = []
    for cell, n in rows_per_cell.items():
        name, _, pose = cell.partition("/")
        if name not in task.scene.names or pose not in POSES or int(n) < 1:
            raise SimError(f"focus cell {cell!r} with {n!r} rows: need INSTANCE/POSE of this "
                           f"task ({', '.join(POSES)}) and at least 1 row")
        k = task.scene.index(name)
        classes = pose_classes(task.pose_quat[k])
        members = [p for p in range(len(POSES)) if classes[p] == POSES.index(pose)]
        if not members:
            raise SimError(f"focus cell {cell!r}: {pose!r} is not a pose its goal tells apart")
        instance += [k] * int(n)
        poses += [members[j % len(members)] for j in range(int(n))]
    return np.array(instance, dtype=int), np.array(poses, dtype=int)


def _make_env(design: HandDesign, envs_per_instance: int, seed: int, base: str = "none",
              task_config: Any = None, residual_scale: dict[str, float] | None = None,
              rows_per_instance: list[int] | None = None, task: Any = None,
              grasp_choice: dict[str, Any] | None = None,
              rows_per_cell: dict[str, int] | None = None):
    """The task and the env PPO trains on: a TaskEnv, wrapped as a ResidualEnv for a base.
    `rows_per_instance` (one count per instance) replaces `envs_per_instance` rows each;
    `rows_per_cell` (level `poses`: {`instance/pose`: rows}, `cell_rows`) fixes each row's
    goal pose as well; `task`, if given, is `design`'s task at `task_config` already built
    (not built again); `grasp_choice` (a `studio.learn.grasp_choice` record) sets the base
    script's grasps."""
    from studio.policies.place import task_for
    from studio.policies.residual import ResidualEnv, base_policy, scale_vector
    from studio.task.env import TaskEnv

    if task is None:
        task = task_for(design, task_config)
    n_inst = len(task.scene.names)
    row_pose = None
    if rows_per_cell is not None:
        instance, row_pose = cell_rows(task, rows_per_cell)
        rows = len(instance)
    elif rows_per_instance is None:
        rows = n_inst * envs_per_instance
        instance = np.arange(rows) % n_inst
    else:
        if len(rows_per_instance) != n_inst or min(rows_per_instance) < 1:
            raise SimError(f"rows_per_instance needs {n_inst} counts of at least 1, got "
                           f"{rows_per_instance!r}")
        instance = np.repeat(np.arange(n_inst), rows_per_instance)
        rows = len(instance)
    # Constant forces spread evenly over the range the metric scores, [0, force_max] N
    # (random direction per episode).
    force = np.linspace(0.0, task.config.force_max, rows)[
        np.random.default_rng(seed).permutation(rows)]
    env: Any = TaskEnv(task, instance, force, seed=seed, poses=row_pose)
    if base != "none":
        env = ResidualEnv(env, base_policy(base, task, grasp_choice),
                          scale_vector(task.layout, residual_scale))
    return task, env


RESIDUAL_MEAN_COEF = 0.0
"""`PPOConfig.mean_coef` of a residual by default: none. The pull made v3's residual inert
and stops the gains the gate would keep (measured: docs/policies.md#the-residual-recipe)."""
RESIDUAL_CRITIC_WARMUP = 30
"""Iterations a new residual trains its critic alone (`PPOConfig.critic_warmup`), at most a
tenth of the training: before the critic has learned, its advantages are noise
(docs/policies.md#the-residual-recipe)."""


def default_ppo(base: str, layout: Any, total_steps: int | None = None,
                rows: int | None = None, fine_tune: bool = False) -> PPOConfig:
    """PPO settings of a training: a residual policy starts at its base exactly (zero actor
    output) with the residual's exploration noise per action block, its network's output in
    units of that noise (`ActorCritic`'s act_unit, log std 0), an L2 pull of the correction
    toward the script (RESIDUAL_MEAN_COEF) and, when new (not `fine_tune`) and `total_steps`
    and `rows` are given, a critic warm-up of RESIDUAL_CRITIC_WARMUP iterations (at most a
    tenth of them)."""
    from studio.policies.residual import RESIDUAL_ACTOR_GAIN, init_act_unit

    if base == "none":
        return PPOConfig()
    warmup = 0
    if total_steps is not None and rows and not fine_tune:
        iterations = total_steps // (rows * PPOConfig.rollout_steps)
        warmup = min(RESIDUAL_CRITIC_WARMUP, iterations // 10)
    return PPOConfig(init_log_std=0.0, act_unit=init_act_unit(layout),
                     actor_gain=RESIDUAL_ACTOR_GAIN, mean_coef=RESIDUAL_MEAN_COEF,
                     critic_warmup=warmup)


STATE_FORMAT = "dash-train-state"
"""Value of the `format` key of a training folder's `state.pt`."""
STATE_VERSION = 1
_STATE_KEYS = ("model", "optimizer", "lr", "iteration", "steps", "wall_s", "curve", "torch_rng")


def load_state(path: Path) -> dict[str, Any]:
    """Read a `state.pt` safely (`weights_only=True`: tensors and plain values, never code)
    and check its shape; anything else is one SimError that says to restart the training."""
    restart = ("; it cannot be resumed: start the training again with `studio train "
               "--design ...`")
    try:
        from studio.policies.checkpoint import load_plain

        doc = load_plain(path)
    except Exception as exc:  # noqa: BLE001 - whatever the bytes are, refuse them whole
        from studio.policies.checkpoint import load_failure

        raise SimError(f"training state {str(path)!r} is unreadable: {load_failure(exc)}"
                       f"{restart}") from None
    if not isinstance(doc, dict):
        raise SimError(f"training state {str(path)!r} is not a training state (a "
                       f"{type(doc).__name__}){restart}")
    # Files of the first version carry no format key; their content is the same.
    if doc.get("format", STATE_FORMAT) != STATE_FORMAT or \
            doc.get("version", STATE_VERSION) != STATE_VERSION:
        raise SimError(f"training state {str(path)!r} has format {doc.get('format')!r} "
                       f"version {doc.get('version')!r}; this studio reads {STATE_FORMAT!r} "
                       f"version {STATE_VERSION}{restart}")
    missing = [k for k in _STATE_KEYS if k not in doc]
    ok = not missing and isinstance(doc["model"], dict) and isinstance(doc["optimizer"], dict) \
        and isinstance(doc["torch_rng"], torch.Tensor) and isinstance(doc["curve"], list) \
        and all(isinstance(doc[k], (int, float)) and not isinstance(doc[k], bool)
                for k in ("lr", "iteration", "steps", "wall_s"))
    if not ok:
        what = f"lacks {missing[0]!r}" if missing else "has entries of the wrong type"
        raise SimError(f"training state {str(path)!r} {what}{restart}")
    return doc


def read_train_config(folder: Path) -> dict[str, Any]:
    """A training folder's config.json (SimError if it is not one `studio train` wrote)."""
    path = Path(folder) / "config.json"
    try:
        meta = json.loads(path.read_bytes())
        int(meta["ppo"]["total_steps"])
    except (OSError, ValueError, KeyError, TypeError, IndexError, RecursionError):
        raise SimError(f"{str(path)!r} is not the config.json of a training written by "
                       f"`studio train`") from None
    check_text(meta, str(path), SimError)
    return dict(meta)


def _save(state: TrainState, folder: Path, out: Path, meta: dict[str, Any]) -> None:
    from studio.policies.checkpoint import save_ppo_policy

    buf = io.BytesIO()
    # Tensors and plain values only: read back with torch.load(weights_only=True).
    torch.save({"format": STATE_FORMAT, "version": STATE_VERSION,
                "model": state.model.state_dict(), "optimizer": state.optimizer.state_dict(),
                "lr": float(state.lr), "iteration": int(state.iteration),
                "steps": int(state.steps), "wall_s": float(state.wall_s),
                "curve": [{k: float(v) for k, v in m.items()} for m in state.curve],
                "torch_rng": torch.get_rng_state()}, buf)
    write_bytes_atomic(folder / "state.pt", buf.getvalue())
    write_curve(state.curve, folder)
    save_ppo_policy(out, state.model, meta["layout"], design=meta["design"],
                    training={"steps": state.steps, "wall_s": round(state.wall_s, 1),
                              "budget": meta["budget"], "seed": meta["seed"],
                              "init": meta.get("init"),
                              "metric_version": meta.get("metric_version")},
                    base=meta.get("base", "none"), residual_scale=meta.get("residual_scale"),
                    **({"grasp_choice": meta["grasp_choice"]} if meta.get("grasp_choice")
                       else {}))


def write_curve(curve: list[dict[str, float]], folder: Path) -> None:
    """The learning curve as CSV and PNG (success rate and return against steps)."""
    import pandas as pd

    if not curve:
        return
    df = pd.DataFrame(curve)
    write_bytes_atomic(folder / "curve.csv", df.to_csv(index=False).encode())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = df.dropna(subset=["eval/auc"]) if "eval/auc" in df else df.iloc[:0]
    paired = "eval/vs_script" in evals and evals["eval/vs_script"].notna().any()
    panels = 2 + bool(len(evals)) + bool(paired)
    fig, ax = plt.subplots(1, panels, figsize=(4.4 * panels, 3.2))
    train_rows = df.dropna(subset=["charts/success_rate"]) if "charts/success_rate" in df \
        else df.iloc[:0]
    ax[0].plot(train_rows["global_step"], train_rows["charts/success_rate"], color="tab:blue")
    ax[0].set(xlabel="policy steps", ylabel="success rate (training rows)", ylim=(0, 1))
    ax[1].plot(train_rows["global_step"], train_rows["charts/episodic_return"],
               color="tab:orange")
    ax[1].set(xlabel="policy steps", ylabel="episodic return")
    if len(evals):
        ax[2].errorbar(evals["global_step"], evals["eval/auc"], yerr=evals["eval/auc_se"],
                       color="tab:green", marker="o", capsize=3)
        ax[2].set(xlabel="policy steps", ylabel="M [%] (deterministic, +- SE)", ylim=(0, 100))
    if paired:
        rows = evals.dropna(subset=["eval/vs_script"])
        ax[3].axhline(0.0, color="grey", lw=1)
        ax[3].errorbar(rows["global_step"], rows["eval/vs_script"],
                       yerr=rows["eval/vs_script_se"].fillna(0.0), color="tab:purple",
                       marker="o", capsize=3)
        ax[3].set(xlabel="policy steps", ylabel="M - M(script) [points] (+- paired SE)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    write_bytes_atomic(folder / "curve.png", buf.getvalue())


def train_design(design: HandDesign, out: str | Path, budget: str = "quick", *,
                 init: str | Path | None = None, seed: int = 0,
                 progress_fn: ProgressFn | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 ppo: PPOConfig | None = None, base: str = DEFAULT_BASE,
                 level: str = "grasp", residual_scale: dict[str, float] | None = None,
                 focus: bool = False, grasp_choice: dict[str, Any] | None = None,
                 gate_focus: bool = False) -> TrainResult:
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
    task, env = _make_env(design, b.envs_per_instance, seed, base, TaskConfig(level=level),
                          scale, rows, task=pre_task, grasp_choice=grasp_choice,
                          rows_per_cell=rows_per_cell)
    n_rows = (sum(rows_per_cell.values()) if rows_per_cell is not None
              else sum(rows) if rows is not None
              else b.envs_per_instance * len(task.scene.names))
    config = replace(ppo or default_ppo(base, task.layout, b.total_steps, n_rows,
                                        fine_tune=init is not None),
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
            _check_count(meta, key)
        b = Budget(int(meta["envs_per_instance"]), config.total_steps,
                   int(meta["checkpoint_every"]), int(meta.get("eval_every", 0)),
                   int(meta.get("eval_goals", 4)))
    except StudioError as exc:
        raise SimError(f"{str(cfg_path)!r}: {exc}; start the training again") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise SimError(f"{str(cfg_path)!r} is not a training config written by `studio "
                       f"train`: {type(exc).__name__} {short(str(exc), 80)}") from None
    from studio.task.definition import TaskConfig

    task, env = _make_env(design, b.envs_per_instance, meta["seed"], meta.get("base", "none"),
                          TaskConfig(level=meta.get("level", "grasp")),
                          meta.get("residual_scale"), _focus_counts(meta, cfg_path),
                          grasp_choice=meta.get("grasp_choice"),
                          rows_per_cell=_focus_cells(meta, cfg_path))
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


def _check_count(meta: dict[str, Any], key: str) -> None:
    """A training config's `key` (if present; `seed` any integer, the others >= 0)."""
    if key not in meta and key in ("eval_every", "eval_goals"):
        return
    value, low = meta[key], None if key == "seed" else 0
    if isinstance(value, bool) or not isinstance(value, int) or (low is not None and
                                                                 value < low):
        floor = "" if low is None else f" >= {low}"
        raise SimError(f"{key!r} = {short(value)}; allowed: an integer{floor}")


def _focus_cells(meta: dict[str, Any], cfg_path: Path) -> dict[str, int] | None:
    """The rows per cell a training focused per cell recorded (None: not per cell)."""
    focus = meta.get("focus")
    if not isinstance(focus, dict) or "rows_per_cell" not in focus:
        return None
    try:
        return {str(k): int(v) for k, v in focus["rows_per_cell"].items()}
    except (TypeError, ValueError, AttributeError):
        raise SimError(f"{str(cfg_path)!r}: its focus record's rows_per_cell is not "
                       f"{{cell: rows}}; start the training again") from None


def _focus_counts(meta: dict[str, Any], cfg_path: Path) -> list[int] | None:
    """The rows per instance a focused training recorded (None: even rows, or per cell)."""
    focus = meta.get("focus")
    if focus is None or (isinstance(focus, dict) and "rows_per_cell" in focus):
        return None
    try:
        counts = [int(v) for v in focus["rows_per_instance"].values()]
    except (KeyError, TypeError, ValueError, AttributeError):
        raise SimError(f"{str(cfg_path)!r}: its focus record lacks rows_per_instance; start "
                       f"the training again") from None
    return counts


EVAL_SEED = 0
"""Episode seed of the learning curve's evaluations (one seed: the points are paired)."""


def evaluate_point(task: Any, model: Any, meta: dict[str, Any], steps: int,
                   goals: int, script: Any = None) -> dict[str, float]:
    """M of the training's deterministic policy now, as a learning-curve row; with `script`
    (the base's Evaluation on the same episodes, `script_point`) also M - M(script) and its
    paired SE (`eval/vs_script`, `eval/vs_script_se`)."""
    from studio.policies.checkpoint import PPOPolicy
    from studio.task.metric import evaluate, paired_difference

    doc = {"base": meta.get("base", "none"), "residual_scale": meta.get("residual_scale"),
           "grasp_choice": meta.get("grasp_choice")}
    ev = evaluate(task, PPOPolicy(task.layout, model, doc, task), goals=goals, seed=EVAL_SEED)
    row = {"global_step": float(steps), "eval/auc": float(ev.auc),
           "eval/auc_se": float(ev.auc_se), "eval/success_at_zero": float(ev.success_at_zero)}
    if script is not None:
        d = paired_difference(script, ev)
        row["eval/vs_script"] = float(d["diff"])
        row["eval/vs_script_se"] = float(d["diff_se"] if d["diff_se"] is not None else "nan")
    return row


def script_point(task: Any, meta: dict[str, Any], goals: int) -> Any:
    """The base controller's Evaluation on the learning curve's episodes (None without a
    base), so each curve point of a residual is paired with its script: the planner's, even
    when the training has a grasp choice, so a curve shows what the policy (choice included)
    adds over the script it is reported against."""
    from studio.policies.residual import base_policy
    from studio.task.metric import evaluate

    base = base_policy(meta.get("base", "none"), task)
    return None if base is None else evaluate(task, base, goals=goals, seed=EVAL_SEED)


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


def measure_throughput(design: HandDesign, budget: str = "standard", iterations: int = 2,
                       seed: int = 0) -> dict[str, float]:
    """Training throughput of a new residual training of `design` on `budget`'s rows: PPO run
    for `iterations` iterations after one warm-up iteration; policy steps/s of the whole loop
    (rollout, scripted base, observations, update) and of its rollout alone."""
    import time

    if budget not in BUDGETS:
        raise SimError(f"budget {budget!r} is unknown; allowed: {', '.join(BUDGETS)}")
    b = BUDGETS[budget]
    task, env = _make_env(design, b.envs_per_instance, seed, DEFAULT_BASE)
    per_it = len(task.scene.names) * b.envs_per_instance * PPOConfig.rollout_steps
    config = replace(default_ppo(DEFAULT_BASE, task.layout), total_steps=per_it, seed=seed)
    state = new_state(task.layout.obs_dim, task.layout.act_dim, config)
    state = train(env, config, state)  # warm-up: thread pools, torch kernels, grasp trials
    t0 = time.perf_counter()
    state = train(env, replace(config, total_steps=per_it * (1 + iterations)), state)
    wall = time.perf_counter() - t0
    env.close()
    rollout = sum(per_it / m["charts/steps_per_s"] for m in state.curve[1:])
    return {"training_steps_per_s": round(per_it * iterations / wall, 1),
            "training_rollout_steps_per_s": round(per_it * iterations / rollout, 1),
            "training_rollout_share": round(rollout / wall, 3),
            "training_rows": float(len(task.scene.names) * b.envs_per_instance),
            "training_iterations": float(iterations)}


@dataclass
class ThresholdResult:
    """What `train_to_threshold` measured."""

    reached: bool
    """Whether M reached q within the step limit."""
    steps: int
    """Training steps at the first evaluation with M >= q (else the steps trained)."""
    wall_s: float
    """Wall time, evaluations included [s]."""
    history: list[dict[str, float]]
    """Every evaluation: {"steps", "auc", "success_at_zero"}."""


def train_to_threshold(design: HandDesign, q: float, *, check_every: int = 72_000,
                       max_steps: int = 1_500_000, eval_goals: int = 4, seed: int = 0,
                       envs_per_instance: int | None = None, base: str = DEFAULT_BASE,
                       progress_fn: ProgressFn | None = None
                       ) -> ThresholdResult:
    """Train a fresh policy for `design` until its M reaches `q` [%] (the transfer benchmark's
    from-scratch side): PPO as in `train_design` with the `stone` budget's rows, scored by
    `studio.task.metric.evaluate(goals=eval_goals, seed=seed)` before training and every
    `check_every` steps, stopped at the first score >= q or after `max_steps`."""
    import time

    from studio.policies.checkpoint import PPOPolicy
    from studio.policies.residual import RESIDUAL_SCALE
    from studio.task.auc import passes_q
    from studio.task.metric import evaluate

    t0 = time.perf_counter()
    rows = envs_per_instance or BUDGETS["stone"].envs_per_instance
    task, env = _make_env(design, rows, seed, base)
    config = replace(default_ppo(base, task.layout, max_steps, rows * len(task.scene.names)),
                     total_steps=max_steps, seed=seed)
    state = new_state(task.layout.obs_dim, task.layout.act_dim, config)
    doc = {"base": base, "residual_scale": dict(RESIDUAL_SCALE)}
    history: list[dict[str, float]] = []

    def score() -> bool:
        ev = evaluate(task, PPOPolicy(task.layout, state.model, doc, task),
                      goals=eval_goals, seed=seed)
        history.append({"steps": float(state.steps), "auc": float(ev.auc),
                        "success_at_zero": float(ev.success_at_zero)})
        if progress_fn is not None:
            progress_fn(Progress(state.steps, max_steps, "steps",
                                 {"threshold/auc": float(ev.auc),
                                  "threshold/success_at_zero": float(ev.success_at_zero)},
                                 f"M {ev.auc:.1f} % at {state.steps} steps (q {q:g} %)"))
        return passes_q(ev.auc, q)

    done = {"flag": score()}
    last = {"steps": 0}

    def on_iter(st: TrainState) -> None:
        if st.steps - last["steps"] >= check_every or st.steps >= max_steps:
            last["steps"] = st.steps
            done["flag"] = score()

    if not done["flag"]:
        state = train(env, config, state, on_iteration=on_iter, should_stop=lambda: done["flag"])
    env.close()
    return ThresholdResult(done["flag"], int(history[-1]["steps"]),
                           time.perf_counter() - t0, history)

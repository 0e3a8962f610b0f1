"""Task stepping benchmark: a torch MLP policy in the loop against raw batched MuJoCo stepping.

Both sides step the same 18 compiled instance models with the same substeps on the same
threads, measured in one run: the policy side runs `TaskEnv.step(policy.act(obs))` and
records its controls; the raw side replays those controls open loop through a bare
`BatchedSim` from the same states, so both do identical physics and the ratio measures only
what the task adds (observations, action mapping, rewards, the MLP). Rounds alternate so a
busy shared machine slows both sides alike; `ratio` is the median over rounds of
raw time / policy time (1.0: the policy loop costs nothing on top of the physics).
`training_steps_per_s` is a
new residual training (PPO over the scripted base, the standard budget's rows) timed over a
few iterations after a warm-up, beside the raw stepping (`training_vs_raw`).
`eval_wall_s` is one design's full metric evaluation (18 instances x 11 forces x
DEFAULT_GOALS, the default task) with `--eval-policy` (default the scripted grasp, whose
grasps and holds are the contacts a real score pays for; `mlp` is the same MLP), with its M
and `auc_se`.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from studio.design import resolve_design

__all__ = ["add_arguments", "measure", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--design", default="v5", help="preset or design file (default v5)")
    parser.add_argument("--envs", type=int, default=576,
                        help="simulations stepped together, spread over the 18 instances")
    parser.add_argument("--rounds", type=int, default=5, help="alternating measured rounds")
    parser.add_argument("--steps", type=int, default=10, help="control steps per round")
    parser.add_argument("--threads", type=int, default=2, help="physics threads (default 2)")
    parser.add_argument("--torch-threads", type=int, default=1,
                        help="torch intra-op threads for the policy (default 1)")
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256],
                        help="MLP hidden widths (default 256 256, a PPO policy's size)")
    parser.add_argument("--skip-eval", action="store_true",
                        help="do not time the full metric evaluation")
    parser.add_argument("--eval-policy", choices=("scripted", "mlp"), default="scripted",
                        help="policy of the timed full metric (default scripted)")
    parser.add_argument("--train-iters", type=int, default=2,
                        help="PPO iterations of the timed training (standard budget's rows, "
                             "after one warm-up iteration); 0 skips it")


def measure(design_ref: str = "v5", envs: int = 576, rounds: int = 5, steps: int = 10,
            threads: int = 2, torch_threads: int = 1, hidden: tuple[int, ...] = (256, 256),
            skip_eval: bool = False, eval_policy: str = "scripted",
            train_iters: int = 2) -> dict[str, Any]:
    """The figures `studio bench env --json` prints."""
    import torch

    from studio.policies.checkpoint import MLPPolicy
    from studio.policies.place import task_for
    from studio.task.backend import BatchedSim
    from studio.task.env import Task, TaskEnv
    from studio.task.metric import DEFAULT_GOALS, evaluate

    torch.set_num_threads(torch_threads)
    design = resolve_design(design_ref)
    t_build = time.perf_counter()
    task = task_for(design)
    build_s = time.perf_counter() - t_build
    n_inst = len(task.scene.instances)
    inst = np.repeat(np.arange(n_inst), -(-envs // n_inst))[:envs]  # contiguous per instance
    force = np.random.default_rng(0).uniform(0.0, 1.0, envs)
    policy = MLPPolicy(task.layout, tuple(hidden), seed=0)
    # The stepping rounds hold the force on from the first step (onset 0), so the raw replay
    # applies exactly the env's force; the timed full metric below uses the default task.
    from studio.task.definition import TaskConfig

    stepping = Task(task.scene, TaskConfig(force_onset_s=0.0), task.objects, design)
    env = TaskEnv(stepping, inst, force, seed=0, nthread=threads, auto_reset=False)
    raw = BatchedSim(task.scene.models, inst, task.nstep, threads)
    obs = env.observe()
    for _ in range(2):  # warm-up: thread pools, torch kernels
        obs = env.step(policy.act(obs)).obs
        raw.step(env._sim_ctrl, env._xfrc)
    t_policy = t_raw = diff = 0.0
    ratios = []
    for _ in range(rounds):
        raw.state[:] = env.sim.state
        xfrc = env._xfrc.copy()
        ctrls = []
        t0 = time.perf_counter()
        for _ in range(steps):
            obs = env.step(policy.act(obs)).obs
            ctrls.append(env._sim_ctrl.copy())
        dt_policy = time.perf_counter() - t0
        t0 = time.perf_counter()
        for c in ctrls:
            raw.step(c, xfrc)
        dt_raw = time.perf_counter() - t0
        t_policy, t_raw = t_policy + dt_policy, t_raw + dt_raw
        ratios.append(dt_raw / dt_policy)
        diff = max(diff, float(np.abs(raw.state - env.sim.state).max()))
    env.close()
    raw.close()
    n_steps = envs * steps * rounds
    doc: dict[str, Any] = {
        "policy_steps_per_s": round(n_steps / t_policy, 1),
        "raw_steps_per_s": round(n_steps / t_raw, 1),
        "ratio": round(float(np.median(ratios)), 4),
        "ratio_per_round": [round(r, 3) for r in ratios],
        "physics_steps_per_s": round(n_steps * task.nstep / t_raw, 1),
        "replay_max_diff": diff,
    }
    if train_iters > 0:
        from studio.learn.throughput import measure_throughput

        doc.update(measure_throughput(design, "standard", train_iters))
        doc["training_vs_raw"] = round(doc["training_steps_per_s"] / doc["raw_steps_per_s"], 3)
    if not skip_eval:
        if eval_policy == "scripted":
            from studio.policies.builtin import ScriptedPolicy

            ev = evaluate(task, ScriptedPolicy(task), nthread=threads)
        else:
            ev = evaluate(task, policy, nthread=threads)
        doc["eval_policy"] = eval_policy
        doc["eval_wall_s"] = round(ev.wall_s, 2)
        doc["eval_episodes"] = ev.episodes
        doc["eval_goals"] = DEFAULT_GOALS
        doc["eval_auc"] = round(ev.auc, 4)
        doc["eval_auc_se"] = round(ev.auc_se, 4)
    doc.update({
        "design": design.name, "envs": envs, "threads": threads, "torch_threads": torch_threads,
        "hidden": list(hidden), "obs_dim": task.layout.obs_dim, "act_dim": task.layout.act_dim,
        "substeps": task.nstep, "timestep_s": task.scene.models[0].opt.timestep,
        "control_dt_s": task.config.control_dt, "episode_s": task.config.episode_s,
        "build_s": round(build_s, 2), "cpus": os.cpu_count(),
        "metric_version": task.config.metric_version,
    })
    return doc


def run(args: argparse.Namespace) -> dict[str, Any]:
    return measure(args.design, args.envs, args.rounds, args.steps, args.threads,
                   args.torch_threads, tuple(args.hidden), args.skip_eval, args.eval_policy,
                   args.train_iters)

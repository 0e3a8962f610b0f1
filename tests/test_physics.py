"""The physics the shipped figures were measured on.

A MuJoCo release can move the metric: 4.2 changes how v3's wedge fingertips touch the
cross3d, and the shipped v3 expert scores 76.55 +- 1.12 there against the 78.24 measured on
4.1 (seed 0, 32 goals; docs/task-and-metric.md#physics-version). pyproject caps MuJoCo at
the measured minor version; these tests fail when the installed physics is not the one the
figures in docs/ and the shipped metric files were measured on.
"""

from __future__ import annotations

import tomllib
from importlib.metadata import version
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]


def test_the_installed_mujoco_is_in_the_measured_range():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    req = next(Requirement(d) for d in deps if Requirement(d).name == "mujoco")
    assert req.specifier.contains(version("mujoco")), (version("mujoco"), str(req))
    # A cap, not an open range: a newer minor release must be re-measured before it is let in.
    assert any(s.operator == "<" for s in req.specifier)


def test_a_sensitive_episode_set_plays_as_it_did_when_measured():
    """Scripted v3 on cross3d_1.25, 2 goals at 0, 15 and 30 N, seed 0: MuJoCo 4.1.0 holds it
    in 3 of 6 episodes under benchmark v3 (at 0 N both goals, at 15 N the first). Under
    benchmark v2 (0, 0.5, 1 N, goal region) the same set separated 4.1.0 (4 of 6 held) from
    4.2.0 (none): a release that moves these pins moves scores."""
    from studio.design import PRESETS
    from studio.policies.builtin import ScriptedPolicy
    from studio.task.env import Task
    from studio.task.metric import evaluate

    task = Task.for_design(PRESETS["v3"], objects=["cross3d"], scales=[1.25])
    ev = evaluate(task, ScriptedPolicy(task), goals=2, forces=[0.0, 15.0, 30.0], seed=0)
    assert ev.curve.success.tolist() == [1.0, 0.5, 0.0]
    assert ev.per_goal == (75.0, 25.0) and ev.auc == 50.0

"""The evaluation's time left: from the work actually simulated (control steps weighted by
their rows), "estimating" until there is a rate, and within 30 % of the true end once a
quarter of the time has passed, on recorded runs replayed on a fake clock."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from studio.ui.eta import Eta, Plan

TRACES = json.loads((Path(__file__).parent / "data" / "eval_step_times.json").read_text())
V3_GRASP = Plan(shared=75, left=50, bisections=5)  # 31 levels: ceil(log2(30)) = 5


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_the_plan_weighs_each_step_by_its_rows():
    p = V3_GRASP
    assert p.steps == 75 + 6 * 50 == 375
    assert p.total == 75 + 2 * 50 + 5 * 50 == 425  # the end-level round runs 2 rows a unit
    assert p.work(75) == 75 and p.work(125) == 175 and p.work(375) == 425
    two = Plan(shared=75, left=50, bisections=5, batches=2)
    assert two.work(375 + 75) == 425 + 75 and two.total == 850


def test_the_plan_of_an_evaluation_is_its_sweeps():
    from studio.design import PRESETS
    from studio.policies.factory import make_policy
    from studio.task.definition import TaskConfig
    from studio.task.env import Task
    from studio.ui.eta import plan

    task = Task.for_design(PRESETS["v5"], TaskConfig(level="grasp"))
    assert plan(task, make_policy("scripted", task), goals=16) == V3_GRASP
    assert plan(task, make_policy("none", task), goals=16).shared in (0, 75)


def test_estimating_until_a_rate_then_a_worked_example():
    clock = Clock()
    eta = Eta(V3_GRASP, clock)
    clock.now = 3.0
    assert eta.text(10) == "estimating the time left"  # 10 of 425: under 5 %
    # The shared steps done (75 of 425) in 15 s: 350 more at 0.2 s each is 70 s.
    clock.now = 15.0
    assert eta.left_s(75) == pytest.approx(70.0)
    assert eta.text(75) == "18 %, about 70 s left"
    clock.now = 60.0
    assert eta.text(125) == "41 %, about 85 s left"  # 175 of 425 in 60 s
    assert eta.text(374).endswith("about 5 s left") and eta.fraction(375) == 0.99


@pytest.mark.parametrize("goals", ["4", "16"])
def test_recorded_runs_the_estimate_stays_within_30_percent_after_a_quarter(goals):
    run = TRACES["runs"][goals]
    end, times = run["end_s"], run["steps_s"]
    clock = Clock()
    eta = Eta(V3_GRASP, clock)
    worst = 0.0
    for steps, t in enumerate(times, start=1):
        clock.now = t
        left = eta.left_s(steps)
        if t < 0.25 * end:
            continue
        assert left is not None
        worst = max(worst, abs(t + left - end) / end)
    assert worst < 0.30, worst
    # Steps counted alike (the end-level round's two rows a unit not weighed) are further
    # off: they promised the end 30-35 % too late at a third of the time.
    naive = max(abs(t + t * (375 - s) / s - end) / end
                for s, t in enumerate(times, start=1) if t >= 0.25 * end)
    assert naive > worst

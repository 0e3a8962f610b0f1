"""Level `place` (the paper's pose 6): held starts, the set-down's success rule, the script."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import PRESETS
from studio.errors import SimError
from studio.task.definition import PLACE_DROP_MAX, PLACE_FORCE_ONSET_S, TaskConfig
from studio.task.env import Task, TaskEnv


@pytest.fixture(scope="module")
def place_task():
    from studio.policies.place import task_for

    return task_for(PRESETS["v5"], TaskConfig(level="place"), objects=["pen", "ring"],
                    scales=[1.0])


def _run(task, policy, force: float, n: int):
    with TaskEnv(task, np.arange(n) % len(task.scene.names), force,
                 auto_reset=False) as env:
        obs = env.observe()
        start_touch = env.touching.copy()
        for _ in range(task.config.episode_steps):
            out = env.step(policy.act(obs))
            obs = out.obs
        return env, out, start_touch


def test_the_place_level_has_its_own_rules_and_force_onset():
    config = TaskConfig(level="place")
    assert config.force_onset_s == PLACE_FORCE_ONSET_S
    assert config.metric_version.startswith("place-v3:drop0.03,rest0.05,ep5s,onset0.2s")
    assert TaskConfig(level="place", force_onset_s=1.0).force_onset_s == 1.0
    plain = Task.for_design(PRESETS["v5"], config, objects=["pen"], scales=[1.0])
    with pytest.raises(SimError, match="level place needs the held starts"):
        TaskEnv(plain, np.zeros(1, int))


def test_episodes_start_with_the_object_held_above_the_table(place_task):
    starts = place_task.place
    assert starts.held.all()
    assert np.all(starts.lift > 0.08)  # the scripted lift is 12 cm
    assert starts.grasp[0] == "scissor"  # the pen: v5's only grasp that lifts it
    env = TaskEnv(place_task, np.arange(2), 0.0, auto_reset=False)
    assert env.touching.all()
    assert not env.terms().success.any()  # held in the air is not placed
    env.close()


def test_the_scripted_set_down_places_gently_and_letting_go_high_fails(place_task):
    from studio.policies.builtin import ScriptedPolicy

    env, out, start_touch = _run(place_task, ScriptedPolicy(place_task), 0.0, 2)
    terms = env.terms()
    assert start_touch.all() and out.success.all(), (terms.pos_err, terms.lift)
    assert not env.touching.any() and np.all(terms.pos_err < PLACE_DROP_MAX)

    class LetGo:  # opens every finger at once, 12 cm over the table
        def act(self, obs):
            a = np.zeros((obs.shape[0], place_task.layout.act_dim))
            a[:, place_task.scene.n_mount_act:] = -1.0
            return a

    env, out, _ = _run(place_task, LetGo(), 0.0, 2)
    terms = env.terms()
    assert not out.success.any()
    assert np.all(terms.pos_err > PLACE_DROP_MAX)  # it fell further than 3 cm


def test_the_force_acts_only_while_the_hand_touches_the_object(place_task):
    from studio.policies.builtin import ScriptedPolicy

    env, out, _ = _run(place_task, ScriptedPolicy(place_task), 1.0, 2)
    # Released on the table at the end, the object is not pushed any more: it rests.
    s = place_task.scene
    vel = env.sim.state[:, s.offsets["qvel"] + s.object_vadr:
                        s.offsets["qvel"] + s.object_vadr + 3]
    released = ~env.touching
    assert released.any()
    assert np.all(np.linalg.norm(vel[released], axis=1) < 0.05)

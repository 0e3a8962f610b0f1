"""Live policy playback in the physics preview: one episode at a time, real time or faster."""

from __future__ import annotations

import threading
from typing import Any

import mujoco
import numpy as np
import viser

from studio.design import HandDesign
from studio.errors import StudioError
from studio.model.objects import ObjectInstance
from studio.ui.actions import guarded
from studio.ui.markup import md_escape
from studio.ui.policy_menu import RunsSource, policy_choices

__all__ = ["Player"]

SPEEDS = {"1x": 1.0, "2x": 2.0, "4x": 4.0, "0.5x": 0.5}
_PAUSE_S = 1.0  # pause on the last frame of an episode before the next one [s]


class Player:
    """Runs a single-row TaskEnv with a policy; the preview draws its state."""

    def __init__(self, client: viser.ClientHandle, view: object, design: HandDesign,
                 runs: RunsSource | None = None) -> None:
        self._client = client
        self._runs = runs
        self._view = view
        self._lock = threading.Lock()
        self.playing = False
        self.env: Any = None
        self.policy: Any = None
        self.obs: np.ndarray | None = None
        self._budget = 0.0
        self._pause = 0.0
        self.episodes = 0
        self.successes = 0
        self.object_travel = 0.0
        gui = client.gui
        with gui.add_folder("Play policy", order=502):
            self._choices = policy_choices(design, runs)
            self.policy_menu = gui.add_dropdown("policy", tuple(self._choices),
                                                initial_value=next(iter(self._choices)))
            self.force = gui.add_slider("force [N]", 0.0, 1.0, 0.05, 0.0,
                                        hint="external force on the object, random direction")
            self.speed = gui.add_dropdown("speed", tuple(SPEEDS), initial_value="1x")
            self.button = gui.add_button("play", icon=viser.Icon.PLAYER_PLAY)
            self.result = gui.add_markdown("")
        self.button.on_click(guarded(client, "Cannot play", lambda _: self.toggle(), self.result))
        self._goal = client.scene.add_icosphere("/sim/goal", radius=0.02, color=(40, 180, 90),
                                                opacity=0.35, visible=False)

    def refresh_choices(self, design: HandDesign) -> None:
        self._choices = policy_choices(design, self._runs)
        self.policy_menu.options = tuple(self._choices)

    def toggle(self) -> None:
        if self.playing:
            self.stop()
        else:
            self.start()

    def start(self) -> None:
        view = self._view
        design, instance = view.design, view.instance  # type: ignore[attr-defined]
        try:
            self._setup(design, instance)
        except StudioError as exc:
            self.result.content = f"**Cannot play:** {md_escape(exc)}"
            return
        self.playing = True
        self.button.label = "stop"
        self._goal.visible = True

    def stop(self) -> None:
        self.playing = False
        self.button.label = "play"
        with self._lock:
            if self.env is not None:
                self.env.close()
            self.env = None

    def close(self) -> None:
        self.stop()

    def _setup(self, design: HandDesign, instance: ObjectInstance) -> None:
        from studio.policies.factory import make_policy
        from studio.task.env import Task, TaskEnv

        task = Task.for_design(design, objects=[instance.name], scales=[instance.scale])
        policy = make_policy(self._choices[self.policy_menu.value], task)
        with self._lock:
            if self.env is not None:
                self.env.close()
            self.env = TaskEnv(task, np.zeros(1, dtype=int), float(self.force.value),
                               seed=self.episodes, nthread=1, auto_reset=False)
            self.policy = policy
            self.obs = self.env.reset()
            self._budget, self._pause = 0.0, 0.0
            self._start_pos = self._object_pos()

    def _object_pos(self) -> np.ndarray:
        env = self.env
        assert env is not None
        s = env.scene
        qo = s.offsets["qpos"] + s.object_qadr
        return env.sim.state[0, qo: qo + 3].copy()

    def tick(self, dt: float) -> bool:
        """Advance by `dt` of wall time; returns whether the preview state changed."""
        with self._lock:
            env = self.env
            if env is None or self.policy is None or self.obs is None:
                return False
            if self._pause > 0:
                self._pause -= dt
                if self._pause <= 0:
                    env.force[:] = float(self.force.value)
                    env.seed = self.episodes
                    self.obs = env.reset()
                    self._start_pos = self._object_pos()
                return True
            self._budget += dt * SPEEDS[self.speed.value]
            cdt = env.config.control_dt
            while self._budget >= cdt:
                self._budget -= cdt
                res = env.step(self.policy.act(self.obs))
                self.obs = res.obs
                if res.done[0]:
                    self._finish(bool(res.success[0]), env)
                    break
            self.object_travel = float(np.linalg.norm(self._object_pos() - self._start_pos))
            self._draw(env)
            return True

    def _finish(self, ok: bool, env: object) -> None:
        self.episodes += 1
        self.successes += int(ok)
        terms = env.terms()  # type: ignore[attr-defined]
        lift, err = float(terms.lift[0]), float(terms.pos_err[0])
        verdict = "**success**" if ok else "**failure**"
        self.result.content = (
            f"Episode {self.episodes}: {verdict} (goal error {err * 100:.1f} cm, lift "
            f"{lift * 100:.1f} cm). {self.successes}/{self.episodes} succeeded at "
            f"{float(self.force.value):.2f} N.")
        self._pause = _PAUSE_S

    def _draw(self, env: object) -> None:
        from studio.task.backend import STATE_SPEC

        view = self._view
        model, data = view.model, view.data  # type: ignore[attr-defined]
        if model is None or data is None:
            return
        state = env.sim.state[0]  # type: ignore[attr-defined]
        size = mujoco.mj_stateSize(model, STATE_SPEC)
        with view.lock:  # type: ignore[attr-defined]
            mujoco.mj_setState(model, data, state[:size], STATE_SPEC)
            mujoco.mj_kinematics(model, data)
            site = model.site("palm_center").id
            goal = data.site_xpos[site] + data.site_xmat[site].reshape(3, 3) @ \
                env.goal_pos[0]  # type: ignore[attr-defined]
        self._goal.position = goal

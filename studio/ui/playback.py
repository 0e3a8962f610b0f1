"""Live policy playback in the physics preview: one episode at a time, real time or faster."""

from __future__ import annotations

import threading
from typing import Protocol

import mujoco
import viser

from studio.design import HandDesign
from studio.errors import StudioError
from studio.model.objects import ObjectInstance
from studio.ui.actions import guarded
from studio.ui.episode import EpisodeResult, LiveEpisode
from studio.ui.layout import panel_order
from studio.ui.markup import md_escape
from studio.ui.policy_menu import OwnPolicy, RunsSource, policy_choices, update_menu

__all__ = ["SPEEDS", "Player", "PreviewModel"]

SPEEDS = {"1x": 1.0, "2x": 2.0, "4x": 4.0, "0.5x": 0.5}
_PAUSE_S = 1.0  # pause on the last frame of an episode before the next one [s]


class PreviewModel(Protocol):
    """What the player needs of the physics preview it plays in."""

    @property
    def design(self) -> HandDesign: ...

    @property
    def instance(self) -> ObjectInstance: ...

    model: mujoco.MjModel | None
    data: mujoco.MjData | None
    lock: threading.RLock


class Player:
    """Plays a policy on the preview's design and object; the preview draws its state.

    Success counts are kept per (object, force, policy), so changing any of them starts a
    new count."""

    def __init__(self, client: viser.ClientHandle, view: PreviewModel, design: HandDesign,
                 runs: RunsSource | None = None) -> None:
        self._client, self._view, self._runs = client, view, runs
        self._lock = threading.Lock()
        self.playing = False
        self.episode: LiveEpisode | None = None
        self._pause = 0.0
        self.episodes = 0
        """Episodes played since the tab opened (seeds the next episode)."""
        self._counts: dict[tuple[str, float, str], list[int]] = {}
        self.object_travel = 0.0
        self.own: OwnPolicy | None = None
        """The policy the editor's design was loaded with (see `offer_own`)."""
        gui = client.gui
        with gui.add_folder("Play policy", order=panel_order("Play policy")):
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
        self._choices = policy_choices(design, self._runs, self.own)
        update_menu(self.policy_menu, self._choices, self.own)

    def offer_own(self, own: OwnPolicy | None) -> None:
        """Offer `own` first (and select it) while the preview's design is its design."""
        self.own = own
        self.refresh_choices(self._view.design)

    def toggle(self) -> None:
        if self.playing:
            self.stop()
        else:
            self.start()

    def start(self) -> None:
        view = self._view
        try:
            episode = LiveEpisode(view.design, view.instance,
                                  self._choices[self.policy_menu.value],
                                  float(self.force.value), seed=self.episodes)
        except StudioError as exc:
            self.result.content = f"**Cannot play:** {md_escape(exc)}"
            return
        with self._lock:
            if self.episode is not None:
                self.episode.close()
            self.episode, self._pause = episode, 0.0
        self.playing = True
        self.button.label = "stop"
        self.button.icon = viser.Icon.PLAYER_STOP
        self._goal.visible = True

    def stop(self) -> None:
        self.playing = False
        self.button.label = "play"
        self.button.icon = viser.Icon.PLAYER_PLAY
        with self._lock:
            if self.episode is not None:
                self.episode.close()
            self.episode = None

    def close(self) -> None:
        self.stop()

    def _key(self) -> tuple[str, float, str]:
        inst = self._view.instance
        return (f"{inst.name} x{inst.scale:g}", round(float(self.force.value), 3),
                str(self.policy_menu.value))

    def tick(self, dt: float) -> bool:
        """Advance by `dt` of wall time; returns whether the preview state changed."""
        with self._lock:
            ep = self.episode
            if ep is None:
                return False
            if self._pause > 0:
                self._pause -= dt
                if self._pause <= 0:
                    ep.reset(self.episodes, float(self.force.value))
                return True
            result = ep.advance(dt * SPEEDS[self.speed.value])
            if result is not None:
                self._finish(result)
            self.object_travel = ep.object_travel
            self._draw(ep)
            return True

    def _finish(self, res: EpisodeResult) -> None:
        self.episodes += 1
        count = self._counts.setdefault(self._key(), [0, 0])
        count[0] += int(res.success)
        count[1] += 1
        verdict = "**success**" if res.success else "**failure**"
        name, force, policy = self._key()
        self.result.content = (
            f"Episode {self.episodes}: {verdict} (goal error {res.goal_error * 100:.1f} cm, "
            f"lift {res.lift * 100:.1f} cm). {count[0]}/{count[1]} succeeded at {force:.2f} N "
            f"on {md_escape(name)} with {md_escape(policy)}.")
        self._pause = _PAUSE_S

    def _draw(self, ep: LiveEpisode) -> None:
        view = self._view
        with view.lock:
            if view.model is None or view.data is None:
                return
            self._goal.position = ep.pose(view.model, view.data)

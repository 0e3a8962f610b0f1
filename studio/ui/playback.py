"""Live policy playback in the physics preview: one episode at a time, real time or faster, at
a task level (grasp, poses), with the goal drawn as a ghost of the object."""

from __future__ import annotations

import math
import threading
from typing import TYPE_CHECKING, Protocol

import mujoco
import viser

from studio.design import HandDesign
from studio.errors import StudioError
from studio.model.objects import ObjectInstance
from studio.task.definition import FORCE_MAX_N, TaskConfig
from studio.ui.actions import guarded
from studio.ui.episode import EpisodeResult, LiveEpisode
from studio.ui.goal_ghost import GoalGhost
from studio.ui.layout import panel_order
from studio.ui.level_menu import LevelMenu, pose_label
from studio.ui.markup import md_escape
from studio.ui.policy_menu import OwnPolicy, RunsSource, policy_choices, update_menu

if TYPE_CHECKING:
    from studio.model.grasp_plan import GraspPose
    from studio.policies.scripted import TrialResult

__all__ = ["SPEEDS", "Player", "PreviewModel", "goal_legend", "grasp_line"]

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
    built: tuple[HandDesign, ObjectInstance] | None
    """The design and object `model` was built for."""


def goal_legend(config: TaskConfig) -> str:
    """What the ghost means at the level of `config` (the Play panel's legend)."""
    tol = f"centre within {config.pos_tol * 100:g} cm"
    if config.level == "grasp":
        return (f"**Translucent ghost: the hold** the hand achieved when the force came on at "
                f"{config.force_onset_s or 3.0:g} s (the goal at level grasp): the object must "
                f"stay with its {tol} and turned less than "
                f"{math.degrees(config.rot_tol):.0f} deg, and never leave the hand.")
    return (f"**Translucent ghost: the goal** pose in the palm frame ({tol}, orientation within "
            f"{math.degrees(config.rot_tol):.0f} deg); it moves with the hand.")


def grasp_line(grasp: tuple[GraspPose, TrialResult | None] | None) -> str:
    """What the Play panel says of the grasp an episode runs (`LiveEpisode.grasp`): its
    candidate label and what the planner's trial of it on this object found; "" without
    one (a policy with no scripted grasp under it)."""
    from studio.policies.scripted import FORCE_SWEEP

    if grasp is None:
        return ""
    pose, trial = grasp
    line = f"**Grasp:** {md_escape(pose.label)}"
    if trial is None:
        return line + "."
    if not trial.lifted:
        return line + " (in the planner's trial it did not lift the object)."
    thumb = "the thumb on the object" if trial.thumb else "the thumb off the object"
    return (line + f" (in the planner's trial: lifted, {thumb}, held {trial.stages} of "
            f"{len(FORCE_SWEEP)} force stages).")


def episode_outcome(res: EpisodeResult, level: str, rot: str = "") -> str:
    """What happened in an episode, in words and sensible units: at level grasp whether the
    object was held when the force came on, left the hand (when) or stayed near its hold."""
    if level == "grasp":
        if not res.held_at_onset:
            return "not lifted when the force came on at 3 s"
        if res.left_at_s is not None:
            return f"pushed out of the hand at {res.left_at_s:.2f} s"
        return (f"{res.goal_error * 100:.1f} cm from its hold at the force's onset, "
                f"turned {math.degrees(res.rot_error):.0f} deg, lift {res.lift * 100:.1f} cm")
    return f"goal error {res.goal_error * 100:.1f} cm{rot}, lift {res.lift * 100:.1f} cm"


class Player:
    """Plays a policy on the preview's design and object; the preview draws its state.

    Success counts are kept per (object, force, policy, level and pose), so changing any of
    them starts a new count."""

    def __init__(self, client: viser.ClientHandle, view: PreviewModel, design: HandDesign,
                 runs: RunsSource | None = None, root: str = "/sim") -> None:
        """`root`: the scene path the preview draws under (`physics_view.SIM_ROOT`); the
        goal ghost goes there too."""
        self._client, self._view, self._runs = client, view, runs
        self._lock = threading.Lock()
        self.playing = False
        self.episode: LiveEpisode | None = None
        self._pause = 0.0
        self.episodes = 0
        """Episodes played since the tab opened (seeds the next episode)."""
        self._held = False
        self._counts: dict[tuple[str, float, str, str], list[int]] = {}
        self.object_travel = 0.0
        self.own: OwnPolicy | None = None
        """The policy the editor's design was loaded with (see `offer_own`)."""
        self._grasp_label: str | None = None
        self._shown: tuple[HandDesign, str] | None = None
        """The design the result on show was played on, and its text."""
        self.stale = False
        """Whether the result on show is of another design than the preview's."""
        gui = client.gui
        with gui.add_folder("Play policy", order=panel_order("Play policy")):
            self.level = LevelMenu(gui, guarded(client, "Level not changed",
                                                self._level_changed))
            self._choices = policy_choices(design, runs)
            self.policy_menu = gui.add_dropdown("policy", tuple(self._choices),
                                                initial_value=next(iter(self._choices)))
            self.force = gui.add_slider("force [N]", 0.0, FORCE_MAX_N, 0.5, 0.0,
                                        hint="external force on the object from 3 s, random "
                                             "direction (the metric's range)")
            self.speed = gui.add_dropdown("speed", tuple(SPEEDS), initial_value="1x")
            self.button = gui.add_button("play", icon=viser.Icon.PLAYER_PLAY)
            self.result = gui.add_markdown("")
            self.grasp = gui.add_markdown("")
            self.legend = gui.add_markdown(goal_legend(TaskConfig()))
        self.button.on_click(guarded(client, "Cannot play", lambda _: self.toggle(), self.result))
        self.ghost = GoalGhost(client, root)
        """The goal of the episode playing, drawn as a ghost of its object."""

    def refresh_choices(self, design: HandDesign) -> None:
        """Offer the policies that run on `design` at the selected level."""
        self._choices = policy_choices(design, self._runs, self.own, self.level.value)
        update_menu(self.policy_menu, self._choices, self.own)

    def _level_changed(self) -> None:
        """Another level or pose: the episode playing is of the old rules, so it stops."""
        self.stop()
        self.refresh_choices(self._view.design)
        self.legend.content = goal_legend(self.level.config())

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
        config = self.level.config()
        try:
            episode = LiveEpisode(view.design, view.instance,
                                  self._choices[self.policy_menu.value],
                                  float(self.force.value), seed=self.episodes, config=config)
        except StudioError as exc:
            self._shown = None
            self.result.content = f"**Cannot play:** {md_escape(exc)}"
            return
        with self._lock:
            if self.episode is not None:
                self.episode.close()
            self.episode, self._pause, self._held = episode, 0.0, False
            self.ghost.show(episode.env.scene.models[0],
                            pose_label(config, episode.goal_pose_index))
        self.legend.content = goal_legend(config)
        self.grasp.content = ""
        self._grasp_label = None
        self.playing = True
        self.button.label = "stop"
        self.button.icon = viser.Icon.PLAYER_STOP

    def stop(self) -> None:
        self.playing = False
        self.button.label = "play"
        self.button.icon = viser.Icon.PLAYER_PLAY
        with self._lock:
            if self.episode is not None:
                self.episode.close()
            self.episode = None
            self.ghost.hide()

    def close(self) -> None:
        self.stop()

    def _key(self) -> tuple[str, float, str, str]:
        inst = self._view.instance
        return (f"{inst.name} x{inst.scale:g}", round(float(self.force.value), 3),
                str(self.policy_menu.value), self.level.describe())

    def hold(self, held: bool) -> None:
        """Keep the episode on its current frame while `held` (tests and screenshots look at
        a still scene); once this returns, no frame is being drawn."""
        with self._lock:
            self._held = bool(held)

    def tick(self, dt: float) -> bool:
        """Advance by `dt` of wall time; returns whether the preview state changed."""
        with self._lock:
            ep = self.episode
            if ep is None or self._held:
                return False
            if self._pause > 0:
                self._pause -= dt
                if self._pause > 0:
                    return False  # the last frame of the episode stays on show
                ep.reset(self.episodes, float(self.force.value))
                self.ghost.caption(pose_label(ep.config, ep.goal_pose_index))
            else:
                result = ep.advance(dt * SPEEDS[self.speed.value])
                self._show_grasp(ep)
                if result is not None:
                    self._finish(result, ep)
            self.object_travel = ep.object_travel
            self._draw(ep)
            return True

    def _show_grasp(self, ep: LiveEpisode) -> None:
        """Say which grasp the episode runs, when it changes (each episode may pick another
        of the kept grasps: the one whose hold is nearest its goal, or its goal pose's)."""
        grasp = ep.grasp()
        label = None if grasp is None else grasp[0].label
        if label != self._grasp_label:
            self._grasp_label = label
            self.grasp.content = grasp_line(grasp)

    def _finish(self, res: EpisodeResult, ep: LiveEpisode | None = None) -> None:
        self.episodes += 1
        count = self._counts.setdefault(self._key(), [0, 0])
        count[0] += int(res.success)
        count[1] += 1
        verdict = "**success**" if res.success else "**failure**"
        name, force, policy, level = self._key()
        pose = ""
        rot = ""
        if ep is not None and ep.config.level == "poses":
            pose = f" (goal pose {pose_label(ep.config, ep.goal_pose_index)})"
            rot = f", orientation error {math.degrees(res.rot_error):.0f} deg"
        at = "" if level == "grasp" else f" at level {level}"
        text = (
            f"Episode {self.episodes}{pose}: {verdict} ({episode_outcome(res, level, rot)}). "
            f"{count[0]}/{count[1]} succeeded at {force:.2f} N on {md_escape(name)} with "
            f"{md_escape(policy)}{at}.")
        self._shown = (self._view.design if ep is None else ep.design, text)
        self.stale = False
        self.result.content = text
        self._pause = _PAUSE_S

    def mark_stale(self, design: HandDesign) -> None:
        """Label the result on show stale when `design` is not the one it was played on
        (fresh again after an undo back to it), as Evaluate does."""
        with self._lock:
            if self._shown is None:
                return
            played, text = self._shown
            self.stale = design != played
            content = (f"**Stale:** played on {md_escape(played.name)} before the design "
                       f"changed; play again for the design in the editor.\n\n{text}"
                       if self.stale else text)
            if self.result.content != content:
                self.result.content = content

    def _draw(self, ep: LiveEpisode) -> None:
        """Pose the preview at the episode's state and the ghost at its goal (the palm-frame
        goal moved by the palm's pose in this frame)."""
        view = self._view
        with view.lock:
            if view.model is None or view.data is None or view.built != (ep.design,
                                                                          ep.instance):
                return  # the preview is still building this design or object
            ep.pose(view.model, view.data)
            pos, wxyz = ep.goal_pose(view.model, view.data)
        if ep.config.level == "grasp" and int(ep.env.t[0]) < ep.config.hold_steps:
            self.ghost.hide()  # no goal until the hold is taken at the force's onset
            return
        self.ghost.move(pos, wxyz)

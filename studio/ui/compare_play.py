"""Play two designs at once, side by side in the scene, under the same force.

Each side is a single-row TaskEnv of its design with its own expert policy; both start
every episode from the same seed (the same object start, goal and force direction) and the
same force magnitude. A thread steps both in real time and draws them at 30 Hz under
`/compare/a` and `/compare/b`, beside the editor's CAD and physics preview.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import viser

from studio.design import HandDesign
from studio.model.objects import ObjectInstance
from studio.ui.actions import error_line, log
from studio.ui.episode import LiveEpisode
from studio.ui.markup import md_escape
from studio.ui.scene_mirror import SceneMirror

__all__ = ["COMPARE_ROOT", "ComparePlayer", "Side"]

COMPARE_ROOT = "/compare"
_OFFSETS = ((0.55, 0.36, -0.12), (0.95, 0.36, -0.12))
"""Where sides A and B sit in the studio's scene [m] (the physics preview is at x = 0.06)."""
_FPS = 30.0
_PAUSE_S = 1.0


@dataclass
class Side:
    """One design being played."""

    label: str
    """`A` or `B`."""
    title: str
    """What the scene label says (design and M)."""
    design: HandDesign
    policy: str
    """Policy reference for `studio.policies.factory.make_policy` (a file)."""
    episode: LiveEpisode | None = None
    model: Any = None
    data: Any = None
    mirror: SceneMirror | None = None
    done: bool = False
    episodes: int = 0
    successes: int = 0
    last: str = ""
    grasp: str = ""
    """The planner grasp the last episode ran (its label; "" for a policy with no script)."""


class ComparePlayer:
    """Steps and draws sides A and B; `on_result(text)` gets a line after every episode."""

    def __init__(self, client: viser.ClientHandle, on_result: Callable[[str], None]) -> None:
        self._client = client
        self._on_result = on_result
        self._lock = threading.Lock()
        self._sides: list[Side] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.force = 0.0
        self.frames_sent = 0
        self._camera: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def playing(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def sides(self) -> list[Side]:
        with self._lock:
            return list(self._sides)

    def start(self, sides: list[Side], instance: ObjectInstance, force: float) -> None:
        """Build both episodes and scenes (raises StudioError, e.g. a missing policy file),
        then play until `stop`."""
        from studio.model.scene import scene_spec

        self.stop()
        try:
            for side in sides:  # everything that can fail, before anything is shown
                side.episode = LiveEpisode(side.design, instance, side.policy, force, seed=0)
                side.model = scene_spec(side.design, instance).compile()
                side.data = mujoco.MjData(side.model)
        except BaseException:
            for side in sides:
                if side.episode is not None:
                    side.episode.close()
            raise
        scene = self._client.scene
        with self._client.atomic():
            scene.add_frame(COMPARE_ROOT, show_axes=False)
            for side, offset in zip(sides, _OFFSETS, strict=False):
                root = f"{COMPARE_ROOT}/{side.label.lower()}"
                scene.add_frame(root, show_axes=False, position=offset)
                scene.add_label(f"{root}/title", f"{side.label}: {side.title}",
                                position=(0.0, 0.0, 0.32))
                mujoco.mj_forward(side.model, side.data)
                side.mirror = SceneMirror(self._client, root, side.model, side.data)
        with self._lock:
            self._sides = sides
        self.force = float(force)
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="compare-play", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop playing and take both scenes away."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._thread = None
        with self._lock:
            sides, self._sides = self._sides, []
        for side in sides:
            if side.episode is not None:
                side.episode.close()
        if sides:
            self._client.scene.remove_by_name(COMPARE_ROOT)

    def close(self) -> None:
        self.stop()

    def look(self) -> None:
        """Point the tab's camera at both sides, far enough back that both fit between the
        runs window docked over the left of the view and the editor's panel floating over its
        right (1500 px wide: A's hand clears the runs window by about 60 px);
        `restore_camera` puts it back."""
        cam = self._client.camera
        self._camera = (np.array(cam.position), np.array(cam.look_at))
        cam.position = (1.0, -0.87, 0.52)
        cam.look_at = (0.98, 0.36, -0.02)

    def restore_camera(self) -> None:
        """The camera where it was before `look`."""
        if self._camera is not None:
            position, look_at = self._camera
            self._client.camera.position = position
            self._client.camera.look_at = look_at
            self._camera = None

    # ---- stepping ---------------------------------------------------------------------------
    def _loop(self) -> None:
        try:
            self._play()
        except Exception as exc:  # noqa: BLE001  # say why it stopped rather than freeze
            log.exception("compare playback stopped")
            self._on_result(f"**Playback stopped:** {md_escape(error_line(exc))}")

    def _play(self) -> None:
        period, pause = 1.0 / _FPS, 0.0
        while not self._stop.wait(period):
            with self._lock:
                sides = list(self._sides)
            if not sides:
                return
            if pause > 0:
                pause -= period
                if pause <= 0:
                    for side in sides:  # the same episode seed on both sides
                        assert side.episode is not None
                        side.episode.reset(side.episodes)
                        side.done = False
                continue
            for side in sides:
                self._tick(side, period)
            self._draw(sides)
            if all(s.done for s in sides):
                self._on_result(self.summary(sides))
                pause = _PAUSE_S

    def _tick(self, side: Side, dt: float) -> None:
        if side.done or side.episode is None:
            return
        res = side.episode.advance(dt)
        if res is not None:
            side.episodes += 1
            side.successes += int(res.success)
            side.last = "success" if res.success else "failure"
            grasp = side.episode.grasp()
            side.grasp = "" if grasp is None else grasp[0].label
            side.done = True

    def _draw(self, sides: list[Side]) -> None:
        for side in sides:
            if side.episode is not None and side.mirror is not None:
                side.episode.pose(side.model, side.data)
                side.mirror.update(side.data)
        self.frames_sent += 1

    def summary(self, sides: list[Side] | None = None) -> str:
        """One line per side: the last episode (and the planner grasp it ran) and the success
        count at this force."""
        sides = self.sides if sides is None else sides
        parts = [f"**{s.label}** {s.last}"
                 + (f" with grasp {md_escape(s.grasp)}" if s.grasp else "")
                 + f", {s.successes}/{s.episodes} succeeded" for s in sides]
        n = max((s.episodes for s in sides), default=0)
        return f"Episode {n} at {self.force:.2f} N (same start, goal and force " \
               f"direction on both): " + "; ".join(parts) + "."

"""MuJoCo preview of the editor's design: the hand on its mount over the table with an object.

The model is rebuilt off the UI thread when the design changes; a sim thread steps it at real
time while something moves and pushes body poses to the tab at 30 Hz.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import mujoco
import numpy as np
import viser

from studio.design import FINGERS, HandDesign
from studio.model.hand import FINGER_JOINTS
from studio.model.objects import INSTANCES, ObjectInstance
from studio.model.scene import scene_spec
from studio.policies.teleop import finger_targets, spread_signs
from studio.ui.actions import guarded
from studio.ui.layout import panel_order
from studio.ui.policy_menu import RunsSource
from studio.ui.scene_mirror import SceneMirror
from studio.ui.worker import LatestWorker

__all__ = ["SIM_OFFSET", "SIM_ROOT", "Driver", "PhysicsView", "instance_label"]

SIM_ROOT = "/sim"
SIM_OFFSET = (0.06, 0.36, -0.12)
"""Where the simulated scene sits in the studio's scene, beside the CAD [m]."""
FPS = 30.0


def instance_label(inst: ObjectInstance) -> str:
    return f"{inst.name} x{inst.scale:g}"


class Driver(Protocol):
    """Something that moves the preview's scene instead of its sliders (the by-hand panel):
    while `active`, the sim thread calls `tick` each frame and draws the preview's data."""

    @property
    def active(self) -> bool: ...

    def tick(self, dt: float) -> bool:
        """Advance by `dt` of wall time [s]; whether the preview's data changed."""
        ...


class PhysicsView:
    """Owns `/sim/...` for one tab: model, pose sliders, and a real-time stepping thread."""

    def __init__(self, client: viser.ClientHandle, design: HandDesign,
                 runs: RunsSource | None = None) -> None:
        self._client = client
        self._lock = threading.RLock()
        self.lock = self._lock
        """Held while the model or data change (the player writes the data too)."""
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.mirror: SceneMirror | None = None
        self.built: tuple[HandDesign, ObjectInstance] | None = None
        """The design and object `model` was built for (None before the first build)."""
        self.drivers: list[Driver] = []
        """Panels that can drive the scene (the by-hand panel adds itself)."""
        self._design = design
        self._instance = INSTANCES[0]
        self._settle_until = 0.0
        self._closed = threading.Event()
        self.frames_sent = 0
        self.on_built: Callable[[], None] | None = None
        """Told after each build (on the builder's thread): the tab frames the hand."""
        gui = client.gui
        self.root = client.scene.add_frame(SIM_ROOT, show_axes=False, position=SIM_OFFSET)
        with gui.add_folder("Physics preview", order=panel_order("Physics preview")):
            self.show = gui.add_checkbox("show physics", True)
            labels = [instance_label(i) for i in INSTANCES]
            self.object = gui.add_dropdown("object", labels, initial_value=labels[0])
            self.close_amount = gui.add_slider("grasp", 0.0, 1.0, 0.01, 0.0,
                                               hint="synergy: flex every finger joint")
            self.spread = gui.add_slider("spread", -1.0, 1.0, 0.01, 0.0,
                                         hint="synergy: fan index and ring out (+) or close "
                                              "them like scissors (-)")
            self.lift = gui.add_slider("mount height [m]", -0.2, 0.05, 0.005, 0.0,
                                       hint="mount z relative to its home pose")
            self.status = gui.add_markdown("")
        with gui.add_folder("Joints [deg]", expand_by_default=False,
                            order=panel_order("Joints [deg]")):
            self.joints: dict[str, viser.GuiSliderHandle] = {}
            for f in FINGERS:
                for k in FINGER_JOINTS:
                    self.joints[f"{f}_{k}"] = gui.add_slider(f"{f} {k}", -90.0, 90.0, 1.0, 0.0)
        def safe(fn: Callable[[Any], None]) -> Any:
            return guarded(client, "Physics preview not changed", fn, self.status)

        self.show.on_update(safe(lambda _: setattr(self.root, "visible", self.show.value)))
        self.object.on_update(safe(lambda _: self._pick_object(self.object.value)))
        self.close_amount.on_update(safe(lambda _: self._synergy()))
        self.spread.on_update(safe(lambda _: self._synergy()))
        self.lift.on_update(safe(lambda _: self._kick()))
        for slider in self.joints.values():
            slider.on_update(safe(lambda _: self._kick()))
        from studio.ui.playback import Player

        self.player = Player(client, self, design, runs, root=SIM_ROOT)
        self._builder: LatestWorker[tuple[HandDesign, ObjectInstance]] = LatestWorker(
            guarded(client, "Physics preview not built", self._build, self.status),
            "physics-build", delay=0.3)
        self._thread = threading.Thread(
            target=guarded(client, "Physics preview stopped", self._loop, self.status),
            name="physics-step", daemon=True)
        self._thread.start()
        self.design_changed(design)

    # ---- hooks from the app --------------------------------------------------------------
    @property
    def design(self) -> HandDesign:
        return self._design

    @property
    def instance(self) -> ObjectInstance:
        return self._instance

    def design_changed(self, design: HandDesign) -> None:
        self._design = design
        self.player.stop()
        self.player.refresh_choices(design)
        self.player.mark_stale(design)
        self._builder.submit((design, self._instance))

    def idle(self, timeout: float = 20.0) -> bool:
        return self._builder.idle(timeout)

    def close(self) -> None:
        self._closed.set()
        self.player.close()
        self._builder.close()

    # ---- controls -------------------------------------------------------------------------
    def _pick_object(self, label: str) -> None:
        self._instance = next(i for i in INSTANCES if instance_label(i) == label)
        self.player.stop()
        self._builder.submit((self._design, self._instance))

    def _synergy(self) -> None:
        """Grasp and spread move the joint sliders; those are the servo targets. The synergy
        is the by-hand panel's (`studio.policies.teleop.finger_targets`)."""
        c, s = float(self.close_amount.value), float(self.spread.value)
        q = finger_targets(c, s, signs=spread_signs(self._design))
        with self._client.atomic():
            for slider, value in zip(self.joints.values(), np.degrees(q), strict=True):
                slider.value = round(float(value), 1)  # type: ignore[misc]
        self._kick()

    def _kick(self, seconds: float = 3.0) -> None:
        self._settle_until = time.monotonic() + seconds

    def targets(self) -> np.ndarray | None:
        """Actuator targets from the sliders, clipped to each actuator's ctrlrange."""
        with self._lock:
            model = self.model
            if model is None:
                return None
            ctrl = np.zeros(model.nu)
            for a in range(model.nu):
                name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
                joint = name.removesuffix("_act")
                if joint in self.joints:
                    ctrl[a] = np.radians(float(self.joints[joint].value))
                elif joint == "mount_z":
                    ctrl[a] = float(self.lift.value)
            lo, hi = model.actuator_ctrlrange.T
            return np.clip(ctrl, lo, hi)

    # ---- model and stepping ---------------------------------------------------------------
    def _build(self, item: tuple[HandDesign, ObjectInstance], _t0: float) -> None:
        design, instance = item
        model = scene_spec(design, instance).compile()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with self._lock:
            if self.mirror is not None:
                self.mirror.remove()
            self.mirror = SceneMirror(self._client, SIM_ROOT, model, data)
            self.model, self.data = model, data
            self.built = (design, instance)
        self.status.content = (f"{model.nbody} bodies, {model.njnt} joints, {model.nu} "
                               f"actuators; object **{instance_label(instance)}** "
                               f"({instance.mass * 1000:.0f} g)")
        self._kick()
        if self.on_built is not None:
            self.on_built()

    def box(self) -> np.ndarray | None:
        """Bounding box (2, 3) of the preview in the scene [m] (None before a build)."""
        with self._lock:
            mirror = self.mirror
        if mirror is None or mirror.box is None:
            return None
        return mirror.box + np.asarray(SIM_OFFSET)

    def push_poses(self) -> None:
        with self._lock:
            if self.data is None or self.mirror is None:
                return
            self.mirror.update(self.data)
        self.frames_sent += 1

    def _loop(self) -> None:
        period = 1.0 / FPS
        while not self._closed.wait(period):
            if self.player.playing:
                if self.player.tick(period):
                    self.push_poses()
                continue
            driver = next((d for d in self.drivers if d.active), None)
            if driver is not None:
                if driver.tick(period):
                    self.push_poses()
                continue
            if time.monotonic() > self._settle_until:
                continue
            ctrl = self.targets()
            with self._lock:
                model, data = self.model, self.data
                if model is None or data is None or ctrl is None:
                    continue
                data.ctrl[:] = ctrl
                steps = max(1, round(period / model.opt.timestep))
                mujoco.mj_step(model, data, nstep=steps)
            self.push_poses()

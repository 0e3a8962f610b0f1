"""Teleoperation without a browser: gizmo pose -> mount targets, synergies -> actuator
targets, push -> the object's external force, and a board lifted by hand."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from studio.design import FINGERS, PRESETS
from studio.errors import SimError
from studio.model.hand import FINGER_JOINTS, HOME, hand_spec
from studio.model.objects import INSTANCES
from studio.policies.teleop import (
    TELEOP_CONFIG,
    HandCommand,
    TeleopPolicy,
    finger_targets,
    mount_targets,
    push_direction,
    spread_signs,
)
from studio.task.env import Task, TaskEnv
from studio.ui.by_hand import touching
from studio.ui.episode import LiveEpisode
from studio.ui.object_push import Push

V5 = PRESETS["v5"]
BOARD = next(i for i in INSTANCES if i.key == "board_1")
PITCH_DOWN = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # 90 deg about y


def _quat(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Quaternion of Rz(yaw) Ry(pitch) Rx(roll), the mount chain."""
    out = np.array([1.0, 0.0, 0.0, 0.0])
    for axis, angle in ((2, yaw), (1, pitch), (0, roll)):
        q = np.zeros(4)
        v = np.zeros(3)
        v[axis] = 1.0
        mujoco.mju_axisAngle2Quat(q, v, angle)
        mujoco.mju_mulQuat(out, out.copy(), q)
    return out


def test_gizmo_pose_maps_to_mount_targets():
    home = mount_targets(HOME, (1.0, 0.0, 0.0, 0.0))
    assert home == pytest.approx(np.zeros(6))
    t = mount_targets((0.01, -0.02, 0.15), PITCH_DOWN)
    assert t == pytest.approx([0.01, -0.02, -0.05, 0.0, math.pi / 2, 0.0], abs=1e-6)
    angles = (0.5, -0.3, 0.2)
    assert mount_targets(HOME, _quat(*angles))[3:] == pytest.approx(angles)


def test_mount_targets_turn_continuously_past_half_a_turn():
    # Yaw 179 deg then 181 deg: the second is 181 deg (near the first), not -179 deg.
    a = mount_targets(HOME, _quat(math.radians(179), 0.0, 0.0))
    b = mount_targets(HOME, _quat(math.radians(181), 0.0, 0.0), previous=a)
    assert math.degrees(b[3]) == pytest.approx(181.0)
    # Pitch past 90 deg: the other angle triple (yaw and roll +180) is the continuous one.
    c = mount_targets(HOME, _quat(0.0, math.radians(89), 0.0))
    d = mount_targets(HOME, _quat(0.0, math.radians(91), 0.0), previous=c)
    assert math.degrees(d[4]) == pytest.approx(91.0)


def test_synergies_set_the_joint_targets():
    # Worked numbers: grasp 0.5 -> 35, 40, 30 deg; the thumb's -1 keeps it straight; the
    # index's +0.5 closes it fully (70, 80, 60 deg); spread +1 fans index and ring by 20 deg.
    signs = spread_signs(V5)
    assert signs == (-1.0, 0.0, 1.0, 0.0)
    q = np.degrees(finger_targets(0.5, 1.0, (0.5, 0.0, 0.0, -1.0), signs)).reshape(4, 4)
    assert q[FINGERS.index("index")] == pytest.approx([-20, 70, 80, 60])
    assert q[FINGERS.index("middle")] == pytest.approx([0, 35, 40, 30])
    assert q[FINGERS.index("ring")] == pytest.approx([20, 35, 40, 30])
    assert q[FINGERS.index("thumb")] == pytest.approx([0, 0, 0, 0])


def test_spread_fans_the_fingers_apart_in_the_model():
    model = hand_spec(V5, mount=False).compile()
    data = mujoco.MjData(model)

    def gap(spread: float) -> float:
        q = finger_targets(0.0, spread, signs=spread_signs(V5))
        for i, (f, k) in enumerate((f, k) for f in FINGERS for k in FINGER_JOINTS):
            data.qpos[model.joint(f"{f}_{k}").qposadr[0]] = q[i]
        mujoco.mj_kinematics(model, data)
        return float(np.linalg.norm(data.site("index_tip").xpos - data.site("ring_tip").xpos))

    # Tips 56 mm apart when straight; spread +1 opens them by more than 5 cm, -1 closes
    # them to about a centimetre (the tips cross the middle finger's line).
    assert gap(0.0) == pytest.approx(0.056)
    assert gap(1.0) > gap(0.0) + 0.05
    assert gap(-1.0) < gap(0.0) - 0.04


def test_policy_actions_follow_the_command():
    task = Task.for_design(V5, TELEOP_CONFIG, objects=["board"], scales=[1.0])
    policy = TeleopPolicy(task)
    with TaskEnv(task, np.zeros(1, dtype=int), nthread=1, auto_reset=False) as env:
        obs = env.reset()
        policy.command(HandCommand(position=(0.1, 0.0, 0.2), grasp=0.5, spread=1.0))
        env.apply_action(policy.act(obs))
        # The mount moves toward x + 0.1 m at the mount speed: 0.5 m/s x 0.04 s = 2 cm.
        assert env.ctrl[0, :6] == pytest.approx([0.02, 0, 0, 0, 0, 0])
        want = finger_targets(0.5, 1.0, signs=spread_signs(V5))
        assert env.ctrl[0, 6:] == pytest.approx(want)
        for _ in range(5):  # 5 more steps reach the target and stay
            obs = env.step(policy.act(obs)).obs
        assert env.ctrl[0, :6] == pytest.approx([0.1, 0, 0, 0, 0, 0])
    tendon = Task.for_design(V5, dataclasses.replace(TELEOP_CONFIG, actuation="tendon"),
                             objects=["board"], scales=[1.0])
    pt = TeleopPolicy(tendon)
    pt.command(HandCommand(grasp=0.5))
    names = tendon.scene.actuators
    pipdip = pt.targets()[names.index("index_pipdip_act")]
    assert pipdip == pytest.approx(math.radians(40 + 30))  # PIP + DIP targets


def test_bad_commands_are_refused_with_their_range():
    with pytest.raises(SimError, match=r"grasp = 1.5; allowed \[0, 1\]"):
        HandCommand(grasp=1.5)
    with pytest.raises(SimError, match=r"thumb closure = -2.0; allowed \[-1, 1\]"):
        HandCommand(fingers=(0.0, 0.0, 0.0, -2.0))
    with pytest.raises(SimError, match="position .* needs 3 finite numbers"):
        HandCommand(position=(0.0, float("nan"), 0.2))


def test_push_sets_the_objects_external_force():
    assert push_direction(90.0, 0.0) == pytest.approx([0.0, 1.0, 0.0])
    assert push_direction(0.0, 90.0) == pytest.approx([0.0, 0.0, 1.0])
    with LiveEpisode(V5, BOARD, TeleopPolicy, 0.0, config=TELEOP_CONFIG) as ep:
        assert ep.env.object_wrench() == pytest.approx(np.zeros((1, 6)))
        ep.push(0.5 * push_direction(0.0, 0.0))
        assert ep.env.object_wrench()[0] == pytest.approx([0.5, 0, 0, 0, 0, 0])
        ep.advance(0.4)
        # 0.5 N beats the table's friction on the 33 g board (about 0.32 N): it slides +x.
        assert ep.object_pos()[0] > 0.01
        ep.reset(0, 0.0)  # a reset ends the push
        assert ep.env.object_wrench() == pytest.approx(np.zeros((1, 6)))
        with pytest.raises(SimError, match="finite"):
            ep.push(np.array([np.inf, 0.0, 0.0]))


def test_a_drag_off_the_centre_turns_the_object():
    # 1 N along +y, 1 cm along +x from the centre of mass: torque (0.01, 0, 0) x (0, 1, 0).
    pull = Push((0.0, 1.0, 0.0), at=(0.01, 0.0, 0.0))
    assert pull.torque(np.zeros(3)) == pytest.approx([0.0, 0.0, 0.01])
    assert Push((0.0, 1.0, 0.0)).torque(np.zeros(3)) is None
    assert pull.magnitude == 1.0


def test_board_lifted_by_hand_and_held_under_a_push():
    """The by-hand recipe of docs/studio.md on v5: palm vertical over the board, index and
    ring spread open, the middle finger folded away; down, scissor the pair shut, up."""
    with LiveEpisode(V5, BOARD, TeleopPolicy, 0.0, config=TELEOP_CONFIG) as ep:
        policy = ep.policy
        assert isinstance(policy, TeleopPolicy)
        fold = (0.0, 1.0, 0.0, 0.0)
        steps = [((0.009, 0.0, 0.194), 1.0, 1.0), ((0.009, 0.0, 0.140), 1.0, 0.6),
                 ((0.009, 0.0, 0.140), -0.2, 0.8), ((0.009, 0.0, 0.194), -0.2, 1.0)]
        for position, spread, seconds in steps:
            policy.command(HandCommand(position=position, wxyz=PITCH_DOWN, spread=spread,
                                       fingers=fold))
            ep.advance(seconds)
        assert ep.lift > 0.03
        model = ep.env.scene.models[0]
        data = mujoco.MjData(model)
        ep.pose(model, data)
        assert set(touching(model, data)) >= {"index", "ring"}
        ep.push(0.5 * push_direction(90.0, 0.0))
        ep.advance(1.0)
        assert ep.lift > 0.03

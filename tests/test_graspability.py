"""Every benchmark instance can be lifted by the DASH v5 hand in the model (docs/task-and-metric.md,
graspability): a scripted grasp lifts each of the 18 instances in at least one of a few tries."""

from __future__ import annotations

import numpy as np
import pytest

from studio.design import FINGERS, PRESETS
from studio.model.objects import INSTANCES
from studio.policies.scripted import ScriptedGrasp, finger_ctrl, lift_rates


def test_v5_lifts_every_instance() -> None:
    rates = lift_rates(PRESETS["v5"], tries=2, seed=0)
    assert set(rates) == {i.key for i in INSTANCES}
    never = [k for k, r in rates.items() if r == 0.0]
    assert not never, f"v5 never lifted {never}; rates {rates}"


def test_v5_lifts_in_tendon_mode() -> None:
    picked = [INSTANCES[i] for i in (4, 10, 16)]  # board, pen, sphere at scale 1
    rates = lift_rates(PRESETS["v5"], tries=1, seed=1, instances=picked, actuation="tendon")
    assert min(rates.values()) == 1.0, rates


def test_targets_are_vectorized_and_follow_the_object() -> None:
    ctl = ScriptedGrasp(PRESETS["v5"])
    rng = np.random.default_rng(3)
    n = 7
    idx = rng.integers(0, 18, n)
    pos = np.column_stack([rng.uniform(-0.05, 0.05, (n, 2)), np.zeros(n)])
    yaw = rng.uniform(-np.pi, np.pi, n)
    t = rng.uniform(0.0, 3.0, n)
    mount, fingers = ctl.targets(idx, pos, yaw, t)
    assert mount.shape == (n, 6) and fingers.shape == (n, 16)
    for k in range(n):
        m1, f1 = ctl.targets(idx[k:k + 1], pos[k:k + 1], yaw[k:k + 1], t[k:k + 1])
        assert m1[0] == pytest.approx(mount[k]) and f1[0] == pytest.approx(fingers[k])
    # At the grasp the palm centre sits the same way relative to the object, whatever its
    # position; the hand yaw follows the object's yaw modulo its symmetry.
    at = np.full(2, 1.5)
    a, _ = ctl.targets(np.array([10, 10]), np.array([[0.0, 0.0, 0], [0.03, -0.02, 0]]),
                       np.array([0.3, 0.3 + np.pi]), at)
    assert a[1, :2] - a[0, :2] == pytest.approx([0.03, -0.02])
    assert a[0, 3] == pytest.approx(a[1, 3]) == pytest.approx(0.3)


def test_finger_ctrl_maps_joint_targets_to_tendons() -> None:
    q = np.arange(16, dtype=float)[None, :]
    assert finger_ctrl(q, "joint") is q
    tendon = finger_ctrl(q, "tendon")
    assert tendon.shape == (1, 12)
    for f in range(len(FINGERS)):
        abd, mcp, pip, dip = q[0, 4 * f:4 * f + 4]
        assert tendon[0, 3 * f:3 * f + 3] == pytest.approx([abd, mcp, pip + dip])

"""Every benchmark instance can be lifted by the DASH v5 hand in the model (docs/model.md,
graspability), and the scripted grasp uses the thumb (docs/policies.md): the planner's
thumb-opposed grasps hold what the scissor does not need to, and they fail without it."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from studio.design import FINGERS, PRESETS
from studio.model.grasp_plan import GRASP_KINDS, candidate_grasps
from studio.model.objects import INSTANCES, get_instance
from studio.model.scene import scene_spec
from studio.policies import scripted
from studio.policies.scripted import (
    ScriptedGrasp,
    choose_grasps,
    finger_ctrl,
    lift_rates,
    liftable,
    run_grasp,
    thumb_off,
)


def test_v5_lifts_every_instance() -> None:
    rates = lift_rates(PRESETS["v5"], tries=4, seed=0)
    assert set(rates) == {i.key for i in INSTANCES}
    never = [k for k, r in rates.items() if r == 0.0]
    assert not never, f"v5 never lifted {never}; rates {rates}"


def test_every_instance_is_liftable_by_some_grasp_kind() -> None:
    kinds = liftable(PRESETS["v5"])
    assert not [k for k, v in kinds.items() if not v], kinds
    assert all(set(v) <= set(GRASP_KINDS) for v in kinds.values())
    # Thumb-opposed grasps lift most instances, not only the scissor.
    opposed = [k for k, v in kinds.items() if {"wrap", "pinch"} & set(v)]
    assert len(opposed) >= 12, kinds


def test_v5_lifts_in_tendon_mode() -> None:
    picked = [INSTANCES[i] for i in (4, 10, 16)]  # board, pen, sphere at scale 1
    rates = lift_rates(PRESETS["v5"], tries=1, seed=1, instances=picked, actuation="tendon")
    assert min(rates.values()) == 1.0, rates


@pytest.mark.parametrize(("name", "scale"), [("sphere", 1.0), ("cross3d", 1.0)])
def test_the_chosen_grasp_needs_the_thumb(name: str, scale: float) -> None:
    design = PRESETS["v5"]
    inst = get_instance(name, scale)
    ctl = ScriptedGrasp.plan(design)
    pose = ctl.poses[ctl.default[inst.index]]
    assert pose.kind in ("wrap", "pinch"), pose.label
    model = scene_spec(design, inst).compile()
    data = mujoco.MjData(model)
    assert run_grasp(ctl, inst, model, data).lifted
    ablated = thumb_off(scene_spec(design, inst).compile())
    assert not run_grasp(ctl, inst, ablated, mujoco.MjData(ablated)).lifted


def test_thumb_placement_changes_the_trials() -> None:
    picked = [get_instance("sphere", 1.0), get_instance("board", 1.0)]
    v5 = PRESETS["v5"]
    moved = dataclasses.replace(v5, thumb_x=-20.0, thumb_y=40.0, thumb_yaw=-45.0)
    a = choose_grasps(v5, instances=picked)
    b = choose_grasps(moved, instances=picked)
    score = [[t.score for t in c.trials if t.kind != "scissor"] for c in (*a, *b)]
    assert score[:2] != score[2:], score
    # The scissor does not involve the thumb: its trial is the same for both.
    assert [c.trials[0].score for c in a] == [c.trials[0].score for c in b]


def test_trials_are_cached_on_disk(tmp_path, monkeypatch) -> None:
    picked = [get_instance("cross3d", 0.75)]
    design = dataclasses.replace(PRESETS["v5"], thumb_x=10.0)
    first = choose_grasps(design, instances=picked, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.json"))
    assert len(files) == 1
    scripted._MEMORY.clear()

    def boom(*args: object, **kw: object) -> None:
        raise AssertionError("the trials ran again instead of reading the cache")

    monkeypatch.setattr(scripted, "grasp_trials", boom)
    assert choose_grasps(design, instances=picked, cache_dir=tmp_path) == first
    assert len(first[0].trials) == len(candidate_grasps(design, picked[0]))


def test_threaded_trials_match_serial_ones() -> None:
    """The instances' trials run side by side on threads; each one's result is that of
    running it alone, in the order of the instances."""
    picked = [get_instance("pen", 0.75), get_instance("ring", 1.25), get_instance("board", 1.0)]
    design = dataclasses.replace(PRESETS["v5"], thumb_x=5.0)
    scripted._MEMORY.clear()
    serial = choose_grasps(design, instances=picked, nthread=1)
    scripted._MEMORY.clear()
    threaded = choose_grasps(design, instances=picked, nthread=3)
    assert [c.instance for c in threaded] == [i.key for i in picked]
    assert threaded == serial


def test_pick_takes_the_kept_grasp_nearest_the_goal() -> None:
    ctl = ScriptedGrasp.plan(PRESETS["v5"])
    k = get_instance("sphere", 1.0).index
    rows = ctl.rows_of[k]
    assert len(rows) >= 2
    for r in rows:
        assert ctl.pick(np.array([k]), ctl.holds[r][None, :])[0] in [
            q for q in rows if np.allclose(ctl.holds[q], ctl.holds[r])]
    assert ctl.pick(np.array([k]))[0] == ctl.default[k]


def test_targets_are_vectorized_and_follow_the_object() -> None:
    ctl = ScriptedGrasp.plan(PRESETS["v5"])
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
    k = get_instance("pen", 1.0).index
    a, _ = ctl.targets(np.array([k, k]), np.array([[0.0, 0.0, 0], [0.03, -0.02, 0]]),
                       np.array([0.3, 0.3 + np.pi]), at)
    assert a[1, :2] - a[0, :2] == pytest.approx([0.03, -0.02])
    assert a[0, 3] == pytest.approx(a[1, 3])


def test_finger_ctrl_maps_joint_targets_to_tendons() -> None:
    q = np.arange(16, dtype=float)[None, :]
    assert finger_ctrl(q, "joint") is q
    tendon = finger_ctrl(q, "tendon")
    assert tendon.shape == (1, 12)
    for f in range(len(FINGERS)):
        abd, mcp, pip, dip = q[0, 4 * f:4 * f + 4]
        assert tendon[0, 3 * f:3 * f + 3] == pytest.approx([abd, mcp, pip + dip])


def test_a_planned_table_rebuilds_from_its_data_without_simulating(monkeypatch) -> None:
    """Planning is `ScriptedGrasp.plan`; the constructor only builds the table, so the same
    data gives the same controller with the trials switched off."""
    ctl = ScriptedGrasp.plan(PRESETS["v5"])
    monkeypatch.setattr(scripted, "grasp_trials", None)  # any simulation would fail
    monkeypatch.setattr(scripted, "choose_grasps", None)
    again = ScriptedGrasp(ctl.poses, ctl.rows_of, design=ctl.design, row_trials=ctl.row_trials,
                          choices=ctl.choices)
    assert np.array_equal(again.holds, ctl.holds) and np.array_equal(again.default, ctl.default)
    idx, t = np.arange(18), np.linspace(0.0, 3.0, 18)
    for a, b in zip(again.targets(idx, np.zeros((18, 3)), t, t),
                    ctl.targets(idx, np.zeros((18, 3)), t, t), strict=True):
        assert np.array_equal(a, b)
    one = ScriptedGrasp.fixed(ctl.poses[:1])
    assert one.rows_of == [[0]] and one.holds.tolist() == [[0.0, 0.0, 0.0]]
    with pytest.raises(ValueError, match="every row in exactly one instance's rows"):
        ScriptedGrasp(ctl.poses[:2], [[0], [0]])

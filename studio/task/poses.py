"""The paper's named goal poses (level `poses`): object orientations relative to the palm.

The paper ("DASH: ...", its real-world evaluation) names four held poses: horizontal, tilt 45
degrees, cigarette grasp (between index and middle) and vertical. Its figure is not in our
copy of the text, so the definitions here are ours (docs/task-levels.md#goal-poses-level-poses, with
pictures): each pose is a direction `d` in the palm frame (`palm_center` site: +x toward
the index side, +y toward the fingers, +z out of the palm face) for the object's principal
line `u`, read with the hand upright (fingers up):

| pose       | pen, barbell (`u` = axis) | board, ring (`u` = normal) |
|------------|---------------------------|----------------------------|
| horizontal | x, across the palm        | y: the plane horizontal    |
| tilt45     | (y - z)/sqrt 2            | (y + z)/sqrt 2: the plane at 45 deg |
| cigarette  | z, through the index-middle gap | x: edge-on between index and middle |
| vertical   | y, along the fingers      | z: the plane flat to the palm |

A line has no sign, and the rotation about `u` is free, so the error is the angle between
the lines (`symmetric_rotation_error` with the axis and the flip). cross3d keeps its cube
group: horizontal, cigarette and vertical are one class (arms along the palm axes) and
tilt45 turns it 45 deg about palm x. The sphere has position only (error 0). The goal
position is the benchmark v2 region (+-`goal_range` around a fixed centre) around the
centre of that instance and pose (`studio.task.pose_goals.POSE_CENTERS`), measured from
the presets' scripted grasps and the same for every design.
"""

from __future__ import annotations

import math

import numpy as np

from studio.errors import SimError

__all__ = [
    "POSES",
    "POSE_LABELS",
    "PoseSymmetry",
    "episode_pose",
    "observed_pose",
    "pose_classes",
    "pose_direction",
    "pose_index",
    "pose_quat",
    "pose_symmetry",
]

POSES: tuple[str, ...] = ("horizontal", "tilt45", "cigarette", "vertical")
"""The held goal poses of level `poses`, in the paper's order (its poses 1-4)."""
POSE_LABELS: dict[str, str] = {"horizontal": "horizontal", "tilt45": "tilt 45 deg",
                               "cigarette": "cigarette", "vertical": "vertical"}
"""Display names."""
_R2 = 1.0 / math.sqrt(2.0)
_AXIAL = {"horizontal": (1.0, 0.0, 0.0), "tilt45": (0.0, _R2, -_R2),
          "cigarette": (0.0, 0.0, 1.0), "vertical": (0.0, 1.0, 0.0)}
_FLAT = {"horizontal": (0.0, 1.0, 0.0), "tilt45": (0.0, _R2, _R2),
         "cigarette": (1.0, 0.0, 0.0), "vertical": (0.0, 0.0, 1.0)}
_LINE = {"pen": ((1.0, 0.0, 0.0), _AXIAL), "barbell": ((1.0, 0.0, 0.0), _AXIAL),
         "board": ((0.0, 0.0, 1.0), _FLAT), "ring": ((0.0, 0.0, 1.0), _FLAT)}
"""Object name -> (principal line `u` in the object frame, pose -> palm direction `d`)."""
_IDENT = np.array([[1.0, 0.0, 0.0, 0.0]])


def pose_index(name: str) -> int:
    """Position of pose `name` in `POSES`; SimError names the allowed ones."""
    if name not in POSES:
        raise SimError(f"goal pose {name!r} is unknown; allowed: {', '.join(POSES)}")
    return POSES.index(name)


def episode_pose(key: int, episode: int, only: str | None = None) -> int:
    """The pose of an episode: `only`'s index, else `(key + episode) mod 4`, so the goals of an
    instance cycle through the poses (an evaluation with a multiple of 4 goals is balanced)."""
    if only is not None:
        return pose_index(only)
    return (int(key) + int(episode)) % len(POSES)


def pose_classes(quats: np.ndarray) -> np.ndarray:
    """For each pose of one object (its goal orientations `quats`, [4, 4]), the first pose
    with the same goal orientation, [4] ints: the pose an observation of the goal can tell.
    cross3d's horizontal, cigarette and vertical are one class (0), the sphere's four are 0;
    the axial and flat objects' four poses are their own."""
    q = np.asarray(quats, dtype=float)
    same = np.abs(q @ q.T) > 1.0 - 1e-9
    return np.argmax(same, axis=1)


def observed_pose(table: np.ndarray, index: np.ndarray, goal_quat: np.ndarray) -> np.ndarray:
    """The goal pose rows observe, [B] ints: the first pose of their object (`table`, goal
    orientations per one-hot object and pose, [n_objects, 4, 4]; `index`, [B]) whose
    orientation is the observed `goal_quat` ([B, 4]), so poses that look alike read as their
    class's first (`pose_classes`)."""
    dots = np.abs(np.einsum("bpk,bk->bp", table[np.asarray(index, dtype=int)],
                            np.asarray(goal_quat, dtype=float)))
    return np.argmax(dots > dots.max(axis=1, keepdims=True) - 1e-9, axis=1)


def pose_direction(obj: str, pose: str) -> np.ndarray | None:
    """Palm-frame direction `d` of the principal line of object `obj` in `pose`, (3,); None
    for cross3d (cube group) and the sphere (position only)."""
    pose_index(pose)
    if obj not in _LINE:
        return None
    return np.array(_LINE[obj][1][pose])


def _turn(u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The shortest rotation taking unit `u` onto unit `d`, a quaternion (w, x, y, z)."""
    c = float(np.dot(u, d))
    if c < -1.0 + 1e-9:  # opposite: a half turn about any axis normal to u
        axis = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(u, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    q = np.array([1.0 + c, *np.cross(u, d)])
    return q / np.linalg.norm(q)


def pose_quat(obj: str, pose: str) -> np.ndarray:
    """A goal orientation of object `obj` in `pose` relative to the palm, (4,): the shortest
    turn from `u` onto `d`; cross3d: identity, or 45 deg about palm x at tilt45; the
    sphere: identity (its error is always 0)."""
    d = pose_direction(obj, pose)
    if d is not None:
        return _turn(np.asarray(_LINE[obj][0], dtype=float), d)
    if obj == "cross3d" and pose == "tilt45":
        h = 0.5 * math.radians(45.0)
        return np.array([math.cos(h), math.sin(h), 0.0, 0.0])
    return _IDENT[0].copy()


class PoseSymmetry:
    """The symmetry the pose error of one object uses (`symmetric_rotation_error` args)."""

    def __init__(self, symmetries: np.ndarray, axis: np.ndarray | None, free: bool) -> None:
        self.symmetries = symmetries
        """Discrete symmetry rotations (object frame), [K, 4]."""
        self.axis = axis
        """Axis of the free rotation (object frame), or None."""
        self.free = free
        """Every orientation counts (the sphere): the error is 0."""


def pose_symmetry(obj: str, symmetries: np.ndarray) -> PoseSymmetry:
    """Symmetry of object `obj` for the pose error: pen, barbell, board and ring by their
    line (free about it, either sign), cross3d by its own group `symmetries`, the sphere
    free."""
    if obj in _LINE:
        u = np.asarray(_LINE[obj][0], dtype=float)
        # A half turn about an axis normal to u flips the line.
        n = np.cross(u, [0.0, 1.0, 0.0] if abs(u[1]) < 0.9 else [1.0, 0.0, 0.0])
        n /= np.linalg.norm(n)
        flip = np.array([[0.0, *n]])
        return PoseSymmetry(np.concatenate([_IDENT, flip]), u, False)
    if obj == "sphere":
        return PoseSymmetry(_IDENT, None, True)
    return PoseSymmetry(np.asarray(symmetries, dtype=float), None, False)

"""Batched quaternion maths (MuJoCo's `w, x, y, z` order) and symmetry-aware rotation error."""

from __future__ import annotations

import numpy as np

__all__ = [
    "quat_conj",
    "quat_from_axis_angle",
    "quat_mul",
    "quat_rotate",
    "random_quat",
    "random_unit_vectors",
    "rotation_angle",
    "symmetric_rotation_error",
]


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), shape [..., 4]."""
    out = np.array(q, dtype=float, copy=True)
    out[..., 1:] *= -1.0
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product `a * b` (rotate by b, then by a), broadcast over [..., 4]."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors [..., 3] by unit quaternions [..., 4] (broadcast)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Quaternions [..., 4] of rotations by `angle` [rad] about unit `axis` [..., 3]."""
    axis = np.asarray(axis, dtype=float)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def random_unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    """`n` directions uniform on the unit sphere, shape [n, 3]."""
    v = rng.standard_normal((n, 3))
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    # A zero vector has probability 0; the guard only keeps the maths finite.
    return v / np.maximum(norm, 1e-12)


def random_quat(rng: np.random.Generator, n: int) -> np.ndarray:
    """`n` rotations uniform on SO(3) (normalized 4D Gaussians), shape [n, 4], w >= 0."""
    q = rng.standard_normal((n, 4))
    q /= np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def rotation_angle(q: np.ndarray) -> np.ndarray:
    """Angle of the rotation a unit quaternion represents, in [0, pi] [rad], shape [...]."""
    q = np.asarray(q, dtype=float)
    w = np.abs(q[..., 0])
    xyz = np.linalg.norm(q[..., 1:], axis=-1)
    return 2.0 * np.arctan2(xyz, w)


def symmetric_rotation_error(
    q: np.ndarray,
    q_goal: np.ndarray,
    symmetries: np.ndarray | None = None,
    axis: np.ndarray | None = None,
) -> np.ndarray:
    """Smallest rotation [rad] from `q_goal` to `q` modulo the object's symmetry, shape [N].

    Args:
      q: object orientations, [N, 4].
      q_goal: goal orientations, [N, 4].
      symmetries: rotations `g` (object frame) that map the object onto itself, [K, 4];
        the error is `min_g angle(q_goal^-1 * q * g)`. None means only the identity.
      axis: unit axis (object frame) of a continuous symmetry, [3]; the rotation about it
        is free, so the error is the angle between the axis directions `R(q g) a` and
        `R(q_goal) a` (the geodesic distance to the goal's coset).
    """
    q = np.asarray(q, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    if symmetries is None or len(symmetries) == 0:
        symmetries = np.array([[1.0, 0.0, 0.0, 0.0]])
    g = np.asarray(symmetries, dtype=float)  # (K, 4)
    qg = quat_mul(q[:, None, :], g[None, :, :])  # (N, K, 4)
    if axis is None:
        rel = quat_mul(quat_conj(q_goal)[:, None, :], qg)  # (N, K, 4)
        return rotation_angle(rel).min(axis=1)
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    cur = quat_rotate(qg, a)  # (N, K, 3)
    goal = quat_rotate(q_goal, a)[:, None, :]  # (N, 1, 3)
    cos = np.clip(np.sum(cur * goal, axis=-1), -1.0, 1.0)
    return np.arccos(cos).min(axis=1)

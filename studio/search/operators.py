"""Genetic operators of Algorithm 1 on normalized design vectors: crossover, mutation, clamp.

Every operator works in the normalized design space `[0, 1]^D` of `studio.design.normalize`
(each parameter scaled by its range, `SEARCH_NAMES` order) *(ours: docs/search.md)*.
Normalization is affine and increasing per parameter, so clamping to `[0, 1]` is exactly the
paper's `MAX(MIN(theta, theta_U), theta_L)` in design units, and a mutation range `theta_M`
given as a fraction of each range equals `theta_M * (max - min)` in mm or degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.errors import SearchError

__all__ = ["Proposal", "clamp", "crossover", "mutate", "nearest_source", "propose",
           "sample_parents"]


def crossover(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Element-wise random crossover: each element from `a` or `b` with probability 1/2.

    Args:
      a, b: parent vectors, (D,).
      rng: the search's random generator (advanced by D uniform draws).

    Returns:
      The child, (D,): `child[j]` is `a[j]` or `b[j]`.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise SearchError(f"crossover of vectors of shapes {a.shape} and {b.shape}")
    take_a = rng.random(a.shape) < 0.5  # (D,)
    return np.where(take_a, a, b)


def mutate(x: np.ndarray, theta_m: float | np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Add uniform noise `n ~ U([-theta_M, theta_M])`, element-wise (no clamping here).

    Args:
      x: vector, (D,).
      theta_m: mutation range per element, a scalar or (D,), in normalized units.
      rng: the search's random generator (advanced by D uniform draws).
    """
    x = np.asarray(x, dtype=float)
    theta = np.broadcast_to(np.asarray(theta_m, dtype=float), x.shape)
    if np.any(theta < 0) or not np.all(np.isfinite(theta)):
        raise SearchError(f"mutation range theta_M = {theta_m!r}; must be finite and >= 0")
    moved: np.ndarray = x + rng.uniform(-1.0, 1.0, x.shape) * theta
    return moved


def clamp(x: np.ndarray) -> np.ndarray:
    """Clamp a normalized vector to the design bounds, `[0, 1]` per element."""
    clamped: np.ndarray = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return clamped


def nearest_source(pool: np.ndarray, x: np.ndarray) -> int:
    """Row of `pool` (P, D) nearest to `x` (D,) in Euclidean distance; ties: the first row."""
    pool = np.atleast_2d(np.asarray(pool, dtype=float))
    if pool.shape[0] == 0:
        raise SearchError("the pool is empty: no source design to transfer from")
    return int(np.argmin(np.linalg.norm(pool - np.asarray(x, dtype=float), axis=1)))


def sample_parents(n_pool: int, rng: np.random.Generator) -> tuple[int, int]:
    """Two pool rows, uniformly: distinct when the pool has two or more designs."""
    if n_pool < 1:
        raise SearchError("the pool is empty: no parents to sample")
    if n_pool == 1:
        return 0, 0
    i, j = rng.choice(n_pool, size=2, replace=False)
    return int(i), int(j)


@dataclass(frozen=True)
class Proposal:
    """One new candidate of Algorithm 1 and where it comes from (rows of the pool array)."""

    parents: tuple[int, int]
    """Pool rows of the two parents."""
    vector: np.ndarray
    """The candidate, normalized and clamped, (D,)."""
    source: int
    """Pool row of the nearest design, whose policy the transfer starts from."""


def propose(pool: np.ndarray, theta_m: float | np.ndarray,
            rng: np.random.Generator) -> Proposal:
    """Algorithm 1, lines 4-8: sample parents, crossover, mutate, clamp, nearest source.

    Args:
      pool: normalized vectors of the pool designs, (P, D).
      theta_m: mutation range, scalar or (D,), normalized units.
      rng: the search's generator; the draws are parents, crossover mask, then noise.
    """
    pool = np.atleast_2d(np.asarray(pool, dtype=float))
    i, j = sample_parents(pool.shape[0], rng)
    child = clamp(mutate(crossover(pool[i], pool[j], rng), theta_m, rng))
    return Proposal((i, j), child, nearest_source(pool, child))

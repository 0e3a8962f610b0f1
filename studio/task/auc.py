"""The robustness metric's maths: the force grid and M = (1/Fmax) * integral of S(F) dF."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from studio.errors import SimError

__all__ = ["CI95_Z", "F_MAX", "auc", "check_force_grid", "difference_verdict", "force_grid",
           "mean_se", "passes_q"]

F_MAX = 1.0
"""Largest external force of the metric, the paper's Fmax [N]."""


def force_grid(levels: int = 11, f_max: float = F_MAX) -> np.ndarray:
    """`levels` evenly spaced force magnitudes from 0 to `f_max` [N], shape [levels]."""
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 2:
        raise SimError(f"force levels = {levels!r}; need an integer >= 2 (0 N and Fmax)")
    if not np.isfinite(f_max) or f_max <= 0:
        raise SimError(f"Fmax = {f_max!r} N; must be a positive number")
    return np.linspace(0.0, float(f_max), int(levels))


def check_force_grid(forces: Sequence[float] | np.ndarray) -> np.ndarray:
    """Validate a force grid: finite, starting at 0 N, strictly increasing; returns it [N]."""
    try:
        f = np.asarray(forces, dtype=float)
    except (TypeError, ValueError):
        raise SimError(f"force grid {forces!r} is not a list of numbers [N]") from None
    if f.ndim != 1 or f.size < 2:
        raise SimError(f"force grid {f.tolist()} needs at least two levels, 0 N and Fmax")
    if not np.all(np.isfinite(f)):
        raise SimError(f"force grid {f.tolist()} has a value that is not finite")
    if np.any(f < 0):
        raise SimError(f"force grid {f.tolist()} has a negative force; forces are >= 0 N")
    if np.any(np.diff(f) <= 0):
        raise SimError(f"force grid {f.tolist()} is not strictly increasing")
    if f[0] != 0.0:
        raise SimError(f"force grid {f.tolist()} must start at 0 N (the integral is from 0)")
    return f


def auc(forces: Sequence[float] | np.ndarray, success: Sequence[float] | np.ndarray) -> float:
    """M = (1/Fmax) * trapezoid integral of S over [0, Fmax], in [0, 1]; Fmax = forces[-1].

    Args:
      forces: strictly increasing force magnitudes from 0 N, [K].
      success: success rates S(F) in [0, 1] at those forces, [K].
    """
    f = check_force_grid(forces)
    s = np.asarray(success, dtype=float)
    if s.shape != f.shape:
        raise SimError(f"success rates have shape {s.shape}; the force grid has {f.shape}")
    if np.any(~np.isfinite(s)) or np.any(s < 0) or np.any(s > 1):
        raise SimError(f"success rates {s.tolist()} must lie in [0, 1]")
    area = float(np.sum(0.5 * (s[1:] + s[:-1]) * np.diff(f)))
    return area / float(f[-1])


CI95_Z = 1.96
"""Normal quantile of a two-sided 95 % interval: ci95 = mean +- CI95_Z x SE."""


def mean_se(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the mean, sd / sqrt(n) with the sample sd (ddof 1).

    Args:
      values: independent replicates, e.g. M of each goal index [%], [n]; n >= 1 (with one
        value the SE is NaN: nothing to estimate the spread from).
    """
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise SimError(f"mean_se needs at least one finite value; got {v.tolist()}")
    if v.size == 1:
        return float(v[0]), float("nan")
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size))


def passes_q(auc: float, q: float) -> bool:
    """The threshold rule, one everywhere: M = `auc` [%] passes q [%] when it reaches it.

    A stepping stone that passes is not fine-tuned (or its fine-tuning succeeded) and joins the
    search's pool; `train_to_threshold` stops at the first score that passes.
    """
    return bool(auc >= q)


def difference_verdict(diff: float, se: float, z: float = 2.0) -> str:
    """How a paired difference B - A [%] with standard error `se` reads: `a gain beyond 2 SE`,
    `a loss beyond 2 SE`, `inside the noise` (|diff| <= z SE), or `no SE` (se unknown)."""
    if not math.isfinite(se):
        return "no SE"
    if abs(diff) <= z * se:
        return "inside the noise"
    return f"a {'gain' if diff > 0 else 'loss'} beyond {z:g} SE"

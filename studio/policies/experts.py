"""Shipped expert policies (package data `studio/policies/experts/<preset>.pt`, the reorient
level's in `experts/reorient/`) and the nearest seed's expert."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import numpy as np

from studio.design import PRESETS, HandDesign

__all__ = ["POLICY_DIR", "nearest_seed_policy", "shipped"]

# Package data on the file system (a regular or editable install); zip imports are not supported.
POLICY_DIR = Path(str(files("studio.policies").joinpath("experts")))
"""Shipped expert policies, `<preset>.pt`, installed with the package."""


def shipped(level: str = "grasp") -> dict[str, Path]:
    """Preset name -> shipped expert file of the task level, for the experts that exist."""
    folder = POLICY_DIR if level == "grasp" else POLICY_DIR / level
    return {p.stem: p for p in sorted(folder.glob("*.pt")) if p.stem in PRESETS}


def nearest_seed_policy(design: HandDesign) -> Path | None:
    """The shipped expert of the seed design nearest to `design` (normalized distance)."""
    experts = shipped()
    if not experts:
        return None
    x = design.normalized()
    best = min(experts, key=lambda k: float(np.linalg.norm(PRESETS[k].normalized() - x)))
    return experts[best]

"""Shipped expert policies (assets/policies/<preset>.pt; the reorient level's in
assets/policies/reorient/) and the nearest seed's expert."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.design import PRESETS, HandDesign

__all__ = ["POLICY_DIR", "nearest_seed_policy", "shipped"]

POLICY_DIR = Path(__file__).resolve().parents[2] / "assets" / "policies"
"""Shipped expert policies, `<preset>.pt` (assets/policies in the repository)."""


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

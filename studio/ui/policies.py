"""Policies the studio can play: the scripted grasp, a held-still hand, shipped experts."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.design import PRESETS, HandDesign

__all__ = ["POLICY_DIR", "nearest_seed_policy", "policy_choices"]

POLICY_DIR = Path(__file__).resolve().parents[2] / "assets" / "policies"
"""Shipped expert policies, `<preset>.pt` (assets/policies in the repository)."""


def shipped() -> dict[str, Path]:
    """Preset name -> shipped expert file, for the experts that exist."""
    return {p.stem: p for p in sorted(POLICY_DIR.glob("*.pt")) if p.stem in PRESETS}


def nearest_seed_policy(design: HandDesign) -> str | None:
    """The shipped expert of the seed design nearest to `design` (normalized distance)."""
    experts = shipped()
    if not experts:
        return None
    x = design.normalized()
    best = min(experts, key=lambda k: float(np.linalg.norm(PRESETS[k].normalized() - x)))
    return str(experts[best])


def policy_choices(design: HandDesign) -> dict[str, str]:
    """Dropdown label -> policy reference for `studio.sim.policy.make_policy`."""
    out: dict[str, str] = {}
    near = nearest_seed_policy(design)
    if near is not None:
        out[f"expert of nearest seed ({Path(near).stem})"] = near
    out["scripted grasp"] = "scripted"
    out["hold still"] = "none"
    for name, path in shipped().items():
        out[f"expert {name}"] = str(path)
    return out

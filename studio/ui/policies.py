"""Policies the studio offers: the nearest seed's expert, the scripted grasp, a held-still
hand, and every shipped expert."""

from __future__ import annotations

from studio.design import HandDesign
from studio.sim.experts import nearest_seed_policy, shipped

__all__ = ["policy_choices"]


def policy_choices(design: HandDesign) -> dict[str, str]:
    """Dropdown label -> policy reference for `studio.sim.policy.make_policy`."""
    out: dict[str, str] = {}
    near = nearest_seed_policy(design)
    if near is not None:
        out[f"expert of nearest seed ({near.stem})"] = str(near)
    out["scripted grasp"] = "scripted"
    out["hold still"] = "none"
    for name, path in shipped().items():
        out[f"expert {name}"] = str(path)
    return out

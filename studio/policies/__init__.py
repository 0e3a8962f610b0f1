"""Controllers for the task: hold still, the scripted grasp, residual PPO policies, checkpoints,
and teleoperation (a person's commands as a policy).

Shipped experts are package data in `studio/policies/experts/` (see `experts.shipped`).
Everything here needs MuJoCo or torch, so names load on first access.
"""

from __future__ import annotations

from studio.lazy import lazy_getattr

__all__ = [
    "POLICY_DIR",
    "HandCommand",
    "HoldStill",
    "MLPPolicy",
    "ResidualPolicy",
    "ScriptedPolicy",
    "TeleopPolicy",
    "load_policy",
    "make_policy",
    "nearest_seed_policy",
    "shipped",
]

_LAZY = {
    "HoldStill": "studio.policies.builtin",
    "ScriptedPolicy": "studio.policies.builtin",
    "make_policy": "studio.policies.factory",
    "MLPPolicy": "studio.policies.checkpoint",
    "load_policy": "studio.policies.checkpoint",
    "ResidualPolicy": "studio.policies.residual",
    "HandCommand": "studio.policies.teleop",
    "TeleopPolicy": "studio.policies.teleop",
    "POLICY_DIR": "studio.policies.experts",
    "nearest_seed_policy": "studio.policies.experts",
    "shipped": "studio.policies.experts",
}


__getattr__ = lazy_getattr(__name__, _LAZY)

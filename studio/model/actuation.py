"""How the hand is driven: `joint` (16 position servos, the paper's simulation) or `tendon`
(12 actuators as on the real hand, DIP-PIP coupled by a fixed tendon)."""

from __future__ import annotations

from typing import Literal

from studio.errors import SimError

__all__ = ["ACTUATIONS", "Actuation", "check_actuation"]

Actuation = Literal["joint", "tendon"]
ACTUATIONS: tuple[str, ...] = ("joint", "tendon")
"""Actuation names, the CLI's and the UI's choices."""


def check_actuation(actuation: str) -> None:
    """Raise SimError naming the allowed modes unless `actuation` is one."""
    if actuation not in ACTUATIONS:
        raise SimError(f"actuation {actuation!r} is not allowed; allowed: {', '.join(ACTUATIONS)}")

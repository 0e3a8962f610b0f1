"""Network sizes a checkpoint or a training config declares, checked before anything is built.

A policy file says how large its network is (`hidden`, `obs_dim`, `act_dim`) and carries the
tensors; torch would allocate whatever the numbers say (`[20000, 20000]`: gigabytes) before
noticing that the tensors do not fit. So the declared sizes are checked first against caps,
against the task's observation and action sizes, and against the shapes of the tensors the
file really holds; only a network that passes is built.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from studio.errors import SimError
from studio.text import short

__all__ = ["MAX_LAYERS", "MAX_PARAMETERS", "MAX_WIDTH", "actor_critic_shapes",
           "check_hidden", "check_shapes", "mlp_shapes"]

MAX_LAYERS = 8
"""Most hidden layers a network may declare (the studio trains 2)."""
MAX_WIDTH = 4096
"""Widest hidden layer a network may declare (the studio trains 256)."""
MAX_PARAMETERS = 20_000_000
"""Most weights a declared network may have in all (80 MB of float32; a 256 x 256 actor-critic
of the hand has about 0.2 M)."""


def check_hidden(value: Any, where: str) -> tuple[int, ...]:
    """`value` as hidden layer widths: a list of 1 to MAX_LAYERS integers (not booleans),
    each in [1, MAX_WIDTH]; else SimError naming `where`, the value and what is allowed."""
    ok = isinstance(value, (list, tuple)) and 1 <= len(value) <= MAX_LAYERS and all(
        isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= MAX_WIDTH for h in value)
    if not ok:
        raise SimError(f"{where}: hidden sizes {short(value)} are not allowed; allowed: a "
                       f"list of 1 to {MAX_LAYERS} layer widths, each an integer in "
                       f"[1, {MAX_WIDTH}]")
    return tuple(value)


def mlp_shapes(prefix: str, inp: int, hidden: tuple[int, ...], out: int
               ) -> dict[str, tuple[int, ...]]:
    """Tensor shapes of a `Sequential(Linear, act, ..., Linear)` from `inp` to `out`."""
    shapes: dict[str, tuple[int, ...]] = {}
    width = inp
    for i, h in enumerate((*hidden, out)):
        shapes[f"{prefix}{2 * i}.weight"] = (h, width)
        shapes[f"{prefix}{2 * i}.bias"] = (h,)
        width = h
    return shapes


def actor_critic_shapes(obs_dim: int, act_dim: int, hidden: tuple[int, ...]
                        ) -> dict[str, tuple[int, ...]]:
    """Tensor shapes of `studio.policies.networks.ActorCritic(obs_dim, act_dim, hidden)`'s
    state dict (a test checks them against the class)."""
    return {"norm.mean": (obs_dim,), "norm.var": (obs_dim,), "norm.count": (),
            **mlp_shapes("actor.", obs_dim, hidden, act_dim),
            **mlp_shapes("critic.", obs_dim, hidden, 1),
            "log_std": (act_dim,), "act_unit": (act_dim,), "v_mean": (), "v_std": (),
            "v_updates": ()}


def check_shapes(state_dict: Any, expected: Mapping[str, tuple[int, ...]], where: str,
                 declared: str, optional: frozenset[str] = frozenset()) -> None:
    """Check that `state_dict` holds exactly the tensors of `expected` (those in `optional`
    may be missing), each of its shape, and that the declared network is within
    MAX_PARAMETERS; else SimError naming the first tensor that does not fit."""
    n = sum(math.prod(s) for s in expected.values())
    if n > MAX_PARAMETERS:
        raise SimError(f"{where}: its declared network ({declared}) has {n:,} weights; "
                       f"allowed: at most {MAX_PARAMETERS:,}")
    if not isinstance(state_dict, Mapping):
        raise SimError(f"{where}: its weights are not a mapping of tensors")
    for key, shape in expected.items():
        if key not in state_dict:
            if key in optional:
                continue
            raise SimError(f"{where}: its weights lack tensor {short(key)} of its declared "
                           f"network ({declared})")
        got = getattr(state_dict[key], "shape", None)
        if got is None or tuple(got) != shape:
            have = "not a tensor" if got is None else f"of shape {list(got)}"
            raise SimError(f"{where}: its tensor {key!r} is {have}; its declared network "
                           f"({declared}) needs shape {list(shape)}")
    extra = [k for k in state_dict if k not in expected]
    if extra:
        raise SimError(f"{where}: its weights hold tensor {short(extra[0])}, which its "
                       f"declared network ({declared}) does not have")

"""A training folder's records: the `state.pt` training-state format and its config.json."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import torch

from studio.atomic import write_bytes_atomic
from studio.errors import SimError
from studio.learn.ppo import TrainState
from studio.text import check_text, short

__all__ = ["STATE_FORMAT", "STATE_VERSION", "check_count", "focus_cells", "focus_counts",
           "load_state", "read_train_config", "save_state"]


STATE_FORMAT = "dash-train-state"
"""Value of the `format` key of a training folder's `state.pt`."""
STATE_VERSION = 1
_STATE_KEYS = ("model", "optimizer", "lr", "iteration", "steps", "wall_s", "curve", "torch_rng")


def load_state(path: Path) -> dict[str, Any]:
    """Read a `state.pt` safely (`weights_only=True`: tensors and plain values, never code)
    and check its shape; anything else is one SimError that says to restart the training."""
    restart = ("; it cannot be resumed: start the training again with `studio train "
               "--design ...`")
    try:
        from studio.policies.checkpoint import load_plain

        doc = load_plain(path)
    except Exception as exc:  # noqa: BLE001 - whatever the bytes are, refuse them whole
        from studio.policies.checkpoint import load_failure

        raise SimError(f"training state {str(path)!r} is unreadable: {load_failure(exc)}"
                       f"{restart}") from None
    if not isinstance(doc, dict):
        raise SimError(f"training state {str(path)!r} is not a training state (a "
                       f"{type(doc).__name__}){restart}")
    # Files of the first version carry no format key; their content is the same.
    if doc.get("format", STATE_FORMAT) != STATE_FORMAT or \
            doc.get("version", STATE_VERSION) != STATE_VERSION:
        raise SimError(f"training state {str(path)!r} has format {doc.get('format')!r} "
                       f"version {doc.get('version')!r}; this studio reads {STATE_FORMAT!r} "
                       f"version {STATE_VERSION}{restart}")
    missing = [k for k in _STATE_KEYS if k not in doc]
    ok = not missing and isinstance(doc["model"], dict) and isinstance(doc["optimizer"], dict) \
        and isinstance(doc["torch_rng"], torch.Tensor) and isinstance(doc["curve"], list) \
        and all(isinstance(doc[k], (int, float)) and not isinstance(doc[k], bool)
                for k in ("lr", "iteration", "steps", "wall_s"))
    if not ok:
        what = f"lacks {missing[0]!r}" if missing else "has entries of the wrong type"
        raise SimError(f"training state {str(path)!r} {what}{restart}")
    return doc


def read_train_config(folder: Path) -> dict[str, Any]:
    """A training folder's config.json (SimError if it is not one `studio train` wrote)."""
    path = Path(folder) / "config.json"
    try:
        meta = json.loads(path.read_bytes())
        int(meta["ppo"]["total_steps"])
    except (OSError, ValueError, KeyError, TypeError, IndexError, RecursionError):
        raise SimError(f"{str(path)!r} is not the config.json of a training written by "
                       f"`studio train`") from None
    check_text(meta, str(path), SimError)
    return dict(meta)


def save_state(state: TrainState, path: Path) -> None:
    """Write `state` as a `state.pt` at `path`, atomically: tensors and plain values only,
    read back with `load_state` (torch.load(weights_only=True)). Records the torch RNG."""
    buf = io.BytesIO()
    torch.save({"format": STATE_FORMAT, "version": STATE_VERSION,
                "model": state.model.state_dict(), "optimizer": state.optimizer.state_dict(),
                "lr": float(state.lr), "iteration": int(state.iteration),
                "steps": int(state.steps), "wall_s": float(state.wall_s),
                "curve": [{k: float(v) for k, v in m.items()} for m in state.curve],
                "torch_rng": torch.get_rng_state()}, buf)
    write_bytes_atomic(path, buf.getvalue())


def check_count(meta: dict[str, Any], key: str) -> None:
    """A training config's `key` (if present; `seed` any integer, the others >= 0)."""
    if key not in meta and key in ("eval_every", "eval_goals"):
        return
    value, low = meta[key], None if key == "seed" else 0
    if isinstance(value, bool) or not isinstance(value, int) or (low is not None and
                                                                 value < low):
        floor = "" if low is None else f" >= {low}"
        raise SimError(f"{key!r} = {short(value)}; allowed: an integer{floor}")


def focus_cells(meta: dict[str, Any], cfg_path: Path) -> dict[str, int] | None:
    """The rows per cell a training focused per cell recorded (None: not per cell)."""
    focus = meta.get("focus")
    if not isinstance(focus, dict) or "rows_per_cell" not in focus:
        return None
    try:
        return {str(k): int(v) for k, v in focus["rows_per_cell"].items()}
    except (TypeError, ValueError, AttributeError):
        raise SimError(f"{str(cfg_path)!r}: its focus record's rows_per_cell is not "
                       f"{{cell: rows}}; start the training again") from None


def focus_counts(meta: dict[str, Any], cfg_path: Path) -> list[int] | None:
    """The rows per instance a focused training recorded (None: even rows, or per cell)."""
    focus = meta.get("focus")
    if focus is None or (isinstance(focus, dict) and "rows_per_cell" in focus):
        return None
    try:
        counts = [int(v) for v in focus["rows_per_instance"].values()]
    except (KeyError, TypeError, ValueError, AttributeError):
        raise SimError(f"{str(cfg_path)!r}: its focus record lacks rows_per_instance; start "
                       f"the training again") from None
    return counts

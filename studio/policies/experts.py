"""Shipped expert policies (package data `studio/policies/experts/<preset>.pt`, the reorient
level's in `experts/reorient/`) and the nearest seed's expert."""

from __future__ import annotations

from collections.abc import Mapping
from importlib.resources import files
from pathlib import Path

import numpy as np

from studio.design import PRESETS, HandDesign

__all__ = ["POLICY_DIR", "expert_metric_version", "is_current", "nearest_seed_policy",
           "portable_ref", "shipped"]

# Package data on the file system (a regular or editable install); zip imports are not supported.
POLICY_DIR = Path(str(files("studio.policies").joinpath("experts")))
"""Shipped expert policies, `<preset>.pt`, installed with the package."""


def portable_ref(path: str | Path, folder: str | Path) -> str:
    """How a file that records another (a policy fine-tuned from `path`, its gate inherited
    from it) names it without a machine path: `experts/<rel>` for a shipped expert, else the
    path relative to `folder` (the recording file's folder), which stays true when a run
    folder is moved or shipped as a demo."""
    import os

    source = Path(path).resolve()
    try:
        return f"experts/{source.relative_to(POLICY_DIR.resolve()).as_posix()}"
    except ValueError:
        return Path(os.path.relpath(source, Path(folder).resolve())).as_posix()


def shipped(level: str = "grasp") -> dict[str, Path]:
    """Preset name -> shipped expert file of the task level, for the experts that exist."""
    folder = POLICY_DIR if level == "grasp" else POLICY_DIR / level
    return {p.stem: p for p in sorted(folder.glob("*.pt")) if p.stem in PRESETS}


def nearest_seed_policy(design: HandDesign, level: str = "grasp",
                        experts: Mapping[str, Path] | None = None,
                        current_only: bool = False) -> Path | None:
    """The expert of the seed design nearest to `design` (normalized distance) among
    `experts` (preset -> file; default the shipped ones of `level`); `current_only` leaves
    out those trained under an older metric than `level`'s."""
    experts = dict(shipped(level) if experts is None else experts)
    if current_only:
        experts = {k: p for k, p in experts.items() if is_current(p, level)}
    if not experts:
        return None
    x = design.normalized()
    best = min(experts, key=lambda k: float(np.linalg.norm(PRESETS[k].normalized() - x)))
    return experts[best]


def expert_metric_version(path: str | Path) -> str | None:
    """The metric version a policy was trained under: its checkpoint's training record, else
    the `<stem>.metric.json` beside it; None when neither says (trained before versions were
    recorded: grasp-v1)."""
    import json

    from studio.policies.checkpoint import load_checkpoint

    p = Path(path)
    try:
        training = load_checkpoint(p)[1].get("training") or {}
    except Exception:  # noqa: BLE001  # unreadable: its loader reports that when it is used
        training = {}
    if training.get("metric_version"):
        return str(training["metric_version"])
    sidecar = p.with_suffix(".metric.json")
    try:
        return str(json.loads(sidecar.read_text(encoding="utf-8"))["metric_version"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def is_current(path: str | Path, level: str = "grasp") -> bool:
    """Whether a policy was trained under the metric this studio scores (its level's)."""
    from studio.task.definition import TaskConfig

    return expert_metric_version(path) == TaskConfig(level=level).metric_version

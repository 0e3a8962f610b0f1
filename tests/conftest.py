"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run `studio ARGS` in a subprocess, as a user would."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "studio.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


def design_doc(**params: object) -> str:
    """Design file text of v5 with `params` changed (or added)."""
    import json

    from studio.design import PRESETS

    base: dict[str, object] = dict(PRESETS["v5"].parameters())
    base.update(params)
    return json.dumps({"schema_version": 1, "name": "t", "parameters": base})


@pytest.fixture
def cli():
    return run_cli


def _expert_copies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                   stale: tuple[str, ...]) -> Path:
    """A folder in place of `POLICY_DIR` holding the shipped experts' weights re-labelled as
    trained under the current metric of their level (as a retraining would leave them), but
    those named in `stale`, whose copy carries no metric version (read as grasp-v1)."""
    import torch

    from studio.policies import experts
    from studio.task.definition import TaskConfig

    folder = tmp_path / "experts"
    for level, sub in (("grasp", ""), ("poses", "poses"), ("reorient", "reorient")):
        src, dst = experts.POLICY_DIR / sub, folder / sub
        dst.mkdir(parents=True, exist_ok=True)
        for entry in src.glob("*.pt"):
            doc = torch.load(entry, map_location="cpu", weights_only=True)
            training = dict(doc.get("training") or {})
            training.pop("metric_version", None)
            if not (level == "grasp" and entry.stem in stale):
                training["metric_version"] = TaskConfig(level=level).metric_version
            doc["training"] = training
            torch.save(doc, dst / entry.name)
    monkeypatch.setattr(experts, "POLICY_DIR", folder)
    return folder


@pytest.fixture
def current_experts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The shipped experts as if trained under the current metric (`_expert_copies`), in
    place of `POLICY_DIR`; returns the folder. The shipped ones are older (benchmark v2)."""
    return _expert_copies(tmp_path, monkeypatch, ())


@pytest.fixture
def stale_v3(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The experts of `current_experts` with v3's made stale: its copy has no metric version
    of its training (a policy trained before versions were recorded reads as grasp-v1).
    Returns the stale file."""
    return _expert_copies(tmp_path, monkeypatch, ("v3",)) / "v3.pt"

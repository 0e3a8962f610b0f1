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


@pytest.fixture
def stale_v3(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The shipped experts with v3's made stale: a folder holding the other experts as they
    ship and a copy of v3's without the metric version of its training (a policy trained
    before versions were recorded reads as grasp-v1), in place of `POLICY_DIR`. Returns the
    stale file."""
    import torch

    from studio.policies import experts

    folder = tmp_path / "experts"
    folder.mkdir()
    for entry in experts.POLICY_DIR.iterdir():
        if not entry.name.startswith("v3."):
            (folder / entry.name).symlink_to(entry)
    doc = torch.load(experts.POLICY_DIR / "v3.pt", map_location="cpu", weights_only=True)
    doc["training"] = {k: v for k, v in doc["training"].items() if k != "metric_version"}
    stale = folder / "v3.pt"
    torch.save(doc, stale)
    monkeypatch.setattr(experts, "POLICY_DIR", folder)
    return stale

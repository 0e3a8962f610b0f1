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

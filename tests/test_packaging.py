"""A non-editable install (the wheel in a fresh venv) finds the shipped experts."""

from __future__ import annotations

import json
import os
import site
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT

pytestmark = pytest.mark.wheel


def test_the_wheel_in_a_fresh_venv_finds_the_shipped_expert(tmp_path):
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(wheels), str(ROOT)],
                   check=True, capture_output=True, text=True, timeout=600)
    (wheel,) = wheels.glob("dash_studio-*.whl")
    # The PrusaSlicer profiles of docs/printing.md ship as package data.
    with zipfile.ZipFile(wheel) as zf:
        profiles = {n.rsplit("/", 1)[1] for n in zf.namelist()
                    if n.startswith("studio/geometry/print_profiles/")}
    assert profiles == {"printer.ini", "ninjaflex_edge.ini", "pla.ini", "finger.ini",
                        "palm.ini", "housing.ini", "wedge.ini"}
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                    str(wheel)], check=True, capture_output=True, text=True, timeout=600)
    # The dependencies come from this interpreter's site-packages on PYTHONPATH (not a site
    # dir, so its editable-install hook is not read); `studio` itself only from the wheel.
    deps = os.pathsep.join(site.getsitepackages())
    env = {**os.environ, "PYTHONPATH": deps, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    run = subprocess.run([str(env_dir / "bin" / "studio"), "evaluate", "--design", "v5",
                          "--goals", "1", "--object", "board", "--scale", "1", "--json"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600,
                         check=False)
    assert run.returncode == 0, run.stderr
    doc = json.loads(run.stdout)
    # The shipped v5 expert (trained under benchmark v3: `auto` scores it) is the one inside
    # the venv, not the repository's.
    installed = str(env_dir.resolve())
    path = doc["policy"]
    assert path.endswith("experts/v5.pt") and Path(path).is_file(), path
    assert os.path.realpath(path).startswith(installed), path
    assert str(ROOT) not in path

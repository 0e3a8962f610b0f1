"""scripts/pose_pictures.py draws four pen pictures that are not blank and differ by pose."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import pytest
from conftest import ROOT

SCRIPT = ROOT / "scripts" / "pose_pictures.py"


def _script():
    spec = importlib.util.spec_from_file_location("pose_pictures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # imports numpy only: mujoco is imported when drawing
    return module


def _backend() -> str | None:
    """The offscreen GL backend the script would use, or None when none works."""
    pictures = _script()
    if "MUJOCO_GL" in os.environ:
        return os.environ["MUJOCO_GL"] if pictures._gl_works(os.environ["MUJOCO_GL"]) else None
    return next((b for b in ("egl", "osmesa") if pictures._gl_works(b)), None)


# In a child process: MuJoCo picks its GL backend once, when this process may have imported it.
_DRAW = """
import importlib.util, sys
import numpy as np
spec = importlib.util.spec_from_file_location("pose_pictures", sys.argv[1])
pictures = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pictures)
images = [np.asarray(img) for img in pictures.pose_images(64, 48).values()]
assert all(im.shape == (48, 64, 3) and im.std() > 5.0 for im in images), "a blank picture"
rgb = [im.astype(int).transpose(2, 0, 1) for im in images]
pen = [int(((r > 120) & (g > 90) & (r - b > 90)).sum()) for r, g, b in rgb]  # yellow
assert min(pen) > 5, f"the yellow pen is missing from a picture: {pen} pixels"
for i in range(4):
    for j in range(i + 1, 4):
        assert np.abs(images[i].astype(int) - images[j]).sum() > 0, f"poses {i}, {j} look alike"
print("ok")
"""


def test_pose_pictures_render_distinct_pens():
    backend = _backend()
    if backend is None:
        pytest.skip("no offscreen GL backend (egl, osmesa) works here")
    env = {**os.environ, "MUJOCO_GL": backend, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", _DRAW, str(SCRIPT)], env=env,
                         capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")

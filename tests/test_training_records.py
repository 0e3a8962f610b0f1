"""A light tree: each shipped expert keeps a small training record beside its weights, and
the repository holds no training state (docs/policies.md#the-shipped-experts)."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess

import pandas as pd
import pytest
from conftest import ROOT
from PIL import Image

from studio.policies.experts import POLICY_DIR

RECORD_FILES = {"config.json", "curve.csv", "curve.png"}
RECORD_LIMIT = 100_000
"""Bytes a training record may take [B]."""
TREE_LIMIT = 25_000_000
"""Bytes the tracked files of the repository may take [B] (issue 36)."""


def _shipped() -> list[tuple[str, str]]:
    """(level, preset) of every shipped expert file."""
    found = []
    for path in sorted(POLICY_DIR.rglob("*.pt")):
        level = "grasp" if path.parent == POLICY_DIR else path.parent.name
        found.append((level, path.stem))
    return found


def test_every_shipped_expert_has_a_small_record_of_its_own_training():
    assert len(_shipped()) == 7
    for level, preset in _shipped():
        folder = POLICY_DIR if level == "grasp" else POLICY_DIR / level
        record = folder / f"{preset}.pt.record"
        assert {p.name for p in record.iterdir()} == RECORD_FILES, record
        size = sum(p.stat().st_size for p in record.iterdir())
        assert size < RECORD_LIMIT, f"{record}: {size} B"
        config = json.loads((record / "config.json").read_text())
        assert config["design"]["name"] == preset
        assert config.get("level", "grasp") == level
        curve = pd.read_csv(record / "curve.csv")
        assert curve["global_step"].iloc[-1] >= 300_000
        assert Image.open(record / "curve.png").size[0] > 800


def _tracked() -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    return [name for name in out.stdout.decode().split("\0") if name]


def test_the_tree_holds_no_training_state_and_stays_light():
    """No training state ships; one may sit under `checkpoints/` only while its training
    spans sessions (committed to be resumed, removed when it finishes: .gitignore)."""
    tracked = _tracked()
    states = [n for n in tracked if (n.endswith("/state.pt") or ".pt.train/" in n)
              and not n.startswith("checkpoints/")]
    assert not states, f"training states belong in git history, not the tree: {states[:5]}"
    size = sum((ROOT / n).stat().st_size for n in tracked if (ROOT / n).is_file())
    assert size < TREE_LIMIT, f"tracked files take {size / 1e6:.1f} MB"


def test_the_record_script_packs_a_training_folder(tmp_path):
    spec = importlib.util.spec_from_file_location("training_record",
                                                  ROOT / "scripts" / "training_record.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    train = tmp_path / "x.pt.train"
    train.mkdir()
    (train / "config.json").write_text('{"design": {"name": "v5"}}\n')
    (train / "state.pt").write_bytes(b"\0" * 1000)
    pd.DataFrame({"global_step": [0.0, 12600.0], "eval/auc": [81.45833333333, None]}).to_csv(
        train / "curve.csv", index=False)
    Image.new("RGBA", (40, 20), (10, 200, 30, 255)).save(train / "curve.png")
    record = module.pack(train)
    assert record == tmp_path / "x.pt.record"
    assert {p.name for p in record.iterdir()} == RECORD_FILES
    assert (record / "curve.csv").read_text().splitlines() == ["global_step,eval/auc",
                                                               "0,81.46", "12600,"]
    assert (record / "config.json").read_text() == (train / "config.json").read_text()
    assert Image.open(record / "curve.png").mode == "P"

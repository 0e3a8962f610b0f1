"""A training folder's state.pt holds tensors and plain values only and is read with
torch.load(weights_only=True): a crafted state.pt cannot run code, and is refused in one line."""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, replace
from pathlib import Path

import pytest
import torch

from studio.design import PRESETS
from studio.errors import SimError
from studio.learn.ppo import PPOConfig, new_state
from studio.learn.trainer import BUDGETS, _save, default_ppo

PACKAGE = Path(__file__).resolve().parents[1] / "studio"


class _Trap:
    """Unpickling this object creates the file `path` (what a crafted checkpoint could do)."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (open, (self.path, "w"))


def _training_folder(tmp_path: Path) -> Path:
    """A training folder as `studio train --design v5 --budget tiny` starts it (config.json)."""
    folder = tmp_path / "v5.pt.train"
    folder.mkdir()
    b = BUDGETS["tiny"]
    config = replace(default_ppo("none", None), total_steps=b.total_steps, seed=0)
    meta = {"design": PRESETS["v5"].to_json(), "budget": "tiny", "seed": 0, "init": None,
            "ppo": asdict(config), "envs_per_instance": b.envs_per_instance,
            "checkpoint_every": b.checkpoint_every, "base": "scripted",
            "residual_scale": None, "level": "grasp", "layout": {}}
    (folder / "config.json").write_text(json.dumps(meta))
    return folder


def test_no_unsafe_torch_load_in_the_package():
    hits = [f"{p.relative_to(PACKAGE)}:{n}" for p in PACKAGE.rglob("*.py")
            for n, line in enumerate(p.read_text().splitlines(), 1)
            if re.search(r"weights_only\s*=\s*False", line)]
    assert hits == []
    loads = [f"{p.relative_to(PACKAGE)}:{n}" for p in PACKAGE.rglob("*.py")
             for n, line in enumerate(p.read_text().splitlines(), 1)
             if "torch.load(" in line and "weights_only=True" not in line]
    assert loads == []


def test_a_booby_trapped_state_is_refused_unread(cli, tmp_path):
    folder = _training_folder(tmp_path)
    marker = tmp_path / "pwned"
    torch.save({"model": _Trap(marker), "optimizer": {}, "lr": 1e-3, "iteration": 0,
                "steps": 0, "wall_s": 0.0, "curve": [], "torch_rng": torch.get_rng_state()},
               folder / "state.pt")
    r = cli("train", "--resume", str(folder))
    assert not marker.exists()  # the pickle's code never ran
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "weights_only" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("studio train: error: "), r.stderr
    assert "holds objects other than tensors and plain values" in lines[0]
    assert "start the training again" in lines[0]


@pytest.mark.parametrize("content, expect", [
    (b"not a torch file", "is unreadable: not a torch file"),
    (None, "is not a training state (a list)"),
])
def test_unreadable_states_are_one_line(cli, tmp_path, content, expect):
    folder = _training_folder(tmp_path)
    if content is None:
        torch.save([1, 2, 3], folder / "state.pt")
    else:
        (folder / "state.pt").write_bytes(content)
    r = cli("train", "--resume", str(folder))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert expect in r.stderr and "start the training again" in r.stderr


def test_a_broken_training_config_is_one_line(cli, tmp_path):
    folder = tmp_path / "x.train"
    folder.mkdir()
    (folder / "config.json").write_bytes(b"\xff{")
    r = cli("train", "--resume", str(folder))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "is not the config.json of a training" in r.stderr


def _state_after_a_step():
    config = PPOConfig(hidden=(8,))
    state = new_state(6, 3, config)
    loss = state.model.value(torch.ones(4, 6)).sum()
    loss.backward()
    state.optimizer.step()  # the optimizer now has moments to save
    state.iteration, state.steps, state.wall_s, state.lr = 2, 3600, 1.25, 4e-4
    state.curve = [{"global_step": 1800.0, "charts/success_rate": float("nan"),
                    "charts/episodic_return": -0.25},
                   {"global_step": 3600.0, "charts/success_rate": 0.5,
                    "charts/episodic_return": 1.5}]
    return state


def test_a_saved_state_reads_back_exactly(tmp_path):
    from studio.learn.trainer import STATE_FORMAT, load_state

    state = _state_after_a_step()
    rng = torch.get_rng_state()
    meta = {"layout": {}, "design": PRESETS["v5"].to_json(), "budget": "tiny", "seed": 0}
    _save(state, tmp_path, tmp_path / "p.pt", meta)
    doc = load_state(tmp_path / "state.pt")
    assert doc["format"] == STATE_FORMAT
    assert (doc["lr"], doc["iteration"], doc["steps"], doc["wall_s"]) == (4e-4, 2, 3600, 1.25)
    assert doc["curve"][1] == state.curve[1] and math.isnan(doc["curve"][0]["charts/"
                                                                             "success_rate"])
    for k, v in state.model.state_dict().items():
        assert torch.equal(doc["model"][k], v)
    again = new_state(6, 3, PPOConfig(hidden=(8,)))  # the actor's and the critic's groups
    again.model.load_state_dict(doc["model"])
    opt = again.optimizer
    opt.load_state_dict(doc["optimizer"])
    assert [g["lr"] for g in opt.param_groups] == [g["lr"] for g in
                                                   state.optimizer.param_groups]
    for a, b in zip(opt.state.values(), state.optimizer.state.values(), strict=True):
        assert torch.equal(a["exp_avg"], b["exp_avg"])
        assert torch.equal(a["exp_avg_sq"], b["exp_avg_sq"])
    assert torch.equal(doc["torch_rng"], rng)


def test_a_state_of_the_first_format_still_loads(tmp_path):
    """The first state.pt had no format key but the same plain content: it is read as is."""
    from studio.learn.trainer import STATE_FORMAT, load_state

    state = _state_after_a_step()
    torch.save({"model": state.model.state_dict(), "optimizer": state.optimizer.state_dict(),
                "lr": state.lr, "iteration": state.iteration, "steps": state.steps,
                "wall_s": state.wall_s, "curve": state.curve,
                "torch_rng": torch.get_rng_state()}, tmp_path / "state.pt")
    assert load_state(tmp_path / "state.pt")["steps"] == 3600
    torch.save({"format": STATE_FORMAT, "version": 99}, tmp_path / "state.pt")
    with pytest.raises(SimError, match="version 99; this studio reads"):
        load_state(tmp_path / "state.pt")
    torch.save({"model": {}, "lr": 1.0}, tmp_path / "state.pt")
    with pytest.raises(SimError, match="lacks 'optimizer'"):
        load_state(tmp_path / "state.pt")

"""`studio search` sets the run's most-used config fields by flag (candidates, top K,
confirmation goals, validation, fine-tuning margin) over the budget and the --config file;
a bad value is one error line naming the flag, and a resume refuses them (docs/search.md)."""

from __future__ import annotations

import json

import pytest

from studio.cli import main
from studio.search import runner


@pytest.fixture
def captured(monkeypatch) -> dict:
    """Replace the foreground run with one that records the config it was given."""
    seen: dict = {}

    def fake(run_dir, config, resume=False, progress_fn=None, **overrides):
        seen["config"] = config
        return {"status": "finished", "designs_evaluated": 0, "pool_size": 0, "best": None}

    monkeypatch.setattr(runner, "run_foreground", fake)
    return seen


def test_flags_set_the_config_over_budget_and_file(tmp_path, captured) -> None:
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"confirm_top": 4, "tune_margin": 3.0, "N": 7}))
    assert main(["search", "--run-dir", str(tmp_path / "r"), "--budget", "standard",
                 "--config", str(cfg), "--top-k", "5", "--validate", "2",
                 "--tune-margin", "1.5", "--confirm-goals", "16"]) == 0
    c = captured["config"]
    assert (c.confirm_top, c.validate_top, c.confirm_goals) == (5, 2, 16)
    assert c.transfer.tune_margin == 1.5 and c.race and c.repair  # the budget's race, repair
    assert c.N == 7  # a field without a flag keeps the file's value


def test_tune_margin_none_fine_tunes_every_stone(tmp_path, captured) -> None:
    assert main(["search", "--run-dir", str(tmp_path / "r"), "--budget", "standard",
                 "--tune-margin", "none", "--candidates", "3"]) == 0
    assert captured["config"].transfer.tune_margin is None and captured["config"].N == 3


@pytest.mark.parametrize("argv, expect", [
    (["--tune-margin", "abc"], "--tune-margin 'abc': expected points of M in [0, 100] or 'none'"),
    (["--tune-margin", "nan"], "--tune-margin 'nan': expected points of M"),
    (["--tune-margin", "-1"], "--tune-margin -1: tune_margin = -1.0; must be points of M"),
    (["--candidates", "0"], "--candidates 0: N = 0; must be an integer >= 1"),
    (["--top-k", "-2"], "--top-k -2: confirm_top = -2"),
    (["--confirm-goals", "1"], "--confirm-goals 1: confirm_goals = 1"),
    (["--resume", "--top-k", "3"], "--resume keeps the run's stored config; drop --top-k"),
])
def test_bad_flags_are_one_line(tmp_path, capsys, captured, argv, expect) -> None:
    assert main(["search", "--run-dir", str(tmp_path / "r"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("studio search: error: "), err
    assert expect in err[0], err[0]
    assert "config" not in captured  # nothing ran
    assert not (tmp_path / "r").exists()  # nothing written

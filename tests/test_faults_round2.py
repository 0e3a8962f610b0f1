"""Issue 34, what a second probe broke: checkpoint sizes checked before anything is built, a
full disk that stops a search (and a resume that retries), text that is not valid Unicode,
MJCF exports whole or absent, long names cut, usage errors in one line, and small ones.
Each is one line and exit status 2 where an error is due, with nothing half-written."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, replace
from pathlib import Path

import pytest
import torch

from studio.cli import main
from studio.design import PRESETS
from studio.errors import SimError
from studio.policies.experts import POLICY_DIR

V5_POLICY = POLICY_DIR / "v5.pt"
EVALUATE = ["evaluate", "--design", "v5", "--object", "sphere", "--scale", "1", "--goals", "1",
            "--forces", "2", "--no-progress"]


def _one_line(capsys, command: str) -> str:
    """The command's stderr, checked to be one error line (no traceback); returns it."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"studio {command}: error: "), err
    return lines[0]


# ---- 2. checkpoint sizes are checked before anything is allocated ---------------------------
@pytest.fixture
def no_wide_layers(monkeypatch):
    """torch.nn.Linear refuses (AssertionError) to be built wider than the studio's cap, so a
    test fails at once, without allocating, where a declared size reaches torch unchecked."""
    real = torch.nn.Linear.__init__
    cap = 4096  # studio.policies.sizes.MAX_WIDTH (a literal: the fixture also runs on main)

    def init(self, inp, out, *a, **k):  # type: ignore[no-untyped-def]
        assert 0 < inp <= cap and 0 < out <= cap, f"Linear({inp}, {out}) built"
        real(self, inp, out, *a, **k)

    monkeypatch.setattr(torch.nn.Linear, "__init__", init)


def _v5_with(tmp_path: Path, name: str, **model: object) -> Path:
    doc = torch.load(V5_POLICY, map_location="cpu", weights_only=True)
    doc["model"] = {**doc["model"], **model}
    path = tmp_path / name
    torch.save(doc, path)
    return path


def _mlp_with(tmp_path: Path, hidden: object) -> Path:
    """A small MLP checkpoint (2 kB) of v5's layout that declares `hidden`."""
    from studio.policies.checkpoint import MLPPolicy, save_checkpoint
    from studio.task.spaces import TaskLayout

    layout = TaskLayout.from_json(torch.load(V5_POLICY, map_location="cpu",
                                             weights_only=True)["layout"])
    path = save_checkpoint(tmp_path / "mlp.pt", MLPPolicy(layout, (4,)))
    doc = torch.load(path, weights_only=True)
    doc["hidden"] = hidden
    torch.save(doc, path)
    return path


@pytest.mark.parametrize("hidden, expect", [
    ([20000, 20000], "hidden sizes [20000, 20000] are not allowed; allowed: a list of 1 to 8 "
                     "layer widths, each an integer in [1, 4096]"),
    ([-1], "hidden sizes [-1] are not allowed"),
    ([10**12], "hidden sizes [1000000000000] are not allowed"),
    ([256, 128], "its tensor 'actor.2.weight' is of shape [256, 256]; its declared network "
                 "(an actor-critic"),
    ("256", "hidden sizes '256' are not allowed"),
])
def test_declared_ppo_sizes_are_checked_before_a_network_is_built(tmp_path, no_wide_layers,
                                                                   hidden, expect):
    from studio.policies.checkpoint import load_policy, load_ppo_model
    from studio.task.spaces import TaskLayout

    path = _v5_with(tmp_path, "big.pt", hidden=hidden)
    layout = TaskLayout.from_json(torch.load(path, weights_only=True)["layout"])
    for load in (lambda: load_policy(path, layout), lambda: load_ppo_model(path, layout)):
        with pytest.raises(SimError) as info:
            load()
        assert expect in str(info.value) and "\n" not in str(info.value)


def test_declared_sizes_must_match_the_layout(tmp_path, no_wide_layers):
    from studio.policies.checkpoint import load_policy
    from studio.task.spaces import TaskLayout

    path = _v5_with(tmp_path, "obs.pt", obs_dim=10**9)
    layout = TaskLayout.from_json(torch.load(path, weights_only=True)["layout"])
    with pytest.raises(SimError, match=f"declares obs_dim 1000000000; its task layout has "
                                       f"{layout.obs_dim}"):
        load_policy(path, layout)


def test_a_small_mlp_declaring_a_huge_network_is_refused_unbuilt(tmp_path, capsys,
                                                                 no_wide_layers):
    path = _mlp_with(tmp_path, [20000, 20000])
    assert path.stat().st_size < 10_000  # a few kB, declaring gigabytes
    assert main([*EVALUATE, "--policy", str(path)]) == 2
    assert "hidden sizes [20000, 20000] are not allowed" in _one_line(capsys, "evaluate")
    path = _mlp_with(tmp_path, [8])  # within the caps, but not the tensors' own shapes
    assert main([*EVALUATE, "--policy", str(path)]) == 2
    line = _one_line(capsys, "evaluate")
    assert "its tensor '0.weight' is of shape [4, " in line and "needs shape [8, " in line


def test_a_v5_copy_declaring_a_huge_network_is_one_line(tmp_path, capsys, no_wide_layers):
    for hidden in ([20000, 20000], [-1], [10**12]):
        path = _v5_with(tmp_path, "v5-big.pt", hidden=hidden)
        assert main([*EVALUATE, "--policy", str(path)]) == 2
        assert "hidden sizes" in _one_line(capsys, "evaluate")


def test_the_declared_shapes_are_the_networks_own():
    from studio.policies.checkpoint import MLPPolicy
    from studio.policies.networks import ActorCritic
    from studio.policies.sizes import actor_critic_shapes, mlp_shapes
    from studio.task.spaces import TaskLayout

    model = ActorCritic(7, 3, (16, 8, 4))
    assert actor_critic_shapes(7, 3, (16, 8, 4)) == {k: tuple(v.shape) for k, v in
                                                     model.state_dict().items()}
    layout = TaskLayout.from_json(torch.load(V5_POLICY, weights_only=True)["layout"])
    net = MLPPolicy(layout, (5, 6)).net
    assert mlp_shapes("", layout.obs_dim, (5, 6), layout.act_dim) == {
        k: tuple(v.shape) for k, v in net.state_dict().items()}


def _training_folder(tmp_path: Path, **changes: object) -> Path:
    """A training folder with a state.pt that loads and a config.json changed by `changes`
    (`ppo.KEY` changes a PPO setting)."""
    from studio.learn.ppo import PPOConfig, new_state
    from studio.learn.trainer import BUDGETS, _save, default_ppo

    folder = tmp_path / "v5.pt.train"
    folder.mkdir()
    b = BUDGETS["tiny"]
    config = replace(default_ppo("none", None), total_steps=b.total_steps, seed=0)
    meta = {"design": PRESETS["v5"].to_json(), "budget": "tiny", "seed": 0, "init": None,
            "ppo": asdict(config), "envs_per_instance": b.envs_per_instance,
            "checkpoint_every": b.checkpoint_every, "base": "none",
            "residual_scale": None, "level": "grasp", "layout": {}}
    _save(new_state(6, 3, PPOConfig(hidden=(8,))), folder, tmp_path / "p.pt", meta)
    for key, value in changes.items():
        if key.startswith("ppo."):
            meta["ppo"][key[4:]] = value
        else:
            meta[key] = value
    (folder / "config.json").write_text(json.dumps(meta))
    return folder


@pytest.mark.parametrize("change, expect", [
    ({"ppo.hidden": [-1]}, "PPO setting 'hidden': hidden sizes (-1,) are not allowed"),
    ({"ppo.hidden": [10**12]}, "hidden sizes (1000000000000,) are not allowed"),
    ({"seed": "abc"}, "'seed' = 'abc'; allowed: an integer"),
    ({"ppo.seed": "abc"}, "PPO setting 'seed' = 'abc'; allowed: an integer"),
    ({"ppo.lr": "fast"}, "PPO setting 'lr' = 'fast'; allowed: a number in (0.0, 1.0]"),
    ({"envs_per_instance": -3}, "'envs_per_instance' = -3; allowed: an integer >= 0"),
], ids=["hidden-1", "hidden-1e12", "seed-abc", "ppo-seed-abc", "lr", "rows"])
def test_a_resume_with_a_bad_training_config_is_one_line(tmp_path, capsys, no_wide_layers,
                                                         change, expect):
    folder = _training_folder(tmp_path, **change)
    assert main(["train", "--resume", str(folder)]) == 2
    line = _one_line(capsys, "train")
    assert expect in line and "start the training again" in line, line


# ---- 9. small ones ------------------------------------------------------------------------
@pytest.mark.parametrize("value", [10**9, 1e9, 2000])
def test_a_huge_eval_goals_names_its_own_range(value):
    from studio.errors import SearchError
    from studio.search.config import config_from_json

    with pytest.raises(SearchError) as info:
        config_from_json({"eval_goals": value}, "cfg.json")
    assert str(info.value) == f"cfg.json: eval_goals = {value!r}; must be an integer in [1, 1024]"


# ---- 4. every text from a file or the browser is valid Unicode ------------------------------
def _surrogate_design(tmp_path: Path, **changes: object) -> Path:
    doc = {**PRESETS["v5"].to_json(), "name": "\ud800", **changes}
    path = tmp_path / "d.json"
    path.write_text(json.dumps(doc))  # ASCII: "\ud800" is a valid JSON escape
    return path


@pytest.mark.parametrize("argv", [
    [*EVALUATE[:2], "DESIGN", *EVALUATE[3:]],
    ["export", "--design", "DESIGN", "--format", "mjcf", "--out", "OUT"],
    ["export", "--design", "DESIGN", "--report", "--out", "OUT/report.md"],
    ["export", "--design", "DESIGN", "--segments", "8", "--out", "OUT/hand.stl"],
], ids=["evaluate", "mjcf", "report", "stl"])
def test_a_design_named_a_lone_surrogate_is_one_line(tmp_path, capsys, argv):
    design = _surrogate_design(tmp_path)
    out = tmp_path / "out"
    argv = [str(design) if a == "DESIGN" else a.replace("OUT", str(out)) for a in argv]
    assert main(argv) == 2
    line = _one_line(capsys, argv[0])
    assert f"{design}: the text '\\ud800' is not valid Unicode" in line, line
    line.encode("utf-8")  # the message itself prints anywhere
    assert not out.exists()


def test_surrogates_anywhere_in_a_design_or_config_are_refused(tmp_path, capsys):
    from studio.design import HandDesign, parse_design
    from studio.errors import DesignError, SearchError
    from studio.search.config import config_from_json

    params = dict(PRESETS["v5"].parameters())
    for doc in ({"schema_version": 1, "name": "ok", "parameters": {**params, "\udfff": 1}},
                {"schema_version": 1, "name": "ok", "parameters": {**params,
                                                                   "fingertip": "x\ud800"}}):
        with pytest.raises(DesignError, match="is not valid Unicode"):
            parse_design(json.dumps(doc))
    with pytest.raises(DesignError, match="design name: the text '\\\\ud800' is not valid"):
        HandDesign(name="\ud800")
    with pytest.raises(SearchError, match="pool JSON: the text '\\\\ud800' is not valid"):
        config_from_json({"initial_pool": [{"design": "\ud800"}]}, "pool JSON")
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps({"initial_pool": [{"design": "\ud800", "policy": "x.pt"}]}))
    assert main(["search", "--run-dir", str(tmp_path / "run"), "--config", str(config),
                 "--budget", "tiny"]) == 2
    assert "the text '\\ud800' is not valid Unicode" in _one_line(capsys, "search")
    assert not (tmp_path / "run").exists()


# ---- 3. a full disk stops a search; its resume completes it ---------------------------------
class _Eval:
    """An Evaluation's fields, without the physics."""

    auc, success_at_zero, wall_s, per_goal, auc_se = 50.0, 0.5, 0.0, (50.0,), None
    goals, seed, per_object = 1, 0, {"sphere": 50.0}

    def to_json(self) -> dict:
        return {"per_object": self.per_object, "curve": [{"force": 0.0, "success": 0.5}],
                "auc_se": None}


@pytest.fixture
def disk(monkeypatch):
    """Search chains without physics whose stone policies are written for real
    (`write_bytes_atomic`); while `disk["full"]`, every such write meets ENOSPC."""
    import errno

    import numpy as np

    from studio import atomic
    from studio.design import HandDesign
    from studio.search import chain
    from studio.search import transfer as transfer_mod
    from studio.search.transfer import StoneRecord, stepping_stones

    state = {"full": False, "stones": 0}

    def enospc(*_: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    def fake_transfer(source, source_policy, target, out_dir, config, *, progress_fn=None,
                      should_stop=None, race_against=None, race_ref=None):
        from studio.progress import Progress

        stones = stepping_stones(source.normalized(), target.normalized(), config.xi,
                                 config.epsilon)
        for k, x in enumerate(stones, start=1):
            design = HandDesign.from_normalized(x, fingertip=target.fingertip)
            policy = Path(out_dir) / f"stone_{k:02d}.pt"
            with pytest.MonkeyPatch.context() as mp:
                if state["full"]:
                    mp.setattr(atomic.os, "fsync", enospc)
                atomic.write_bytes_atomic(policy, Path(source_policy).read_bytes())
            state["stones"] += 1
            rec = StoneRecord(k, design.parameters(),
                              float(np.linalg.norm(target.normalized() - x)), 50.0, 0.5, False,
                              True, 0, 0.0, str(policy), q=config.q)
            if progress_fn is not None:
                progress_fn(Progress(k, len(stones), "stones", result=rec))
        return []

    monkeypatch.setattr(transfer_mod, "transfer", fake_transfer)
    monkeypatch.setattr(chain, "_evaluate", lambda *a, **k: _Eval())
    return state


def _search_config(tmp_path: Path) -> Path:
    from fault_helpers import seed_policies, tiny_config

    config = tiny_config(seed_policies(tmp_path / "seeds"), N=2, q=0.0, xi=0.3, seed=3)
    path = tmp_path / "search.json"
    path.write_text(json.dumps(config.to_json()))
    return path


def _error_line(capsys, command: str) -> str:
    """The last stderr line (after progress lines): the one error, with no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith(f"studio {command}: error: ")]
    assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0], err
    return errors[0]


def test_a_full_disk_stops_a_search_and_its_resume_completes_it(tmp_path, capsys, disk):
    from fault_helpers import hidden_tmp

    from studio.search.store import RunStore

    run = tmp_path / "run"
    disk["full"] = True
    assert main(["search", "--run-dir", str(run), "--config", str(_search_config(tmp_path)),
                 "--budget", "tiny"]) == 2
    line = _error_line(capsys, "search")
    assert "no space left on the device; nothing was written; the run is stopped: free " \
           f"space, then `studio search --run-dir {run} --resume` continues it" in line, line
    with RunStore.open(run) as store:
        assert store.meta("status") == "stopped"
        cands = store.candidates()
        assert list(cands.status) == ["running"]  # not failed: it is done again on resume
        assert store.integrity_check() == []
    assert not list(run.rglob("stone_*.pt")) and hidden_tmp(run) == []
    disk["full"] = False  # space freed
    assert main(["search", "--run-dir", str(run), "--resume"]) == 0
    assert "finished" in capsys.readouterr().err
    with RunStore.open(run) as store:
        assert store.meta("status") == "finished"
        cands = store.candidates()
        assert len(cands) == 2 and set(cands.status) == {"done"}, cands[["status", "error"]]
        assert store.integrity_check() == []
    assert disk["stones"] > 0


def test_a_candidate_an_older_studio_failed_for_the_disk_is_retried(tmp_path, capsys, disk):
    """A run of an older studio: its candidate marked failed ("no space left"), the run
    finished. After space is freed, its resume runs the candidate again."""
    from studio.search.store import RunStore

    run = tmp_path / "run"
    disk["full"] = True
    assert main(["search", "--run-dir", str(run), "--config", str(_search_config(tmp_path)),
                 "--budget", "tiny"]) == 2
    capsys.readouterr()
    with RunStore.open(run) as store:  # what the older studio recorded
        (cid,) = store.candidates().id
        store.finish_candidate(int(cid), "failed", f"cannot write '{run}/x.pt': no space left "
                                                   f"on the device; nothing was written")
        store.set_status("finished")
    disk["full"] = False
    assert main(["search", "--run-dir", str(run), "--resume"]) == 0
    with RunStore.open(run) as store:
        assert set(store.candidates().status) == {"done"}


def test_a_disk_error_of_the_store_itself_stops_the_run(tmp_path, capsys, disk, monkeypatch):
    import sqlite3

    from studio.search.store import RunStore

    run = tmp_path / "run"
    real = RunStore.add_design

    def full(self, row, *a, **k):  # type: ignore[no-untyped-def]
        if row.get("kind") == "stone":
            err = sqlite3.OperationalError("database or disk is full")
            err.sqlite_errorcode = 13  # SQLITE_FULL
            raise err
        return real(self, row, *a, **k)

    monkeypatch.setattr(RunStore, "add_design", full)
    assert main(["search", "--run-dir", str(run), "--config", str(_search_config(tmp_path)),
                 "--budget", "tiny"]) == 2
    line = _error_line(capsys, "search")
    assert "cannot be written (database or disk is full); the run is stopped" in line, line
    monkeypatch.setattr(RunStore, "add_design", real)
    with RunStore.open(run) as store:
        assert store.meta("status") == "stopped"
    assert main(["search", "--run-dir", str(run), "--resume"]) == 0


# ---- 5. an MJCF export is whole or absent ---------------------------------------------------
MJCF = ["export", "--design", "v5", "--format", "mjcf", "--out"]


def test_an_mjcf_export_cut_by_a_full_disk_leaves_nothing(tmp_path, capsys, monkeypatch):
    """The second file meets a full disk: no folder (new), or the previous export whole."""
    import errno

    from studio.atomic import write_error
    from studio.model import mjcf

    out = tmp_path / "mjcf"
    real = mjcf.write_bytes_atomic

    def second_fails(path, data):  # type: ignore[no-untyped-def]
        if Path(path).name == mjcf.SCENE_FILE:
            raise write_error(path, OSError(errno.ENOSPC, "No space left on device"))
        return real(path, data)

    monkeypatch.setattr(mjcf, "write_bytes_atomic", second_fails)
    assert main([*MJCF, str(out)]) == 2
    assert "no space left on the device; nothing was written" in _one_line(capsys, "export")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no folder, no temporary
    monkeypatch.setattr(mjcf, "write_bytes_atomic", real)
    assert main([*MJCF, str(out), "--actuation", "tendon"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == ["hand.xml", "scene.xml"]
    monkeypatch.setattr(mjcf, "write_bytes_atomic", second_fails)
    assert main([*MJCF, str(out)]) == 2  # joint actuation: other bytes, cut
    capsys.readouterr()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mjcf"]


def test_an_mjcf_export_on_a_nearly_full_disk_is_whole_or_absent(tmp_path, capsys):
    """A real small disk with room for hand.xml but not scene.xml (the probe's 12 KB free)."""
    import os

    from fault_helpers import fill, small_disk

    with small_disk(tmp_path / "disk", "256k") as disk:
        fill(disk)
        filler = disk / "filler"
        os.truncate(filler, filler.stat().st_size - 16 * 1024)  # 16 kB free: hand.xml's 14
        assert main([*MJCF, str(disk / "mjcf")]) == 2
        assert "no space left on the device" in _one_line(capsys, "export")
        assert sorted(p.name for p in disk.iterdir()) == ["filler"]
        filler.unlink()  # space freed
        assert main([*MJCF, str(disk / "mjcf")]) == 0
        assert sorted(p.name for p in (disk / "mjcf").iterdir()) == ["hand.xml", "scene.xml"]


def test_an_mjcf_export_does_not_replace_a_folder_of_other_files(tmp_path, capsys):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    assert main([*MJCF, str(tmp_path / "mine")]) == 2
    assert "holds other files (such as 'notes.txt')" in _one_line(capsys, "export")
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]


# ---- 8. usage errors are one line -----------------------------------------------------------
def _usage_line(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "usage:" not in captured.err and not captured.out, captured.err
    return lines[0]


@pytest.mark.parametrize("argv, expect", [
    (["export", "--design", "v5", "--format", "stp", "--out", "x"],
     "studio export: error: --format 'stp' is not allowed (did you mean stl?); allowed: stl, "
     "3mf, glb, mjcf; see studio export --help"),
    (["evaluate", "--design", "v5", "--goals", "abc"],
     "studio evaluate: error: --goals 'abc' is not allowed; allowed: an integer; see studio "
     "evaluate --help"),
    (["evaluate", "--design", "v5", "--level", "pose"],
     "studio evaluate: error: --level 'pose' is not allowed (did you mean poses?); allowed: "
     "grasp, reorient, poses, place; see studio evaluate --help"),
    (["search", "--run-dir", "r", "--budget", "huge"],
     "studio search: error: --budget 'huge' is not allowed; allowed: tiny, quick, standard; "
     "see studio search --help"),
    (["compare", "v5"],
     "studio compare: error: missing argument B (required); see studio compare --help"),
    (["evaluate", "--design", "v5", "--polcy", "x.pt"],
     "studio evaluate: error: unknown option --polcy (did you mean --policy?); see studio "
     "evaluate --help"),
    (["evalute"], "studio: error: command 'evalute' is unknown (did you mean evaluate?); "
                  "allowed: serve, params, export"),
    (["runs", "shw", "x"], "studio runs: error: verb 'shw' is unknown (did you mean show?)"),
    (["runs", "top", "x", "-k", "many"],
     "studio runs top: error: -k 'many' is not allowed; allowed: an integer; see studio runs "
     "top --help"),
    (["export", "--design"], "studio export: error: --design needs a value; see studio "
                             "export --help"),
], ids=["format", "goals", "level", "budget", "compare", "polcy", "command", "verb", "runs-k",
        "no-value"])
def test_usage_errors_are_one_line(capsys, argv, expect):
    line = _usage_line(capsys, argv)
    assert line.startswith(expect), line


def _parsers(p: argparse.ArgumentParser, prog: list[str]):  # type: ignore[no-untyped-def]
    subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prog, p
    for action in subs:
        for name, child in action.choices.items():
            yield from _parsers(child, [*prog, name])


def test_every_sub_command_gives_a_usage_error_in_one_line(capsys):
    from studio.cli import parser

    seen = 0
    for argv, p in _parsers(parser(), []):
        line = _usage_line(capsys, [*argv, "--no-such-option"])
        assert line.startswith(f"studio {' '.join(argv)}: error: "), line
        assert line.endswith(f"see studio {' '.join(argv)} --help"), line
        for action in p._actions:
            if action.choices and action.option_strings:
                bad = _usage_line(capsys, [*argv, action.option_strings[-1], "zzz-not-one"])
                assert "'zzz-not-one' is not allowed; allowed: " in bad, bad
        seen += 1
    assert seen >= 20


# ---- 6. long names read from stores are cut -------------------------------------------------
def test_a_store_with_a_5_mb_name_prints_a_short_show(tmp_path, capsys):
    from studio.search.store import RunStore

    big = "n" * 5_000_000
    store = RunStore.create(tmp_path / "run", {"N": 6})
    v = PRESETS["v5"]
    store.add_design({"key": "seed:0", "kind": "seed", "name": big, "stone": 0,
                      "vector": v.normalized().tolist(), "parameters": v.parameters(),
                      "policy": "policies/p0.pt", "policy_sha256": "0" * 64, "status": "seed",
                      "in_pool": True, "auc": 1.0, "per_object": {"sphere": 1.0}, "curve": []},
                     event=f"seed {big}")
    store.set_status("stopped", f"why {big}")
    store.close()
    for verb in ("show", "list", "top"):
        assert main(["runs", verb, str(tmp_path / "run")]) == 0
        out = capsys.readouterr().out
        assert len(out) < 5000, (verb, len(out))
    assert main(["runs", "show", str(tmp_path / "run")]) == 0
    assert "n... (5,000,000 characters) M 1.00 %" in capsys.readouterr().out


def test_error_lines_carrying_huge_names_are_cut(tmp_path, capsys, monkeypatch):
    from studio.commands import params
    from studio.errors import SearchError
    from studio.search.store import verify_policy_file

    with pytest.raises(SearchError) as info:
        verify_policy_file(str(tmp_path / ("p" * 100_000)), "0" * 64)
    assert len(str(info.value)) < 300 and "is missing" in str(info.value)

    def huge(args):  # type: ignore[no-untyped-def]
        raise SearchError("design " + "x" * 5_000_000 + " \ud800 is bad")

    monkeypatch.setattr(params, "run", huge)
    from studio.cli import parser

    real = parser

    def patched():  # type: ignore[no-untyped-def]
        p = real()
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                a.choices["params"].set_defaults(func=huge)
        return p

    monkeypatch.setattr("studio.cli.parser", patched)
    assert main(["params"]) == 2
    line = _one_line(capsys, "params")
    assert len(line) < 2100 and "characters)" in line
    line.encode("utf-8")


def test_a_plain_pickle_is_refused_without_torch_s_warning(tmp_path, cli):
    import pickle
    import warnings

    from studio.policies.checkpoint import load_checkpoint

    path = tmp_path / "plain.pt"
    path.write_bytes(pickle.dumps({"layout": [1]}, protocol=4))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(SimError, match="is not a readable torch checkpoint"):
            load_checkpoint(path)
    assert [str(w.message) for w in seen] == []
    r = cli(*EVALUATE, "--policy", str(path))
    assert r.returncode == 2 and r.stderr.strip() == (
        f"studio evaluate: error: {str(path)!r} is not a readable torch checkpoint: not a "
        f"torch file of tensors and plain values"), r.stderr


def test_a_failed_transfer_leaves_no_empty_out_folder(tmp_path, capsys, monkeypatch):
    import signal

    monkeypatch.setattr(signal, "signal", lambda *a: None)  # keep pytest's Ctrl+C
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a policy")
    out = tmp_path / "new" / "chain"
    assert main(["transfer", "--from", "v5", "--to", "v6", "--policy", str(bad), "--out",
                 str(out), "--xi", "0.2", "--q", "0"]) == 2
    assert "is not a readable torch checkpoint" in _one_line(capsys, "transfer")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.pt"]
    (tmp_path / "mine").mkdir()  # a folder the user made is left, empty or not
    assert main(["transfer", "--from", "v5", "--to", "v6", "--policy", str(bad), "--out",
                 str(tmp_path / "mine"), "--xi", "0.2", "--q", "0"]) == 2
    capsys.readouterr()
    assert (tmp_path / "mine").is_dir()

"""`studio evaluate` and `studio compare`: JSON and text output, force onset, ablation,
checkpoints, and one clear error per bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from studio.cli import main
from studio.commands.evaluate import parse_forces
from studio.design import PRESETS
from studio.errors import SimError
from studio.policies.checkpoint import MLPPolicy, load_checkpoint, save_checkpoint
from studio.task.definition import TaskConfig
from studio.task.env import Task

SMALL = ["--design", "v5", "--object", "sphere", "--scale", "1", "--goals", "2",
         "--forces", "3", "--no-progress"]


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main(["evaluate", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_json_output(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, *SMALL, "--policy", "none", "--json")
    assert rc == 0
    doc = json.loads(out)
    assert doc["auc"] == 0.0 and doc["success_at_zero"] == 0.0
    assert doc["per_object"] == {"sphere": 0.0}
    assert doc["curve"] == [{"force": 0.0, "success": 0.0}, {"force": 15.0, "success": 0.0},
                            {"force": 30.0, "success": 0.0}]
    assert doc["episodes"] == 6 and doc["wall_s"] > 0
    assert doc["level"] == "grasp"
    assert doc["metric_version"] == \
        "grasp-v3:hold,pos0.02,rot0.4,lift0.03,ep5s,onset3s,ramp0.1s,F30N/3"
    # Not lifted at the hold time: every level fails without being simulated.
    assert doc["sweep"] == {"exact": False, "simulated": 0, "steps": 150, "non_monotone": 0}
    assert doc["design"] == "v5" and doc["policy"] == "none"
    assert doc["auc_se"] == 0.0 and doc["auc_ci95"] == [0.0, 0.0]
    assert doc["force_onset_s"] == 3.0 and doc["ablate"] == []


def test_force_onset_and_ablation_are_recorded(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, *SMALL, "--policy", "none", "--json", "--force-onset", "0",
                      "--ablate", "thumb")
    assert rc == 0
    doc = json.loads(out)
    assert doc["force_onset_s"] == 0.0 and doc["ablate"] == ["thumb"]
    assert doc["metric_version"] == \
        "grasp-v3:hold,pos0.02,rot0.4,lift0.03,ep5s,onset0s,F30N/3,ablate-thumb"
    rc, _, err = _run(capsys, *SMALL, "--policy", "none", "--force-onset", "9")
    assert rc == 2 and "force_onset_s = 9.0; must lie in [0, episode_s = 5) s" in err


@pytest.mark.sim
def test_compare_prints_the_paired_difference(capsys: pytest.CaptureFixture[str]) -> None:
    """A design against itself: the same episodes, so the difference is exactly 0 +- 0."""
    args = ["compare", "v5", "v5", "--policy", "scripted", "--object", "board", "--scale", "1",
            "--goals", "3", "--forces", "2", "--no-progress"]
    assert main([*args, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"a", "b", "auc_a", "auc_b", "diff", "diff_se", "episodes"} <= set(doc)
    assert doc["a"] == doc["b"] == "v5"
    assert doc["auc_a"] == doc["auc_b"] and doc["diff"] == 0.0 and doc["diff_se"] == 0.0
    assert doc["episodes"] == 1 * 2 * 3
    assert doc["metric_version"].startswith("grasp-v3:")
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "M(B) - M(A) = +0.00 +- 0.00 points (paired SE over 3 goals" in out
    assert main(["compare", "v5", "v9", "--no-progress"]) == 2
    assert "design 'v9' is neither a preset" in capsys.readouterr().err


def test_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, *SMALL, "--policy", "none", "--level", "reorient")
    assert rc == 0
    assert ("level reorient (reorient-v3:pos0.02,rot0.4,lift0.03,ep5s,onset3s,ramp0.1s,"
            "F30N/3)") in out
    assert "1 instances x 3 forces x 2 goals = 6 episodes" in out
    assert "M = 0.00 +- 0.00 % (SE over goals)" in out and "S(0) = 0.000" in out
    assert "force sweep: end levels, then bisection; 4 of 6 episodes simulated" in out
    assert "per object [%]: sphere 0.0" in out
    assert "S(F): 0 N 0.000  15 N 0.000  30 N 0.000" in out


def test_the_paper_force_range_is_a_variant(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, *SMALL[:-3], "--force-max", "1", "--forces", "11",
                      "--policy", "none", "--json", "--exact", "--no-progress")
    doc = json.loads(out)
    assert rc == 0 and doc["metric_version"].endswith(",F1N/11")
    assert [c["force"] for c in doc["curve"]] == pytest.approx([0.1 * k for k in range(11)])
    assert doc["sweep"]["exact"] is True
    rc, _, err = _run(capsys, *SMALL[:-3], "--forces", "0,1", "--policy", "none")
    assert rc == 2 and "ends at 1 N; the force range is 0 to --force-max 30 N" in err


def test_checkpoint_policy_runs_and_a_mismatch_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    joint = Task.for_design(PRESETS["v5"], objects=["sphere"], scales=[1.0])
    good = save_checkpoint(tmp_path / "joint.pt", MLPPolicy(joint.layout, hidden=(8,)))
    layout, doc = load_checkpoint(good)
    assert layout == joint.layout and doc["kind"] == "mlp"
    rc, out, _ = _run(capsys, *SMALL, "--policy", str(good), "--json")
    assert rc == 0 and json.loads(out)["episodes"] == 6

    tendon = Task.for_design(PRESETS["v5"], TaskConfig(actuation="tendon"),
                             objects=["sphere"], scales=[1.0])
    bad = save_checkpoint(tmp_path / "tendon.pt", MLPPolicy(tendon.layout, hidden=(8,)))
    rc, _, err = _run(capsys, *SMALL, "--policy", str(bad))
    assert rc == 2
    assert err.count("\n") == 1 and "error: policy" in err
    assert "was built for action mode 'tendon' but the task uses 'joint'" in err
    # With the matching actuation the same checkpoint runs.
    rc, _, _ = _run(capsys, *SMALL, "--policy", str(bad), "--actuation", "tendon")
    assert rc == 0


def test_a_torch_file_without_layout_is_refused(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "weights.pt"
    torch.save({"state_dict": {}}, path)
    rc, _, err = _run(capsys, *SMALL, "--policy", str(path))
    assert rc == 2 and "is not a policy checkpoint: it has no 'layout' entry" in err
    (tmp_path / "junk.pt").write_text("not torch")
    rc, _, err = _run(capsys, *SMALL, "--policy", str(tmp_path / "junk.pt"))
    assert rc == 2 and "is not a readable torch checkpoint" in err


@pytest.mark.parametrize(("args", "message"), [
    (["--object", "banana"],
     "unknown object 'banana'; allowed: barbell, board, cross3d, pen, ring, sphere"),
    (["--scale", "2"], "object scale 2.0 is not allowed; allowed: 0.75, 1, 1.25"),
    (["--forces", "0,-0.5,1"], "has a negative force"),
    (["--forces", "0,1,0.5"], "is not strictly increasing"),
    (["--forces", "1"], "need an integer >= 2"),
    (["--forces", "many"], "is neither a number of levels nor a list"),
    (["--goals", "0"], "--goals 0"),
    (["--policy", "missing.pt"], "'missing.pt' is neither none, scripted nor an existing"),
    (["--design", "v9"], "design 'v9' is neither a preset nor a .json file"),
])
def test_bad_input_is_one_clear_error(capsys: pytest.CaptureFixture[str], args: list[str],
                                      message: str) -> None:
    rc, out, err = _run(capsys, "--policy", "none", "--no-progress", *args)
    assert rc == 2 and out == ""
    assert err.startswith("studio evaluate: error: ") and err.count("\n") == 1
    assert message in err


def test_parse_forces() -> None:
    assert parse_forces("3") == [0.0, 15.0, 30.0]  # to the metric's 30 N
    assert parse_forces("3", 1.0) == [0.0, 0.5, 1.0]
    assert parse_forces("0, 0.25,1") == [0.0, 0.25, 1.0]
    with pytest.raises(SimError):
        parse_forces("0,x")


@pytest.mark.sim
def test_the_shipped_v5_expert_is_scored_by_auto(capsys: pytest.CaptureFixture[str]) -> None:
    """v5's shipped expert was trained under the current benchmark (v3): `--policy auto`, the
    default, scores it, not the script."""
    from studio.policies.experts import POLICY_DIR, is_current

    assert is_current(POLICY_DIR / "v5.pt")
    common = ["--object", "board", "--scale", "1", "--goals", "1", "--forces", "2", "--json",
              "--no-progress"]
    assert main(["evaluate", "--design", "v5", *common]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["policy"] == str(POLICY_DIR / "v5.pt")
    assert "note:" not in out.err


@pytest.mark.sim
def test_a_preset_is_scored_with_its_shipped_expert(capsys: pytest.CaptureFixture[str],
                                                    current_experts: Path, tmp_path: Path,
                                                    monkeypatch) -> None:
    """`studio evaluate --design v5` picks the shipped expert of the preset and level when it
    was trained under the current metric; a design file gets the script."""
    from studio.policies import experts

    POLICY_DIR = current_experts
    common = ["--object", "board", "--scale", "1", "--goals", "1", "--forces", "2", "--json",
              "--no-progress"]
    assert experts.is_current(POLICY_DIR / "v5.pt") and experts.is_current(POLICY_DIR / "v3.pt")
    assert main(["evaluate", "--design", "v5", *common]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == str(POLICY_DIR / "v5.pt")
    assert main(["evaluate", "--design", "v3", *common]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == str(POLICY_DIR / "v3.pt")
    assert experts.is_current(POLICY_DIR / "poses" / "v5.pt", "poses")
    assert main(["evaluate", "--design", "v5", "--level", "poses", *common]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == str(POLICY_DIR / "poses" / "v5.pt")
    monkeypatch.setattr(experts, "is_current", lambda path, level="grasp": True)
    assert main(["evaluate", "--design", "v5", "--level", "reorient", *common]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == str(POLICY_DIR / "reorient" / "v5.pt")
    mine = tmp_path / "mine.json"
    mine.write_text(json.dumps(PRESETS["v5"].to_json()))
    assert main(["evaluate", "--design", str(mine), *common]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == "scripted"


def test_a_stale_expert_is_not_passed_off_as_the_preset_s(
        capsys: pytest.CaptureFixture[str], stale_v3: Path) -> None:
    """A shipped expert trained under an older metric (grasp-v1, a stale copy of v3's) is not
    scored as the preset's expert: the script is, and stderr says why."""
    from studio.policies import experts

    assert experts.expert_metric_version(stale_v3) is None  # read as grasp-v1
    assert main(["evaluate", "--design", "v3", "--object", "board", "--scale", "1", "--goals",
                 "1", "--forces", "2", "--json", "--no-progress"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["policy"] == "scripted"
    assert "trained under grasp-v1" in out.err

@pytest.mark.slow
@pytest.mark.parametrize("design, on, off", [
    ("v3", ("ring", "1.25"), ("board", "1")),  # v3 (grasp-v3): its grasp choice, no gate on
    ("v5", ("cross3d", "0.75"), ("board", "1")),  # v5 (grasp-v3): +4.3 points where on
    ("v6", ("ring", "1"), ("barbell", "1")),  # v6 (grasp-v3): gate on ring 1, cross3d 1.25
    ("v7", ("cross3d", "0.75"), ("pen", "1")),  # v7 (grasp-v3): gate on cross3d 0.75
])
def test_a_shipped_expert_acts_only_where_its_gate_is_on(
        design: str, on: tuple[str, str], off: tuple[str, str]) -> None:
    """On an instance its gate turned on (or whose grasp its grasp choice replaced) the
    expert's actions differ from the planner's script; on one its gate refused, it acts
    exactly as its script, step for step."""
    import numpy as np

    from studio.policies.builtin import ScriptedPolicy
    from studio.policies.experts import POLICY_DIR
    from studio.policies.factory import make_policy
    from studio.task.env import TaskEnv

    task = Task.for_design(PRESETS[design], objects=[on[0], off[0]],
                           scales=sorted({float(on[1]), float(off[1])}))
    rows = np.array([task.scene.index(f"{on[0]}_{on[1]}"),
                     task.scene.index(f"{off[0]}_{off[1]}")])
    expert, script = make_policy(str(POLICY_DIR / f"{design}.pt"), task), ScriptedPolicy(task)
    differ = np.zeros(2, dtype=bool)
    with TaskEnv(task, rows, 0.0, seed=4, auto_reset=False) as env:
        obs = env.observe()
        for _ in range(40):
            a, b = expert.act(obs), script.act(obs)
            differ |= np.abs(a - b).max(axis=1) > 0
            obs = env.step(a).obs
    assert differ.tolist() == [True, False]


def test_level_poses_prints_a_table_per_pose_and_a_single_pose_names_itself(
        capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--design", "v5", "--object", "pen", "--scale", "1", "--forces", "2",
            "--no-progress", "--policy", "scripted", "--level", "poses"]
    rc, out, _ = _run(capsys, *args, "--goals", "4")
    assert rc == 0
    assert "per goal pose:" in out
    for label in ("horizontal", "tilt 45 deg", "cigarette", "vertical"):
        assert f"  {label}" in out
    rc, out, _ = _run(capsys, *args, "--goals", "1", "--pose", "cigarette", "--json")
    doc = json.loads(out)
    assert doc["level"] == "poses" and doc["metric_version"].endswith(",pose-cigarette")
    assert list(doc["per_pose"]) == ["cigarette"]
    # v5's scissor holds the pen along the palm normal: the cigarette pose.
    assert doc["per_pose"]["cigarette"]["success_at_zero"] == 1.0


def test_a_pose_without_level_poses_is_one_clear_error(
        capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["evaluate", *SMALL, "--pose", "vertical"])
    err = capsys.readouterr().err
    assert rc != 0 and "needs level 'poses'" in err and "Traceback" not in err


def test_level_place_scores_the_set_down(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "--design", "v5", "--object", "ring", "--scale", "1",
                      "--goals", "1", "--forces", "2", "--no-progress", "--policy",
                      "scripted", "--level", "place", "--json")
    doc = json.loads(out)
    assert rc == 0 and doc["metric_version"].startswith("place-v3:drop0.03")
    assert doc["success_at_zero"] == 1.0


def test_against_prints_the_paired_difference_to_another_policy(
        capsys: pytest.CaptureFixture[str]) -> None:
    """The script against the still hand on the same episodes: the difference is the
    script's own M (the still hand scores 0 on every episode), per instance too."""
    rc, out, _ = _run(capsys, *SMALL, "--policy", "scripted", "--against", "none", "--json")
    assert rc == 0
    doc = json.loads(out)
    assert doc["against"]["policy"] == "none" and doc["against"]["auc"] == 0.0
    assert doc["against"]["paired"]["diff"] == pytest.approx(doc["auc"], abs=1e-3)
    assert doc["against"]["paired"]["goals"] == 2
    assert doc["against"]["per_instance"] == {"sphere_1": 0.0}  # the still hand's own scores
    assert [c["success"] for c in doc["against"]["curve"]] == [0.0] * len(doc["curve"])
    assert doc["against"]["per_instance_diff"] == {"sphere_1": pytest.approx(doc["auc"],
                                                                             abs=0.01)}
    rc, out, _ = _run(capsys, *SMALL, "--policy", "scripted", "--against", "none")
    assert rc == 0 and "against none: M = 0.00" in out and "paired M(policy) - M(against)" in out
    rc, _, err = _run(capsys, *SMALL, "--policy", "scripted", "--against", "nothing.pt")
    assert rc == 2 and "nothing.pt" in err and "Traceback" not in err


def test_the_nearest_seed_expert_can_leave_out_a_stale_one(stale_v3: Path) -> None:
    """A design at v3 is nearest to v3; with v3's expert trained under grasp-v1 (a stale
    copy), where a current policy is needed (a search started from the editor) the next
    nearest current expert is taken."""
    from studio.policies.experts import is_current, nearest_seed_policy, shipped

    experts = shipped()
    assert experts["v3"] == stale_v3
    assert not is_current(experts["v3"])
    assert nearest_seed_policy(PRESETS["v3"]) == experts["v3"]
    near = nearest_seed_policy(PRESETS["v3"], current_only=True)
    assert near is not None and near != experts["v3"] and is_current(near)
    assert nearest_seed_policy(PRESETS["v3"], experts={"v3": experts["v3"]},
                               current_only=True) is None

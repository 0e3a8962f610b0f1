"""The play panel without a browser: success counts per (object, scale, force, policy), and a
loaded elite's own policy offered first (a viser server stands in for a tab)."""

from __future__ import annotations

import dataclasses
import threading

import pytest
import viser

from studio.design import PRESETS
from studio.model.objects import INSTANCES
from studio.ui.episode import EpisodeResult
from studio.ui.playback import Player

V5 = PRESETS["v5"]
WIN = EpisodeResult(success=True, lift=0.05, goal_error=0.01)
LOSS = EpisodeResult(success=False, lift=0.0, goal_error=0.08)


class _View:
    """The preview as the player reads it: a design and an object instance."""

    def __init__(self) -> None:
        self.design = V5
        self.instance = next(i for i in INSTANCES if i.name == "board" and i.scale == 1.0)
        self.model = self.data = self.built = None
        self.lock = threading.RLock()


def shown(player: Player) -> str:
    """The result line as the page shows it (without md_escape's backslashes)."""
    return player.result.content.replace("\\", "")


@pytest.fixture(scope="module")
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def test_counts_restart_for_another_object_scale_force_or_policy(server):
    view = _View()
    player = Player(server, view, V5)  # type: ignore[arg-type]
    player._finish(WIN)
    player._finish(LOSS)
    assert "1/2 succeeded at 0.00 N on board x1 with" in shown(player)
    view.instance = next(i for i in INSTANCES if i.name == "board" and i.scale == 0.75)
    player._finish(WIN)
    assert "1/1 succeeded at 0.00 N on board x0.75" in shown(player)
    player.force.value = 0.3
    player._finish(LOSS)
    assert "0/1 succeeded at 0.30 N on board x0.75" in shown(player)
    player.policy_menu.value = "hold still"
    player._finish(WIN)
    assert "1/1 succeeded at 0.30 N on board x0.75 with hold still" in shown(player)
    player.force.value = 0.0
    player.policy_menu.value = next(iter(player.policy_menu.options))
    view.instance = next(i for i in INSTANCES if i.name == "board" and i.scale == 1.0)
    player._finish(WIN)
    assert "2/3 succeeded at 0.00 N on board x1" in shown(player)  # its own count


def test_the_player_offers_a_loaded_elites_own_policy_first(server, tmp_path):
    from studio.ui.policy_menu import OwnPolicy

    view = _View()
    player = Player(server, view, V5)  # type: ignore[arg-type]
    own = OwnPolicy(V5, "own policy of design #7 (run r1)", str(tmp_path / "p.pt"))
    player.offer_own(own)
    assert player.policy_menu.options[0] == own.label and player.policy_menu.value == own.label
    view.design = dataclasses.replace(V5, palm_width=90.0)  # edited: no longer its own
    player.refresh_choices(view.design)
    assert own.label not in player.policy_menu.options


def test_the_player_says_which_planner_grasp_the_episode_runs(server):
    """The line under the result names the grasp the scripted base runs and its trial; a
    policy with no script under it (hold still) shows none."""
    from studio.policies.scripted import choose_grasps
    from studio.ui.playback import grasp_line

    view = _View()  # board x1
    player = Player(server, view, V5)  # type: ignore[arg-type]
    player.policy_menu.value = "scripted grasp"
    player.start()
    try:
        assert player.grasp.content == ""  # nothing has run yet
        player.tick(0.05)
        text = player.grasp.content.replace("\\", "")
        k = INSTANCES.index(view.instance)
        choice = choose_grasps(V5)[k]
        labels = [player.episode.policy.script.poses[r].label  # type: ignore[union-attr]
                  for r in player.episode.policy.script.rows_of[k]]  # type: ignore[union-attr]
        trial = next(t for t in choice.trials if t.label in text.split("**Grasp:** ")[1])
        assert text.startswith("**Grasp:** ") and trial.label in labels
        assert f"held {trial.stages} of 7 force stages" in text
        assert ("the thumb on the object" in text) == trial.thumb
    finally:
        player.stop()
    player.policy_menu.value = "hold still"
    player.start()
    try:
        player.tick(0.05)
        assert player.grasp.content == ""
    finally:
        player.stop()
    assert grasp_line(None) == ""


def test_an_episode_outcome_says_what_happened_in_sensible_units() -> None:
    from studio.ui.playback import episode_outcome

    flung = EpisodeResult(success=False, lift=27.7, goal_error=60.77, left_at_s=3.36)
    assert episode_outcome(flung, "grasp") == "pushed out of the hand at 3.36 s"
    late = EpisodeResult(success=False, lift=0.0, goal_error=0.0, held_at_onset=False)
    assert episode_outcome(late, "grasp") == "not lifted when the force came on at 3 s"
    held = EpisodeResult(success=True, lift=0.05, goal_error=0.012, rot_error=0.1)
    assert episode_outcome(held, "grasp") == (
        "1.2 cm from its hold at the force's onset, turned 6 deg, lift 5.0 cm")
    assert episode_outcome(held, "poses", ", orientation error 6 deg") == (
        "goal error 1.2 cm, orientation error 6 deg, lift 5.0 cm")

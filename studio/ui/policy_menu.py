"""Policies the studio offers at a task level: the nearest seed's expert, the scripted grasp,
a held-still hand, every shipped expert, and the elites' policies of the runs in the runs
folder; a checkpoint only at the level its layout was built for."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from studio.design import HandDesign
from studio.policies.experts import nearest_seed_policy, shipped
from studio.search.snapshot import RunSnapshot

__all__ = ["RUN_POLICY_LIMIT", "OwnPolicy", "RunsSource", "metric_level", "policy_choices",
           "run_policies", "update_menu"]

RUN_POLICY_LIMIT = 5
"""Best elites per run offered in the dropdown (besides the one nearest the design)."""

RunsSource = Callable[[], Mapping[str, RunSnapshot]]
"""The latest snapshot of every run (the runs watcher's `snapshots`)."""


@dataclass(frozen=True)
class OwnPolicy:
    """The policy a design came with: an elite loaded from a run's gallery keeps its own
    policy while the editor's design is unchanged."""

    design: HandDesign
    """The design as loaded."""
    label: str
    """Its entry in the policy menus."""
    path: str
    """The policy file (verified by the runs watcher against the run's recorded sha256)."""
    level: str = "grasp"
    """The task level it was trained at (its run's, `metric_level`)."""


def metric_level(metric_version: str | None) -> str:
    """The task level of a metric version: `metric_level("poses-v2:pos0.02,...")` is
    `poses`; None (recorded before versions were: grasp-v1) is `grasp`."""
    if not metric_version:
        return "grasp"
    return metric_version.split(":", 1)[0].rsplit("-v", 1)[0]


@functools.lru_cache(maxsize=64)
def _current_at(path: str, mtime_ns: int, level: str) -> bool:
    from studio.policies.experts import is_current

    return is_current(path, level)


@functools.lru_cache(maxsize=64)
def _level_at(path: str, mtime_ns: int) -> str | None:
    from studio.policies.checkpoint import load_checkpoint

    try:
        return load_checkpoint(path)[0].level
    except Exception:  # noqa: BLE001  # unreadable: its loader says why when it is played
        return None


def _current(path: Path, level: str = "grasp") -> bool:
    """Whether a shipped expert was trained under the current metric of `level` (read once
    per file version, so the menu stays cheap in a slider callback)."""
    try:
        return _current_at(str(path), path.stat().st_mtime_ns, level)
    except OSError:
        return False


def _layout_level(path: Path) -> str | None:
    """The level of a checkpoint's layout (`TaskLayout.level`), None when unreadable; read
    once per file version."""
    try:
        return _level_at(str(path), path.stat().st_mtime_ns)
    except OSError:
        return None


def policy_choices(design: HandDesign, runs: RunsSource | None = None,
                   own: OwnPolicy | None = None, level: str = "grasp") -> dict[str, str]:
    """Dropdown label -> policy reference for `studio.policies.factory.make_policy`, of the
    policies that run at task level `level`: the scripted grasp and the held-still hand at
    every level, a checkpoint only at its own (a shipped expert's layout, a run's metric).

    `own`: the policy the design was loaded with, offered first while `design` is the design
    it came with. Cheap enough for a slider callback: it opens no store and hashes no file
    (the runs watcher reads the stores and checks the policy files on its own thread)."""
    out: dict[str, str] = {}
    if own is not None and own.design == design and own.level == level:
        out[own.label] = own.path
    experts = {k: p for k, p in shipped(level).items() if _layout_level(p) == level}
    near = nearest_seed_policy(design, experts=experts)
    if near is not None and _current(near, level):
        out[f"expert of nearest seed ({near.stem})"] = str(near)
    out["scripted grasp"] = "scripted"
    out["hold still"] = "none"
    for name, path in experts.items():
        out[f"expert {name}" + ("" if _current(path, level)
                                else " (trained under an older metric)")] = str(path)
    if runs is not None:
        offered = set(out.values())
        out.update((k, v) for k, v in run_policies(runs(), design, level=level).items()
                   if v not in offered)
    return out


def update_menu(menu: viser.GuiDropdownHandle[str], choices: Mapping[str, str],
                own: OwnPolicy | None = None) -> None:
    """Give `menu` the labels of `choices`; select `own`'s when it is offered, else keep the
    selection while it is still there (else the first)."""
    labels = tuple(choices)
    menu.options = labels
    if own is not None and own.label in choices:
        menu.value = own.label  # type: ignore[misc]  # viser types it read-only
    elif menu.value not in choices:
        menu.value = labels[0]  # type: ignore[misc]


def run_policies(runs: Mapping[str, RunSnapshot], design: HandDesign,
                 limit: int = RUN_POLICY_LIMIT, level: str = "grasp") -> dict[str, str]:
    """Label -> policy file of each run's elites: the elite nearest to `design` (normalized
    distance) and the `limit` best by M, of the runs that score at task level `level` (their
    metric version's). Only elites whose policy file the watcher verified (present, matching
    the sha256 the run recorded) are offered; unreadable runs have none."""
    out: dict[str, str] = {}
    x = design.normalized()
    for name in sorted(runs):
        snap = runs[name]
        if metric_level(snap.metric_version) != level:
            continue
        pool = sorted((e for e in snap.elites if e.id in snap.verified and e.score is not None
                       and len(e.vector) == x.size), key=lambda e: e.id)  # ties: the earlier
        if not pool:
            continue
        dist = [float(np.linalg.norm(np.asarray(e.vector) - x)) for e in pool]
        picks = [int(np.argmin(dist))]
        picks += [i for i in np.argsort([-(e.score or 0.0) for e in pool], kind="stable")[:limit]
                  if i not in picks]
        rank = {e.id: r for r, e in enumerate(snap.elites, start=1)}  # the gallery's ranks
        for k, i in enumerate(picks):
            e = pool[int(i)]
            what = "nearest elite, " if k == 0 else ""
            mark = "confirmed" if e.confirmed else "screened"
            label = (f"run {snap.run_dir.name}: {what}rank {rank[e.id]} · design {e.id} "
                     f"(M {float(e.score or 0.0):.1f} % {mark})")
            out[label] = str(snap.run_dir / e.policy)
    return out

"""Policies the studio offers: the nearest seed's expert, the scripted grasp, a held-still
hand, every shipped expert, and the elites' policies of the runs in the runs folder."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from studio.design import HandDesign
from studio.policies.experts import nearest_seed_policy, shipped
from studio.search.snapshot import RunSnapshot

__all__ = ["RUN_POLICY_LIMIT", "RunsSource", "policy_choices", "run_policies"]

RUN_POLICY_LIMIT = 5
"""Best elites per run offered in the dropdown (besides the one nearest the design)."""

RunsSource = Callable[[], Mapping[str, RunSnapshot]]
"""The latest snapshot of every run (the runs watcher's `snapshots`)."""


@functools.lru_cache(maxsize=64)
def _current_at(path: str, mtime_ns: int) -> bool:
    from studio.policies.experts import is_current

    return is_current(path)


def _current(path: Path) -> bool:
    """Whether a shipped expert was trained under the current metric (read once per file
    version, so the menu stays cheap in a slider callback)."""
    try:
        return _current_at(str(path), path.stat().st_mtime_ns)
    except OSError:
        return False


def policy_choices(design: HandDesign, runs: RunsSource | None = None) -> dict[str, str]:
    """Dropdown label -> policy reference for `studio.policies.factory.make_policy`.

    Cheap enough for a slider callback: it opens no store and hashes no file (the runs
    watcher reads the stores and checks the policy files on its own thread)."""
    out: dict[str, str] = {}
    near = nearest_seed_policy(design)
    if near is not None and _current(near):
        out[f"expert of nearest seed ({near.stem})"] = str(near)
    out["scripted grasp"] = "scripted"
    out["hold still"] = "none"
    for name, path in shipped().items():
        out[f"expert {name}" + ("" if _current(path) else " (trained under an older metric)")] = \
            str(path)
    if runs is not None:
        out.update(run_policies(runs(), design))
    return out


def run_policies(runs: Mapping[str, RunSnapshot], design: HandDesign,
                 limit: int = RUN_POLICY_LIMIT) -> dict[str, str]:
    """Label -> policy file of each run's elites: the elite nearest to `design` (normalized
    distance) and the `limit` best by M. Only elites whose policy file the watcher verified
    (present, matching the sha256 the run recorded) are offered; unreadable runs have none."""
    out: dict[str, str] = {}
    x = design.normalized()
    for name in sorted(runs):
        snap = runs[name]
        pool = sorted((e for e in snap.elites if e.id in snap.verified and e.score is not None
                       and len(e.vector) == x.size), key=lambda e: e.id)  # ties: the earlier
        if not pool:
            continue
        dist = [float(np.linalg.norm(np.asarray(e.vector) - x)) for e in pool]
        picks = [int(np.argmin(dist))]
        picks += [i for i in np.argsort([-(e.score or 0.0) for e in pool], kind="stable")[:limit]
                  if i not in picks]
        for rank, i in enumerate(picks):
            e = pool[int(i)]
            what = "nearest elite" if rank == 0 else "elite"
            label = f"run {snap.run_dir.name}: {what} #{e.id} (M {float(e.score or 0.0):.1f} %)"
            out[label] = str(snap.run_dir / e.policy)
    return out

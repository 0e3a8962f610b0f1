"""Policies the studio offers: the nearest seed's expert, the scripted grasp, a held-still
hand, every shipped expert, and the elites' policies of the runs in the runs folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.design import HandDesign
from studio.sim.experts import nearest_seed_policy, shipped

__all__ = ["policy_choices", "run_policies"]

RUN_POLICY_LIMIT = 5
"""Best elites per run offered in the dropdown (besides the one nearest the design)."""
_VERIFIED: dict[tuple[str, int, int], str] = {}
"""(path, mtime_ns, size) -> sha256 of policy files already hashed: the menu is rebuilt on
every design change, and a file is hashed again only when it changes."""


def _sha256(path: Path) -> str | None:
    """sha256 of `path` (cached by mtime and size), None when it is not a file."""
    from studio.search.store import sha256_file

    try:
        st = path.stat()
    except OSError:
        return None
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _VERIFIED:
        _VERIFIED[key] = sha256_file(path)
    return _VERIFIED[key]


def policy_choices(design: HandDesign, runs_dir: str | Path | None = None) -> dict[str, str]:
    """Dropdown label -> policy reference for `studio.sim.policy.make_policy`."""
    out: dict[str, str] = {}
    near = nearest_seed_policy(design)
    if near is not None:
        out[f"expert of nearest seed ({near.stem})"] = str(near)
    out["scripted grasp"] = "scripted"
    out["hold still"] = "none"
    for name, path in shipped().items():
        out[f"expert {name}"] = str(path)
    if runs_dir is not None:
        out.update(run_policies(Path(runs_dir), design))
    return out


def run_policies(runs_dir: Path, design: HandDesign,
                 limit: int = RUN_POLICY_LIMIT) -> dict[str, str]:
    """Label -> policy file of each run's elites in `runs_dir`: the elite nearest to
    `design` (normalized distance) and the `limit` best by M. Runs that cannot be read, and
    policy files that are missing or do not match the sha256 the run recorded, are skipped
    (never loaded; the runs panel reports the run)."""
    from studio.errors import StudioError
    from studio.search.store import STORE_FILE, RunStore

    out: dict[str, str] = {}
    if not runs_dir.is_dir():
        return out
    x = design.normalized()
    for folder in sorted(p.parent for p in runs_dir.glob(f"*/{STORE_FILE}")):
        try:
            with RunStore.open(folder) as store:
                pool = store.pool_policies()
        except (StudioError, OSError, ValueError):
            continue
        ok = [_sha256(folder / p) == sha for p, sha in zip(pool["policy"], pool["policy_sha256"])]
        pool = pool[ok].reset_index(drop=True)
        if pool.empty:
            continue
        dist = [float(np.linalg.norm(np.asarray(v, dtype=float) - x)) for v in pool["vector"]]
        picks = [int(np.argmin(dist))]
        picks += [i for i in np.argsort(-pool["auc"].to_numpy(), kind="stable")[:limit]
                  if i not in picks]
        for rank, i in enumerate(picks):
            row = pool.iloc[int(i)]
            what = "nearest elite" if rank == 0 else "elite"
            label = f"run {folder.name}: {what} #{int(row['id'])} (M {float(row['auc']):.1f} %)"
            out[label] = str(folder / row["policy"])
    return out

"""Co-design search (docs/search.md): GA + policy transfer, run store, runs, executors, and a
Bayesian-optimization proposer (`propose_bo`, the search's `algorithm="bo"`).

Start here: `run_search(DIR, SearchConfig.for_budget("quick"))` in this process, or
`start_run(DIR, config)` for a detached run; read a run with `RunStore.open(DIR)`.
"""

from __future__ import annotations

from studio.search.algorithm import run_search
from studio.search.bo import BOProposal, Observation, propose_bo
from studio.search.config import (
    DEFAULT_BUDGET,
    EXECUTORS,
    SEARCH_BUDGETS,
    PoolEntry,
    SearchConfig,
    budget_summary,
    config_from_json,
    load_config,
    save_config,
)
from studio.search.lock import is_running, run_lock
from studio.search.operators import (
    Proposal,
    clamp,
    crossover,
    mutate,
    nearest_source,
    propose,
    sample_parents,
)
from studio.search.pool import create_run
from studio.search.repair import RepairResult, repair
from studio.search.runner import run_foreground, start_run, stop_run
from studio.search.store import STORE_FILE, RunStore

__all__ = [
    "BOProposal",
    "DEFAULT_BUDGET",
    "EXECUTORS",
    "SEARCH_BUDGETS",
    "STORE_FILE",
    "Observation",
    "PoolEntry",
    "Proposal",
    "RepairResult",
    "RunStore",
    "SearchConfig",
    "budget_summary",
    "clamp",
    "config_from_json",
    "create_run",
    "crossover",
    "is_running",
    "load_config",
    "mutate",
    "nearest_source",
    "propose",
    "propose_bo",
    "repair",
    "run_foreground",
    "run_lock",
    "run_search",
    "sample_parents",
    "save_config",
    "start_run",
    "stop_run",
]

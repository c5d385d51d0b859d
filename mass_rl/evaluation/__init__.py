"""Evaluation: run episodes, store records, aggregate metrics, print tables.

Examples:
    >>> from mass_rl.evaluation import EpisodeStore, evaluate, summarize, metric_names
    >>> store = EpisodeStore("outputs/eval/expert_val/episodes.jsonl")  # doctest: +SKIP
    >>> records = evaluate(sim=sim, agent_factory=factory, task_keys=keys,  # doctest: +SKIP
    ...                    store=store, agent_config={"name": "expert"})
    >>> print(format_table(summarize(records, metric_names(records))))  # doctest: +SKIP
"""

from __future__ import annotations

from mass_rl.evaluation.launcher import process_map
from mass_rl.evaluation.records import EpisodeStore, to_jsonable, write_json_atomic
from mass_rl.evaluation.runner import (
    RECORD_KEYS,
    episode_record,
    evaluate,
    metric_names,
    record_episodes,
    run_episode,
)
from mass_rl.evaluation.stats import mean_ci68, summarize
from mass_rl.evaluation.table import format_table

__all__ = [
    "RECORD_KEYS",
    "EpisodeStore",
    "episode_record",
    "evaluate",
    "format_table",
    "mean_ci68",
    "metric_names",
    "process_map",
    "record_episodes",
    "run_episode",
    "summarize",
    "to_jsonable",
    "write_json_atomic",
]

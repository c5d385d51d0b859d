"""Experiments: the paper's tables and figures as configs, run through ``evaluate.py``, cached.

An experiment (``configs/experiment/<name>.yaml``, :class:`Experiment`) lists rows,
each a label and the ``evaluate.py`` overrides of one configuration, the splits
it reports and the metrics of its table. :func:`run_experiment` evaluates every
(row, split) on the same first episodes of the split, in one shared cache
(``outputs/cache/<hash of the configuration>/``), and writes
``results/NAME/NAME.{md,csv,png}`` and its section of ``docs/RESULTS.md``::

    python evaluate.py experiment=leaderboard scale=small

See docs/experiments.md.

Examples:
    >>> from mass_rl.experiments import experiment_names, load_experiment
    >>> "leaderboard" in experiment_names()
    True
    >>> load_experiment("budget").sweep
    'navigation goals per phase'
"""

from __future__ import annotations

from mass_rl.experiments.cache import configuration, configuration_dir, configuration_hash
from mass_rl.experiments.report import replace_section, write_report
from mass_rl.experiments.run import (
    SCALES,
    Evaluation,
    ExperimentResult,
    plan_experiment,
    run_experiment,
)
from mass_rl.experiments.spec import (
    EXPERIMENTS_DIR,
    Experiment,
    Row,
    experiment_names,
    load_experiment,
)

__all__ = [
    "EXPERIMENTS_DIR",
    "SCALES",
    "Evaluation",
    "Experiment",
    "ExperimentResult",
    "Row",
    "configuration",
    "configuration_dir",
    "configuration_hash",
    "experiment_names",
    "load_experiment",
    "plan_experiment",
    "replace_section",
    "run_experiment",
    "write_report",
]

"""Run an experiment: each (row, split) through ``evaluate.py``'s ``run``, cached; then its results.

Each row's config is ``configs/config.yaml`` composed with the experiment's
overrides, the row's, then the caller's, with ``split=``, ``episodes=`` (the
scale's, at most what the split has) and ``output_dir=`` the configuration's
cache directory (:mod:`mass_rl.experiments.cache`). Every row runs the same
episodes: the first N of the split's canonical order. Everything is composed
and checked before the first episode runs, so a bad row costs nothing.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from envs.cli import ConfigError, compose_config
from mass_rl.experiments.analysis import (
    ANALYSES,
    AnalysisContext,
    RowRecords,
    refresh_stale,
)
from mass_rl.experiments.cache import configuration_dir, locked, name_cache_dir
from mass_rl.experiments.report import write_report
from mass_rl.experiments.spec import EXPERIMENTS_DIR, Experiment, Row, load_experiment

__all__ = [
    "CACHE_DIR",
    "RESULTS_DIR",
    "RESULTS_FILE",
    "SCALES",
    "Evaluation",
    "ExperimentResult",
    "plan_experiment",
    "scale_episodes",
    "run_experiment",
]

#: Episodes per split of each scale (``None``: the whole split).
SCALES: dict[str, int | None] = {"small": 20, "medium": 200, "full": None}
#: Defaults, relative to the working directory (the repository root).
CACHE_DIR = Path("outputs/cache")
RESULTS_DIR = Path("results")
RESULTS_FILE = Path("docs/RESULTS.md")
#: ``evaluate_fn(cfg) -> summary``: evaluates a composed config (``evaluate.run``'s form).
EvaluateFn = Callable[[DictConfig], Mapping[str, Any]]
_log = logging.getLogger(__name__)


def scale_episodes(scale: str | int) -> int | None:
    """Episodes per split of a scale: a :data:`SCALES` name or a positive count.

    Raises:
        ConfigError: for anything else, with the valid scales.

    Examples:
        >>> scale_episodes("medium"), scale_episodes("100"), scale_episodes("full")
        (200, 100, None)
    """
    if scale in SCALES:
        return SCALES[scale]
    if str(scale).isdigit() and int(scale) > 0:
        return int(scale)
    raise ConfigError(
        f"unknown scale {scale!r}; valid scales: {', '.join(SCALES)}, or a positive number "
        "of episodes per split"
    )


@dataclass(frozen=True)
class Evaluation:
    """One (row, split) of an experiment, composed and ready to run.

    Args:
        row: the row.
        split: the split.
        config: the composed ``evaluate.py`` config (``split``, ``episodes`` and
            ``output_dir`` set).
        overrides: the ``evaluate.py`` overrides that compose it.
        episode_ids: the ids of its episodes (the first ``config.episodes`` of
            the split), in order.
    """

    row: Row
    split: str
    config: DictConfig
    overrides: tuple[str, ...]
    episode_ids: tuple[str, ...] = ()

    @property
    def output_dir(self) -> Path:
        """Its cache directory."""
        return Path(self.config.output_dir)


@dataclass(frozen=True)
class ExperimentResult:
    """What :func:`run_experiment` did.

    Args:
        experiment: the experiment.
        scale: its scale.
        summaries: each (label, split)'s ``summary.json``, in table order.
        skipped: the rows not run (their ``requires`` is missing).
        files: the results written.
    """

    experiment: Experiment
    scale: str
    summaries: dict[tuple[str, str], dict[str, Any]]
    skipped: tuple[Row, ...]
    files: tuple[Path, ...]


def plan_experiment(
    experiment: Experiment,
    *,
    scale: str,
    overrides: Sequence[str] = (),
    splits: Sequence[str] | None = None,
    cache_dir: Path | str = CACHE_DIR,
) -> tuple[list[Evaluation], list[Row]]:
    """Compose and check every (row, split) of ``experiment``; run nothing.

    Args:
        experiment: the experiment.
        scale: keyword-only; a :data:`SCALES` name or a number of episodes per split.
        overrides: keyword-only; ``evaluate.py`` overrides of every row, after
            the row's own (e.g. ``launcher.workers=2``).
        splits: keyword-only; a subset of the experiment's splits (default all).
        cache_dir: keyword-only; the cache's directory.

    Returns:
        The evaluations, split by split in row order, and the rows skipped
        because their ``requires`` is missing (each logged). An experiment
        without rows (an analysis of runs made elsewhere) has none.

    Raises:
        ConfigError: for an unknown scale or split, a row whose overrides do
            not compose (named), or no row left to run.
    """
    scale_episodes(scale)  # checks it
    evaluate = _evaluate_module()
    for split in experiment.splits:
        if split not in evaluate.SPLIT_CHOICES:
            raise experiment.error(
                f"split {split!r} is not a split; valid: {', '.join(evaluate.SPLIT_CHOICES)}"
            )
    splits = experiment.splits if splits is None else tuple(splits)
    for split in splits:
        if split not in experiment.splits:
            raise experiment.error(f"split {split!r} is not one of its splits {experiment.splits}")
    rows, skipped = [], []
    for row in experiment.rows:
        if row.requires and not Path(row.requires).exists():
            _log.info(
                "%s: skipping row %r: %s is missing", experiment.name, row.label, row.requires
            )
            skipped.append(row)
        else:
            rows.append(row)
    if experiment.rows and not rows:
        raise experiment.error("no row to run: every row requires a missing file")
    composed = [_compose(experiment, row, overrides) for row in rows]
    plan = []
    for split in splits:
        for row, (cfg, row_overrides) in zip(rows, composed, strict=True):
            try:
                cfg, ids = _on_split(evaluate, cfg, split, scale=scale, cache_dir=cache_dir)
            except ConfigError as error:
                raise experiment.error(f"row {row.label!r}, {split}: {error}") from None
            plan.append(Evaluation(row, split, cfg, (*row_overrides, f"split={split}"), ids))
    return plan, skipped


def run_experiment(
    experiment: str | Experiment,
    *,
    scale: str,
    overrides: Sequence[str] = (),
    splits: Sequence[str] | None = None,
    evaluate_fn: EvaluateFn | None = None,
    config_dir: Path | str = EXPERIMENTS_DIR,
    cache_dir: Path | str = CACHE_DIR,
    results_dir: Path | str = RESULTS_DIR,
    results_file: Path | str | None = RESULTS_FILE,
) -> ExperimentResult:
    """Evaluate every row of an experiment on its splits (cached), then write its results.

    Args:
        experiment: its name (``config_dir/<name>.yaml``) or the experiment itself.
        scale: keyword-only; ``small`` (20 episodes per split), ``medium`` (200),
            ``full`` (the whole split) or a number of episodes per split
            (``"100"``); never more than a split has.
        overrides: keyword-only; ``evaluate.py`` overrides of every row, after
            the row's own (they enter the cache key like any other).
        splits: keyword-only; a subset of the experiment's splits (default all).
        evaluate_fn: keyword-only; evaluates a composed config and returns its
            summary (default ``evaluate.run``; tests pass a fake).
        config_dir: keyword-only; where named experiments are (default the
            shipped ``configs/experiment/``).
        cache_dir: keyword-only; one ``output_dir`` per configuration here.
        results_dir: keyword-only; writes ``results_dir/NAME/NAME.{md,csv,png}``.
        results_file: keyword-only; the markdown file whose section
            ``<!-- experiment:NAME -->`` it replaces (``None``: none).

    Returns:
        The summaries, skipped rows and files written.

    Raises:
        ConfigError: for an unknown experiment (the valid ones are listed),
            scale or split, or a row whose overrides do not compose (named);
            all before anything runs.

    Examples:
        >>> run_experiment("budget", scale="small", results_dir="results")  # doctest: +SKIP
    """
    if not isinstance(experiment, Experiment):
        experiment = load_experiment(experiment, config_dir=config_dir)
    plan, skipped = plan_experiment(
        experiment, scale=scale, overrides=overrides, splits=splits, cache_dir=cache_dir
    )
    evaluate_fn = evaluate_fn or _evaluate_module().run
    analysis = ANALYSES[experiment.analysis] if experiment.analysis else None
    fields = analysis.record_fields if analysis else ()
    done: dict[Path, dict[str, Any]] = {}  # a configuration twice in one table runs once
    summaries = {}
    for i, evaluation in enumerate(plan, start=1):
        where = f"{experiment.name} [{i}/{len(plan)}] {evaluation.row.label}, {evaluation.split}"
        cfg = evaluation.config
        _log.info("%s: %d episodes -> %s", where, cfg.episodes, evaluation.output_dir)
        if evaluation.output_dir not in done:
            with locked(evaluation.output_dir):
                name_cache_dir(evaluation.output_dir, cfg, overrides=evaluation.overrides)
                stale = refresh_stale(evaluation.output_dir, evaluation.episode_ids, fields)
                if stale:
                    _log.info(
                        "%s: %d cached episodes lack one of %s (recorded before it existed): "
                        "evaluating them again", where, len(stale), ", ".join(fields),
                    )  # fmt: skip
                done[evaluation.output_dir] = dict(evaluate_fn(cfg))
        summary = done[evaluation.output_dir]
        summaries[evaluation.row.label, evaluation.split] = summary
        _log.info("%s: %s", where, _means(summary, experiment.metrics))
    command = _command(experiment.name, scale, overrides, splits)
    report = None
    if analysis is not None:
        out = Path(results_dir) / experiment.name
        out.mkdir(parents=True, exist_ok=True)
        context = AnalysisContext(
            experiment,
            scale,
            scale_episodes(scale),
            tuple(
                RowRecords(
                    e.row,
                    e.split,
                    e.output_dir,
                    summaries[e.row.label, e.split],
                    e.episode_ids,
                )
                for e in plan
            ),
            out,
            command,
        )
        report = analysis(context)
    files = write_report(
        experiment,
        summaries,
        command=command,
        skipped=skipped,
        results_dir=results_dir,
        results_file=results_file,
        analysis=report,
    )
    _log.info("%s: wrote %s", experiment.name, ", ".join(map(str, files)))
    return ExperimentResult(experiment, scale, summaries, tuple(skipped), tuple(files))


def _compose(
    experiment: Experiment, row: Row, overrides: Sequence[str]
) -> tuple[DictConfig, tuple[str, ...]]:
    """The row's ``evaluate.py`` config (later overrides win) and the overrides that make it."""
    row_overrides = (*experiment.overrides, *row.overrides, *overrides)
    try:
        return compose_config("config", row_overrides), row_overrides
    except ConfigError as error:
        raise experiment.error(f"row {row.label!r} does not compose: {error}") from None


def _on_split(
    evaluate: Any, cfg: DictConfig, split: str, *, scale: str, cache_dir: Path | str
) -> tuple[DictConfig, tuple[str, ...]]:
    """``cfg`` on ``split``: the scale's episodes (at most the split's), its cache directory.

    Returns:
        The config and the ids of its episodes, in order.

    Raises:
        ConfigError: where ``evaluate.py`` would refuse the config.
    """
    cfg = OmegaConf.merge(cfg, {"split": split})
    # evaluate.py's own task list: the split (or split=custom's set), then env's subset.
    keys = evaluate.task_keys(cfg, _split_tasks())
    available = len(keys)
    cfg = OmegaConf.merge(cfg, {"episodes": min(scale_episodes(scale) or available, available)})
    cfg.output_dir = str(configuration_dir(cache_dir, cfg))
    evaluate.validate_config(cfg, available)
    return cfg, tuple(key.id for key in keys[: cfg.episodes])


def _evaluate_module() -> Any:
    """``evaluate.py``, imported on first use: heavy (torch), and found from the repository root."""
    try:
        import evaluate
    except ImportError as error:
        raise ConfigError(
            f"cannot import evaluate.py ({error}): run from the repository root"
        ) from None
    return evaluate


def _split_tasks() -> Callable[[str], Sequence[Any]]:
    from envs import split_tasks

    return split_tasks


def _means(summary: Mapping[str, Any], metrics: Sequence[str]) -> str:
    parts = []
    for metric in metrics:
        entry = summary["metrics"].get(metric) or {}
        if entry.get("mean") is not None:
            parts.append(f"{metric} {entry['mean']:.3f} ± {entry['ci68']:.3f}")
    return f"{summary['episodes']} episodes, " + (", ".join(parts) or "no metrics")


def _command(name: str, scale: str, overrides: Sequence[str], splits: Sequence[str] | None) -> str:
    words = ["python evaluate.py", f"experiment={name}", f"scale={scale}", *overrides]
    if splits is not None:  # the Python API's option; the command line runs them all
        words.append(f"(splits {', '.join(splits)})")
    return " ".join(words)

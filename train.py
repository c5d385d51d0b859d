"""Train a part of the method under one simulator-step budget.

Usage::

    python train.py algo=segmentation                      # the learned segmenter
    python train.py algo=segmentation algo.steps=200 output_dir=outputs/train/seg_try
    python train.py algo=bc                                # the learned semantic search

Every algorithm counts the simulator renders it consumes in one
:class:`~mass_rl.budget.SimStepBudget` (``budget.sim_steps``) and writes
into ``output_dir``; rerunning with the same ``output_dir`` resumes.
``algo=segmentation`` and ``algo=bc`` exist so far (``ppo``, ``ppo_search``
and ``sb3_ppo`` come with their issue).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from torchrl.record.loggers import get_logger

from mass_rl.budget import SimStepBudget
from mass_rl.perception.training import train_segmentation
from mass_rl.search.imitation import train_bc

ALGORITHMS = {"segmentation": train_segmentation, "bc": train_bc}


CONFIGS = Path(__file__).resolve().parent / "configs"


class ConfigError(ValueError):
    """An invalid training config; ``main`` turns it into a clean exit."""


def run(cfg: DictConfig, *, algo: str, progress: bool = True) -> dict:
    """Run ``algo`` with ``cfg`` and return its metrics.

    Raises:
        ConfigError: for an unknown algorithm, a bad budget or logger.
    """
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algo {algo!r}; valid: {', '.join(ALGORITHMS)}")
    if int(cfg.budget.sim_steps) <= 0:
        raise ConfigError(f"budget.sim_steps must be positive, got {cfg.budget.sim_steps}")
    backend = cfg.logger.backend or ""
    if backend not in ("", "csv", "tensorboard"):
        raise ConfigError(f"logger.backend must be csv, tensorboard or empty, got {backend!r}")
    out = Path(cfg.output_dir)
    torch.set_num_threads(int(cfg.algo.get("threads", torch.get_num_threads())))
    logger = (
        get_logger(backend, logger_name=str(out / "logs"), experiment_name=algo)
        if backend
        else None
    )
    budget = SimStepBudget(int(cfg.budget.sim_steps))
    algo_cfg = OmegaConf.to_container(cfg.algo, resolve=True)
    options = {"validate": _search_validator(progress)} if algo == "bc" else {}
    return ALGORITHMS[algo](
        algo_cfg, out, budget=budget, logger=logger, progress=progress, **options
    )


def _search_validator(progress: bool):
    """``validate(checkpoint, out, algo_cfg)`` for ``algo=bc``: ``evaluate.py`` on val episodes.

    ``MassAgent`` with the learned segmenter and the checkpoint's search, on the first
    ``algo.val_episodes`` val episodes at the algorithm's image size.
    """

    def validate(checkpoint: Path, output_dir: Path, algo_cfg: dict) -> dict:
        from hydra import compose, initialize_config_dir
        from hydra.core.global_hydra import GlobalHydra

        import evaluate

        overrides = [
            "agent=mass",
            "perception=learned",
            "search=learned",
            f"search.checkpoint={checkpoint}",
            "split=val",
            f"episodes={algo_cfg['val_episodes']}",
            f"env.width={algo_cfg['width']}",
            f"env.height={algo_cfg['height']}",
            f"output_dir={output_dir}",
        ]
        if GlobalHydra.instance().is_initialized():  # inside train.py's main: same configs/
            cfg = compose("config", overrides=overrides)
        else:
            with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS)):
                cfg = compose("config", overrides=overrides)
        return evaluate.run(cfg, progress=progress)

    return validate


@hydra.main(version_base="1.3", config_path="configs", config_name="train")
def main(cfg: DictConfig) -> None:
    """Hydra entry point: run the chosen algorithm and print its headline metrics."""
    algo = cfg.algo.get("name", HydraConfig.get().runtime.choices["algo"])
    try:
        metrics = run(cfg, algo=algo)
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps({k: v for k, v in metrics.items() if isinstance(v, int | float)}, indent=2))


if __name__ == "__main__":
    main()

"""Train a part of the method under one simulator-step budget.

Usage::

    python train.py algo=segmentation                      # the learned segmenter
    python train.py algo=segmentation algo.steps=200 output_dir=outputs/train/seg_try
    python train.py algo=bc                                # the learned semantic search
    python train.py algo=ppo env=easy                      # end-to-end PPO, the easy preset

Every algorithm counts the simulator renders it consumes in one
:class:`~mass_rl.budget.SimStepBudget` (``budget.sim_steps``) and writes
into ``output_dir``; rerunning with the same ``output_dir`` resumes.
``algo=ppo`` trains the end-to-end baseline on the tasks and phases of the
``env`` group (``env=easy``: the sanity preset); see docs/baselines.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from torchrl.record.loggers import get_logger

from baselines.ppo import check_options as check_ppo_options
from baselines.ppo import train_ppo
from baselines.ppo_search import check_options as check_search_options
from baselines.ppo_search import train_ppo_search
from baselines.sb3_ppo import resolve_options as resolve_sb3_options
from baselines.sb3_ppo import train_sb3_ppo
from envs.cli import ConfigError, exit_on_config_error
from mass_rl.budget import SimStepBudget
from mass_rl.perception.training import train_segmentation
from mass_rl.search.imitation import train_bc

ALGORITHMS = {
    "segmentation": train_segmentation,
    "bc": train_bc,
    "ppo": train_ppo,
    "ppo_search": train_ppo_search,
    "sb3_ppo": train_sb3_ppo,
}


#: Algorithm -> ``check(algo_cfg, env_cfg)``, run before any work (raises ``ValueError``).
OPTION_CHECKS = {
    "ppo": check_ppo_options,
    "ppo_search": check_search_options,
    "sb3_ppo": resolve_sb3_options,
}

CONFIGS = Path(__file__).resolve().parent / "configs"


def run(cfg: DictConfig, *, algo: str, progress: bool = True) -> dict:
    """Run ``algo`` with ``cfg`` and return its metrics.

    Raises:
        ConfigError: for an unknown algorithm, a bad budget or logger, or (PPO
            baselines) any bad ``algo`` or ``env`` option, before any work starts.
    """
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algo {algo!r}; valid: {', '.join(ALGORITHMS)}")
    if int(cfg.budget.sim_steps) <= 0:
        raise ConfigError(f"budget.sim_steps must be positive, got {cfg.budget.sim_steps}")
    backend = cfg.logger.backend or ""
    if backend not in ("", "csv", "tensorboard"):
        raise ConfigError(f"logger.backend must be csv, tensorboard or empty, got {backend!r}")
    algo_cfg = OmegaConf.to_container(cfg.algo, resolve=True)
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    if algo in OPTION_CHECKS:
        try:
            OPTION_CHECKS[algo](algo_cfg, env_cfg)
        except ValueError as error:
            raise ConfigError(str(error)) from None
    out = Path(cfg.output_dir)
    torch.set_num_threads(int(cfg.algo.get("threads", torch.get_num_threads())))
    logger = (
        get_logger(backend, logger_name=str(out / "logs"), experiment_name=algo)
        if backend
        else None
    )
    budget = SimStepBudget(int(cfg.budget.sim_steps))
    options = _algorithm_options(cfg, algo, progress)
    return ALGORITHMS[algo](
        algo_cfg, out, budget=budget, logger=logger, progress=progress, **options
    )


def _algorithm_options(cfg: DictConfig, algo: str, progress: bool) -> dict:
    """The keyword options beyond the algo config: the env group, the val scorer."""
    if algo == "bc":
        return {"validate": _search_validator(progress)}
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    if algo in ("ppo", "ppo_search"):
        return {"env_cfg": env_cfg, "validate": _policy_validator(cfg, algo)}
    if algo == "sb3_ppo":
        return {"env_cfg": env_cfg}
    return {}


def _compose_eval(overrides: list[str]) -> DictConfig:
    """``evaluate.py``'s config with ``overrides``, inside or outside a Hydra run."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():  # inside train.py's main: same configs/
        return compose("config", overrides=overrides)
    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS)):
        return compose("config", overrides=overrides)


def _policy_validator(cfg: DictConfig, algo: str):
    """``validate(checkpoint, sim_steps)`` for the PPO baselines: ``evaluate.py`` on val.

    The first ``algo.val_episodes`` val episodes of the training's env preset, at the
    policy's image size, into ``output_dir/val/<sim_steps>``: ``agent=ppo`` for
    ``algo=ppo``; for ``algo=ppo_search``, ``MassAgent`` with the learned segmenter and
    the run's ``search.pt`` (exactly how ``algo=bc``'s search is scored).
    """
    import evaluate

    env_overrides = [
        f"env.{key}={json.dumps(value) if isinstance(value, list) else value}"
        for key, value in OmegaConf.to_container(cfg.env, resolve=True).items()
        if value is not None and key not in ("width", "height")
    ]

    def validate(checkpoint: Path, sim_steps: int) -> dict:
        if algo == "ppo_search":
            policy = [
                "agent=mass",
                "perception=learned",
                "search=learned",
                f"search.checkpoint={checkpoint.parent / 'search.pt'}",
            ]
        else:
            policy = [f"agent={algo}", f"agent.checkpoint={checkpoint}"]
        overrides = [
            *policy,
            "split=val",
            f"episodes={cfg.algo.val_episodes}",
            f"env.width={cfg.algo.width}",
            f"env.height={cfg.algo.height}",
            *env_overrides,
            f"output_dir={Path(cfg.output_dir) / 'val' / str(sim_steps)}",
        ]
        summary = evaluate.run(_compose_eval(overrides), progress=False)
        return {k: summary["metrics"][k]["mean"] for k in ("prop_fixed_strict", "success")}

    return validate


def _search_validator(progress: bool):
    """``validate(checkpoint, out, algo_cfg)`` for ``algo=bc``: ``evaluate.py`` on val episodes.

    ``MassAgent`` with the learned segmenter and the checkpoint's search, on the first
    ``algo.val_episodes`` val episodes at the algorithm's image size.
    """

    def validate(checkpoint: Path, output_dir: Path, algo_cfg: dict) -> dict:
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
        return evaluate.run(_compose_eval(overrides), progress=progress)

    return validate


@hydra.main(version_base="1.3", config_path="configs", config_name="train")
def main(cfg: DictConfig) -> None:
    """Hydra entry point: run the chosen algorithm and print its headline metrics."""
    algo = cfg.algo.get("name", HydraConfig.get().runtime.choices["algo"])
    exit_on_config_error(lambda config: _print_metrics(run(config, algo=algo)), cfg)


def _print_metrics(metrics: dict) -> None:
    print(json.dumps({k: v for k, v in metrics.items() if isinstance(v, int | float)}, indent=2))


if __name__ == "__main__":
    main()

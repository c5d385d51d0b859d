"""The command-line mechanism of the viewer modules: Hydra apps, also callable with a list.

``python -m envs.show``, ``python -m mass_rl.evaluation.show_map`` and
``python -m mass_rl.evaluation.segmentation`` are Hydra apps like ``train.py``
and ``evaluate.py``: ``key=value`` overrides of their own ``configs/<name>.yaml``,
``--help`` from its ``hydra.help.template``, Hydra's own files under
``outputs/hydra/`` (never the working directory, which the app keeps). Their
``main(argv)`` composes the same config from a list of overrides, so tests and
scripts call them without ``sys.argv``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import hydra
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import HydraException
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

__all__ = [
    "CONFIGS",
    "ConfigError",
    "EXIT_BAD_CONFIG",
    "compose_config",
    "exit_on_config_error",
    "run_app",
]

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
EXIT_BAD_CONFIG = 2  # train.py's status for an invalid config


class ConfigError(ValueError):
    """An invalid option of a command-line app; the app prints it and exits with status 2."""


def compose_config(name: str, overrides: Sequence[str] = ()) -> DictConfig:
    """``configs/<name>.yaml`` with ``overrides``, inside or outside a Hydra run.

    Inside one (``evaluate.py experiment=NAME`` composes each row's config) Hydra is
    already set up on the same ``configs/``, and may not be set up twice: the config
    is composed with it. Outside, Hydra is set up on ``configs/`` for the call.

    Args:
        name: the config's name (the file's stem).
        overrides: ``key=value`` overrides, as on the command line.

    Returns:
        The composed config (without the ``hydra`` node).

    Raises:
        ConfigError: for an unknown key or a malformed override; the message
            lists the valid keys.

    Examples:
        >>> compose_config("show", ["scene=2"]).scene
        2
    """
    if GlobalHydra.instance().is_initialized():
        return _composed(name, overrides)
    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS), job_name=name):
        return _composed(name, overrides)


def _composed(name: str, overrides: Sequence[str]) -> DictConfig:
    try:
        return compose(name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as error:
        # Hydra's first line names the bad override; its advice to append ``+key``
        # does not apply (the apps read only their own keys).
        keys = ", ".join(compose(name))
        raise ConfigError(f"{str(error).splitlines()[0]}; valid options: {keys}") from None


def run_app(
    name: str, run: Callable[[DictConfig], object], argv: Sequence[str] | None = None
) -> int:
    """Run ``run(cfg)`` as the Hydra app of ``configs/<name>.yaml``.

    Args:
        name: the config's name.
        run: the app's work; raises :class:`ConfigError` for a bad option
            (before it starts any work).
        argv: ``key=value`` overrides; ``None``: the command line, parsed by
            Hydra (``--help``, ``--cfg job`` and the rest).

    Returns:
        The exit status: 0 on success, 2 (:data:`EXIT_BAD_CONFIG`) for a bad
        option, printed as ``error: ...`` on stderr. On the command line
        Hydra itself rejects an unknown key (status 1, as for ``train.py``).
    """
    if argv is None:
        hydra.main(version_base="1.3", config_path=str(CONFIGS), config_name=name)(
            lambda cfg: exit_on_config_error(run, cfg)
        )()
        return 0
    try:
        cfg = compose_config(name, argv)
    except ConfigError as error:
        return _report(error)
    return _exit_code(run, cfg)


def exit_on_config_error(run: Callable[[DictConfig], object], cfg: DictConfig) -> None:
    """Run ``run(cfg)`` inside a Hydra task; a :class:`ConfigError` ends the process.

    Every entry point's one way out for a bad option (``train.py``, ``evaluate.py``
    and the viewers): ``error: ...`` on stderr, exit status :data:`EXIT_BAD_CONFIG`.
    """
    status = _exit_code(run, cfg)
    if status:
        sys.exit(status)


def _exit_code(run: Callable[[DictConfig], object], cfg: DictConfig) -> int:
    try:
        run(cfg)
    except ConfigError as error:
        return _report(error)
    return 0


def _report(error: ConfigError) -> int:
    print(f"error: {error}", file=sys.stderr)
    return EXIT_BAD_CONFIG

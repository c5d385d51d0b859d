"""The evaluation cache: one ``output_dir`` per configuration, shared by every experiment.

An evaluation's records depend on its split, seed, agent and env config (and,
for ``split=custom``, its task set), and on the checkpoints the agent loads;
not on where or how fast it runs (``launcher``, ``threads``), nor on
``figures``/``video``. That is the key: ``outputs/cache/<hash>/`` holds its
``episodes.jsonl`` and ``summary.json``, so two experiments that need the same
configuration share its episodes, and a larger scale extends the same directory
(``evaluate.py`` resumes; its summary covers the first N). A checkpoint enters
the key by its content, so a retrained one never resumes the episodes of the
one before. Two experiments running at once that need the same configuration
take turns on its directory (:func:`locked`): the second resumes what the first
wrote.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from mass_rl.evaluation import to_jsonable, write_json_atomic

__all__ = [
    "CONFIG_FILE",
    "configuration",
    "configuration_dir",
    "configuration_hash",
    "locked",
    "name_cache_dir",
]

#: The file in each cache directory that names its configuration.
CONFIG_FILE = "config.json"
_CUSTOM_SPLIT = "custom"  # evaluate.py's split=custom: its ``tasks`` choose the episodes
_HASH_CHARS = 12  # 48 bits: no collision among the few hundred configurations of a project
_LOCK_FILE = ".lock"
_log = logging.getLogger(__name__)


def configuration(cfg: DictConfig) -> dict[str, Any]:
    """What an evaluation's records depend on, resolved and JSON-ready.

    Args:
        cfg: a composed ``evaluate.py`` config.

    Returns:
        ``{"split", "seed", "agent", "env"}`` (and ``"tasks"`` for
        ``split=custom``), plus ``"files"``: a digest of each checkpoint the
        agent config names (a ``checkpoint`` key) that exists.

    Examples:
        >>> cfg = OmegaConf.create({"split": "val", "seed": 0, "launcher": {"workers": 2},
        ...                         "agent": {"name": "random", "seed": "${seed}"},
        ...                         "env": {"width": 32}})
        >>> configuration(cfg)
        {'split': 'val', 'seed': 0, 'agent': {'name': 'random', 'seed': 0}, 'env': {'width': 32}}
    """
    keyed: dict[str, Any] = {
        "split": cfg.split,
        "seed": cfg.seed,
        "agent": OmegaConf.to_container(cfg.agent, resolve=True),
        "env": OmegaConf.to_container(cfg.env, resolve=True),
    }
    if cfg.split == _CUSTOM_SPLIT:
        keyed["tasks"] = OmegaConf.to_container(cfg.tasks, resolve=True)
    files = {path: _digest(Path(path)) for path in _checkpoints(keyed["agent"])}
    files = {path: digest for path, digest in files.items() if digest is not None}
    if files:
        keyed["files"] = files
    return to_jsonable(keyed)


def configuration_hash(keyed: Mapping[str, Any]) -> str:
    """A short, stable hash of a :func:`configuration` (its JSON with sorted keys).

    Examples:
        >>> configuration_hash({"a": 1, "b": [2]}) == configuration_hash({"b": [2], "a": 1})
        True
        >>> len(configuration_hash({"a": 1}))
        12
    """
    text = json.dumps(to_jsonable(keyed), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:_HASH_CHARS]


def configuration_dir(root: Path | str, cfg: DictConfig) -> Path:
    """The ``output_dir`` of ``cfg``'s configuration: ``root/<configuration_hash>``.

    Args:
        root: the cache's directory (``outputs/cache``).
        cfg: a composed ``evaluate.py`` config.

    Returns:
        The directory (not created).
    """
    return Path(root) / configuration_hash(configuration(cfg))


def name_cache_dir(directory: Path, cfg: DictConfig, *, overrides: Sequence[str]) -> None:
    """Write ``directory/config.json`` (once): the configuration, and overrides that make it.

    The first experiment to use a configuration names it; ``python evaluate.py
    OVERRIDES split=... episodes=N output_dir=DIR`` extends it by hand.

    Args:
        directory: the configuration's cache directory (created if need be).
        cfg: its composed ``evaluate.py`` config.
        overrides: keyword-only; the ``evaluate.py`` overrides that compose it.
    """
    path = directory / CONFIG_FILE
    if not path.is_file():
        keyed = configuration(cfg)
        write_json_atomic(
            path, {"hash": configuration_hash(keyed), "overrides": list(overrides), **keyed}
        )


@contextlib.contextmanager
def locked(directory: Path) -> Iterator[None]:
    """Hold ``directory``'s lock: one evaluation at a time writes a cache directory.

    evaluate.py resumes but does not share: two processes appending to one
    ``episodes.jsonl`` would run (and store) the same episodes twice. A second
    experiment needing the configuration waits here (logged), then resumes.
    The lock dies with its process.

    Args:
        directory: the cache directory (created if need be).

    Examples:
        >>> import tempfile
        >>> with locked(Path(tempfile.mkdtemp()) / "abc"):
        ...     pass
    """
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / _LOCK_FILE, "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            _log.info("%s is being evaluated by another process: waiting for it", directory)
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _checkpoints(node: Any) -> Iterator[str]:
    """The values of every ``checkpoint`` key in a nested config."""
    if isinstance(node, Mapping):
        for key, value in node.items():
            if key == "checkpoint" and isinstance(value, str):
                yield value
            else:
                yield from _checkpoints(value)


def _digest(path: Path) -> str | None:
    if not path.is_file():
        return None
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]

"""Stable-baselines3 PPO on ``RoomRearrange-v0`` for users of SB3: ``train.py algo=sb3_ppo``.

One readable module, top to bottom: the options and their checks, the
observation preprocessing (one function, shared by training and by
:class:`SB3PPOAgent`), the feature extractor, the env, the budget callback,
:func:`train_sb3_ppo`, the evaluation agent, and the file helpers.

What the policy sees (:func:`preprocess_observation`): ``rgb`` as a
channel-first uint8 image (SB3 scales it to [0, 1]), ``depth`` as a
channel-first float image divided by the camera's far plane, the relative
``pose``, and ``phase`` and ``held`` as ``Discrete`` entries (SB3 one-hots
them: a held-class index has no order a network should read into).
``intrinsics`` and ``action_success`` are dropped.

Every env step is one simulator step charged to the run's
:class:`~mass_rl.budget.SimStepBudget` (resets are not renders a policy
acts on, so, as for ``algo=ppo``, they are not charged; docs/design.md).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import numbers
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor
from tqdm.auto import tqdm

from baselines.curves import plot_learning_curve
from baselines.networks import pooled_cnn
from envs.classes import CLASSES
from envs.gym_env import GYM_ID
from envs.sim.actions import ACTIONS
from envs.sim.camera import FAR
from envs.tasks.splits import TaskKey, select_tasks
from mass_rl.budget import SimStepBudget
from mass_rl.evaluation.records import write_json_atomic

__all__ = [
    "DEFAULTS",
    "ENV_DEFAULTS",
    "RoomFeatures",
    "SB3PPOAgent",
    "observation_space",
    "preprocess_observation",
    "resolve_options",
    "train_sb3_ppo",
]

#: Every ``algo`` option and its default (``configs/algo/sb3_ppo.yaml`` explains each).
DEFAULTS: dict[str, Any] = {
    "name": "sb3_ppo",
    "seed": 0,
    "width": 64,
    "height": 64,
    "workers": 1,
    "vec_env": "subproc",
    "n_steps": 256,
    "batch_size": 64,
    "n_epochs": 4,
    "lr": 3.0e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "ent_coef": 0.01,
    "clip_range": 0.2,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "cnn_dim": 256,
    "checkpoint_every": 10,
    "threads": 1,
    "device": "cpu",
}
#: The ``env`` group's keys this trainer reads, with the benchmark defaults.
ENV_DEFAULTS: dict[str, Any] = {
    "fov_deg": 90.0,
    "max_steps_walkthrough": 250,
    "max_steps_unshuffle": 500,
    "room_types": None,
    "episode_indices": None,
}
# Keys of the env group that this trainer accepts but does not read: the image size is
# algo.width/height (the env group's is the evaluation's), and the map observation is
# algo=ppo's ("map" must stay false here).
_ENV_IGNORED = ("width", "height", "map")
_VEC_ENVS = ("subproc", "dummy")
_DEVICES = ("cpu", "cuda", "auto")
_VECTOR_KEYS = ("pose", "phase", "held")
# The episodes mean_episode_return averages over (SB3's own rollout/ep_rew_mean uses 100).
_LAST_EPISODES = 20
_PROGRESS_COLUMNS = (
    "sim_steps",
    "episode_return",
    "episode_length",
    "success",
    "prop_fixed_strict",
)
# Options that may change between a run and its resume; any other change is refused.
_RESUMABLE_CHANGES = ("checkpoint_every", "threads", "device")


# --- options ---------------------------------------------------------------------------------


def resolve_options(
    algo_cfg: Mapping[str, Any], env_cfg: Mapping[str, Any] | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Check every option before any work; fill in the defaults.

    Args:
        algo_cfg: the ``algo`` options (keys of :data:`DEFAULTS`; missing ones
            take the default).
        env_cfg: the Hydra ``env`` group as a dict (keys of
            :data:`ENV_DEFAULTS`, plus ``width``, ``height`` and ``map``, which
            are accepted and not read), or None for the benchmark defaults.

    Returns:
        The complete ``algo`` and ``env`` options.

    Raises:
        ValueError: naming the bad option and its valid values.

    Examples:
        >>> algo, env = resolve_options({"n_steps": 128, "seed": 1})
        >>> algo["n_steps"], algo["batch_size"], env["max_steps_unshuffle"]
        (128, 64, 500)
        >>> resolve_options({"n_stpes": 32})
        Traceback (most recent call last):
        ...
        ValueError: unknown algo option(s) n_stpes for sb3_ppo; valid: name, seed, width, ...
        >>> resolve_options({"gamma": 1.5})
        Traceback (most recent call last):
        ...
        ValueError: algo.gamma must be in (0, 1], got 1.5
    """
    algo_cfg, env_cfg = dict(algo_cfg), dict(env_cfg or {})
    unknown = [key for key in algo_cfg if key not in DEFAULTS]
    if unknown:
        raise ValueError(
            f"unknown algo option(s) {', '.join(unknown)} for sb3_ppo; valid: {', '.join(DEFAULTS)}"
        )
    cfg = {**DEFAULTS, **algo_cfg}
    if cfg["name"] != "sb3_ppo":
        raise ValueError(f"algo.name must be 'sb3_ppo' for this trainer, got {cfg['name']!r}")
    _check_int(cfg, "seed", 0)
    for key in ("width", "height"):
        _check_int(cfg, key, 16, 1024)  # the simulator's own limits
    for key in ("workers", "n_steps", "n_epochs", "cnn_dim", "checkpoint_every", "threads"):
        _check_int(cfg, key, 1)
    # Advantages are normalised per minibatch: one sample has no spread (SB3 asserts > 1).
    _check_int(cfg, "batch_size", 2, cfg["n_steps"] * cfg["workers"])
    _check_float(cfg, "lr", 0.0, math.inf, low_open=True)
    _check_float(cfg, "gamma", 0.0, 1.0, low_open=True)
    _check_float(cfg, "gae_lambda", 0.0, 1.0)
    _check_float(cfg, "ent_coef", 0.0, math.inf)
    _check_float(cfg, "clip_range", 0.0, math.inf, low_open=True)
    _check_float(cfg, "vf_coef", 0.0, math.inf)
    _check_float(cfg, "max_grad_norm", 0.0, math.inf, low_open=True)
    _check_choice(cfg, "vec_env", _VEC_ENVS)
    _check_choice(cfg, "device", _DEVICES)

    unknown = [key for key in env_cfg if key not in ENV_DEFAULTS and key not in _ENV_IGNORED]
    if unknown:
        raise ValueError(
            f"unknown env option(s) {', '.join(unknown)} for sb3_ppo; valid: "
            f"{', '.join([*ENV_DEFAULTS, *_ENV_IGNORED])}"
        )
    if env_cfg.get("map"):
        raise ValueError("env.map=true is algo=ppo's map observation; sb3_ppo takes map: false")
    env = {key: env_cfg.get(key, default) for key, default in ENV_DEFAULTS.items()}
    _check_float(env, "fov_deg", 10.0, 170.0, prefix="env")  # the simulator's own limits
    for key in ("max_steps_walkthrough", "max_steps_unshuffle"):
        _check_int(env, key, 1, prefix="env")
    for key in ("room_types", "episode_indices"):
        if env[key] is not None:
            env[key] = list(env[key])
    _train_tasks(env)  # an unknown room type or an empty selection fails now, not in a worker
    return cfg, env


def _check_int(
    cfg: dict, key: str, low: int, high: int | None = None, *, prefix: str = "algo"
) -> None:
    value = cfg[key]
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{prefix}.{key} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        valid = f">= {low}" if high is None else f"in {low}..{high}"
        raise ValueError(f"{prefix}.{key} must be {valid}, got {value}")
    cfg[key] = int(value)


def _check_float(
    cfg: dict,
    key: str,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    prefix: str = "algo",
) -> None:
    value = cfg[key]
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value):
        raise ValueError(f"{prefix}.{key} must be a number, got {value!r}")
    if (value <= low if low_open else value < low) or value > high:
        bracket = "(" if low_open else "["
        upper = "inf)" if math.isinf(high) else f"{high:g}]"
        raise ValueError(f"{prefix}.{key} must be in {bracket}{low:g}, {upper}, got {value}")
    cfg[key] = float(value)


def _check_choice(cfg: dict, key: str, valid: tuple[str, ...]) -> None:
    if cfg[key] not in valid:
        raise ValueError(f"algo.{key} must be one of {', '.join(valid)}, got {cfg[key]!r}")


def _train_tasks(env: Mapping[str, Any]) -> tuple[TaskKey, ...]:
    """The ``train`` split's tasks that the env group selects."""
    try:
        return select_tasks(
            "train", room_types=env["room_types"], episode_indices=env["episode_indices"]
        )
    except ValueError as error:
        raise ValueError(f"env.room_types / env.episode_indices: {error}") from None


# --- observations: one preprocessing for training and evaluation ----------------------------


def observation_space(width: int, height: int) -> spaces.Dict:
    """The observation space the policy is trained on (module docs).

    Args:
        width: image width in pixels.
        height: image height in pixels.

    Returns:
        ``rgb`` uint8 ``(3, H, W)``, ``depth`` float32 ``(1, H, W)`` in [0, 1],
        ``pose`` float32 ``(5,)``, ``phase`` ``Discrete(2)`` and ``held``
        ``Discrete(len(CLASSES) + 1)`` (0: nothing held).

    Examples:
        >>> space = observation_space(32, 24)
        >>> space["rgb"].shape, space["depth"].shape, int(space["held"].n)
        ((3, 24, 32), (1, 24, 32), 67)
    """
    return spaces.Dict(
        {
            # Channel-first already, so SB3 adds no VecTransposeImage and the saved model's
            # space is exactly this one (the agent preprocesses with the same function).
            "rgb": spaces.Box(0, 255, (3, height, width), np.uint8),
            "depth": spaces.Box(0.0, 1.0, (1, height, width), np.float32),
            "pose": spaces.Box(-np.inf, np.inf, (5,), np.float32),
            "phase": spaces.Discrete(2),
            "held": spaces.Discrete(len(CLASSES) + 1),
        }
    )


def preprocess_observation(obs: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The policy's input from one observation of the gym env or of ``envs.RearrangeSim``.

    Both give the same keys; the gym env's scalars have shape ``(1,)``, the
    simulator's shape ``()``: either is taken.

    Args:
        obs: an unbatched observation dict (``rgb`` HxWx3, ``depth`` HxW, ...).

    Returns:
        A dict in :func:`observation_space`'s layout.

    Examples:
        >>> obs = {"rgb": np.zeros((24, 32, 3), np.uint8), "depth": np.full((24, 32), 40.0),
        ...        "pose": np.zeros(5), "phase": 1, "held": -1}
        >>> x = preprocess_observation(obs)
        >>> x["rgb"].shape, float(x["depth"].max()), int(x["phase"]), int(x["held"])
        ((3, 24, 32), 1.0, 1, 0)
        >>> observation_space(32, 24).contains(x)
        True
    """
    depth = np.asarray(obs["depth"], np.float32)
    return {
        "rgb": np.ascontiguousarray(np.asarray(obs["rgb"], np.uint8).transpose(2, 0, 1)),
        # Metres over the far plane: inputs in [0, 1] like the rgb channels SB3 scales.
        "depth": np.clip(depth / FAR, 0.0, 1.0)[None],
        "pose": np.asarray(obs["pose"], np.float32).reshape(5),
        "phase": np.asarray(obs["phase"], np.int64).reshape(()),
        # held is -1 (nothing) or a class index; shifted by one to be a Discrete value.
        "held": np.asarray(obs["held"], np.int64).reshape(()) + 1,
    }


class _PolicyObservation(gym.ObservationWrapper):
    """The gym env as the policy sees it: :func:`preprocess_observation` on each observation."""

    def __init__(self, env: gym.Env, *, width: int, height: int):
        super().__init__(env)
        self.observation_space = observation_space(width, height)

    def observation(self, observation: dict) -> dict:
        return preprocess_observation(observation)


class RoomFeatures(BaseFeaturesExtractor):
    """A small CNN over rgb and depth stacked, concatenated with the vector entries.

    SB3's ``CombinedExtractor`` runs a NatureCNN per image, which needs at
    least 36x36 pixels and two convolution stacks; this one takes any image
    of 16 pixels or more (the simulator's minimum) and runs one stack.

    Args:
        observation_space: :func:`observation_space`'s layout.
        cnn_dim: keyword-only; size of the image features.

    Examples:
        >>> net = RoomFeatures(observation_space(32, 32), cnn_dim=64)
        >>> net.features_dim
        138
    """

    def __init__(self, observation_space: spaces.Dict, *, cnn_dim: int = 256):
        vector_dim = sum(get_flattened_obs_dim(observation_space[key]) for key in _VECTOR_KEYS)
        super().__init__(observation_space, features_dim=cnn_dim + vector_dim)
        channels = observation_space["rgb"].shape[0] + observation_space["depth"].shape[0]
        self.cnn = pooled_cnn(channels, cnn_dim)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        # SB3 has already scaled rgb to [0, 1] and one-hot encoded phase and held.
        image = torch.cat([observations["rgb"], observations["depth"]], dim=1)
        vectors = [observations[key].flatten(1) for key in _VECTOR_KEYS]
        return torch.cat([self.cnn(image), *vectors], dim=1)


# --- the env ---------------------------------------------------------------------------------


def _make_env(*, tasks: tuple[TaskKey, ...], width: int, height: int, env: dict) -> gym.Env:
    """One training env (a module-level function, so SubprocVecEnv can pickle it)."""
    import envs  # noqa: F401  (registers RoomRearrange-v0 in a fresh worker process)

    inner = gym.make(
        GYM_ID,
        split="train",
        tasks=tasks,
        width=width,
        height=height,
        fov_deg=float(env["fov_deg"]),
        max_steps=(env["max_steps_walkthrough"], env["max_steps_unshuffle"]),
    )
    return _PolicyObservation(inner, width=width, height=height)


def _make_vec_env(cfg: dict[str, Any], env: dict[str, Any]) -> VecEnv:
    """``cfg["workers"]`` envs, in subprocesses unless one env or ``vec_env=dummy``."""
    make = functools.partial(
        _make_env, tasks=_train_tasks(env), width=cfg["width"], height=cfg["height"], env=env
    )
    factories = [make] * cfg["workers"]
    if cfg["workers"] == 1 or cfg["vec_env"] == "dummy":
        venv: VecEnv = DummyVecEnv(factories)
    else:
        # Workers start by forkserver, which re-imports the calling script: a script that
        # calls this needs the `if __name__ == "__main__":` guard (train.py has it).
        venv = SubprocVecEnv(factories)
    # VecMonitor puts each finished episode's return and length in its info["episode"].
    return VecMonitor(venv)


# --- the budget callback ---------------------------------------------------------------------


class _BudgetCallback(BaseCallback):
    """Charges every env step to the budget and stops SB3 before it would overspend.

    SB3 calls ``_on_step`` after each ``VecEnv.step`` (``num_envs`` simulator
    steps, already taken), so the step is spent here and training stops as
    soon as fewer than ``num_envs`` steps remain: the budget is never
    exceeded, and at most ``num_envs - 1`` steps are left unspent.
    """

    def __init__(self, budget: SimStepBudget, *, episodes: _EpisodeLog, bar: tqdm):
        super().__init__()
        self.budget, self.episodes, self.bar = budget, episodes, bar
        self.rollouts = 0

    def _on_step(self) -> bool:
        n = self.training_env.num_envs
        self.budget.spend(n)
        self.bar.update(n)
        for info in self.locals["infos"]:
            if "episode" in info:
                self.episodes.add(self.budget.used, info["episode"], info.get("metrics", {}))
        if self.budget.remaining >= n:
            return True
        # Out of budget. On a rollout's last step, go on: SB3 then trains on the full
        # rollout, and learn() ends on its total_timesteps (set to this very step).
        # Mid-rollout, stop: SB3 cannot train on a part of a rollout, so its steps are
        # spent and dropped (fewer than one rollout, only in the run's last one).
        buffer = self.model.rollout_buffer
        return buffer.pos == buffer.buffer_size - 1

    def _on_rollout_end(self) -> None:
        # SB3 trains on every rollout it ends (collect_rollouts returned True).
        self.rollouts += 1


class _ScalarWriter(KVWriter):
    """Forwards SB3's logged values (losses, KL, entropy...) to a torchrl logger."""

    def __init__(self, logger):
        self.logger = logger

    def write(self, key_values: dict[str, Any], key_excluded: dict, step: int = 0) -> None:
        for key, value in key_values.items():
            if isinstance(value, numbers.Real):
                self.logger.log_scalar(f"sb3_ppo/{key}", float(value), step=step)

    def close(self) -> None:
        pass


# --- training --------------------------------------------------------------------------------


def train_sb3_ppo(
    algo_cfg: dict,
    out: Path,
    *,
    budget: SimStepBudget,
    logger=None,
    progress: bool = True,
    env_cfg: dict | None = None,
) -> dict:
    """Train SB3's ``PPO("MultiInputPolicy")`` on the train tasks within ``budget``.

    The run checkpoints every ``checkpoint_every`` rollouts to ``out/last.zip``
    (SB3's own format) and ``out/last.json`` (simulator steps, updates, the
    options), each written atomically, and a rerun with the same ``out``
    resumes there: the policy, optimizer and step count come back, and the
    checkpoint's simulator steps are charged to ``budget`` once. The resume
    is not bit-identical (SB3 does not save its RNG states or the envs'
    episodes in progress: the envs restart on new tasks, seeded with
    ``seed`` plus the steps so far); steps taken after the last checkpoint
    of a killed run are not in it, and are taken again. Changing an option
    other than ``checkpoint_every``, ``threads`` or ``device`` between a run
    and its resume is refused.

    Writes ``out/metrics.json``, ``out/progress.csv`` (one row per finished
    episode: simulator steps, return, length, ``success``,
    ``prop_fixed_strict``) and ``out/learning_curve.png``.

    Args:
        algo_cfg: the ``algo`` options (:data:`DEFAULTS`,
            ``configs/algo/sb3_ppo.yaml``).
        out: the output directory; rerunning with it resumes.
        budget: keyword-only; every env step is charged to it. Training stops
            with fewer than ``workers`` steps of it left (never past it).
        logger: keyword-only; a torchrl logger (``log_scalar``), or None.
        progress: keyword-only; show a progress bar over simulator steps.
        env_cfg: keyword-only; the Hydra ``env`` group as a dict (its
            phase budgets, field of view and task selection), or None for the
            benchmark defaults on every train task.

    Returns:
        The metrics written to ``out/metrics.json``: ``sim_steps`` (the
        budget used), ``sim_steps_this_run``, ``unspent_sim_steps``,
        ``updates`` (PPO updates, one per rollout), ``episodes``,
        ``mean_episode_return`` (the last 20 episodes; None before the first),
        ``mean_success`` and ``mean_prop_fixed_strict`` (the same episodes),
        ``resumed``, ``resumed_from_sim_steps`` and ``wall_s`` (this run).

    Raises:
        ValueError: for a bad option (before any work), a budget smaller than
            ``workers``, a checkpoint that used more than the budget, or one
            written with other options.

    Examples:
        >>> from mass_rl.budget import SimStepBudget
        >>> metrics = train_sb3_ppo({"n_steps": 32, "batch_size": 32, "width": 32, "height": 32},
        ...                         Path("outputs/train/sb3_try"),
        ...                         budget=SimStepBudget(256))  # doctest: +SKIP
        >>> metrics["sim_steps"]  # doctest: +SKIP
        256
    """
    started = time.perf_counter()
    cfg, env = resolve_options(algo_cfg, env_cfg)
    out = Path(out)
    n_envs = cfg["workers"]
    torch.set_num_threads(cfg["threads"])
    last_zip, last_json = out / "last.zip", out / "last.json"
    state = _read_checkpoint_state(last_zip, last_json, cfg, env)
    done_before = state["sim_steps"] if state else 0
    if done_before > budget.remaining:
        raise ValueError(
            f"{last_zip} already used {done_before} simulator steps, more than the "
            f"{budget.remaining} left of budget.sim_steps={budget.sim_steps}; raise "
            f"budget.sim_steps or use another output_dir"
        )
    if state is None and budget.remaining < n_envs:
        raise ValueError(
            f"budget.sim_steps leaves {budget.remaining} steps, fewer than algo.workers={n_envs} "
            f"(one step of every env); raise budget.sim_steps"
        )
    out.mkdir(parents=True, exist_ok=True)
    budget.spend(done_before)  # the checkpoint's steps, charged once
    updates = state["updates"] if state else 0

    venv = _make_vec_env(cfg, env)
    try:
        if state is None:
            model = PPO(
                "MultiInputPolicy",
                venv,
                learning_rate=cfg["lr"],
                n_steps=cfg["n_steps"],
                batch_size=cfg["batch_size"],
                n_epochs=cfg["n_epochs"],
                gamma=cfg["gamma"],
                gae_lambda=cfg["gae_lambda"],
                ent_coef=cfg["ent_coef"],
                clip_range=cfg["clip_range"],
                vf_coef=cfg["vf_coef"],
                max_grad_norm=cfg["max_grad_norm"],
                policy_kwargs={
                    "features_extractor_class": RoomFeatures,
                    "features_extractor_kwargs": {"cnn_dim": cfg["cnn_dim"]},
                },
                seed=cfg["seed"],
                device=cfg["device"],
                verbose=0,
            )
        else:
            model = PPO.load(last_zip, env=venv, device=cfg["device"])
            if model.num_timesteps != done_before:  # a kill between the two files' writes
                raise ValueError(
                    f"{last_zip} holds {model.num_timesteps} steps, {last_json} says "
                    f"{done_before}; delete {out} (or both files) to start afresh"
                )
            # New task orders and action samples, still a function of the seed.
            model.set_random_seed(cfg["seed"] + done_before)
        model.set_logger(Logger(None, [_ScalarWriter(logger)] if logger is not None else []))
        episodes = _EpisodeLog(out / "progress.csv", up_to=done_before)
        bar = tqdm(
            total=budget.sim_steps,
            initial=budget.used,
            desc="sb3_ppo sim steps",
            unit="step",
            disable=not progress,
        )
        callback = _BudgetCallback(budget, episodes=episodes, bar=bar)
        rollout = cfg["n_steps"] * n_envs
        while budget.remaining >= n_envs:
            # Up to the next checkpoint, or the last whole step of every env the budget pays.
            chunk = min(cfg["checkpoint_every"] * rollout, budget.remaining // n_envs * n_envs)
            before = callback.rollouts
            model.learn(chunk, callback=callback, reset_num_timesteps=False)
            model.logger.dump(model.num_timesteps)  # the last update's losses
            updates += callback.rollouts - before
            _save_checkpoint(model, last_zip, last_json, cfg, env, updates=updates)
            if callback.rollouts == before and budget.remaining >= n_envs:
                raise RuntimeError("SB3 learn() returned without a rollout; budget left unspent")
        bar.close()
    finally:
        venv.close()

    metrics = _metrics(
        episodes.rows,
        budget=budget,
        updates=updates,
        done_before=done_before,
        resumed=state is not None,
        wall_s=time.perf_counter() - started,
    )
    write_json_atomic(out / "metrics.json", metrics)
    plot_learning_curve(
        out / "learning_curve.png",
        episodes.rows,
        title=f"SB3 PPO: {metrics['sim_steps']:,} sim steps, {metrics['updates']} updates, "
        f"{metrics['episodes']} episodes",
    )
    if logger is not None:
        for name, value in metrics.items():
            if isinstance(value, int | float) and not isinstance(value, bool):
                logger.log_scalar(f"sb3_ppo/{name}", float(value), step=budget.used)
    return metrics


def _read_checkpoint_state(
    last_zip: Path, last_json: Path, cfg: dict, env: dict
) -> dict[str, Any] | None:
    """``last.json`` of a run to resume (None for a fresh one), checked against the options."""
    if not last_json.is_file() or not last_zip.is_file():
        return None
    state = json.loads(last_json.read_text())
    changed = [
        f"algo.{key}: {state['algo'].get(key)!r} -> {cfg[key]!r}"
        for key in cfg
        if key not in _RESUMABLE_CHANGES and state["algo"].get(key) != cfg[key]
    ]
    changed += [
        f"env.{key}: {state['env'].get(key)!r} -> {env[key]!r}"
        for key in env
        if state["env"].get(key) != env[key]
    ]
    if changed:
        raise ValueError(
            f"{last_zip} was trained with other options ({'; '.join(changed)}); only "
            f"{', '.join(_RESUMABLE_CHANGES)} may change on resume: use another output_dir "
            f"(or delete that one) to start afresh"
        )
    return state


def _save_checkpoint(
    model: PPO, last_zip: Path, last_json: Path, cfg: dict, env: dict, *, updates: int
) -> None:
    """``last.zip`` then ``last.json``, each replaced atomically (never half written)."""
    partial = last_zip.with_name(".last.partial.zip")
    model.save(partial)
    os.replace(partial, last_zip)
    write_json_atomic(
        last_json,
        {
            # Every timestep SB3 counts is one simulator step charged to the budget.
            "sim_steps": int(model.num_timesteps),
            "updates": updates,
            "algo": cfg,
            "env": env,
        },
    )


def _metrics(
    rows: list[dict[str, Any]],
    *,
    budget: SimStepBudget,
    updates: int,
    done_before: int,
    resumed: bool,
    wall_s: float,
) -> dict[str, Any]:
    last = rows[-_LAST_EPISODES:]

    def mean(column: str) -> float | None:
        values = [row[column] for row in last if row[column] is not None]
        return float(np.mean(values)) if values else None

    return {
        "sim_steps": budget.used,
        "sim_steps_this_run": budget.used - done_before,
        "unspent_sim_steps": budget.remaining,
        "updates": updates,
        "episodes": len(rows),
        "mean_episode_return": mean("episode_return"),
        "mean_success": mean("success"),
        "mean_prop_fixed_strict": mean("prop_fixed_strict"),
        "resumed": resumed,
        "resumed_from_sim_steps": done_before,
        "wall_s": wall_s,
    }


class _EpisodeLog:
    """``progress.csv``: one row per finished episode, appended as episodes end.

    On resume, rows past the checkpoint (episodes of a killed run that the
    resume takes again) are dropped, so no step is counted twice.
    """

    def __init__(self, path: Path, *, up_to: int):
        self.path = path
        self.rows: list[dict[str, Any]] = []
        if up_to > 0 and path.is_file():
            with open(path, newline="") as f:
                rows = [_parse_row(row) for row in csv.DictReader(f)]
            self.rows = [row for row in rows if row is not None and row["sim_steps"] <= up_to]
        partial = path.with_name(f".{path.name}.partial")
        with open(partial, "w", newline="") as f:
            writer = csv.DictWriter(f, _PROGRESS_COLUMNS)
            writer.writeheader()
            writer.writerows({k: "" if v is None else v for k, v in r.items()} for r in self.rows)
        os.replace(partial, path)

    def add(self, sim_steps: int, episode: Mapping, metrics: Mapping) -> None:
        row = {
            "sim_steps": sim_steps,
            "episode_return": float(episode["r"]),
            "episode_length": int(episode["l"]),
            "success": _float_or_none(metrics.get("success")),
            "prop_fixed_strict": _float_or_none(metrics.get("prop_fixed_strict")),
        }
        self.rows.append(row)
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, _PROGRESS_COLUMNS).writerow(
                {k: "" if v is None else v for k, v in row.items()}
            )


def _parse_row(row: dict[str, str | None]) -> dict[str, Any] | None:
    """A row of ``progress.csv``, or None for a last line a killed run cut short."""
    try:
        return {
            "sim_steps": int(row["sim_steps"]),
            "episode_return": float(row["episode_return"]),
            "episode_length": int(row["episode_length"]),
            "success": _float_or_none(row["success"]),
            "prop_fixed_strict": _float_or_none(row["prop_fixed_strict"]),
        }
    except (KeyError, TypeError, ValueError):
        return None


def _float_or_none(value: Any) -> float | None:
    if value is None or value == "":
        return None
    value = float(value)
    return None if math.isnan(value) else value


# --- evaluation ------------------------------------------------------------------------------


class SB3PPOAgent:
    """A trained policy as an ``evaluate.py`` agent (``agent=sb3_ppo checkpoint=...``).

    Observations go through :func:`preprocess_observation`, as in training.

    Args:
        model: a PPO model trained by :func:`train_sb3_ppo`.
        deterministic: keyword-only; take the most likely action instead of
            sampling one.
        seed: keyword-only; seeds the action sampling; :meth:`reset` restarts it,
            so an episode's actions depend on the seed and observations alone.

    Examples:
        >>> agent = SB3PPOAgent.load("outputs/train/sb3_ppo/last.zip")  # doctest: +SKIP
        >>> agent.reset(obs)  # doctest: +SKIP
        >>> action = agent.act(obs)  # an index into envs.ACTIONS  # doctest: +SKIP
    """

    privileged = False

    def __init__(self, model: PPO, *, deterministic: bool = False, seed: int = 0):
        if not isinstance(model.observation_space, spaces.Dict) or set(
            model.observation_space.spaces
        ) != set(observation_space(16, 16).spaces):
            raise ValueError("this PPO model was not trained by train_sb3_ppo (other observations)")
        if getattr(model.action_space, "n", None) != len(ACTIONS):
            raise ValueError(
                f"this PPO model has {model.action_space} actions; the benchmark has "
                f"Discrete({len(ACTIONS)})"
            )
        model.policy.set_training_mode(False)
        self.model = model
        self.deterministic = bool(deterministic)
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        _, self.height, self.width = model.observation_space["depth"].shape

    @classmethod
    def load(cls, path: str | Path, *, deterministic: bool = False, seed: int = 0) -> SB3PPOAgent:
        """Load ``last.zip`` (or a training ``output_dir`` holding one).

        Args:
            path: the checkpoint, or the directory it is in.
            deterministic: keyword-only; see the class.
            seed: keyword-only; see the class.

        Returns:
            The agent, on the CPU.

        Raises:
            FileNotFoundError: when there is no checkpoint at ``path``.
        """
        path = Path(path)
        if path.is_dir():
            path = path / "last.zip"
        if not path.is_file():
            raise FileNotFoundError(
                f"no SB3 PPO checkpoint at {path}; give the last.zip train.py algo=sb3_ppo wrote"
            )
        return cls(PPO.load(path, device="cpu"), deterministic=deterministic, seed=seed)

    def with_seed(self, seed: int) -> SB3PPOAgent:
        """The same loaded policy with another seed (one load for many episodes)."""
        return SB3PPOAgent(self.model, deterministic=self.deterministic, seed=seed)

    def reset(self, obs: Mapping[str, Any]) -> None:
        """Restart the action sampling; the policy itself keeps no state."""
        del obs
        self._rng = np.random.default_rng(self.seed)

    def act(self, obs: Mapping[str, Any]) -> int:
        """The action index for a ``RearrangeSim`` observation.

        Raises:
            ValueError: when the observation's image size is not the checkpoint's.
        """
        height, width = np.shape(obs["rgb"])[:2]
        if (width, height) != (self.width, self.height):
            raise ValueError(
                f"the checkpoint was trained on {self.width}x{self.height} images, the "
                f"observation is {width}x{height}; evaluate with env.width={self.width} "
                f"env.height={self.height}"
            )
        policy = self.model.policy
        tensors, _ = policy.obs_to_tensor(preprocess_observation(obs))
        with torch.no_grad():
            probs = policy.get_distribution(tensors).distribution.probs[0]
        probs = probs.double().numpy()
        if self.deterministic:
            return int(np.argmax(probs))
        # Our own generator, not torch's global one: evaluation reproducible per episode.
        return int(self._rng.choice(len(probs), p=probs / probs.sum()))

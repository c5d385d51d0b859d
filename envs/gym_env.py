"""The benchmark as a gymnasium environment, registered as ``RoomRearrange-v0``.

:class:`RoomRearrangeEnv` is a thin :class:`gymnasium.Env` over
:class:`envs.RearrangeSim` (rules, rewards and metrics stay there), usable
by stable-baselines3 and by torchrl's ``GymEnv``. Importing :mod:`envs`
registers the id; ``gymnasium.make("envs:RoomRearrange-v0")`` imports it
for you.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.config import EnvConfig
from envs.sim.actions import ACTIONS
from envs.sim.core import ObservationField

__all__ = ["GYM_ID", "RoomRearrangeEnv"]

GYM_ID = "RoomRearrange-v0"


class RoomRearrangeEnv(gym.Env):
    """Walkthrough then unshuffle, one gymnasium episode per task.

    Observations are a ``Dict`` of numpy arrays: ``rgb`` (uint8 HxWx3),
    ``depth`` (float32 HxW), ``intrinsics`` (3x3), ``pose`` (5,), ``phase``,
    ``held`` and ``action_success`` (each shape ``(1,)``); with
    ``privileged=True`` a nested ``privileged`` Dict (gymnasium accepts it;
    stable-baselines3 does not take nested Dicts). Actions are
    ``Discrete(len(envs.ACTIONS))``. ``terminated`` follows the unshuffle's
    ``done`` action, ``truncated`` its step budget; the step that ends the
    episode carries RoomR's metrics in ``info["metrics"]``.

    Args:
        render_mode: keyword-only; ``None`` or ``"rgb_array"`` (the agent's view).
        **options: keyword-only; the :class:`envs.config.EnvConfig` options:
            ``split``, ``tasks``, ``width``, ``height``, ``fov_deg``,
            ``max_steps``, ``privileged``, ``renderer``.

    Raises:
        TypeError: for an unknown option (the message lists the valid ones).
        ValueError: for an invalid option value.

    Examples:
        >>> import gymnasium, envs
        >>> env = gymnasium.make("RoomRearrange-v0", split="val", width=64, height=64)
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> env.close()
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, *, render_mode: str | None = None, **options):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, 'rgb_array'")
        self.config = EnvConfig.from_options(options, owner="RoomRearrangeEnv")
        self.render_mode = render_mode
        self.sim = self.config.make_sim()
        self.schedule = self.config.make_schedule()
        self._fields = self.sim.observation_fields()
        self.observation_space = _space(self._fields)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._rgb: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict, dict]:
        """Start the next task of the schedule (or ``options["task"]``).

        Args:
            seed: keyword-only; reseeds the task order (and ``np_random``).
            options: keyword-only; ``{"task": Task}`` runs that task.

        Returns:
            The first observation and an info dict with the task's ``room_type``,
            ``scene_seed`` and ``episode_index``.
        """
        super().reset(seed=seed)
        if seed is not None:
            self.schedule.seed(seed)
        options = dict(options or {})
        task = options.pop("task", None)
        if options:
            raise ValueError(f"unknown reset option(s) {', '.join(options)}; valid: task")
        task = self.schedule.next() if task is None else task
        obs = self.sim.reset(task)
        info = {
            "room_type": task.room_type,
            "scene_seed": task.scene_seed,
            "episode_index": task.episode_index,
        }
        return self._observation(obs), info

    def step(self, action) -> tuple[dict, float, bool, bool, dict]:
        if not self.action_space.contains(action):
            raise ValueError(
                f"action {action!r} is not in Discrete({self.action_space.n}); give an integer "
                f"index into envs.ACTIONS"
            )
        obs, reward, done, info = self.sim.step(int(action))
        truncated = bool(info["truncated"])
        return self._observation(obs), float(reward), done and not truncated, truncated, info

    def render(self) -> np.ndarray | None:
        """The agent's last RGB view when ``render_mode="rgb_array"``."""
        return None if self.render_mode is None else self._rgb

    def close(self) -> None:
        self.sim.close()

    def _observation(self, obs: Mapping) -> dict:
        self._rgb = obs["rgb"]
        return _arrays(obs, self._fields)


def _space(fields: Mapping) -> spaces.Dict:
    """A ``Dict`` space of the simulator's observation fields; scalars become shape ``(1,)``."""
    return spaces.Dict(
        {
            name: _space(field) if isinstance(field, Mapping) else _box(field)
            for name, field in fields.items()
        }
    )


def _box(field: ObservationField) -> spaces.Box:
    return spaces.Box(field.low, field.high, field.adapter_shape, dtype=field.dtype)


def _arrays(obs: Mapping, fields: Mapping) -> dict:
    return {
        name: _arrays(obs[name], field)
        if isinstance(field, Mapping)
        else np.asarray(obs[name], field.dtype).reshape(field.adapter_shape)
        for name, field in fields.items()
    }

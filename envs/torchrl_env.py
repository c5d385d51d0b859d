"""The benchmark as a native torchrl environment.

:class:`RearrangeEnv` is a thin :class:`~torchrl.envs.EnvBase` over
:class:`envs.RearrangeSim`: it turns the simulator's numpy observations into
a tensordict and its flags into torchrl's ``done`` / ``terminated`` /
``truncated``. Every rule, reward and metric stays in the simulator.
Batch it with :class:`~torchrl.envs.SerialEnv` or
:class:`~torchrl.envs.ParallelEnv`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from envs.config import EnvConfig
from envs.metrics import METRIC_NAMES
from envs.sim.actions import ACTIONS
from envs.sim.core import ObservationField

__all__ = ["RearrangeEnv", "checked_action", "episode_done_spec", "observation_tensors"]


class RearrangeEnv(EnvBase):
    """Walkthrough then unshuffle, one torchrl episode per task.

    Observations (docs/design.md): ``rgb`` (uint8 HxWx3), ``depth`` (float32 HxW,
    metres, 0 = no hit), ``intrinsics`` (3x3), ``pose`` (5,), ``phase``,
    ``held`` and ``action_success`` (each shape ``(1,)``); with
    ``privileged=True`` the ground truth under ``("privileged", ...)``. The
    episode's metrics (RoomR's names) sit under ``("info", ...)``: zeros,
    except on the step that ends the episode. An episode ends with
    ``terminated`` after the unshuffle's ``done`` action, or with
    ``truncated`` when the unshuffle's step budget runs out.

    Args:
        device: keyword-only; where the tensordicts live (default CPU).
        **options: keyword-only; the :class:`envs.config.EnvConfig` options:
            ``split``, ``tasks``, ``width``, ``height``, ``fov_deg``,
            ``max_steps``, ``privileged``, ``renderer``.

    Raises:
        TypeError: for an unknown option (the message lists the valid ones).
        ValueError: for an invalid option value.

    Examples:
        >>> env = RearrangeEnv(split="val", width=64, height=64)
        >>> rollout = env.rollout(10)
        >>> rollout["next", "rgb"].shape
        torch.Size([10, 64, 64, 3])
        >>> env.close()
    """

    batch_locked = True

    def __init__(self, *, device: torch.device | str | None = None, **options):
        self.config = EnvConfig.from_options(options, owner="RearrangeEnv")
        super().__init__(device=device, batch_size=torch.Size())
        self.sim = self.config.make_sim()
        self.schedule = self.config.make_schedule()
        self._fields = self.sim.observation_fields()
        self.observation_spec = Composite(
            **_specs(self._fields),
            info=Composite({name: Unbounded((1,)) for name in METRIC_NAMES}),
            shape=(),
        )
        self.action_spec = Categorical(len(ACTIONS), shape=(), dtype=torch.int64)
        self.reward_spec = Unbounded((1,))
        self.full_done_spec = episode_done_spec()
        self._no_metrics = {name: 0.0 for name in METRIC_NAMES}

    @property
    def action_names(self) -> tuple[str, ...]:
        """The names of the action indices (``envs.ACTIONS``)."""
        return ACTIONS

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        task = kwargs.pop("task", None)
        if kwargs:
            raise TypeError(f"unknown reset option(s) {', '.join(kwargs)}; valid: task")
        obs = self.sim.reset(self.schedule.next() if task is None else task)
        out = self._observation(obs, self._no_metrics)
        out.update(self.full_done_spec.zero())
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, reward, done, info = self.sim.step(_action_index(tensordict.get("action")))
        out = self._observation(obs, info.get("metrics", self._no_metrics))
        truncated = bool(info["truncated"])
        out.set("reward", torch.tensor([reward], dtype=torch.float32, device=self.device))
        out.set("done", torch.tensor([done], device=self.device))
        out.set("terminated", torch.tensor([done and not truncated], device=self.device))
        out.set("truncated", torch.tensor([truncated], device=self.device))
        return out

    def _set_seed(self, seed: int | None) -> None:
        self.schedule.seed(0 if seed is None else seed)

    def _observation(self, obs: Mapping, metrics: Mapping[str, float]) -> TensorDict:
        entries = observation_tensors(obs, self._fields)
        entries["info"] = {k: torch.tensor([metrics[k]], dtype=torch.float32) for k in METRIC_NAMES}
        return TensorDict(entries, batch_size=(), device=self.device)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Release the simulator's pybullet client."""
        if "sim" in self.__dict__:
            self.sim.close()
        super().close(raise_if_closed=raise_if_closed)


def episode_done_spec() -> Composite:
    """The ``done``, ``terminated`` and ``truncated`` flags of one episode, ``(1,)`` each."""
    flag = Categorical(2, (1,), dtype=torch.bool)
    return Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=())


def _specs(fields: Mapping) -> dict[str, TensorSpec | Composite]:
    """torchrl specs of the simulator's observation fields; scalars become shape ``(1,)``."""
    return {
        name: Composite(_specs(field), shape=()) if isinstance(field, Mapping) else _spec(field)
        for name, field in fields.items()
    }


def _spec(field: ObservationField) -> TensorSpec:
    shape = field.adapter_shape
    dtype = torch.from_numpy(np.zeros(0, field.dtype)).dtype
    if dtype == torch.bool:
        return Categorical(2, shape, dtype=torch.bool)
    if dtype == torch.int64 and field.low == 0 and field.high < 1024:  # a class, a phase
        return Categorical(int(field.high) + 1, shape, dtype=dtype)
    return Bounded(field.low, field.high, shape, dtype=dtype)


def observation_tensors(obs: Mapping, fields: Mapping) -> dict:
    """The simulator's numpy observation as (nested) tensors shaped like the env's specs.

    Args:
        obs: what :meth:`envs.RearrangeSim.step` returns.
        fields: :meth:`envs.RearrangeSim.observation_fields`.

    Returns:
        A dict of tensors (scalars shaped ``(1,)``), as :class:`RearrangeEnv` observes them;
        agents that drive the numpy simulator feed torchrl policies with it.
    """
    out = {}
    for name, field in fields.items():
        value = obs[name]
        if isinstance(field, Mapping):
            out[name] = observation_tensors(value, field)
        else:
            out[name] = torch.from_numpy(np.asarray(value).reshape(field.adapter_shape))
    return out


def _action_index(action: torch.Tensor | None) -> int:
    """The action as an index into ``envs.ACTIONS``, or a clear error."""
    return checked_action(action, len(ACTIONS), valid="valid indices name envs.ACTIONS")


def checked_action(action: torch.Tensor | None, n: int, *, valid: str) -> int:
    """A discrete action tensor as an index in ``[0, n)``, or an error that says what is valid.

    Args:
        action: the input tensordict's ``"action"`` entry (one integer element).
        n: the number of actions.
        valid: keyword-only; what the indices mean, for the error messages.

    Returns:
        The index.

    Raises:
        KeyError: for no action.
        ValueError: for a float, bool or many-element tensor, or an index out of range.

    Examples:
        >>> checked_action(torch.tensor(3), 4, valid="cells")
        3
    """
    if action is None:
        raise KeyError('the input tensordict has no "action" entry')
    if action.is_floating_point() or action.dtype == torch.bool or action.numel() != 1:
        raise ValueError(
            f"the action must be one integer index in [0, {n}) ({valid}); got a "
            f"{action.dtype} tensor of shape {tuple(action.shape)}"
        )
    index = int(action.reshape(()))
    if not 0 <= index < n:
        raise ValueError(f"action {index} is outside [0, {n}); {valid}")
    return index

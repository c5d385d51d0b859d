"""``algo=ppo``: end-to-end recurrent PPO on the benchmark's 59 RoomR actions.

The RoomR baselines' recipe on torchrl parts: a CNN over 64x64 RGB-D joined with the
pose, phase and held flag (:class:`~baselines.networks.RGBDStateEncoder`) and, with
``env.map=true`` (the paper's "VRR + Map" row), a CNN over the top-down semantic map of
:class:`~mass_rl.transforms.SemanticMapTransform` fed by the shipped segmenter (uint8,
the :data:`~mass_rl.transforms.COMPACT_TOP_DOWN_CLASSES` channels), a GRU core
shared by actor and critic, RoomR's rewards (scaled by ``algo.reward_scale`` for the
update; logged returns stay raw), both phases in one episode, trained by
:func:`~baselines.ppo_core.train_ppo_loop` on train-split tasks of the ``env`` preset.
Every env step is one simulator step charged to the budget.

:class:`PPOAgent` plays a trained checkpoint in ``evaluate.py agent=ppo``: it drives the
numpy simulator and feeds the same observations the torchrl env gives.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs import Compose, InitTracker, RewardScaling, RewardSum, TransformedEnv

from baselines.networks import (
    RGBDStateEncoder,
    SegmenterStateEncoder,
    TopDownMapEncoder,
    actor_critic,
    recurrent_primer,
)
from baselines.ppo_core import PPOModules, PPOSettings, read_policy_checkpoint, train_ppo_loop
from mass_rl.budget import SimStepBudget

__all__ = [
    "NETWORK_OPTIONS",
    "PPOAgent",
    "check_options",
    "load_ppo_policy",
    "make_ppo_env",
    "map_transforms",
    "ppo_modules",
    "train_ppo",
]

#: ``algo`` options of the network and env, beside :class:`PPOSettings`'s.
NETWORK_OPTIONS = {
    "name": "ppo",
    "width": 64,
    "height": 64,
    "hidden": 128,
    "reward_scale": 0.1,
    "val_episodes": 20,
    "segmenter": "checkpoints/segmenter.pt",
    "detection_threshold": 0.7,
    "encoder": "scratch",
}
ENCODERS = ("scratch", "segmenter")
MAP_KEY = ("map", "top_down")
OBSERVATION_KEYS = ("rgb", "depth", "pose", "phase", "held")
MIN_IMAGE_SIZE = 36  # the smallest image the encoder's three convolutions fit


def ppo_modules(
    *,
    width: int,
    height: int,
    hidden: int,
    map_channels: int = 0,
    segmenter_encoder: str | None = None,
) -> PPOModules:
    """The recurrent actor-critic over RGB-D, the agent's state and optionally the map.

    Args:
        width: keyword-only; image width.
        height: keyword-only; image height.
        hidden: keyword-only; the GRU's size.
        map_channels: keyword-only; the top-down map's channels (0: no map).
        segmenter_encoder: keyword-only; a segmenter checkpoint whose frozen encoder
            reads the images (``algo.encoder=segmenter``), or ``None`` for a CNN
            trained from scratch.

    Returns:
        The actor (59 actions) and critic.

    Examples:
        >>> ppo_modules(width=64, height=64, hidden=32).recurrent
        True
    """
    from envs import ACTIONS

    if segmenter_encoder:
        images, image_keys = SegmenterStateEncoder(segmenter_encoder), SegmenterStateEncoder.IN_KEYS
    else:
        images, image_keys = _HeldFlag(RGBDStateEncoder(height, width)), OBSERVATION_KEYS
    # Without a map the image encoder is the whole encoder (the checkpoints' layout).
    encoder = _PolicyEncoder(images, map_channels) if map_channels else images
    in_keys = [*image_keys, *([MAP_KEY] if map_channels else [])]
    module = TensorDictModule(encoder, in_keys=in_keys, out_keys=["embed"])
    return actor_critic(module, embed=encoder.out_features, num_actions=len(ACTIONS), hidden=hidden)


class _HeldFlag(torch.nn.Module):
    """The scratch encoder, given ``held >= 0`` (an object is in hand), not the held class."""

    def __init__(self, encoder: RGBDStateEncoder):
        super().__init__()
        self.encoder = encoder
        self.out_features = encoder.out_features

    def forward(self, rgb, depth, pose, phase, held):
        return self.encoder(rgb, depth, pose, phase, held >= 0)


class _PolicyEncoder(torch.nn.Module):
    """The image-and-state encoder joined with the top-down map's (the last input)."""

    def __init__(self, images: torch.nn.Module, map_channels: int):
        super().__init__()
        self.images = images
        self.map = TopDownMapEncoder(map_channels)
        self.out_features = images.out_features + self.map.out_features

    def forward(self, *inputs):
        return torch.cat([self.images(*inputs[:-1]), self.map(inputs[-1])], dim=-1)


def map_transforms(*, segmenter: str, detection_threshold: float) -> list:
    """The segmenter and compact map Transform of ``env.map=true``, in env order.

    Args:
        segmenter: keyword-only; the segmenter checkpoint.
        detection_threshold: keyword-only; the map's detection threshold.

    Returns:
        ``[SegmentationTransform, SemanticMapTransform]`` writing ``("map", "top_down")``
        as uint8 over :data:`~mass_rl.transforms.COMPACT_TOP_DOWN_CLASSES`.
    """
    from mass_rl.perception import LearnedSegmenter
    from mass_rl.perception.transform import SegmentationTransform
    from mass_rl.search.observation import SEARCH_CELL_SIZE
    from mass_rl.transforms import COMPACT_TOP_DOWN_CLASSES, SemanticMapTransform

    return [
        SegmentationTransform(LearnedSegmenter(checkpoint=segmenter)),
        SemanticMapTransform(
            confidence_key="class_confidence",
            cell_size=SEARCH_CELL_SIZE,
            map_options={"detection_threshold": float(detection_threshold)},
            top_down_dtype="uint8",
            top_down_classes=COMPACT_TOP_DOWN_CLASSES,
        ),
    ]


def make_ppo_env(
    *,
    tasks: tuple,
    width: int,
    height: int,
    max_steps: tuple[int, int],
    hidden: int,
    reward_scale: float,
    map_options: Mapping[str, Any] | None = None,
) -> TransformedEnv:
    """One worker's env: :class:`envs.RearrangeEnv` with the transforms PPO needs.

    Args:
        tasks: keyword-only; the task keys resets draw from.
        width: keyword-only; image width.
        height: keyword-only; image height.
        max_steps: keyword-only; ``(walkthrough, unshuffle)`` step budgets.
        hidden: keyword-only; the GRU size (its primer keeps the hidden state).
        reward_scale: keyword-only; the factor on the rewards PPO learns from.
        map_options: keyword-only; :func:`map_transforms`'s options to add the map
            (``env.map=true``), or ``None``.

    Returns:
        ``RearrangeEnv`` + [the map's transforms,] ``InitTracker``, ``RewardSum``
        (raw returns), ``RewardScaling`` and the GRU primer.
    """
    from envs import RearrangeEnv

    return TransformedEnv(
        RearrangeEnv(tasks=tasks, width=width, height=height, max_steps=max_steps),
        Compose(
            *(map_transforms(**map_options) if map_options else []),
            InitTracker(),
            RewardSum(),
            RewardScaling(loc=0.0, scale=reward_scale),
            recurrent_primer(hidden),
        ),
    )


def train_ppo(
    algo_cfg: Mapping[str, Any],
    out: Path,
    *,
    budget: SimStepBudget,
    env_cfg: Mapping[str, Any],
    validate: Callable[[Path, int], Mapping[str, float]] | None = None,
    logger=None,
    progress: bool = True,
) -> dict[str, Any]:
    """``python train.py algo=ppo``: train until the budget is spent, resumably.

    Args:
        algo_cfg: the ``algo`` config (:data:`NETWORK_OPTIONS` and :class:`PPOSettings`).
        out: the run directory.
        budget: keyword-only; the simulator steps to spend.
        env_cfg: keyword-only; the ``env`` config: its phases' step budgets and task
            subset (``room_types``, ``episode_indices``) of the train split.
        validate: keyword-only; scores ``policy.pt`` on val (see :func:`train_ppo_loop`).
        logger: keyword-only; a ``torchrl.record`` logger or ``None``.
        progress: keyword-only; show a progress bar.

    Returns:
        The metrics (``out/metrics.json``).

    Raises:
        ValueError: for an unknown or invalid option.
    """
    from envs import select_tasks

    network, settings, map_options = check_options(algo_cfg, env_cfg)
    tasks = select_tasks(
        "train",
        room_types=env_cfg.get("room_types"),
        episode_indices=env_cfg.get("episode_indices"),
    )
    max_steps = (int(env_cfg["max_steps_walkthrough"]), int(env_cfg["max_steps_unshuffle"]))
    make_env = functools.partial(
        make_ppo_env,
        tasks=tasks,
        width=network["width"],
        height=network["height"],
        max_steps=max_steps,
        hidden=network["hidden"],
        reward_scale=network["reward_scale"],
        map_options=map_options,
    )
    extra = {"algo": "ppo", **{k: network[k] for k in ("width", "height", "hidden")}}
    extra["map_options"] = map_options
    segmenter = str(network["segmenter"]) if network["encoder"] == "segmenter" else None
    extra["segmenter_encoder"] = segmenter
    torch.manual_seed(settings.seed)  # the initial weights
    modules = _modules(extra)
    return train_ppo_loop(
        make_env=make_env,
        modules=modules,
        settings=settings,
        out=out,
        budget=budget,
        extra_checkpoint=extra,
        validate=validate,
        logger=logger,
        progress=progress,
    )


def check_options(
    algo_cfg: Mapping[str, Any], env_cfg: Mapping[str, Any]
) -> tuple[dict[str, Any], PPOSettings, dict[str, Any] | None]:
    """Every ``algo=ppo`` option checked before any work starts.

    Args:
        algo_cfg: the ``algo`` config.
        env_cfg: the ``env`` config.

    Returns:
        The network options, the loop's settings and the map options (``None``
        without ``env.map``).

    Raises:
        ValueError: naming the bad option and what is valid.

    Examples:
        >>> check_options({"width": 64}, {"map": False})[1].workers
        2
        >>> check_options({"encoder": "resnet"}, {})
        Traceback (most recent call last):
        ...
        ValueError: algo.encoder must be one of scratch, segmenter, got 'resnet'
    """
    network = _network_options(algo_cfg)
    settings = PPOSettings.from_options(algo_cfg, ignore=tuple(NETWORK_OPTIONS))
    return network, settings, _map_options(network) if env_cfg.get("map") else None


def _map_options(network: Mapping[str, Any]) -> dict[str, Any]:
    if not Path(network["segmenter"]).is_file():
        raise ValueError(f"algo.segmenter: no segmenter checkpoint at {network['segmenter']}")
    return {
        "segmenter": str(network["segmenter"]),
        "detection_threshold": network["detection_threshold"],
    }


def _modules(extra: Mapping[str, Any]) -> PPOModules:
    """The modules a checkpoint's ``extra`` describes (older checkpoints have no map)."""
    from mass_rl.transforms import COMPACT_TOP_DOWN_CLASSES

    channels = len(COMPACT_TOP_DOWN_CLASSES) if extra.get("map_options") else 0
    return ppo_modules(
        width=extra["width"],
        height=extra["height"],
        hidden=extra["hidden"],
        map_channels=channels,
        segmenter_encoder=extra.get("segmenter_encoder"),
    )


def _network_options(algo_cfg: Mapping[str, Any]) -> dict[str, Any]:
    options = {**NETWORK_OPTIONS, **{k: algo_cfg[k] for k in NETWORK_OPTIONS if k in algo_cfg}}
    for key, least in (("width", MIN_IMAGE_SIZE), ("height", MIN_IMAGE_SIZE), ("hidden", 1)):
        if int(options[key]) < least:
            raise ValueError(f"algo.{key} must be >= {least}, got {options[key]}")
    if options["encoder"] not in ENCODERS:
        valid = ", ".join(ENCODERS)
        raise ValueError(f"algo.encoder must be one of {valid}, got {options['encoder']!r}")
    if options["encoder"] == "segmenter" and not Path(options["segmenter"]).is_file():
        raise ValueError(f"algo.segmenter: no segmenter checkpoint at {options['segmenter']}")
    if float(options["reward_scale"]) <= 0:
        raise ValueError(f"algo.reward_scale must be > 0, got {options['reward_scale']}")
    return options


@functools.lru_cache(maxsize=4)
def load_ppo_policy(path: Path) -> tuple[PPOModules, dict[str, Any]]:
    """The actor-critic of an ``algo=ppo`` checkpoint and its options (cached: one load per run).

    Raises:
        ValueError: for a checkpoint of another algorithm (or not a PPO checkpoint).
    """
    data = read_policy_checkpoint(path)
    extra = data["extra"]
    if extra.get("algo") != "ppo":
        raise ValueError(f"{path} is an algo={extra.get('algo')} checkpoint, not algo=ppo")
    modules = _modules(extra)
    modules.parameters_module().load_state_dict(data["model"])
    return modules, extra


class PPOAgent:
    """A trained ``algo=ppo`` policy playing the numpy simulator (``evaluate.py agent=ppo``).

    Args:
        checkpoint: keyword-only; ``policy.pt`` (or ``last.pt``) of a ``train.py algo=ppo`` run.
        sim: keyword-only; the simulator it plays (its observation fields).
        deterministic: keyword-only; take the most likely action instead of sampling.
        seed: keyword-only; the sampling seed of the episode.

    Raises:
        ValueError: for a checkpoint of another algorithm, or one trained at another image size.

    Examples:
        >>> agent = PPOAgent(checkpoint="outputs/train/ppo/policy.pt", sim=sim)  # doctest: +SKIP
        >>> agent.reset(obs); agent.act(obs)  # doctest: +SKIP
        1
    """

    def __init__(
        self, *, checkpoint: Path | str, sim: Any, deterministic: bool = False, seed: int = 0
    ):
        self.modules, extra = load_ppo_policy(Path(checkpoint))
        self._fields = sim.observation_fields()
        size = self._fields["rgb"].shape[:2]
        if tuple(size) != (extra["height"], extra["width"]):
            raise ValueError(
                f"{checkpoint} was trained on {extra['width']}x{extra['height']} images but the "
                f"simulator renders {size[1]}x{size[0]}: set env.width={extra['width']} "
                f"env.height={extra['height']}"
            )
        self.hidden = int(extra["hidden"])
        # The map is kept as in training: the same transforms, fed the same frames.
        options = extra.get("map_options")
        self._map = Compose(*map_transforms(**options)) if options else None
        self.deterministic = bool(deterministic)
        self._generator = torch.Generator().manual_seed(int(seed))
        self._state: TensorDict | None = None

    def reset(self, obs: Mapping) -> None:
        """Start an episode: a fresh recurrent state."""
        self._state = None

    @torch.no_grad()
    def act(self, obs: Mapping) -> int:
        """The action index for the simulator's observation ``obs``."""
        from envs.torchrl_env import observation_tensors

        td = TensorDict(observation_tensors(obs, self._fields), batch_size=())
        if self._map is not None:  # a Transform's own hooks: reset at the episode's first frame
            td = self._map._reset(None, td) if self._state is None else self._map._call(td)
        td["is_init"] = torch.tensor([self._state is None])
        td["recurrent_state"] = torch.zeros(1, self.hidden) if self._state is None else self._state
        out = self.modules.actor.get_dist_params(td)  # logits; the agent samples with its seed
        self._state = out["next", "recurrent_state"]
        logits = out["logits"]
        if self.deterministic:
            return int(logits.argmax())
        return int(torch.multinomial(torch.softmax(logits, -1), 1, generator=self._generator))

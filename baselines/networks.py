"""Actor-critic networks of the PPO baselines, as torchrl modules.

One builder, :func:`actor_critic`, turns an encoder (a ``TensorDictModule`` writing
``"embed"``) into an actor and a critic over a shared core: a torchrl
:class:`~torchrl.modules.GRUModule` (the RoomR baselines are recurrent) or an MLP (for a
semi-MDP whose map is its memory). The encoders read the benchmark's observations.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torch.distributions import Categorical
from torchrl.envs import TensorDictPrimer
from torchrl.modules import GRUModule, MaskedCategorical, ProbabilisticActor

from baselines.ppo_core import PPOModules

__all__ = [
    "RGBDStateEncoder",
    "SegmenterStateEncoder",
    "TopDownMapEncoder",
    "VectorEncoder",
    "actor_critic",
    "pooled_cnn",
    "recurrent_primer",
]

EMBED_KEY = "embed"
FEATURES_KEY = "features"


class VectorEncoder(nn.Module):
    """A two-layer tanh MLP over a flat observation (the CartPole sanity check)."""

    def __init__(self, in_features: int, out_features: int = 64):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(in_features, out_features),
            nn.Tanh(),
            nn.Linear(out_features, out_features),
            nn.Tanh(),
        )
        self.out_features = out_features

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.net(observation.float())


class RGBDStateEncoder(nn.Module):
    """A Nature-DQN CNN over RGB-D, joined with the pose, phase and held flag.

    Args:
        height: image height in pixels.
        width: image width.
        max_depth: depth in metres mapped to 1.
        out_features: the embedding size.

    Examples:
        >>> encoder = RGBDStateEncoder(64, 64)
        >>> rgb, depth = torch.zeros(2, 64, 64, 3, dtype=torch.uint8), torch.ones(2, 64, 64)
        >>> flag = torch.zeros(2, 1)
        >>> encoder(rgb, depth, torch.zeros(2, 5), flag, flag).shape
        torch.Size([2, 256])
    """

    STATE_FEATURES = 7  # pose (5), phase, held

    def __init__(self, height: int, width: int, *, max_depth: float = 5.0, out_features: int = 256):
        super().__init__()
        self.max_depth = float(max_depth)
        self.cnn = nn.Sequential(
            nn.Conv2d(4, 32, 8, stride=4),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            flat = self.cnn(torch.zeros(1, 4, height, width)).shape[-1]
        self.head = nn.Sequential(nn.Linear(flat + self.STATE_FEATURES, out_features), nn.ReLU())
        self.out_features = out_features

    def forward(self, rgb, depth, pose, phase, held) -> torch.Tensor:
        batch = rgb.shape[:-3]
        image = torch.cat(
            [rgb.float() / 255.0, (depth.float() / self.max_depth).clamp(0, 1).unsqueeze(-1)],
            dim=-1,
        )
        image = image.reshape(-1, *image.shape[-3:]).permute(0, 3, 1, 2)
        state = torch.cat([pose.float(), phase.float(), held.float()], dim=-1).reshape(
            -1, self.STATE_FEATURES
        )
        features = torch.cat([self.cnn(image), state], dim=-1)
        return self.head(features).reshape(*batch, -1)


class SegmenterStateEncoder(nn.Module):
    """The shipped segmenter's encoder, frozen, over RGB-D and pixel heights, joined with the state.

    ``algo.encoder=segmenter``: PPO starts from the perception the MaSS side paid for.
    The segmenter's stem, down-sampling blocks and context (its decoder and head are
    left out) give a feature map at 1/16 of the image, average-pooled to 4 x 4 and
    read by one trainable layer. The frozen part stays in eval mode (its batch norms
    keep their statistics) and gets no gradient.

    Args:
        checkpoint: a ``train.py algo=segmentation`` checkpoint.
        out_features: keyword-only; the embedding size.
    """

    IN_KEYS = ("rgb", "depth", "intrinsics", "pose", "phase", "held")

    def __init__(self, checkpoint: str, *, out_features: int = 256):
        super().__init__()
        from mass_rl.perception.learned import load_checkpoint

        net, _ = load_checkpoint(checkpoint)
        self.backbone = nn.ModuleDict({"stem": net.stem, "down": net.down, "context": net.context})
        self.backbone.requires_grad_(False)
        self.prepare = net.prepare
        flat = net.widths[-1] * 16
        self.head = nn.Sequential(
            nn.Linear(flat + RGBDStateEncoder.STATE_FEATURES, out_features), nn.ReLU()
        )
        self.out_features = out_features

    def train(self, mode: bool = True) -> SegmenterStateEncoder:
        super().train(mode)
        self.backbone.eval()
        return self

    def forward(self, rgb, depth, intrinsics, pose, phase, held) -> torch.Tensor:
        from mass_rl.perception.model import pixel_heights

        batch = rgb.shape[:-3]
        flat_depth = depth.reshape(-1, *depth.shape[-2:])
        flat_pose = pose.reshape(-1, 5)
        with torch.no_grad():
            heights = pixel_heights(flat_depth, intrinsics.reshape(-1, 3, 3), flat_pose)
            x = self.prepare(rgb.reshape(-1, *rgb.shape[-3:]), flat_depth, heights)
            x = self.backbone["stem"](x)
            for block in self.backbone["down"]:
                x = block(x)
            x = nn.functional.adaptive_avg_pool2d(self.backbone["context"](x), 4).flatten(1)
        held_flag = (held >= 0).float().reshape(-1, 1)  # an object in hand, as the scratch CNN's
        state = torch.cat([flat_pose.float(), phase.float().reshape(-1, 1), held_flag], -1)
        return self.head(torch.cat([x, state], -1)).reshape(*batch, -1)


class TopDownMapEncoder(nn.Module):
    """A small strided CNN over a top-down map ``C x X x Y`` (uint8 maps are scaled to 0..1).

    Args:
        channels: the map's channels.
        out_features: the embedding size.
    """

    def __init__(self, channels: int, *, out_features: int = 128):
        super().__init__()
        self.net = pooled_cnn(channels, out_features)
        self.out_features = out_features

    def forward(self, top_down: torch.Tensor) -> torch.Tensor:
        batch = top_down.shape[:-3]
        scale = 255.0 if top_down.dtype == torch.uint8 else 1.0
        flat = top_down.reshape(-1, *top_down.shape[-3:]).float() / scale
        return self.net(flat).reshape(*batch, -1)


def pooled_cnn(channels: int, out_features: int) -> nn.Sequential:
    """Three stride-2 3x3 convolutions, average-pooled to a 4 x 4 grid, and one layer.

    The fixed grid makes one network fit any input from 16 to 1024 pixels a side: the
    top-down maps here and SB3's images (:class:`baselines.sb3_ppo.RoomFeatures`).

    Examples:
        >>> pooled_cnn(4, 32)(torch.zeros(2, 4, 48, 64)).shape
        torch.Size([2, 32])
    """
    return nn.Sequential(
        nn.Conv2d(channels, 32, 3, stride=2, padding=1),
        nn.ReLU(),
        nn.Conv2d(32, 64, 3, stride=2, padding=1),
        nn.ReLU(),
        nn.Conv2d(64, 64, 3, stride=2, padding=1),
        nn.ReLU(),
        nn.AdaptiveAvgPool2d(4),
        nn.Flatten(),
        nn.Linear(64 * 16, out_features),
        nn.ReLU(),
    )


def recurrent_primer(hidden: int) -> TensorDictPrimer:
    """The env-side primer of :func:`actor_critic`'s GRU (``recurrent_state``), for the workers."""
    return _gru(1, hidden).make_tensordict_primer()


def _gru(embed: int, hidden: int) -> GRUModule:
    return GRUModule(input_size=embed, hidden_size=hidden, in_key=EMBED_KEY, out_key=FEATURES_KEY)


def actor_critic(
    encoder: TensorDictModule,
    *,
    embed: int,
    num_actions: int,
    hidden: int = 128,
    recurrent: bool = True,
    mask_key: str | None = None,
) -> PPOModules:
    """An actor and a critic over one encoder and one core, shared by both.

    Args:
        encoder: writes ``"embed"`` (``embed`` features) from the observation.
        embed: keyword-only; the encoder's output size.
        num_actions: keyword-only; the discrete actions.
        hidden: keyword-only; the core's size.
        recurrent: keyword-only; a GRU core (its env needs :func:`recurrent_primer`)
            rather than an MLP.
        mask_key: keyword-only; a boolean action-mask entry: the actor samples
            from a ``MaskedCategorical`` over the allowed actions only.

    Returns:
        The :class:`~baselines.ppo_core.PPOModules`.

    Examples:
        >>> net = VectorEncoder(4)
        >>> encoder = TensorDictModule(net, in_keys=["observation"], out_keys=["embed"])
        >>> modules = actor_critic(encoder, embed=64, num_actions=2, recurrent=False)
        >>> from tensordict import TensorDict
        >>> td = modules.actor(TensorDict({"observation": torch.zeros(3, 4)}, [3]))
        >>> td["action"].shape
        torch.Size([3])
    """
    if recurrent:
        core = _gru(embed, hidden)
    else:
        core = TensorDictModule(
            nn.Sequential(nn.Linear(embed, hidden), nn.ReLU()),
            in_keys=[EMBED_KEY],
            out_keys=[FEATURES_KEY],
        )
    body = TensorDictSequential(encoder, core)
    logits = TensorDictModule(
        nn.Linear(hidden, num_actions), in_keys=[FEATURES_KEY], out_keys=["logits"]
    )
    value = TensorDictModule(nn.Linear(hidden, 1), in_keys=[FEATURES_KEY], out_keys=["state_value"])
    if mask_key is None:
        dist_keys: Sequence[str] | dict = ["logits"]
        dist_class = Categorical
    else:
        dist_keys, dist_class = {"logits": "logits", "mask": mask_key}, MaskedCategorical
    actor = ProbabilisticActor(
        TensorDictSequential(body, logits),
        in_keys=dist_keys,
        distribution_class=dist_class,
        return_log_prob=True,
    )
    return PPOModules(actor=actor, critic=TensorDictSequential(body, value), recurrent=recurrent)

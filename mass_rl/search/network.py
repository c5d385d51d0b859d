"""The learned semantic search (paper, Section 3, Eq. 2): a CNN from the map to a goal per cell.

:class:`SemanticSearchPolicy` maps a :func:`~mass_rl.search.search_observation`
``(B, C + 5, X, Y)`` to one logit per top-down cell ``(B, X, Y)``; goals
are drawn from the softmax over the reachable cells. :func:`masked_log_probs`
is that masking, shared by the imitation loss and the agents, and
:func:`save_search_checkpoint` / :func:`load_search_checkpoint` store it
with what loading must check.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from envs.classes import CLASSES
from mass_rl.perception.learned import CheckpointError, read_checkpoint
from mass_rl.search.observation import SEARCH_PLANES

__all__ = [
    "SEARCH_FORMAT",
    "SemanticSearchPolicy",
    "load_search_checkpoint",
    "masked_log_probs",
    "save_search_checkpoint",
]

SEARCH_FORMAT = "mass-rl-search-v1"


class SemanticSearchPolicy(nn.Module):
    """A fully convolutional net: per map cell, the logit of going there next.

    ``layers`` 3x3 convolutions of ``hidden`` channels, each followed by
    group normalisation and ReLU, then a 3x3 convolution to one channel
    (paper: 5 layers of 64). ``dilations`` widen the receptive field
    without more weights: with (1, 2, 4, 8) a cell's logit sees 6.5 m of map
    around it, with all ones (the paper's plain CNN) 2.75 m.

    Args:
        in_channels: keyword-only; the observation's channels (default: the
            classes of ``envs.CLASSES`` and the 5 search planes).
        hidden: keyword-only; channels of the hidden layers.
        dilations: keyword-only; one dilation per hidden layer; its length is
            the hidden layers (the output layer makes ``len + 1`` layers).

    Raises:
        ValueError: for non-positive sizes or dilations.

    Examples:
        >>> net = SemanticSearchPolicy()
        >>> net(torch.zeros(2, net.in_channels, 64, 64)).shape
        torch.Size([2, 64, 64])
    """

    def __init__(
        self,
        *,
        in_channels: int = len(CLASSES) + len(SEARCH_PLANES),
        hidden: int = 64,
        dilations: Sequence[int] = (1, 2, 4, 8),
    ):
        super().__init__()
        dilations = tuple(int(d) for d in dilations)
        if min(in_channels, hidden) < 1 or not dilations or min(dilations) < 1:
            raise ValueError(
                "in_channels and hidden must be >= 1 and dilations a non-empty list of ints"
                f" >= 1; got {in_channels}, {hidden}, {dilations}"
            )
        if hidden % 8:
            raise ValueError(
                f"hidden must be a multiple of 8 (8 normalisation groups), got {hidden}"
            )
        self.in_channels, self.hidden, self.dilations = int(in_channels), int(hidden), dilations
        layers: list[nn.Module] = []
        channels = self.in_channels
        for dilation in dilations:
            layers += [
                nn.Conv2d(channels, hidden, 3, padding=dilation, dilation=dilation),
                nn.GroupNorm(8, hidden),
                nn.ReLU(),
            ]
            channels = hidden
        layers.append(nn.Conv2d(hidden, 1, 3, padding=1))
        self.body = nn.Sequential(*layers)

    @property
    def architecture(self) -> dict[str, Any]:
        """The options that rebuild this net (stored in checkpoints)."""
        return {"in_channels": self.in_channels, "hidden": self.hidden, "dilations": self.dilations}

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        """Logits ``(..., X, Y)`` for observations ``(..., C + 5, X, Y)``."""
        batch = observation.shape[:-3]
        flat = observation.reshape(-1, *observation.shape[-3:])
        if flat.shape[1] != self.in_channels:
            raise ValueError(
                f"the observation has {flat.shape[1]} channels, this net takes {self.in_channels}"
            )
        return self.body(flat).reshape(*batch, *observation.shape[-2:])


def masked_log_probs(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Log-softmax over each map's allowed cells; ``-inf`` elsewhere.

    Args:
        logits: ``(..., X, Y)``.
        mask: bool, same shape: the cells a goal may be (at least one per map).

    Returns:
        ``(..., X, Y)`` log-probabilities.
    """
    flat = logits.flatten(-2).masked_fill(~mask.flatten(-2), float("-inf"))
    return torch.log_softmax(flat, dim=-1).reshape(logits.shape)


def save_search_checkpoint(path: Path | str, net: SemanticSearchPolicy, **extra: Any) -> None:
    """Save ``net`` with its format, class table and architecture.

    Args:
        path: the file to write.
        net: the policy.
        **extra: keyword-only; more plain-data fields (config, metrics, sim steps).
    """
    torch.save(
        {
            "format": SEARCH_FORMAT,
            "classes": list(CLASSES),
            **net.architecture,
            "state_dict": net.state_dict(),
            **extra,
        },
        path,
    )


def load_search_checkpoint(path: Path | str) -> tuple[SemanticSearchPolicy, dict[str, Any]]:
    """Load a checkpoint of :func:`save_search_checkpoint` (``weights_only=True``).

    Returns:
        The policy in eval mode and the checkpoint's other fields.

    Raises:
        FileNotFoundError: when ``path`` does not exist.
        CheckpointError: for an unreadable file, another format, another class
            table, or weights that do not fit the stored architecture.
    """
    data = read_checkpoint(Path(path), checkpoint_format=SEARCH_FORMAT, what="search")
    if data.get("classes") != list(CLASSES):
        raise CheckpointError(
            f"{path} was trained for another class table; retrain with train.py algo=bc"
        )
    try:
        net = SemanticSearchPolicy(
            in_channels=data["in_channels"], hidden=data["hidden"], dilations=data["dilations"]
        )
        net.load_state_dict(data["state_dict"])
    except (KeyError, RuntimeError, ValueError) as error:
        raise CheckpointError(f"{path} holds no valid search policy: {error}") from error
    extra = {k: v for k, v in data.items() if k not in ("state_dict", "format")}
    return net.eval(), extra

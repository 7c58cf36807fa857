"""Ensembles of small fully-convolutional costmap networks: E members in one batched forward.

Both kinds keep every parameter per member (outputs partitioned by member, grouped convolutions),
so members trained on different draws of the data stay independent and can disagree where the
data did not constrain them; that disagreement is what CVaR reads. (The authors share all but
the first block between members, which ties the members together.)

- ``linear``: cost_e = w_e . f + b_e per cell (E independent 1 x 1 convolutions).
- ``resnet``: per member a 3 x 3 stem (C -> H), one residual block (3 x 3, BatchNorm, tanh,
  dropout, 3 x 3, BatchNorm, plus the identity, tanh) and a 1 x 1 head (H -> 1). Padding keeps
  the map's size; the receptive field is 7 x 7 cells (3.5 m at 0.5 m/cell). H = 8 by default:
  the size that keeps a 16-member forward on one 160 x 160 map within the speed target.
- ``*_sigmoid``: the same with a sigmoid on the output, so costs lie in (0, 1).

``forward(features [B, C, nx, ny]) -> [B, E, nx, ny]`` runs all members; ``member(features, e)
-> [B, nx, ny]`` runs one member with its own slice of the weights (16x cheaper), which is what
training uses (Algorithm 2 draws one member per sample). Both give the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

Kind = Literal["linear", "linear_sigmoid", "resnet", "resnet_sigmoid"]
KINDS: tuple[str, ...] = ("linear", "linear_sigmoid", "resnet", "resnet_sigmoid")


@dataclass(frozen=True)
class CostmapNetConfig:
    """Which function approximator, and its size."""

    kind: Kind = "resnet"
    """One of ``KINDS``."""
    members: int = 16
    """E, ensemble members."""
    hidden: int = 8
    """H, channels per member of the resnet."""
    dropout: float = 0.2
    """Dropout probability inside the residual block (training only)."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown costmap model {self.kind!r}; valid: {', '.join(KINDS)}")
        if self.members < 1 or self.hidden < 1:
            raise ValueError(
                f"members and hidden must be >= 1, got {self.members} and {self.hidden}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def sigmoid(self) -> bool:
        return self.kind.endswith("_sigmoid")


class LinearEnsemble(nn.Module):
    """E linear costmaps: weight [E, C], bias [E]."""

    def __init__(self, in_channels: int, members: int, sigmoid: bool) -> None:
        super().__init__()
        self.num_members = members
        self.sigmoid = sigmoid
        bound = 1.0 / in_channels**0.5  # the default init of a 1 x 1 convolution
        self.weight = nn.Parameter(torch.empty(members, in_channels).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members).uniform_(-bound, bound))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """features [B, C, nx, ny] -> costmaps [B, E, nx, ny]."""
        out = torch.einsum("ec,bcxy->bexy", self.weight, features) + self.bias[:, None, None]
        return torch.sigmoid(out) if self.sigmoid else out

    def member(self, features: torch.Tensor, e: int) -> torch.Tensor:
        """features [B, C, nx, ny] -> member e's costmap [B, nx, ny]."""
        out = torch.einsum("c,bcxy->bxy", self.weight[e], features) + self.bias[e]
        return torch.sigmoid(out) if self.sigmoid else out


class ResNetEnsemble(nn.Module):
    """E small residual FCNs, each with its own weights (see the module docstring)."""

    def __init__(
        self, in_channels: int, members: int, hidden: int, dropout: float, sigmoid: bool
    ) -> None:
        super().__init__()
        self.num_members, self.hidden, self.sigmoid, self.dropout = (
            members,
            hidden,
            sigmoid,
            dropout,
        )
        width = members * hidden
        self.stem = nn.Conv2d(in_channels, width, 3, padding=1)
        self.conv1 = nn.Conv2d(width, width, 3, padding=1, groups=members)
        self.norm1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, padding=1, groups=members)
        self.norm2 = nn.BatchNorm2d(width)
        self.head = nn.Conv2d(width, members, 1, groups=members)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """features [B, C, nx, ny] -> costmaps [B, E, nx, ny]."""
        h = torch.tanh(self.stem(features))  # [B, E*H, nx, ny], member e in channels e*H ...
        r = torch.tanh(self.norm1(self.conv1(h)))
        r = F.dropout(r, self.dropout, self.training)
        h = torch.tanh(h + self.norm2(self.conv2(r)))
        out = self.head(h)
        return torch.sigmoid(out) if self.sigmoid else out

    def member(self, features: torch.Tensor, e: int) -> torch.Tensor:
        """features [B, C, nx, ny] -> member e's costmap [B, nx, ny], with its weights only."""
        rows = slice(e * self.hidden, (e + 1) * self.hidden)
        h = torch.tanh(_conv_rows(self.stem, features, rows))
        r = torch.tanh(self._norm(self.norm1, _conv_rows(self.conv1, h, rows), rows))
        r = F.dropout(r, self.dropout, self.training)
        h = torch.tanh(h + self._norm(self.norm2, _conv_rows(self.conv2, r, rows), rows))
        out = _conv_rows(self.head, h, slice(e, e + 1))[:, 0]
        return torch.sigmoid(out) if self.sigmoid else out

    def _norm(self, norm: nn.BatchNorm2d, x: torch.Tensor, rows: slice) -> torch.Tensor:
        """BatchNorm of one member's channels; running statistics update in place (views)."""
        assert norm.running_mean is not None and norm.running_var is not None
        return F.batch_norm(
            x,
            norm.running_mean[rows],
            norm.running_var[rows],
            norm.weight[rows],
            norm.bias[rows],
            self.training,
            norm.momentum or 0.1,
            norm.eps,
        )


def _conv_rows(conv: nn.Conv2d, x: torch.Tensor, rows: slice) -> torch.Tensor:
    """The output channels ``rows`` of a convolution, computed from their own weights only."""
    assert conv.bias is not None
    padding = conv.kernel_size[0] // 2
    return F.conv2d(x, conv.weight[rows], conv.bias[rows], padding=padding)


CostmapEnsemble = LinearEnsemble | ResNetEnsemble
"""Any of the ensembles: ``forward`` -> [B, E, nx, ny], ``member(features, e)`` -> [B, nx, ny]."""


def build_costmap_net(config: CostmapNetConfig, in_channels: int) -> CostmapEnsemble:
    """The ensemble a config names, for maps of ``in_channels`` feature layers."""
    if in_channels < 1:
        raise ValueError(f"in_channels must be >= 1, got {in_channels}")
    if config.kind.startswith("linear"):
        return LinearEnsemble(in_channels, config.members, config.sigmoid)
    return ResNetEnsemble(
        in_channels, config.members, config.hidden, config.dropout, config.sigmoid
    )

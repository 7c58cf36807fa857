"""A trained ensemble's forward pass for driving: the same costmaps, faster on a CPU.

``InferenceEnsemble(net)(features [B, C, nx, ny]) -> [B, E, nx, ny]`` equals
``net.eval()(features)`` (every member's anchored costmap) to float32 rounding (tested), for the
resnet kinds in the independent layout, their randomized and novelty priors included. It folds
the trained weights once (again if they change in place) and changes three things, none of them
the function computed:

- channels-last tensors ([B, nx, ny, C] in memory): oneDNN's convolutions run 3-4x faster on
  them than on [B, C, nx, ny] (measured on this project's 2-core Xeon: a 12 -> 128 3 x 3 stem on
  160 x 160 cells 19.7 -> 5.4 ms, the 16-group 3 x 3 block 25.2 -> 7.8 ms, one thread);
- each BatchNorm (eval mode: a per-channel affine map) folded into the convolution before it,
  w' = w gamma / sqrt(var + eps), b' = (b - mean) gamma / sqrt(var + eps) + beta;
- the grouped 1 x 1 head as one matrix product with a block-diagonal weight [E*H, E] (torch's
  grouped 1 x 1 path is a slow per-group loop; the zero blocks add exact zeros), and the
  activations in place;
- maps larger than ``tile_cells`` a side run tile by tile, each tile with a halo of the
  network's receptive radius (3 cells) so its centre is the same function of the same cells,
  and only the centre kept: a tile's [E*H, nx, ny] activations (3.3 MB at 80 x 80) stay in a
  core's cache, a whole 160 x 160 map's (13 MB) do not. The novelty prior (its own
  window of cells, not the network's) is added once over the whole map, not per tile, and the
  median anchor is taken over the whole map after the tiles are put together (its medians by a
  compiled selection, ``riskmap.costmaps.select``: the values ``Tensor.median`` returns).

The other layouts and the linear kinds (already cheap) run the network itself.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from riskmap.costmaps.networks import CostmapEnsemble, ResNetEnsemble
from riskmap.costmaps.select import can_select, lower_medians
from riskmap.costmaps.unknown_prior import with_unknown_cost


class _FoldedResNet:
    """The eval-mode function of a ``ResNetEnsemble``'s trainable part, with BatchNorm folded."""

    def __init__(self, net: ResNetEnsemble) -> None:
        members, hidden = net.num_members, net.hidden
        self.groups = members
        cl = torch.channels_last
        self.stem_w = net.stem.weight.detach().contiguous(memory_format=cl)
        self.stem_b = _bias(net.stem)
        self.w1, self.b1 = _fold(net.conv1, net.norm1)
        self.w2, self.b2 = _fold(net.conv2, net.norm2)
        head = net.head.weight.detach()  # [E, H, 1, 1], member e reads channels e*H ... e*H+H-1
        dense = head.new_zeros((members * hidden, members))  # [E*H, E], block-diagonal
        for e in range(members):
            dense[e * hidden : (e + 1) * hidden, e] = head[e, :, 0, 0]
        self.head_w = dense
        self.head_b = _bias(net.head)

    def logits(self, features: torch.Tensor) -> torch.Tensor:
        """Channels-last features [B, C, nx, ny] -> pre-activation costs [B, E, nx, ny]."""
        h = F.conv2d(features, self.stem_w, self.stem_b, padding=1).tanh_()  # [B, E*H, nx, ny]
        r = F.conv2d(h, self.w1, self.b1, padding=1, groups=self.groups).tanh_()
        r = F.conv2d(r, self.w2, self.b2, padding=1, groups=self.groups)
        h = r.add_(h).tanh_()
        B, channels, nx, ny = h.shape
        cells = h.permute(0, 2, 3, 1).reshape(B * nx * ny, channels)  # a view: channels-last
        out = torch.addmm(self.head_b, cells, self.head_w)  # [B*nx*ny, E]
        return out.reshape(B, nx, ny, self.groups).permute(0, 3, 1, 2)  # [B, E, nx, ny]


def _bias(conv: nn.Conv2d) -> torch.Tensor:
    if conv.bias is None:
        raise ValueError("the costmap network's convolutions must have a bias")
    return conv.bias.detach()


def _fold(conv: nn.Conv2d, norm: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """(weight, bias) of conv followed by norm in eval mode, as one convolution."""
    if norm.running_mean is None or norm.running_var is None:
        raise ValueError("BatchNorm without running statistics cannot be folded")
    scale = norm.weight.detach() / torch.sqrt(norm.running_var + norm.eps)  # [channels]
    weight = conv.weight.detach() * scale[:, None, None, None]
    bias = (_bias(conv) - norm.running_mean) * scale + norm.bias.detach()
    return weight.contiguous(memory_format=torch.channels_last), bias


TILE_CELLS = 80
"""Default tile side [cells] (see the module docstring)."""


class InferenceEnsemble:
    """The eval-mode forward of a trained ensemble (see the module docstring).

    The folded weights are rebuilt when any of the network's parameters or buffers changed in
    place since (torch's version counters), so a network trained further stays in step.
    """

    def __init__(self, net: CostmapEnsemble, tile_cells: int = TILE_CELLS) -> None:
        if isinstance(tile_cells, bool) or not isinstance(tile_cells, int) or tile_cells < 1:
            raise ValueError(f"tile_cells must be an integer >= 1 [cells], got {tile_cells!r}")
        self.net = net.eval()
        self.tile_cells = tile_cells
        self._versions: list[int] = []
        self._trainable: _FoldedResNet | None = None
        self._prior: _FoldedResNet | None = None
        self._fold()

    def _state_versions(self) -> list[int]:
        tensors = [*self.net.parameters(), *self.net.buffers()]
        return [t._version for t in tensors]

    def _fold(self) -> None:
        net = self.net
        prior = net.prior
        self._trainable, self._prior = None, None
        if isinstance(net, ResNetEnsemble) and (prior is None or isinstance(prior, ResNetEnsemble)):
            self._trainable = _FoldedResNet(net)
            self._prior = None if prior is None else _FoldedResNet(prior)
        self._versions = self._state_versions()

    @property
    def folded(self) -> bool:
        """Whether the fast path runs (else the network itself)."""
        return self._trainable is not None

    @torch.inference_mode()
    def __call__(self, features: torch.Tensor) -> torch.Tensor:
        """Standardized features [B, C, nx, ny] -> every member's anchored costmap
        [B, E, nx, ny] (channels-last in memory on the fast path)."""
        net = self.net.eval()
        if self._state_versions() != self._versions:
            self._fold()
        if self._trainable is None:
            return net(features)
        x = features.contiguous(memory_format=torch.channels_last)
        B, _, nx, ny = x.shape
        tile, halo = self.tile_cells, int(net.receptive_radius)
        if nx <= tile and ny <= tile:
            return self._anchored(self._with_novelty(self._raw(x), x))
        raw = torch.empty(
            (B, net.num_members, nx, ny), dtype=x.dtype, memory_format=torch.channels_last
        )
        for i0 in range(0, nx, tile):
            for j0 in range(0, ny, tile):
                i1, j1 = min(i0 + tile, nx), min(j0 + tile, ny)
                a0, b0 = max(i0 - halo, 0), max(j0 - halo, 0)
                part = x[:, :, a0 : min(i1 + halo, nx), b0 : min(j1 + halo, ny)]
                done = self._raw(part.contiguous(memory_format=torch.channels_last))
                raw[:, :, i0:i1, j0:j1] = done[:, :, i0 - a0 : i1 - a0, j0 - b0 : j1 - b0]
        return self._anchored(self._with_novelty(raw, x))

    def _anchored(self, members: torch.Tensor) -> torch.Tensor:
        """``net.anchored(members)`` [B, E, nx, ny]: the median anchor's medians by the compiled
        selection (``select.lower_medians``, the same values), the other anchors the network's."""
        if self.net.anchor != "median" or not can_select(members):
            return self.net.anchored(members)
        return members - lower_medians(members).to(members.dtype)[:, :, None, None]

    def _raw(self, x: torch.Tensor) -> torch.Tensor:
        """Channels-last features [B, C, nx, ny] -> unanchored member costmaps [B, E, nx, ny]
        before the novelty prior (``_with_novelty``, once per map, not per tile)."""
        assert self._trainable is not None
        net = self.net
        out = self._trainable.logits(x)
        if self._prior is not None:
            out = out + net.prior_scale * self._prior.logits(x)
        return torch.sigmoid(out) if net.sigmoid else out

    def _with_novelty(self, raw: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """raw [B, E, nx, ny] plus the novelty prior's offsets of features x [B, C, nx, ny], in
        place (raw itself without a prior). One pass over the whole map gives every tile's
        offsets (a cell's offset reads the prior's window, which a tile's halo need not hold);
        plus ``unknown_cost`` in unknown cells."""
        net = self.net
        raw = with_unknown_cost(raw, x, net.unknown_cost, in_place=True)
        if net.novelty is None:
            return raw
        return raw.add_(net.novelty.offsets(x, net.novelty_scale))

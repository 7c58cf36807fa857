"""Ensembles of small fully-convolutional costmap networks: E members in one batched forward.

Layouts (``CostmapNetConfig.layout``):

- ``independent`` (default): every parameter per member (outputs partitioned by member, grouped
  convolutions), so members trained on different draws of the data stay independent and can
  disagree where the data did not constrain them; that disagreement is what CVaR reads.
- ``shared`` (resnet kinds only, the authors' layout): a per-member first block (the 3 x 3 stem),
  the residual block and the head shared by all members, which ties the members together.

Kinds:

- ``linear``: cost_e = w_e . f + b_e per cell (E independent 1 x 1 convolutions).
- ``resnet``: per member a 3 x 3 stem (C -> H), one residual block (3 x 3, BatchNorm, tanh,
  dropout, 3 x 3, BatchNorm, plus the identity, tanh) and a 1 x 1 head (H -> 1). Padding keeps
  the map's size; the receptive field is 7 x 7 cells (3.5 m at 0.5 m/cell). H = 8 by default:
  the size that keeps a 16-member forward on one 160 x 160 map within the speed target.
- ``*_sigmoid``: the same with a sigmoid on the output, so raw costs lie in (0, 1).

Randomized prior functions (Osband, Aslanides and Cassirer 2018; ``prior_scale`` > 0): each
member's pre-activation output is its trainable network plus ``prior_scale`` times a fixed,
untrained network of the same kind (always the independent layout, its own random weights per
member, never in training mode). Where the data constrains a member the trainable part learns to
cancel its prior; where it does not, the priors' differences remain, so members disagree there.

Levels (``anchor``): every MPPI sample has T steps and both visitations sum to 1, so a constant
added to a member's costmap changes no MPPI weight and no IRL gradient: a member's level is never
trained and keeps its initial value. Fusing members on raw levels makes the level differences,
not the terrain, the ensemble's spread. ``forward`` therefore returns each member's map *anchored*
(the scale CVaR fuses and the planner sees): ``median`` subtracts each member's per-map median
cost; ``reference`` subtracts the member's cost at the reference feature vector (standardized
features all 0, the training split's mean); ``none`` keeps raw levels (runs trained before this
option). Anchored costs are relative (0 = the anchor), so they can be negative; the planner's
solution is unchanged by a constant per map.

Novelty prior (``novelty_scale`` > 0, ``riskmap.costmaps.novelty``, fitted by ``fit_novelty``):
member e's costmap gains s_e times the bounded ``novelty_scale * n(x)`` after the activation, n(x)
the cell's distance outside the training features' cloud, s_e a fixed zero-mean slope.

``forward(features [B, C, nx, ny]) -> [B, E, nx, ny]`` runs all members, anchored;
``raw(features)`` the same unanchored; ``member(features, e) -> [B, nx, ny]`` runs one member,
raw (the training scale), with its own slice of the weights (16x cheaper), which is what training
uses (Algorithm 2 draws one member per sample). ``raw(features)[:, e]`` equals ``member``.
``member_blocks()``: each trainable parameter's rows per member (per-member optimizer state).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import nn

from riskmap.costmaps.dropout import dropout
from riskmap.costmaps.novelty import NOVELTY_OPTIONS, NoveltyPrior, check_novelty_options
from riskmap.costmaps.unknown_prior import check_unknown_cost, with_unknown_cost

Kind = Literal["linear", "linear_sigmoid", "resnet", "resnet_sigmoid"]
KINDS: tuple[str, ...] = ("linear", "linear_sigmoid", "resnet", "resnet_sigmoid")
Layout = Literal["independent", "shared"]
LAYOUTS: tuple[str, ...] = ("independent", "shared")
Anchor = Literal["none", "median", "reference"]
ANCHORS: tuple[str, ...] = ("none", "median", "reference")
PRIOR_SEED_OFFSET = 7_919
"""The randomized prior's weights are drawn from torch's generator seeded by
(the trainer's seed + this), so the prior is a pure function of the run's seed."""
LEGACY_MODEL_FIELDS: dict[str, Any] = {
    "layout": "independent",
    "prior_scale": 0.0,
    "anchor": "none",
    "bootstrap": 1.0,
    "per_member_optimizer": False,
    "novelty_scale": 0.0,
    "novelty_max_std": None,
    "novelty_window": 1,
    "unknown_cost": 0.0,
}
"""What a checkpoint written before these fields existed was trained with."""


@dataclass(frozen=True)
class CostmapNetConfig:
    """Which function approximator, its size, and the ensemble's uncertainty options.

    Defaults (measured in the README's "Ensembles and uncertainty", informative simulator, demo
    training split, rubble test worlds): the independent layout; levels anchored by the per-map
    median (``anchor="median"``: cvar_reshape 1.30 against 0.95 with raw levels and 0.93 with
    ``reference``); no randomized prior (``prior_scale=0``: priors 0.3, 1 and 3 moved none of the
    three uncertainty numbers beyond run-to-run noise and double the forward pass); a per-member
    bootstrap of half the samples and per-member Adam state (free, no measured effect either way,
    kept for the mechanism the disjoint-data test shows); the novelty prior at 24, bounded at
    member std 8 (held out: cvar_reshape 2.09 standard, 2.10 novel, against 1.13 and 1.20
    without; spread ratio 1.51 against 1.12; nu = 0 MHD unchanged), its score the mean over a
    3 x 3 window's known cells (spread ratio 2.11 tuning, 1.75-1.77 held out, against 1.75 and
    1.41-1.51 per cell; nu = 0 MHD unchanged), 1024 centroids (spread ratio 2.27-2.42 tuning).
    """

    kind: Kind = "resnet"
    """One of ``KINDS``."""
    members: int = 16
    """E, ensemble members."""
    hidden: int = 8
    """H, channels per member of the resnet."""
    dropout: float = 0.2
    """Dropout probability inside the residual block (training only)."""
    layout: Layout = "independent"
    """One of ``LAYOUTS``: ``independent`` (every weight per member) or ``shared`` (the
    authors': per-member stem, shared residual block and head; resnet kinds only)."""
    prior_scale: float = 0.0
    """Randomized prior functions: member cost = trainable net + prior_scale * a fixed,
    untrained random net of the same kind (before the sigmoid). 0 (the default) turns the prior
    off; >= 0. Osband et al.'s 1 and 3 were measured and did not help here (README)."""
    anchor: Anchor = "median"
    """How each member's level is removed before fusion (one of ``ANCHORS``): ``median`` (its
    per-map median), ``reference`` (its cost at standardized features 0), ``none`` (raw)."""
    bootstrap: float = 0.5
    """Per-member bootstrap (Bootstrapped DQN): each training sample is seen by each member with
    this probability, drawn once per run from the seed and kept across epochs and resumes (a
    sample no member drew goes to one member at random). In (0, 1]; 1 = every member sees
    every sample (a random member per sample and epoch, as before)."""
    per_member_optimizer: bool = True
    """Adam state (moments, step count) per member: a step moves only the members of the batch
    (True); False: one Adam over all weights, so momentum also moves members not drawn."""
    novelty_scale: float = 24.0
    """Novelty prior [cost per standardized unit of novelty]: member e's cost gains
    novelty_scale * s_e * n(x), n(x) the cell's distance outside the training features' cloud
    (``riskmap.costmaps.novelty``), s_e a fixed zero-mean slope per member. 0 turns it off;
    >= 0. Default chosen on the tuning test worlds (README)."""
    novelty_centroids: int = 1024
    """K, the centroids of the training cells' features the novelty score measures from; >= 1.
    1024 (was 256): a finer cloud leaves rubble in the gaps 256 wide clusters covered (README)."""
    novelty_quantile: float = 0.75
    """Each centroid's radius: this quantile of its training cells' distances (cells inside
    score 0); in (0, 1]."""
    novelty_max_std: float | None = 8.0
    """Bound on the prior's member std [cost]: scale * n(x) saturates as m tanh(x / m), so cells
    far off the training cloud are no walls at high nu (``NoveltyPrior.bounded``). None:
    unbounded (older runs); else finite > 0. Chosen on held-out worlds (README)."""
    novelty_window: int = 3
    """w [cells], odd >= 1: a cell's novelty is the mean score of the known cells of its w x w
    window (``novelty.smooth_over_known``); 1 = per cell (older runs). Chosen on tuning worlds."""
    unknown_cost: float = 0.0
    """Fixed cost [cost units] added to every member's map in unknown cells, untrained, in
    training and inference (``riskmap.costmaps.unknown_prior``); finite >= 0, 0 = off."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown costmap model {self.kind!r}; valid: {', '.join(KINDS)}")
        if self.members < 1 or self.hidden < 1:
            raise ValueError(
                f"members and hidden must be >= 1, got {self.members} and {self.hidden}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        if self.layout == "shared" and not self.kind.startswith("resnet"):
            raise ValueError(
                f"layout 'shared' shares the resnet's later blocks; kind {self.kind!r} has one "
                "block: use layout 'independent'"
            )
        if not (isinstance(self.prior_scale, int | float) and 0.0 <= self.prior_scale < 1e6):
            raise ValueError(f"prior_scale must be a finite number >= 0, got {self.prior_scale}")
        if self.anchor not in ANCHORS:
            raise ValueError(f"anchor must be one of {', '.join(ANCHORS)}, got {self.anchor!r}")
        check_novelty_options(*(getattr(self, f"novelty_{k}") for k in NOVELTY_OPTIONS))
        check_unknown_cost(self.unknown_cost)
        if not (isinstance(self.bootstrap, int | float) and 0.0 < self.bootstrap <= 1.0):
            raise ValueError(
                f"bootstrap (the fraction of samples each member sees) must be in (0, 1], "
                f"got {self.bootstrap}"
            )

    @property
    def sigmoid(self) -> bool:
        return self.kind.endswith("_sigmoid")

    @classmethod
    def from_dict(cls, saved: dict[str, Any]) -> CostmapNetConfig:
        """A config from ``asdict`` output; fields it lacks (a checkpoint older than them) take
        ``LEGACY_MODEL_FIELDS``, what such a run was trained with, not today's defaults."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(saved) - names)
        if unknown:
            raise ValueError(f"model config has unknown fields {unknown}; known: {sorted(names)}")
        return cls(**{**LEGACY_MODEL_FIELDS, **saved})


class _Ensemble(nn.Module):
    """What every layout shares: activation, the randomized prior and the anchor."""

    num_members: int
    sigmoid: bool
    receptive_radius: int
    """Cells from a cell to the farthest feature cell its cost reads."""

    def _setup(self, sigmoid: bool, anchor: str, prior: _Ensemble | None, scale: float) -> None:
        self.sigmoid, self.anchor, self.prior_scale = sigmoid, anchor, float(scale)
        self.prior = prior
        if prior is not None:
            prior.requires_grad_(False)
            prior.eval()
        self.novelty: NoveltyPrior | None = None
        self.novelty_scale, self.unknown_cost = 0.0, 0.0

    def add_novelty(self, config: CostmapNetConfig) -> None:
        """Attach an (unfitted) novelty prior with the config's ``novelty_*`` options."""
        _, *sizes = (getattr(config, f"novelty_{k}") for k in NOVELTY_OPTIONS)
        self.novelty = NoveltyPrior(self._in_channels, self.num_members, *sizes)
        self.novelty_scale = float(config.novelty_scale)

    def fit_novelty(self, cells: Any, feature_names: Sequence[str], stats: Any, seed: int) -> None:
        """Fit the novelty score to training cells' standardized features [n, C], with the
        training split's ``NormalizationStats`` (None: no relative heights; see
        ``NoveltyPrior.fit``); ValueError if the ensemble has no novelty prior."""
        if self.novelty is None:
            raise ValueError("this ensemble has no novelty prior (novelty_scale is 0)")
        self.novelty.fit(cells, feature_names, stats, seed)

    def _with_novelty(self, costs: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """Member costmaps [B, E, nx, ny] plus the novelty prior's and unknown cells' offsets."""
        costs = with_unknown_cost(costs, features, self.unknown_cost)
        if self.novelty is None:
            return costs
        return costs + self.novelty.offsets(features, self.novelty_scale).to(costs.dtype)

    def train(self, mode: bool = True) -> _Ensemble:
        super().train(mode)
        if self.prior is not None:
            self.prior.eval()  # an untrained function: no dropout, fixed BatchNorm statistics
        return self

    def logits(self, features: torch.Tensor) -> torch.Tensor:
        """features [B, C, nx, ny] -> the trainable part's pre-activation [B, E, nx, ny]."""
        raise NotImplementedError

    def member_logits(self, features: torch.Tensor, e: int) -> torch.Tensor:
        """features [B, C, nx, ny] -> member e's pre-activation [B, nx, ny]."""
        raise NotImplementedError

    def member_blocks(self) -> dict[str, int | None]:
        """Trainable parameter name -> rows (along dim 0) per member, or None if shared."""
        raise NotImplementedError

    def raw(self, features: torch.Tensor) -> torch.Tensor:
        """features [B, C, nx, ny] -> every member's unanchored costmap [B, E, nx, ny]."""
        out = self.logits(features)
        if self.prior is not None:
            with torch.no_grad():
                prior = self.prior.logits(features)
            out = out + self.prior_scale * prior
        return self._with_novelty(torch.sigmoid(out) if self.sigmoid else out, features)

    def member(
        self, features: torch.Tensor, e: int, novelty: torch.Tensor | None = None
    ) -> torch.Tensor:
        """features [B, C, nx, ny] -> member e's raw costmap [B, nx, ny] (training); novelty:
        their scores n(x) [B, nx, ny] if known (``NoveltyCache``)."""
        out = self.member_logits(features, e)
        if self.prior is not None:
            with torch.no_grad():
                prior = self.prior.member_logits(features, e)
            out = out + self.prior_scale * prior
        out = torch.sigmoid(out) if self.sigmoid else out
        out = with_unknown_cost(out, features, self.unknown_cost)  # [B, nx, ny]
        if self.novelty is not None:
            with torch.no_grad():
                offset = self.novelty.member_offset(features, self.novelty_scale, e, novelty)
            out = out + offset.to(out.dtype)
        return out

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """features [B, C, nx, ny] -> every member's anchored costmap [B, E, nx, ny]."""
        return self.anchored(self.raw(features))

    def anchored(self, members: torch.Tensor) -> torch.Tensor:
        """Raw member costmaps [B, E, nx, ny] -> with each member's level removed (``anchor``)."""
        if self.anchor == "median":
            return members - members.flatten(2).median(dim=2).values[:, :, None, None]
        if self.anchor == "reference":
            size = 2 * self.receptive_radius + 1
            zeros = members.new_zeros((1, self._in_channels, size, size))
            reference = self.raw(zeros)[0, :, self.receptive_radius, self.receptive_radius]
            return members - reference[None, :, None, None]  # [E] per member
        return members

    @property
    def _in_channels(self) -> int:
        raise NotImplementedError


class LinearEnsemble(_Ensemble):
    """E linear costmaps: weight [E, C], bias [E]."""

    receptive_radius = 0

    def __init__(
        self,
        in_channels: int,
        members: int,
        sigmoid: bool,
        anchor: str = "none",
        prior: LinearEnsemble | None = None,
        prior_scale: float = 0.0,
    ) -> None:
        super().__init__()
        self.num_members = members
        bound = 1.0 / in_channels**0.5  # the default init of a 1 x 1 convolution
        self.weight = nn.Parameter(torch.empty(members, in_channels).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members).uniform_(-bound, bound))
        self._setup(sigmoid, anchor, prior, prior_scale)

    @property
    def _in_channels(self) -> int:
        return int(self.weight.shape[1])

    def logits(self, features: torch.Tensor) -> torch.Tensor:
        return torch.einsum("ec,bcxy->bexy", self.weight, features) + self.bias[:, None, None]

    def member_logits(self, features: torch.Tensor, e: int) -> torch.Tensor:
        return torch.einsum("c,bcxy->bxy", self.weight[e], features) + self.bias[e]

    def member_blocks(self) -> dict[str, int | None]:
        return {"weight": 1, "bias": 1}


class ResNetEnsemble(_Ensemble):
    """E small residual FCNs, each with its own weights (see the module docstring)."""

    receptive_radius = 3

    def __init__(
        self,
        in_channels: int,
        members: int,
        hidden: int,
        dropout: float,
        sigmoid: bool,
        anchor: str = "none",
        prior: ResNetEnsemble | None = None,
        prior_scale: float = 0.0,
    ) -> None:
        super().__init__()
        self.num_members, self.hidden, self.dropout = members, hidden, dropout
        width = members * hidden
        self.stem = nn.Conv2d(in_channels, width, 3, padding=1)
        self.conv1 = nn.Conv2d(width, width, 3, padding=1, groups=members)
        self.norm1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, padding=1, groups=members)
        self.norm2 = nn.BatchNorm2d(width)
        self.head = nn.Conv2d(width, members, 1, groups=members)
        self._setup(sigmoid, anchor, prior, prior_scale)

    @property
    def _in_channels(self) -> int:
        return int(self.stem.weight.shape[1])

    def logits(self, features: torch.Tensor) -> torch.Tensor:
        h = torch.tanh(self.stem(features))  # [B, E*H, nx, ny], member e in channels e*H ...
        r = torch.tanh(self.norm1(self.conv1(h)))
        r = dropout(r, self.dropout, self.training)
        h = torch.tanh(h + self.norm2(self.conv2(r)))
        return self.head(h)  # [B, E, nx, ny]

    def member_logits(self, features: torch.Tensor, e: int) -> torch.Tensor:
        rows = slice(e * self.hidden, (e + 1) * self.hidden)
        h = torch.tanh(_conv_rows(self.stem, features, rows))
        r = torch.tanh(_norm_rows(self.norm1, _conv_rows(self.conv1, h, rows), rows, self.training))
        r = dropout(r, self.dropout, self.training)
        h = torch.tanh(
            h + _norm_rows(self.norm2, _conv_rows(self.conv2, r, rows), rows, self.training)
        )
        return _conv_rows(self.head, h, slice(e, e + 1))[:, 0]

    def member_blocks(self) -> dict[str, int | None]:
        blocks: dict[str, int | None] = {}
        for name, _ in self.named_parameters():
            if not name.startswith("prior."):
                blocks[name] = 1 if name.startswith("head.") else self.hidden
        return blocks


class SharedResNetEnsemble(_Ensemble):
    """The authors' layout: a per-member 3 x 3 stem (C -> H each), then one residual block and a
    1 x 1 head shared by every member (applied to each member's H channels)."""

    receptive_radius = 3

    def __init__(
        self,
        in_channels: int,
        members: int,
        hidden: int,
        dropout: float,
        sigmoid: bool,
        anchor: str = "none",
        prior: ResNetEnsemble | None = None,
        prior_scale: float = 0.0,
    ) -> None:
        super().__init__()
        self.num_members, self.hidden, self.dropout = members, hidden, dropout
        self.stem = nn.Conv2d(in_channels, members * hidden, 3, padding=1)
        self.conv1 = nn.Conv2d(hidden, hidden, 3, padding=1)
        self.norm1 = nn.BatchNorm2d(hidden)
        self.conv2 = nn.Conv2d(hidden, hidden, 3, padding=1)
        self.norm2 = nn.BatchNorm2d(hidden)
        self.head = nn.Conv2d(hidden, 1, 1)
        self._setup(sigmoid, anchor, prior, prior_scale)

    @property
    def _in_channels(self) -> int:
        return int(self.stem.weight.shape[1])

    def _trunk(self, h: torch.Tensor) -> torch.Tensor:
        """Stem activations [N, H, nx, ny] -> pre-activation costs [N, nx, ny]."""
        r = torch.tanh(self.norm1(self.conv1(h)))
        r = dropout(r, self.dropout, self.training)
        h = torch.tanh(h + self.norm2(self.conv2(r)))
        return self.head(h)[:, 0]

    def logits(self, features: torch.Tensor) -> torch.Tensor:
        B, _, nx, ny = features.shape
        h = torch.tanh(self.stem(features))  # [B, E*H, nx, ny]
        h = h.reshape(B * self.num_members, self.hidden, nx, ny)  # [B*E, H, nx, ny]
        return self._trunk(h).reshape(B, self.num_members, nx, ny)

    def member_logits(self, features: torch.Tensor, e: int) -> torch.Tensor:
        rows = slice(e * self.hidden, (e + 1) * self.hidden)
        return self._trunk(torch.tanh(_conv_rows(self.stem, features, rows)))

    def member_blocks(self) -> dict[str, int | None]:
        return {
            name: (self.hidden if name.startswith("stem.") else None)
            for name, _ in self.named_parameters()
            if not name.startswith("prior.")
        }


def _conv_rows(conv: nn.Conv2d, x: torch.Tensor, rows: slice) -> torch.Tensor:
    """The output channels ``rows`` of a convolution, computed from their own weights only."""
    assert conv.bias is not None
    padding = conv.kernel_size[0] // 2
    return F.conv2d(x, conv.weight[rows], conv.bias[rows], padding=padding)


def _norm_rows(norm: nn.BatchNorm2d, x: torch.Tensor, rows: slice, training: bool) -> torch.Tensor:
    """BatchNorm of one member's channels; running statistics update in place (views)."""
    assert norm.running_mean is not None and norm.running_var is not None
    return F.batch_norm(
        x,
        norm.running_mean[rows],
        norm.running_var[rows],
        norm.weight[rows],
        norm.bias[rows],
        training,
        norm.momentum or 0.1,
        norm.eps,
    )


CostmapEnsemble = LinearEnsemble | ResNetEnsemble | SharedResNetEnsemble
"""Any of the ensembles: ``forward`` -> anchored [B, E, nx, ny], ``raw`` -> unanchored,
``member(features, e)`` -> raw [B, nx, ny]."""


def build_costmap_net(
    config: CostmapNetConfig, in_channels: int, prior_seed: int = 0
) -> CostmapEnsemble:
    """The ensemble a config names, for maps of ``in_channels`` feature layers.

    prior_seed: seeds the randomized prior's weights (``prior_scale`` > 0) from their own
    generator, leaving torch's global one as it was; a checkpoint stores the prior's weights.
    """
    if in_channels < 1:
        raise ValueError(f"in_channels must be >= 1, got {in_channels}")
    prior: Any = None
    if config.prior_scale > 0:
        with torch.random.fork_rng():
            torch.manual_seed(prior_seed + PRIOR_SEED_OFFSET)
            prior = _build(config, in_channels, layout="independent", anchor="none", prior=None)
    net = _build(config, in_channels, config.layout, config.anchor, prior)
    if config.novelty_scale > 0:
        net.add_novelty(config)
    net.unknown_cost = check_unknown_cost(config.unknown_cost, in_channels)
    return net


def _build(
    config: CostmapNetConfig, in_channels: int, layout: str, anchor: str, prior: Any
) -> CostmapEnsemble:
    scale = config.prior_scale
    if config.kind.startswith("linear"):
        return LinearEnsemble(in_channels, config.members, config.sigmoid, anchor, prior, scale)
    cls = ResNetEnsemble if layout == "independent" else SharedResNetEnsemble
    c = config
    return cls(in_channels, c.members, c.hidden, c.dropout, c.sigmoid, anchor, prior, scale)

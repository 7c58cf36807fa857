"""One interface from features to a costmap, for every method evaluation and driving compare.

``Costmapper.costmap(features, nu, truth=None) -> [B, nx, ny]`` takes *raw* features [B, C, nx, ny]
(metres, as ``riskmap.mapping`` builds them; each method does its own preprocessing) and a risk
level nu:

- ``LearnedCostmapper``: a trained ensemble (from a checkpoint), features standardized with the
  training split's statistics, members anchored (``CostmapNetConfig.anchor``) and fused per cell
  by CVaR_nu;
- ``OccupancyCostmapper``: the geometric baseline (nu is ignored: it has no ensemble);
- ``OracleCostmapper``: the simulator's hidden true cost (evaluation only; ``truth`` required);
- ``ZeroCostmapper``: an all-zero costmap (goal cost only, knows no terrain): the floor every
  costmap must beat.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from riskmap.costmaps.checkpoint import load_checkpoint
from riskmap.costmaps.cvar import cvar
from riskmap.costmaps.inference import InferenceEnsemble
from riskmap.costmaps.networks import CostmapEnsemble, CostmapNetConfig, build_costmap_net
from riskmap.costmaps.occupancy import OccupancyConfig, occupancy_costmap
from riskmap.data.normalization import NormalizationStats


class Costmapper(ABC):
    """Features -> costmap at a risk level."""

    name: str = "costmapper"

    @abstractmethod
    def costmap(
        self, features: torch.Tensor, nu: float = 0.0, truth: torch.Tensor | None = None
    ) -> torch.Tensor:
        """features: raw float [B, C, nx, ny]; truth: true cost [B, nx, ny] (oracle only)."""


class LearnedCostmapper(Costmapper):
    """A trained ensemble fused by CVaR."""

    def __init__(self, net: CostmapEnsemble, stats: NormalizationStats, name: str) -> None:
        self.net = net.eval()
        self.stats = stats
        self.name = name
        self._forward = InferenceEnsemble(self.net)  # the same costmaps, faster (inference.py)

    @classmethod
    def from_checkpoint(
        cls, state: dict[str, Any], source: str = "checkpoint"
    ) -> LearnedCostmapper:
        """From a training checkpoint that carries ``normalization`` (see ``riskmap train``)."""
        if "normalization" not in state:
            raise ValueError(f"{source} holds no normalization statistics")
        model = CostmapNetConfig.from_dict(dict(state["config"]["model"]))
        net = build_costmap_net(model, in_channels=len(state["feature_names"]))
        net.load_state_dict(state["net"])
        stats = NormalizationStats(**state["normalization"])
        return cls(net, stats, name=model.kind)

    @torch.inference_mode()
    def members(self, features: torch.Tensor) -> torch.Tensor:
        """Each member's costmap, on the scale the planner uses: raw [B, C, nx, ny] ->
        [B, E, nx, ny] (equal to ``net(stats.apply(features))`` to float32 rounding)."""
        return self._forward(self.stats.apply(features))

    @torch.inference_mode()
    def costmap(
        self, features: torch.Tensor, nu: float = 0.0, truth: torch.Tensor | None = None
    ) -> torch.Tensor:
        ensemble = self.members(features)  # [B, E, nx, ny]
        return torch.stack([torch.as_tensor(cvar(members, nu)) for members in ensemble])


class OccupancyCostmapper(Costmapper):
    """The lethal-height baseline."""

    name = "occupancy"

    def __init__(self, config: OccupancyConfig | None = None) -> None:
        self.config = config or OccupancyConfig()

    def costmap(
        self, features: torch.Tensor, nu: float = 0.0, truth: torch.Tensor | None = None
    ) -> torch.Tensor:
        return torch.from_numpy(occupancy_costmap(features, self.config))


class OracleCostmapper(Costmapper):
    """The hidden true cost (the ceiling of every table; never a learner's input)."""

    name = "oracle"

    def costmap(
        self, features: torch.Tensor, nu: float = 0.0, truth: torch.Tensor | None = None
    ) -> torch.Tensor:
        if truth is None:
            raise ValueError("the oracle costmapper needs the true cost (truth=[B, nx, ny])")
        return torch.as_tensor(truth, dtype=torch.float32)


class ZeroCostmapper(Costmapper):
    """An all-zero costmap: the planner sees only its goal cost (the floor of every table)."""

    name = "zero"

    def costmap(
        self, features: torch.Tensor, nu: float = 0.0, truth: torch.Tensor | None = None
    ) -> torch.Tensor:
        batch, _, nx, ny = features.shape  # [B, C, nx, ny]
        return torch.zeros((batch, nx, ny), dtype=torch.float32)


def load_learned(path: str | Path) -> LearnedCostmapper:
    """A ``LearnedCostmapper`` from a checkpoint file."""
    return LearnedCostmapper.from_checkpoint(load_checkpoint(path), source=str(path))


RUN_CHECKPOINT = "checkpoint.pt"
"""A run folder's checkpoint (as ``riskmap train`` writes it)."""
RUN_CONFIG = "config.yaml"
"""A run folder's resolved configuration; its ``data`` names the training split."""


def training_split(run: Path) -> Path | None:
    """The training split a run folder's config.yaml names, or None (a bare checkpoint, or no
    ``data`` entry). The folder may no longer exist; callers check."""
    from riskmap.io import read_yaml

    config = run / RUN_CONFIG
    if not config.is_file():
        return None
    loaded = read_yaml(config)  # ValueError naming the file if it is damaged
    named = loaded.get("data") if isinstance(loaded, dict) else None
    return Path(str(named)) if named else None


def load_run(
    run: Path, feature_names: Sequence[str], features_from: str
) -> tuple[LearnedCostmapper, dict[str, Any]]:
    """The ``LearnedCostmapper`` of a run folder and its provenance (run, model, train seed,
    algo, epoch, members, the checkpoint's git revision).

    feature_names: what the caller will feed it, from ``features_from`` (named in the error when
    the run was trained on other features). Raises ValueError for a missing folder or checkpoint.
    """
    if not run.is_dir():
        raise ValueError(f"run folder {run} does not exist")
    checkpoint = run / RUN_CHECKPOINT
    if not checkpoint.is_file():
        raise ValueError(
            f"run folder {run} holds no {RUN_CHECKPOINT}: train it first "
            f"(riskmap train --data TRAIN --out {run})"
        )
    state = load_checkpoint(checkpoint)
    trained, names = list(state.get("feature_names", [])), list(feature_names)
    if trained != names:
        raise ValueError(
            f"{features_from} has features {names} ({len(names)}); the run {run} was "
            f"trained on {trained} ({len(trained)})"
        )
    costmapper = LearnedCostmapper.from_checkpoint(state, source=str(checkpoint))
    config = dict(state.get("config", {}))
    return costmapper, {
        "run": str(run),
        "model": costmapper.name,
        "train_seed": config.get("seed"),
        "algo": config.get("algo"),
        "epoch": state.get("epoch"),
        "members": dict(config.get("model", {})).get("members"),
        "git_revision": state.get("git_revision"),
    }

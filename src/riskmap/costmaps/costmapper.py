"""One interface from features to a costmap, for every method evaluation and driving compare.

``Costmapper.costmap(features, nu) -> [B, nx, ny]`` takes *raw* features [B, C, nx, ny] (metres,
as ``riskmap.mapping`` builds them; each method does its own preprocessing) and a risk level nu.
``Costmapper.method`` names the method it implements (a ``riskmap.costmaps.registry`` entry, the
``method`` of every result it makes):

- ``LearnedCostmapper``: a trained ensemble (from a checkpoint), features standardized with the
  training split's statistics, members anchored (``CostmapNetConfig.anchor``) and fused per cell
  by CVaR_nu;
- ``OccupancyCostmapper``: the geometric baseline (nu is ignored: it has no ensemble);
- ``OracleCostmapper``: the simulator's hidden true cost, given when it is constructed
  (``OracleCostmapper(truth)``); whoever owns the scene (an evaluation batch, a drive's map)
  makes it for those maps with ``with_truth`` (``needs_truth`` says a costmapper wants it);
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
from riskmap.costmaps.run_folder import CHECKPOINT_FILE, CONFIG_FILE, RunFolder
from riskmap.data.normalization import NormalizationStats


class Costmapper(ABC):
    """Features -> costmap at a risk level."""

    name: str = "costmapper"
    """What made it (the model kind for a learned ensemble; provenance's ``model``)."""
    method: str = "costmapper"
    """The registry method it implements (``riskmap.costmaps.registry``): results' ``method``."""
    needs_truth: bool = False
    """Whether it reads the true cost of the maps it is asked for (then ``with_truth`` gives
    it; the oracle)."""

    @abstractmethod
    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        """features: raw float [B, C, nx, ny] -> costmap [B, nx, ny] at risk level nu."""

    def with_truth(self, truth: torch.Tensor) -> Costmapper:
        """This costmapper for the maps whose true cost is ``truth`` [B, nx, ny]; the default
        (a costmapper that does not read the truth) returns itself."""
        return self


class LearnedCostmapper(Costmapper):
    """A trained ensemble fused by CVaR."""

    method = "learned"

    def __init__(
        self,
        net: CostmapEnsemble,
        stats: NormalizationStats,
        name: str,
        device: torch.device | str | None = None,
    ) -> None:
        """device: where the ensemble and the CVaR fusion run (default the CPU); features come
        in and costmaps go out on the CPU either way."""
        self.device = torch.device("cpu") if device is None else torch.device(device)
        self.net = net.to(self.device).eval()
        self.stats = stats
        self.name = name
        self._forward = InferenceEnsemble(self.net)  # the same costmaps, faster (inference.py)

    @classmethod
    def from_checkpoint(
        cls,
        state: dict[str, Any],
        source: str = "checkpoint",
        device: torch.device | str | None = None,
    ) -> LearnedCostmapper:
        """From a training checkpoint that carries ``normalization`` (see ``riskmap train``),
        run on ``device`` (default the CPU)."""
        if "normalization" not in state:
            raise ValueError(f"{source} holds no normalization statistics")
        model = CostmapNetConfig.from_dict(dict(state["config"]["model"]))
        net = build_costmap_net(model, in_channels=len(state["feature_names"]))
        net.load_state_dict(state["net"])
        stats = NormalizationStats(**state["normalization"])
        return cls(net, stats, name=model.kind, device=device)

    @torch.inference_mode()
    def members(self, features: torch.Tensor) -> torch.Tensor:
        """Each member's costmap, on the scale the planner uses: raw [B, C, nx, ny] ->
        [B, E, nx, ny] (equal to ``net(stats.apply(features))`` to float32 rounding)."""
        return self._members(features).cpu()

    def _members(self, features: torch.Tensor) -> torch.Tensor:
        """``members`` on the costmapper's device."""
        return self._forward(self.stats.apply(features).to(self.device))

    @torch.inference_mode()
    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        ensemble = self._members(features)  # [B, E, nx, ny] on the device
        fused = torch.stack([torch.as_tensor(cvar(members, nu)) for members in ensemble])
        return fused.cpu()


class OccupancyCostmapper(Costmapper):
    """The lethal-height baseline."""

    name = "occupancy"

    def __init__(self, config: OccupancyConfig | None = None, method: str = "occupancy") -> None:
        """method: the registry entry it serves (``occupancy``: fitted threshold;
        ``occupancy_fixed``: the authors' fixed one)."""
        self.config = config or OccupancyConfig()
        self.method = method

    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        return torch.from_numpy(occupancy_costmap(features, self.config))


class OracleCostmapper(Costmapper):
    """The hidden true cost (the ceiling of every table; never a learner's input).

    truth: the true cost [B, nx, ny] of the maps it will be asked for; None makes a template
    that only ``with_truth`` (called by whoever owns the scene) turns into a costmapper.
    """

    name = "oracle"
    method = "oracle"
    needs_truth = True

    def __init__(self, truth: torch.Tensor | None = None) -> None:
        self.truth = None if truth is None else torch.as_tensor(truth, dtype=torch.float32)
        if self.truth is not None and self.truth.ndim != 3:
            raise ValueError(f"truth must be [B, nx, ny], got shape {tuple(self.truth.shape)}")

    def with_truth(self, truth: torch.Tensor) -> OracleCostmapper:
        return OracleCostmapper(truth)

    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        if self.truth is None:
            kind = type(self).__name__
            raise ValueError(
                f"this {kind} needs the true cost of its maps: construct it with "
                f"{kind}(truth=[B, nx, ny]) or call .with_truth(truth)"
            )
        batch, _, nx, ny = features.shape  # [B, C, nx, ny]
        if tuple(self.truth.shape) != (batch, nx, ny):
            raise ValueError(
                f"the {self.name.replace('_', ' ')} holds the truth of maps "
                f"{tuple(self.truth.shape)}; features {tuple(features.shape)} need "
                f"({batch}, {nx}, {ny})"
            )
        return self.truth


class ZeroCostmapper(Costmapper):
    """An all-zero costmap: the planner sees only its goal cost (the floor of every table)."""

    name = "zero"
    method = "zero"

    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        batch, _, nx, ny = features.shape  # [B, C, nx, ny]
        return torch.zeros((batch, nx, ny), dtype=torch.float32)


def load_learned(path: str | Path, device: torch.device | str | None = None) -> LearnedCostmapper:
    """A ``LearnedCostmapper`` from a checkpoint file, run on ``device`` (default the CPU)."""
    return LearnedCostmapper.from_checkpoint(load_checkpoint(path), str(path), device)


RUN_CHECKPOINT = CHECKPOINT_FILE
"""A run folder's checkpoint (``riskmap.costmaps.run_folder`` names it)."""
RUN_CONFIG = CONFIG_FILE
"""A run folder's resolved configuration; its ``data`` names the training split."""


def training_split(run: Path) -> Path | None:
    """The training split a run folder's config.yaml names, or None (a bare checkpoint, or no
    ``data`` entry). The folder may no longer exist; callers check."""
    return RunFolder(run).training_split()


def load_run(
    run: Path,
    feature_names: Sequence[str],
    features_from: str,
    device: torch.device | str | None = None,
) -> tuple[LearnedCostmapper, dict[str, Any]]:
    """The ``LearnedCostmapper`` of a run folder and its provenance (run, model, train seed,
    algo, epoch, members, the checkpoint's git revision).

    feature_names: what the caller will feed it, from ``features_from`` (named in the error when
    the run was trained on other features). device: where it runs (default the CPU). Raises
    ValueError for a missing folder or checkpoint.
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
    costmapper = LearnedCostmapper.from_checkpoint(state, str(checkpoint), device)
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

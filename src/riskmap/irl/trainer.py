"""Fast MaxEnt IRL training (the paper's Algorithm 2) with checkpoints that resume exactly.

Per sample of a batch: start x0 = the expert's first state, goal = its last position; draw an
ensemble member e; predict member e's costmap; solve with MPPI (the irl preset; the batch's
solves in one call); the learner's visitation from the weighted samples and the expert's from its
states (``visitation.state_visitation``); backpropagate (D_E - D_L) / batch through the costmap;
one Adam step per batch.

Maps of different samples have different origins, so every problem is solved in its own map's
frame (positions minus the map origin, grid origin (0, 0)): MPPI is translation invariant, and
one batched solve then serves samples from anywhere in the world.

Members and data (``CostmapNetConfig``): with ``bootstrap`` < 1 each member owns a fixed,
seeded subset of the training samples (``bootstrap_mask``: each sample in each member's subset
with probability ``bootstrap``, drawn once from (seed, N, E) and stored in the checkpoint), and a
sample trains one member drawn among its owners each epoch; with ``bootstrap`` = 1 any member.
With ``per_member_optimizer`` the Adam state is per member (``riskmap.irl.optim.MemberAdam``).
The randomized prior's weights come from the seed too and live in the checkpoint.

Reproducibility: the member draws and the sample order of epoch n come from a generator seeded by
(seed, n), MPPI's noise by (seed, n, step) and torch's (dropout) by (seed, n); a checkpoint is
written at the end of each epoch, so resuming from it replays the next epochs exactly as an
uninterrupted run would.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
import torch

from riskmap.costmaps.checkpoint import CHECKPOINT_FORMAT
from riskmap.costmaps.cvar import cvar
from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net
from riskmap.costmaps.novelty import NoveltyCache, fit_once
from riskmap.data.item import DrivingItem, as_item
from riskmap.grid import GridSpec
from riskmap.irl import distributed
from riskmap.irl.distributed import DataParallel
from riskmap.irl.loading import load_batches
from riskmap.irl.optim import MemberAdam
from riskmap.irl.value_iteration import grid_visitation
from riskmap.irl.visitation import maxent_costmap_gradient, state_visitation
from riskmap.metrics import modified_hausdorff
from riskmap.mppi import MPPI, MPPIConfig

BOOTSTRAP_SEED_TAG = 5_801
"""The bootstrap mask is drawn from ``np.random.default_rng([seed, BOOTSTRAP_SEED_TAG])``."""

Sample = DrivingItem | Mapping[str, Any]
"""One training item: a ``DrivingItem`` (what ``riskmap.data.DrivingDataset`` yields; the trainer
reads ``features`` float32 [C, nx, ny] (standardized), ``expert`` [T, 5] world frame and ``grid``),
or a dict of those fields (``riskmap.data.item.as_item``)."""


class Samples(Protocol):
    """Indexable samples: a list, or a ``DrivingDataset`` that loads them lazily."""

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> Sample: ...


@dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    model: CostmapNetConfig = field(default_factory=CostmapNetConfig)
    """The ensemble."""
    mppi: MPPIConfig = field(default_factory=MPPIConfig.irl)
    """The inner solve (the paper's irl preset). ``cost_per_metre`` trains on the expert's own
    pricing (README, issue 12's learner); the solver floors its maps (``mppi.cost.floored``)."""
    epochs: int = 50
    """Passes over the training set (the authors: 50)."""
    batch_size: int = 12
    """Samples per Adam step, solved in one batched MPPI call (the authors: 12)."""
    learning_rate: float = 1e-3
    """Adam's step size (the authors: 1e-3, no weight decay)."""
    grad_clip: float | None = None
    """Clip the parameters' gradient norm to this (None: no clipping, as at ICRA)."""
    validation_samples: int = 8
    """Samples on which the learner's MHD is measured each epoch (``riskmap train`` takes them
    from ``--val-data``, a split of other worlds, else from the training set)."""
    seed: int = 0
    """Seeds the initialization, member draws, sample order and MPPI noise."""
    algo: Literal["mppi", "vi"] = "mppi"
    """The inner RL solve: "mppi" (ours, the paper's) or "vi", the value-iteration MaxEnt
    baseline on the 8-connected grid (``value_iteration.py``) that the paper replaces."""
    vi_iterations: int = 200
    """Soft value-iteration sweeps and forward-pass steps of the "vi" baseline."""
    samples_per_epoch: int | None = None
    """Samples each epoch trains on: the first of its seeded order (None: every sample). The
    pipeline's value-iteration run uses it; Table II reports only its time per sample."""

    def __post_init__(self) -> None:
        if self.algo not in ("mppi", "vi"):
            raise ValueError(f"algo must be 'mppi' or 'vi', got {self.algo!r}")
        for name in ("epochs", "batch_size", "vi_iterations", "samples_per_epoch"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate}")


@dataclass(frozen=True)
class StepMetrics:
    """What one batch measured."""

    mismatch: float
    """Mean total-variation distance 0.5 |D_E - D_L|_1 between the visitations, in [0, 1]."""
    ess: float
    """Mean effective sample size of the final MPPI weights (NaN for the "vi" baseline)."""
    seconds: float
    """Wall time of the step [s]."""
    samples: int
    """Samples in the batch."""
    grad_norm: float = math.nan
    """L2 norm of the parameters' gradient before clipping (of the batch's members)."""


class Trainer:
    """Holds the ensemble, its optimizer and the MPPI solver between steps."""

    def __init__(
        self,
        config: TrainConfig,
        feature_names: Sequence[str],
        device: torch.device | str | None = None,
        parallel: DataParallel | None = None,
    ) -> None:
        """device: where the networks, the fusion and the inner solve run (default the CPU; off
        the CPU the MPPI torch backend runs there). parallel: this process's rank in a
        data-parallel run (``riskmap.irl.distributed``; None: one process)."""
        self.config = config
        self.feature_names = tuple(feature_names)
        self.device = torch.device("cpu") if device is None else torch.device(device)
        torch.manual_seed(config.seed)
        self.net = build_costmap_net(
            config.model, in_channels=len(self.feature_names), prior_seed=config.seed
        ).to(self.device)
        trainable = [p for p in self.net.parameters() if p.requires_grad]
        self.optimizer: MemberAdam | torch.optim.Adam = (
            MemberAdam(self.net, lr=config.learning_rate)
            if config.model.per_member_optimizer
            else torch.optim.Adam(trainable, lr=config.learning_rate)
        )
        self.solver = MPPI.on_device(config.mppi, self.device, seed=config.seed)
        self.parallel = parallel
        self.loader_workers = 0
        """DataLoader worker processes that load the training samples (0: this process)."""
        self.novelty_cache = NoveltyCache()
        """The training maps' novelty scores, computed once each (``NoveltyCache``)."""
        self._ddp = None if parallel is None else distributed.wrap(self.net, self.device)
        self._replay = parallel is not None and distributed.needs_replay(self.net)
        self.epoch = 0
        self.bootstrap: np.ndarray | None = None
        """[N, E] bool: which members own which training samples (None until the first epoch
        or with ``bootstrap`` = 1)."""

    def bootstrap_mask(self, num_samples: int) -> np.ndarray | None:
        """The run's fixed member ownership of samples [N, E] bool (None: every member owns
        every sample). Drawn on first use, then the same for every epoch and resume."""
        if self.bootstrap is None and self.config.model.bootstrap >= 1.0:
            return None
        if self.bootstrap is None:
            self.bootstrap = draw_bootstrap(
                num_samples,
                self.config.model.members,
                self.config.model.bootstrap,
                self.config.seed,
            )
        if self.bootstrap.shape[0] != num_samples:
            raise ValueError(
                f"the run's bootstrap covers {self.bootstrap.shape[0]} training samples, but the "
                f"training split has {num_samples}: resume on the split the run started on"
            )
        return self.bootstrap

    def set_bootstrap(self, mask: np.ndarray) -> None:
        """Fix which members own which samples, mask [N, E] bool (each sample >= 1 owner)."""
        mask = np.asarray(mask, dtype=bool)
        E = self.config.model.members
        if mask.ndim != 2 or mask.shape[1] != E or not mask.any(axis=1).all():
            raise ValueError(
                f"bootstrap mask must be bool [N, {E}] with an owner for every sample, got "
                f"shape {mask.shape}"
            )
        self.bootstrap = mask.copy()

    def fit_novelty(self, samples: Samples) -> None:
        """Fit the ensemble's novelty prior to the training samples, once (before the first
        epoch; a resumed run keeps the checkpoint's): ``riskmap.costmaps.novelty.fit_once``."""
        fit_once(self.net, samples, self.feature_names, self.config.seed)

    def train_epoch(
        self, samples: Samples, on_step: Callable[[StepMetrics], None] | None = None
    ) -> list[StepMetrics]:
        """One pass over samples in a seeded order; returns each batch's metrics (of the global
        batch in a data-parallel run: every rank draws the same order and members)."""
        rng = np.random.default_rng([self.config.seed, self.epoch])
        torch.manual_seed(self.config.seed * 100_003 + self.epoch)
        order = rng.permutation(len(samples))[: self.config.samples_per_epoch]
        size = self.config.batch_size
        mask = self.bootstrap_mask(len(samples))
        self.fit_novelty(samples)
        plan = []  # (sample indices, members) of each step, in the generator's order
        for first in range(0, len(order), size):
            chosen = order[first : first + size]
            if mask is None:
                members = rng.integers(0, self.config.model.members, size=len(chosen))
            else:
                members = np.array([_draw_owner(mask[int(i)], rng) for i in chosen], dtype=np.int64)
            plan.append((chosen, members))
        positions = [self._positions(len(chosen)) for chosen, _ in plan]
        loads = [
            [int(chosen[p]) for p in where]
            for (chosen, _), where in zip(plan, positions, strict=True)
        ]
        metrics = []
        batches = load_batches(samples, loads, self.loader_workers, self.config.seed, self.epoch)
        for step, ((_, members), where, batch) in enumerate(
            zip(plan, positions, batches, strict=True)
        ):
            if self.parallel is None:
                result = self.train_step(batch, members, mppi_seed=self._mppi_seed(step))
            else:
                result = self._parallel_step(
                    dict(zip(where, batch, strict=True)), members, self._mppi_seed(step)
                )
            metrics.append(result)
            if on_step is not None:
                on_step(result)
        self.epoch += 1
        return metrics

    def _positions(self, batch: int) -> list[int]:
        """Positions in a batch of ``batch`` whose samples this process loads: all in one
        process; in a data-parallel run its share, every position if it replays the others'
        forwards, the first if its share is empty."""
        if self.parallel is None or self._replay:
            return list(range(batch))
        first, stop = self.parallel.share(batch)
        return list(range(first, stop)) if stop > first else [0]

    def train_step(
        self, batch: Sequence[Sample], members: np.ndarray, mppi_seed: int
    ) -> StepMetrics:
        """Algorithm 2 on one batch, with member members[b] for sample b (one process)."""
        start = time.perf_counter()
        self.net.train()
        items = [as_item(s) for s in batch]
        features = torch.stack([torch.as_tensor(s.features) for s in items])  # [B, C, nx, ny]
        features = features.to(self.device)
        scores = self.novelty_cache.scores(self.net, features)  # [B, nx, ny] or None
        costmaps = torch.cat(
            [
                self.net.member(features[b : b + 1], int(e), None if scores is None else scores[b])
                for b, e in enumerate(members)
            ]
        )  # [B, nx, ny]
        d_expert, d_learner, ess = self._visitations(items, costmaps, mppi_seed, 0)
        gradient = maxent_costmap_gradient(d_expert, d_learner) / len(batch)
        self.optimizer.zero_grad()
        costmaps.backward(gradient=gradient)
        grad_norm = self._optimizer_step(members)
        mismatch = 0.5 * (d_expert - d_learner).abs().sum(dim=(1, 2)).mean()
        seconds = time.perf_counter() - start
        return StepMetrics(float(mismatch), ess, seconds, len(batch), grad_norm)

    def _visitations(
        self, items: Sequence[DrivingItem], costmaps: torch.Tensor, mppi_seed: int, first: int
    ) -> tuple[torch.Tensor, torch.Tensor, float]:
        """(D_E, D_L) [B, nx, ny] on costmaps' device and dtype and the mean ESS of items'
        problems, solved as problems first .. first + B of the step's batched solve."""
        grid, x0, goal, expert = local_problems(items)
        if self.config.algo == "mppi":
            solution = self.solver.solve(
                x0, goal, costmaps.detach(), grid, seed=mppi_seed, first_problem=first
            )
            d_learner = state_visitation(
                solution.samples, grid, solution.weights, self.solver.config.cost_per_metre
            )
            ess = float(solution.ess.mean())
        else:
            d_learner = grid_visitation(
                costmaps.detach().cpu(), grid, x0, goal, self.config.vi_iterations
            )
            ess = math.nan
        d_learner = d_learner.to(device=costmaps.device, dtype=costmaps.dtype)
        per_metre = self.config.algo == "mppi" and self.solver.config.cost_per_metre
        d_expert = state_visitation(expert[:, None].to(costmaps.device), grid, per_metre=per_metre)
        return d_expert.to(costmaps.dtype), d_learner, ess

    def _optimizer_step(self, members: np.ndarray) -> float:
        """Clip (if set) and step on the gradients in place; returns their norm before clipping."""
        grad_norm = _gradient_norm(self.net.parameters())  # reads only: results unchanged
        if self.config.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.config.grad_clip)
        if isinstance(self.optimizer, MemberAdam):
            self.optimizer.step([int(e) for e in members])
        else:
            self.optimizer.step()
        return grad_norm

    def _parallel_step(
        self, loaded: dict[int, Sample], members: np.ndarray, mppi_seed: int
    ) -> StepMetrics:
        """``train_step`` as one rank of a data-parallel run (``riskmap.irl.distributed``).

        loaded: the batch's samples this rank loaded, by position in the global batch (its
        share, or every position when it replays the others' forwards); members: the global
        batch's members [B]. Returns the global batch's metrics (summed over the ranks).
        """
        assert self.parallel is not None and self._ddp is not None
        start = time.perf_counter()
        self.net.train()
        B = len(members)
        first, stop = self.parallel.share(B)
        items = {b: as_item(s) for b, s in loaded.items()}

        def features(positions: Sequence[int]) -> torch.Tensor:
            stacked = torch.stack([torch.as_tensor(items[b].features) for b in positions])
            return stacked.to(self.device)  # [len(positions), C, nx, ny]

        def replay(positions: Sequence[int]) -> None:  # the others' forwards, without gradient
            if self._replay and positions:
                with torch.no_grad():
                    chosen = features(positions)
                    for i, b in enumerate(positions):
                        self.net.member(chosen[i : i + 1], int(members[b]))

        own = list(range(first, stop))
        replay(list(range(first)))
        if own:
            costmaps = self._ddp(features(own), [int(members[b]) for b in own])  # [n, nx, ny]
            share = [items[b] for b in own]
            d_expert, d_learner, ess = self._visitations(share, costmaps, mppi_seed, first)
            gradient = maxent_costmap_gradient(d_expert, d_learner) / B
            mismatch = 0.5 * (d_expert - d_learner).abs().sum(dim=(1, 2)).sum()
            sums = torch.tensor([float(mismatch), ess * len(own)], dtype=torch.float64)
        else:  # an empty share: zeros through an eval forward (no dropout, no statistics)
            self.net.eval()
            costmaps = self._ddp(features([0]), [int(members[0])])
            self.net.train()
            gradient = torch.zeros_like(costmaps)
            sums = torch.zeros(2, dtype=torch.float64)
        replay(list(range(stop, B)))
        self.optimizer.zero_grad()
        costmaps.backward(gradient=gradient)  # DDP sums the ranks' gradients
        grad_norm = self._optimizer_step(members)
        totals = self.parallel.sum(sums.to(self.device)).cpu()
        seconds = time.perf_counter() - start
        return StepMetrics(float(totals[0]) / B, float(totals[1]) / B, seconds, B, grad_norm)

    @torch.no_grad()
    def costmaps(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        """CVaR_nu of the anchored members: features [B, C, nx, ny] (standardized) ->
        [B, nx, ny] on the CPU (computed on the trainer's device)."""
        self.net.eval()
        ensemble = self.net(features.to(self.device))  # [B, E, nx, ny]
        return torch.stack([torch.as_tensor(cvar(e, nu)) for e in ensemble]).cpu()

    def validation_mhd(self, samples: Samples, seed: int = 0) -> float:
        """Mean MHD [m] between the expert and the lowest-cost MPPI sample on CVaR_0 costmaps."""
        return float(np.mean(self.validation_distances(samples, seed)))

    def validation_distances(self, samples: Samples, seed: int = 0) -> list[float]:
        """Per-sample MHD [m] [n] of ``validation_mhd`` (n = min(validation_samples, len))."""
        count = min(self.config.validation_samples, len(samples))
        chosen = [as_item(samples[i]) for i in range(count)]
        features = torch.stack([torch.as_tensor(s.features) for s in chosen])
        grid, x0, goal, expert = local_problems(chosen)
        solution = self.solver.solve(x0, goal, self.costmaps(features), grid, seed=seed)
        best = solution.best_trajectory.cpu()
        return [float(modified_hausdorff(best[b], expert[b])) for b in range(len(chosen))]

    def state_dict(self) -> dict[str, Any]:
        """Everything a checkpoint needs, as plain data and tensors."""
        return {
            "format": CHECKPOINT_FORMAT,
            "epoch": self.epoch,
            "config": asdict(self.config),
            "feature_names": list(self.feature_names),
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "bootstrap": None if self.bootstrap is None else torch.from_numpy(self.bootstrap),
        }

    def load_state_dict(self, state: dict[str, Any], source: str = "checkpoint") -> None:
        """Restore from ``state_dict()``; refuses other features or formats, naming both."""
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(
                f"{source} has checkpoint format {state.get('format')!r}; this riskmap reads "
                f"format {CHECKPOINT_FORMAT}"
            )
        names = tuple(state["feature_names"])
        if names != self.feature_names:
            raise ValueError(
                f"{source} was trained on features {list(names)} ({len(names)}), but these "
                f"features are {list(self.feature_names)} ({len(self.feature_names)})"
            )
        saved = CostmapNetConfig.from_dict(dict(state.get("config", {}).get("model", {})))
        check_same_model(saved, self.config.model, source)
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.epoch = int(state["epoch"])
        mask = state.get("bootstrap")
        self.bootstrap = None if mask is None else np.asarray(mask, dtype=bool)

    def _mppi_seed(self, step: int) -> int:
        return (self.config.seed * 1_000_003 + self.epoch) * 10_007 + step


def check_same_model(saved: CostmapNetConfig, now: CostmapNetConfig, source: str) -> None:
    """ValueError naming every model field (``model.<field>``) that differs."""
    differing = [
        f"model.{k}: saved {v!r}, now {getattr(now, k)!r}"
        for k, v in asdict(saved).items()
        if getattr(now, k) != v
    ]
    if differing:
        raise ValueError(
            f"{source} was trained with other ensemble options; resume with the same ones "
            f"({'; '.join(differing)})"
        )


def draw_bootstrap(num_samples: int, members: int, fraction: float, seed: int) -> np.ndarray:
    """Member ownership of samples [N, E] bool: each entry True with probability ``fraction``
    (seeded by (seed, ``BOOTSTRAP_SEED_TAG``)); a sample no member drew gets one at random."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"bootstrap fraction must be in (0, 1], got {fraction}")
    rng = np.random.default_rng([seed, BOOTSTRAP_SEED_TAG])
    mask = rng.random((num_samples, members)) < fraction
    orphans = np.flatnonzero(~mask.any(axis=1))
    mask[orphans, rng.integers(0, members, size=len(orphans))] = True
    return mask


def _gradient_norm(parameters: Any) -> float:
    """L2 norm over all parameters' gradients (0 where none has one)."""
    norms = [p.grad.detach().norm() for p in parameters if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack(norms))) if norms else 0.0


def _draw_owner(owners: np.ndarray, rng: np.random.Generator) -> int:
    """One member among a sample's owners (bool [E]), uniformly."""
    candidates = np.flatnonzero(owners)
    return int(candidates[rng.integers(0, len(candidates))])


def local_problems(
    batch: Sequence[Sample],
) -> tuple[GridSpec, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The MPPI problems of B items, each in its map's frame (the map's low corner at (0, 0)).

    batch: items (``DrivingItem`` or dicts of its fields) whose maps share one resolution and
    shape. Returns (grid at origin (0, 0), x0 [B, 5] the expert's first state, goal [B, 3] its
    last x, y [m] and yaw [rad] (MPPI reads the yaw only with ``goal_heading_weight`` > 0),
    expert [B, T, 5] its states), float64, in map frames.
    """
    items = [as_item(s) for s in batch]
    grids = [s.grid for s in items]
    first = grids[0]
    for g in grids[1:]:
        if (g.resolution, g.shape) != (first.resolution, first.shape):
            raise ValueError(
                f"a batch needs maps of one resolution and shape; got {first.resolution} m, "
                f"{first.shape} and {g.resolution} m, {g.shape}"
            )
    origins = torch.tensor([g.origin for g in grids], dtype=torch.float64)  # [B, 2]
    expert = torch.stack([torch.as_tensor(s.expert, dtype=torch.float64) for s in items])
    expert = expert.clone()
    expert[..., :2] -= origins[:, None, :]
    local = GridSpec(origin=(0.0, 0.0), resolution=first.resolution, shape=first.shape)
    return local, expert[:, 0].clone(), expert[:, -1, :3].clone(), expert

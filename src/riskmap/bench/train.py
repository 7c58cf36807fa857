"""`riskmap bench train`: ms per IRL training sample, and the ensemble + CVaR forward.

Samples are synthetic and seeded (the paper's shapes: 12 x 160 x 160 features at 0.5 m, 75 expert
states at dt 0.1 along a gentle curve), so the benchmark needs no dataset. Timed after a warm-up
step, 2 threads:

- one training step of ``Trainer`` per batch of 12 (MPPI irl preset batched over the 12, state
  visitation, one member's forward and backward, Adam), reported per sample, for the linear and
  resnet ensembles (16 members);
- the same training step with the value-iteration baseline as the inner solve (``algo="vi"``,
  what ``riskmap train --algo vi`` runs), resnet ensemble: the like-for-like comparison that the
  10x target is checked on;
- the value-iteration baseline's inner solve alone on the same maps (soft value iteration to the
  goal cell + expected visitation, the trainer's sweeps), for reference;
- a 16-member forward + CVaR_0.9 on one 160 x 160 map, for both ensembles;
- ``profile``: the issue-18 model (resnet_sigmoid, E 16, batch 12) step by stage, ms per sample
  of wall and process CPU time: the MPPI solve, the two state visitations, the members' forward,
  the backward, the optimizer step and the rest (the real ``Trainer.train_step``, its callees
  timed in place), with the novelty prior fitted to the samples as training fits it and the
  irl preset's route guide on (``route_guide``);
- ``loading``: reading a training sample from its split folder (the synthetic samples written
  as ``riskmap simulate`` writes them: float16 features, zlib level 1), ms per sample: a
  ``DrivingDataset`` read (decode + standardize, what every epoch paid before) and a read from
  ``riskmap.data.cache.CachedSamples`` once loaded (what ``riskmap train`` pays after its first
  pass); the step ``profile`` runs on samples in memory, so an epoch costs the step plus this;
- ``growth``: one ``Trainer.train_epoch`` over N = 12, 24, 48 samples (``GROWTH_SAMPLES``),
  ms per epoch and per sample (linear: the per-sample time stays flat); ``--skip-growth`` skips
  it.

Every entry has median, min and max wall and CPU times; ``machine`` holds the thread count and
the load average before and after (the machine is shared: at 1 thread the CPU time is the
robust figure).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from riskmap.bench import growth_ratio, machine
from riskmap.bench.mppi import _summary, _time_wall_and_cpu
from riskmap.io import write_json_atomic

if TYPE_CHECKING:
    from riskmap.costmaps.networks import Kind
    from riskmap.data.item import DrivingItem

TARGET_RESNET_MS_PER_SAMPLE = 40.0
TARGET_ENSEMBLE_CVAR_MS = 50.0
BATCH = 12
TARGET_PROFILE_MS_PER_SAMPLE = 12.0
"""Issue 18's target [ms per sample] for resnet_sigmoid, E 16 (the ``profile`` entry)."""
GROWTH_SAMPLES = (12, 24, 48)
"""Training-set sizes of the growth sweep (one epoch each)."""
STAGES = ("mppi", "visitation", "novelty", "forward", "backward", "optimizer")
"""The stages of a training step the profile times (the rest is ``other``); ``novelty`` is the
novelty cache's lookup (``NoveltyCache``: warm after the warm-up step, as in every epoch after
the first; ``novelty_cold_ms_per_sample`` is a map's first scoring)."""
WITHIN_MPPI = ("route_guide",)
"""Parts of the ``mppi`` stage timed as well (``within_mppi_ms_per_sample``): the route guide's
host-side work (``guide.route_starts``: its Dijkstra searches, the bend test's corridor, the
pursuit drive and the tracking map); the rest of the stage is the compiled solve."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="benchmarks/train.json", help="JSON result path")
    parser.add_argument("--repeats", type=int, default=5, help="timed steps per entry")
    parser.add_argument("--threads", type=int, default=2, help="torch and numba threads")
    parser.add_argument(
        "--skip-growth", action="store_true", help="do not time the growth over dataset size"
    )


def run(args: argparse.Namespace) -> int:
    import numba
    import torch

    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()[0]
    repeats = max(int(args.repeats), 1)
    samples = synthetic_samples(BATCH)
    profile = _profile("resnet_sigmoid", samples, repeats)
    loading = _loading(samples, repeats)
    growth = None if args.skip_growth else _growth(max(repeats // 2, 1))
    results: dict[str, Any] = {}
    kinds: tuple[Kind, ...] = ("linear", "resnet")
    for kind in kinds:
        results[f"train_step_{kind}"] = _bench_train_step(kind, samples, repeats)
        results[f"ensemble_cvar_{kind}"] = _bench_ensemble(kind, repeats * 2)
    results["train_step_resnet_vi"] = _bench_train_step(
        "resnet", samples, max(repeats // 2, 1), algo="vi"
    )
    results["value_iteration_inner"] = _bench_value_iteration(samples, repeats)
    ours = results["train_step_resnet"]["median_ms_per_problem"]
    vi = results["train_step_resnet_vi"]["median_ms_per_problem"]
    report: dict[str, Any] = {
        "benchmark": "train",
        "results": results,
        "profile": profile,
        "loading": loading,
        "targets": {
            "resnet_sigmoid_ms_per_sample": {
                "target": TARGET_PROFILE_MS_PER_SAMPLE,
                "got": profile["median_ms_per_problem"],
                "met": profile["median_ms_per_problem"] <= TARGET_PROFILE_MS_PER_SAMPLE,
            },
            "resnet_ms_per_sample": {
                "target": TARGET_RESNET_MS_PER_SAMPLE,
                "got": ours,
                "met": ours <= TARGET_RESNET_MS_PER_SAMPLE,
            },
            "ensemble_cvar_ms": {
                "target": TARGET_ENSEMBLE_CVAR_MS,
                "got": results["ensemble_cvar_resnet"]["median_ms"],
                "met": results["ensemble_cvar_resnet"]["median_ms"] <= TARGET_ENSEMBLE_CVAR_MS,
            },
            "value_iteration_over_ours": {"target": 10.0, "got": vi / ours, "met": vi / ours >= 10},
        },
        "machine": machine(args.threads),
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    report["machine"]["load_average_1min"] = {"before": load_before, "after": os.getloadavg()[0]}
    if growth is not None:
        report["growth"] = growth
    for name, entry in results.items():
        print(
            f"{name:<26} median {entry['median_ms']:8.1f} ms  (min {entry['min_ms']:.1f}, "
            f"max {entry['max_ms']:.1f})  per sample {entry['median_ms_per_problem']:.1f} ms"
            f"  (cpu median {entry['cpu_median_ms']:.1f} ms)"
        )
    for name, target in report["targets"].items():
        got, goal, met = target["got"], target["target"], target["met"]
        print(f"target {name}: got {got:.2f}, target {goal}, met: {met}")
    stages = profile["stages_ms_per_sample"]
    print(
        "profile (resnet_sigmoid, ms per sample, wall / cpu): "
        + ", ".join(f"{k} {v['wall']:.2f} / {v['cpu']:.2f}" for k, v in stages.items())
    )
    print(
        "loading a sample (cpu ms): from its file "
        f"{loading['file']['cpu_median_ms_per_sample']:.2f}, cached "
        f"{loading['cached']['cpu_median_ms_per_sample']:.4f}"
    )
    if growth is not None:
        cells = ", ".join(
            f"N {r['samples']}: {r['median_ms_per_sample']:.1f} ms" for r in growth["over_samples"]
        )
        print(f"growth over dataset size (per sample): {cells}")
    print(f"threads: {args.threads}")
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")
    return 0


def synthetic_samples(count: int, seed: int = 0) -> list[DrivingItem]:
    """Seeded training samples of the paper's shapes (see the module docstring)."""
    import numpy as np
    import torch

    from riskmap.data.item import DrivingItem
    from riskmap.grid import GridSpec

    rng = np.random.default_rng(seed)
    samples = []
    for i in range(count):
        grid = GridSpec.centered(center=(50.0 * i, 0.0), size_m=(80.0, 80.0), resolution=0.5)
        features = rng.normal(size=(12, *grid.shape)).astype(np.float32)
        t = np.linspace(0.0, 1.0, 75)
        bend = rng.uniform(-8.0, 8.0)
        x = 50.0 * i - 20.0 + 40.0 * t
        y = bend * np.sin(np.pi * t)
        heading = np.arctan2(np.gradient(y), np.gradient(x))
        expert = np.column_stack([x, y, heading, np.full(75, 40.0 / 7.5), np.zeros(75)])
        samples.append(
            DrivingItem(
                features=torch.from_numpy(features), expert=torch.from_numpy(expert), grid=grid
            )
        )
    return samples


def _bench_train_step(
    kind: Kind, samples: list[DrivingItem], repeats: int, algo: str = "mppi"
) -> dict[str, Any]:
    import numpy as np

    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.irl.trainer import TrainConfig, Trainer

    config = TrainConfig(model=CostmapNetConfig(kind=kind), algo=algo)  # type: ignore[arg-type]
    trainer = Trainer(config, [str(i) for i in range(12)])
    members = np.arange(len(samples)) % trainer.config.model.members
    counter = {"step": 0}

    def step() -> None:
        counter["step"] += 1
        trainer.train_step(samples, members, mppi_seed=counter["step"])

    wall, cpu = _time_wall_and_cpu(step, repeats, warmup=1)
    entry = _summary(wall, len(samples), cpu)
    entry.update(
        {
            "kind": kind,
            "algo": algo,
            "batch": len(samples),
            "members": config.model.members,
            "route_guide": config.mppi.route_guide,
        }
    )
    return entry


def _profile(kind: Kind, samples: list[DrivingItem], repeats: int) -> dict[str, Any]:
    """One ``Trainer.train_step`` per batch, its stages timed in place (module docstring)."""
    import numpy as np

    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.irl.trainer import TrainConfig, Trainer

    trainer = Trainer(TrainConfig(model=CostmapNetConfig(kind=kind)), [str(i) for i in range(12)])
    trainer.fit_novelty(samples)
    members = np.arange(len(samples)) % trainer.config.model.members
    cold = _novelty_cold_ms(trainer, samples[0])
    spent: dict[str, list[float]] = {name: [0.0, 0.0] for name in STAGES + WITHIN_MPPI}
    step_seed = iter(range(1, 10_000))
    with _timed_stages(trainer, spent):
        trainer.train_step(samples, members, mppi_seed=0)  # warm-up
        for total in spent.values():
            total[:] = [0.0, 0.0]
        wall, cpu = _time_wall_and_cpu(
            lambda: trainer.train_step(samples, members, mppi_seed=next(step_seed)), repeats, 0
        )
    n = len(samples) * repeats
    per_sample = {name: {"wall": w * 1e3 / n, "cpu": c * 1e3 / n} for name, (w, c) in spent.items()}
    stages = {name: per_sample[name] for name in STAGES}
    stages["other"] = {
        "wall": sum(wall) / n - sum(v["wall"] for v in stages.values()),
        "cpu": sum(cpu) / n - sum(v["cpu"] for v in stages.values()),
    }
    entry = _summary(wall, len(samples), cpu)
    entry.update(
        {
            "kind": kind,
            "batch": len(samples),
            "members": trainer.config.model.members,
            "cpu_median_ms_per_problem": entry["cpu_median_ms"] / len(samples),
            "stages_ms_per_sample": stages,
            "within_mppi_ms_per_sample": {name: per_sample[name] for name in WITHIN_MPPI},
            "route_guide": trainer.solver.config.route_guide,
            "novelty_cold_ms_per_sample": cold,
        }
    )
    return entry


def _loading(samples: list[DrivingItem], repeats: int) -> dict[str, Any]:
    """ms per sample of reading ``samples`` back from a split folder they are written to, from
    the files and from a ``CachedSamples`` over them (module docstring)."""
    import tempfile

    import numpy as np

    from riskmap.data.cache import CachedSamples
    from riskmap.data.dataset import DrivingDataset
    from riskmap.data.sample import Sample
    from riskmap.data.writer import DatasetWriter
    from riskmap.mapping.features import FEATURE_NAMES

    with tempfile.TemporaryDirectory(prefix="riskmap-bench-train-") as root:
        writer = DatasetWriter(
            root, "train", {"preset": "bench"}, dt_s=0.1, horizon_steps=len(samples[0].expert)
        )
        for i, item in enumerate(samples):
            pose = np.array([*np.asarray(item.expert)[0, :2], 0.0, 0.0])  # x, y, z [m], yaw
            writer.write(
                Sample(
                    f"s{i:04d}",
                    np.asarray(item.features),
                    FEATURE_NAMES,
                    item.grid,
                    np.asarray(item.expert),
                    pose,
                    "bench",
                    float(i),
                )
            )
        writer.finalize()
        dataset = DrivingDataset(root)
        cached = CachedSamples(dataset, 2**40)

        def read(source: Any) -> Callable[[], None]:
            def every() -> None:
                for i in range(len(source)):
                    source[i]

            return every

        entries = {}
        for name, source in (("file", dataset), ("cached", cached)):
            wall, cpu = _time_wall_and_cpu(read(source), repeats, warmup=1)
            entry = _summary(wall, len(samples), cpu)
            entry["cpu_median_ms_per_sample"] = entry["cpu_median_ms"] / len(samples)
            entries[name] = entry
    return entries | {"samples": len(samples), "features": [12, *samples[0].grid.shape]}


def _novelty_cold_ms(trainer: Any, sample: DrivingItem) -> dict[str, float]:
    """Median wall and CPU ms of scoring one map's novelty (a first epoch's cost per sample,
    which the cache saves in every later epoch); 0 without a novelty prior."""
    import torch

    novelty = trainer.net.novelty
    if novelty is None:
        return {"wall": 0.0, "cpu": 0.0}
    features = torch.as_tensor(sample.features)[None]
    wall, cpu = _time_wall_and_cpu(lambda: novelty.score(features), 5, warmup=1)
    return {"wall": sorted(wall)[2], "cpu": sorted(cpu)[2]}


@contextmanager
def _timed_stages(trainer: Any, spent: dict[str, list[float]]) -> Iterator[None]:
    """Within the block, the trainer's callees add their [wall s, cpu s] to ``spent``."""
    import torch

    import riskmap.irl.trainer as trainer_module
    import riskmap.mppi.solver as solver_module

    def timed(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            wall, cpu = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name][0] += time.perf_counter() - wall
                spent[name][1] += time.process_time() - cpu

        return wrapper

    saved = (
        trainer_module.state_visitation,
        torch.Tensor.backward,
        trainer.solver.solve,
        trainer.net.member,
        trainer.optimizer.step,
        trainer.novelty_cache.scores,
        solver_module.route_starts,
    )
    trainer_module.state_visitation = timed("visitation", saved[0])
    torch.Tensor.backward = timed("backward", saved[1])  # type: ignore[method-assign]
    trainer.solver.solve = timed("mppi", saved[2])
    trainer.net.member = timed("forward", saved[3])
    trainer.optimizer.step = timed("optimizer", saved[4])
    trainer.novelty_cache.scores = timed("novelty", saved[5])
    solver_module.route_starts = timed("route_guide", saved[6])
    try:
        yield
    finally:
        trainer_module.state_visitation = saved[0]
        torch.Tensor.backward = saved[1]  # type: ignore[method-assign]
        solver_module.route_starts = saved[6]
        del trainer.solver.solve, trainer.net.member, trainer.optimizer.step
        del trainer.novelty_cache.scores


def _growth(repeats: int) -> dict[str, Any]:
    """``Trainer.train_epoch`` over ``GROWTH_SAMPLES`` samples (resnet_sigmoid, E 16)."""
    from riskmap.costmaps.networks import CostmapNetConfig
    from riskmap.irl.trainer import TrainConfig, Trainer

    config = TrainConfig(model=CostmapNetConfig(kind="resnet_sigmoid"))
    rows = []
    for count in GROWTH_SAMPLES:
        samples = synthetic_samples(count)
        trainer = Trainer(config, [str(i) for i in range(12)])

        def epoch(t: Trainer = trainer, s: list[DrivingItem] = samples) -> None:
            t.train_epoch(s)

        wall, cpu = _time_wall_and_cpu(epoch, repeats, warmup=1)
        entry = _summary(wall, count, cpu)
        entry.update(
            {
                "samples": count,
                "median_ms_per_sample": entry["median_ms"] / count,
                "cpu_median_ms_per_sample": entry["cpu_median_ms"] / count,
            }
        )
        rows.append(entry)
    return {
        "over_samples": rows,
        "samples_time_ratio_over_size_ratio": growth_ratio(rows, "samples"),
        "samples_cpu_ratio_over_size_ratio": growth_ratio(rows, "samples", "cpu_median_ms"),
        "kind": "resnet_sigmoid",
        "batch": config.batch_size,
    }


def _bench_ensemble(kind: Kind, repeats: int) -> dict[str, Any]:
    import torch

    from riskmap.costmaps.cvar import cvar
    from riskmap.costmaps.networks import CostmapNetConfig, build_costmap_net

    net = build_costmap_net(CostmapNetConfig(kind=kind), in_channels=12).eval()
    features = torch.randn(1, 12, 160, 160)

    def forward() -> None:
        with torch.no_grad():
            cvar(net(features)[0], 0.9)

    wall, cpu = _time_wall_and_cpu(forward, repeats, warmup=2)
    entry = _summary(wall, 1, cpu)
    entry.update({"kind": kind, "members": 16, "map": [12, 160, 160]})
    return entry


def _bench_value_iteration(samples: list[DrivingItem], repeats: int) -> dict[str, Any]:
    import torch

    from riskmap.irl.trainer import TrainConfig, local_problems
    from riskmap.irl.value_iteration import expected_visitation, soft_value_iteration

    iterations = TrainConfig().vi_iterations

    grid, x0, goal, _ = local_problems(samples)
    cells = grid.world_to_cell(torch.cat([x0[:, :2], goal[:, :2]]).double())
    costmaps = torch.rand(len(samples), *grid.shape, dtype=torch.float64)

    def solve_all() -> None:
        for b in range(len(samples)):
            start = (int(cells[b, 0]), int(cells[b, 1]))
            target = (int(cells[len(samples) + b, 0]), int(cells[len(samples) + b, 1]))
            log_policy = soft_value_iteration(costmaps[b], target, iterations)
            expected_visitation(log_policy, start, target, steps=iterations)

    wall, cpu = _time_wall_and_cpu(solve_all, max(repeats // 2, 1), warmup=0)
    entry = _summary(wall, len(samples), cpu)
    entry.update({"iterations": iterations, "what": "inner solve only (no network step)"})
    return entry

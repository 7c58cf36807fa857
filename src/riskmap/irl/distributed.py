"""Data-parallel training under ``torchrun``: which rank takes which samples, and the process
group.

``torchrun --nproc-per-node N riskmap train ...`` starts N processes with RANK, WORLD_SIZE,
LOCAL_RANK and LOCAL_WORLD_SIZE set; ``DataParallel.from_environment`` reads them and joins the
process group (gloo on the CPU, nccl on CUDA). Every rank draws the same sample order and member
draws (seeded by (seed, epoch)), so all agree on each global batch without communicating; rank
r takes the contiguous share ``share(B, r, N)`` of it: its forward and backward through
``torch.nn.parallel.DistributedDataParallel`` (the gradients summed over ranks; each rank's
gradient is already divided by the global batch size B), its MPPI problems as problems
``first .. stop`` of the one-process batched solve (the same noise, ``MPPI.solve(first_problem=)``),
then every rank takes the same optimizer step with the global batch's members. Rank 0 alone
writes the run folder.

Networks whose training forward draws random numbers or updates buffers (the resnets' dropout
and BatchNorm statistics) also replay, without gradient, the forward of the other ranks' samples
in batch order, so every rank's torch generator and BatchNorm statistics are the one-process
run's (``needs_replay``); the linear kinds skip it. A rank whose share is empty (a last batch
smaller than N) backpropagates zeros through an eval-mode forward of the batch's first sample,
so the collective still completes with the same sum.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch

ENVIRONMENT = ("RANK", "WORLD_SIZE", "LOCAL_RANK")
"""What torchrun sets and ``from_environment`` reads (LOCAL_WORLD_SIZE too, if set)."""


@dataclass(frozen=True)
class DataParallel:
    """This process's place among the ranks of a data-parallel run."""

    rank: int
    """This process's rank in [0, world_size)."""
    world_size: int
    """N, processes in the run (>= 2; one process needs no ``DataParallel``)."""
    local_rank: int
    """Its rank on this machine (the GPU it takes with ``--device cuda``)."""
    local_world_size: int
    """Processes on this machine (they share its CPU threads)."""
    backend: str
    """The process group's backend: "gloo" (CPU) or "nccl" (CUDA)."""
    owns_group: bool = False
    """Whether ``from_environment`` created the process group (``close`` then destroys it)."""

    @property
    def is_writer(self) -> bool:
        """Whether this rank writes the run folder (rank 0)."""
        return self.rank == 0

    @staticmethod
    def from_environment(device: torch.device) -> DataParallel | None:
        """The run's ranks from torchrun's environment, joining the process group (unless one is
        initialized already); None without torchrun or with WORLD_SIZE 1. ValueError naming the
        variable for values torchrun would not set."""
        import torch.distributed as dist

        world = _environment_int("WORLD_SIZE", 1)
        if world <= 1:
            return None
        rank = _environment_int("RANK", 0)
        if not rank < world:
            raise ValueError(f"RANK must lie in [0, WORLD_SIZE = {world}), got {rank}")
        local_rank = _environment_int("LOCAL_RANK", rank)
        local_world = _environment_int("LOCAL_WORLD_SIZE", world)
        backend = "nccl" if device.type == "cuda" else "gloo"
        if not dist.is_available():
            raise ValueError("this torch has no torch.distributed; data-parallel runs need it")
        owns = not dist.is_initialized()
        if owns:
            dist.init_process_group(backend=backend)
        return DataParallel(rank, world, local_rank, max(local_world, 1), backend, owns)

    def close(self) -> None:
        """Leave the process group if ``from_environment`` created it."""
        import torch.distributed as dist

        if self.owns_group and dist.is_initialized():
            dist.destroy_process_group()

    def share(self, batch: int) -> tuple[int, int]:
        """This rank's samples [first, stop) of a global batch of ``batch``."""
        return share(batch, self.rank, self.world_size)

    def sum(self, values: torch.Tensor) -> torch.Tensor:
        """``values`` summed over the ranks (a new tensor; every rank gets the sum)."""
        import torch.distributed as dist

        total = values.clone()
        dist.all_reduce(total)
        return total

    def barrier(self) -> None:
        """Wait for every rank."""
        import torch.distributed as dist

        dist.barrier()


def world_size_of_environment() -> int:
    """WORLD_SIZE as torchrun set it (1 without torchrun); ValueError if it is not an integer."""
    return max(_environment_int("WORLD_SIZE", 1), 1)


def _environment_int(name: str, default: int) -> int:
    """An integer >= 0 from the environment (``default`` if unset); ValueError naming it."""
    text = os.environ.get(name)
    if text is None:
        return default
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise ValueError(
            f"environment variable {name} must be an integer >= 0 (torchrun sets it), got {text!r}"
        )
    return value


def share(batch: int, rank: int, world_size: int) -> tuple[int, int]:
    """Rank ``rank``'s contiguous share [first, stop) of ``batch`` samples among ``world_size``
    ranks: sizes differ by at most one, the first ``batch % world_size`` ranks one larger; empty
    for ranks >= batch."""
    if world_size < 1 or not 0 <= rank < world_size or batch < 0:
        raise ValueError(
            f"need 0 <= rank < world_size and batch >= 0, got rank {rank}, world_size "
            f"{world_size}, batch {batch}"
        )
    base, extra = divmod(batch, world_size)
    first = rank * base + min(rank, extra)
    return first, first + base + (1 if rank < extra else 0)


def check_world_size(world_size: int, batch_size: int, samples: int) -> None:
    """ValueError unless every rank gets a sample of a full batch: world_size <= min(batch_size,
    samples)."""
    batch = min(batch_size, samples)
    if world_size > batch:
        raise ValueError(
            f"torchrun's world size {world_size} (WORLD_SIZE, --nproc-per-node x nodes) is larger "
            f"than the batch of {batch} samples (--batch_size {batch_size}, {samples} training "
            f"samples): each rank needs a share; run at most {batch} processes or raise "
            f"--batch_size"
        )


def needs_replay(net: torch.nn.Module) -> bool:
    """Whether a training forward draws random numbers or updates buffers (dropout > 0, or
    BatchNorm statistics): then ranks replay each other's forwards (module docstring)."""
    dropout = float(getattr(net, "dropout", 0.0) or 0.0)
    norms = any(isinstance(m, torch.nn.modules.batchnorm._BatchNorm) for m in net.modules())
    return dropout > 0.0 or norms


def sum_hook(state: Any, bucket: Any) -> Any:
    """DDP communication hook: all-reduce a gradient bucket as a sum (DDP's default divides by
    the world size; the trainer's gradients are already divided by the global batch size)."""
    import torch.distributed as dist

    del state
    future = dist.all_reduce(bucket.buffer(), async_op=True).get_future()
    return future.then(lambda done: done.value()[0])


# DDP checks a hook's annotations as objects; under ``from __future__ import annotations`` they
# are strings, so they are set here.
sum_hook.__annotations__ = {
    "state": object,
    "bucket": torch.distributed.GradBucket,
    "return": torch.futures.Future[torch.Tensor],
}


class MemberCostmaps(torch.nn.Module):
    """The module DDP wraps: forward(features [B, C, nx, ny], members [B]) -> member
    members[b]'s raw costmap of sample b, [B, nx, ny] (what one training step differentiates)."""

    def __init__(self, net: torch.nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, features: torch.Tensor, members: list[int]) -> torch.Tensor:
        member: Any = self.net.member  # CostmapEnsemble.member
        return torch.cat([member(features[b : b + 1], e) for b, e in enumerate(members)])


def wrap(net: torch.nn.Module, device: torch.device) -> Any:
    """``MemberCostmaps(net)`` in DistributedDataParallel, gradients summed (``sum_hook``),
    buffers not broadcast (every rank keeps the same ones by replay)."""
    import inspect

    from torch.nn.parallel import DistributedDataParallel

    ids = [device.index] if device.type == "cuda" and device.index is not None else None
    options = inspect.signature(DistributedDataParallel.__init__).parameters
    no_sync = "forward_sync_buffers" if "forward_sync_buffers" in options else "broadcast_buffers"
    keywords: dict[str, Any] = {no_sync: False}  # torch >= 2.13 renamed broadcast_buffers
    # find_unused_parameters=False: a member is rows of tensors every member shares, so each
    # forward reads every trainable tensor (an empty share's zero forward too)
    model = DistributedDataParallel(
        MemberCostmaps(net), device_ids=ids, find_unused_parameters=False, **keywords
    )
    model.register_comm_hook(None, sum_hook)
    return model


def rank_device(device: torch.device, parallel: DataParallel | None) -> torch.device:
    """The device of this process: with several processes on a machine and ``cuda``, the GPU of
    its LOCAL_RANK (an explicit cuda:N is refused: the processes would share one GPU)."""
    from riskmap.device import resolve_device

    if device.type != "cuda" or parallel is None or parallel.local_world_size == 1:
        return device
    if device.index not in (None, 0):
        raise ValueError(
            f"--device {device} under torchrun with {parallel.local_world_size} processes per "
            "machine: pass --device cuda (each process takes the GPU of its LOCAL_RANK)"
        )
    mine = resolve_device(f"cuda:{parallel.local_rank}", "--device (cuda:LOCAL_RANK)")
    torch.cuda.set_device(mine)
    return mine


THREADS_VARIABLE = "OMP_NUM_THREADS"
"""The standard OpenMP variable a run's default thread count follows where it is set (as torch,
MKL and torchrun read it)."""


def set_threads(threads: int | None, processes: int = 1) -> int:
    """Set torch's and numba's thread counts: ``threads``; else ``OMP_NUM_THREADS`` where it is
    set (``environment_threads``); else the machine's cores (its CPU affinity) divided among
    ``processes`` processes, at least 1. Returns the count."""
    import numba

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    count = threads if threads is not None else environment_threads()
    if count is None:
        count = max(1, cores // max(processes, 1))
    # numba first: both may drive one OpenMP runtime (torch's libgomp), where numba's call can
    # reset torch's count (measured: 4 -> 1 after numba.set_num_threads(1)); torch's call last
    numba.set_num_threads(min(count, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    torch.set_num_threads(count)
    return count


def environment_threads() -> int | None:
    """The thread count ``OMP_NUM_THREADS`` asks for (its first entry: OpenMP allows a list per
    nesting level), None where it is unset or empty; ValueError naming it unless an integer >= 1.
    """
    value = os.environ.get(THREADS_VARIABLE, "").strip()
    if not value:
        return None
    first = value.split(",")[0].strip()
    if not first.isdigit() or int(first) < 1:
        raise ValueError(
            f"{THREADS_VARIABLE}={value!r}: must be an integer >= 1 (or unset; --threads "
            "overrides it)"
        )
    return int(first)


__all__ = [
    "DataParallel",
    "check_world_size",
    "environment_threads",
    "needs_replay",
    "rank_device",
    "set_threads",
    "share",
    "world_size_of_environment",
    "wrap",
]

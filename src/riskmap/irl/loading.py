"""Loading an epoch's training samples through a ``torch.utils.data.DataLoader``.

``load_batches(samples, batches, workers, seed, epoch)`` yields, for each list of sample indices
in ``batches`` (the trainer's plan of an epoch, in step order), the list of those samples. With
``workers`` = 0 they load in this process, in order; with more, that many worker processes load
the next batches while this one trains (each yields its batches in the plan's order, so the
result is the same). The loader draws its base seed from its own generator (seeded by the run's
seed and epoch), never from torch's global one, which the dropout of the training forward reads.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import torch

LOADER_SEED_TAG = 7_919
"""The loader's generator is seeded with (seed * LOADER_SEED_TAG + epoch)."""


def load_batches(
    samples: Any, batches: Sequence[Sequence[int]], workers: int, seed: int, epoch: int
) -> Iterator[list[Any]]:
    """The samples of each index list of ``batches`` (see the module docstring)."""
    if not (isinstance(workers, int) and workers >= 0):
        raise ValueError(f"loader_workers must be an integer >= 0, got {workers!r}")
    if not batches:
        return iter(())
    generator = torch.Generator().manual_seed(seed * LOADER_SEED_TAG + epoch)
    loader = torch.utils.data.DataLoader(
        samples,
        batch_sampler=[list(b) for b in batches],
        collate_fn=_as_list,
        num_workers=workers,
        generator=generator,
    )
    return iter(loader)


def _as_list(items: list[Any]) -> list[Any]:
    """The DataLoader's collate: the samples as they are (a batch is a list of items)."""
    return items


__all__ = ["load_batches"]

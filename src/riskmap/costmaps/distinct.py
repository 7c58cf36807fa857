"""Bit-distinct cells of a feature map, found by a verified 64-bit hash (no sort of rows).

A drive's map is mostly unknown cells whose features repeat: scoring each distinct cell once
and gathering gives every cell the bits it would get alone (the novelty score, ``novelty.py``).
"""

from __future__ import annotations

import functools

import numpy as np
import torch

ROW_HASH_SEED = 0
"""Seed of the hash multipliers (any value: the hash is verified)."""


def distinct_columns(cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The bit-distinct columns of a float32 or float64 tensor [C, n] (n cells of C features,
    channel-first, any strides) and where each went: (distinct [U, C] row-major, inverse int64
    [n]) with
    ``distinct[inverse]`` equal to ``cells.T`` bit for bit.

    Columns are grouped by a 64-bit hash of their bits (one sort of n integers), the grouping
    then checked bit for bit; on a hash collision every cell is kept (distinct = cells.T,
    inverse = arange(n)), so the result is exact either way. -0.0 and 0.0 differ here. The
    distinct cells come in the order of their hashes (the same as ``distinct_rows``'), row-major:
    a column-major [U, C] view gives other bits downstream (the matrix product and the row sums
    read it in another order; measured).
    """
    if cells.ndim != 2 or cells.dtype not in (torch.float32, torch.float64):
        raise ValueError(
            f"cells must be a float32 or float64 tensor [C, n], got {cells.dtype} "
            f"{list(cells.shape)}"
        )
    C, n = cells.shape
    everything = (cells.T.contiguous(), torch.arange(n, device=cells.device))
    if n == 0:
        return everything
    bits = cells.view(torch.int32 if cells.dtype == torch.float32 else torch.int64)  # [C, n]
    multipliers = _multipliers(C).to(cells.device)  # [C]
    key = (bits.to(torch.int64) * multipliers[:, None]).sum(0)  # [n], wraps modulo 2^64
    _, inverse = torch.unique(key, return_inverse=True)  # [n] in [0, U)
    pick = torch.empty(int(inverse.max()) + 1, dtype=torch.int64, device=cells.device)
    pick.scatter_(0, inverse, torch.arange(n, device=cells.device))  # a cell of each key
    if not torch.equal(bits.index_select(1, pick[inverse]), bits):  # a collision: keep every cell
        return everything
    return cells.index_select(1, pick).T.contiguous(), inverse  # [U, C], row-major


@functools.cache
def _multipliers(C: int) -> torch.Tensor:
    """The hash's odd multipliers [C] int64, one per feature (seeded by ``ROW_HASH_SEED``)."""
    odd = np.random.default_rng(ROW_HASH_SEED).integers(1, 2**62, C) | 1
    return torch.as_tensor(odd, dtype=torch.int64)


def distinct_rows(rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The bit-distinct rows of a float32 or float64 tensor [n, C] and where each row went:
    (distinct [U, C], inverse int64 [n]) with ``distinct[inverse]`` equal to rows bit for bit
    (``distinct_columns`` of ``rows.T``: the same hash, the same verification)."""
    if rows.ndim != 2 or rows.dtype not in (torch.float32, torch.float64):
        raise ValueError(
            f"rows must be a float32 or float64 tensor [n, C], got {rows.dtype} {list(rows.shape)}"
        )
    return distinct_columns(rows.T)

"""Exact order statistics over an ensemble's members, compiled: CVaR's tail and the median anchor.

A closed-loop refresh takes, for every cell, the members' tail (``riskmap.costmaps.cvar``: the
k largest or smallest of E = 16 costs) and, for every member, its median over the map (the
``median`` anchor). ``torch.topk`` over the member axis and ``Tensor.median`` took 2.6-4.3 and
4.9 ms per 160 x 160 map at one thread (a drive's recorded maps). Both are selections, so the
values they return are elements of the input, and any exact selection returns the same values
bit for bit: these kernels return those same values (tested against torch, ties included) in
1.2 ms (the tail at nu 0.9, k 2; a full sort at nu 0 about 3 ms) and 2.9 ms. The one thing a
selection leaves open is which of two equal elements it returns; equal floats differ in their
bits only as -0.0 and +0.0, so only a tie between those could give a zero of the other sign.
"""

from __future__ import annotations

import numba
import numpy as np
import torch


@numba.njit(cache=True, nogil=True)
def _tail_into(src, dst, k, largest):  # pragma: no cover - compiled
    """dst [N, E] at ranks E - k ... E - 1 (largest) or 0 ... k - 1 (smallest): the k largest
    (smallest) of src [N, E] (finite) per row, ascending; the other ranks untouched. Each
    member passes once through a k-long buffer of min/max steps (no data-dependent branch)."""
    N, E = src.shape
    buf = np.empty(k, dtype=src.dtype)  # largest: descending; smallest: ascending
    for c in range(N):
        if largest:
            buf[:] = -np.inf
            for e in range(E):
                t = src[c, e]
                for r in range(k):
                    hi = max(buf[r], t)
                    t = min(buf[r], t)
                    buf[r] = hi
            for r in range(k):
                dst[c, E - 1 - r] = buf[r]
        else:
            buf[:] = np.inf
            for e in range(E):
                t = src[c, e]
                for r in range(k):
                    lo = min(buf[r], t)
                    t = max(buf[r], t)
                    buf[r] = lo
            for r in range(k):
                dst[c, r] = buf[r]


@numba.njit(cache=True, nogil=True)
def _lower_medians(x, out):  # pragma: no cover - compiled
    """out [B, E] = the element of rank (N - 1) // 2 (the lower median, ``torch.median``'s) of
    each map x[b, e] [nx, ny] (N = nx ny cells), by quickselect on a copy of its cells."""
    B, E, nx, ny = x.shape
    N = nx * ny
    buf = np.empty(N, dtype=x.dtype)
    want = (N - 1) // 2
    for m in range(B * E):
        b, e = m // E, m % E
        for i in range(nx):
            for j in range(ny):
                buf[i * ny + j] = x[b, e, i, j]
        lo, hi = 0, N - 1
        while lo < hi:
            mid = (lo + hi) // 2  # median of three as the pivot
            p, q, r = buf[lo], buf[mid], buf[hi]
            if p > q:
                p, q = q, p
            if q > r:
                q = r
                if p > q:
                    q = p
            pivot = q
            i, j = lo, hi
            while i <= j:
                while buf[i] < pivot:
                    i += 1
                while buf[j] > pivot:
                    j -= 1
                if i <= j:
                    buf[i], buf[j] = buf[j], buf[i]
                    i += 1
                    j -= 1
            if want <= j:
                hi = j
            elif want >= i:
                lo = i
            else:
                break
        out[b, e] = buf[want]


def tail_sorted(costmaps: torch.Tensor, k: int, largest: bool) -> torch.Tensor:
    """costmaps [E, ...] (CPU, float32 or float64, finite) -> a tensor of its shape and strides
    holding, per cell, the k largest (``largest``) or smallest members ascending at ranks
    E - k ... E - 1 (or 0 ... k - 1) and 0 at the others: what ``torch.topk`` (``torch.sort``
    for k = E) put there, the same values (see the module docstring)."""
    E = int(costmaps.shape[0])
    if not 1 <= k <= E:
        raise ValueError(f"k must be in [1, {E}] (the members), got {k}")
    src = costmaps.detach()
    out = torch.empty_like(src) if k == E else torch.zeros_like(src)  # torch.sort's strides
    # [cells, E] views: contiguous rows for a channels-last ensemble ([E, nx, ny] strides 1, ...)
    rows_in, rows_out = src.reshape(E, -1), out.reshape(E, -1)
    same = rows_out.untyped_storage().data_ptr() == out.untyped_storage().data_ptr()
    if not same:  # reshape copied (a layout whose cells do not merge): fill it, copy back
        _tail_into(rows_in.numpy().T, rows_out.numpy().T, int(k), bool(largest))
        return out.copy_(rows_out.reshape(out.shape))
    _tail_into(rows_in.numpy().T, rows_out.numpy().T, int(k), bool(largest))
    return out


def lower_medians(values: torch.Tensor) -> torch.Tensor:
    """values [B, E, nx, ny] (CPU, float32 or float64) -> [B, E]: each member map's lower median
    over its cells, the values ``values.flatten(2).median(dim=2).values`` gives."""
    if values.ndim != 4 or values.shape[2] * values.shape[3] == 0:
        raise ValueError(f"values must be [B, E, nx, ny] with cells, got {list(values.shape)}")
    B, E = int(values.shape[0]), int(values.shape[1])
    out = np.empty((B, E), dtype=values.detach().numpy().dtype)
    _lower_medians(values.detach().numpy(), out)
    return torch.from_numpy(out)


def can_select(tensor: torch.Tensor) -> bool:
    """Whether the kernels take ``tensor``: on the CPU, float32 or float64, no gradient."""
    return (
        tensor.device.type == "cpu"
        and tensor.dtype in (torch.float32, torch.float64)
        and not (tensor.requires_grad and torch.is_grad_enabled())
    )

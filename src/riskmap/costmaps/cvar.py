"""Conditional value at risk over an ensemble of costmaps (paper eqs. 5-6).

With E members a cell's costs are an empirical distribution of E equally likely atoms. For
nu in [0, 1], CVaR_nu is the mean of the upper tail of probability mass 1 - nu (Rockafellar and
Uryasev): the m = (1 - nu) E largest atoms, where a fractional m takes that fraction of the next
atom. For nu in [-1, 0) it is the mean of the lower tail of mass 1 + nu. So nu = 0 is the mean,
nu -> +1 the max and nu -> -1 the min (taken as the limits), the value is continuous and
monotone non-decreasing in nu, and it always lies within [min, max].

This differs from the authors' code, which takes a quantile q and averages the members at or above
it: that jumps as nu crosses each 1/E and its nu = -1 and +1 are undefined (they reject them).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
import torch

from riskmap.costmaps.select import can_select, tail_sorted


def tail_weights(num_members: int, nu: float) -> np.ndarray:
    """Weights [E] of the ascending-sorted members whose dot product is CVaR_nu (sum to 1)."""
    check_nu(nu)
    nu = float(nu)
    if num_members < 1:
        raise ValueError(f"need at least one ensemble member, got {num_members}")
    mass = (1.0 - abs(nu)) * num_members  # atoms in the tail
    rank = np.arange(num_members, dtype=np.float64)  # 0 = the extreme atom of the tail
    if mass <= 0.0:  # nu = +-1: the extreme atom alone
        from_extreme = (rank == 0).astype(np.float64)
    else:
        from_extreme = np.clip(mass - rank, 0.0, 1.0) / mass
    return from_extreme[::-1].copy() if nu >= 0 else from_extreme


def cvar(
    costmaps: torch.Tensor | np.ndarray | list[Any] | tuple[Any, ...], nu: float
) -> torch.Tensor | np.ndarray:
    """CVaR_nu over the first axis: costmaps [E, ...] -> [...], in the library of the input.

    nu in [-1, 1] (any real number type, NumPy's included; not a bool): > 0 risk-averse (upper
    tail), < 0 risk-seeking (lower tail), 0 the mean. A nested list (or tuple) of numbers is
    read as a NumPy float64 array and gives a NumPy result.
    """
    check_nu(nu)
    nu = float(nu)
    if not isinstance(costmaps, torch.Tensor | np.ndarray):
        costmaps = _as_array(costmaps)
    if costmaps.ndim < 1 or costmaps.shape[0] < 1:
        raise ValueError(f"costmaps must have shape [E, ...] with E >= 1, got {costmaps.shape}")
    _check_finite(costmaps)
    weights = tail_weights(int(costmaps.shape[0]), nu)
    if isinstance(costmaps, torch.Tensor):
        ordered = _tail_sorted(costmaps, weights)
        w = torch.as_tensor(weights, dtype=ordered.dtype, device=ordered.device)
        return torch.tensordot(w, ordered, dims=1)
    return np.tensordot(weights, np.sort(np.asarray(costmaps), axis=0), axes=1)


def _tail_sorted(costmaps: torch.Tensor, weights: np.ndarray) -> torch.Tensor:
    """costmaps [E, ...] sorted ascending over the first axis at the ranks where weights [E]
    (``tail_weights``: non-zero on one end) is non-zero, and 0 at the others.

    Without a gradient the tail comes from one partial selection (``torch.topk`` of its k
    atoms), not a sort of all E: the zero-weight ranks add exact zeros to the same product
    either way, so CVaR is the sorted tensor's bit for bit (tested), in a third of the time at
    E = 16, nu = 0.9 (k = 2). With a gradient it is the full sort: among tied members topk
    and sort may pick different ones, and so pass the gradient to different members. On the
    CPU without a gradient the selection is compiled (``select.tail_sorted``: the same values in
    the same layout, about 1.2 instead of 2.6-4.3 ms on a 16-member 160 x 160 map)."""
    E = int(costmaps.shape[0])
    nonzero = np.flatnonzero(weights)
    k = len(nonzero)
    if costmaps.requires_grad and torch.is_grad_enabled():
        return torch.sort(costmaps, dim=0).values
    if can_select(costmaps):  # compiled, the same values (``riskmap.costmaps.select``)
        return tail_sorted(costmaps, k, largest=bool(nonzero[0] > 0))
    if k == E:
        return torch.sort(costmaps, dim=0).values
    ordered = torch.zeros_like(costmaps)  # the layout torch.sort gives its values
    if nonzero[0] > 0:  # the upper tail: ranks E - k ... E - 1
        ordered[E - k :] = torch.topk(costmaps, k, dim=0, largest=True).values.flip(0)
    else:
        ordered[:k] = torch.topk(costmaps, k, dim=0, largest=False).values
    return ordered


def _check_finite(costmaps: torch.Tensor | np.ndarray) -> None:
    """ValueError unless every member's cost is finite (a zero tail weight times inf is NaN)."""
    if isinstance(costmaps, torch.Tensor):
        finite = torch.isfinite(costmaps.detach())
        if bool(finite.all()):  # the common case: one reduction, no count
            return
        bad = int((~finite).sum())
    else:
        bad = int((~np.isfinite(costmaps)).sum())
    if bad:
        raise ValueError(
            f"costmaps must be finite; they hold {bad} NaN/inf value(s) of "
            f"{int(np.prod(costmaps.shape))} "
            "(a member's cost per cell must be a number)"
        )


def check_nu(nu: float) -> None:
    """ValueError unless nu is a real number (not a bool) in [-1, 1]; the one check of nu."""
    is_real = isinstance(nu, numbers.Real) and not isinstance(nu, bool | np.bool_)
    if not (is_real and math.isfinite(nu) and -1.0 <= nu <= 1.0):
        raise ValueError(f"nu (the CVaR risk level) must be a number in [-1, 1], got {nu!r}")


def _as_array(costmaps: object) -> np.ndarray:
    """A list or tuple of member costmaps as float64 [E, ...]; ValueError for anything else."""
    if not isinstance(costmaps, list | tuple):
        raise ValueError(
            f"costmaps must be a torch tensor, a NumPy array or a nested list of numbers [E, ...], "
            f"got {type(costmaps).__name__}"
        )
    try:
        return np.asarray(costmaps, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"costmaps as a list must be a rectangular nesting of numbers [E, ...] ({error})"
        ) from error

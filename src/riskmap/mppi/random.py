"""Counter-based standard normals, identical in the numba kernel and in torch.

Both MPPI backends draw the same numbers from (solve key, problem b, sample k, draw j), so given
the same seed they sample the same noise; the draws need no generator state and cost a few integer
operations plus one table lookup, which the fused kernel vectorizes (calling a library normal
generator took longer than the whole solve: REFERENCE_NOTES 2).

- Hash: Wellons' ``lowbias32`` integer finaliser on 32-bit words, a bijection with good avalanche.
- Streams: ``sample_key = hash(iteration_key + hash(b * K + k))``; draw j of a sample is
  ``hash(sample_key + j * GOLDEN)`` (all mod 2^32). Draw order per sample: j = 0, 1 are the OU
  initial rates (v, delta), j = 2 + 2t and 3 + 2t the driving noise of step t.
- Uniform -> normal: a piecewise-linear inverse normal CDF on ``NORMAL_TABLE_BINS`` equal-probability
  bins (top 12 bits choose the bin, the low 20 bits place the value in it). The two tail bins are
  widened so each keeps the normal's conditional tail mean, and the table is scaled so the draws
  have unit variance exactly. Draws are bounded at about +-4.0 sigma (a normal exceeds that with
  probability 6e-5); within the bulk the CDF error is below 1e-4.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numba
import numpy as np
import torch

MASK32 = 0xFFFFFFFF
GOLDEN = 0x9E3779B9
"""2^32 / golden ratio, odd: j -> j * GOLDEN is a bijection mod 2^32."""
NORMAL_TABLE_BITS = 12
NORMAL_TABLE_BINS = 1 << NORMAL_TABLE_BITS
_FRACTION_BITS = 32 - NORMAL_TABLE_BITS
_FRACTION_MASK = (1 << _FRACTION_BITS) - 1
_FRACTION_SCALE = 1.0 / (1 << _FRACTION_BITS)
_MUL1 = 0x21F0AAAD
_MUL2 = 0x735A2D97


def _build_normal_table() -> np.ndarray:
    """Knots [NORMAL_TABLE_BINS + 1] of the piecewise-linear inverse CDF (float64)."""
    n = NORMAL_TABLE_BINS
    dist = NormalDist()
    knots = np.array([dist.inv_cdf(j / n) if 0 < j < n else 0.0 for j in range(n + 1)])
    # Tail bins: uniform on [t0, t1] with mean equal to E[Z | Z < t1] = -pdf(t1) / cdf(t1).
    t1 = knots[1]
    tail_mean = -dist.pdf(t1) / dist.cdf(t1)
    knots[0] = 2.0 * tail_mean - t1
    knots[n] = -knots[0]
    # Each bin is uniform on [a, b] with probability 1/n: E[z^2] = mean((a^2 + ab + b^2) / 3).
    a, b = knots[:-1], knots[1:]
    second_moment = float(np.mean((a * a + a * b + b * b) / 3.0))
    return knots / math.sqrt(second_moment)


NORMAL_TABLE = _build_normal_table().astype(np.float32)
"""float32 [NORMAL_TABLE_BINS + 1] knots; draws are float32 whatever the solve's dtype."""


@numba.njit(inline="always")
def hash32(x: np.uint64) -> np.uint64:
    """lowbias32 on the low 32 bits of x; returns a value in [0, 2^32)."""
    x = x & np.uint64(MASK32)
    x ^= x >> np.uint64(16)
    x = (x * np.uint64(_MUL1)) & np.uint64(MASK32)
    x ^= x >> np.uint64(15)
    x = (x * np.uint64(_MUL2)) & np.uint64(MASK32)
    x ^= x >> np.uint64(15)
    return x


@numba.njit(inline="always")
def sample_key(iteration_key: np.uint64, stream: np.uint64) -> np.uint64:
    """Key of one sample's stream (stream = b * K + k)."""
    return hash32(iteration_key + hash32(stream))


@numba.njit(inline="always")
def normal_draw(key: np.uint64, j: int, table: np.ndarray) -> float:
    """Draw j of the stream with this key: a float32 (approximately) standard normal number.

    table: float32 ``NORMAL_TABLE``; draws are float32 in every backend and solve dtype.
    """
    h = hash32(key + np.uint64(j) * np.uint64(GOLDEN))
    i = h >> np.uint64(_FRACTION_BITS)
    f = np.float32(h & np.uint64(_FRACTION_MASK)) * np.float32(_FRACTION_SCALE)
    lo = table[i]
    return lo + f * (table[i + np.uint64(1)] - lo)


def iteration_keys(seed: int, solve_index: int, iterations: int) -> np.ndarray:
    """uint64 [iterations] keys of one solve: a function of (seed, solve_index, iteration)."""
    base = _hash32_py((_hash32_py(seed & MASK32) + _hash32_py(solve_index & MASK32) * 3) & MASK32)
    keys = [_hash32_py((base + (i + 1) * GOLDEN) & MASK32) for i in range(iterations)]
    return np.array(keys, dtype=np.uint64)


def _hash32_py(x: int) -> int:
    x &= MASK32
    x ^= x >> 16
    x = (x * _MUL1) & MASK32
    x ^= x >> 15
    x = (x * _MUL2) & MASK32
    x ^= x >> 15
    return x


def _hash32_torch(x: torch.Tensor) -> torch.Tensor:
    """lowbias32 on int64 tensors; int64 products wrap, and the low 32 bits are what we keep."""
    x = x & MASK32
    x = x ^ (x >> 16)
    x = (x * _MUL1) & MASK32
    x = x ^ (x >> 15)
    x = (x * _MUL2) & MASK32
    return x ^ (x >> 15)


def normals_torch(
    iteration_key: int, B: int, K: int, num_draws: int, table: torch.Tensor
) -> torch.Tensor:
    """The draws of every sample of one iteration: float32 [B, K, num_draws] on the table's device.

    table: ``NORMAL_TABLE`` as a float32 tensor. Equal to ``normal_draw`` in the kernel.
    """
    device = table.device
    stream = torch.arange(B * K, dtype=torch.int64, device=device)  # [B*K]
    keys = _hash32_torch(iteration_key + _hash32_torch(stream))  # [B*K]
    j = torch.arange(num_draws, dtype=torch.int64, device=device)
    h = _hash32_torch(keys[:, None] + j[None, :] * GOLDEN)  # [B*K, num_draws]
    index = h >> _FRACTION_BITS
    fraction = (h & _FRACTION_MASK).to(torch.float32) * torch.tensor(_FRACTION_SCALE, dtype=torch.float32)
    lo = table[index]
    draws = lo + fraction * (table[index + 1] - lo)
    return draws.reshape(B, K, num_draws)

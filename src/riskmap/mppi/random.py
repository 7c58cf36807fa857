"""Counter-based standard normals, identical in the numba kernel and in torch.

Both MPPI backends draw the same numbers from (solve key, problem b, sample k, draw j), so given
the same seed they sample the same noise; the draws need no generator state and cost integer
operations and float32 arithmetic only (no table lookup, no library call), so the fused kernel
vectorizes them (calling a library normal generator took longer than the whole solve:
REFERENCE_NOTES 2).

- Hash: Wellons' ``lowbias32`` integer finaliser on 32-bit words, a bijection with good avalanche.
- Streams: ``sample_key = hash(iteration_key + hash(b * K + k))``; the hash of draw j of a sample
  is ``hash(sample_key + j * GOLDEN)`` (all mod 2^32). Draw order per sample: j = 0, 1 are the OU
  initial rates (v, delta), j = 2 + 2t and 3 + 2t the driving noise of step t.
- Hashes -> normals: Box-Muller on the pair of draws (2m, 2m + 1). The hash of draw 2m gives
  u = (2 floor(h / 2^9) + 1) / 2^24 in (0, 1) and the radius sqrt(-2 ln u); the hash of draw 2m + 1
  gives the angle: its top 2 bits the quadrant q, its next 24 bits a in [-pi/4, pi/4), angle
  q pi/2 + a. Draw 2m is radius * cos(angle), draw 2m + 1 radius * sin(angle).
- Arithmetic, float32 throughout and in the same operation order in both backends (so they agree
  bit for bit): u is normalised to [0.5, 1) by exact integer shifts, ln by 2 atanh((u - 1) /
  (u + 1)) to degree 9 on [sqrt(1/2), sqrt(2)), sin and cos by Taylor polynomials (degree 9 / 10)
  on [-pi/4, pi/4]. The polynomial errors (below 3e-8) are under float32 rounding; the draws are
  float32 Box-Muller normals up to a few float32 ulps, bounded by |n| <= sqrt(48 ln 2) = 5.77
  (a normal exceeds that with probability 8e-9).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch

MASK32 = 0xFFFFFFFF
GOLDEN = 0x9E3779B9
"""2^32 / golden ratio, odd: j -> j * GOLDEN is a bijection mod 2^32."""
_MUL1 = 0x21F0AAAD
_MUL2 = 0x735A2D97
_UNIFORM_BITS = 24
"""u and the angle fraction are 24-bit fixed-point numbers: exact in float32."""
_NORMALIZE_SHIFTS = (16, 8, 4, 2, 1)

# Offsets of the generator's float32 constants in ``NORMAL_CONSTANTS``.
_T_UNIT, _T_ONE, _T_SQRT_HALF, _T_LN2, _T_ANGLE, _T_QUARTER_PI = range(6)
_T_LOG = 6  # 5 coefficients of ln(u) / s in s^2, s = (u - 1) / (u + 1)
_T_SIN = 11  # 5 coefficients of sin(a) / a in a^2
_T_COS = 16  # 6 coefficients of cos(a) in a^2
_NUM_CONSTANTS = 22


def _build_normal_constants() -> np.ndarray:
    """The generator's constants (float64; see the ``_T_*`` offsets)."""
    coef = np.zeros(_NUM_CONSTANTS)
    coef[_T_UNIT] = 2.0**-_UNIFORM_BITS
    coef[_T_ONE] = 1.0
    coef[_T_SQRT_HALF] = math.sqrt(0.5)
    coef[_T_LN2] = math.log(2.0)
    coef[_T_ANGLE] = 0.5 * math.pi * 2.0**-_UNIFORM_BITS
    coef[_T_QUARTER_PI] = 0.25 * math.pi
    coef[_T_LOG : _T_LOG + 5] = [2.0 / (2 * n + 1) for n in range(5)]
    coef[_T_SIN : _T_SIN + 5] = [(-1.0) ** n / math.factorial(2 * n + 1) for n in range(5)]
    coef[_T_COS : _T_COS + 6] = [(-1.0) ** n / math.factorial(2 * n) for n in range(6)]
    return coef


NORMAL_CONSTANTS = _build_normal_constants().astype(np.float32)
"""float32 [22] constants of the uniform -> normal map; draws are float32 in every backend."""


@numba.njit(inline="always")
def hash32(x: np.uint32) -> np.uint32:
    """lowbias32 of a 32-bit word.

    numba widens integer arithmetic to 64 bits; truncating every step back to uint32 lets LLVM
    keep the whole hash in 32-bit lanes (twice the SIMD width of 64-bit ones).
    """
    x1 = np.uint32(x ^ (x >> np.uint32(16)))
    x2 = np.uint32(x1 * np.uint32(_MUL1))
    x3 = np.uint32(x2 ^ (x2 >> np.uint32(15)))
    x4 = np.uint32(x3 * np.uint32(_MUL2))
    return np.uint32(x4 ^ (x4 >> np.uint32(15)))


@numba.njit(inline="always")
def sample_key(iteration_key: np.uint32, stream: int) -> np.uint32:
    """Key of one sample's stream (stream = b * K + k)."""
    return hash32(np.uint32(iteration_key + hash32(np.uint32(stream))))


@numba.njit(inline="always")
def _normalize(n, e, shift):
    """(n << shift, e + shift) where n < 2^(24 - shift), else (n, e) (uint32)."""
    small = n < np.uint32(1 << (_UNIFORM_BITS - shift))
    return (np.uint32(n << np.uint32(shift)) if small else n), (
        np.uint32(e + np.uint32(shift)) if small else e
    )


@numba.njit(inline="always")
def _radius(h, coef):
    """sqrt(-2 ln u) of u = (2 floor(h / 2^9) + 1) / 2^24 (float32)."""
    n0 = np.uint32(((h >> np.uint32(9)) << np.uint32(1)) | np.uint32(1))  # u = n0 / 2^24
    n1, e1 = _normalize(n0, np.uint32(0), _NORMALIZE_SHIFTS[0])
    n2, e2 = _normalize(n1, e1, _NORMALIZE_SHIFTS[1])
    n3, e3 = _normalize(n2, e2, _NORMALIZE_SHIFTS[2])
    n4, e4 = _normalize(n3, e3, _NORMALIZE_SHIFTS[3])
    n5, e5 = _normalize(n4, e4, _NORMALIZE_SHIFTS[4])
    m = np.float32(n5) * coef[_T_UNIT]  # u = m 2^-e5, m in [0.5, 1)
    low = m < coef[_T_SQRT_HALF]
    r = m + m if low else m  # u = r 2^-exponent, r in [sqrt(1/2), sqrt(2))
    exponent = np.float32(np.uint32(e5 + np.uint32(1)) if low else e5)
    s = (r - coef[_T_ONE]) / (r + coef[_T_ONE])
    z = s * s
    log_r = s * (
        coef[_T_LOG]
        + z
        * (
            coef[_T_LOG + 1]
            + z * (coef[_T_LOG + 2] + z * (coef[_T_LOG + 3] + z * coef[_T_LOG + 4]))
        )
    )
    minus_log_u = exponent * coef[_T_LN2] - log_r
    return np.sqrt(minus_log_u + minus_log_u)


@numba.njit(inline="always")
def _cos_sin(h, coef):
    """(cos, sin) of the angle q pi/2 + a of hash h (float32)."""
    fraction = np.float32(
        np.uint32((h >> np.uint32(32 - 2 - _UNIFORM_BITS)) & np.uint32((1 << _UNIFORM_BITS) - 1))
    )
    a = fraction * coef[_T_ANGLE] - coef[_T_QUARTER_PI]
    z = a * a
    sin_a = a * (
        coef[_T_SIN]
        + z
        * (
            coef[_T_SIN + 1]
            + z * (coef[_T_SIN + 2] + z * (coef[_T_SIN + 3] + z * coef[_T_SIN + 4]))
        )
    )
    cos_a = coef[_T_COS] + z * (
        coef[_T_COS + 1]
        + z
        * (
            coef[_T_COS + 2]
            + z * (coef[_T_COS + 3] + z * (coef[_T_COS + 4] + z * coef[_T_COS + 5]))
        )
    )
    odd = (h >> np.uint32(30)) & np.uint32(1) == np.uint32(1)
    flip = h >> np.uint32(31) == np.uint32(1)
    cos_q = -sin_a if odd else cos_a
    sin_q = cos_a if odd else sin_a
    return (-cos_q if flip else cos_q), (-sin_q if flip else sin_q)


@numba.njit(inline="always")
def normal_pair(key: np.uint32, m: int, coef: np.ndarray) -> tuple[float, float]:
    """Draws 2m and 2m + 1 of the stream with this key: two float32 standard normal numbers.

    coef: float32 ``NORMAL_CONSTANTS``; draws are float32 in every backend and solve dtype.
    """
    h_radius = hash32(np.uint32(key + np.uint32(2 * m) * np.uint32(GOLDEN)))
    h_angle = hash32(np.uint32(key + np.uint32(2 * m + 1) * np.uint32(GOLDEN)))
    radius = _radius(h_radius, coef)
    cos_q, sin_q = _cos_sin(h_angle, coef)
    return radius * cos_q, radius * sin_q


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


def _radius_torch(h: torch.Tensor, coef: torch.Tensor) -> torch.Tensor:
    """``_radius`` on int64 hashes: float32 of the same shape."""
    n = ((h >> 9) << 1) | 1
    e = torch.zeros_like(n)
    for shift in _NORMALIZE_SHIFTS:
        small = n < (1 << (_UNIFORM_BITS - shift))
        n = torch.where(small, n << shift, n)
        e = torch.where(small, e + shift, e)
    m = n.to(torch.float32) * coef[_T_UNIT]
    low = m < coef[_T_SQRT_HALF]
    r = torch.where(low, m + m, m)
    exponent = torch.where(low, e + 1, e).to(torch.float32)
    s = (r - coef[_T_ONE]) / (r + coef[_T_ONE])
    z = s * s
    c = coef[_T_LOG : _T_LOG + 5]
    log_r = s * (c[0] + z * (c[1] + z * (c[2] + z * (c[3] + z * c[4]))))
    minus_log_u = exponent * coef[_T_LN2] - log_r
    # torch's float32 sqrt is not correctly rounded; the float64 one, rounded to float32, is.
    return torch.sqrt((minus_log_u + minus_log_u).to(torch.float64)).to(torch.float32)


def _cos_sin_torch(h: torch.Tensor, coef: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``_cos_sin`` on int64 hashes: two float32 tensors of the same shape."""
    fraction = ((h >> (32 - 2 - _UNIFORM_BITS)) & ((1 << 24) - 1)).to(torch.float32)
    a = fraction * coef[_T_ANGLE] - coef[_T_QUARTER_PI]
    z = a * a
    s, c = coef[_T_SIN : _T_SIN + 5], coef[_T_COS : _T_COS + 6]
    sin_a = a * (s[0] + z * (s[1] + z * (s[2] + z * (s[3] + z * s[4]))))
    cos_a = c[0] + z * (c[1] + z * (c[2] + z * (c[3] + z * (c[4] + z * c[5]))))
    odd = ((h >> 30) & 1) == 1
    flip = (h >> 31) == 1
    cos_q = torch.where(odd, -sin_a, cos_a)
    sin_q = torch.where(odd, cos_a, sin_a)
    return torch.where(flip, -cos_q, cos_q), torch.where(flip, -sin_q, sin_q)


def normals_torch(
    iteration_key: int, B: int, K: int, num_draws: int, coef: torch.Tensor, first: int = 0
) -> torch.Tensor:
    """The draws of every sample of one iteration: float32 [B, K, num_draws] on coef's device.

    num_draws is even (draws come in Box-Muller pairs). coef: ``NORMAL_CONSTANTS`` as a float32
    tensor. first: problem b draws problem first + b's stream. Equal to ``normal_pair`` in the
    kernel.
    """
    device = coef.device
    stream = torch.arange(first * K, (first + B) * K, dtype=torch.int64, device=device)  # [B*K]
    keys = _hash32_torch(iteration_key + _hash32_torch(stream))  # [B*K]
    m = torch.arange(num_draws // 2, dtype=torch.int64, device=device)  # pairs
    h_radius = _hash32_torch(keys[:, None] + (2 * m)[None, :] * GOLDEN)  # [B*K, num_draws / 2]
    h_angle = _hash32_torch(keys[:, None] + (2 * m + 1)[None, :] * GOLDEN)
    radius = _radius_torch(h_radius, coef)
    cos_q, sin_q = _cos_sin_torch(h_angle, coef)
    draws = torch.stack((radius * cos_q, radius * sin_q), dim=-1)  # [B*K, num_draws / 2, 2]
    return draws.reshape(B, K, num_draws)

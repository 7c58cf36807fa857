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
  bit for bit): u is normalised to [0.5, 1) by its float32 bits (exact), ln by 2 atanh((u - 1) /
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

from riskmap.mppi.intrinsics import float32_bits, float32_from_bits
from riskmap.mppi.scratch import Scratch

MASK32 = 0xFFFFFFFF
GOLDEN = 0x9E3779B9
"""2^32 / golden ratio, odd: j -> j * GOLDEN is a bijection mod 2^32."""
_MUL1 = 0x21F0AAAD
_MUL2 = 0x735A2D97
_UNIFORM_BITS = 24
"""u and the angle fraction are 24-bit fixed-point numbers: exact in float32."""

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
def _radius(h, coef):
    """sqrt(-2 ln u) of u = (2 floor(h / 2^9) + 1) / 2^24 (float32).

    u = m 2^-e with m in [0.5, 1): n (24 bits) is exact in float32, whose exponent field E gives
    e = 150 - E, and m is n's mantissa under the exponent field of 0.5 (bit operations, as in
    ``normals_time_major``).
    """
    n0 = np.uint32(((h >> np.uint32(9)) << np.uint32(1)) | np.uint32(1))  # u = n0 / 2^24
    bits = float32_bits(np.float32(n0))  # exact: n0 < 2^24
    e5 = np.uint32(np.uint32(150) - (bits >> np.uint32(23)))
    m = float32_from_bits(np.uint32((bits & np.uint32(0x7FFFFF)) | np.uint32(126 << 23)))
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


def _signed32(x: int) -> int:
    """The int32 with the bits of the 32-bit word x (two's complement)."""
    x &= MASK32
    return x - (1 << 32) if x >= (1 << 31) else x


_SIGNED_GOLDEN = _signed32(GOLDEN)


def _hash32_torch(x: torch.Tensor, work: torch.Tensor | None = None) -> torch.Tensor:
    """lowbias32 of int32 tensors holding 32-bit words (two's complement), in place on x.

    int32 products and sums wrap mod 2^32, which is the unsigned arithmetic; a right shift is
    arithmetic on int32, so its top bits are masked off to make it the logical shift. work: an
    int32 tensor of x's shape for the shifted words (allocated if None).
    """
    t = torch.empty_like(x) if work is None else work
    for shift, multiplier in ((16, _MUL1), (15, _MUL2), (15, None)):
        torch.bitwise_right_shift(x, shift, out=t)
        t.bitwise_and_((1 << (32 - shift)) - 1)
        x.bitwise_xor_(t)
        if multiplier is not None:
            x.mul_(multiplier)
    return x


def _horner_(z: torch.Tensor, coefficients: list[float], out: torch.Tensor) -> torch.Tensor:
    """c0 + z (c1 + z (c2 + ...)) into out, in the kernel's operation order."""
    torch.mul(z, coefficients[-1], out=out)
    for i in range(len(coefficients) - 2, 0, -1):
        out.add_(coefficients[i]).mul_(z)
    return out.add_(coefficients[0])


_CONSTANTS = [float(v) for v in NORMAL_CONSTANTS]
"""The float32 constants as Python floats (exact): scalars of the torch arithmetic."""
_SIGN_BIT = -(1 << 31)
"""The int32 word with only bit 31 set: a float32's sign."""


def normals_time_major(
    iteration_key: int,
    num_streams: int,
    num_pairs: int,
    device: torch.device | str = "cpu",
    scratch: Scratch | None = None,
    out: torch.Tensor | None = None,
    first_stream: int = 0,
) -> torch.Tensor:
    """Draws 2m and 2m + 1 of every stream: float32 [2, num_pairs, num_streams] on device.

    out[0, m, s] is draw 2m and out[1, m, s] draw 2m + 1 of stream first_stream + s, where stream
    b * K + k is problem b's sample k (pairs, then samples contiguous: the torch backend's layout;
    a data-parallel rank solving problems f .. f + B of a batch passes first_stream = f * K).
    Equal to ``normal_pair`` bit for bit: the same float32 operations in the same order; u's
    mantissa and exponent are read from its float32 bits (u = n / 2^24 is exact), and the
    quadrant's swap and signs are bit operations. Work tensors come from ``scratch`` (fresh ones
    if None); every pass is in place.
    """
    c = _CONSTANTS
    work = scratch if scratch is not None else Scratch(device)
    M, S = num_pairs, num_streams
    if out is None:
        out = torch.empty((2, M, S), dtype=torch.float32, device=work.device)
    keys = torch.arange(first_stream, first_stream + S, dtype=torch.int32, device=work.device)
    _hash32_torch(keys).add_(_signed32(iteration_key))
    _hash32_torch(keys)
    j = torch.arange(M, dtype=torch.int64, device=work.device)
    offset = (torch.cat([2 * j, 2 * j + 1]) * GOLDEN) & MASK32  # radius draws, then angles
    offset = torch.where(offset >= 1 << 31, offset - (1 << 32), offset).to(torch.int32)
    h = work.get("normals.h", (2 * M, S), torch.int32)
    torch.add(offset[:, None], keys[None, :], out=h)
    t = work.get("normals.t", (2 * M, S), torch.int32)
    _hash32_torch(h, t)
    h_radius, h_angle, i1, i2 = h[:M], h[M:], t[:M], t[M:]
    f1, f2, f3, f4 = (work.get(f"normals.f{i}", (M, S), torch.float32) for i in range(4))
    b1 = f1.view(torch.int32)
    # Radius sqrt(-2 ln u), u = n / 2^24 with n = ((h >> 9) << 1) | 1 (24 bits).
    torch.bitwise_right_shift(h_radius, 8, out=i1)
    i1.bitwise_or_(1).bitwise_and_((1 << _UNIFORM_BITS) - 1)
    f1.copy_(i1)  # n, exact; its float32 exponent field E gives u = m 2^(E - 150), m in [0.5, 1)
    torch.bitwise_right_shift(b1, 23, out=i2)
    b1.bitwise_and_(0x7FFFFF).bitwise_or_(126 << 23)  # f1 = m
    torch.lt(f1, c[_T_SQRT_HALF], out=i1)  # low: then r = 2m, one more halving in the exponent
    i2.neg_().add_(150).add_(i1)  # -log2(u / r)
    b1.bitwise_or_(i1.bitwise_left_shift_(23))  # f1 = r in [sqrt(1/2), sqrt(2))
    f2.copy_(i2)
    torch.add(f1, c[_T_ONE], out=f3)
    f1.sub_(c[_T_ONE]).div_(f3)  # s = (r - 1) / (r + 1)
    torch.mul(f1, f1, out=f3)
    _horner_(f3, c[_T_LOG : _T_LOG + 5], f4).mul_(f1)  # ln r
    f2.mul_(c[_T_LN2]).sub_(f4)  # -ln u
    f2.add_(f2)
    # torch's float32 sqrt is not correctly rounded; the float64 one, rounded to float32, is.
    wide = work.get("normals.wide", (M, S), torch.float64)
    f2.copy_(wide.copy_(f2).sqrt_())  # radius
    # Angle q pi/2 + a: a from the next 24 bits, the quadrant q from the top 2 bits of h_angle.
    torch.bitwise_right_shift(h_angle, 32 - 2 - _UNIFORM_BITS, out=i1)
    f1.copy_(i1.bitwise_and_((1 << _UNIFORM_BITS) - 1))
    f1.mul_(c[_T_ANGLE]).sub_(c[_T_QUARTER_PI])  # a
    z = work.get("normals.z", (M, S), torch.float32)
    torch.mul(f1, f1, out=z)
    _horner_(z, c[_T_SIN : _T_SIN + 5], f3).mul_(f1)  # sin a
    _horner_(z, c[_T_COS : _T_COS + 6], f4)  # cos a
    b3, b4 = f3.view(torch.int32), f4.view(torch.int32)
    torch.bitwise_left_shift(h_angle, 1, out=i1)  # bit 31: odd quadrant
    torch.bitwise_right_shift(i1, 31, out=i2)  # all ones where odd
    swap = z.view(torch.int32)
    torch.bitwise_xor(b3, b4, out=swap).bitwise_and_(i2)
    b3.bitwise_xor_(swap)  # odd: cos a, else sin a
    b4.bitwise_xor_(swap)  # odd: sin a, else cos a
    # cos(q pi/2 + a) = -(odd) -(q >= 2) ..., as sign bits: odd xor flip, and flip for sin.
    b4.bitwise_xor_(i1.bitwise_xor_(h_angle).bitwise_and_(_SIGN_BIT))
    b3.bitwise_xor_(torch.bitwise_and(h_angle, _SIGN_BIT, out=i2))
    torch.mul(f2, f4, out=out[0])
    torch.mul(f2, f3, out=out[1])
    return out


def normals_torch(
    iteration_key: int, B: int, K: int, num_draws: int, coef: torch.Tensor, first: int = 0
) -> torch.Tensor:
    """The draws of every sample of one iteration: float32 [B, K, num_draws] on coef's device.

    num_draws is even (draws come in Box-Muller pairs). coef: ``NORMAL_CONSTANTS`` as a float32
    tensor (only its device is used). first: problem b draws problem first + b's stream. Equal to
    ``normal_pair`` in the kernel (a copy of ``normals_time_major`` in this layout).
    """
    draws = normals_time_major(
        iteration_key, B * K, num_draws // 2, coef.device, first_stream=first * K
    )  # [2, M, B*K]
    return draws.permute(2, 1, 0).reshape(B, K, num_draws)

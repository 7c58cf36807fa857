"""The kernel's LLVM operations: one rounding for fma, exact bit casts."""

import numba
import numpy as np

from riskmap.mppi.intrinsics import float32_bits, float32_from_bits, fma


@numba.njit
def _fma(a, b, c):  # type: ignore[no-untyped-def]
    return fma(a, b, c)


@numba.njit
def _bits(x):  # type: ignore[no-untyped-def]
    return float32_bits(x)


@numba.njit
def _from_bits(u):  # type: ignore[no-untyped-def]
    return float32_from_bits(u)


@numba.njit
def _round_trip(u):  # type: ignore[no-untyped-def]
    return float32_bits(float32_from_bits(u))


def test_fma_rounds_once() -> None:
    # 0.1 * 10 is 1 + 2^-54 exactly (0.1 is 0x3FB999999999999A): two roundings give 0, one
    # gives the 2^-54 = 5.55e-17 left after subtracting 1.
    assert 0.1 * 10.0 - 1.0 == 0.0
    assert _fma(0.1, 10.0, -1.0) == 2.0**-54
    assert _fma(np.float32(3.0), np.float32(0.5), np.float32(0.25)) == np.float32(1.75)


def test_float32_bits_are_the_ieee_words() -> None:
    assert _bits(np.float32(1.0)) == 0x3F800000
    assert _bits(np.float32(-2.0)) == 0xC0000000
    assert _from_bits(np.uint32(0x3F000000)) == np.float32(0.5)
    words = np.array([0, 1, 0x7F7FFFFF, 0x00800000, 0xBF800001], dtype=np.uint32)
    for word in words:
        assert _round_trip(word) == word

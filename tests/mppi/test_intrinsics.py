"""The kernel's LLVM operations: one rounding for fma, exact bit casts, vector gathers, the
per-function vector width."""

import numba
import numpy as np
import pytest

from riskmap.mppi.intrinsics import (
    GATHER_WIDTH,
    PREFER_WIDE_ATTRIBUTE,
    float32_bits,
    float32_from_bits,
    fma,
    gather_rows,
    prefer_wide_vectors,
)
from riskmap.simd import compiled_vector_bits, host_vector_bits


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


@numba.njit
def _gather(table, b, index, row, out, offset, count):  # type: ignore[no-untyped-def]
    gather_rows(table, b, index, row, out, offset, count)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_gather_rows_loads_whole_vectors_of_the_indexed_cells(dtype: type) -> None:
    """out[row, offset + i] = table[b, index[row, i]] for the first 2 * 16 of 37 entries; the
    5 left over (37 % 16) and every other row and column stay untouched."""
    table = np.arange(2 * 50, dtype=dtype).reshape(2, 50)  # table[1, c] = 50 + c
    index = np.zeros((3, 40), dtype=np.int32)
    index[2, :37] = (np.arange(37) * 7) % 50  # 0, 7, 14, ..., wraps: each cell in [0, 50)
    out = np.full((3, 60), -1.0, dtype=dtype)
    _gather(table, 1, index, 2, out, 9, 37)
    n = 2 * GATHER_WIDTH
    assert GATHER_WIDTH == 16
    expected = 50.0 + (np.arange(n) * 7) % 50
    np.testing.assert_array_equal(out[2, 9 : 9 + n], expected.astype(dtype))
    assert (out[2, :9] == -1.0).all() and (out[2, 9 + n :] == -1.0).all()
    assert (out[:2] == -1.0).all()


def test_gather_rows_refuses_other_index_types() -> None:
    table = np.zeros((1, 4), dtype=np.float32)
    out = np.zeros((1, 16), dtype=np.float32)
    with pytest.raises(numba.core.errors.TypingError):
        _gather(table, 0, np.zeros((1, 16), dtype=np.int64), 0, out, 0, 16)


@numba.njit
def _scaled(x, out):  # type: ignore[no-untyped-def]
    prefer_wide_vectors()
    for i in range(x.shape[0]):
        out[i] = x[i] * np.float32(3.0) + np.float32(1.0)


@numba.njit
def _scaled_default(x, out):  # type: ignore[no-untyped-def]
    for i in range(x.shape[0]):
        out[i] = x[i] * np.float32(3.0) + np.float32(1.0)


def test_prefer_wide_vectors_marks_its_function_alone() -> None:
    """The attribute lands on the function that calls it, not on others; on an AVX-512 host
    that function's loop uses 512-bit (zmm) registers and the other's does not (LLVM's
    256-bit preference, unless the process turned it off: ``riskmap.simd``)."""
    x = np.arange(64, dtype=np.float32)
    out = np.empty_like(x)
    _scaled(x, out)
    _scaled_default(x, out.copy())
    np.testing.assert_array_equal(out, x * np.float32(3.0) + np.float32(1.0))
    sig = _scaled.signatures[0]
    assert PREFER_WIDE_ATTRIBUTE in _scaled.inspect_llvm(sig)
    assert PREFER_WIDE_ATTRIBUTE not in _scaled_default.inspect_llvm(sig)
    if host_vector_bits() == 512:
        assert "zmm" in _scaled.inspect_asm(sig)
        if compiled_vector_bits() == 256:
            assert "zmm" not in _scaled_default.inspect_asm(sig)

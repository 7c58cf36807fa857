"""LLVM operations numba does not expose, for the fused kernel: fused multiply-add and float32 bits.

- ``fma(a, b, c)``: a b + c with one rounding (``llvm.fma``), float32 or float64 (all three of one
  type). LLVM vectorizes it like any arithmetic; on x86 it is one ``vfmadd`` instruction.
- ``float32_bits(x)`` / ``float32_from_bits(u)``: the IEEE-754 bits of a float32 as a uint32 and
  back (a bit cast, no arithmetic), so the normal generator reads u's exponent from its bits as
  the torch backend does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    """a * b + c rounded once (``llvm.fma``); a, b, c of one float type."""
    if not (isinstance(a, types.Float) and a == b == c):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ll = context.get_value_type(signature.return_type)
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ll, [ll, ll, ll]), f"llvm.fma.{ll.intrinsic_name}"
        )
        return builder.call(fn, args)

    return a(a, b, c), codegen


def _float32_bits(typingctx: Any, x: Any) -> Any:
    """The bits of float32 x as a uint32."""
    if x != types.float32:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(32))

    return types.uint32(x), codegen


def _float32_from_bits(typingctx: Any, u: Any) -> Any:
    """The float32 whose bits are uint32 u."""
    if u != types.uint32:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.FloatType())

    return types.float32(u), codegen


# The intrinsics, typed for their callers (numba passes typingctx itself).
fma = cast(Callable[[Any, Any, Any], Any], intrinsic(_fma))
float32_bits = cast(Callable[[Any], Any], intrinsic(_float32_bits))
float32_from_bits = cast(Callable[[Any], Any], intrinsic(_float32_from_bits))

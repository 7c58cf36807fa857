"""LLVM operations numba does not expose, for the fused kernel: fused multiply-add and float32 bits.

- ``fma(a, b, c)``: a b + c with one rounding (``llvm.fma``), float32 or float64 (all three of one
  type). LLVM vectorizes it like any arithmetic; on x86 it is one ``vfmadd`` instruction.
- ``float32_bits(x)`` / ``float32_from_bits(u)``: the IEEE-754 bits of a float32 as a uint32 and
  back (a bit cast, no arithmetic), so the normal generator reads u's exponent from its bits as
  the torch backend does.
- ``gather_rows(table, b, index, row, out, offset, count)``: out[row, offset + i] = table[b,
  index[row, i]] for i < count rounded down to ``GATHER_WIDTH``, as vector gathers
  (``llvm.masked.gather``: ``vgatherdps`` on AVX2 / AVX-512, scalar loads elsewhere). The
  fused kernel's cell lookup: an indirect load LLVM will not vectorize from a loop, and the
  scalar loop's 8 scalar stores read back as one vector stalled on store forwarding.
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


GATHER_WIDTH = 16
"""Elements per vector gather of ``gather_rows`` (the caller loads the count % 16 rest itself; a
whole 512-bit vector per store, so a 16-lane load of the result forwards from one store)."""


def _gather_rows(
    typingctx: Any, table: Any, b: Any, index: Any, row: Any, out: Any, offset: Any, count: Any
) -> Any:
    """out[row, offset + i] = table[b, index[row, i]], i < count - count % GATHER_WIDTH.

    table [B, n] and out [R, m]: C-contiguous arrays of one float type; index [R, k] int32 (each
    entry in [0, n), unchecked, like numba's indexing); b, row, offset, count integers.
    """
    arrays = (table, index, out)
    if not all(isinstance(a, types.Array) and a.ndim == 2 and a.layout == "C" for a in arrays):
        return None
    if not (isinstance(table.dtype, types.Float) and out.dtype == table.dtype):
        return None
    if index.dtype != types.int32:
        return None
    if not all(isinstance(v, types.Integer) for v in (b, row, offset, count)):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        table_t, _, index_t, _, out_t, _, _ = signature.args
        table_v, b_v, index_v, row_v, out_v, offset_v, count_v = args
        i64 = ir.IntType(64)
        kinds = [signature.args[i] for i in (1, 3, 5, 6)]  # b, row, offset, count
        scalars = zip((b_v, row_v, offset_v, count_v), kinds, strict=True)
        b64, row64, offset64, count64 = (
            context.cast(builder, value, kind, types.int64) for value, kind in scalars
        )
        zero = ir.Constant(i64, 0)

        def item(array_t: Any, value: Any, indices: list[Any]) -> Any:
            array = context.make_array(array_t)(context, builder, value)
            return cgutils.get_item_pointer(
                context, builder, array_t, array, indices, wraparound=False
            )

        base = item(table_t, table_v, [b64, zero])
        first_index = item(index_t, index_v, [row64, zero])
        first_out = item(out_t, out_v, [row64, offset64])
        element = context.get_value_type(table_t.dtype)
        width = GATHER_WIDTH
        values_t = ir.VectorType(element, width)
        wide_t = ir.VectorType(i64, width)
        mask_t = ir.VectorType(ir.IntType(1), width)
        gather = cgutils.get_or_insert_function(
            builder.module,
            ir.FunctionType(
                values_t,
                [ir.VectorType(element.as_pointer(), width), ir.IntType(32), mask_t, values_t],
            ),
            f"llvm.masked.gather.v{width}{element.intrinsic_name}.v{width}p0",
        )
        size = context.get_abi_sizeof(element)
        vectors = builder.sdiv(count64, ir.Constant(i64, width))
        with cgutils.for_range(builder, vectors) as loop:
            i = builder.mul(loop.index, ir.Constant(i64, width))
            where = builder.bitcast(
                builder.gep(first_index, [i]), ir.VectorType(ir.IntType(32), width).as_pointer()
            )
            cells = builder.sext(builder.load(where, align=4), wide_t)
            # base + cells as one vector GEP (which llvmlite's builder cannot type), so LLVM sees
            # 32-bit indices on one base and emits vgatherdps (16 lanes in one zmm register).
            pointers = ir.instructions.GEPInstr(
                builder.block, base, [cells], inbounds=True, name="cells", source_etype=element
            )
            pointers.type = ir.VectorType(element.as_pointer(), width)
            builder._insert(pointers)
            values = builder.call(
                gather,
                [
                    pointers,
                    ir.Constant(ir.IntType(32), size),
                    ir.Constant(mask_t, [1] * width),
                    ir.Constant(values_t, ir.Undefined),
                ],
            )
            target = builder.bitcast(builder.gep(first_out, [i]), values_t.as_pointer())
            builder.store(values, target, align=size)
        return context.get_dummy_value()

    return types.void(table, b, index, row, out, offset, count), codegen


PREFER_WIDE_ATTRIBUTE = '"prefer-vector-width"="512"'
"""The LLVM function attribute ``prefer_wide_vectors`` sets (x86's per-function override of the
``prefer-256-bit`` tuning)."""


def _prefer_wide_vectors(typingctx: Any) -> Any:
    """Mark the enclosing LLVM function with ``PREFER_WIDE_ATTRIBUTE``; no code of its own."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        # llvmlite's attribute set admits only the attributes it knows; a string attribute is
        # written into the function's definition as given.
        set.add(builder.function.attributes, PREFER_WIDE_ATTRIBUTE)
        return context.get_dummy_value()

    return types.void(), codegen


# The intrinsics, typed for their callers (numba passes typingctx itself).
fma = cast(Callable[[Any, Any, Any], Any], intrinsic(_fma))
float32_bits = cast(Callable[[Any], Any], intrinsic(_float32_bits))
float32_from_bits = cast(Callable[[Any], Any], intrinsic(_float32_from_bits))
gather_rows = cast(Callable[..., None], intrinsic(_gather_rows))
prefer_wide_vectors = cast(Callable[[], None], intrinsic(_prefer_wide_vectors))

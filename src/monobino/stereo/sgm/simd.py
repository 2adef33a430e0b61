"""Explicit SIMD for guided SGM's narrow-band kernels, as numba intrinsics that emit LLVM vector code.

A band of 8 int16 disparities is one 128-bit vector, which every x86-64 (SSE2) and every ARM64
(NEON) has. Numba's own loops over such a short band stay scalar: the compiler cannot prove that
the path buffer it reads and the one it writes do not overlap, and a loop of 8 is too short for it
to check at run time. These intrinsics load, combine and store whole vectors instead; LLVM picks the
instructions for the CPU the code is compiled on. Integer arithmetic wraps exactly as numpy's int16
does, so the results are those of the scalar loops they replace.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

LANES = 8
"""int16 lanes of one vector: the band (:data:`monobino.stereo.sgm.costs.BAND`)."""

_I16 = ir.IntType(16)
_VEC = ir.VectorType(_I16, LANES)


def _pointer(context, builder, aryty, ary, offset):
    """Address of element ``offset`` (flat, in elements) of a C-contiguous array, as a vector pointer."""
    data = context.make_array(aryty)(context, builder, value=ary).data
    return builder.bitcast(builder.gep(data, [offset]), _VEC.as_pointer())


def _load(builder, ptr):
    return builder.load(ptr, align=2)


def _smin(builder, a, b):
    return builder.select(builder.icmp_signed("<", a, b), a, b)


def _hmin(builder, v):
    """The smallest lane of ``v``, by halving shuffles."""
    n = LANES
    while n > 1:
        n //= 2
        hi = builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(ir.IntType(32), LANES),
                                                      [(i + n) % LANES for i in range(LANES)]))
        v = _smin(builder, v, hi)
    return builder.extract_element(v, ir.Constant(ir.IntType(32), 0))


def _splat(builder, x):
    v = builder.insert_element(ir.Constant(_VEC, None), x, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES))


@intrinsic
def band_step(typingctx, buf, band_at, shifted_at, dst_at, cost, cost_at, tot, tot_at, first, p1, p2):
    """One path step between bands, on whole vectors (:func:`monobino.stereo.sgm.paths._band_paths`).

    ``buf[band_at : band_at + LANES]`` is the previous pixel's band and ``buf[shifted_at - 1 ..
    shifted_at + LANES]`` the previous pixel's padded path vector at this pixel's disparities - 1 ..
    + LANES; the step with this pixel's costs ``cost[cost_at : cost_at + LANES]`` goes to
    ``buf[dst_at : dst_at + LANES]`` and is added to ``tot[tot_at : tot_at + LANES]`` (``first``:
    written there instead). Offsets are flat element indices of C-contiguous int16 arrays; ``p1`` and
    ``p2`` are int16 penalties."""
    if not all(_is_c_array(a, types.int16) for a in (buf, cost, tot)):
        return None
    sig = types.void(buf, types.intp, types.intp, types.intp, cost, types.intp, tot, types.intp, types.boolean,
                     types.int16, types.int16)

    def codegen(context, builder, signature, args):
        buf_v, band_at, shifted_at, dst_at, cost_v, cost_at, tot_v, tot_at, first_v, p1_v, p2_v = args
        bty, cty, tty = signature.args[0], signature.args[4], signature.args[6]
        m = _hmin(builder, _load(builder, _pointer(context, builder, bty, buf_v, band_at)))
        one = ir.Constant(shifted_at.type, 1)
        below = _load(builder, _pointer(context, builder, bty, buf_v, builder.sub(shifted_at, one)))
        same = _load(builder, _pointer(context, builder, bty, buf_v, shifted_at))
        above = _load(builder, _pointer(context, builder, bty, buf_v, builder.add(shifted_at, one)))
        near = builder.add(_smin(builder, below, above), _splat(builder, p1_v))
        far = _splat(builder, builder.add(m, p2_v))
        c = _load(builder, _pointer(context, builder, cty, cost_v, cost_at))
        v = builder.sub(builder.add(c, _smin(builder, _smin(builder, same, near), far)), _splat(builder, m))
        builder.store(v, _pointer(context, builder, bty, buf_v, dst_at), align=2)
        tot_ptr = _pointer(context, builder, tty, tot_v, tot_at)
        total = builder.select(first_v, v, builder.add(_load(builder, tot_ptr), v))
        builder.store(total, tot_ptr, align=2)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def band_start(typingctx, cost, cost_at, buf, dst_at, tot, tot_at, first):
    """A path's first pixel on whole vectors: its costs ``cost[cost_at ..]`` go to ``buf[dst_at ..]``
    and are added to ``tot[tot_at ..]`` (``first``: written there)."""
    if not all(_is_c_array(a, types.int16) for a in (cost, buf, tot)):
        return None
    sig = types.void(cost, types.intp, buf, types.intp, tot, types.intp, types.boolean)

    def codegen(context, builder, signature, args):
        cost_v, cost_at, buf_v, dst_at, tot_v, tot_at, first_v = args
        cty, bty, tty = signature.args[0], signature.args[2], signature.args[4]
        c = _load(builder, _pointer(context, builder, cty, cost_v, cost_at))
        builder.store(c, _pointer(context, builder, bty, buf_v, dst_at), align=2)
        tot_ptr = _pointer(context, builder, tty, tot_v, tot_at)
        total = builder.select(first_v, c, builder.add(_load(builder, tot_ptr), c))
        builder.store(total, tot_ptr, align=2)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def popcount(typingctx, x):
    """Number of set bits of a uint64 (one instruction where the CPU has it)."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.ctpop", [ir.IntType(64)])
        return builder.call(fn, args)

    return sig, codegen


def _is_c_array(t, dtype):
    return isinstance(t, types.Array) and t.dtype == dtype and t.layout == "C"


def _hamming(context, builder, code, crty, cr, cr_at):
    """<LANES x i64> popcount(code ^ cr[cr_at + LANES - 1 - k]) for k = 0 .. LANES - 1."""
    i64x, i32x = ir.VectorType(ir.IntType(64), LANES), ir.VectorType(ir.IntType(32), LANES)
    data = context.make_array(crty)(context, builder, value=cr).data
    codes = builder.load(builder.bitcast(builder.gep(data, [cr_at]), i64x.as_pointer()), align=8)
    codes = builder.shuffle_vector(codes, codes, ir.Constant(i32x, list(range(LANES - 1, -1, -1))))
    v = builder.insert_element(ir.Constant(i64x, None), code, ir.Constant(ir.IntType(32), 0))
    splat = builder.shuffle_vector(v, v, ir.Constant(i32x, [0] * LANES))
    ctpop = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i64x, [i64x]), f"llvm.ctpop.v{LANES}i64")
    return builder.call(ctpop, [builder.xor(codes, splat)])


@intrinsic
def hamming_add(typingctx, code, cr, cr_at, acc, acc_at, negate):
    """``acc[acc_at + k] ±= popcount(code ^ cr[cr_at + LANES - 1 - k])`` for the LANES k at once: a
    left census code against LANES right codes, the nearest (largest index) first, as disparities
    k read them. ``cr``: C-contiguous uint64 array; ``acc``: C-contiguous int32 array (``negate``:
    subtracted)."""
    if not (_is_c_array(cr, types.uint64) and _is_c_array(acc, types.int32)):
        return None
    sig = types.void(types.uint64, cr, types.intp, acc, types.intp, types.boolean)

    def codegen(context, builder, signature, args):
        code_v, cr_v, cr_at, acc_v, acc_at, negate_v = args
        i32x = ir.VectorType(ir.IntType(32), LANES)
        bits = builder.trunc(_hamming(context, builder, code_v, signature.args[1], cr_v, cr_at), i32x)
        data = context.make_array(signature.args[3])(context, builder, value=acc_v).data
        ptr = builder.bitcast(builder.gep(data, [acc_at]), i32x.as_pointer())
        old = builder.load(ptr, align=4)
        builder.store(builder.select(negate_v, builder.sub(old, bits), builder.add(old, bits)), ptr, align=4)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def hamming_store(typingctx, code, cr, cr_at, out, out_at):
    """``out[out_at + k] = popcount(code ^ cr[cr_at + LANES - 1 - k])`` for the LANES k at once, as
    int16 (:func:`hamming_add`)."""
    if not (_is_c_array(cr, types.uint64) and _is_c_array(out, types.int16)):
        return None
    sig = types.void(types.uint64, cr, types.intp, out, types.intp)

    def codegen(context, builder, signature, args):
        code_v, cr_v, cr_at, out_v, out_at = args
        bits = builder.trunc(_hamming(context, builder, code_v, signature.args[1], cr_v, cr_at), _VEC)
        builder.store(bits, _pointer(context, builder, signature.args[3], out_v, out_at), align=2)
        return context.get_dummy_value()

    return sig, codegen

"""Explicit SIMD for guided SGM's kernels, as numba intrinsics that emit LLVM vector code.

Numba's own loops over a pixel's disparities vectorise badly here: over a band of 8 the compiler
cannot prove that the path buffer it reads and the one it writes do not overlap (and a loop of 8
is too short to check that at run time), and over a whole range of fewer than 64 disparities its
vector loop never runs (measured: 56 disparities cost as much as 128). These intrinsics load,
combine and store whole vectors of 8 (128-bit) or 16 (256-bit) int16 lanes instead, which every
x86-64 (SSE2, two halves where there is no AVX2) and every ARM64 (NEON) has; LLVM picks the
instructions for the CPU the code is compiled on. Integer arithmetic wraps exactly as numpy's
int16 does, so the results are those of the scalar loops they replace.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

LANES = 8
"""int16 lanes of one band (:data:`monobino.stereo.sgm.costs.BAND`): one 128-bit vector."""
WIDE = 16
"""int16 lanes of one chunk of a whole-range path vector (a multiple of this long): 256 bits."""

_I16 = ir.IntType(16)
_I32 = ir.IntType(32)


def _vec(n: int) -> ir.VectorType:
    return ir.VectorType(_I16, n)


def _pointer(context, builder, aryty, ary, offset, vty):
    """Address of element ``offset`` (flat, in elements) of a C-contiguous array, as a ``vty`` pointer."""
    data = context.make_array(aryty)(context, builder, value=ary).data
    return builder.bitcast(builder.gep(data, [offset]), vty.as_pointer())


def _load(builder, ptr):
    return builder.load(ptr, align=2)


def _smin(builder, a, b):
    return builder.select(builder.icmp_signed("<", a, b), a, b)


def _hmin(builder, v):
    """The smallest lane of ``v``, by halving shuffles."""
    n = total = v.type.count
    while n > 1:
        n //= 2
        v = _smin(builder, v, builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(_I32, total),
                                                                        [(i + n) % total for i in range(total)])))
    return builder.extract_element(v, ir.Constant(_I32, 0))


def _splat(builder, x, n):
    v = builder.insert_element(ir.Constant(_vec(n), None), x, ir.Constant(_I32, 0))
    return builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(_I32, n), [0] * n))


def _is_c_array(t, dtype):
    return isinstance(t, types.Array) and t.dtype == dtype and t.layout == "C"


def _add_to(context, builder, tty, tot, tot_at, v, first):
    """tot[tot_at ..] = v (``first``) or += v."""
    ptr = _pointer(context, builder, tty, tot, tot_at, v.type)
    builder.store(builder.select(first, v, builder.add(_load(builder, ptr), v)), ptr, align=2)


def _path_intrinsics(n: int):
    """The path-step intrinsics on vectors of ``n`` int16 lanes."""
    vty = _vec(n)

    @intrinsic
    def vmin(typingctx, buf, at, m):
        """min(m, buf[at : at + n]): an int16."""
        if not _is_c_array(buf, types.int16):
            return None

        def codegen(context, builder, signature, args):
            buf_v, at_v, m_v = args
            v = _hmin(builder, _load(builder, _pointer(context, builder, signature.args[0], buf_v, at_v, vty)))
            return _smin(builder, v, m_v)

        return types.int16(buf, types.intp, types.int16), codegen

    @intrinsic
    def step(typingctx, buf, prev_at, dst_at, cost, cost_at, m, p1, far):
        """One SGM path step on n disparities: with ``prev = buf[prev_at - 1 .. prev_at + n]`` the
        previous pixel's path vector at these disparities - 1 .. + n and ``c = cost[cost_at ..]``,
        ``v = c + min(prev, min(prev - 1, prev + 1) + p1, far) - m`` goes to ``buf[dst_at ..]``.
        ``m``: the previous vector's minimum; ``far``: m + the large penalty."""
        if not all(_is_c_array(a, types.int16) for a in (buf, cost)):
            return None
        sig = types.void(buf, types.intp, types.intp, cost, types.intp, types.int16, types.int16, types.int16)

        def codegen(context, builder, signature, args):
            buf_v, prev_at, dst_at, cost_v, cost_at, m_v, p1_v, far_v = args
            bty, cty = signature.args[0], signature.args[3]
            one = ir.Constant(prev_at.type, 1)
            below, same, above = (_load(builder, _pointer(context, builder, bty, buf_v, at, vty))
                                  for at in (builder.sub(prev_at, one), prev_at, builder.add(prev_at, one)))
            near = builder.add(_smin(builder, below, above), _splat(builder, p1_v, n))
            c = _load(builder, _pointer(context, builder, cty, cost_v, cost_at, vty))
            best = _smin(builder, _smin(builder, same, near), _splat(builder, far_v, n))
            v = builder.sub(builder.add(c, best), _splat(builder, m_v, n))
            builder.store(v, _pointer(context, builder, bty, buf_v, dst_at, vty), align=2)
            return context.get_dummy_value()

        return sig, codegen

    @intrinsic
    def start(typingctx, cost, cost_at, buf, dst_at):
        """A path's first pixel: its costs ``cost[cost_at ..]`` go to ``buf[dst_at ..]``."""
        if not all(_is_c_array(a, types.int16) for a in (cost, buf)):
            return None

        def codegen(context, builder, signature, args):
            cost_v, cost_at, buf_v, dst_at = args
            c = _load(builder, _pointer(context, builder, signature.args[0], cost_v, cost_at, vty))
            builder.store(c, _pointer(context, builder, signature.args[2], buf_v, dst_at, vty), align=2)
            return context.get_dummy_value()

        return types.void(cost, types.intp, buf, types.intp), codegen

    @intrinsic
    def sum4(typingctx, buf, a0, a1, a2, a3, tot, tot_at, first):
        """``tot[tot_at ..] (+)= buf[a0 ..] + buf[a1 ..] + buf[a2 ..] + buf[a3 ..]`` (``first``:
        written, else added): a pixel's four paths of one pass, added once (in registers, not
        through memory after each path)."""
        if not all(_is_c_array(a, types.int16) for a in (buf, tot)):
            return None
        sig = types.void(buf, types.intp, types.intp, types.intp, types.intp, tot, types.intp, types.boolean)

        def codegen(context, builder, signature, args):
            buf_v, a0, a1, a2, a3, tot_v, tot_at, first_v = args
            bty, tty = signature.args[0], signature.args[5]
            v = None
            for at in (a0, a1, a2, a3):
                x = _load(builder, _pointer(context, builder, bty, buf_v, at, vty))
                v = x if v is None else builder.add(v, x)
            _add_to(context, builder, tty, tot_v, tot_at, v, first_v)
            return context.get_dummy_value()

        return sig, codegen

    return vmin, step, start, sum4


band_min, band_step, band_start, band_sum4 = _path_intrinsics(LANES)
wide_min, wide_step, wide_start, wide_sum4 = _path_intrinsics(WIDE)


@intrinsic
def popcount(typingctx, x):
    """Number of set bits of a uint64 (one instruction where the CPU has it)."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.ctpop", [ir.IntType(64)])
        return builder.call(fn, args)

    return sig, codegen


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
        bits = builder.trunc(_hamming(context, builder, code_v, signature.args[1], cr_v, cr_at), _vec(LANES))
        builder.store(bits, _pointer(context, builder, signature.args[3], out_v, out_at, _vec(LANES)), align=2)
        return context.get_dummy_value()

    return sig, codegen

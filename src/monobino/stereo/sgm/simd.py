"""Explicit SIMD for guided SGM's kernels, as numba intrinsics that emit LLVM vector code: the path
step and the sum of a pixel's paths, the census Hamming counts and GSM's Gaussian weighting.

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


def _splat(builder, x, vty):
    """``x`` in every lane of a ``vty`` vector."""
    v = builder.insert_element(ir.Constant(vty, None), x, ir.Constant(_I32, 0))
    return builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(_I32, vty.count), [0] * vty.count))


def _vcall(builder, name, vty, *args):
    """A call of the LLVM intrinsic ``name`` returning ``vty``."""
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vty, [a.type for a in args]), name)
    return builder.call(fn, list(args))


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
            near = builder.add(_smin(builder, below, above), _splat(builder, p1_v, vty))
            c = _load(builder, _pointer(context, builder, cty, cost_v, cost_at, vty))
            best = _smin(builder, _smin(builder, same, near), _splat(builder, far_v, vty))
            v = builder.sub(builder.add(c, best), _splat(builder, m_v, vty))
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
    i64x, i32x = ir.VectorType(ir.IntType(64), LANES), ir.VectorType(_I32, LANES)
    codes = builder.load(_pointer(context, builder, crty, cr, cr_at, i64x), align=8)
    codes = builder.shuffle_vector(codes, codes, ir.Constant(i32x, list(range(LANES - 1, -1, -1))))
    return _vcall(builder, f"llvm.ctpop.v{LANES}i64", i64x, builder.xor(codes, _splat(builder, code, i64x)))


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
        i32x = ir.VectorType(_I32, LANES)
        bits = builder.trunc(_hamming(context, builder, code_v, signature.args[1], cr_v, cr_at), i32x)
        ptr = _pointer(context, builder, signature.args[3], acc_v, acc_at, i32x)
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


GSM_GUARD = 1e-2
"""How close to a rounding boundary :func:`gsm_lanes` leaves a cost to the exact formula: its
float32 Gaussian is within a few ulp of the exact one's, which moves the rounded value's argument by
less than 4e-3 (301 × 14.6 × 5e-7 plus three float32 roundings); a lane whose argument lies farther
than this from an integer rounds as the exact formula does."""


@intrinsic
def gsm_lanes(typingctx, out, at, d0, g, lam, sigma, count, scale):
    """GSM on ``count`` (1 .. LANES) int16 costs ``out[at ..]`` of disparities d0, d0 + 1, ..: each
    C becomes ``floor(S - f (S - C) + 1/2)`` with ``f = lam exp(-(d - g)^2 / 2 sigma^2)`` and S =
    ``scale``, the exponential by a float32 polynomial for all lanes at once. A lane whose rounding
    could differ from the exact formula's (float64 ``exp``, :data:`GSM_GUARD`) is left as it was,
    and its bit is set in the returned mask, for the caller to compute exactly. Lanes from
    ``count`` on are neither read nor written."""
    if not _is_c_array(out, types.int16):
        return None
    sig = types.int64(out, types.intp, types.int64, types.float32, types.float32, types.float32, types.intp,
                      types.int64)

    def codegen(context, builder, signature, args):
        out_v, at_v, d0_v, g_v, lam_v, sigma_v, count_v, scale_v = args
        n = LANES
        f32, f64, i32, i64 = ir.FloatType(), ir.DoubleType(), _I32, ir.IntType(64)
        v16, v32f, v64f, v32i, v64i = _vec(n), ir.VectorType(f32, n), ir.VectorType(f64, n), ir.VectorType(i32, n), \
            ir.VectorType(i64, n)

        def splat(x, vty):
            return _splat(builder, x, vty)

        def const(vty, x):
            return ir.Constant(vty, [x] * n)

        lanes = ir.Constant(v64i, list(range(n)))
        mask = builder.icmp_signed("<", lanes, splat(count_v, v64i))
        ptr = _pointer(context, builder, signature.args[0], out_v, at_v, v16)
        c16 = _vcall(builder, f"llvm.masked.load.v{n}i16.p0", v16, ptr, ir.Constant(i32, 2), mask,
                     ir.Constant(v16, [0] * n))
        # x = -(d - g)^2 / (2 sigma sigma) in float64, as the exact formula has it.
        d = builder.sitofp(builder.add(splat(d0_v, v64i), lanes), v64f)
        t = builder.fsub(d, splat(builder.fpext(g_v, f64), v64f))
        s64 = builder.fpext(sigma_v, f64)
        den = builder.fmul(builder.fmul(ir.Constant(f64, 2.0), s64), s64)
        x = builder.fdiv(builder.fneg(builder.fmul(t, t)), splat(den, v64f))
        # exp(x) = 2^k exp(r), r = x - k ln 2 in [-ln2 / 2, ln2 / 2]; below x = -80 (2^k no longer a
        # normal float32) the Gaussian is < 2e-35 and moves no cost, as exp(-80) does not either.
        x = builder.select(builder.fcmp_ordered("<", x, const(v64f, -80.0)), const(v64f, -80.0), x)
        k = _vcall(builder, f"llvm.floor.v{n}f64", v64f, builder.fadd(builder.fmul(x, const(v64f, 1.4426950408889634)),
                                                                      const(v64f, 0.5)))
        r = builder.fsub(builder.fsub(x, builder.fmul(k, const(v64f, 0.693145751953125))),
                         builder.fmul(k, const(v64f, 1.4286068203094173e-06)))
        r = builder.fptrunc(r, v32f)
        p = const(v32f, 1.0 / 5040)
        for c in (1.0 / 720, 1.0 / 120, 1.0 / 24, 1.0 / 6, 0.5, 1.0, 1.0):
            p = builder.fadd(builder.fmul(p, r), const(v32f, c))
        two_k = builder.bitcast(builder.shl(builder.add(builder.fptosi(k, v32i), const(v32i, 127)), const(v32i, 23)),
                                v32f)
        f = builder.fmul(splat(lam_v, v32f), builder.fmul(p, two_k))
        # C' = floor(S - f (S - C) + 1/2), each step rounded to float32 as the exact formula does.
        s32 = builder.trunc(scale_v, i32)
        score = builder.sitofp(builder.sub(splat(s32, v32i), builder.sext(c16, v32i)), v32f)
        y = builder.fadd(builder.fsub(builder.sitofp(splat(s32, v32i), v32f), builder.fmul(f, score)),
                         const(v32f, 0.5))
        fl = _vcall(builder, f"llvm.floor.v{n}f32", v32f, y)
        frac = builder.fsub(y, fl)
        near = builder.or_(builder.fcmp_ordered("<", frac, const(v32f, GSM_GUARD)),
                           builder.fcmp_ordered(">", frac, const(v32f, 1 - GSM_GUARD)))
        unsafe = builder.and_(near, mask)
        new = builder.trunc(builder.fptosi(fl, v32i), v16)
        keep = builder.and_(mask, builder.not_(unsafe))
        _vcall(builder, f"llvm.masked.store.v{n}i16.p0", ir.VoidType(), new, ptr, ir.Constant(i32, 2), keep)
        bits = builder.zext(builder.bitcast(unsafe, ir.IntType(n)), i64)
        return bits

    return sig, codegen

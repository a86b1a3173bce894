"""Building blocks of the compiled closed-loop kernel (lane helpers, vectorisable log/exp).

The kernel itself is :mod:`mjftc.sim.kernel.template`, completed for the structure of a
problem by :mod:`mjftc.sim.kernel.codegen` (see there for the control interval it runs).

Layout: every array that varies per run has the run index last (``x[i, q]``), and every
lane loop runs over the lanes of a block innermost, so LLVM vectorises across runs. Blocks
of ``LANES`` runs go to threads by :func:`run_blocks`. The fractional powers of the sliding-mode
laws use :func:`_slog` / :func:`_sexp`, written in plain IEEE arithmetic (bit-level range
reduction through a bitcast, then polynomials by explicit fused multiply-adds; about 1e-16
relative error), because calls to the C library's ``exp``/``log`` cannot be vectorised here
(no SVML); :mod:`.lockstep` writes a loop's independent powers interleaved, statement by
statement of these two functions, from their source here. No fast-math
flags: a lane computes the same bits whether it runs in a vector register or in a scalar
remainder, so a run's trajectory does not depend on the block size, the chunking or the
thread count.
"""

from __future__ import annotations

import numba
from llvmlite import ir as llvm_ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from ...model.signals import eval_program
from .pipeline import run_segments

LANES = 16

_opts = dict(cache=True, error_model="numpy", nogil=True)

_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_SQRT2 = 1.4142135623730951
_ROUND = 6755399441055744.0  # 1.5 * 2^52: x + _ROUND rounds x to an integer in the low bits
_TINY = 1e-300


@intrinsic
def _bits(typingctx, x):
    """The IEEE bits of a float64 as an int64 (an LLVM bitcast: free, vectorisable)."""
    if x != types.float64:
        return None

    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], llvm_ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _from_bits(typingctx, b):
    """The float64 with the IEEE bits of an int64."""
    if b != types.int64:
        return None

    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())

    return types.float64(types.int64), codegen


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c rounded once (llvm.fma): the same bits in scalar and in vector code, and
    one instruction instead of two in the polynomials below."""
    if not (a == b == c == types.float64):
        return None

    def codegen(context, builder, sig, args):
        return builder.fma(*args)

    return types.float64(types.float64, types.float64, types.float64), codegen


@intrinsic
def _stream(typingctx, arr, i, j, k, val):
    """``arr[i, j, k] = val`` as a streaming store (LLVM's ``!nontemporal``: on x86 a
    ``movnti``, which writes the line without reading it first).

    For the record, which a block writes and does not read again: rows of 16 lanes, each
    row in lines no other part of the step touches, 45 MB per 256 runs of the paper, so
    every ordinary store of it missed the cache and waited for its line to be read from
    memory (docs/PERFORMANCE.md, fourteenth session). The same value is stored: the bits of
    the record do not change. Streaming stores are weakly ordered: :func:`_fence` after the
    last makes them visible to every thread before the block returns."""
    if not (isinstance(arr, types.Array) and arr.ndim == 3):
        return None

    def codegen(context, builder, sig, args):
        aryty = sig.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        idx = [context.cast(builder, a, t, types.intp)
               for a, t in zip(args[1:4], sig.args[1:4], strict=True)]
        ptr = cgutils.get_item_pointer2(context, builder, data=ary.data,
                                        shape=cgutils.unpack_tuple(builder, ary.shape),
                                        strides=cgutils.unpack_tuple(builder, ary.strides),
                                        layout=aryty.layout, inds=idx)
        st = builder.store(context.cast(builder, args[4], sig.args[4], aryty.dtype), ptr)
        st.set_metadata("nontemporal",
                        builder.module.add_metadata([llvm_ir.Constant(llvm_ir.IntType(32), 1)]))
        return context.get_dummy_value()

    return types.void(arr, i, j, k, val), codegen


@intrinsic
def _fence(typingctx):
    """A full memory fence (LLVM ``fence seq_cst``; x86 ``mfence``, which orders streaming
    stores too): the end of a block that wrote its record by :func:`_stream`."""

    def codegen(context, builder, sig, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen


@numba.njit(inline="always", **_opts)
def _slog(x):
    """log(x) for normal x > 0: bit-level range reduction, then a series (~1e-16 relative)."""
    b = _bits(x)
    e = float(((b >> 52) & 0x7FF) - 1023)
    m = _from_bits((b & 0xFFFFFFFFFFFFF) | 0x3FF0000000000000)  # in [1, 2)
    big = m > _SQRT2
    m = m * 0.5 if big else m
    e = e + 1.0 if big else e
    s = (m - 1.0) / (m + 1.0)  # |s| <= 0.1716
    s2 = s * s
    p = 1.0 / 21.0
    p = _fma(p, s2, 1.0 / 19.0)
    p = _fma(p, s2, 1.0 / 17.0)
    p = _fma(p, s2, 1.0 / 15.0)
    p = _fma(p, s2, 1.0 / 13.0)
    p = _fma(p, s2, 1.0 / 11.0)
    p = _fma(p, s2, 1.0 / 9.0)
    p = _fma(p, s2, 1.0 / 7.0)
    p = _fma(p, s2, 1.0 / 5.0)
    p = _fma(p, s2, 1.0 / 3.0)
    p = _fma(p, s2, 1.0)
    return e * _LN2_HI + (2.0 * s * p + e * _LN2_LO)


@numba.njit(inline="always", **_opts)
def _sexp(x):
    """exp(x) for x in [-708, 709] (clamped): k = round(x / ln 2), a Taylor polynomial of
    the remainder, times 2^k built from its bits."""
    v = min(709.0, max(-708.0, x))
    t = v * _INV_LN2 + _ROUND
    k = t - _ROUND  # round(v / ln 2), exactly an integer (in the low bits of t)
    r = _fma(-k, _LN2_LO, _fma(-k, _LN2_HI, v))  # |r| <= 0.347
    p = 1.0 / 6227020800.0
    p = _fma(p, r, 1.0 / 479001600.0)
    p = _fma(p, r, 1.0 / 39916800.0)
    p = _fma(p, r, 1.0 / 3628800.0)
    p = _fma(p, r, 1.0 / 362880.0)
    p = _fma(p, r, 1.0 / 40320.0)
    p = _fma(p, r, 1.0 / 5040.0)
    p = _fma(p, r, 1.0 / 720.0)
    p = _fma(p, r, 1.0 / 120.0)
    p = _fma(p, r, 1.0 / 24.0)
    p = _fma(p, r, 1.0 / 6.0)
    p = _fma(p, r, 0.5)
    p = _fma(p, r, 1.0)
    p = _fma(p, r, 1.0)
    return p * _from_bits((_bits(t) + 1023) << 52)


@numba.njit(inline="always", **_opts)
def _spow(x, a):
    """x ** a for x > 0, as exp(a log x) (the fractional powers of the sliding-mode laws)."""
    return _sexp(a * _slog(x))


@numba.njit(**_opts)
def _advance(q, tnow, mode, ptr, path_t, path_m, end):
    """Take every switch of lane q at or before tnow."""
    while ptr[q] < end and path_t[ptr[q]] <= tnow:
        mode[q] = path_m[ptr[q]]
        ptr[q] += 1


@numba.njit(**_opts)
def _load_lane(q, md, A, B, F, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
               Al, Bl, Fl, Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l):
    """Copy mode md's matrices into lane q of the lane-major copies: the plant's and the
    computer's, both of mode md (the idealised loop, where the computer knows the mode)."""
    _load_plant(q, md, A, B, F, C, Al, Bl, Fl, Cl)
    _load_computer(q, md, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                   Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l)


@numba.njit(**_opts)
def _eval_signals(code, consts, starts, cstarts, first, last, t, params, out, j, stack,
                  left=False):
    for c in range(first, last):
        out[j, c - first] = eval_program(code, consts, starts[c], starts[c + 1], cstarts[c], t,
                                         params, stack, left)


@numba.njit(**_opts)
def _load_plant(q, md, A, B, F, C, Al, Bl, Fl, Ctl):
    """Lane q's copies of what follows the *true* mode md when the computer may believe
    another (``flight`` runs of the linear kernel): the plant's A, B, F and the C it is
    measured through."""
    for i in range(A.shape[1]):
        for j in range(A.shape[2]):
            Al[i, j, q] = A[md, i, j]
        for j in range(B.shape[2]):
            Bl[i, j, q] = B[md, i, j]
        for j in range(F.shape[2]):
            Fl[i, j, q] = F[md, i, j]
    for i in range(C.shape[1]):
        for j in range(C.shape[2]):
            Ctl[i, j, q] = C[md, i, j]


@numba.njit(**_opts)
def _load_computer(q, md, C, K, Phi, Gu, Ge, A21, A22, F2, B2pinv,
                   Cl, Kl, Phl, Gul, Gel, A21l, A22l, F2l, B2l):
    """Lane q's copies of what follows the mode md the computer *believes*: the observer's
    C, K, Phi, Gu, Ge and the controller's second-order form and B_i^+."""
    for i in range(C.shape[1]):
        for j in range(C.shape[2]):
            Cl[i, j, q] = C[md, i, j]
    for i in range(K.shape[1]):
        for j in range(K.shape[2]):
            Kl[i, j, q] = K[md, i, j]
    for i in range(Phi.shape[1]):
        for j in range(Phi.shape[2]):
            Phl[i, j, q] = Phi[md, i, j]
        for j in range(Gu.shape[2]):
            Gul[i, j, q] = Gu[md, i, j]
        for j in range(Ge.shape[2]):
            Gel[i, j, q] = Ge[md, i, j]
    for i in range(A21.shape[1]):
        for j in range(A21.shape[2]):
            A21l[i, j, q] = A21[md, i, j]
            A22l[i, j, q] = A22[md, i, j]
        for j in range(F2.shape[2]):
            F2l[i, j, q] = F2[md, i, j]
    for i in range(B2pinv.shape[1]):
        for j in range(B2pinv.shape[2]):
            B2l[i, j, q] = B2pinv[md, i, j]


def run_blocks(block, runs: int, args: tuple) -> None:
    """``block(b, *args)`` for every block b of ``LANES`` of ``runs`` runs, on as many
    threads as numba's thread count of the calling thread (``numba.get_num_threads()``:
    ``NUMBA_NUM_THREADS``, ``numba.set_num_threads``; a campaign's chunk thread sets 1):
    :func:`.pipeline.run_segments` with the batch as one segment.

    A Python loop, not a ``prange`` in a compiled function: numba compiled such a function's
    parallel region as a second function that links the whole block in and optimises it
    again (a third of the kernel's compile, docs/PERFORMANCE.md), and typed the loop twice,
    which compiled the block twice (b an int64, then a uint64). Here ``b`` is a Python int,
    one signature. A call costs microseconds against a block's milliseconds; the block
    releases the GIL (``nogil``). Blocks write disjoint lanes of the outputs, so the result
    does not depend on the threads or their order."""
    nblocks = (runs + LANES - 1) // LANES
    run_segments(block, [(0, nblocks, args)], nblocks)

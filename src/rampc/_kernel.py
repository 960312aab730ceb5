"""The inner loop of the control step, compiled with numba (a dependency; ``RAMPC_JIT=0`` runs it uncompiled).

One implementation: every function here is plain Python/numpy code, compiled with ``numba.njit(cache=True)``;
with ``RAMPC_JIT=0`` (or without numba) it runs as it is — the same operations in the same order, several times
slower, so both give the same answers up to rounding (tested: ``tests/test_kernel.py``
runs each function both ways). What is compiled:

* :func:`static_rows` — ``Â z`` for every row of the QP core, by blocks (rows that pick entries of z, dense rows,
  rows on the states of the model's recursion, and factored rows ``D_k (P z)``) and the per-step dynamic rows
  (dense, or staged on the recursion's states: :func:`build_rows`);
* :func:`candidates` — the QP core's active-set candidates and their verification
  (:class:`~rampc.mpc.qp.VerifiedQP`, step 1 and 3 of its docstring): the previous active set, its successor,
  dual active-set updates; the equality-constrained solve on a candidate set; primal, dual and complementarity
  residuals on all rows (an update's point is checked on the rows it watches first — the dynamic rows, the
  sets' rows and the rows found violated — and on all rows when those pass: :func:`_updates`);
* :func:`fill` and :func:`tube_support` — the MPC's per-step data (:class:`~rampc.mpc.core.LinearMPC`):
  the numeric-domain check of the inputs, ``z_u = −H⁻¹f`` (by the blocks of ``G_zu``), the bounds of the rows
  that depend on the measurement, the coefficients of the half-plane rows ``a_iᵀ M_{x,i}`` normalised, their
  bounds tightened by the support of Z; :func:`mpc_step` runs them, the candidates and the plan in one call;
* :func:`tangent_halfplanes` (the obstacle's convexification) and :func:`gamma_check` (the Γ monitor's step).

The data are packed by the callers into one float and one int array each (a numba call costs ≈ 0.2 µs per
array argument, ≈ 1 µs after the caches were emptied): the layout is the ``Q_*`` and ``M_*`` header indices below;
the MPC's step passes its arrays that stay the same from step to step as one table of their addresses
(:func:`fixed_table`, :func:`mpc_step_t`). Compilation happens on first use
and is cached on disk (``__pycache__``), so only the first process on a machine pays it (≈ 33 s for all of them
here; loading them from the cache ≈ 0.1 s).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from rampc._inputs import _F8, real_array

_numba: Any
try:  # pragma: no cover - which branch runs depends on the environment
    if os.environ.get("RAMPC_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        raise ImportError("disabled by RAMPC_JIT")
    import numba as _numba
except ImportError:
    _numba = None

JIT: bool = _numba is not None
"""Whether the functions of this module are compiled (numba installed and ``RAMPC_JIT`` not ``0``)."""


def _jit(f: Callable[..., Any]) -> Callable[..., Any]:
    if _numba is None:
        return f
    # error_model="numpy": a division by zero gives inf/NaN as in numpy (never an exception); no fastmath
    return _numba.njit(cache=True, nogil=True, error_model="numpy")(f)




def as_kernel_array(v: Any, what: str = "input") -> Any:
    """``v`` as the float arrays the functions here are compiled for: float64, C-contiguous and writeable (itself
    when it is one, else a copy). A strided or read-only array is another type to numba, for which a function
    would be compiled again (tens of seconds for a control step) at the call that passes it. Anything but real
    numbers (complex, boolean, text, masked, ``None``) is refused with a ConfigurationError naming ``what``
    (:func:`rampc._inputs.real_array`)."""
    # (real_array's first test, inline: the obstacles' per-step call; == for an unpickled array's own dtype object)
    if type(v) is np.ndarray and (v.dtype is _F8 or v.dtype == _F8):
        f = v.flags
        if f.c_contiguous:  # (read-only: the previous plan, a record; its copy is real_array's, without the call)
            return v if f.writeable else v.copy()
    return real_array(v, what)


# ---- layout of the QP core's packed data (VerifiedQP._kf, ._ki); ints are offsets into _ki / _kf
Q_M, Q_MS, Q_N, Q_NSEL, Q_ND, Q_NP, Q_NBLK, Q_OHINV, Q_OSELSC, Q_ODENSE, Q_OP, Q_ISEL, Q_IBLK, Q_ISUCC = range(14)
Q_HASSUCC, Q_NUPD, Q_OHA, Q_HDYN, Q_NST, Q_IST = 14, 15, 16, 17, 18, 19
# Q_IMAGE_FIRST: state of `candidates` between calls (1: try the successor's image before the updates)
Q_IMAGE_FIRST = 20
# the factored blocks' stacked P by runs (rampc.mpc.qp.row_runs; at ki[Q_OP]): their number
Q_NPRUNS = 21
Q_HEADER = 22
# the staged rows' header at ki[Q_IST]: horizon, nx, nu, column of x_0 in z (−1: x_0 = 0), the kf offsets of the
# non-zeros of [A B] and of the rows' coefficients (by rows), the ki offsets of their row pointers and columns, of
# the rows' stages
(ST_N, ST_NX, ST_NU, ST_X0, ST_OABV, ST_OCV, ST_IABP, ST_IABC, ST_ICP, ST_ICC, ST_ISTG, ST_HEADER) = range(12)
# ---- layout of the MPC's packed data (LinearMPC._mf, ._mi)
(M_NZ, M_NX, M_NR, M_MS, M_O_X, M_NXR, M_O_S, M_NSR, M_O_Z, M_NZR, M_NS, M_S0, M_TUBE, M_NG, M_CENTRED,
 M_OGZU, M_OGZX, M_OXRHS, M_OXUP, M_OXLO, M_OSRHS, M_OSUP, M_OFZ, M_OZUP, M_OZLO, M_OMXHP, M_OPHIHP, M_OZG,
 M_OZGNZ, M_OCOLSUM, M_OZC, M_NSEP, M_OSEP, M_OHMXHP, M_OGMHP, M_NGB, M_IGB, M_OK, M_OTHP) = range(39)
# the tube's rows F_Z by runs (rampc.mpc.qp.row_runs): the mi offset of the runs, their number
M_IFZR, M_NFZR = 39, 40
M_HEADER = 41

# candidate codes returned by `candidates`
NONE, WARM, SHIFTED, UPDATED = 0, 1, 2, 3
# dual active-set updates tried before the successor's image, unless the previous call's set came from the image,
# from more updates than these or from DAQP (`candidates`)
FIRST_UPDATES = 6
#: the verification's residuals in its report array ``rep``: primal, dual, complementarity, dual move (_dual_comp)
REP = 4
# a row (a half-plane's normal, a dynamic row of the QP core) whose largest |entry| is below this is first
# multiplied by a power of two (exact) that brings it into [0.5, 1): normalising it directly would square, divide
# by or sum numbers near or below the smallest normal double (1/‖a‖ = inf, 0·inf = NaN coefficients)
TINY_ROW = 2.0**-500


@_jit
def _dot(x: Any, y: Any) -> float:
    """``x · y`` of two 1-D arrays as a loop with four partial sums, combined as ``(s0 + s1) + (s2 + s3)`` (one
    running sum waits for each add: four independent ones run about four times as fast, compiled; the order is
    fixed, so compiled and plain runs give the same bits; a loop compiles in a fraction of a BLAS dot's time)."""
    n = x.size
    s0 = s1 = s2 = s3 = 0.0
    n4 = n - n % 4
    for i in range(0, n4, 4):
        s0 += x[i] * y[i]
        s1 += x[i + 1] * y[i + 1]
        s2 += x[i + 2] * y[i + 2]
        s3 += x[i + 3] * y[i + 3]
    for i in range(n4, n):
        s0 += x[i] * y[i]
    return (s0 + s1) + (s2 + s3)


@_jit
def _runs_mv(x: Any, vals: Any, ints: Any, p: int, nruns: int, out: Any) -> None:
    """``out = D x`` for a tall, thin D stored by runs of rows on shared columns (``rampc.mpc.qp.row_runs``) at
    ``ints[p:]``: per run its rows L, columns c, the offset of its values in ``vals`` (L × c by rows), its c
    columns. Each row is the dense row's sum in the same order without its zero terms (the same floats), over
    the non-zeros only: the tube's facets touch two of the six states each, a third of a dense block's data.

    The run's values and outputs are sliced first and indexed by the loop's counter: numba wraps a negative index
    around at every access, a test LLVM drops only for an index it can prove non-negative (``off + 2 i`` with
    ``off`` read from ``ints`` it cannot), and the 408 facet rows took 1.06 µs with the tests, 0.27 µs without."""
    j = 0
    for _ in range(nruns):
        L, c, off = ints[p], ints[p + 1], ints[p + 2]
        o = out[j : j + L]
        v = vals[off : off + c * L]
        if c == 2:  # (the tube's facets; the terminal set's rows have 3: the loops over rows without indices)
            x0, x1 = x[ints[p + 3]], x[ints[p + 4]]
            for i in range(L):
                o[i] = 0.0 + v[2 * i] * x0 + v[2 * i + 1] * x1
        elif c == 3:
            x0, x1, x2 = x[ints[p + 3]], x[ints[p + 4]], x[ints[p + 5]]
            for i in range(L):
                o[i] = 0.0 + v[3 * i] * x0 + v[3 * i + 1] * x1 + v[3 * i + 2] * x2
        else:
            cols = ints[p + 3 : p + 3 + c]
            for i in range(L):
                t = 0.0
                for q in range(c):
                    t += v[i * c + q] * x[cols[q]]
                o[i] = t
        j += L
        p += 3 + c


@_jit
def _runs_row(x: Any, vals: Any, ints: Any, p: int, nruns: int, j: int) -> float:
    """Row ``j`` of :func:`_runs_mv`'s ``D x`` alone."""
    for _ in range(nruns):
        L, c, off = ints[p], ints[p + 1], ints[p + 2]
        if j < L:
            v = 0.0
            for q in range(c):
                v += vals[off + j * c + q] * x[ints[p + 3 + q]]
            return v
        j -= L
        p += 3 + c
    return 0.0


@_jit
def rollout(ptr: Any, col: Any, val: Any, x0: Any, u: Any, nu: int, X: Any) -> None:
    """The states ``X[i+1] = A X[i] + B u_i`` from ``X[0] = x0`` (``X`` (N+1, nx); ``u_i = u[i nu : (i+1) nu]``,
    u flat); ``[A B]`` by the non-zeros of its rows (``ptr``, ``col``, ``val``; columns ≥ nx are inputs):
    ``O(N nnz)`` instead of the condensed ``M_x z`` (``O(N² nx nu)``, the largest matrix the step would read)."""
    N = X.shape[0] - 1
    nx = x0.size
    X[0] = x0
    for i in range(N):
        for r in range(nx):
            v = 0.0
            for q in range(ptr[r], ptr[r + 1]):
                c = col[q]
                v += val[q] * (X[i, c] if c < nx else u[i * nu + c - nx])
            X[i + 1, r] = v


@_jit
def _has_states(ki: Any, lz_c: Any) -> bool:
    """Whether a check on every row computes the staged rows' states (:func:`static_rows`: staged rows, or staged
    dynamic rows)."""
    return ki[Q_NST] > 0 or (lz_c.shape[0] > 0 and ki[Q_M] > ki[Q_MS])


@_jit
def _fits_states(ki: Any, X: Any) -> bool:
    """Whether ``X`` has the shape (N+1, nx) of the staged rows' states (only asked when there are staged rows:
    :func:`_has_states`)."""
    h = ki[Q_IST]
    return X.shape[0] == ki[h + ST_N] + 1 and X.shape[1] == ki[h + ST_NX]


@_jit
def _states_buffer(ki: Any, X: Any) -> Any:
    """``X`` when it fits the staged rows' states (:func:`_fits_states`), else a new array of their shape."""
    if _fits_states(ki, X):
        return X
    h = ki[Q_IST]
    return np.empty((ki[h + ST_N] + 1, ki[h + ST_NX]))


@_jit
def _staged_states_into(kf: Any, ki: Any, z: Any, X: Any) -> None:
    """The states ``X`` (N+1, nx) of the staged rows' recursion (:func:`rollout`) from ``x_0`` (z's entries at
    column ST_X0, or 0) with ``u_i = z[i nu : (i+1) nu]``."""
    h = ki[Q_IST]
    nx, nu, x0c = ki[h + ST_NX], ki[h + ST_NU], ki[h + ST_X0]
    x0 = z[x0c : x0c + nx] if x0c >= 0 else np.zeros(nx)
    rollout(ki[ki[h + ST_IABP] :], ki[ki[h + ST_IABC] :], kf[ki[h + ST_OABV] :], x0, z, nu, X)


@_jit
def _staged_rows(kf: Any, ki: Any, z: Any, X: Any, out: Any) -> None:
    """The staged rows ``c_rᵀ [x_s; u_s]`` (s = the row's stage; no input term at stage N) on the states ``X`` of
    :func:`_staged_states_into` with ``u_i = z[i nu : (i+1) nu]``: ``O(N nx (nx + nu))`` for the states instead of a
    dense row each (plain loops: the blocks are a few entries wide)."""
    h = ki[Q_IST]
    N, nx, nu = ki[h + ST_N], ki[h + ST_NX], ki[h + ST_NU]
    nst = ki[Q_NST]
    cv = kf[ki[h + ST_OCV] :]  # the rows' non-zeros, by rows (CSR; columns ≥ nx are inputs)
    cp, cc = ki[ki[h + ST_ICP] :], ki[ki[h + ST_ICC] :]
    stage = ki[ki[h + ST_ISTG] :]
    for r in range(nst):  # (a function per row, called here, made the whole check ≈ 35 % slower)
        s = stage[r]
        v = 0.0
        for q in range(cp[r], cp[r + 1]):
            c = cc[q]
            if c < nx:
                v += cv[q] * X[s, c]
            elif s < N:
                v += cv[q] * z[s * nu + c - nx]
        out[r] = v


@_jit
def static_rows(kf: Any, ki: Any, A: Any, z: Any, out: Any, lz_c: Any, lz_stage: Any) -> None:
    """``Â z`` for every row (the constant rows by blocks, then the dynamic rows), written into ``out`` (m,).

    With staged dynamic rows (``lz_c`` (m_d, nx) non-empty: :func:`build_rows`) the dynamic row r is
    ``lz_c[r]ᵀ x_s`` (s = ``lz_stage[r]``) on the staged rows' states, ``O(nx)`` per row instead of ``O(n)``."""
    _static_rows_x(kf, ki, A, z, out, lz_c, lz_stage, np.empty((0, 0)), False)


@_jit
def _static_rows_x(kf: Any, ki: Any, A: Any, z: Any, out: Any, lz_c: Any, lz_stage: Any, Xs: Any,
                   x_ready: bool) -> None:
    """:func:`static_rows` with the staged rows' states in ``Xs`` when it has their shape (:func:`_states_buffer`):
    written here (the states of ``z``), or read when ``x_ready`` (already z's: :func:`_watched_rows` wrote them
    into the same buffer)."""
    m, ms, n = ki[Q_M], ki[Q_MS], ki[Q_N]
    nsel, nd, npr, nblk = ki[Q_NSEL], ki[Q_ND], ki[Q_NP], ki[Q_NBLK]
    nst = ki[Q_NST]
    lazy = lz_c.shape[0] > 0 and m > ms
    o = 0
    if nsel > 0:
        idx = ki[ki[Q_ISEL] : ki[Q_ISEL] + nsel]
        out[:nsel] = z[idx] * kf[ki[Q_OSELSC] : ki[Q_OSELSC] + nsel]
        o = nsel
    if nd > 0:
        D = kf[ki[Q_ODENSE] : ki[Q_ODENSE] + nd * n].reshape((nd, n))
        out[o : o + nd] = D @ z
        o += nd
    if _has_states(ki, lz_c):  # (nst > 0 or lazy)
        X = _states_buffer(ki, Xs)
        if not x_ready:
            _staged_states_into(kf, ki, z, X)
        if nst > 0:
            _staged_rows(kf, ki, z, X, out[o : o + nst])
            o += nst
        if lazy:
            for r in range(m - ms):  # (nx entries: a plain sum; _dot's four partial sums measured 3–5 % slower
                row = lz_c[r]  # on the whole MPC step at N = 20 and 50)
                xs = X[lz_stage[r]]
                v = 0.0
                for j in range(row.size):
                    v += row[j] * xs[j]
                out[ms + r] = v
    if npr > 0:
        w = np.empty(npr)
        _runs_mv(z, kf, ki, ki[Q_OP], ki[Q_NPRUNS], w)  # P z (P by its runs of rows)
        for k in range(nblk):
            b0 = ki[Q_IBLK] + 4 * k
            rows, w0, nr, pr = ki[b0], ki[b0 + 1], ki[b0 + 2], ki[b0 + 3]
            _runs_mv(w[w0:], kf, ki, pr, nr, out[o : o + rows])  # D_k by its runs of rows
            o += rows
    if m > ms and not lazy:
        out[ms:m] = A[ms:m] @ z


@_jit
def _build_row(kf: Any, ki: Any, A: Any, lz_c: Any, lz_M: Any, lz_HM: Any, built: Any, r: int, dense: bool) -> None:
    """The staged dynamic row r in the dense form the solves use: its ``H⁻¹Â_iᵀ = lz_c[r]ᵀ (H⁻¹M[r]ᵀ)ᵀ`` into the
    core's rows and, with ``dense``, ``Â_{ms+r} = lz_c[r]ᵀ M[r]`` into ``A`` (from the non-zero coefficients;
    ``built[r]`` = 1, or 2 for the first alone: what an active-set solve with the Gram table needs)."""
    ms, n = ki[Q_MS], ki[Q_N]
    row = A[ms + r]
    hrow = kf[ki[Q_OHA] + (ms + r) * n : ki[Q_OHA] + (ms + r + 1) * n]
    hrow[:] = 0.0
    if dense:
        row[:] = 0.0
    c = lz_c[r]
    for j in range(c.size):
        cj = c[j]
        if cj != 0.0:
            HMj = lz_HM[r, j]
            for q in range(n):
                hrow[q] += cj * HMj[q]
            if dense:
                Mj = lz_M[r, j]
                for q in range(n):
                    row[q] += cj * Mj[q]
    built[r] = 1 if dense else 2


@_jit
def build_rows(kf: Any, ki: Any, A: Any, lz_c: Any, lz_M: Any, lz_HM: Any, built: Any) -> None:
    """Every staged dynamic row not yet built (:func:`_build_row`): the dense rows and their ``H⁻¹Â_iᵀ`` for a
    path that reads them all (DAQP, the recovery QP, a caller of the buffers).

    Staged dynamic rows: the dynamic row r is ``lz_c[r]ᵀ x_s`` on the state ``x_s = M[r] z`` of a stage of the
    core's staged rows (``lz_stage``, ``lz_M`` = the stage's ``M_x``, ``lz_HM`` = ``M[r] H⁻¹``, per state). The
    verification evaluates it on the staged recursion (:func:`static_rows`); its dense form is built only when
    an active-set solve uses it (:func:`_active_solve`: its ``H⁻¹Â_iᵀ`` alone when the Gram table is given) or by
    this function (``built[r]``: 0 not yet, 2 ``H⁻¹Â_iᵀ`` only, 1 both)."""
    for r in range(built.size):
        if built[r] != 1:
            _build_row(kf, ki, A, lz_c, lz_M, lz_HM, built, r, True)


@_jit
def _gram_col(A: Any, ms0: int, use_t: bool, lz_c: Any, lz_T: Any, act: Any, slot: Any, new: Any, c_hat: Any,
              c_S: Any, j: int) -> None:
    """The Gram entries ``Â_p H⁻¹Â_jᵀ`` of row ``act[j]`` with the set's rows p (all but the new rows before j,
    which have them already), into the cache's slots (``c_hat[slot[p]]`` = ``H⁻¹Â_pᵀ``). With the Gram table
    (``use_t``: ``lz_T[q, p, r, t] = (M[r] H⁻¹ M[t]ᵀ)_{qp}`` of the staged dynamic rows) a pair of staged dynamic
    rows from their coefficients, ``O(nnz(c_r) nnz(c_t))``, and a staged dynamic row with a constant one from the
    constant row's dense form (the dynamic one's is not built then); otherwise ``Â_j · H⁻¹Â_pᵀ``. (A column per
    call, the entries in its loop: a function call per entry cost more than the entry.)"""
    ij = act[j]
    sj = slot[j]
    nc = lz_c.shape[1]
    nzj = np.empty(nc, dtype=np.int64)  # row j's non-zero coefficients (when it is a staged dynamic row), once
    nnj = 0
    if use_t and ij >= ms0:
        for pp in range(nc):
            if lz_c[ij - ms0, pp] != 0.0:
                nzj[nnj] = pp
                nnj += 1
    for p in range(act.size):
        if new[p] and p < j:
            continue
        ip = act[p]
        sp = slot[p]
        if use_t and ip >= ms0 and ij >= ms0:
            rp, rj = ip - ms0, ij - ms0
            v = 0.0
            for q in range(nc):
                cq = lz_c[rp, q]
                if cq != 0.0:
                    w = 0.0
                    for t in range(nnj):  # (the non-zeros in their order: the same sum)
                        pp = nzj[t]
                        w += lz_c[rj, pp] * lz_T[q, pp, rp, rj]
                    v += cq * w
        elif use_t and ij >= ms0:
            v = _dot(A[ip], c_hat[sj])
        else:
            v = _dot(A[ij], c_hat[sp])
        c_S[sp, sj] = v
        c_S[sj, sp] = v


@_jit
def _row_at(A: Any, ms0: int, use_t: bool, lz_c: Any, lz_M: Any, i: int, v: Any) -> float:
    """``Â_i · v``; a staged dynamic row with the Gram table (its dense form not built) from its coefficients,
    ``Σ_q c_q (M[r, q] · v)``."""
    if use_t and i >= ms0:
        r = i - ms0
        c = lz_c[r]
        s = 0.0
        for q in range(c.size):
            if c[q] != 0.0:
                s += c[q] * _dot(lz_M[r, q], v)
        return s
    return _dot(A[i], v)


@_jit
def _active_solve(kf: Any, ki: Any, A: Any, act: Any, side: Any, zu: Any, bb: Any, z_out: Any, lam_out: Any,
                  sd_out: Any, c_act: Any, c_k: Any, c_hat: Any, c_S: Any, c_b: Any, lz_c: Any, lz_M: Any, lz_HM: Any,
                  lz_T: Any, built: Any) -> bool:
    """The equality-constrained optimum of the rows ``act`` (sorted) held at their bounds: ``z = z_u − H⁻¹Â_𝒜ᵀλ``
    with ``(Â_𝒜H⁻¹Â_𝒜ᵀ)λ = Â_𝒜z_u − b̂_𝒜`` (Cholesky; False when the Gram matrix is numerically singular);
    ``sd_out[:k]`` the Gram matrix's diagonal ``Â_iH⁻¹Â_iᵀ`` (what the dual check's move reads, :func:`_dual_comp`).

    ``c_act[:c_k[0]]``, ``c_hat``, ``c_S``, ``c_b`` cache, by slots, the rows ``H⁻¹Â_iᵀ``, their Gram entries and
    ``Â_i z_u`` of the last set solved (they depend on the rows and z_u only: the caller empties the cache when
    those change): a set that differs from it by a few rows costs ``O(k n)`` new products instead of ``O(k² n)``;
    the cache then holds this set. Staged dynamic rows of the set not yet in dense form are built first
    (:func:`build_rows`); with the Gram table ``lz_T`` (non-empty) only their ``H⁻¹Â_iᵀ``: their Gram entries
    and values come from their coefficients (:func:`_gram_col`, :func:`_row_at`)."""
    m, n = ki[Q_M], ki[Q_N]
    ms0 = ki[Q_MS]
    k = act.size
    if k == 0:
        z_out[:] = zu
        return True
    use_t = lz_T.shape[0] > 0 and lz_c.shape[0] > 0
    if lz_c.shape[0] > 0:
        for j in range(k):
            r = act[j] - ms0
            if r >= 0 and built[r] == 0:
                _build_row(kf, ki, A, lz_c, lz_M, lz_HM, built, r, not use_t)
    Hinv = kf[ki[Q_OHINV] : ki[Q_OHINV] + n * n].reshape((n, n))
    # H⁻¹Â_iᵀ of every row: precomputed for the constant rows; for the dynamic rows written by the caller with
    # this solve's rows (ki[Q_HDYN] = 1, VerifiedQP.solve_buffered(dynamic_hinv=True)), or computed here
    ms = m if ki[Q_HDYN] != 0 or lz_c.shape[0] > 0 else ki[Q_MS]
    HA = kf[ki[Q_OHA] : ki[Q_OHA] + m * n].reshape((m, n))
    if k == 1:  # the commonest warm start: scalars
        i = act[0]
        h = HA[i] if i < ms else Hinv @ A[i]
        if use_t and i >= ms0:
            r = i - ms0
            s = 0.0
            for q in range(lz_c.shape[1]):
                for p in range(lz_c.shape[1]):
                    s += lz_c[r, q] * lz_c[r, p] * lz_T[q, p, r, r]
        else:
            s = _dot(A[i], h)
        bnd = bb[i + m] if side[0] > 0 else bb[i]
        if not s > 0.0:
            return False
        lam1 = (_row_at(A, ms0, use_t, lz_c, lz_M, i, zu) - bnd) / s
        if not abs(lam1) < 1e150:
            return False
        z_out[:] = zu - lam1 * h
        lam_out[0] = lam1
        sd_out[0] = s
        return True
    # the cache by slots: c_act[s] the row in slot s (−1: free), c_hat[s] its H⁻¹Â_iᵀ, c_S[s, t] the Gram entries
    # of the occupied slots (= the last set solved). A row of the last set not in this one frees its slot; a new
    # row takes a free slot, then its Gram entries with this set's rows: no cached row is copied or moved
    kc = c_k[0]
    slot = np.full(k, -1, dtype=np.int64)
    kept = 0
    for s in range(kc):
        r = c_act[s]
        if r >= 0:
            j = np.searchsorted(act, r)
            if j < k and act[j] == r:
                slot[j] = s
                kept += 1
            else:
                c_act[s] = -1
    if (k - kept) * 2 > k:  # mostly new rows: a fresh cache, the Gram matrix in one product
        for j in range(k):
            i = act[j]
            c_act[j] = i
            c_hat[j] = HA[i] if i < ms else Hinv @ A[i]
            c_b[j] = _row_at(A, ms0, use_t, lz_c, lz_M, i, zu)
            slot[j] = j
        kc = k
        if use_t:  # by columns: the staged dynamic rows' entries from the table
            every = np.ones(k, dtype=np.bool_)
            for j in range(k):
                _gram_col(A, ms0, use_t, lz_c, lz_T, act, slot, every, c_hat, c_S, j)
        else:
            c_S[:k, :k] = A[act] @ c_hat[:k].T
    elif kept < k:  # a row and column of the Gram matrix per new row
        new = slot < 0
        s = 0
        for j in range(k):
            if new[j]:
                while s < kc and c_act[s] >= 0:
                    s += 1
                i = act[j]
                c_act[s] = i
                c_hat[s] = HA[i] if i < ms else Hinv @ A[i]
                c_b[s] = _row_at(A, ms0, use_t, lz_c, lz_M, i, zu)
                slot[j] = s
                if s == kc:
                    kc += 1
        for j in range(k):
            if new[j]:
                _gram_col(A, ms0, use_t, lz_c, lz_T, act, slot, new, c_hat, c_S, j)
    c_k[0] = kc
    S = np.empty((k, k))
    for p in range(k):
        sp = slot[p]
        for j in range(k):
            S[p, j] = c_S[sp, slot[j]]
    for j in range(k):
        sd_out[j] = S[j, j]
    rhs = np.empty(k)
    for j in range(k):
        rhs[j] = c_b[slot[j]] - (bb[act[j] + m] if side[j] > 0 else bb[act[j]])
    # S = L Lᵀ, row by row of L with plain loops (k is small: a BLAS call or a temporary per column cost more than
    # the k³/6 flops); a pivot that lost all but 1e-14 of its diagonal: the rows are dependent
    L = np.zeros((k, k))
    for j in range(k):
        Lj = L[j]
        d = S[j, j]
        for q in range(j):
            d -= Lj[q] * Lj[q]
        if not d > 1e-14 * S[j, j]:
            return False
        piv = math.sqrt(d)
        Lj[j] = piv
        for i in range(j + 1, k):
            Li = L[i]
            v = S[j, i]
            for q in range(j):
                v -= Li[q] * Lj[q]
            Li[j] = v / piv
    y = np.empty(k)
    for j in range(k):
        v = rhs[j]
        Lj = L[j]
        for q in range(j):
            v -= Lj[q] * y[q]
        y[j] = v / Lj[j]
    lam = np.empty(k)
    for j in range(k - 1, -1, -1):
        v = y[j]
        for q in range(j + 1, k):
            v -= L[q, j] * lam[q]
        lam[j] = v / L[j, j]
    if not np.abs(lam).max() < 1e150:
        return False
    z_out[:] = zu
    for j in range(k):
        hj = c_hat[slot[j]]
        lj = lam[j]
        for q in range(n):
            z_out[q] -= lj * hj[q]
    lam_out[:k] = lam
    return True


@_jit
def _check(kf: Any, ki: Any, A: Any, z: Any, act: Any, side: Any, lam: Any, sd: Any, bb: Any, ptol: float, dtol: float,
           az: Any, t1: Any, rep: Any, complete: bool, az_given: bool, lz_c: Any, lz_stage: Any) -> bool:
    """:func:`_check_x` with states of its own."""
    return _check_x(kf, ki, A, z, act, side, lam, sd, bb, ptol, dtol, az, t1, rep, complete, az_given, lz_c, lz_stage,
                    np.empty((0, 0)), False)


@_jit
def _check_x(kf: Any, ki: Any, A: Any, z: Any, act: Any, side: Any, lam: Any, sd: Any, bb: Any, ptol: float,
             dtol: float, az: Any, t1: Any, rep: Any, complete: bool, az_given: bool, lz_c: Any, lz_stage: Any, Xs: Any,
             x_ready: bool) -> bool:
    """Primal, dual, complementarity and dual-move residuals of ``(z, λ on act)`` on every row (``rep`` = [primal,
    dual, complementarity, dual move], all but the dual relative to ``1 + ‖z‖∞``; ``sd`` the set's Gram diagonal,
    :func:`_dual_comp`; ``t1`` the rows' violations; ``az`` the rows' values, computed unless ``az_given``); True
    when all four are within tolerance. Without ``complete`` it stops after a failed primal check (the others NaN).
    Stationarity is not checked: it holds by construction for ``_active_solve``'s z (``VerifiedQP.verify`` adds it
    otherwise). ``Xs``, ``x_ready``: the staged rows' states (:func:`_static_rows_x`)."""
    m = ki[Q_M]
    zscale = 1.0 + np.abs(z).max()
    if not zscale < 1e150:
        rep[0], rep[1], rep[2], rep[3] = math.inf, math.nan, math.nan, math.nan
        return False
    if not az_given:
        _static_rows_x(kf, ki, A, z, az, lz_c, lz_stage, Xs, x_ready)
    bl, bu = bb[:m], bb[m:]
    primal = 0.0
    for i in range(m):
        v = max(az[i] - bu[i], bl[i] - az[i])
        if not v <= primal:  # larger, or NaN (a non-finite row value: a violation no tolerance covers)
            if v != v:
                v = math.inf
            primal = v
        t1[i] = v
    tol_p = ptol * zscale
    rep[0], rep[1], rep[2], rep[3] = primal / zscale, math.nan, math.nan, math.nan
    if primal > tol_p and not complete:
        return False
    return _dual_comp(act, side, lam, sd, az, bb, m, tol_p, dtol, zscale, rep) and primal <= tol_p


@_jit
def _watched_rows(kf: Any, ki: Any, A: Any, z: Any, wl: Any, nw: int, out: Any, lz_c: Any, lz_stage: Any,
                  Xs: Any) -> bool:
    """``Â_i z`` of the rows ``wl[:nw]`` only, into ``out[i]`` (the same values :func:`static_rows` writes): the
    staged rows' states once when a staged or staged dynamic row is among them (into ``Xs`` when it has their
    shape: :func:`_states_buffer`), ``P z`` once when a factored row is. Returns whether it wrote z's states into
    ``Xs``."""
    m, ms, n = ki[Q_M], ki[Q_MS], ki[Q_N]
    nsel, nd, npr, nblk, nst = ki[Q_NSEL], ki[Q_ND], ki[Q_NP], ki[Q_NBLK], ki[Q_NST]
    lazy = lz_c.shape[0] > 0 and m > ms
    o_st, o_f = nsel + nd, nsel + nd + nst
    need_x, need_w = False, False
    for j in range(nw):
        i = wl[j]
        if (i >= ms and lazy) or (o_st <= i < o_f):
            need_x = True
        elif o_f <= i < ms:
            need_w = True
    h = ki[Q_IST]
    N, nx, nu = ki[h + ST_N], ki[h + ST_NX], ki[h + ST_NU]
    if need_x:
        X = _states_buffer(ki, Xs)
        _staged_states_into(kf, ki, z, X)
    else:
        X = np.empty((1, 1))
    w = np.empty(npr)
    if need_w:
        _runs_mv(z, kf, ki, ki[Q_OP], ki[Q_NPRUNS], w)
    for j in range(nw):
        i = wl[j]
        if i >= ms:
            if lazy:
                r = i - ms
                row = lz_c[r]
                xs = X[lz_stage[r]]
                v = 0.0
                for q in range(row.size):
                    v += row[q] * xs[q]
                out[i] = v
            else:
                out[i] = _dot(A[i], z)
        elif i < nsel:
            out[i] = z[ki[ki[Q_ISEL] + i]] * kf[ki[Q_OSELSC] + i]
        elif i < o_st:
            out[i] = _dot(kf[ki[Q_ODENSE] + (i - nsel) * n : ki[Q_ODENSE] + (i - nsel + 1) * n], z)
        elif i < o_f:  # a staged row (as in _staged_rows)
            r = i - o_st
            s = ki[ki[h + ST_ISTG] + r]
            v = 0.0
            for q in range(ki[ki[h + ST_ICP] + r], ki[ki[h + ST_ICP] + r + 1]):
                c = ki[ki[h + ST_ICC] + q]
                if c < nx:
                    v += kf[ki[h + ST_OCV] + q] * X[s, c]
                elif s < N:
                    v += kf[ki[h + ST_OCV] + q] * z[s * nu + c - nx]
            out[i] = v
        else:  # a factored row: the block's D_k (by runs) on its part of P z
            o = o_f
            for k in range(nblk):
                b0 = ki[Q_IBLK] + 4 * k
                rows, w0, nr, pr = ki[b0], ki[b0 + 1], ki[b0 + 2], ki[b0 + 3]
                if i < o + rows:
                    out[i] = _runs_row(w[w0:], kf, ki, pr, nr, i - o)
                    break
                o += rows
    return need_x and _fits_states(ki, Xs)  # (then X is Xs: _states_buffer)


@_jit
def _check_watched(kf: Any, ki: Any, A: Any, z: Any, act: Any, side: Any, lam: Any, sd: Any, bb: Any, ptol: float,
                   dtol: float, az: Any, t1: Any, rep: Any, wl: Any, nw: int, lz_c: Any, lz_stage: Any) -> bool:
    """:func:`_check_watched_x` with states of its own."""
    return _check_watched_x(kf, ki, A, z, act, side, lam, sd, bb, ptol, dtol, az, t1, rep, wl, nw, lz_c, lz_stage,
                            np.empty((0, 0)))[0]


@_jit
def _check_watched_x(kf: Any, ki: Any, A: Any, z: Any, act: Any, side: Any, lam: Any, sd: Any, bb: Any, ptol: float,
                     dtol: float, az: Any, t1: Any, rep: Any, wl: Any, nw: int, lz_c: Any, lz_stage: Any,
                     Xs: Any) -> tuple[bool, bool]:
    """:func:`_check` on the watched rows ``wl[:nw]`` only (which hold the set ``act``): their values ``az`` and
    violations ``t1`` (the other rows' entries are left as they are); ``rep[0]`` their primal residual. A pass is
    necessary, not sufficient: the candidate is verified by :func:`_check` on every row after it. Returns (the
    pass, whether z's staged states are in ``Xs``: :func:`_watched_rows`; the check on every row reuses them)."""
    m = ki[Q_M]
    zscale = 1.0 + np.abs(z).max()
    if not zscale < 1e150:
        rep[0], rep[1], rep[2], rep[3] = math.inf, math.nan, math.nan, math.nan
        return False, False
    x_ready = _watched_rows(kf, ki, A, z, wl, nw, az, lz_c, lz_stage, Xs)
    primal = 0.0
    for j in range(nw):
        i = wl[j]
        v = max(az[i] - bb[m + i], bb[i] - az[i])
        if not v <= primal:  # (NaN: _check_x)
            if v != v:
                v = math.inf
            primal = v
        t1[i] = v
    tol_p = ptol * zscale
    rep[0], rep[1], rep[2], rep[3] = primal / zscale, math.nan, math.nan, math.nan
    if primal > tol_p:
        return False, x_ready
    return _dual_comp(act, side, lam, sd, az, bb, m, tol_p, dtol, zscale, rep), x_ready


@_jit
def _dual_comp(act: Any, side: Any, lam: Any, sd: Any, az: Any, bb: Any, m: int, tol_p: float, dtol: float,
               zscale: float, rep: Any) -> bool:
    """The dual, complementarity and dual-move residuals of ``λ`` on ``act`` into ``rep[1]``, ``rep[2]``,
    ``rep[3]`` (:func:`_check`); True when all three are within tolerance. ``sd[:k]``: the Gram diagonal
    ``Â_iH⁻¹Â_iᵀ`` of the set's rows (:func:`_active_solve`). The move of a row with a wrong-sign multiplier,
    ``|λ_i| Â_iH⁻¹Â_iᵀ``, bounds how far that row's value moves when it is released (``1/(S⁻¹)_ii ≤ S_ii``): a
    distance in z, held to the primal tolerance, whatever the scale of the cost (the relative dual residual
    alone lets a multiplier of 1e-8 pass when all of them are that small, and in a flat direction of H that
    multiplier moves the optimum far)."""
    lscale, dual, comp, move = 1.0, 0.0, 0.0, 0.0
    for j in range(act.size):
        i = act[j]
        gap = (bb[m + i] if side[j] > 0 else bb[i]) - az[i]
        lscale = max(lscale, abs(lam[j]))
        wrong = -lam[j] * side[j]
        dual = max(dual, wrong)
        if not wrong <= 0.0:  # a wrong sign (or NaN: no move bound holds)
            mv = wrong * sd[j]
            if not mv <= move:
                move = mv if mv == mv else math.inf
        comp = max(comp, abs(lam[j]) * abs(gap))
    dual /= lscale
    comp /= lscale
    rep[1], rep[2], rep[3] = dual, comp / zscale, move / zscale
    return dual <= dtol and comp <= tol_p and move <= tol_p


@_jit
def _watch(wmask: Any, wl: Any, nwa: Any, i: int) -> None:
    """Row i into the watched rows (once)."""
    if not wmask[i]:
        wmask[i] = True
        wl[nwa[0]] = i
        nwa[0] += 1


@_jit
def _watch_violated(t1: Any, tol: float, wmask: Any, wl: Any, nwa: Any) -> None:
    """Every row violated by more than ``tol`` in the violations ``t1`` of a check on every row into the
    watched rows."""
    for i in range(t1.size):
        if t1[i] > tol:
            _watch(wmask, wl, nwa, i)


@_jit
def _sorted_set(act: Any, side: Any) -> tuple[Any, Any]:
    """Rows sorted ascending, a repeated row once with the side of its first occurrence (an insertion sort:
    active sets are small, and it compiles in no time)."""
    k = act.size
    a = np.empty(k, dtype=np.int64)
    s = np.empty(k, dtype=np.int64)
    n = 0
    for j in range(k):
        v = act[j]
        q = n
        while q > 0 and a[q - 1] > v:
            q -= 1
        if q > 0 and a[q - 1] == v:
            continue  # already there, with the side of its first occurrence
        for r in range(n, q, -1):
            a[r] = a[r - 1]
            s[r] = s[r - 1]
        a[q] = v
        s[q] = side[j]
        n += 1
    return a[:n].copy(), s[:n].copy()


@_jit
def _updates(kf: Any, ki: Any, A: Any, bb: Any, zu: Any, act: Any, side: Any, z: Any, az: Any, t1: Any, lam: Any,
             sd: Any, rep: Any, ptol: float, dtol: float, seen: Any, seen_k: int, budget: int, c_act: Any, c_k: Any,
             c_hat: Any, c_S: Any, c_b: Any, lz_c: Any, lz_stage: Any, lz_M: Any, lz_HM: Any, lz_T: Any,
             built: Any, wmask: Any, wl: Any, nwa: Any, t1_all: bool, Xs: Any) -> tuple[int, Any, Any, int, int, bool,
                                                                                         bool]:
    """Up to ``budget`` dual active-set updates from the candidate ``(act, side)`` with its point ``z``, rows
    ``az``, violations ``t1`` and multipliers ``lam`` (as :func:`_check` left them): drop the row of the most
    wrong-sign multiplier, add the most violated row; each new set solved and verified. A repeated set (``seen``,
    ``seen_k`` rows filled), a dependent set, a non-finite point or a point with nothing to add or drop ends them.

    The watched rows (``wmask``, ``wl[:nwa[0]]``: the dynamic rows, the sets' rows and every row a check on all
    rows found violated) are checked first (:func:`_check_watched`); all rows only when they pass — the
    verification — and the rows that one finds violated join them. ``t1_all``: ``t1`` is from a check on all
    rows (the most violated row is sought among all of them; otherwise among the watched ones).

    Returns ``(UPDATED or NONE, the last set, its sides, seen_k, the solves used, alive, t1_all)``; ``alive``: the
    budget ran out on a set whose point, rows, violations and multipliers are those in ``z``, ``az``, ``t1``,
    ``lam`` (more updates can follow from it). ``Xs``: the staged rows' states (:func:`_static_rows_x`; on
    UPDATED, the set's)."""
    m, n = ki[Q_M], ki[Q_N]
    used = 0
    for _ in range(budget):
        tol_p = ptol * (1.0 + np.abs(z).max())
        if t1_all or nwa[0] == 0:
            i_max = t1.argmax()
        else:
            i_max = wl[0]
            for j in range(1, nwa[0]):
                if t1[wl[j]] > t1[i_max]:
                    i_max = wl[j]
        keep = lam[: act.size] * side > 0
        violated = t1[i_max] > tol_p
        if not violated and keep.all():
            return NONE, act, side, seen_k, used, False, t1_all
        if not keep.all():  # drop only the row of the most wrong-sign multiplier (dropping all of them at
            # once removed every other row of a stretch of near-parallel rows, to be added back one per solve)
            keep[:] = True
            keep[np.argmin(lam[: act.size] * side)] = False
        if violated:
            _watch(wmask, wl, nwa, i_max)
            new_act = np.append(act[keep], i_max)
            new_side = np.append(side[keep], 1 if az[i_max] > bb[m + i_max] else -1)
            n_act, n_side = _sorted_set(new_act, new_side)
        else:
            n_act, n_side = act[keep], side[keep]
        k = n_act.size
        if k > n:
            return NONE, act, side, seen_k, used, False, t1_all
        repeated = False
        for q in range(seen_k):
            if seen[q, n] == k and (seen[q, :k] == n_act).all():
                repeated = True
                break
        if repeated or seen_k >= seen.shape[0]:
            return NONE, act, side, seen_k, used, False, t1_all
        seen[seen_k, :k] = n_act
        seen[seen_k, n] = k
        seen_k += 1
        used += 1
        if not _active_solve(kf, ki, A, n_act, n_side, zu, bb, z, lam, sd, c_act, c_k, c_hat, c_S, c_b, lz_c, lz_M,
                             lz_HM, lz_T, built):
            return NONE, act, side, seen_k, used, False, t1_all
        act, side = n_act, n_side
        t1_all = False
        passed, x_ready = _check_watched_x(kf, ki, A, z, act, side, lam, sd, bb, ptol, dtol, az, t1, rep, wl, nwa[0],
                                           lz_c, lz_stage, Xs)
        if passed:  # the watched rows pass: the verification on all rows (on the states the watched check computed)
            if _check_x(kf, ki, A, z, act, side, lam, sd, bb, ptol, dtol, az, t1, rep, False, False, lz_c, lz_stage, Xs,
                        x_ready):
                return UPDATED, act, side, seen_k, used, True, True
            t1_all = True
            _watch_violated(t1, ptol * (1.0 + np.abs(z).max()), wmask, wl, nwa)
        if not np.isfinite(rep[0]):
            return NONE, act, side, seen_k, used, False, t1_all
    return NONE, act, side, seen_k, used, True, t1_all


@_jit
def candidates(kf: Any, ki: Any, A: Any, bb: Any, zu: Any, g_act: Any, g_side: Any, ptol: float, dtol: float,
               z: Any, az: Any, outi: Any, lam_out: Any, rep: Any, cf: Any, ci: Any, lz_c: Any, lz_stage: Any,
               lz_M: Any, lz_HM: Any, lz_T: Any, built: Any, X: Any) -> int:
    """The QP core's candidates before DAQP (:class:`~rampc.mpc.qp.VerifiedQP`, step 1), each verified.

    ``A`` (m, n) holds the normalised rows (the constant ones and this step's dynamic ones). Returns the code of
    the candidate that verified (``WARM``, ``SHIFTED``, ``UPDATED``) or ``NONE``. On
    success ``z`` holds the solution, ``outi[0]`` the size k of its active set, ``outi[1:1+k]`` the rows,
    ``outi[1+n:1+n+k]`` their sides, ``lam_out[:k]`` the multipliers and ``rep`` [primal, dual,
    complementarity, dual move]; on ``NONE``, ``z`` holds the last candidate's point (where DAQP's screening starts).
    ``cf`` (2n² + n, floats) and ``ci`` (1 + n, ints) are work arrays. ``lz_*``, ``built``: the staged dynamic rows
    (:func:`build_rows`; empty ``lz_c``: the dynamic rows are dense in ``A``). ``X``: the work array of the staged
    rows' states when it has their shape (:func:`_states_buffer`; any array otherwise): on success, with staged
    states (:func:`_has_states`), those of ``z`` (the last check on every row was the verification of z).
    """
    m, n = ki[Q_M], ki[Q_N]
    Xs = _states_buffer(ki, X) if _has_states(ki, lz_c) else X
    t1 = np.empty(m)
    lam = np.empty(n)
    sd = np.empty(n)  # the Gram diagonal of the set solved last (_active_solve; the dual check's move)
    # the active-set solves' cache (_active_solve), in the caller's work arrays cf (2 n² + n, floats) and ci (1 + n):
    # emptied here, since the dynamic rows changed since the last call
    c_k, c_act = ci[:1], ci[1 : 1 + n]
    c_hat, c_S = cf[: n * n].reshape((n, n)), cf[n * n : 2 * n * n].reshape((n, n))
    c_b = cf[2 * n * n : 2 * n * n + n]
    c_k[0] = 0
    found = NONE
    act, side = g_act, g_side
    z[:] = zu
    # the watched rows (_updates): the dynamic rows, the previous set's rows, the rows a check on all rows found
    # violated
    wmask = np.zeros(m, dtype=np.bool_)
    wl = np.empty(m, dtype=np.int64)
    nwa = np.zeros(1, dtype=np.int64)
    for i in range(ki[Q_MS], m):
        _watch(wmask, wl, nwa, i)
    for i in g_act:
        _watch(wmask, wl, nwa, i)
    # 1. the previous active set; alive: the updates can start from its point (z, its rows az, t1, λ: a finite
    # violation); more rows than unknowns are dependent: no solve, and no updates
    alive = False
    if act.size <= n and _active_solve(kf, ki, A, act, side, zu, bb, z, lam, sd, c_act, c_k, c_hat, c_S, c_b, lz_c,
                                       lz_M, lz_HM, lz_T, built):
        if _check_x(kf, ki, A, z, act, side, lam, sd, bb, ptol, dtol, az, t1, rep, False, False, lz_c, lz_stage, Xs,
                    False):
            found = WARM
        else:
            alive = rep[0] < math.inf
            _watch_violated(t1, ptol * (1.0 + np.abs(z).max()), wmask, wl, nwa)
    # bool(): a plain True types as a literal, and numba would compile _updates once more for it (3 600 instructions)
    t1_all = bool(True)  # noqa: UP018
    nupd = ki[Q_NUPD]
    # the sets tried (a repeated set ends the updates): row q < seen_k holds a set's k rows and, at column n, k;
    # nothing else is read (not initialised: the array is (nupd + 2) (n + 1) entries, 19 kB at N = 20)
    seen = np.empty((nupd + 2, n + 1), dtype=np.int64)
    seen_k = 0
    used = 0
    from_image = False
    image_first = ki[Q_IMAGE_FIRST] != 0  # the previous call's set came from the image, many updates or DAQP
    if found == NONE and alive and not image_first:
        # 2. dual active-set updates from it (a few: most steps the previous set does not solve need one or two)
        seen[0, : act.size] = act
        seen[0, n] = act.size
        seen_k += 1  # (not `= 1`: a literal argument would compile _updates a second time)
        found, act, side, seen_k, used, alive, t1_all = _updates(
            kf, ki, A, bb, zu, act, side, z, az, t1, lam, sd, rep, ptol, dtol, seen, seen_k, min(nupd, FIRST_UPDATES),
            c_act, c_k, c_hat, c_S, c_b, lz_c, lz_stage, lz_M, lz_HM, lz_T, built, wmask, wl, nwa, t1_all, Xs)
    if found == NONE and ki[Q_HASSUCC] != 0 and g_act.size > 0:
        # 3. the image of the previous set one stage earlier (rows without a stage are their own image), alone:
        # with the previous set beside it, the rows of consecutive stages (near-parallel half-planes) took
        # alternating signs. A stretch of active rows that moves one stage per step (a half-plane's contact
        # travelling along the horizon) takes a solve per row by updates, one by its image
        succ = ki[ki[Q_ISUCC] : ki[Q_ISUCC] + m]
        nxt = succ[g_act]
        has = nxt >= 0
        i_act, i_side = _sorted_set(nxt[has], g_side[has])
        if not (i_act.size == g_act.size and (i_act == g_act).all()) and i_act.size <= n:
            # the updates' point, kept in case the image is the worse start
            p_z, p_az, p_t1, p_lam, p_sd, p_rep = z.copy(), az.copy(), t1.copy(), lam.copy(), sd.copy(), rep.copy()
            p_all = t1_all
            ok = _active_solve(kf, ki, A, i_act, i_side, zu, bb, z, lam, sd, c_act, c_k, c_hat, c_S, c_b, lz_c, lz_M,
                               lz_HM, lz_T, built)
            if ok and _check_x(kf, ki, A, z, i_act, i_side, lam, sd, bb, ptol, dtol, az, t1, rep, False, False, lz_c,
                               lz_stage, Xs, False):
                found, act, side = SHIFTED, i_act, i_side
                from_image = True
            elif ok and rep[0] < math.inf and (not alive or rep[0] < p_rep[0]):
                act, side = i_act, i_side  # the image is the better start of the remaining updates
                alive = True
                from_image = True
                t1_all = True
                for i in i_act:
                    _watch(wmask, wl, nwa, i)
                _watch_violated(t1, ptol * (1.0 + np.abs(z).max()), wmask, wl, nwa)
                if seen_k < seen.shape[0]:
                    seen[seen_k, : act.size] = act
                    seen[seen_k, n] = act.size
                    seen_k += 1
            else:  # the updates' point stays the start
                z[:], az[:], t1[:], lam[:], sd[:], rep[:] = p_z, p_az, p_t1, p_lam, p_sd, p_rep
                t1_all = p_all
    if found == NONE and alive and used < nupd:
        # 4. the remaining updates, from the better of the two
        found, act, side, seen_k, used2, alive, t1_all = _updates(
            kf, ki, A, bb, zu, act, side, z, az, t1, lam, sd, rep, ptol, dtol, seen, seen_k, nupd - used, c_act, c_k,
            c_hat, c_S, c_b, lz_c, lz_stage, lz_M, lz_HM, lz_T, built, wmask, wl, nwa, t1_all, Xs)
        used += used2
    # the next call tries the image first after a step the quick updates from the previous set did not solve
    ki[Q_IMAGE_FIRST] = 1 if found == NONE or from_image or used > FIRST_UPDATES else 0
    if found == NONE:
        return NONE
    k = act.size
    outi[0] = k
    outi[1 : 1 + k] = act
    outi[1 + n : 1 + n + k] = side
    lam_out[:k] = lam[:k]
    return found


@_jit
def tube_support(mf: Any, mi: Any, a: Any) -> Any:
    """``h_Z(a_i)`` for the rows ``a_i`` (ns, nx) of the zonotope ``Z = c ⊕ G[−1, 1]^p``: ``aᵀc + Σ_k |aᵀg_k|``
    (exact); summed per column of ``a`` first when no generator has two non-zeros among the columns the rows
    use (the same terms)."""
    nx, p = mi[M_NX], mi[M_NG]
    ZG = mf[mi[M_OZG] : mi[M_OZG] + nx * p].reshape((nx, p))
    ns = a.shape[0]
    mask = 0  # the columns the rows use, as bits
    for i in range(ns):
        for j in range(nx):
            if a[i, j] != 0.0:
                mask |= 1 << j
    sep = -1
    if mi[M_NSEP] > mask:  # decided before for this column pattern (a cache of 2^nx entries, nx ≤ 12)
        sep = mi[mi[M_OSEP] + mask]
    if sep < 0:
        nnz = np.zeros(p)
        for j in range(nx):
            if mask & (1 << j):
                nnz += mf[mi[M_OZGNZ] + j * p : mi[M_OZGNZ] + (j + 1) * p]
        sep = 1 if p == 0 or nnz.max() <= 1.0 else 0
        if mi[M_NSEP] > mask:
            mi[mi[M_OSEP] + mask] = sep
    if sep == 1:
        colsum = mf[mi[M_OCOLSUM] : mi[M_OCOLSUM] + nx]
        h = np.zeros(ns)
        for i in range(ns):
            for j in range(nx):
                h[i] += abs(a[i, j]) * colsum[j]
    else:
        h = np.abs(a @ ZG) @ np.ones(p)
    if mi[M_CENTRED] == 0:
        h += a @ mf[mi[M_OZC] : mi[M_OZC] + nx]
    return h


@_jit
def _gzu(mf: Any, mi: Any, rf: Any, zu: Any) -> None:
    """``z_u = G_zu r`` by the blocks of ``G_zu`` (its connected components: the rows and columns of each, a dense
    block; the quadrotor's three axes are three blocks, a third of the dense product). Block b's header at
    ``mi[mi[M_IGB] + 5 b]``: rows, columns, the mi offsets of their indices, the mf offset of its values."""
    zu[:] = 0.0  # (rows in no block: G_zu's zero rows)
    for q in range(mi[M_NGB]):
        h = mi[M_IGB] + 5 * q
        nr, nc, ir, ic, ov = mi[h], mi[h + 1], mi[h + 2], mi[h + 3], mi[h + 4]
        rb = np.empty(nc)
        for j in range(nc):
            rb[j] = rf[mi[ic + j]]
        zb = mf[ov : ov + nr * nc].reshape((nr, nc)) @ rb
        for i in range(nr):
            zu[mi[ir + i]] = zb[i]


@_jit
def fill(mf: Any, mi: Any, x: Any, rf: Any, a: Any, b: Any, has_hp: bool, zu_given: bool, zu: Any, bb: Any,
         lz_c: Any, built: Any, limit: float) -> int:
    """The MPC's per-step data written into the QP core's buffers: ``z_u = −H⁻¹f = G_zu r (+ G_zx x)`` (unless
    given), the bounds of the rows that depend on ``x`` (nominal state and stage rows, the tube's rows
    ``F(x − x_0) ∈ [lo, up]``) and, with half-planes ``(a, b)`` (stages 0 … N; rows from stage s0), their
    tightened bounds and the coefficients of their normalised rows ``a_iᵀ M_x,i / ‖a_iᵀ M_x,i‖`` as staged
    dynamic rows of the core (``lz_c``, ``built`` zeroed: :func:`build_rows`; the norm from the packed
    ``M_x,i M_x,iᵀ``, ``O(nnz(a_i)²)`` per row instead of ``O(nnz(a_i) n)``). Returns 0, or ``i + 1`` for the
    first stage (counted from s0) whose half-plane has ``b = −inf`` with a non-zero normal (infeasible), or −1,
    −2, −3, −4 when ``x``, the window, the normals or the offsets leave the numeric domain (``|value| ≤ limit``;
    NaN refused; offsets may be ±inf) — checked before anything is written."""
    nz, nx, ms = mi[M_NZ], mi[M_NX], mi[M_MS]
    m = ms + mi[M_NS]
    tube = mi[M_TUBE] != 0
    # the numeric domain first (nothing is written before): |value| ≤ VALUE_LIMIT, NaN refused; b may be ±inf
    for v in x:
        if not abs(v) <= limit:
            return -1
    for v in rf:
        if not abs(v) <= limit:
            return -2
    if has_hp:
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                if not abs(a[i, j]) <= limit:
                    return -3
        for v in b:
            if not (abs(v) <= limit or v == math.inf or v == -math.inf):
                return -4
    if not zu_given:
        _gzu(mf, mi, rf, zu)
        if not tube:
            zu += mf[mi[M_OGZX] : mi[M_OGZX] + nz * nx].reshape((nz, nx)) @ x
    o, k = mi[M_O_X], mi[M_NXR]
    if k > 0 and not tube:
        sx = mf[mi[M_OXRHS] : mi[M_OXRHS] + k * nx].reshape((k, nx)) @ x
        bb[m + o : m + o + k] = mf[mi[M_OXUP] : mi[M_OXUP] + k] - sx
        bb[o : o + k] = mf[mi[M_OXLO] : mi[M_OXLO] + k] - sx
    o, k = mi[M_O_S], mi[M_NSR]
    if k > 0 and not tube:
        bb[m + o : m + o + k] = (mf[mi[M_OSUP] : mi[M_OSUP] + k]
                                 - mf[mi[M_OSRHS] : mi[M_OSRHS] + k * nx].reshape((k, nx)) @ x)
    o, k = mi[M_O_Z], mi[M_NZR]
    if k > 0:
        lo = bb[o : o + k]
        _runs_mv(x, mf, mi, mi[M_IFZR], mi[M_NFZR], lo)  # F_Z x (F_Z by its runs of rows), then the bounds
        up, f_up, f_lo = bb[m + o : m + o + k], mf[mi[M_OZUP] : mi[M_OZUP] + k], mf[mi[M_OZLO] : mi[M_OZLO] + k]
        for i in range(k):  # (slices indexed by the counter: no wrap-around test per access, _runs_mv's note)
            fx = lo[i]
            up[i] = f_up[i] - fx
            lo[i] = f_lo[i] - fx
    if not has_hp:
        return 0
    ns = mi[M_NS]
    s0 = mi[M_S0]  # the rows of stages s0 … N (the nominal MPC's stage 0 is the measurement: not a row)
    a = a[s0:]
    b = b[s0:]
    Gm = mf[mi[M_OGMHP] : mi[M_OGMHP] + ns * nx * nx].reshape((ns, nx, nx))  # M_x,i M_x,iᵀ
    inv = np.empty(ns)
    nonzero = np.zeros(ns, dtype=np.bool_)
    copied = False
    for i in range(ns):
        ai = a[i]
        amax = 0.0
        for j in range(nx):
            amax = max(amax, abs(ai[j]))
        if 0.0 < amax < TINY_ROW:  # a tiny normal: the half-plane times the power of two that brings its largest
            # entry into [0.5, 1), exactly (the same constraint; the norm, 1/norm and the support need no
            # subnormal or underflowing number). b · 2^e may overflow: ±inf, beyond every point of the domain
            if not copied:  # (the caller's arrays are not modified)
                a, b, copied = a.copy(), b.copy(), True
                ai = a[i]
            e = -math.frexp(amax)[1]
            for j in range(nx):
                ai[j] = math.ldexp(ai[j], e)
            b[i] = math.ldexp(b[i], e)
            amax = math.ldexp(amax, e)
        nd = 0.0
        if amax > 0.0:  # ‖a_iᵀM_x,i‖ = amax √(âᵀ(M Mᵀ)â), â = a_i/amax (no overflow for any a_i in the domain)
            nonzero[i] = True
            G = Gm[i]
            nd2 = 0.0
            for j in range(nx):
                if ai[j] != 0.0:
                    v = 0.0
                    for q in range(nx):
                        if ai[q] != 0.0:
                            v += G[j, q] * (ai[q] / amax)
                    nd2 += (ai[j] / amax) * v
            nd = amax * math.sqrt(nd2) if nd2 > 0.0 else 0.0
        inv[i] = 1.0 / nd if nd > 0.0 else 1.0
        for j in range(nx):
            lz_c[i, j] = ai[j] * inv[i]
        built[i] = 0
    if tube:
        rhs = b - tube_support(mf, mi, a)
    else:
        Phi = mf[mi[M_OPHIHP] : mi[M_OPHIHP] + ns * nx * nx].reshape((ns, nx, nx))
        rhs = np.empty(ns)
        for i in range(ns):
            rhs[i] = b[i] - a[i] @ (Phi[i] @ x)
    bad = 0
    for i in range(ns):
        bi = rhs[i] * inv[i] if nonzero[i] else math.inf
        if bi == -math.inf:  # b = −inf, or b/‖a_iᵀM_x,i‖ below every double (overflow): no point satisfies it
            bad = i + 1
            break
        bb[m + ms + i] = bi  # (the lower bounds stay −inf)
    return bad


@_jit
def mpc_step(x: Any, rf: Any, a: Any, b: Any, has_hp: bool, zu_given: bool, clear_dyn: bool, g_act: Any,
             g_side: Any, X: Any, u: Any, ptol: float, dtol: float, limit: float, mf: Any, mi: Any, zu: Any,
             lz_c: Any, built: Any, kf: Any, ki: Any, A: Any, bb: Any, wf: Any, wi: Any) -> tuple[int, int]:
    """One MPC step's kernels in one call: :func:`fill`, then (when it returned 0) :func:`candidates` on the
    half-plane rows as staged dynamic rows (their coefficients ``lz_c``, ``M_x`` and ``H⁻¹M_x`` from ``mf``; only
    the rows a solve uses are built in dense form: :func:`build_rows` builds the rest for a path that needs
    them) and, for a verified candidate, the plan's states into ``X`` by the staged rows' recursion (:func:`rollout`
    of the core's ``[A B]``, from z's ``x_0``, or from ``x`` when the core's ``x_0`` is not in z), and the input
    ``u = u_0 + K(x − x_0)`` (the tube's ancillary feedback ``K``, packed in ``mf``; ``u_0`` when ``x_0`` is the
    measurement) clipped to U (packed after K: a plan verified to within its tolerance may exceed U by as much,
    the input applied never does). ``clear_dyn``: a step without half-planes after one with them: the dynamic
    rows become zero rows and their bounds open (after fill's checks passed: a refused input changes nothing).
    Returns
    ``(fill's code, the candidate's code)``; the second is ``NONE`` when fill's code is not 0. The arguments
    after ``limit`` are fixed for an MPC (its packed data, then ``VerifiedQP._step_arrays``: the candidates'
    outputs and work arrays as the float and int array they are views of): the fewer arrays a call passes, the
    less it costs (:func:`mpc_step_t` takes them as one table)."""
    code = fill(mf, mi, x, rf, a, b, has_hp, zu_given, zu, bb, lz_c, built, limit)
    if code != 0:
        return code, NONE
    m, ms = ki[Q_M], ki[Q_MS]
    if clear_dyn:
        bb[m + ms : 2 * m] = math.inf
        lz_c[:] = 0.0
        built[:] = 0
    ns, nx, nz = mi[M_NS], mi[M_NX], mi[M_NZ]
    lz_M = mf[mi[M_OMXHP] : mi[M_OMXHP] + ns * nx * nz].reshape((ns, nx, nz))
    lz_HM = mf[mi[M_OHMXHP] : mi[M_OHMXHP] + ns * nx * nz].reshape((ns, nx, nz))
    lz_stage = np.arange(mi[M_S0], mi[M_S0] + ns)
    ot = mi[M_OTHP]  # the Gram table of the half-plane rows (−1: not built, too large)
    if ot >= 0:
        lz_T = mf[ot : ot + nx * nx * ns * ns].reshape((nx, nx, ns, ns))
    else:
        lz_T = np.zeros((0, 0, 0, 0))
    n = ki[Q_N]  # the views of VerifiedQP._work_views
    z, az, lam_out = wf[:n], wf[n : n + m], wf[n + m : 2 * n + m]
    rep, cf = wf[2 * n + m : 2 * n + m + REP], wf[2 * n + m + REP :]
    outi, ci = wi[: 1 + 2 * n], wi[1 + 2 * n :]
    found = candidates(kf, ki, A, bb, zu, g_act, g_side, ptol, dtol, z, az, outi, lam_out, rep, cf, ci, lz_c,
                       lz_stage, lz_M, lz_HM, lz_T, built, X)
    if found != NONE:
        h = ki[Q_IST]
        nu, x0_col = ki[h + ST_NU], ki[h + ST_X0]
        # the verification's staged states are the plan's when they start from z's x_0 (the same recursion from the
        # same point: the same floats) and X was their buffer; from the measurement x (x_0 not in z) the plan's own
        if not (x0_col >= 0 and _has_states(ki, lz_c) and _fits_states(ki, X)):
            x0 = z[x0_col : x0_col + nx] if x0_col >= 0 else x
            rollout(ki[ki[h + ST_IABP] :], ki[ki[h + ST_IABC] :], kf[ki[h + ST_OABV] :], x0, z, nu, X)
        ok = mi[M_OK]
        K = mf[ok : ok + nu * nx].reshape((nu, nx))
        u_lo, u_hi = mf[ok + nu * nx : ok + nu * nx + nu], mf[ok + nu * nx + nu : ok + nu * nx + 2 * nu]
        for i in range(nu):
            v = z[i]
            if x0_col >= 0:
                for j in range(nx):
                    v += K[i, j] * (x[j] - X[0, j])
            v = u_lo[i] if u_lo[i] > v else v  # (the order of LinearMPC._clip_to_u: the same floats)
            u[i] = u_hi[i] if u_hi[i] < v else v
    return 0, found


# ---- mpc_step's fixed arguments by address. A numba call wraps every array argument (≈ 0.2 µs each, ≈ 1 µs
# after the caches were emptied); the arrays that stay the same from step to step (mf, mi, zu, lz_c, built, kf, ki,
# A, bb, wf, wi) are passed as one int64 table of their addresses and shapes instead (fixed_table), viewed again in
# the call (_fixed_arrays). The table is valid while its arrays live and are not reallocated: its owner keeps them
# (LinearMPC._fixed) and rebuilds it when they are replaced. Without numba the "table" is the arrays themselves.
FIXED_LAYOUT = ("f1", "i1", "f1", "f2", "i1", "f1", "i1", "f2", "f1", "f1", "i1")


def _check_layout(who: str, arrays: tuple[Any, ...], kinds: tuple[str, ...]) -> None:
    """Each array of a table as its kind asks (``"f1"``: float64 1-D, ``"i2"``: int64 2-D, …), C-contiguous."""
    if len(arrays) != len(kinds):
        raise ValueError(f"{who}: {len(arrays)} arrays for a layout of {len(kinds)}")
    for i, (arr, kind) in enumerate(zip(arrays, kinds, strict=True)):
        dt = np.float64 if kind[0] == "f" else np.int64
        if arr.dtype != dt or arr.ndim != int(kind[1]) or not arr.flags.c_contiguous:
            raise ValueError(f"{who}: array {i} is {arr.dtype} {arr.shape} (contiguous {arr.flags.c_contiguous}); "
                             f"the layout asks for {kind} C-contiguous")


def fixed_table(arrays: tuple[Any, ...]) -> Any:
    """The table of ``arrays`` (``FIXED_LAYOUT``: float64/int64, 1-D/2-D, C-contiguous) for :func:`mpc_step_t`:
    their addresses and shapes (compiled) or the arrays (plain)."""
    _check_layout("fixed_table", arrays, FIXED_LAYOUT)
    if _numba is None:
        return tuple(arrays)
    T = np.zeros(3 * len(arrays), dtype=np.int64)
    for i, arr in enumerate(arrays):
        T[3 * i] = arr.ctypes.data
        T[3 * i + 1] = arr.shape[0]
        T[3 * i + 2] = arr.shape[1] if arr.ndim == 2 else 0
    return T


if _numba is not None:
    from numba.core import types as _nt
    from numba.extending import intrinsic

    _intrinsic: Any = intrinsic  # (typed Any: the decorated functions are called with the typing context implied)

    def _pointer_at(dtype: Any) -> Any:
        """A compiled ``address (int64) → pointer to dtype`` (for ``numba.carray``)."""
        ptr = _nt.CPointer(dtype)

        @_intrinsic
        def at(typingctx: Any, addr: Any) -> Any:  # pragma: no cover - compiled
            def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
                return builder.inttoptr(args[0], context.get_value_type(ptr))
            return ptr(_nt.int64), codegen
        return at

    _f64_at, _i64_at = _pointer_at(_nt.float64), _pointer_at(_nt.int64)

    @_jit
    def _fixed_arrays(T: Any) -> Any:  # pragma: no cover - compiled
        """The arrays of a :func:`fixed_table` (views of the owner's memory)."""
        c = _numba.carray
        return (c(_f64_at(T[0]), (T[1],)), c(_i64_at(T[3]), (T[4],)), c(_f64_at(T[6]), (T[7],)),
                c(_f64_at(T[9]), (T[10], T[11])), c(_i64_at(T[12]), (T[13],)), c(_f64_at(T[15]), (T[16],)),
                c(_i64_at(T[18]), (T[19],)), c(_f64_at(T[21]), (T[22], T[23])), c(_f64_at(T[24]), (T[25],)),
                c(_f64_at(T[27]), (T[28],)), c(_i64_at(T[30]), (T[31],)))
else:
    def _fixed_arrays(T: Any) -> Any:
        return T


@_jit
def mpc_step_t(x: Any, rf: Any, a: Any, b: Any, has_hp: bool, zu_given: bool, clear_dyn: bool, g_act: Any,
               g_side: Any, X: Any, u: Any, ptol: float, dtol: float, limit: float, T: Any) -> tuple[int, int]:
    """:func:`mpc_step` with its fixed arguments (``mf`` … ``wi``) as a :func:`fixed_table`."""
    mf, mi, zu, lz_c, built, kf, ki, A, bb, wf, wi = _fixed_arrays(T)
    return mpc_step(x, rf, a, b, has_hp, zu_given, clear_dyn, g_act, g_side, X, u, ptol, dtol, limit, mf, mi, zu,
                    lz_c, built, kf, ki, A, bb, wf, wi)


# ---- a composed controller's step (ComposedController.step_window) in one call: the MPC's step, then the ℓ1
# updates of its axes and the Γ monitor's check. The controller's fixed arrays (the ℓ1 constants, offsets and
# states, the monitor's model, Γ and counts) go as a second table (post_table, views again in _post_arrays; the
# same validity rule as fixed_table: their owner keeps them and rebuilds it when they are replaced).
def post_table(l1_C: Any, l1_S: tuple[Any, ...], l1_offs: Any, monitor: tuple[Any, ...] | None) -> Any:
    """The table of :func:`control_step`: the ℓ1 constants ``(na, L1_NC)``, the axes' state arrays (``L1_NS``
    each), their offsets in the stacked state, and with a monitor ``(AB, gamma, inv_gamma, max_ratio, max_excess,
    exceedances)`` (:func:`gamma_check`'s). Addresses (compiled) or the arrays (plain)."""
    na = len(l1_S)
    mon = monitor if monitor is not None else (np.zeros((0, 0)), *(np.zeros(0),) * 4, np.zeros(0, dtype=np.int64))
    _check_layout("post_table", (l1_C, l1_offs, *l1_S, *mon), ("f2", "i1", *("f1",) * na, "f2", "f1", "f1", "f1",
                                                               "f1", "i1"))
    if l1_C.shape != (na, L1_NC) or any(v.size != L1_NS for v in l1_S) or l1_offs.size != na:
        raise ValueError(f"post_table: {na} axes need constants ({na}, {L1_NC}), states of {L1_NS} and {na} offsets")
    n = mon[1].size  # the monitored states (0: no monitor); [A B]ᵀ is (n + inputs, n)
    if mon[0].shape[1] != n or any(v.size != n for v in mon[2:]):
        raise ValueError(f"post_table: the monitor's [A B]ᵀ {mon[0].shape} and vectors "
                         f"{[v.size for v in mon[1:]]} do not match its {n} states")
    if _numba is None:
        return (l1_C, l1_offs, l1_S, *mon)
    T = np.zeros(3 + na + 10, dtype=np.int64)
    AB = mon[0]
    T[0], T[1], T[2] = na, mon[1].size, AB.shape[0]
    T[3], T[4] = l1_C.ctypes.data, l1_offs.ctypes.data
    for i, v in enumerate(l1_S):
        T[5 + i] = v.ctypes.data
    for j, v in enumerate(mon):
        T[5 + na + j] = v.ctypes.data
    return T


if _numba is not None:
    @_jit
    def _post_arrays(T: Any) -> Any:  # pragma: no cover - compiled
        """The arrays of a :func:`post_table`; the axes' states copied into one ``(na, L1_NS)`` array (written back
        by :func:`_post_states`)."""
        c = _numba.carray
        na, n, nab = T[0], T[1], T[2]
        C, offs = c(_f64_at(T[3]), (na, L1_NC)), c(_i64_at(T[4]), (na,))
        S = np.empty((na, L1_NS))
        for i in range(na):
            S[i] = c(_f64_at(T[5 + i]), (L1_NS,))
        o = 5 + na
        return (C, offs, S, c(_f64_at(T[o]), (nab, n)), c(_f64_at(T[o + 1]), (n,)), c(_f64_at(T[o + 2]), (n,)),
                c(_f64_at(T[o + 3]), (n,)), c(_f64_at(T[o + 4]), (n,)), c(_i64_at(T[o + 5]), (n,)))

    @_jit
    def _post_states(T: Any, S: Any) -> None:  # pragma: no cover - compiled
        for i in range(T[0]):
            _numba.carray(_f64_at(T[5 + i]), (L1_NS,))[:] = S[i]
else:
    def _post_arrays(T: Any) -> Any:
        C, offs, S, *mon = T
        return (C, offs, np.array(S), *mon)

    def _post_states(T: Any, S: Any) -> None:
        for i, v in enumerate(T[2]):
            v[:] = S[i]


@_jit
def control_step(x: Any, rf: Any, a: Any, b: Any, has_hp: bool, zu_given: bool, clear_dyn: bool, g_act: Any,
                 g_side: Any, X: Any, u: Any, ptol: float, dtol: float, limit: float, T: Any, PT: Any, out: Any,
                 has_prev: bool, x_prev: Any, r_prev: Any, l1_limit: float) -> tuple[int, int, int, int]:
    """A composed controller's step: :func:`mpc_step_t`, and when it verified a candidate, into ``out`` the copies
    ``xa = x`` and ``ra = u`` (the MPC's input: the axes' references), the ℓ1 updates of the :func:`post_table`'s
    axes (:func:`l1_batch` on ``xa``, ``ra``: their inputs and estimates) and, with a monitor and ``has_prev``,
    :func:`gamma_check` of ``(x_prev, r_prev) → xa`` (its residual and excess): ``out = [xa, ra, u_ℓ1, est, γ,
    excess]``. Returns ``(fill's code, the candidate's code, l1_batch's code, Γ left)`` (1 / 0, −1 when not
    checked); the third is ``POST_NOT_RUN`` when no candidate verified (the caller goes on as after
    :func:`mpc_step`). The same operations in the same order as the separate calls: the same floats."""
    fcode, found = mpc_step_t(x, rf, a, b, has_hp, zu_given, clear_dyn, g_act, g_side, X, u, ptol, dtol, limit, T)
    if fcode != 0 or found == NONE:
        return fcode, found, POST_NOT_RUN, -1
    C, offs, S, AB, gamma, inv_gamma, max_ratio, max_excess, exceedances = _post_arrays(PT)
    nx, na, n = x.size, u.size, gamma.size
    xa, ra = out[:nx], out[nx : nx + na]
    u_l1, est = out[nx + na : nx + 2 * na], out[nx + 2 * na : nx + 5 * na]
    g, excess = out[nx + 5 * na : nx + 5 * na + n], out[nx + 5 * na + n : nx + 5 * na + 2 * n]
    xa[:] = x
    ra[:] = u
    code = l1_batch(C, S, xa, offs, ra, u_l1, est, l1_limit)
    if code != 0:
        return fcode, found, code, -1
    _post_states(PT, S)
    hit = -1
    if n > 0 and has_prev:
        hit = 1 if gamma_check(AB, gamma, inv_gamma, x_prev, r_prev, xa, max_ratio, max_excess, exceedances, g,
                               excess) else 0
    return fcode, found, 0, hit


# control_step's third code when the MPC step gave no verified candidate (the ℓ1 updates and the check not run)
POST_NOT_RUN = -(1 << 30)


@_jit
def _tangent(px: float, py: float, cx: float, cy: float, keep_out: float, ix: int, iy: int, a_row: Any, fx: float,
             fy: float) -> float:
    """:func:`tangent_halfplanes` at one point: the normal into ``a_row`` (zeroed), the offset returned. The normal
    is the unit vector from the axis to the point. A point on the axis has no such direction: it takes that of
    ``(fx, fy)`` (the vehicle's position relative to the axis), or +x when that is zero or not finite too (any unit
    normal gives a half-plane that excludes the whole circle; a zero row would drop the constraint)."""
    dx, dy = px - cx, py - cy
    nrm = math.sqrt(dx * dx + dy * dy)
    if not nrm >= 1e-9:  # on the axis, or so near that the squares lose digits (or underflow)
        if dx == 0.0 and dy == 0.0:
            dx, dy = fx, fy
        d = max(abs(dx), abs(dy))
        if d > 0.0 and d < math.inf:  # times the power of two that brings it to [0.5, 1): exact, no underflow
            e = -math.frexp(d)[1]
            dx, dy = math.ldexp(dx, e), math.ldexp(dy, e)
            nrm = math.sqrt(dx * dx + dy * dy)
        else:  # (zero, or not finite: NaN fails both tests)
            dx, dy, nrm = 1.0, 0.0, 1.0
    nx_, ny_ = dx / nrm, dy / nrm
    a_row[ix] = -nx_
    a_row[iy] = -ny_
    return -(keep_out + (nx_ * cx + ny_ * cy))


@_jit
def plan_tangents(window: Any, plan: Any, has_plan: bool, cx: float, cy: float, keep_out: float, ix: int, iy: int,
                  a: Any, b: Any, fx: float, fy: float) -> None:
    """The one-cylinder generator (:func:`~rampc.closed_loop.obstacles.cylinder_generator`) in one call: the
    tangent half-planes (into the zeroed ``a`` (N+1, nx) and ``b``) at the previous plan's points moved one stage
    on (its last point repeated) when ``has_plan`` and the plan is finite, else at the window's points; a point on
    the axis takes the direction of ``(fx, fy)`` (:func:`_tangent`)."""
    k = window.shape[0]
    use = has_plan
    if use:
        for i in range(plan.shape[0]):
            for j in range(plan.shape[1]):
                if not math.isfinite(plan[i, j]):
                    use = False
    for i in range(k):
        if use:
            q = min(i + 1, k - 1)  # the plan moved one stage on, its last point repeated
            px, py = plan[q, ix], plan[q, iy]
        else:
            px, py = window[i, ix], window[i, iy]
        b[i] = _tangent(px, py, cx, cy, keep_out, ix, iy, a[i], fx, fy)


@_jit
def tangent_halfplanes(pts: Any, cx: float, cy: float, keep_out: float, ix: int, iy: int, a: Any, b: Any, fx: float,
                       fy: float) -> None:
    """Per point ``pts[i] = (x, y)``, the half-plane tangent to the circle of radius ``keep_out`` around
    ``(cx, cy)`` there: ``n_iᵀ(p − c) ≥ keep_out`` written as ``a_iᵀ x ≤ b_i`` into the caller's zeroed ``a``
    (k, nx) and ``b`` (k,), on a state with the positions at ``ix``, ``iy``; a point on the axis takes the
    direction of ``(fx, fy)`` (:func:`_tangent`)
    (:class:`~rampc.closed_loop.obstacles.Cylinder`; arrays made here cost ≈ 1.4 µs each to hand back)."""
    for i in range(pts.shape[0]):
        b[i] = _tangent(pts[i, 0], pts[i, 1], cx, cy, keep_out, ix, iy, a[i], fx, fy)


@_jit
def gamma_check(AB: Any, gamma: Any, inv_gamma: Any, x_prev: Any, r_prev: Any, x: Any, max_ratio: Any,
                max_excess: Any, exceedances: Any, g: Any, excess: Any) -> bool:
    """One step of the Γ monitor (:class:`~rampc.closed_loop.monitor.GammaMonitor`): the residual
    ``γ = x − [x_prev; r_prev]ᵀ[A B]ᵀ`` into ``g``, its excess ``max(|γ| − Γ, 0)`` into ``excess``; returns whether
    any component left Γ (a NaN counts as no excess); the running maxima and counts are updated in place. (The
    outputs are the caller's arrays: an array made here costs ≈ 1.4 µs to hand back to Python.)"""
    n, nx, nr = x.size, x_prev.size, r_prev.size
    for i in range(n):  # plain loops: a BLAS call per product costs more than these few dozen flops
        v = 0.0
        for j in range(nx):
            v += x_prev[j] * AB[j, i]
        w = 0.0
        for j in range(nr):
            w += r_prev[j] * AB[nx + j, i]
        g[i] = x[i] - (v + w)
    excess[:] = 0.0
    hit = False
    for i in range(n):
        a = abs(g[i])
        e = a - gamma[i]
        max_ratio[i] = max(max_ratio[i], a * inv_gamma[i])
        if e > 0.0:
            hit = True
            excess[i] = e
    if hit:
        for i in range(n):
            if excess[i] > 0.0:
                exceedances[i] += 1
                max_excess[i] = max(max_excess[i], excess[i])
    return hit


# ---- the ℓ1 update (L1AdaptiveController): one implementation for every axis (_l1_new), the layouts of its
# constants and state in its docstring; the paper's axes (two states, a first-order C(z): L1_NC constants, L1_NS
# state entries) are the ones a composed controller updates together (l1_batch, control_step)
def l1_sizes(n: int, nc: int) -> tuple[int, int]:
    """The sizes of :func:`l1_step_n`'s constants and state for an axis of ``n`` states and a filter of ``nc``."""
    return 2 + n * n + 5 * n + 2 + nc * nc + 2 * nc + 6, 3 * n + nc + 5


L1_NC, L1_NS = l1_sizes(2, 1)


@_jit
def _l1_new(c: Any, s: Any, x: Any, r: float, limit: float, out: Any) -> tuple[int, float]:
    """One ℓ1 step of an axis of any size from the state ``s`` (unchanged), the new state written into ``out``:
    ``L1AdaptiveController._step_n``'s operations in the same order (the same floats), on arrays. Constants ``c``
    (:func:`l1_sizes`) = n, n_c, A_m (row-major), b_m, b_0, Θ×Ξ lower and upper (n + 1 each), k_m, A_c
    (row-major), B_c, C_c, k_g, the adaptation gain, the anti-windup's flag (1 with input limits, 0 without),
    lower and upper limit of u and C_cᵀC_c; state ``s`` = x̂ (n), ρ̂ (n + 1), w (n_c), x(k−1) (n), u_ℓ1(k−1),
    η̂(k−1), k (the steps since the reset), the saturated steps. Returns ``(0, u)``, or ``(1, nan)`` when the
    sample is NaN or beyond ``limit`` and ``(2, nan)`` when the update overflows."""
    n, nc = int(c[0]), int(c[1])
    for i in range(n):
        if not abs(x[i]) <= limit:
            return 1, math.nan
    if not abs(r) <= limit:
        return 1, math.nan
    oA = 2
    ob = oA + n * n
    ob0 = ob + n
    olo = ob0 + n
    ohi = olo + n + 1
    okm = ohi + n + 1
    oAc = okm + n
    oBc = oAc + nc * nc
    oCc = oBc + nc
    o = oCc + nc
    kg, gain, lim, lo_u, hi_u, cc2 = c[o], c[o + 1], c[o + 2], c[o + 3], c[o + 4], c[o + 5]
    sr, sw = n, 2 * n + 1
    sp = sw + nc
    su = sp + n
    if s[su + 2] > 0.0:  # a previous step: the predictor (3) and the adaptation law (4) with its projection
        u1 = s[su]
        eta_prev = s[sr + n]
        for i in range(n):
            eta_prev += s[sr + i] * s[sp + i]
        sm = u1 + eta_prev
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += c[oA + i * n + j] * s[j]
            out[i] = acc + c[ob + i] * sm
        eta = 0.0
        nrm = 1.0
        for i in range(n):
            pred = c[ob + i] * u1
            for j in range(n):
                pred += c[oA + i * n + j] * s[sp + j]
            eta += c[ob0 + i] * (x[i] - pred)
            nrm += s[sp + i] * s[sp + i]
        g = gain * (eta - eta_prev) / nrm
        for i in range(n + 1):
            v = s[sr + i] + (g * s[sp + i] if i < n else g)
            v = c[olo + i] if c[olo + i] > v else v  # (Python's min(max(v, lo), hi), in its order)
            out[sr + i] = c[ohi + i] if c[ohi + i] < v else v
    else:
        for i in range(2 * n + 1):
            out[i] = s[i]
    eta_hat = out[sr + n]
    u = 0.0
    for i in range(n):
        eta_hat += out[sr + i] * x[i]
        u -= c[okm + i] * x[i]
    u_l1 = 0.0  # the control law (5): C(z) strictly proper
    for j in range(nc):
        u_l1 -= c[oCc + j] * s[sw + j]
    e = eta_hat - kg * r
    for i in range(nc):
        acc = 0.0
        for j in range(nc):
            acc += c[oAc + i * nc + j] * s[sw + j]
        out[sw + i] = acc + c[oBc + i] * e
    u += u_l1
    sat = 0.0
    if lim != 0.0 and (u < lo_u or u > hi_u):
        # anti-windup: the share of u_ℓ1 not applied leaves the predictor's input, and C(z)'s state is conditioned
        # (w_c = w + d C_c / C_cᵀC_c) before it advances
        ua = lo_u if lo_u > u else u
        ua = hi_u if hi_u < ua else ua
        d = u - ua
        u_l1 -= d
        for i in range(nc):
            acc = 0.0
            for j in range(nc):
                acc += c[oAc + i * nc + j] * (s[sw + j] + d * c[oCc + j] / cc2)
            out[sw + i] = acc + c[oBc + i] * e
        u = ua
        sat = 1.0
    sx, sww = 0.0, 0.0
    for i in range(n):
        sx += out[i]
    for i in range(nc):
        sww += out[sw + i]
    if not math.isfinite(u + eta_hat + sx + sww):
        return 2, math.nan
    for i in range(n):
        out[sp + i] = x[i]
    out[su], out[su + 1], out[su + 2], out[su + 3] = u_l1, eta_hat, s[su + 2] + 1.0, s[su + 3] + sat
    return 0, u


@_jit
def l1_step_n(c: Any, s: Any, x: Any, r: float, limit: float) -> tuple[int, float]:
    """:func:`_l1_new` committed: on code 0 the state ``s`` advanced; otherwise ``s`` is unchanged."""
    out = np.empty(s.size)
    code, u = _l1_new(c, s, x, r, limit, out)
    if code == 0:
        s[:] = out
    return code, u


@_jit
def l1_step2(c: Any, s: Any, x0: float, x1: float, r: float, limit: float) -> tuple[int, float]:
    """:func:`l1_step_n` for a two-state axis with its state as two floats (no array to build in the caller)."""
    x = np.empty(2)
    x[0], x[1] = x0, x1
    return l1_step_n(c, s, x, r, limit)


@_jit
def l1_batch(C: Any, S: Any, x: Any, offs: Any, r: Any, u: Any, est: Any, limit: float) -> int:
    """:func:`_l1_new` for every two-state axis i with a first-order C(z) (constants ``C[i]``, state ``S[i]``, its
    states ``x[offs[i]:offs[i]+2]``, reference ``r[i]``) into ``u``, and the estimates ρ̂ of all axes into ``est``
    (3 per axis). All or nothing: returns 0, or −(i + 1) when axis i's sample leaves the numeric domain and i + 1
    when its update overflows, and then no state changed."""
    na = C.shape[0]
    new = np.empty((na, L1_NS))
    for i in range(na):
        code, u[i] = _l1_new(C[i], S[i], x[offs[i] : offs[i] + 2], r[i], limit, new[i])
        if code != 0:
            return -(i + 1) if code == 1 else i + 1
    for i in range(na):
        S[i][:] = new[i]
        est[3 * i], est[3 * i + 1], est[3 * i + 2] = new[i, 2], new[i, 3], new[i, 4]
    return 0

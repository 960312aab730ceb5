"""The verified QP core of the MPC: ``min ½zᵀHz + fᵀz  s.t.  bl ≤ A z ≤ bu``.

``H`` (positive definite) and the first ``m_s`` rows of ``A`` are constant; the last ``m_d`` rows change at
every solve (the per-stage half-planes of an obstacle). One path, in three visible steps:

1. **Candidate active set.** First the active set of the previous *verified* solve (the warm start; the only
   state this object keeps, dropped after any failure and by :meth:`VerifiedQP.reset`); then, when the caller
   gave a successor map (:meth:`VerifiedQP.set_successors`: the MPC's rows one stage earlier, because its
   plan moves one stage per step), the image of that set. From the better of the two (smaller
   violation), up to ``active_set_updates`` dual active-set updates: drop the row with the most wrong-sign
   multiplier, add the most violated row, solve on the new set (a repeated set ends them). If none verifies:
   DAQP (dual active set, MIT licence) on a screened subset of the rows — the rows nearest to activity at the
   candidate point — enlarged by every violated row and solved again, at most ``screening_rounds`` times;
   then DAQP on *all* rows. Each DAQP call is a pure function of the data passed to it (``daqp.solve``,
   nothing persists between calls). The candidates only decide how fast an answer is found, never which:
   every one is verified (step 3), and a failed candidate is only a starting point for the next.
2. **Solution on the active set.** ``z = z_u − H⁻¹Â_𝒜ᵀλ`` with ``(Â_𝒜H⁻¹Â_𝒜ᵀ)λ = Â_𝒜z_u − b̂_𝒜`` and
   ``z_u = −H⁻¹f`` (the equality-constrained QP of the active rows, exact up to rounding).
3. **Verification against the full problem** (:meth:`VerifiedQP.verify`, the KKT conditions; every row is
   normalised, ``Â_i = A_i/‖A_i‖``, so residuals are distances in z):

   * primal: ``max_i max(Â_i z − b̂u_i, b̂l_i − Â_i z) ≤ ε_p (1 + ‖z‖∞)`` over all rows, constant and dynamic;
   * dual: ``λ_i ≥ −ε_d s`` on rows active at their upper bound, ``λ_i ≤ ε_d s`` at the lower bound,
     ``s = max(1, ‖λ‖∞)``; and a row whose multiplier has the wrong sign moves by at most the primal tolerance
     when it is released: ``|λ_i| Â_iH⁻¹Â_iᵀ ≤ ε_p (1 + ‖z‖∞)`` (released alone, the others held, row i's value
     changes by ``λ_i/(S⁻¹)_ii``, and ``1/(S⁻¹)_ii ≤ S_ii``, S the active rows' Gram matrix ``Â_𝒜H⁻¹Â_𝒜ᵀ``). The
     first test alone is relative to max(1, ‖λ‖∞): with every multiplier below 1e-8 (a cost scaled by 1e-9, or a
     flat direction of H) it passed wrong-sign sets whose optimum lay far away; the second is a distance in z,
     the same whatever the scale of the cost;
   * complementarity: ``|λ_i| · slack_i ≤ ε_p (1 + ‖z‖∞) s``;
   * stationarity: ``‖Hz + f + Â_𝒜ᵀλ‖∞ ≤ ε_s (‖f‖∞ + ‖Hz‖∞)`` (relative: the same for a cost scaled by c > 0);
   * every entry of z finite.

   What this proves: z is the unique optimum (H ≻ 0) of the same QP with its bounds moved by at most the
   primal residual, its linear term by at most the stationarity residual, and any row with a wrong-sign
   multiplier within the primal tolerance of the value it would take if released alone — an exact certificate of
   optimality for a problem within the stated tolerances of the one posed. ``SolveStatus.OPTIMAL`` is
   returned only when it holds; DAQP's own answer is never returned unverified.

``INFEASIBLE`` is returned when DAQP reports the full problem infeasible and a phase-1 LP (scipy's HiGHS)
confirms it: the smallest achievable largest row violation is ``> ε_p (1 + ‖z‖∞)`` (reported). Below HiGHS's
own feasibility tolerance (1e-7) the LP cannot tell: DAQP is first asked again on all rows at the verification's
accuracy (a problem feasible within the tolerance is then solved and verified), and a failure is reported as a
``SOLVER_ERROR`` on a feasible problem when the LP's point satisfies every row within the tolerance, as undecided
otherwise — never as infeasible. An infeasible *subset* of rows proves nothing numerically robust on its own, so it
always escalates to the full problem. A bound pair with ``bl > bu`` is infeasible without a solve.

The numeric domain: finite bounds and data must satisfy ``|value| ≤ VALUE_LIMIT`` (checked by the callers
that build the data, :class:`~rampc.mpc.core.LinearMPC`); ``±inf`` bounds mean "no bound". There is no
sentinel value. :meth:`VerifiedQP.solve` and :meth:`VerifiedQP.solve_buffered` refuse a non-finite row
coefficient or linear term and a NaN bound (:class:`~rampc.NonFiniteInputError`, nothing changed), and the
verification counts a NaN row value as a violation. A row is scale-free: a dynamic row whose largest |entry| is
outside ``[2⁻⁵⁰⁰, 2⁵⁰⁰]`` is first multiplied, with its bounds, by the power of two (exact) that brings that
entry into ``[0.5, 1)``, so that a subnormal or huge row is normalised without underflow or overflow (its bound
may then overflow to ``±inf``: beyond every point); constant rows must lie in that range (refused otherwise).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import cached_property
from itertools import pairwise
from typing import Any, NamedTuple

import daqp
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from rampc import _kernel as _k
from rampc._guard import CallGuard, guarded, guarded_copies
from rampc._inputs import integer
from rampc.errors import ConfigurationError, NonFiniteInputError, SolveStatus
from rampc.linear.lti import Array

Index = NDArray[Any]  # row indices, sides (+1 upper, −1 lower), DAQP senses

VALUE_LIMIT = 1e12
"""Largest magnitude of a finite number the MPC accepts in measurements, references, bounds and half-planes.
Beyond it a double's 16 digits cannot resolve the tolerances above; such values are refused, never clamped."""

PRIMAL_TOL = 1e-10
"""ε_p of the verification (:class:`VerifiedQP`'s default ``primal_tol``): a plan's rows hold to within
``ε_p (1 + ‖z‖∞)``."""

_DAQP_PRIMAL_TOL = 1e-11
"""DAQP's primal tolerance: tighter than the verification's ``ε_p (1 + ‖z‖∞)`` (ε_p = 1e-10), so that its answers
verify. After DAQP failed on all rows of a problem that the phase-1 LP does not prove infeasible, it is asked once
more at 0.9 times the verification's tolerance: on a nearly empty feasible set (rows that meet only to within
rounding) the tighter tolerance makes it report infeasible where a point within the verification's tolerance
exists (its answer is verified like every other)."""
_PHASE1_ACCURACY = 1e-6
"""Below this τ* the phase-1 LP (HiGHS, feasibility tolerance 1e-7) cannot tell a feasible problem from an
infeasible one: DAQP is asked once more (its answer verified) before INFEASIBLE is reported."""

_DAQP_STATUS = {
    1: SolveStatus.OPTIMAL,
    2: SolveStatus.OPTIMAL,  # soft-optimal (no soft constraints are used)
    -1: SolveStatus.INFEASIBLE,
    -4: SolveStatus.ITERATION_LIMIT,
}
_EMPTY_I = np.zeros(0, dtype=np.int64)
_PATHS = {_k.WARM: "warm", _k.SHIFTED: "shifted", _k.UPDATED: "updated"}
_OPTIMAL_MESSAGES = {c: f"optimal ({p}, verified)" for c, p in _PATHS.items()}
_EMPTY_F = np.zeros(0)
# the kernel's staged dynamic rows when the dynamic rows are dense (_kernel.build_rows: the coefficients, M, H⁻¹M)
_NO_C = np.zeros((0, 1))
_NO_M = np.zeros((0, 1, 1))
_NO_T = np.zeros((0, 0, 0, 0))  # (no Gram table of staged dynamic rows)
_NO_X = np.zeros((0, 0))  # (no buffer for the staged states: the kernel's candidates allocate their own)
_KKT_NEW = tuple.__new__  # a named tuple's fields as one tuple, without the class's Python-level __new__


class KKTReport(NamedTuple):
    """Residuals of the KKT conditions at a candidate solution (:meth:`VerifiedQP.verify`); immutable (a named
    tuple: built once per solve, ten times cheaper than a frozen dataclass).

    Parameters
    ----------
    primal : float
        The largest bound violation, a distance in z (rows normalised).
    dual : float
        The largest wrong-sign multiplier relative to ``max(1, ‖λ‖∞)``.
    complementarity : float
        The largest ``|λ_i| · slack_i`` (distance units).
    stationarity : float
        ``‖Hz + f + Âᵀλ‖∞`` relative to ``‖f‖∞ + ‖Hz‖∞``.
    ok : bool
        Each residual within its tolerance and z finite.
    dual_move : float
        How far a row with a wrong-sign multiplier would move if it were released, at most: the largest
        ``|λ_i| · Â_iH⁻¹Â_iᵀ`` over those rows (a distance in z, relative to ``1 + ‖z‖∞``; held to ε_p like the
        primal residual; 0 when every sign is right, NaN when not computed). It keeps the dual check meaningful
        whatever the scale of the cost: ``dual`` alone is relative to ``max(1, ‖λ‖∞)``.
    """

    primal: float
    dual: float
    complementarity: float
    stationarity: float
    ok: bool
    dual_move: float = math.nan


class QPResult(NamedTuple):
    """Outcome of :meth:`VerifiedQP.solve`; immutable (a named tuple).

    Parameters
    ----------
    status : SolveStatus
        ``OPTIMAL`` only when verified.
    z : ndarray
        The solution (NaN unless ``status`` is OPTIMAL).
    active : ndarray of int
        The active rows (indices into the stacked rows).
    lam : ndarray
        Their multipliers (of the normalised rows).
    iterations : int
        DAQP iterations.
    solver_time_s : float
        Time inside DAQP [s].
    message : str
        What happened.
    path : str
        How the active set was found: ``"warm"`` (previous active set), ``"updated"`` (a primal-dual update of it),
        ``"screened"`` (DAQP on a subset), ``"full"`` (DAQP on all rows) or ``""`` (no solution).
    kkt : KKTReport or None
        The verification of the returned z (None if there was none to verify).
    feasible : bool or None, default None
        For a failure: True when a point satisfying every row to within the verification's tolerance was found
        (the phase-1 LP's) — DAQP failed on a feasible problem; None when not decided (or not a failure).
    """

    status: SolveStatus
    z: Array
    active: Index
    lam: Array
    iterations: int
    solver_time_s: float
    message: str
    path: str
    kkt: KKTReport | None
    feasible: bool | None = None


def csr_rows(M: Array) -> tuple[Index, Index, Array]:
    """The non-zeros of ``M`` by rows: row pointers (rows + 1), columns, values (the kernel's sparse loops)."""
    r, c = np.nonzero(M)
    ptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=M.shape[0]))]).astype(np.int64)
    return ptr, c.astype(np.int64), np.ascontiguousarray(M[r, c], dtype=float)


def row_runs(M: Array, slack: float = 1.5) -> tuple[Index, Array, int]:
    """The rows of a tall, thin ``M`` by runs of consecutive rows on a shared set of columns (the kernel's
    ``_runs_mv``): per run its rows L, columns c, the offset of its values (L × c by rows, from 0), then its c
    columns (ascending), as one int array; the values as one float array; the number of runs.

    A run grows row by row while its stored entries (L c) stay within ``slack`` (≥ 1) times its non-zeros plus
    4, so that a product-structured block (the tube's facets: each row on one axis's two states) is stored at the
    size of its non-zeros and evaluated in as many products, instead of densely; the zeros a run stores are exact
    (each row is the same sum in the same order as the dense product, without terms that are 0). Consecutive rows
    with the run's own columns join it at once (they keep it within the bound), so the cost is per group of rows
    with one pattern, not per row."""
    if not slack >= 1.0:
        raise ValueError(f"row_runs: slack must be ≥ 1; got {slack}")
    M = np.asarray(M, dtype=float)
    m = M.shape[0]
    nzm = M != 0.0
    change = np.ones(m, dtype=bool)
    if m > 1:
        change[1:] = np.any(nzm[1:] != nzm[:-1], axis=1)
    g_start = np.flatnonzero(change)
    g_end = np.append(g_start[1:], m) if m else g_start
    # each group's pattern as the bits of one (arbitrary-size) integer: unions and counts without sets
    packed = np.packbits(nzm[g_start], axis=1, bitorder="little")
    pats = [int.from_bytes(row.tobytes(), "little") for row in packed]
    ints: list[int] = []
    vals: list[Array] = []
    pos = 0
    j0 = L = nnz = cols = 0  # the open run: first row, rows, non-zeros, columns (bits); L = 0: none open

    def close() -> None:
        nonlocal pos
        c, x = [], cols  # the union of its rows' patterns, ascending
        while x:
            low = x & -x
            c.append(low.bit_length() - 1)
            x ^= low
        ints.extend([L, len(c), pos, *c])
        vals.append(M[j0 : j0 + L].take(c, axis=1).ravel())
        pos += L * len(c)

    for s, e, p in zip(g_start.tolist(), g_end.tolist(), pats, strict=True):
        n_p = p.bit_count()
        r = s
        while r < e:
            if not L:
                j0, L, nnz, cols = r, 1, n_p, p
                r += 1
            elif p == cols:  # (L + t) c ≤ slack (nnz + t c) + 4 holds for every t when it holds for t = 0
                L += e - r
                nnz += (e - r) * n_p
                r = e
            else:
                u = cols | p
                if (L + 1) * u.bit_count() > slack * (nnz + n_p) + 4:
                    close()
                    L = 0
                    continue
                L, nnz, cols = L + 1, nnz + n_p, u
                r += 1
    if L:
        close()
    nruns = len(vals)
    return (np.asarray(ints, dtype=np.int64), np.concatenate(vals) if vals else np.zeros(0), nruns)


def _shift_run_values(ints: Index, nruns: int, offset: int) -> None:
    """Add ``offset`` to the value offsets of :func:`row_runs`' runs (in place): where the values were packed."""
    p = 0
    for _ in range(nruns):
        ints[p + 2] += offset
        p += 3 + int(ints[p + 1])


class _Phase1(NamedTuple):
    """The phase-1 LP's answer (:meth:`VerifiedQP._phase1`)."""

    solved: bool
    tau: float  # the LP's smallest largest row violation τ*
    tol: float  # the verification's primal tolerance ε_p(1 + ‖z‖∞) at the LP's point
    time_s: float
    message: str
    witness: float  # the largest row violation of the LP's point, evaluated here


class StagedRows(NamedTuple):
    """Constant rows on the states and inputs of a linear recursion (:meth:`VerifiedQP.set_static_blocks`):
    row r is ``coef[r] · [x_s; u_s]`` at its stage ``s = stages[r]`` (no input term at s = ``horizon``), with
    ``x_{i+1} = A x_i + B u_i``, ``u_i = z[i nu : (i+1) nu]`` and ``x_0 = z[x0_col : x0_col + nx]`` (``None``:
    x_0 = 0, a term of the measurement kept in the bounds). Evaluated through the recursion, ``O(N nx (nx + nu))``
    for all the states, where the same rows written out in z cost ``O(n)`` each.

    Parameters
    ----------
    A : ndarray
        (nx, nx) the recursion's state matrix.
    B : ndarray
        (nx, nu) its input matrix.
    horizon : int
        N: the inputs ``u_0 … u_{N−1}`` are the first ``N nu`` entries of z; stages run 0 … N.
    x0_col : int or None
        Where x_0 sits in z (None: x_0 = 0).
    stages : ndarray of int
        (r,) each row's stage.
    coef : ndarray
        (r, nx + nu) each row's coefficients on ``[x_s; u_s]`` (unnormalised, as the row of ``A_static``).
    """

    A: Array
    B: Array
    horizon: int
    x0_col: int | None
    stages: Index
    coef: Array

    def check(self, n: int) -> int:
        """The number of rows; refuses a description that does not fit a z of ``n`` entries."""
        shape_b = np.shape(self.B)
        nx, nu = shape_b if len(shape_b) == 2 else (-1, -1)
        N = int(self.horizon)
        st = np.asarray(self.stages)
        ok = (nx > 0 and nu > 0 and np.shape(self.A) == (nx, nx) and np.shape(self.coef) == (st.size, nx + nu)
              and N * nu <= n and (st.size == 0 or (st.min() >= 0 and st.max() <= N))
              and (self.x0_col is None or 0 <= int(self.x0_col) <= n - nx))
        if not ok:
            raise ConfigurationError(f"set_static_blocks: staged rows do not fit (A {np.shape(self.A)}, B {shape_b}, "
                                     f"horizon {N}, coefficients {np.shape(self.coef)}, n = {n})")
        return int(st.size)


def _rows_times(A: Array, X: Array, bounds: list[int]) -> Array:
    """``A @ X`` by groups of rows ``bounds[i]:bounds[i+1]``, each on the columns where it has non-zeros (the
    tube's rows −F_Z touch the 6 columns of x_0 of 69): the terms skipped are exact zeros."""
    out = np.empty((A.shape[0], X.shape[1]))
    for a, b in pairwise(bounds):
        blk = A[a:b]
        cols = np.flatnonzero(blk.any(axis=0))
        if cols.size * 2 > A.shape[1]:
            out[a:b] = blk @ X
        else:
            out[a:b] = blk[:, cols] @ X[cols]
    return out


_CHECK_POINTS: dict[int, Array] = {}


def _check_points(n: int) -> Array:
    """Three fixed standard-normal points of R^n (seed 0; computed once per n) on which
    :meth:`VerifiedQP.set_static_blocks` compares a structure with the rows it describes."""
    pts = _CHECK_POINTS.get(n)
    if pts is None:
        pts = np.random.default_rng(0).standard_normal(size=(3, n))
        pts.setflags(write=False)
        _CHECK_POINTS[n] = pts
    return pts


def _in_row_range(v: Any) -> Any:
    """Whether ``v`` (a row's largest |entry| or its norm; a number or an array) is in ``[2⁻⁵⁰⁰, 2⁵⁰⁰]``, where
    a row is normalised as it is (NaN: False); outside, a dynamic row is rescaled first, a constant one refused."""
    return (v >= _k.TINY_ROW) & (v <= 1.0 / _k.TINY_ROW)


def _data_check(f: Array | None, bl: Array, bu: Array, rows: Array | None, who: str) -> None:
    """Raise :class:`~rampc.NonFiniteInputError` for data no solve can take: a linear term or a row coefficient
    that is not finite, a bound that is NaN (``±inf`` bounds mean "no bound"). Nothing was solved or changed."""
    bad = []
    if f is not None and not np.isfinite(f).all():
        bad.append(("the linear term f is not finite at index", np.flatnonzero(~np.isfinite(f))))
    for name, v in (("bl", bl), ("bu", bu)):
        if np.isnan(v).any():
            bad.append((f"the bounds {name} are NaN at row", np.flatnonzero(np.isnan(v))))
    if rows is not None and not np.isfinite(rows).all():
        bad.append(("the dynamic rows are not finite in row", np.unique(np.argwhere(~np.isfinite(rows))[:, 0])))
    if bad:
        what, where = bad[0]
        raise NonFiniteInputError(f"VerifiedQP.{who}: {what} {where[:5].tolist()}; nothing was solved or changed "
                                  "(±inf bounds mean no bound; rows and f must be finite)")


@guarded_copies
class VerifiedQP:
    """A strictly convex QP with constant ``H`` and constant rows ``A_static``, solved and verified.

    Parameters
    ----------
    H
        (n, n) positive definite.
    A_static
        (m_s, n) constant rows (no all-zero row).
    n_dynamic
        number of rows supplied with each solve (after the constant rows).
    primal_tol, dual_tol, stationarity_tol
        ε_p, ε_d, ε_s of the verification (module docstring).
    screening_capacity
        rows handed to DAQP in the first screened attempt, an integer ≥ 1 (at most all rows are used;
        ``None``: all rows at once).
    screening_rounds
        screened attempts before all rows are used (an integer ≥ 0).
    active_set_updates
        dual active-set updates of the best candidate (drop the most wrong-sign row, add the most
        violated row) tried before DAQP; each result is verified like any other. 32 by default: in the
        quadrotor's closed loop past the obstacle at N = 50, every step's active set was found within 32 (up to
        16 on a fifth of the steps), each update costing a few tens of µs where DAQP costs milliseconds.
    iter_limit
        DAQP's iteration limit per call (an integer ≥ 1).
    static_blocks
        ``(select, dense, factored, staged)``: the structure of the constant rows at once, as
        :meth:`set_static_blocks` takes it (checked the same way), instead of a dense packing first.

    Notes
    -----
    The buffered form :meth:`solve_buffered` lets a caller write the scaled bounds (:attr:`bl_buffer`,
    :attr:`bu_buffer`) and the normalised dynamic rows (:attr:`dynamic_rows`) in place, without copies.
    :meth:`set_static_blocks` tells the core the structure of its constant rows (rows that pick entries of z,
    dense rows, factored rows ``D (P z)``), so that a verification touches less data than the dense product.
    The candidates and their verification run in ``rampc._kernel`` (compiled by numba).
    """

    _kf: Array  # the kernel's packed data (_pack)
    _ki: Index

    def __init__(
        self,
        H: Array,
        A_static: Array,
        n_dynamic: int,
        *,
        primal_tol: float = PRIMAL_TOL,
        dual_tol: float = 1e-8,
        stationarity_tol: float = 1e-8,
        screening_capacity: int | None = 32,
        screening_rounds: int = 3,
        active_set_updates: int = 32,
        iter_limit: int = 2000,
        static_blocks: tuple[Index | None, Array | None, list[tuple[Array, Array]] | None, StagedRows | None]
        | None = None,
    ) -> None:
        self._guard = CallGuard()  # one call at a time (rampc._guard); an MPC's cores share the MPC's
        H = np.asarray(H, dtype=float)
        n = H.shape[0]
        if H.shape != (n, n) or not np.isfinite(H).all():
            raise ConfigurationError(f"H must be a finite square matrix; got shape {H.shape}")
        try:
            R = sla.cholesky(0.5 * (H + H.T), lower=False)  # H = RᵀR
        except np.linalg.LinAlgError as e:
            raise ConfigurationError(f"the QP Hessian is not positive definite ({e})") from None
        A_static = np.asarray(A_static, dtype=float).reshape(-1, n)
        if not np.isfinite(A_static).all():
            raise ConfigurationError("constant QP rows must be finite")
        amax = np.abs(A_static).max(axis=1, initial=0.0)
        far = ~_in_row_range(amax)
        if far.any():
            i = int(np.flatnonzero(far)[0])
            raise ConfigurationError(
                f"constant QP row {i} has largest |entry| {amax[i]:.3g}: every constant row must be non-zero, with "
                f"its largest |entry| in [2^-500, 2^500] (≈ [3e-151, 3e150]); multiply the row and its bounds by "
                f"one positive factor (the same constraint)")
        norms = np.linalg.norm(A_static, axis=1)
        for name, v in (("primal_tol", primal_tol), ("dual_tol", dual_tol), ("stationarity_tol", stationarity_tol)):
            if not (np.isfinite(v) and 0 < v < 1):
                raise ConfigurationError(f"{name} must be in (0, 1); got {v}")
        self.n = n
        self.ms = A_static.shape[0]
        self.md = integer(n_dynamic, "n_dynamic", minimum=0)
        self.m = self.ms + self.md
        self._H = 0.5 * (H + H.T)
        self._Rinv = sla.solve_triangular(R, np.eye(n), lower=False)
        self._Hinv = self._Rinv @ self._Rinv.T
        static_inv_norm = 1.0 / norms
        self.static_scale = static_inv_norm.copy()
        """``1/‖A_i‖`` of the constant rows: bounds passed with ``static_scaled=True`` are pre-multiplied by it
        (read-only: the rows are normalised by it at construction)."""
        self.static_scale.setflags(write=False)
        # every row normalised; the dynamic block is overwritten at each solve
        self._A = np.zeros((self.m, n))
        np.multiply(A_static, static_inv_norm[:, None], out=self._A[: self.ms])
        self._inv_norm = np.ones(self.m)
        self._inv_norm[: self.ms] = static_inv_norm
        self.primal_tol, self.dual_tol, self.stationarity_tol = float(primal_tol), float(dual_tol), float(
            stationarity_tol
        )
        cap = None if screening_capacity is None else integer(screening_capacity, "screening_capacity", minimum=1)
        self._cap = self.m if cap is None else min(self.m, cap)
        self._rounds = integer(screening_rounds, "screening_rounds", minimum=0)
        self._updates = integer(active_set_updates, "active_set_updates", minimum=0)
        self._iter_limit = integer(iter_limit, "iter_limit", minimum=1)
        self._eye = np.eye(n)  # DAQP's Hessian in least-distance form
        self._guess: tuple[Index, Index] = (_EMPTY_I, _EMPTY_I)
        self._t1 = np.empty(self.m)
        self._bb = np.empty(2 * self.m)
        self._succ: Index | None = None
        # the kernel's packed data (rampc._kernel): the structure given, else the constant rows as one dense block
        # with H⁻¹Â_iᵀ of each constant row (H⁻¹ symmetric)
        if static_blocks is None:
            self._pack(np.zeros(0, dtype=np.intp), None, self._A[: self.ms], [], self._A[: self.ms] @ self._Hinv)
        else:
            self._kf, self._ki = np.zeros(0), np.zeros(0, dtype=np.int64)
            self._set_static_blocks(*static_blocks, ha=None)
        # the kernel's outputs (z, Âz, the active set, λ, the report) and work arrays (the active-set solves'
        # cache): views of one float and one int array, one argument each of the MPC's one-call step
        self._wf = np.empty(n + self.m + n + _k.REP + 2 * n * n + n)
        self._wi = np.zeros(1 + 2 * n + 1 + n, dtype=np.int64)
        self._work_views()
        self.fills = 0
        """How often :meth:`solve` has written the buffers (a caller of :meth:`solve_buffered` that keeps constant
        data in them rewrites it when this changed)."""
        self.bl_buffer = self._bb[: self.m]
        """The scaled lower bounds of :meth:`solve_buffered` (a view the caller writes; ``−inf``: no bound)."""
        self.bu_buffer = self._bb[self.m :]
        """The scaled upper bounds of :meth:`solve_buffered`."""
        self.dynamic_rows = self._A[self.ms :]
        """The normalised dynamic rows (m_d, n) of :meth:`solve_buffered` (a view the caller writes). A
        ``LinearMPC`` keeps its half-plane rows here as staged rows: its one-call step forms
        in z only the rows its solves used (``rampc._kernel.build_rows`` forms all of them before DAQP)."""

    # ------------------------------------------------------------------ state
    _VIEWS = ("bl_buffer", "bu_buffer", "dynamic_rows", "_dyn_hinv", "_z_k", "_az_k", "_lam_k", "_rep_k", "_cf_k",
              "_oi_k", "_ci_k")

    def __getstate__(self) -> dict[str, Any]:
        # the buffers the caller and the kernel share are views of the core's arrays: a copy (pickle, deepcopy)
        # would detach them, so that writes through a view no longer reach the kernel; they are rebuilt instead
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.static_scale.setflags(write=False)  # (the copy's own, writeable after pickle and deepcopy)
        self.bl_buffer = self._bb[: self.m]
        self.bu_buffer = self._bb[self.m :]
        self.dynamic_rows = self._A[self.ms :]
        self._dyn_hinv_view()
        self._work_views()

    @guarded
    def reset(self) -> None:
        """Forget the warm start (the previous verified active set); the object is then as freshly built."""
        self._guess = (_EMPTY_I, _EMPTY_I)
        self._ki[_k.Q_IMAGE_FIRST] = 0  # the candidates' order (_kernel.candidates)

    @guarded
    def set_successors(self, succ: Index) -> None:
        """A guess of how the active set moves between consecutive solves: row ``i`` continues as row ``succ[i]``
        (``−1``: no successor). After the previous active set fails, the image of the previous set
        under this map is tried (verified like any candidate; the answer never depends on it)."""
        succ = np.asarray(succ, dtype=np.int64).ravel()
        if succ.size != self.m or (succ >= self.m).any() or (succ < -1).any():
            raise ConfigurationError(f"set_successors: succ needs {self.m} entries in [−1, m)")
        self._succ = succ
        o = int(self._ki[_k.Q_ISUCC])
        self._ki[o : o + self.m] = succ
        self._ki[_k.Q_HASSUCC] = 1

    @guarded
    def set_static_blocks(
        self,
        select: Index | None = None,
        dense: Array | None = None,
        factored: list[tuple[Array, Array]] | None = None,
        staged: StagedRows | None = None,
    ) -> None:
        """The structure of the constant rows, in their order: first rows that pick entries of z (``A_i = e_j``
        for ``j`` in ``select``), then ``dense`` rows, then the ``staged`` rows (:class:`StagedRows`: rows on the
        states and inputs of a linear recursion, evaluated through it), then for each ``(P, D)`` of ``factored``
        the rows ``D P`` (evaluated as ``D (P z)``; all ``P`` are stacked into one product). Given unnormalised, as
        the rows of ``A_static``; the core normalises them. Checked against ``A_static`` (relative 1e-9 on random
        points): a description that does not reproduce the rows is refused."""
        o_ha = int(self._ki[_k.Q_OHA])  # the rows' H⁻¹Â_iᵀ do not change (_pack copies them)
        self._set_static_blocks(select, dense, factored, staged,
                                ha=self._kf[o_ha : o_ha + self.ms * self.n].reshape(self.ms, self.n))

    def _set_static_blocks(self, select: Index | None, dense: Array | None, factored: list[tuple[Array, Array]] | None,
                           staged: StagedRows | None, *, ha: Array | None) -> None:
        """:meth:`set_static_blocks` with the rows' ``H⁻¹Â_iᵀ`` given, or (None) formed here by the kinds of rows
        the structure names, each kind on the columns it touches."""
        n = self.n
        sel = np.zeros(0, dtype=np.intp) if select is None else np.asarray(select, dtype=np.intp).ravel()
        D0 = np.zeros((0, n)) if dense is None else np.asarray(dense, dtype=float).reshape(-1, n)
        blocks = [(np.asarray(P, dtype=float).reshape(-1, n), np.asarray(D, dtype=float)) for P, D in factored or []]
        if staged is not None and not isinstance(staged, StagedRows):
            raise ConfigurationError("set_static_blocks: staged must be a StagedRows or None; got "
                                     f"{type(staged).__name__}")
        nst = 0 if staged is None else staged.check(n)
        rows = sel.size + D0.shape[0] + nst + sum(D.shape[0] for _, D in blocks)
        if rows != self.ms or any(D.shape[1] != P.shape[0] for P, D in blocks) or (sel >= n).any() or (sel < 0).any():
            raise ConfigurationError(f"set_static_blocks: the blocks describe {rows} rows of {n} columns; the core has "
                                     f"{self.ms} constant rows")
        sc = self.static_scale
        o = sel.size + D0.shape[0]
        st_scaled = None
        if staged is not None:
            st_scaled = staged._replace(coef=staged.coef * sc[o : o + nst, None])
            o += nst
        scaled = []
        for P, D in blocks:
            scaled.append((P, D * sc[o : o + D.shape[0], None]))
            o += D.shape[0]
        if ha is None:
            kinds = [sel.size, D0.shape[0], nst, *(D.shape[0] for _, D in blocks)]
            ha = _rows_times(self._A[: self.ms], self._Hinv, np.cumsum([0, *kinds]).tolist())
        kf_old, ki_old = self._kf, self._ki
        self._pack(sel, sc[: sel.size], D0 * sc[sel.size : sel.size + D0.shape[0], None], scaled, ha, st_scaled)
        Zc = _check_points(n)  # three fixed random points
        ref = Zc @ self._A[: self.ms].T
        got = np.empty_like(ref)
        for i in range(Zc.shape[0]):
            got[i] = self.row_values(Zc[i])[: self.ms]
        err = np.abs(got - ref)
        tol = 1e-9 * (1.0 + np.abs(ref).max(axis=1, initial=0.0))[:, None] + 1e-9 * np.abs(ref)
        if not np.all(err <= tol):
            self._kf, self._ki = kf_old, ki_old
            if kf_old.size:
                self._dyn_hinv_view()
            raise ConfigurationError("set_static_blocks: the blocks do not reproduce the constant rows (largest "
                                     f"difference {float(np.max(err)):.3g})")

    def _pack(self, sel: Index, sel_sc: Array | None, dense: Array, blocks: list[tuple[Array, Array]],
              ha: Array, staged: StagedRows | None = None) -> None:
        """The kernel's packed data (``_kf`` floats, ``_ki`` ints; layout in ``rampc._kernel``); ``ha`` holds
        ``H⁻¹Â_iᵀ`` of the constant rows (followed by room for the dynamic rows': :attr:`dynamic_hinv_rows`)."""
        n, m = self.n, self.m
        fl: list[Array] = []
        pos = 0

        def put(v: Array) -> int:
            nonlocal pos
            o = pos
            fl.append(np.ascontiguousarray(v, dtype=float).ravel())
            pos += fl[-1].size
            return o

        o_hinv = put(self._Hinv)
        o_ha = put(ha)  # followed by room for the dynamic rows' (contiguous in the packing)
        put(np.zeros(self.md * n))
        o_selsc = put(np.ones(0) if sel_sc is None else sel_sc)
        o_dense = put(dense)
        P = np.vstack([P for P, _ in blocks]) if blocks else np.zeros((0, n))
        p_int, p_val, p_runs = row_runs(P)  # P z by runs of rows (P's rows pick x_0 or sum one axis's inputs)
        _shift_run_values(p_int, p_runs, put(p_val))
        blk = []
        runs: list[Index] = []  # each block's D by runs of rows on shared columns (row_runs; ints after the rest)
        w0 = 0
        for Pk, D in blocks:
            r_int, r_val, n_runs = row_runs(D)
            _shift_run_values(r_int, n_runs, put(r_val))
            blk += [D.shape[0], w0, n_runs, 0]  # (the ki offset of its runs, set below)
            runs.append(r_int)
            w0 += Pk.shape[0]
        st_hdr: list[int] = []
        st_int: list[Index] = []
        if staged is not None:  # the non-zeros of [A B] and of the coefficients, by rows; ints after the header
            nx, nu = staged.B.shape
            AB = np.hstack([staged.A, staged.B])
            C = np.asarray(staged.coef, dtype=float)
            (abp, abc, abv), (cp, cc, cv) = csr_rows(AB), csr_rows(C)
            st_hdr = [staged.horizon, nx, nu, -1 if staged.x0_col is None else int(staged.x0_col), put(abv), put(cv)]
            st_int += [abp, abc, cp, cc, np.asarray(staged.stages, dtype=np.int64)]
            st_hdr += [0] * (len(st_int))  # the ki offsets, set below
        n_st = len(st_hdr) + sum(v.size for v in st_int)
        o_runs = _k.Q_HEADER + sel.size + len(blk) + m + n_st
        for k in range(len(runs)):
            blk[4 * k + 3] = o_runs + sum(v.size for v in runs[:k])
        o_p = o_runs + sum(v.size for v in runs)
        ki = np.zeros(o_p + p_int.size, dtype=np.int64)
        for k, r_int in enumerate(runs):
            ki[blk[4 * k + 3] : blk[4 * k + 3] + r_int.size] = r_int
        ki[o_p:] = p_int
        ki[_k.Q_NPRUNS] = p_runs
        ki[[_k.Q_M, _k.Q_MS, _k.Q_N, _k.Q_NSEL, _k.Q_ND, _k.Q_NP, _k.Q_NBLK]] = (
            m, self.ms, n, sel.size, dense.shape[0], P.shape[0], len(blocks))
        ki[[_k.Q_OHINV, _k.Q_OSELSC, _k.Q_ODENSE, _k.Q_OP]] = (o_hinv, o_selsc, o_dense, o_p)
        h = _k.Q_HEADER
        ki[_k.Q_ISEL], ki[_k.Q_IBLK], ki[_k.Q_ISUCC] = h, h + sel.size, h + sel.size + len(blk)
        ki[h : h + sel.size] = sel
        ki[h + sel.size : h + sel.size + len(blk)] = blk
        ki[_k.Q_NUPD] = self._updates
        ki[_k.Q_OHA] = o_ha
        if self._succ is not None:
            ki[h + sel.size + len(blk) : h + sel.size + len(blk) + m] = self._succ
            ki[_k.Q_HASSUCC] = 1
        if staged is not None:
            o_st = h + sel.size + len(blk) + m
            o = o_st + len(st_hdr)
            for j, v in enumerate(st_int):  # (ST_IABP, ST_IABC, ST_ICP, ST_ICC, ST_ISTG)
                st_hdr[_k.ST_IABP + j] = o
                ki[o : o + v.size] = v
                o += v.size
            ki[o_st : o_st + len(st_hdr)] = st_hdr
            ki[_k.Q_IST], ki[_k.Q_NST] = o_st, staged.coef.shape[0]
        self._kf = np.concatenate(fl) if fl else np.zeros(0)
        self._ki = ki
        self._dyn_hinv_view()

    def _work_views(self) -> None:
        n, m = self.n, self.m
        wf, wi = self._wf, self._wi
        self._z_k, self._az_k, self._lam_k = wf[:n], wf[n : n + m], wf[n + m : 2 * n + m]
        self._rep_k, self._cf_k = wf[2 * n + m : 2 * n + m + _k.REP], wf[2 * n + m + _k.REP :]
        self._oi_k, self._ci_k = wi[: 1 + 2 * n], wi[1 + 2 * n :]

    def _dyn_hinv_view(self) -> None:
        o = int(self._ki[_k.Q_OHA]) + self.ms * self.n
        self._dyn_hinv = self._kf[o : o + self.md * self.n].reshape(self.md, self.n)
        self._packing = self.__dict__.get("_packing", 0) + 1  # the packed data were (re)built: see _step_arrays

    def _step_arrays(self) -> tuple[Array, ...]:
        """The core's packed data, buffers and work arrays in the order of ``_kernel.mpc_step``'s last arguments:
        ``(kf, ki, A, bb, floats, ints)``, the candidates' outputs and work arrays as the two arrays they are views
        of (:meth:`_work_views`; split again in the kernel). The arrays are written in place by every solve; they
        are replaced only when the packing is rebuilt (:meth:`set_static_blocks`), which increments
        ``_packing``."""
        return (self._kf, self._ki, self._A, self._bb, self._wf, self._wi)

    @property
    def dynamic_hinv_rows(self) -> Array:
        """``H⁻¹Â_iᵀ`` of the normalised dynamic rows (m_d, n): a view a caller of :meth:`solve_buffered` may
        write with :attr:`dynamic_rows` (then ``dynamic_hinv=True``), so that an active-set solve takes them
        instead of computing ``H⁻¹Â_iᵀ`` (``O(n²)`` per row)."""
        return self._dyn_hinv

    @guarded
    def set_active_set_updates(self, n: int) -> None:
        """The number of dual active-set updates tried before DAQP (≥ 0; 0: straight to DAQP after the previous
        set and its successor)."""
        self._updates = integer(n, "active-set updates", minimum=0)
        self._ki[_k.Q_NUPD] = self._updates

    @guarded
    def set_iteration_limit(self, n: int) -> None:
        """DAQP's iteration limit per call (≥ 1)."""
        self._iter_limit = integer(n, "iteration limit", minimum=1)

    # ------------------------------------------------------------------ pieces
    def _normalise_dynamic(self, A_dyn: Array | None) -> tuple[Array, Index | None] | None:
        """Write the normalised dynamic rows into the stacked matrix; return their ``1/‖row‖`` and, when a row's
        largest |entry| lies outside ``[2⁻⁵⁰⁰, 2⁵⁰⁰]``, the powers of two its row and bounds are first multiplied
        by (exact: the same constraint; squaring such entries would underflow or overflow) (None otherwise).
        An all-zero row keeps unit scale, so ``0 ∈ [bl, bu]`` decides its feasibility, as the row demands."""
        if not self.md or A_dyn is None:
            return None
        nd = np.sqrt(np.einsum("ij,ij->i", A_dyn, A_dyn))
        exp = None
        lo, hi = nd[nd.argmin()], nd[nd.argmax()]
        if not (_in_row_range(lo) and _in_row_range(hi)):
            amax = np.abs(A_dyn).max(axis=1)
            far = (amax > 0.0) & ~_in_row_range(amax)  # (NaN: left as it is)
            if far.any():
                exp = np.where(far, -np.frexp(np.where(far, amax, 1.0))[1], 0).astype(np.intc)
                A_dyn = np.ldexp(A_dyn, exp[:, None])
                nd = np.sqrt(np.einsum("ij,ij->i", A_dyn, A_dyn))
            nd[nd == 0.0] = 1.0
        inv = 1.0 / nd
        np.multiply(A_dyn, inv[:, None], out=self._A[self.ms :])
        return inv, exp

    def _scaled(self, bl_in: Array, bu_in: Array, A_dyn: Array | None, static_scaled: bool) -> tuple[Array, Array]:
        """The bounds of the normalised rows, as views of one buffer ``[bl; bu]`` (the bound of active row i on
        side s is ``_bb[i + m·(s > 0)]``); the caller's arrays are not modified. ``static_scaled``: the constant
        rows' bounds are already multiplied by :attr:`static_scale`."""
        self.fills += 1
        scale = self._normalise_dynamic(A_dyn)
        bb = self._bb
        bl, bu = bb[: self.m], bb[self.m :]
        ms = self.ms
        if static_scaled:
            bl[:] = bl_in
            bu[:] = bu_in
        else:
            np.multiply(bl_in[:ms], self._inv_norm[:ms], out=bl[:ms])
            np.multiply(bu_in[:ms], self._inv_norm[:ms], out=bu[:ms])
            bl[ms:] = bl_in[ms:]
            bu[ms:] = bu_in[ms:]
        if scale is not None:
            inv, exp = scale
            if exp is not None:  # (first: b 2^e may overflow to ±inf, beyond every point; b·inv first could not)
                np.ldexp(bl[ms:], exp, out=bl[ms:])
                np.ldexp(bu[ms:], exp, out=bu[ms:])
            bl[ms:] *= inv
            bu[ms:] *= inv
        return bl, bu

    def _on_active_set(self, act: Index, side: Index, zu: Array) -> tuple[Array, Array] | None:
        """The equality-constrained optimum of the rows ``act`` held at their bounds in the core's buffers (None
        if singular, or more rows than unknowns: dependent)."""
        n = self.n
        if act.size > n:
            return None
        z = np.empty(n)
        lam = np.empty(max(act.size, 1))
        sd = np.empty(max(act.size, 1))
        act = np.ascontiguousarray(act, dtype=np.int64)
        side = np.ascontiguousarray(side, dtype=np.int64)
        self._ci_k[0] = 0  # an empty cache (the work arrays of the candidates, free here)
        cf, ci = self._cf_k, self._ci_k
        if not _k._active_solve(self._kf, self._ki, self._A, act, side, zu, self._bb, z, lam, sd, ci[1:], ci[:1],
                                cf[: n * n].reshape(n, n), cf[n * n : 2 * n * n].reshape(n, n), cf[2 * n * n :], _NO_C,
                                _NO_M, _NO_M, _NO_T, _EMPTY_I):
            return None
        return z, lam[: act.size]

    def row_values(self, z: Array) -> Array:
        """``Â z`` for every row (constant then dynamic; normalised), a new array."""
        zc = np.ascontiguousarray(z, dtype=float).ravel()
        if zc.size != self.n:
            raise ConfigurationError(f"row_values: z needs {self.n} entries; got {zc.size}")
        out = np.empty(self.m)
        _k.static_rows(self._kf, self._ki, self._A, zc, out, _NO_C, _EMPTY_I)
        return out

    @guarded
    def verify(
        self, z: Array, act: Index, side: Index, lam: Array, f: Array | None, bl: Array, bu: Array,
        Az: Array | None = None, *, complete: bool = True,
    ) -> tuple[KKTReport, Array]:
        """KKT residuals of ``(z, λ on rows act)`` for the full problem (scaled bounds); also returns ``Âz``.

        ``f = None`` skips the stationarity residual: only for a z built as ``z = −H⁻¹(f + Â_𝒜ᵀλ)``
        (``_on_active_set``), where stationarity holds by construction (reported as 0). ``complete=False``
        stops after a failed primal check (the other residuals are then reported as NaN: not computed).
        """
        zscale = 1.0 + float(np.abs(z).max()) if z.size else 1.0
        if not zscale < 1e150:  # non-finite (or absurd) z: nothing to verify
            return KKTReport(math.inf, math.inf, math.inf, math.inf, False, math.inf), np.full(self.m, np.nan)
        # primal, dual, complementarity, dual move on every row: the kernel's check (the one the candidates pass)
        az = np.empty(self.m) if Az is None else np.array(Az, dtype=float)
        rep = np.empty(_k.REP)
        i64 = np.int64
        act = np.ascontiguousarray(act, dtype=i64)
        ok = _k._check(self._kf, self._ki, self._A, np.ascontiguousarray(z, dtype=float), act,
                       np.ascontiguousarray(side, dtype=i64), np.ascontiguousarray(lam, dtype=float),
                       self._gram_diagonal(act), np.concatenate((bl, bu)), self.primal_tol, self.dual_tol, az,
                       self._t1, rep, complete, Az is not None, _NO_C, _EMPTY_I)
        primal, dual, comp, move = rep.tolist()
        if math.isnan(dual):  # stopped after the failed primal check (complete=False)
            return KKTReport(primal, math.nan, math.nan, math.nan, False), az
        if f is not None:
            Hz = self._H @ z
            r = Hz + f
            if act.size:
                r += self._A[act].T @ lam
            # relative to the gradient's terms, without a floor: the same test for c·H, c·f (a floor of 1 made it
            # absolute for a cost × 1e-12); its rounding is ≈ n ε (‖Hz‖∞ + ‖f‖∞), as ‖Â_𝒜ᵀλ‖∞ ≈ ‖Hz + f‖∞
            sscale = float(np.max(np.abs(f))) + float(np.max(np.abs(Hz)))
            stat = float(np.max(np.abs(r))) / max(sscale, np.finfo(float).tiny)
        else:
            stat = 0.0
        ok = bool(ok) and stat <= self.stationarity_tol and math.isfinite(stat)
        return KKTReport(primal, dual, comp, stat, ok, move), az

    def _gram_diagonal(self, act: Index) -> Array:
        """``Â_iH⁻¹Â_iᵀ = ‖Â_iR⁻¹‖²`` of the rows ``act`` (dense: every row is in ``_A`` on the paths that call
        :meth:`verify`), what the dual check's move reads (:class:`KKTReport`)."""
        M = self._A[act] @ self._Rinv
        return np.einsum("ij,ij->i", M, M)

    @cached_property
    def _M_static(self) -> Array:
        """The constant rows in DAQP's least-distance form (``Â R⁻¹``), formed when DAQP is first needed (most
        controllers never call it: the candidates verify), then kept."""
        return self._A[: self.ms] @ self._Rinv

    def _daqp_solve(self, rows: Index, v: Array, Md: Array | None, bl: Array, bu: Array, sense: Index,
                    primal_tol: float = _DAQP_PRIMAL_TOL) -> tuple:
        """DAQP on the given rows in least-distance form (``y = Rz``); a pure function of its arguments."""
        st = rows < self.ms
        if Md is None or st.all():
            M = self._M_static[rows]
        else:
            M = np.empty((rows.size, self.n))
            M[st] = self._M_static[rows[st]]
            M[~st] = Md[rows[~st] - self.ms]
        e = self._ldp_shift
        if e:  # y = 2ᵉ y': rows 2ᵉ M, linear term 2⁻ᵉ v, the same constraint values (exact: powers of two)
            M, v = np.ldexp(M, e), np.ldexp(v, -e)
        t0 = time.perf_counter()
        y, _f, flag, info = daqp.solve(
            self._eye, v, np.ascontiguousarray(M), np.ascontiguousarray(bu[rows]), np.ascontiguousarray(bl[rows]),
            sense, iter_limit=self._iter_limit, primal_tol=primal_tol,
        )
        dt = time.perf_counter() - t0
        status = _DAQP_STATUS.get(int(flag), SolveStatus.SOLVER_ERROR)
        y = np.asarray(y, dtype=float)
        lam = np.asarray(info["lam"], dtype=float)
        if e:  # back to y and to the multipliers of M y (λ = 2²ᵉ λ')
            y, lam = np.ldexp(y, e), np.ldexp(lam, 2 * e)
        return status, int(flag), y, lam, int(info.get("iterations", 0)), dt

    @cached_property
    def _ldp_shift(self) -> int:
        """The power of two by which DAQP's unknown is scaled (``y = 2ᵉ y'``) so that its rows ``2ᵉ Â R⁻¹`` have
        norms near 1: ``‖Â_iR⁻¹‖ ≤ (max_j (H⁻¹)_jj · n)^½``, of the scale of ``(max_j (H⁻¹)_jj)^½``. DAQP's
        tolerances are absolute: with the cost × 1e12 its rows had norms ≈ 1e-6 and it reported solvable QPs
        infeasible (exitflag −1). 0 (no scaling: the same floats as before it existed) within [2⁻⁸, 2⁸]."""
        peak = float(np.max(np.diag(self._Hinv), initial=0.0))
        if not 0.0 < peak < math.inf:
            return 0
        e = -round(0.5 * math.log2(peak))
        return e if abs(e) > 8 else 0

    # ------------------------------------------------------------------ the solve
    @guarded
    def solve(
        self, f: Array, bl: Array, bu: Array, A_dyn: Array | None = None, *, warm: bool = True,
        static_scaled: bool = False, zu: Array | None = None,
    ) -> QPResult:
        """Solve and verify. ``bl, bu`` (m,) for the constant then the dynamic rows; ``A_dyn`` (m_d, n).

        ``static_scaled``: the constant rows' bounds are already multiplied by :attr:`static_scale` (saves two
        vector operations per solve). ``zu``: ``−H⁻¹f`` if the caller has it (it is computed otherwise).
        Nothing the caller passes is modified. The warm start (the previous verified active set) is replaced
        only by a verified solution and dropped on any failure.
        """
        if self.md and (A_dyn is None or A_dyn.shape != (self.md, self.n)):
            shape = None if A_dyn is None else A_dyn.shape
            raise ConfigurationError(f"A_dyn must have shape ({self.md}, {self.n}); got {shape}")
        for name, v, size in (("f", f, self.n), ("bl", bl, self.m), ("bu", bu, self.m)):
            if np.shape(v) != (size,):
                raise ConfigurationError(f"{name} must have shape ({size},); got {np.shape(v)}")
        _data_check(np.asarray(f, dtype=float), np.asarray(bl, dtype=float), np.asarray(bu, dtype=float),
                    None if A_dyn is None else np.asarray(A_dyn, dtype=float), "solve")
        self._scaled(bl, bu, A_dyn, static_scaled)
        return self._with_hdyn(False, self._solve_buffered, f, zu, warm, False)

    @guarded
    def solve_buffered(
        self, f: Array | Callable[[], Array], zu: Array | None = None, *, warm: bool = True,
        dynamic_hinv: bool = False,
    ) -> QPResult:
        """:meth:`solve` on the data the caller wrote in place: :attr:`bl_buffer`, :attr:`bu_buffer` (the bounds
        of the normalised rows) and :attr:`dynamic_rows` (normalised, ``‖row‖ = 1``, or all-zero).

        ``f`` may be a zero-argument callable returning the linear term; it is then evaluated only when a DAQP
        solve or a stationarity check needs it, and ``zu = −H⁻¹f`` must be given.

        ``dynamic_hinv=True``: the caller also wrote :attr:`dynamic_hinv_rows` = ``H⁻¹Â_iᵀ`` of these dynamic rows
        (this call only; by default the core computes them). The candidates' stationarity rests on them (it holds
        by construction when they are exact), so pass it only with rows computed from the same ``Â_i``.
        """
        return self._with_hdyn(dynamic_hinv, self._solve_buffered, f, zu, warm)

    def _with_hdyn(self, dynamic_hinv: bool, solve: Callable[..., QPResult], *args: Any) -> QPResult:
        """``solve(*args)`` with the caller's ``H⁻¹Â_iᵀ`` of the dynamic rows in use (``dynamic_hinv``) for this
        call only: the flag is cleared afterwards, whatever happens."""
        self._ki[_k.Q_HDYN] = 1 if dynamic_hinv else 0
        try:
            return solve(*args)
        finally:
            self._ki[_k.Q_HDYN] = 0

    def _solve_buffered(self, f: Array | Callable[[], Array], zu: Array | None, warm: bool,
                        check: bool = True) -> QPResult:
        if check:  # (solve checked its arguments before writing them)
            _data_check(None if callable(f) else np.asarray(f, dtype=float), self.bl_buffer, self.bu_buffer,
                        self.dynamic_rows if self.md else None, "solve_buffered")
        if callable(f):
            if zu is None:
                raise ConfigurationError("solve_buffered: a lazy f needs zu = −H⁻¹f")
            f_of = f
        else:
            f_arr = f
            f_of = lambda: f_arr  # noqa: E731
            if zu is None:
                zu = -(self._Hinv @ f_arr)
        # 1. the previous verified active set, then its successor (the rows one stage earlier, when the caller
        # gave the map), then dual active-set updates of the better of the two (drop the row with the most wrong-sign
        # multiplier, add the most violated row; a repeated set ends them) — each candidate verified on every
        # row (primal, dual, complementarity; stationarity holds by construction), in the kernel
        g_act, g_side = self._guess if warm else (_EMPTY_I, _EMPTY_I)
        code = _k.candidates(self._kf, self._ki, self._A, self._bb, zu, g_act, g_side, self.primal_tol,
                             self.dual_tol, self._z_k, self._az_k, self._oi_k, self._lam_k, self._rep_k, self._cf_k,
                             self._ci_k, _NO_C, _EMPTY_I, _NO_M, _NO_M, _NO_T, _EMPTY_I, _NO_X)
        if code != _k.NONE:
            return self._take_candidate(code)
        return self._screened(f_of, zu, g_act, g_side)

    def _after_candidates(self, f_of: Callable[[], Array], zu: Array, g_act: Index, g_side: Index, *,
                          dynamic_hinv: bool) -> QPResult:
        """:meth:`solve_buffered` after its candidates ran elsewhere (the MPC's one-call step,
        ``_kernel.mpc_step``) and none verified."""
        return self._with_hdyn(dynamic_hinv, self._screened, f_of, zu, g_act, g_side)

    def _take_candidate(self, code: int) -> QPResult:
        """The verified candidate the kernel's ``candidates`` left in the work arrays (code ≠ NONE)."""
        z, rep = self._commit_candidate(code)
        k = int(self._oi_k[0])
        return QPResult(SolveStatus.OPTIMAL, z, self._oi_k[1 : 1 + k].copy(), self._lam_k[:k].copy(), 0, 0.0,
                        _OPTIMAL_MESSAGES[code], _PATHS[code], rep)

    def _commit_candidate(self, code: int) -> tuple[Array, KKTReport]:
        """:meth:`_accept` for the kernel's verified candidate (code ≠ NONE): the warm start becomes its active
        set (unchanged on the warm path); returns a copy of ``z`` and the report (the MPC's one-call step builds
        its solution from these without a :class:`QPResult`)."""
        if code != _k.WARM:
            n, oi = self.n, self._oi_k
            k = int(oi[0])
            self._keep_guess(oi[1 : 1 + k].copy(), oi[1 + n : 1 + n + k].copy(), self._lam_k[:k])
        p, d, c, mv = self._rep_k.tolist()
        return self._z_k.copy(), _KKT_NEW(KKTReport, (p, d, c, 0.0, True, mv))  # (KKTReport(...) without its __new__)

    def _screened(self, f_of: Callable[[], Array], zu: Array, g_act: Index, g_side: Index) -> QPResult:
        """Step 2 of :meth:`solve_buffered`, after no candidate verified (``_z_k`` holds the last candidate's
        point): DAQP on screened rows, then on all rows."""
        bl_s, bu_s = self.bl_buffer, self.bu_buffer
        iters, t_solver = 0, 0.0
        act, side = g_act, g_side
        z = self._z_k.copy()  # the last candidate's point (z_u without any): where the screening starts
        Az = None
        # 2. DAQP on screened rows, then on all rows. First: a row no point can satisfy (bl > bu, bu = −inf,
        # bl = +inf) is infeasible without a solve (the verification above cannot pass with one).
        with np.errstate(invalid="ignore"):
            width = bu_s - bl_s  # NaN for a pair of equal infinities, negative for bl > bu
        if self.m and not (width >= 0).all():
            i = int(np.flatnonzero(~(width >= 0))[0])
            return self._fail(SolveStatus.INFEASIBLE, f"row {i} has lower bound > upper bound ({bl_s[i]:.6g} > "
                              f"{bu_s[i]:.6g} for the normalised row)", iters, t_solver)
        f = f_of()
        v = self._Rinv.T @ f
        Md = self._A[self.ms :] @ self._Rinv if self.md else None
        if Az is None:
            Az = self.row_values(z)
        slack = np.minimum(bu_s - Az, Az - bl_s)
        if self._cap < self.m:
            mask = np.zeros(self.m, dtype=bool)
            mask[np.argpartition(slack, self._cap - 1)[: self._cap]] = True
            mask[act] = True  # keep the previous active rows
            rows = np.flatnonzero(mask)
        else:
            rows = np.arange(self.m)
        last_msg = ""
        # Attempts: screened rows (warm-started from the active set in hand, then cold if DAQP's answer from
        # that working set does not verify — DAQP can return a wrong "optimal" from an inconsistent warm working
        # set), growing by the violated rows; after `screening_rounds` attempts, or after any failure on a subset,
        # all rows (warm, then cold). Only the full problem can fail.
        max_attempts = 2 * self._rounds + 4
        daqp_tol, phase1 = _DAQP_PRIMAL_TOL, None
        attempt = -1
        while attempt + 1 < max_attempts:
            attempt += 1
            if attempt >= 2 * self._rounds:
                rows = np.arange(self.m)
            full = rows.size == self.m
            sense = np.zeros(rows.size, dtype=np.int32)
            warm_started = act.size > 0
            if warm_started:
                pos = np.searchsorted(rows, act)
                sense[pos] = np.where(side > 0, 1, 3)
            status, flag, y, lam_d, it, dt = self._daqp_solve(rows, v, Md, bl_s, bu_s, sense, daqp_tol)
            iters += it
            t_solver += dt
            last_msg = f"daqp exitflag {flag}" + ("" if daqp_tol == _DAQP_PRIMAL_TOL else
                                                  f" (again with DAQP's primal_tol {daqp_tol:.2g})")
            if not status.ok or y.size != self.n or not np.isfinite(y).all():
                if warm_started:
                    act, side = _EMPTY_I, _EMPTY_I  # the same rows again, cold
                    continue
                if full:
                    if status.ok:
                        status = SolveStatus.NON_FINITE
                    # infeasible, or any other failure on all rows: a phase-1 LP decides infeasibility
                    if phase1 is None:
                        phase1 = self._phase1(bl_s, bu_s)
                        t_solver += phase1.time_s
                        if phase1.solved and phase1.tau <= max(phase1.tol, _PHASE1_ACCURACY):
                            # feasible within the verification's tolerance, or within what the LP can tell
                            # apart: DAQP once more on all rows, cold, asked for the verification's accuracy
                            # instead of a tighter one it may not reach on a nearly empty feasible set (its
                            # answer is verified like every other)
                            daqp_tol = max(_DAQP_PRIMAL_TOL, 0.9 * phase1.tol)
                            act, side = _EMPTY_I, _EMPTY_I
                            max_attempts = attempt + 2
                            continue
                    return self._decide_infeasible(status, last_msg, phase1, iters, t_solver)
                rows = np.arange(self.m)  # a failed subset proves nothing: go to the full problem
                continue
            zd = self._Rinv @ y
            Azd = self.row_values(zd)
            viol = np.maximum(Azd - bu_s, bl_s - Azd)
            tol_p = self.primal_tol * (1.0 + float(np.max(np.abs(zd))))
            bad = np.flatnonzero(viol > tol_p)
            nzl = np.flatnonzero(lam_d)
            act_d, side_d, lam_a = rows[nzl], np.where(lam_d[nzl] > 0, 1, -1), lam_d[nzl]
            if bad.size == 0 or full:
                path = "full" if full else "screened"
                cand = self._on_active_set(act_d, side_d, zu)
                if cand is not None:
                    z, lam = cand
                    rep, _ = self.verify(z, act_d, side_d, lam, None, bl_s, bu_s)
                    if rep.ok:
                        return self._accept(z, act_d, side_d, lam, rep, iters, t_solver, path)
                rep, _ = self.verify(zd, act_d, side_d, lam_a, f, bl_s, bu_s, Azd)
                if rep.ok:
                    return self._accept(zd, act_d, side_d, lam_a, rep, iters, t_solver, path)
                if warm_started:
                    act, side = _EMPTY_I, _EMPTY_I
                    continue
                if full:
                    return self._fail(
                        SolveStatus.SOLVER_ERROR,
                        f"{last_msg}: the solution failed verification on all rows (primal {rep.primal:.2e}, dual "
                        f"{rep.dual:.2e}, complementarity {rep.complementarity:.2e}, stationarity "
                        f"{rep.stationarity:.2e})", iters, t_solver, rep,
                    )
                rows = np.arange(self.m)
                continue
            # violated rows join the selection (with the rows active in this attempt)
            act, side = act_d, side_d
            mask = np.zeros(self.m, dtype=bool)
            mask[rows] = True
            mask[bad] = True
            rows = np.flatnonzero(mask)
        return self._fail(SolveStatus.SOLVER_ERROR, last_msg + " (no attempt verified)", iters, t_solver)

    # ------------------------------------------------------------------ outcomes
    def _accept(
        self, z: Array, act: Index, side: Index, lam: Array, rep: KKTReport, iters: int, t: float, path: str,
        same: bool = False,
    ) -> QPResult:
        if not same:  # the warm path keeps its active set
            self._keep_guess(act, side, lam)
        return QPResult(SolveStatus.OPTIMAL, z, act, lam, iters, t, f"optimal ({path}, verified)", path, rep)

    def _keep_guess(self, act: Index, side: Index, lam: Array) -> None:
        """The next warm start: the verified active set without its zero multipliers (sorted by row)."""
        if np.count_nonzero(lam) == lam.size:  # (the usual case: 0.4 µs, where `(lam != 0).all()` took 2.3)
            self._guess = (act, side)
        else:
            keep = lam != 0
            self._guess = (act[keep], side[keep])

    def _fail(
        self, status: SolveStatus, message: str, iters: int = 0, t: float = 0.0, rep: KKTReport | None = None,
        feasible: bool | None = None,
    ) -> QPResult:
        self._guess = (_EMPTY_I, _EMPTY_I)
        return QPResult(status, np.full(self.n, np.nan), _EMPTY_I, _EMPTY_F, iters, t, message, "", rep, feasible)

    def _phase1(self, bl: Array, bu: Array) -> _Phase1:
        """The phase-1 LP (scipy's HiGHS: dual simplex without presolve, and HiGHS' default if that fails): the
        smallest achievable largest row violation ``τ*`` of the normalised rows, with the largest row violation of
        the LP's point evaluated here (HiGHS meets its rows to within its own feasibility tolerance, 1e-7, so below
        that its τ* alone proves nothing)."""
        from scipy.optimize import linprog

        A = self._A
        up, lo = np.isfinite(bu), np.isfinite(bl)
        rows = np.vstack([A[up], -A[lo]])
        rhs = np.concatenate([bu[up], -bl[lo]])
        A_ub = np.hstack([rows, -np.ones((rows.shape[0], 1))])
        c = np.zeros(self.n + 1)
        c[-1] = 1.0
        bounds = [(None, None)] * self.n + [(0.0, None)]
        t0 = time.perf_counter()
        # dual simplex without presolve: the same τ* as HiGHS' default here, 40 % faster on these small LPs
        lp = linprog(c, A_ub=A_ub, b_ub=rhs, bounds=bounds, method="highs-ds", options={"presolve": False})
        if lp.status != 0 or lp.x is None:  # HiGHS' default (presolve, its choice of method) before giving up
            lp = linprog(c, A_ub=A_ub, b_ub=rhs, bounds=bounds, method="highs")
        dt = time.perf_counter() - t0
        if lp.status != 0 or lp.x is None:
            return _Phase1(False, math.inf, 0.0, dt, str(lp.message), math.inf)
        z = np.asarray(lp.x[:-1], dtype=float)
        az = self.row_values(z)
        with np.errstate(invalid="ignore"):
            witness = float(np.max(np.maximum(az - bu, bl - az), initial=0.0))
        tol = self.primal_tol * (1.0 + float(np.max(np.abs(z), initial=0.0)))
        return _Phase1(True, float(lp.x[-1]), tol, dt, str(lp.message), witness)

    def _decide_infeasible(
        self, status: SolveStatus, msg: str, phase1: _Phase1, iters: int, t: float
    ) -> QPResult:
        """After DAQP failed on all rows (also after its retry at the verification's accuracy): the phase-1 LP's
        ``τ* > ε_p(1 + ‖z‖∞)`` proves infeasibility (→ INFEASIBLE, τ* reported). Otherwise DAQP's failure is
        reported as it is (never as infeasible): as a failure on a feasible problem when the LP's point satisfies
        every row to within the tolerance, as undecided when it does not (the LP's τ* is below HiGHS's own
        tolerance, and its point violates a row by more than the verification allows)."""
        solved, tau, tol, _dt, lp_msg, witness = phase1
        if not solved:
            return self._fail(SolveStatus.SOLVER_ERROR, f"{msg} on all rows; the phase-1 LP failed too ({lp_msg})",
                              iters, t)
        if tau > tol:
            return self._fail(SolveStatus.INFEASIBLE,
                              f"infeasible: no point satisfies every row to within {tau:.3g} (phase-1 LP; {msg})",
                              iters, t)
        if status is SolveStatus.INFEASIBLE:
            status = SolveStatus.SOLVER_ERROR
        if witness <= tol:
            return self._fail(status, f"{msg} on all rows, but the problem is feasible (the phase-1 LP's point "
                              f"satisfies every row to within {witness:.2e} ≤ {tol:.2e})", iters, t, feasible=True)
        return self._fail(status, f"{msg} on all rows; feasibility undecided at the tolerance {tol:.2e}: the "
                          f"phase-1 LP reports {tau:.2e}, its point violates a row by {witness:.2e} (HiGHS's "
                          "feasibility tolerance is 1e-7)", iters, t)

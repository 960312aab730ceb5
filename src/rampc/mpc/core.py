"""Linear MPC on ``x+ = A x + B u`` in tracking form, condensed to a dense QP built once.

Decision ``z = [u_0 … u_{N−1}]`` (nominal MPC) or ``z = [u_0 … u_{N−1}, x_0]`` (tube MPC, Mayne, Seron,
Raković 2005: the nominal initial state is free with ``x(k) ∈ x_0 ⊕ Z``). Cost, the paper's (20) in
tracking form::

    ½ Σ_{i<N} (x_i − r_i)ᵀQ(x_i − r_i) + (u_i − u^r_i)ᵀR(u_i − u^r_i) + ½ (x_N − r_N)ᵀP(x_N − r_N)

with the feed-forward ``u^r_i = B⁺(r_{i+1} − A r_i)`` by default, so that following a moving reference is
not biased toward zero input. Constraints (tightened by Z and KZ in the tube MPC, (21)): ``x_i ∈ X``,
``u_i ∈ U`` and per-stage half-planes ``a_iᵀ x_i ≤ b_i`` supplied with each solve (the obstacle).
Per step only vectors (and the half-plane rows) are updated; H is constant.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

from rampc import _kernel as _k
from rampc._blas import one_blas_thread
from rampc._checked import convert
from rampc._guard import CallGuard, busy, guarded, guarded_copies, read_guarded
from rampc._inputs import _F8, ReadOnlyRecord, integer, option, read_only, real_array, real_number
from rampc.errors import (
    ConfigurationError,
    DesignConditionError,
    EmptyTightenedSetError,
    MPCInfeasibleError,
    MPCSolveError,
    NonFiniteInputError,
    SolveStatus,
)
from rampc.linear.lti import Array, as_matrix, dlqr, spectral_radius
from rampc.mpc.qp import (
    _OPTIMAL_MESSAGES,
    _PATHS,
    VALUE_LIMIT,
    Index,
    KKTReport,
    QPResult,
    StagedRows,
    VerifiedQP,
    _shift_run_values,
    csr_rows,
    row_runs,
)
from rampc.sets.mrpi import components
from rampc.sets.polytope import HPolytope, paired_rows
from rampc.sets.tracking import CERTIFICATE_TOL as TRACKING_TOL
from rampc.sets.tracking import TrackingSet, cached_tracking_set, certify_tracking_set
from rampc.sets.zonotope import Zonotope

_EMPTY_I = np.zeros(0, dtype=np.int64)  # a cold start's active set
_NO_HP = np.zeros((0, 0))  # the kernel's half-plane arguments when there are none
_NO_B = np.zeros(0)
_OPTIMAL = SolveStatus.OPTIMAL
# the largest Gram table of the half-plane rows packed (entries: (N+1)² nx²; 16 MB), LinearMPC._gram_table
_GRAM_TABLE_LIMIT = 2_000_000

FailurePolicy = Literal["raise", "hold", "ancillary", "recover"]


@dataclass(frozen=True)
class StageConstraints(ReadOnlyRecord):
    """Mixed state–input rows ``F x_i + G u_i ≤ h`` on every stage ``i = 0 … N−1`` (e.g. a command envelope:
    rows on what the plant is asked to do, which depends on the state and the MPC's input).

    In the tube MPC the rows hold for the nominal plan and are tightened so that they hold for the real
    state and input of the tube, ``x = x_i + e``, ``u = u_i + K e``, ``e ∈ Z``: ``h − h_Z((F + G K)ᵀ)`` row by
    row (the exact support of the zonotope Z).

    Parameters
    ----------
    F : ndarray, shape (m, nx)
        The rows on the state.
    G : ndarray, shape (m, nu)
        The rows on the input.
    h : ndarray, shape (m,)
        The bounds (finite, or ``+inf``: no bound).
    names : tuple of str, default ()
        Labels of the rows in messages.
    tighten : bool, default True
        ``False`` keeps the rows on the plan only (no margin for the tube): the real command may then exceed them
        by up to that support — a weaker, explicitly chosen guarantee for when the tightened rows leave nothing.
    """

    F: Array
    G: Array
    h: Array
    names: tuple[str, ...] = ()
    tighten: bool = True

    def __post_init__(self) -> None:
        # read-only copies: an MPC packs the rows at construction (a caller's later write would not reach them)
        F = np.atleast_2d(real_array(self.F, "StageConstraints.F", copy=True))
        G = np.atleast_2d(real_array(self.G, "StageConstraints.G", copy=True))
        h = real_array(self.h, "StageConstraints.h", copy=True).ravel()
        if F.ndim != 2 or G.ndim != 2:
            raise ConfigurationError(f"StageConstraints: F and G must be matrices; got F {F.shape}, G {G.shape}")
        object.__setattr__(self, "names", convert(self.names, tuple[str, ...], "StageConstraints: names"))
        object.__setattr__(self, "tighten", convert(self.tighten, bool, "StageConstraints: tighten"))
        if F.shape[0] != h.size or G.shape[0] != h.size:
            raise ConfigurationError(f"StageConstraints: F {F.shape}, G {G.shape} and h ({h.size},) must have as "
                                     "many rows")
        for name, v in (("F", F), ("G", G)):
            if not np.isfinite(v).all() or (np.abs(v) > VALUE_LIMIT).any():
                raise ConfigurationError(f"StageConstraints.{name} must be finite with |value| ≤ {VALUE_LIMIT:.0e}")
        if np.isnan(h).any() or (np.isfinite(h) & (np.abs(h) > VALUE_LIMIT)).any() or (h == -np.inf).any():
            raise ConfigurationError(f"StageConstraints.h must be finite (or +inf: no bound) with |h| ≤ "
                                     f"{VALUE_LIMIT:.0e}; got {h.tolist()}")
        if self.names and len(self.names) != h.size:
            raise ConfigurationError(f"StageConstraints.names: {len(self.names)} names for {h.size} rows")
        read_only(F, G, h)
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "h", h)

    @property
    def n_rows(self) -> int:
        """The number of rows per stage."""
        return int(self.h.size)

    def residual(self, x: ArrayLike, u: ArrayLike) -> Array:
        """``F x + G u − h`` (≤ 0 where the rows hold)."""
        return self.F @ np.asarray(x, dtype=float) + self.G @ np.asarray(u, dtype=float) - self.h


@dataclass(frozen=True)
class MPCSolution(ReadOnlyRecord):
    """One MPC step (what :meth:`LinearMPC.solve` returns); :attr:`~rampc.mpc.MPCSolution.cost` is the tracking cost
    at the plan (NaN on failure), computed on first access.

    Parameters
    ----------
    status : SolveStatus
        The QP's status (``SolveStatus.OPTIMAL`` when ``ok``: verified against every row).
    message : str
        What happened, in words (the failure and the policy applied, or the path of a verified solve).
    u : ndarray, shape (nu,)
        The input to apply: ``u_0* + K(x − x_0*)`` (tube) or ``u_0*`` (nominal), clipped to U (the plan meets
        U's rows to within its verification's tolerance; the input applied always within U), or the
        fallback's input (clipped too).
    u0 : ndarray, shape (nu,)
        The first nominal input.
    x0 : ndarray, shape (nx,)
        The nominal initial state (``x0 = x`` for the nominal MPC).
    x_plan : ndarray, shape (N+1, nx)
        The planned nominal states.
    u_plan : ndarray, shape (N, nu)
        The planned inputs.
    iterations : int
        DAQP iterations of this step.
    solve_time_s : float
        Wall time of the whole step [s].
    solver_time_s : float
        Time inside DAQP [s] (0 on the warm path).
    fallback : str or None
        ``None`` if the QP solution is applied, else ``"hold"``, ``"ancillary"`` or ``"recover"``.
    fallbacks_total : int
        Fallbacks since construction or :meth:`LinearMPC.reset`.
    kkt : KKTReport or None
        The verification of the plan against the full QP; ``OPTIMAL`` only when ``kkt.ok``.
    path : str
        How the active set was found: ``"warm"``, ``"updated"``, ``"screened"``, ``"full"`` (:class:`VerifiedQP`).
    theta : ndarray or None
        The artificial steady state's parameter with terminal ingredients for tracking (:attr:`x_s` = ``M_x θ``).
    violation : ndarray or None
        With ``fallback="recover"``, the largest violation of a softened row in the recovery plan, per stage
        ``0 … N`` (distance units of the normalised rows; 0 where the stage is feasible to the verification's
        primal tolerance); else None.

    Notes
    -----
    The arrays are read-only: the MPC keeps its last solution (the ``"hold"`` policy shifts its plan) and a
    composed controller builds its next half-planes around ``x_plan``, so a solution is a record, not a
    buffer. Copy an array to change it (``sol.u.copy()``).
    """

    status: SolveStatus
    message: str
    u: Array
    u0: Array
    x0: Array
    x_plan: Array
    u_plan: Array
    iterations: int
    solve_time_s: float
    solver_time_s: float
    fallback: str | None
    fallbacks_total: int
    kkt: KKTReport | None = None
    path: str = ""
    theta: Array | None = None
    violation: Array | None = None
    _cost_data: tuple[Array, Array, Array, Array | None, tuple[Array, ...]] | None = field(
        default=None, repr=False, compare=False
    )

    @property
    def ok(self) -> bool:
        """True when the plan is verified optimal and applied (no fallback)."""
        return self.status.ok and self.fallback is None

    @property
    def x_s(self) -> Array | None:
        """The artificial steady state ``M_x θ`` (terminal ingredients for tracking; None without)."""
        off = self.__dict__.get("_offset")
        return None if off is None or self.theta is None else off[0] @ self.theta

    @cached_property
    def cost(self) -> float:
        """The MPC objective at the plan: the tracking cost (20), plus the offset cost ``½‖x_s − r_N‖²_T``
        with terminal ingredients for tracking (NaN on failure); computed on first access."""
        if self._cost_data is None:
            return float("nan")
        X, U, Xr, Ur, (A, Bpinv, Q, R, P) = self._cost_data
        if Ur is None:  # the default feed-forward B⁺(r_{i+1} − A r_i)
            Ur = (Xr[1:] - Xr[:-1] @ A.T) @ Bpinv.T
        ex, eu = X - Xr, U - Ur
        stage = np.einsum("ij,jk,ik->", ex[:-1], Q, ex[:-1]) + np.einsum("ij,jk,ik->", eu, R, eu)
        total = stage + ex[-1] @ P @ ex[-1]
        off = self.__dict__.get("_offset")
        if off is not None and self.theta is not None:
            d = off[0] @ self.theta - Xr[-1]
            total += d @ off[1] @ d
        return float(0.5 * total)


_FIXED_ARRAYS = ("A", "B", "Q", "R", "P", "K", "T_offset", "input_lower", "input_upper", "u_lo_t", "u_hi_t",
                 "stage_h_t", "stage_tightening", "_Bpinv")


def _stack_prediction(A: Array, B: Array, N: int) -> tuple[Array, Array]:
    nx, nu = B.shape
    Phi = np.zeros(((N + 1) * nx, nx))
    Gam = np.zeros(((N + 1) * nx, N * nu))
    Ai = np.eye(nx)
    for i in range(N + 1):
        Phi[i * nx : (i + 1) * nx] = Ai
        Ai = A @ Ai
    AiB = [B]
    for _ in range(N - 1):
        AiB.append(A @ AiB[-1])  # A^k B
    G4 = Gam.reshape(N + 1, nx, N, nu)  # a view: block (i, j) = A^(i−1−j) B for j < i
    for k in range(N):  # the k-th block diagonal below the main one at once
        G4[np.arange(k + 1, N + 1), :, np.arange(0, N - k), :] = AiB[k]
    return Phi, Gam


def _block_diagonal(M: Array, k: int) -> Array:
    """``k`` copies of the square ``M`` on the diagonal (``kron(I_k, M)`` without its products)."""
    n = M.shape[0]
    out = np.zeros((k * n, k * n))
    i = np.arange(k)
    out.reshape(k, n, k, n)[i, :, i, :] = M
    return out


def _blocks(G: Array) -> list[tuple[Index, Index]]:
    """The connected components of the non-zeros of ``G``: (rows, columns) of each block (rows or columns
    without a non-zero belong to none), so that ``G x`` is the sum of its dense blocks' products. In the order
    of their first row, rows and columns ascending: rows that share a column are linked
    (:func:`rampc.sets.mrpi.components` of that graph)."""
    nzp = G != 0
    live = np.flatnonzero(nzp.any(axis=1))
    P = nzp[live].astype(np.float64)
    out = []
    for comp in components((P @ P.T) > 0):  # (0/1 products: exact counts of the shared columns)
        rows = live[comp]
        out.append((rows.astype(np.int64), np.flatnonzero(nzp[rows].any(axis=0)).astype(np.int64)))
    return out


def _limited(name: str, v: Array, k: int, allow_inf: bool = False) -> None:
    """Refuse NaN, and finite magnitudes beyond ``VALUE_LIMIT`` (1e12) (and ±inf unless allowed).

    Called only when the caller's one-dot-product check ``vᵀv ≤ LIMIT²`` failed (NaN, inf or a large entry)."""
    a = np.abs(v)
    if (a <= VALUE_LIMIT).all():
        return
    bad = np.flatnonzero(~(a <= VALUE_LIMIT) & ~(np.isinf(v) if allow_inf else False))
    if bad.size == 0:
        return
    vals = v.ravel()[bad][:6].tolist()
    if np.isfinite(v.ravel()[bad]).all():
        raise NonFiniteInputError(
            f"{name} at step k={k} is outside the numeric domain |value| ≤ {VALUE_LIMIT:.0e} at flat index "
            f"{bad[:6].tolist()} (values {vals}); rescale the units or check the sensor. Nothing was solved or changed."
        )
    raise NonFiniteInputError(
        f"{name} is not finite at step k={k}, flat index {bad[:6].tolist()} (values {vals}); nothing was solved "
        "or changed"
    )


#: the largest condensed QP a constructor builds: its dense matrices' estimated bytes (:func:`_check_size`)
MAX_QP_BYTES = 4 * 2**30


def _flag(value: Any, what: str) -> bool:
    """``value`` as a bool: True or False (numpy's too); anything else (``"no"``, 1, None) is refused rather than
    read by its truth value."""
    if isinstance(value, np.bool_):
        return bool(value)
    raise ConfigurationError(f"{what} must be True or False; got {type(value).__name__} {value!r:.60}")


def _constraint_names(names: Any, X: HPolytope) -> list[str]:
    """The labels of X's rows in messages: ``names`` (a list or tuple of strings, one per row) or the default."""
    if names is None:
        return [f"state row {i}: F_{i}ᵀx ≤ {X.g[i]:.4g}" for i in range(X.F.shape[0])]
    if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
        raise ConfigurationError(f"constraint_names must be a list of strings, one per state constraint row; got "
                                 f"{type(names).__name__} {names!r:.60}")
    if len(names) != X.F.shape[0]:
        raise ConfigurationError(f"constraint_names: {len(names)} names for {X.F.shape[0]} state constraint rows")
    return list(names)


def _check_size(N: int, nx: int, nu: int) -> None:
    """Refuse a horizon whose condensed QP would not fit in memory, before anything is allocated: the QP has
    ``N nu`` (+ ``nx``) variables and, with state and input bounds, ≈ ``2 (N + 1) nx + 2 N nu`` rows; the
    construction holds a few dense matrices of rows × variables (the rows, ``H⁻¹Aᵀ``, the prediction)."""
    nz = N * nu + nx
    rows = 2 * (N + 1) * nx + 2 * N * nu
    est = 8 * 3 * nz * max(rows, nz)
    if est > MAX_QP_BYTES:
        n_max = N
        while n_max > 1 and 8 * 3 * (n_max * nu + nx) * max(2 * (n_max + 1) * nx + 2 * n_max * nu,
                                                           n_max * nu + nx) > MAX_QP_BYTES:
            n_max //= 2
        raise ConfigurationError(
            f"horizon {N} is too long for a condensed QP of {nx} states and {nu} inputs: its dense matrices "
            f"would take ≈ {est / 2**30:.3g} GiB (limit {MAX_QP_BYTES / 2**30:.0f} GiB); use a horizon of at most "
            f"≈ {n_max}, or a longer sample time")


def require_set_type(name: str, v: object, cls: type) -> None:
    """Refuse a set argument (``W``, ``Z``, ``state_constraints``) that is neither None nor a ``cls``."""
    if v is not None and not isinstance(v, cls):
        raise ConfigurationError(f"{name} must be a rampc.sets.{cls.__name__}"
                                 + (" (e.g. HPolytope.box(lo, hi))" if cls is HPolytope else "")
                                 + f"; got {type(v).__name__}")


def _bound_vector(name: str, v: ArrayLike | None, n: int, default: float) -> Array:
    out = np.full(n, default) if v is None else real_array(v, name, copy=True).ravel()
    if out.size != n:
        raise ConfigurationError(f"{name} needs {n} entries; got {out.size}")
    if np.isnan(out).any():
        raise ConfigurationError(f"{name} contains NaN at index {np.flatnonzero(np.isnan(out)).tolist()}; "
                                 "use ±inf for 'no bound'")
    big = np.isfinite(out) & (np.abs(out) > VALUE_LIMIT)
    if big.any():
        raise ConfigurationError(f"{name}[{int(np.flatnonzero(big)[0])}] = {out[big][0]:.6g} is beyond the numeric "
                                 f"domain |value| ≤ {VALUE_LIMIT:.0e}; use ±inf for 'no bound'")
    return out


def _check_weight(name: str, M: Array, definite: bool = False) -> None:
    """A weight of the cost: symmetric (to 1e-12 of its largest entry) and positive semidefinite, or definite.
    An asymmetric one reached the Riccati solver's own error, and an indefinite P or offset weight was
    accepted: the terminal cost then rewarded moving away from the reference along its negative direction."""
    scale = float(np.max(np.abs(M), initial=0.0))
    asym = float(np.max(np.abs(M - M.T), initial=0.0))
    if asym > 1e-12 * scale:
        raise ConfigurationError(f"{name} must be symmetric; |{name} − {name}ᵀ| reaches {asym:.3g} (largest entry "
                                 f"{scale:.3g}); pass ({name} + {name}ᵀ)/2 if that is the weight meant")
    low = float(np.min(np.linalg.eigvalsh(M), initial=np.inf))
    if definite and not low > 0:
        raise ConfigurationError(f"{name} must be positive definite; its smallest eigenvalue is {low:.3g}")
    if not definite and not low >= -1e-12 * scale:
        raise ConfigurationError(f"{name} must be positive semidefinite; its smallest eigenvalue is {low:.3g}")


@guarded_copies
class LinearMPC:
    """Shared machinery of :class:`~rampc.mpc.TubeMPC` and :class:`~rampc.mpc.NominalMPC`.

    Parameters
    ----------
    A, B
        model ``x+ = A x + B u`` (any pair; the paper uses the ℓ1 ideal model ``(A_m, b_m k_g)``).
    Q, R
        stage weights (Q ⪰ 0 with a positive-definite condensed Hessian, R ≻ 0).
    horizon
        N ≥ 1.
    P
        terminal weight: a matrix, or ``"dare"`` (default) for the DARE solution of (A, B, Q, R).
    state_constraints
        X as an :class:`~rampc.sets.HPolytope` (or None).
    constraint_names
        labels of X's rows in messages (default ``"state row i: …"``).
    input_lower, input_upper
        the box U (±inf for no bound; NaN is refused).
    K
        ancillary gain (``u = u_0 + K(x − x_0)``); default the LQR gain ``−K_lqr`` of (A, B, Q, R).
    Z
        the disturbance-invariant set (tube MPC only).
    solver
        ``"daqp"``, the only backend (the QP core is :class:`~rampc.mpc.qp.VerifiedQP`).
    on_failure
        ``"raise"`` (default), ``"hold"`` (the shifted previous successful plan; once it is used
        up, or if there is none, ``"ancillary"``), ``"ancillary"`` (``u = u^r_0 + K(x − r_0)``, no
        optimisation), ``"recover"`` (the recovery QP below; ``"ancillary"`` if that fails too). Every
        fallback is counted (``fallbacks_total``) and marked in the solution.

        **Recovery QP** (``"recover"``): the same problem with the state rows (X ⊖ Z), the stage constraints,
        the terminal set and the half-planes softened by one slack per stage, ``ε_i ≥ 0`` for stage ``i``
        (each normalised row ``â_iᵀz ≤ b̂_i + ε_i``), and the exact penalty ``ρ Σ ε_i + ½ μ Σ ε_i²`` added to
        the cost (ρ = ``recovery_penalty`` × the largest entry of H, μ = that entry); the input box and the
        tube's ``x(k) ∈ x_0 ⊕ Z`` stay hard, so the problem is always feasible. When the original problem is
        feasible and ρ exceeds its multipliers' sum, the recovery plan is its optimum (exactness of the ℓ1
        penalty); otherwise it is the plan with the smallest sum of per-stage violations — the one that
        re-enters the constraints as early as the dynamics allow — and, among those, the lowest cost. Its
        plan is applied like an optimal one (``u = u_0 + K(x − x_0)`` in the tube), reported with
        ``fallback="recover"``, the original failure status and the per-stage ``violation``; it is verified
        (KKT) like every solution.
    stage_constraints
        mixed rows ``F x_i + G u_i ≤ h`` on stages ``0 … N−1`` (:class:`StageConstraints`),
        tightened by the tube in the tube MPC and part of the invariant set for tracking.
    recovery_penalty
        ρ of the recovery QP relative to the largest entry of H (default 1e4).
    screening_capacity
        rows handed to DAQP in its first screened attempt when the previous active set does
        not verify (:class:`~rampc.mpc.qp.VerifiedQP`); ``-1`` (default) picks ``max(24, n_z/2)``, ``None``
        gives DAQP every row at once. It changes the speed, never the answer.
    terminal_set
        tube MPC only. ``"tracking"``: terminal ingredients for tracking (Limon et al. 2008, 2010):
        an artificial steady state ``(x_s, u_s) = (M_x θ, M_u θ)`` as decision variables, the offset cost
        ``½‖x_s − r_N‖²_T``, and the terminal constraint ``(x_N, θ) ∈ Ω`` with Ω the invariant set for tracking
        on the tightened constraints (:func:`~rampc.sets.tracking_invariant_set`, λ =
        ``terminal_lambda``, computed once per design and cached). ``"none"``: the paper's (20)–(21). A
        precomputed :class:`~rampc.sets.tracking.TrackingSet` is accepted too.
    terminal_lambda
        λ ∈ (0, 1) of the invariant set for tracking (default 0.95).
    offset_weight
        T of the offset cost (default: P).

    Notes
    -----
    Numeric domain: measurements, references, bounds and half-plane data must be NaN-free with finite
    magnitudes ≤ ``VALUE_LIMIT`` (1e12) (``±inf`` is allowed for bounds and half-plane offsets);
    anything else is refused with :class:`~rampc.NonFiniteInputError` / :class:`~rampc.ConfigurationError`.
    """

    tube: bool = False

    @one_blas_thread
    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        horizon: int,
        *,
        P: ArrayLike | Literal["dare"] = "dare",
        state_constraints: HPolytope | None = None,
        constraint_names: list[str] | None = None,
        input_lower: ArrayLike | None = None,
        input_upper: ArrayLike | None = None,
        K: ArrayLike | None = None,
        Z: Zonotope | None = None,
        solver: str = "daqp",
        on_failure: FailurePolicy = "raise",
        screening_capacity: int | None = -1,
        terminal_set: Literal["none", "tracking", "auto"] | TrackingSet = "none",
        terminal_lambda: float = 0.95,
        offset_weight: ArrayLike | None = None,
        stage_constraints: StageConstraints | None = None,
        recovery_penalty: float = 1e4,
    ) -> None:
        self._guard = CallGuard()  # shared with its QP cores, and with a composed controller that takes it
        self.A = as_matrix("A", A)
        nx = self.A.shape[0]
        if self.A.shape != (nx, nx):
            raise ConfigurationError(f"A must be square; got {self.A.shape}")
        self.B = as_matrix("B", B, (nx, None))
        nu = self.B.shape[1]
        self.Q = as_matrix("Q", Q, (nx, nx))
        self.R = as_matrix("R", R, (nu, nu))
        horizon = integer(horizon, "horizon", minimum=1)
        _check_size(horizon, nx, nu)
        _check_weight("R", self.R, definite=True)
        _check_weight("Q", self.Q)
        on_failure = option(on_failure, "on_failure", ("raise", "hold", "ancillary", "recover"))  # type: ignore[assignment]
        rho = real_number(recovery_penalty, "recovery_penalty")
        if not 0 < rho <= VALUE_LIMIT:
            raise ConfigurationError(f"recovery_penalty must be a number in (0, {VALUE_LIMIT:.0e}]; got {rho}")
        self.recovery_penalty = rho
        if screening_capacity is not None:
            screening_capacity = integer(screening_capacity, "screening_capacity")
            if screening_capacity != -1 and screening_capacity < 1:
                raise ConfigurationError(f"screening_capacity must be an integer ≥ 1, -1 (auto) or None (every "
                                         f"row); got {screening_capacity}")
        terminal_lambda = real_number(terminal_lambda, "terminal_lambda")
        if not 0 < terminal_lambda < 1:
            raise ConfigurationError(f"terminal_lambda must be in (0, 1); got {terminal_lambda}")
        if not isinstance(terminal_set, TrackingSet):
            terminal_set = option(terminal_set, "terminal_set", ("none", "tracking", "auto"))  # type: ignore[assignment]
        if not isinstance(solver, str) or solver != "daqp":
            raise ConfigurationError(
                f"unknown solver {solver!r}; valid: ['daqp'] (the 'osqp' backend was removed: it was 24–130× slower "
                "than OSQP used directly; benchmarks/bench_mpc.py compares both)"
            )
        self.N = N = int(horizon)
        self.nx, self.nu = nx, nu
        want_dare = isinstance(P, str) and P == "dare"
        if want_dare or K is None:  # one DARE serves the terminal weight and the default ancillary gain
            K_lqr, P_dare = dlqr(self.A, self.B, self.Q, self.R)
        self.P = P_dare if want_dare else as_matrix("P", P, (nx, nx))
        if not want_dare:
            _check_weight("P", self.P)
        self.K = -K_lqr if K is None else as_matrix("K", K, (nu, nx))
        if K is not None:  # the ancillary feedback (tube, fallbacks, terminal set) must stabilise the model
            rho_k = spectral_radius(self.A + self.B @ self.K)
            if not rho_k < 1.0:
                raise DesignConditionError(
                    f"the ancillary gain K does not stabilise the model: the spectral radius of A + B K is "
                    f"{rho_k:.6g} ≥ 1, so the tube cannot hold the error and the 'ancillary' fallback "
                    "u = u_ref + K (x − r) diverges. Use a stabilising K (None: the LQR gain of (A, B, Q, R))")
        self.on_failure: FailurePolicy = on_failure
        self.Z = Z
        if self.tube and Z is None:
            raise ConfigurationError("the tube MPC needs the invariant set Z")
        require_set_type("Z", Z, Zonotope)
        if Z is not None and Z.dim != nx:
            raise ConfigurationError(f"Z must live in R^{nx}; got R^{Z.dim}")

        # ---- constraint sets, tightened for the tube ((21): X ⊖ Z, U ⊖ KZ)
        lo = _bound_vector("input_lower", input_lower, nu, -np.inf)
        hi = _bound_vector("input_upper", input_upper, nu, np.inf)
        if np.any(lo > hi):
            i = int(np.flatnonzero(lo > hi)[0])
            raise ConfigurationError(f"U is empty: input_lower[{i}] = {lo[i]} > input_upper[{i}] = {hi[i]}")
        self.input_lower, self.input_upper = lo, hi
        require_set_type("state_constraints", state_constraints, HPolytope)
        X = state_constraints if state_constraints is not None else HPolytope(np.zeros((0, nx)), np.zeros(0))
        if X.dim != nx:
            raise ConfigurationError(f"state constraints must live in R^{nx}; got R^{X.dim}")
        if np.isnan(X.g).any() or (np.isfinite(X.g) & (np.abs(X.g) > VALUE_LIMIT)).any():
            raise ConfigurationError(
                f"state constraint offsets must be ±inf or finite with |g| ≤ {VALUE_LIMIT:.0e}; got {X.g.tolist()}"
            )
        self.X = X
        names = _constraint_names(constraint_names, X)
        if self.tube:
            assert Z is not None
            KZ = Z.linear_map(self.K)
            h_up = np.atleast_1d(KZ.support(np.eye(nu)))
            h_lo = np.atleast_1d(KZ.support(-np.eye(nu)))
            lo_t, hi_t = lo + h_lo, hi - h_up
            for j in range(nu):
                if lo_t[j] > hi_t[j]:
                    raise EmptyTightenedSetError(
                        f"U ⊖ KZ is empty for input {j}: [{lo[j]:.6g}, {hi[j]:.6g}] shrunk by the support of KZ "
                        f"({h_lo[j]:.6g} below, {h_up[j]:.6g} above). Shrink Γ, or use a gentler ancillary K."
                    )
            self.u_lo_t, self.u_hi_t = lo_t, hi_t
            self.X_t = X.pontryagin_difference(Z, names) if X.F.shape[0] else X
        else:
            self.u_lo_t, self.u_hi_t = lo.copy(), hi.copy()
            self.X_t = X
        # ---- mixed stage rows F x + G u ≤ h, tightened for the tube by h_Z((F + G K)ᵀ)
        sc_in = stage_constraints
        if sc_in is not None and not isinstance(sc_in, StageConstraints):
            raise ConfigurationError(f"stage_constraints must be a StageConstraints; got {type(sc_in).__name__}")
        if sc_in is not None and (sc_in.F.shape[1] != nx or sc_in.G.shape[1] != nu):
            raise ConfigurationError(f"stage_constraints: F must have {nx} columns and G {nu}; got {sc_in.F.shape}, "
                                     f"{sc_in.G.shape}")
        self.stage_constraints = sc_in
        if sc_in is not None and self.tube and sc_in.tighten:
            assert Z is not None
            tight = Z.support(sc_in.F + sc_in.G @ self.K)
            h_t = sc_in.h - np.atleast_1d(tight)
            self.stage_tightening = np.atleast_1d(tight)
        else:
            h_t = sc_in.h.copy() if sc_in is not None else np.zeros(0)
            self.stage_tightening = np.zeros(h_t.size)
        self.stage_h_t = h_t
        # the generators of Z, for the support function of the half-planes' tightening
        self._z_centred = Z is None or not np.any(Z.c)
        self._ZG = np.ascontiguousarray(Z.G) if Z is not None else np.zeros((nx, 0))

        # ---- terminal ingredients for tracking (tube MPC)
        self.terminal: TrackingSet | None = None
        self.terminal_note = "none requested"
        if terminal_set == "auto":  # tracking when X ⊖ Z and U ⊖ KZ are bounded, else nothing to keep feasible
            bounded_u = bool(np.isfinite(self.u_lo_t).all() and np.isfinite(self.u_hi_t).all())
            bounded_x = bounded_u and self.X_t.unbounded_coordinates().size == 0
            terminal_set = "tracking" if (self.tube and bounded_x) else "none"
            self.terminal_note = ("auto: tracking" if terminal_set == "tracking" else
                                  "auto: none (X ⊖ Z or U ⊖ KZ unbounded: no invariant set for tracking)")
        fin_s = np.isfinite(self.stage_h_t)
        mixed = ((sc_in.F[fin_s], sc_in.G[fin_s], self.stage_h_t[fin_s])
                 if sc_in is not None and fin_s.any() else None)
        if isinstance(terminal_set, TrackingSet):
            if not self.tube:
                raise ConfigurationError("terminal_set (a TrackingSet) is implemented for the tube MPC only")
            # a set computed elsewhere (another K, X or U, a file) proves nothing for this design: certified
            # again on this model, gain and tightened constraints, by the LPs that certify a computed one
            margin = certify_tracking_set(self.A, self.B, self.K, self.X_t, self.u_lo_t, self.u_hi_t,
                                          terminal_set, mixed)
            if not margin >= -TRACKING_TOL:
                raise DesignConditionError(
                    f"the given terminal set is not invariant and admissible for this design: its certificate's "
                    f"smallest relative slack is {margin:.3g} (< −{TRACKING_TOL:g}) on this model, K and the "
                    "tightened X ⊖ Z, U ⊖ KZ. Compute it for this design (terminal_set='tracking', or "
                    "rampc.sets.tracking_invariant_set on the tube's A, B, K, X_t, u_lo_t, u_hi_t)")
            self.terminal = terminal_set
            self.terminal_note = "given"
        elif terminal_set == "tracking":
            if not self.tube:
                raise ConfigurationError("terminal_set='tracking' is implemented for the tube MPC only")
            self.terminal = cached_tracking_set(self.A, self.B, self.K, self.X_t, self.u_lo_t, self.u_hi_t,
                                                float(terminal_lambda), mixed)
            if not self.terminal.certified:
                raise DesignConditionError(
                    f"the invariant set for tracking computed for this design failed its certificate (smallest "
                    f"relative slack {self.terminal.certificate_margin:.3g} < −{TRACKING_TOL:g}): its "
                    "recursive feasibility would not hold. Try another terminal_lambda, looser constraints, or "
                    "terminal_set='none' (the paper's (20)–(21), without that guarantee)")
            if self.terminal_note == "none requested":
                self.terminal_note = "tracking"
        elif terminal_set != "none":
            raise ConfigurationError(f"terminal_set must be 'none', 'tracking' or 'auto'; got {terminal_set!r}")
        nth = self.terminal.n_theta if self.terminal is not None else 0
        self.n_theta = nth
        self.T_offset = (self.P if offset_weight is None else as_matrix("offset_weight", offset_weight, (nx, nx)))
        if offset_weight is not None:
            _check_weight("offset_weight", self.T_offset)

        # ---- condensed QP structure (built once)
        Phi, Gam = _stack_prediction(self.A, self.B, N)
        self._Phi, self._Gam = Phi, Gam
        nU = N * nu
        self.nz = nz = nU + (nx if self.tube else 0) + nth
        Mx = np.hstack([Gam, Phi, np.zeros((Phi.shape[0], nth))]) if self.tube else Gam
        Mu = np.hstack([np.eye(nU), np.zeros((nU, nz - nU))])
        Qb = _block_diagonal(self.Q, N + 1)
        Qb[N * nx :, N * nx :] = self.P
        Rb = _block_diagonal(self.R, N)
        self._Mx = Mx
        Mx_stage = Mx.reshape(N + 1, nx, nz)
        self._L1 = Mx.T @ Qb
        self._L2 = Mu.T @ Rb
        H = self._L1 @ Mx + self._L2 @ Mu
        self._th = slice(nz - nth, nz)
        if self.terminal is not None:  # offset cost ½‖M_x θ − r_N‖²_T
            MxT = self.terminal.M_x
            H[self._th, self._th] += MxT.T @ self.T_offset @ MxT
        H = 0.5 * (H + H.T)
        # λ_min(H) > τ = 1e-12·max|H| ⇔ H − τI has a Cholesky factor (relative: the same test for c·Q, c·R; with
        # the floor max(1, ·) it had, Q and R × 1e-12 made a positive-definite H "singular")
        try:
            sla.cholesky(H - 1e-12 * float(np.max(np.abs(H))) * np.eye(nz), lower=False)
        except np.linalg.LinAlgError:
            raise ConfigurationError("the condensed Hessian is singular; use Q ≻ 0 or a positive-definite P") from None
        self._H = H
        self._L1Phi = self._L1 @ Phi
        self._Bpinv: Array = np.asarray(np.linalg.pinv(self.B), dtype=float)
        # the default feed-forward u^r = B⁺(r_{i+1} − A r_i) as a matrix on the stacked window
        Fff = np.zeros((nU, (N + 1) * nx))
        F4 = Fff.reshape(N, nu, N + 1, nx)  # a view: block (i, j) of the stages
        stg = np.arange(N)
        F4[stg, :, stg + 1, :] = self._Bpinv
        F4[stg, :, stg, :] = -self._Bpinv @ self.A
        self._Lff = -(self._L1 + self._L2 @ Fff)
        self._Loff = np.zeros((nz, (N + 1) * nx))  # the offset cost's linear term −M_xᵀ T r_N
        if self.terminal is not None:
            self._Loff[self._th, N * nx :] = -self.terminal.M_x.T @ self.T_offset
            self._Lff += self._Loff
        self._cost_mats = (self.A, self._Bpinv, self.Q, self.R, self.P)

        # ---- constant rows: input bounds (on u_i), state rows per stage, x(k) − x_0 ∈ Z (tube).
        # Stages 1..N for the nominal MPC (x_0 is the measured state), 0..N for the tube MPC.
        # Opposite facets are paired into double-sided rows (half the rows for boxes and symmetric Z);
        # a row with no finite bound is not a constraint and is left out.
        self._stages = np.arange(0 if self.tube else 1, N + 1)
        ns_stage = self._stages.size
        ulo = np.tile(self.u_lo_t, N)
        uhi = np.tile(self.u_hi_t, N)
        ubounded = np.flatnonzero(np.isfinite(ulo) | np.isfinite(uhi))
        rows_u = np.zeros((ubounded.size, nz))
        rows_u[np.arange(ubounded.size), ubounded] = 1.0
        F, g = self.X_t.F, self.X_t.g
        finite = np.isfinite(g)
        Fp, glo, gup = paired_rows(F[finite], g[finite])
        rows_x = np.matmul(Fp, Mx_stage[self._stages]).reshape(-1, nz) if Fp.size else np.zeros((0, nz))
        self._x_up0 = np.tile(gup, ns_stage)
        self._x_lo0 = np.tile(glo, ns_stage)
        self._x_rhs = (
            np.vstack([Fp @ Phi[i * nx : (i + 1) * nx] for i in self._stages]) if Fp.size and not self.tube else None
        )
        self._row_stage_x = np.repeat(self._stages, Fp.shape[0])
        # stage rows on i = 0 … N−1: (F M_x,i + G M_u,i) z ≤ h_t (− F Φ_i x for the nominal MPC)
        if sc_in is not None and np.isfinite(h_t).any():
            fs = np.flatnonzero(np.isfinite(h_t))
            Fs, Gs = sc_in.F[fs], sc_in.G[fs]
            Mu_stage = Mu.reshape(N, nu, nz)
            rows_s = np.vstack([Fs @ Mx_stage[i] + Gs @ Mu_stage[i] for i in range(N)])
            # a stage-0 row without an input term constrains only the measurement in the nominal MPC: dropped
            keep_s = np.linalg.norm(rows_s, axis=1) > 0
            self._s_up0 = np.tile(h_t[fs], N)
            self._s_rhs = (None if self.tube else
                           np.vstack([Fs @ Phi[i * nx : (i + 1) * nx] for i in range(N)]))
            rows_s = rows_s[keep_s]
            self._s_up0 = self._s_up0[keep_s]
            if self._s_rhs is not None:
                self._s_rhs = self._s_rhs[keep_s]
            self._row_stage_s = np.repeat(np.arange(N), fs.size)[keep_s]
            self._row_pos_s = np.tile(np.arange(fs.size), N)[keep_s]
        else:
            rows_s = np.zeros((0, nz))
            self._s_up0, self._s_rhs = np.zeros(0), None
            self._row_stage_s = np.zeros(0, dtype=int)
            self._row_pos_s = np.zeros(0, dtype=int)
        if self.tube:
            assert Z is not None
            FZp, zlo, zup = Z.paired_facets()
            self._FZp, self._zlo, self._zup = FZp, zlo, zup
            rows_z = np.zeros((FZp.shape[0], nz))
            rows_z[:, nU : nU + nx] = -FZp
        else:
            rows_z = np.zeros((0, nz))
        if self.terminal is not None:  # (x_N, θ) ∈ Ω:  G_x x_N + G_θ θ ≤ g
            ts = self.terminal
            rows_t = ts.G_x @ Mx_stage[N]
            rows_t[:, self._th] += ts.G_theta
        else:
            rows_t = np.zeros((0, nz))
        A_static = np.vstack([rows_u, rows_x, rows_s, rows_z, rows_t])
        self._nu_rows, self._nx_rows, self._nz_rows = rows_u.shape[0], rows_x.shape[0], rows_z.shape[0]
        self._ns_rows = rows_s.shape[0]
        self._nt_rows = rows_t.shape[0]
        m = A_static.shape[0] + ns_stage
        self._bl = np.full(m, -np.inf)
        self._bu = np.full(m, np.inf)
        self._bl[: self._nu_rows] = ulo[ubounded]
        self._bu[: self._nu_rows] = uhi[ubounded]
        o = self._nu_rows
        if self._x_rhs is None and self._nx_rows:  # tube: the state rows do not depend on x
            self._bu[o : o + self._nx_rows] = self._x_up0
            self._bl[o : o + self._nx_rows] = self._x_lo0
        if self._s_rhs is None and self._ns_rows:
            self._bu[o + self._nx_rows : o + self._nx_rows + self._ns_rows] = self._s_up0
        if self._nt_rows:
            ot = self._nu_rows + self._nx_rows + self._ns_rows + self._nz_rows
            self._bu[ot : ot + self._nt_rows] = self.terminal.g if self.terminal is not None else np.inf
        if screening_capacity == -1:  # auto (measured in benchmarks/bench_mpc.py)
            screening_capacity = min(m, max(24, nz // 2))
        # the rows' structure for the verification: the input rows pick entries of z, the state and stage rows are
        # rows on the predicted states, the tube's rows −F_Z on x_0, the terminal set's [G_x G_θ] on (x_N, θ) =
        # (M_x,N z, z_θ)
        factored = []
        if rows_z.shape[0]:
            E0 = np.zeros((nx, nz))
            E0[:, nU : nU + nx] = np.eye(nx)
            factored.append((E0, -self._FZp))
        if rows_t.shape[0]:
            assert self.terminal is not None
            Eth = np.zeros((nth, nz))
            Eth[:, self._th] = np.eye(nth)
            factored.append((np.vstack([Mx_stage[N], Eth]), np.hstack([self.terminal.G_x, self.terminal.G_theta])))
        # the state and stage rows through the prediction's recursion (x_0 = z's x_0 for the tube MPC; 0 for the
        # nominal one, whose measurement term is in the bounds)
        coef_x = np.hstack([Fp, np.zeros((Fp.shape[0], nu))]) if Fp.size else np.zeros((0, nx + nu))
        coef = [np.tile(coef_x, (self._stages.size, 1))]
        if rows_s.shape[0]:
            coef.append(np.tile(np.hstack([Fs, Gs]), (N, 1))[keep_s])
        staged = StagedRows(self.A, self.B, N, nU if self.tube else None,
                            np.concatenate([self._row_stage_x, self._row_stage_s]).astype(np.int64),
                            np.vstack(coef))
        self.qp = VerifiedQP(H, A_static, ns_stage, screening_capacity=screening_capacity,
                             static_blocks=(ubounded, None, factored, staged))
        self.qp._guard = self._guard
        self._A_static_raw = A_static
        self._recovery_qp: VerifiedQP | None = None
        self._soft_map: Index = np.zeros(0, dtype=np.intp)
        self._soft_side: Index = np.zeros(0, dtype=np.intp)
        self._soft_stage_dyn: Index = np.zeros(0, dtype=np.intp)
        self._soft_rho = 0.0
        self.solver = solver
        # bounds in the units of the normalised rows (the QP core's), so that a step scales nothing constant
        sc = self.qp.static_scale
        self._bl *= np.concatenate([sc, np.ones(ns_stage)])
        self._bu *= np.concatenate([sc, np.ones(ns_stage)])
        o, nxr, nzr, nsr = self._nu_rows, self._nx_rows, self._nz_rows, self._ns_rows
        if self._x_rhs is not None:
            sx_ = sc[o : o + nxr]
            self._x_up0, self._x_lo0, self._x_rhs = self._x_up0 * sx_, self._x_lo0 * sx_, self._x_rhs * sx_[:, None]
        if self._s_rhs is not None:
            ss_ = sc[o + nxr : o + nxr + nsr]
            self._s_up0, self._s_rhs = self._s_up0 * ss_, self._s_rhs * ss_[:, None]
        if nzr:
            sz_ = sc[o + nxr + nsr : o + nxr + nsr + nzr]
            self._FZp_s, self._zlo_s, self._zup_s = self._FZp * sz_[:, None], self._zlo * sz_, self._zup * sz_
        # half-plane rows a_iᵀ x_i = a_iᵀ Mx_i z
        self._Mx_hp = Mx_stage[int(self._stages[0]) :]  # a view of M_x (the stages are 0 or 1 … N)
        self._s0 = int(self._stages[0])
        self._Phi_hp = Phi.reshape(N + 1, nx, nx)[self._stages]
        self.n_constraints = m
        self._ab_csr = csr_rows(np.hstack([self.A, self.B]))  # the plan's recursion (_plan)
        self._setup_step_maps()
        self._setup_successors(ubounded, Fp.shape[0] if Fp.size else 0)
        self._prev: MPCSolution | None = None
        self._shift = 0
        self._fallbacks = 0
        self._k = 0
        self._mark_read_only()

    def _mark_read_only(self) -> None:
        """The model, weights, gain and bounds fixed at construction, read-only: the QP core and the compiled step
        hold their own packed forms of them, which writing into these would not change (a new design needs a new
        MPC)."""
        for name in _FIXED_ARRAYS:
            v = self.__dict__.get(name)
            if isinstance(v, np.ndarray):
                v.setflags(write=False)

    def _setup_step_maps(self) -> None:
        """The per-step maps folded once and packed for ``rampc._kernel.fill``.

        ``solve`` writes the bounds and the normalised half-plane rows straight into the QP core's buffers
        (:meth:`VerifiedQP.solve_buffered`) and computes ``z_u = −H⁻¹f`` with one product (``G_zu = −H⁻¹L_ff``).
        """
        qp, N, nx, nu = self.qp, self.N, self.nx, self.nu
        nU = N * nu
        self._nU = nU
        self._shape_x, self._shape_R, self._shape_b = (nx,), (N + 1, nx), (N + 1,)  # (solve's check of the usual call)
        Hinv = qp._Hinv
        Gzu = -(Hinv @ self._Lff)  # z_u = −H⁻¹f = G_zu r (default feed-forward)
        Gzx = -(Hinv @ self._L1Phi) if not self.tube else np.zeros((self.nz, nx))  # + G_zx x (nominal MPC)
        # h_Z(a) = Σ_k |aᵀg_k| = Σ_c |a_c| Σ_k |g_ck| when no generator has two non-zeros among a's non-zero columns
        # (the obstacle's normals act on the positions only, each generator of Z on one axis; support_of_tube)
        colsum = np.abs(self._ZG).sum(axis=1)
        ns = self._stages.size
        ZG = self._ZG
        o_x = self._nu_rows
        o_s = o_x + self._nx_rows
        o_z = o_s + self._ns_rows
        parts: list[Array] = []
        offs: list[int] = []
        pos = 0
        gzu_blocks = _blocks(Gzu)  # z_u = G_zu r by its blocks (_kernel._gzu)
        # F_Z x by runs of rows on shared columns (row_runs: each facet of the quadrotor's Z on one axis's states)
        fz_int, fz_val, fz_runs = row_runs(self._FZp_s) if self._nz_rows else (np.zeros(0, dtype=np.int64),
                                                                               np.zeros(0), 0)
        MxH = self._Mx_hp @ Hinv  # H⁻¹M_x,i[j]ᵀ per stage i, state j (H⁻¹ symmetric): the rows' H⁻¹Â_iᵀ
        for v in (np.concatenate([Gzu[np.ix_(r, c)].ravel() for r, c in gzu_blocks]) if gzu_blocks else np.zeros(0),
                  Gzx,
                  self._x_rhs if self._x_rhs is not None else np.zeros(0), self._x_up0, self._x_lo0,
                  self._s_rhs if self._s_rhs is not None else np.zeros(0), self._s_up0,
                  fz_val,
                  self._zup_s if self._nz_rows else np.zeros(0), self._zlo_s if self._nz_rows else np.zeros(0),
                  self._Mx_hp, self._Phi_hp, ZG, (ZG != 0).astype(float), colsum,
                  self.Z.c if self.Z is not None else np.zeros(nx),
                  MxH,
                  self._Mx_hp @ self._Mx_hp.transpose(0, 2, 1),  # M_x,i M_x,iᵀ: the rows' norms
                  # the ancillary feedback, then U's bounds (mpc_step's input u = u_0 + K(x − x_0), clipped to U)
                  np.concatenate([self.K.ravel(), self.input_lower, self.input_upper])):
            flat = np.ascontiguousarray(v, dtype=float).ravel()
            parts.append(flat)
            offs.append(pos)
            pos += flat.size
        gram = self._gram_table(MxH)
        if gram is not None:
            parts.append(gram)
        self._mf = np.concatenate(parts)
        nsep = 2**nx if nx <= 12 else 0  # the support's separability, decided once per column pattern (−1: not yet)
        ib = _k.M_HEADER + nsep  # the blocks of G_zu: headers (rows, columns, their index offsets, values), indices
        idx_off = ib + 5 * len(gzu_blocks)
        o_fz = idx_off + sum(r.size + c.size for r, c in gzu_blocks)  # F_Z's runs after G_zu's indices
        mi = np.full(o_fz + fz_int.size, -1, dtype=np.int64)
        _shift_run_values(fz_int, fz_runs, offs[_k.M_OFZ - _k.M_OGZU])  # where fz_val is in mf
        mi[o_fz:] = fz_int
        mi[_k.M_IFZR], mi[_k.M_NFZR] = o_fz, fz_runs
        o_val = 0
        for q, (r, c) in enumerate(gzu_blocks):
            mi[ib + 5 * q : ib + 5 * q + 5] = (r.size, c.size, idx_off, idx_off + r.size, o_val)
            mi[idx_off : idx_off + r.size] = r
            mi[idx_off + r.size : idx_off + r.size + c.size] = c
            idx_off += r.size + c.size
            o_val += r.size * c.size
        mi[: _k.M_OGZU] = (self.nz, nx, (N + 1) * nx, qp.ms, o_x, self._nx_rows, o_s, self._ns_rows, o_z,
                           self._nz_rows, ns, self._s0, int(self.tube), ZG.shape[1], int(self._z_centred))
        mi[_k.M_OGZU : _k.M_NSEP] = offs[:-3]
        mi[_k.M_OHMXHP], mi[_k.M_OGMHP], mi[_k.M_OK] = offs[-3], offs[-2], offs[-1]
        mi[_k.M_OTHP] = pos if gram is not None else -1
        mi[_k.M_NSEP], mi[_k.M_OSEP] = nsep, _k.M_HEADER
        mi[_k.M_NGB], mi[_k.M_IGB] = len(gzu_blocks), ib
        mi[ib + 4 : ib + 5 * len(gzu_blocks) : 5] += offs[0]  # the blocks' values in mf
        self._mi = mi
        # the half-plane rows as the core's staged dynamic rows (_kernel.build_rows): row i is c_iᵀ x_{s0+i}; its
        # dense form (c_iᵀ M_x,i and H⁻¹ of it) is built only when a solve uses it (built[i] = 0: not yet)
        if ns != qp.md:  # pragma: no cover - one dynamic row per half-plane stage by construction
            raise AssertionError(f"{ns} half-plane stages but {qp.md} dynamic rows")
        self._lz_c = np.zeros((ns, nx))
        self._staged_views()
        self._built = np.ones(ns, dtype=np.int64)  # the core's dynamic rows start as zero rows, built
        self._zu = np.empty(self.nz)
        self._x0_col = self._nU if self.tube else -1  # where the plan's recursion starts: z's x_0, or the measurement
        self._fixed: tuple[Any, ...] = ()
        self._fixed_table: Any = None
        self._fixed_rev = -1
        self._dyn_zero = False
        self._fills_seen = -1

    def _gram_table(self, MxH: Array) -> Array | None:
        """The half-plane rows' Gram table ``T[q, p, r, t] = (M_x,r H⁻¹ M_x,tᵀ)_{qp}`` (per pair of states, a
        matrix over pairs of stages; ``MxH`` = ``M_x,i H⁻¹`` per stage, as packed), flat, to be appended to the
        packed data; None when it would exceed ``_GRAM_TABLE_LIMIT`` entries (the solves then take the rows'
        dense forms). With it an active-set solve forms the Gram entry of two half-plane rows
        ``c_rᵀ T[:, :, r, t] c_t`` from their coefficients (``_kernel._gram_col``) instead of building the rows in
        z and an ``O(n)`` product per entry."""
        ns, nx = self._Mx_hp.shape[0], self.nx
        if (ns * nx) ** 2 > _GRAM_TABLE_LIMIT or ns == 0:
            return None
        G = MxH.reshape(ns * nx, -1) @ self._Mx_hp.reshape(ns * nx, -1).T  # ((r, q), (t, p))
        return np.ascontiguousarray(G.reshape(ns, nx, ns, nx).transpose(1, 3, 0, 2)).ravel()

    def __getstate__(self) -> dict[str, Any]:
        # views of the packed data and the kernel's argument tuple: rebuilt on a copy (pickle, deepcopy), so that
        # they stay views of the copy's arrays (VerifiedQP.__getstate__)
        return {k: v for k, v in self.__dict__.items() if k not in ("_lz_M", "_lz_HM", "_fixed", "_fixed_table")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._mark_read_only()  # (a copy's arrays are its own, and writeable after pickle and deepcopy)
        self._staged_views()
        self._fixed = ()
        self._fixed_table = None
        self._fixed_rev = -1

    def _staged_views(self) -> None:
        """The half-plane rows' ``M_x,i`` and ``H⁻¹M_x,i`` (per stage and state) as views of the packed data."""
        ns, nx, nz = self._lz_c.shape[0], self.nx, self.nz
        o_m, o_h = int(self._mi[_k.M_OMXHP]), int(self._mi[_k.M_OHMXHP])
        self._lz_M = self._mf[o_m : o_m + ns * nx * nz].reshape(ns, nx, nz)
        self._lz_HM = self._mf[o_h : o_h + ns * nx * nz].reshape(ns, nx, nz)

    def _setup_successors(self, ubounded: Index, nfp: int) -> None:
        """Tell the QP core which row of the next step continues each row of this one: the row of the same
        block and position one stage earlier (the plan moves one stage per step), so that an active set that
        travels along the horizon — a half-plane touched at stage i, then i−1 — is found without a solve. Rows
        without a stage (the tube's, the terminal set's) continue as themselves. Only a candidate: it is verified
        like any other (:meth:`VerifiedQP.set_successors`)."""
        nu = self.nu
        blocks: list[tuple[Index, Index]] = [
            (ubounded // nu, ubounded % nu),
            (self._row_stage_x, np.arange(self._nx_rows) % max(nfp, 1)),
            (self._row_stage_s, self._row_pos_s),
            (np.full(self._nz_rows, -1), np.arange(self._nz_rows)),
            (np.full(self._nt_rows, -1), np.arange(self._nt_rows)),
            (self._stages, np.zeros(self._stages.size, dtype=int)),
        ]
        succ = np.full(self.qp.m, -1, dtype=np.intp)
        o = 0
        for stage_, pos_ in blocks:
            stage = np.asarray(stage_, dtype=np.intp)
            pos = np.asarray(pos_, dtype=np.intp)
            k = stage.size
            rows = o + np.arange(k)
            staged = stage >= 0
            succ[rows[~staged]] = rows[~staged]  # no stage: continues as itself
            if staged.any():
                st, ps = stage[staged], pos[staged]
                table = np.full((int(st.max()) + 1, int(ps.max()) + 1), -1, dtype=np.intp)
                table[st, ps] = rows[staged]  # (stage, position) → row (each pair once per block)
                prev = st - 1
                has = prev >= 0
                out = np.full(st.size, -1, dtype=np.intp)
                out[has] = table[prev[has], ps[has]]
                succ[rows[staged]] = out
            o += k
        self.qp.set_successors(succ)

    def _share_guard(self, guard: CallGuard) -> None:
        """Take ``guard`` (a composed controller's) for this MPC and its QP cores: one call at a time on all."""
        self._guard = self.qp._guard = guard
        if self._recovery_qp is not None:
            self._recovery_qp._guard = guard

    @property
    def backend(self) -> VerifiedQP:
        """The QP core (:class:`~rampc.mpc.VerifiedQP`; the attribute ``qp`` is the same object)."""
        return self.qp

    # ------------------------------------------------------------------
    @guarded
    def reset(self) -> None:
        """Forget the previous plan, the warm start and the fallback count: afterwards the object gives
        bit-identical results to a freshly built one."""
        self.qp.reset()
        self._prev = None
        self._shift = 0
        self._fallbacks = 0
        self._k = 0

    def support_of_tube(self, a: Array) -> Array:
        """``h_Z(a_i)`` for rows ``a_i`` (zeros for the nominal MPC).

        For the zonotope ``Z = c ⊕ G[−1, 1]^p``: ``h_Z(a) = aᵀc + Σ_k |aᵀg_k|`` (exact); summed per column of ``a``
        first when no generator has two non-zeros among the columns the rows use (the same terms).
        """
        if not self.tube or self.Z is None:
            return np.zeros(np.atleast_2d(a).shape[0])
        a2 = np.ascontiguousarray(np.atleast_2d(real_array(a, "support_of_tube: a")))
        if a2.ndim != 2 or a2.shape[1] != self.nx or not np.isfinite(a2).all():
            raise ConfigurationError(f"support_of_tube: finite rows of {self.nx} entries expected; got shape "
                                     f"{a2.shape}")
        return _k.tube_support(self._mf, self._mi, a2)

    def feedforward(self, x_ref: Array) -> Array:
        """``u^r_i = B⁺(r_{i+1} − A r_i)`` for a window ``x_ref`` of ``T + 1 ≥ 2`` states: shape ``(T, nu)``."""
        R = real_array(x_ref, "feedforward: x_ref")
        if R.ndim != 2 or R.shape[1] != self.nx or R.shape[0] < 2 or not np.isfinite(R).all():
            raise ConfigurationError(f"feedforward: x_ref must be a finite (T + 1, {self.nx}) window with T ≥ 1; got "
                                     f"shape {R.shape}")
        return (R[1:] - R[:-1] @ self.A.T) @ self._Bpinv.T

    def _check_inputs(
        self, x: ArrayLike, x_ref: ArrayLike, u_ref: ArrayLike | None, halfplanes: tuple[ArrayLike, ArrayLike] | None
    ) -> tuple[Array, Array, Array | None, tuple[Array, Array] | None]:
        # any form of the data but the host's usual call (float64 arrays of the right shapes, checked in solve
        # without this call): converted to the kernel's argument types; nothing here writes to the caller's arrays
        k = self._k
        # float64, C-contiguous, writeable (a strided or read-only array is another type to numba: the kernel
        # would be compiled again for it, tens of seconds, at this step); real numbers only (_inputs.real_array)
        xv = _k.as_kernel_array(x, f"state at step k={k}").reshape(-1)
        R = real_array(x_ref, f"x_ref at step k={k}", copy=True)  # (a copy: the solution's cost reads it later)
        if xv.size != self.nx:
            raise ConfigurationError(f"state must have {self.nx} entries; got {xv.size}")
        if R.shape != (self.N + 1, self.nx):
            raise ConfigurationError(f"x_ref must have shape (N+1, nx) = ({self.N + 1}, {self.nx}); got {R.shape}")
        # the numeric domain of x, the window and the half-planes is checked by the kernel (_fill), first
        if u_ref is None:
            Ur = None  # the feed-forward is linear in the window: folded into the cost's linear term
        else:
            Ur = real_array(u_ref, f"u_ref at step k={k}", copy=True)  # (a copy, as the window: read later)
            if Ur.shape != (self.N, self.nu):
                raise ConfigurationError(f"u_ref must have shape (N, nu) = ({self.N}, {self.nu}); got {Ur.shape}")
            _limited("input reference", Ur, k)
        hp = None
        if halfplanes is not None:
            try:
                a = _k.as_kernel_array(halfplanes[0], f"half-plane normals at step k={k}")
                b = _k.as_kernel_array(halfplanes[1], f"half-plane offsets at step k={k}").reshape(-1)
            except ConfigurationError:
                raise
            except (TypeError, ValueError, IndexError, KeyError) as e:
                raise ConfigurationError(f"halfplanes must be (normals, offsets) arrays at step k={k}: {e}") from None
            if a.shape != (self.N + 1, self.nx) or b.shape != (self.N + 1,):
                raise ConfigurationError(
                    f"halfplanes must be (normals (N+1, nx), offsets (N+1,)) = (({self.N + 1}, {self.nx}), "
                    f"({self.N + 1},)); got {a.shape}, {b.shape}"
                )
            hp = (a, b)
        return xv, R, Ur, hp

    def _linear_term(self, x: Array, R: Array, Ur: Array | None) -> tuple[Array, Array | None]:
        """The step's linear term: the window flat and, with an input reference, ``f`` (``z_u = −H⁻¹f`` written
        here; None: the kernel forms ``z_u`` from the window, and :meth:`_f_of` forms ``f`` when needed). Also
        (re)initialises the core's bound buffers on the first step or after someone else wrote them."""
        qp = self.qp
        if qp.fills != self._fills_seen:  # first step, or the core's buffers were written by someone else
            qp.bl_buffer[:] = self._bl
            qp.bu_buffer[:] = self._bu
            self._zero_dynamic()
            self._fills_seen = qp.fills
        Rf = R.ravel()
        if Ur is None:
            return Rf, None
        f = self._L1 @ (-Rf) - self._L2 @ Ur.ravel()
        if self.terminal is not None:
            f = f + self._Loff @ Rf
        if not self.tube:
            f = f + self._L1Phi @ x
        self._zu[:] = -(qp._Hinv @ f)
        return Rf, f

    def _f_of(self, x: Array, Rf: Array, f: Array | None) -> Callable[[], Array]:
        """``f`` of the step on demand (DAQP, the recovery QP): the one :meth:`_linear_term` gave, or formed from
        the window (the feed-forward is linear in it: ``−L1 r − L2 B⁺(r_{i+1} − A r_i)`` (− ``M_xᵀT r_N`` with the
        offset cost), + ``L1 Φ x`` for the nominal MPC)."""
        if f is not None:
            given = f
            return lambda: given
        if self.tube:
            return lambda: self._Lff @ Rf
        return lambda: self._Lff @ Rf + self._L1Phi @ x

    def _fill(
        self, x: Array, R: Array, Ur: Array | None, hp: tuple[Array, Array] | None
    ) -> tuple[Array, Callable[[], Array], str]:
        """Write this step's bounds and normalised half-plane rows into the QP core's buffers; return
        ``z_u = −H⁻¹f``, ``f`` (lazily) and a non-empty reason when a half-plane is ``b = −inf``. Raises
        :class:`NonFiniteInputError` (before anything is written) for a value outside the numeric domain.
        (:meth:`solve` does the same and the solve in one kernel call, ``_kernel.mpc_step``.)"""
        qp = self.qp
        Rf, f = self._linear_term(x, R, Ur)
        f_of = self._f_of(x, Rf, f)
        zu = self._zu
        if hp is None:
            code = _k.fill(self._mf, self._mi, x, Rf, _NO_HP, _NO_B, False, Ur is not None, zu, qp._bb,
                           self._lz_c, self._built, VALUE_LIMIT)
            if code < 0:
                self._refuse(code, x, R, None)
            if not self._dyn_zero:
                qp.bu_buffer[qp.ms :] = np.inf
                self._zero_dynamic()
            self._build_rows()  # (after the one-call step cleared them: zero rows, not yet built)
            return zu, f_of, ""
        a, b = hp
        bad = _k.fill(self._mf, self._mi, x, Rf, np.ascontiguousarray(a), np.ascontiguousarray(b), True,
                      Ur is not None, zu, qp._bb, self._lz_c, self._built, VALUE_LIMIT)
        if bad < 0:
            self._refuse(bad, x, R, hp)
        self._dyn_zero = False
        self._build_rows()  # the dense rows and their H⁻¹Â_iᵀ in the core's buffers, for solve_buffered
        return zu, f_of, self._minus_inf_reason(bad) if bad else ""

    def _zero_dynamic(self) -> None:
        """The core's dynamic rows as zero rows, built (no half-planes)."""
        self.qp.dynamic_rows[:] = 0.0
        self._lz_c[:] = 0.0
        self._built[:] = 1
        self._dyn_zero = True

    def _build_rows(self) -> None:
        """The half-plane rows not yet in dense form built into the core's buffers (``_kernel.build_rows``): the
        one-call step builds only the rows its solves use; DAQP, the recovery QP and the buffered form read all."""
        qp = self.qp
        _k.build_rows(qp._kf, qp._ki, qp._A, self._lz_c, self._lz_M, self._lz_HM, self._built)

    def _minus_inf_reason(self, code: int) -> str:
        """Why the step is infeasible when the kernel's ``fill`` returned ``code > 0`` (a half-plane b = −inf)."""
        return (f"the half-plane of stage {code - 1 + self._s0} has offset b = −inf, or b/‖a‖ below every double "
                f"(a normal near 0 with b < 0): no point satisfies it")

    def _refuse(self, code: int, x: Array, R: Array, hp: tuple[Array, Array] | None) -> None:
        """Raise the numeric-domain error the kernel's ``fill`` found (code −1 … −4)."""
        k = self._k
        if code == -1:
            _limited("measured state", x, k)
        elif code == -2:
            _limited("reference window", R, k)
        elif code == -3 and hp is not None:
            _limited("half-plane normals", hp[0], k)
        elif code == -4 and hp is not None:
            _limited("half-plane offsets", hp[1], k, allow_inf=True)
        raise AssertionError(f"the kernel refused an input (code {code}) that _limited accepts")  # pragma: no cover

    def _plan(self, z: Array, x: Array, X: Array | None = None) -> tuple[Array, Array, Array]:
        """The plan ``(U, x_0, X)`` of a solution z: the states by the model's recursion from x_0 (z's for the
        tube MPC, the measurement for the nominal one), the same states as ``M_x z (+ Φ x)``; ``X`` when the
        kernel already computed them (``_kernel.mpc_step``)."""
        nU = self._nU
        U = z[:nU].reshape(self.N, self.nu)
        x0 = z[nU : nU + self.nx] if self.tube else x.copy()
        if X is None:
            X = np.empty((self.N + 1, self.nx))
            _k.rollout(*self._ab_csr, np.ascontiguousarray(x0), np.ascontiguousarray(z), self.nu, X)
        return U, x0, X

    def solve(
        self,
        x: ArrayLike,
        x_ref: ArrayLike,
        u_ref: ArrayLike | None = None,
        halfplanes: tuple[ArrayLike, ArrayLike] | None = None,
        *,
        warm_start: bool = True,
    ) -> MPCSolution:
        """One receding-horizon step from the measured state ``x``.

        Parameters
        ----------
        x
            measured state (nx,).
        x_ref
            reference window ``r_0 … r_N``, shape ``(N+1, nx)``.
        u_ref
            input reference ``(N, nu)``; default the feed-forward ``B⁺(r_{i+1} − A r_i)``.
        halfplanes
            per-stage ``(a_i, b_i)`` for ``a_iᵀ x_i ≤ b_i``, shapes ``(N+1, nx)`` and ``(N+1,)``;
            a zero row or ``b_i = +inf`` leaves stage i unconstrained, ``b_i = −inf`` (with a non-zero row)
            makes the problem infeasible; ``(s a_i, s b_i)`` is the same half-plane for every ``s > 0``, down to
            subnormal normals. Tightened by ``h_Z(a_i)`` (tube). Row 0 of the nominal MPC is the
            measured state, not a decision: it is ignored there.
        warm_start
            start from the previous verified active set (default); the answer is the same either way.

        Returns
        -------
        MPCSolution
            ``status`` is ``OPTIMAL`` only for a plan verified against every row of the QP
            (:class:`~rampc.mpc.qp.VerifiedQP`); otherwise the failure policy's input, marked as a fallback.

        Raises
        ------
        NonFiniteInputError
            NaN, or a magnitude beyond the numeric domain, in the state or data (nothing
            changes).
        MPCInfeasibleError, MPCSolveError
            with ``on_failure="raise"``.
        ConcurrentUseError
            another thread is inside a call on this MPC, or on the controller it belongs to (nothing changes;
            one MPC per thread).
        """
        g = self._guard  # one call at a time (rampc._guard): refused, not waited for, while another thread is in
        if not g.acquire(False) and not g.wait_for_copy():
            raise busy(f"{type(self).__name__}.solve")
        try:
            return self._solve(x, x_ref, u_ref, halfplanes, warm_start, None)
        finally:
            g.release()

    def _solve(self, x: ArrayLike, x_ref: ArrayLike, u_ref: ArrayLike | None,
               halfplanes: tuple[ArrayLike, ArrayLike] | None, warm_start: bool,
               _post: tuple[Any, ...] | None) -> MPCSolution:
        """:meth:`solve` without the guard: for a caller that holds it (a composed controller's step, whose
        one-call form passes ``_post``)."""
        t0 = time.perf_counter()
        if warm_start is not True and warm_start is not False:
            warm_start = _flag(warm_start, "warm_start")
        qp = self.qp
        # the host's usual call, checked here without the calls below: float64 arrays of the right shapes (x
        # C-contiguous, all writeable: the kernel's argument types), no input reference, the core's buffers as this
        # MPC's last step left them (what _check_inputs and _linear_term would give; a step after a cold start costs
        # its code's fetching, ≈ 1 µs per function). A dtype is float64's object (`is`), or equal to it (an array
        # that came through pickle has a dtype object of its own)
        fast = (type(x) is np.ndarray and type(x_ref) is np.ndarray and (x.dtype is _F8 or x.dtype == _F8)
                and (x_ref.dtype is _F8 or x_ref.dtype == _F8)
                and u_ref is None and x.shape == self._shape_x and x_ref.shape == self._shape_R
                and x.flags.c_contiguous and x.flags.writeable and x_ref.flags.writeable
                and qp.fills == self._fills_seen)
        if fast and halfplanes is not None:
            fast = type(halfplanes) is tuple and len(halfplanes) == 2
            if fast:
                a, b = halfplanes
                fast = (type(a) is np.ndarray and type(b) is np.ndarray and (a.dtype is _F8 or a.dtype == _F8)
                        and (b.dtype is _F8 or b.dtype == _F8)
                        and a.shape == self._shape_R and b.shape == self._shape_b and a.flags.writeable
                        and b.flags.writeable)
        xv: Array
        R: Array
        hp: tuple[Array, Array] | None
        if fast:  # (the checks above: float64 ndarrays)
            xv, Ur, hp, f = x, None, halfplanes, None  # type: ignore[assignment]
            R = x_ref.copy()  # type: ignore[union-attr]  # (the solution's cost reads it later: the caller may reuse its array)
            Rf = R.ravel()
        else:
            xv, R, Ur, hp = self._check_inputs(x, x_ref, u_ref, halfplanes)
            Rf, f = self._linear_term(xv, R, Ur)
        if hp is None:
            a, b, clear = _NO_HP, _NO_B, not self._dyn_zero
        else:
            a, b, clear = np.ascontiguousarray(hp[0]), np.ascontiguousarray(hp[1]), False
        g_act, g_side = qp._guess if warm_start else (_EMPTY_I, _EMPTY_I)
        X: Array | None = np.empty((self.N + 1, self.nx))
        u: Array | None = np.empty(self.nu)
        if self._fixed_rev != qp._packing:  # the arguments that stay the same objects from step to step
            self._fixed = (self._mf, self._mi, self._zu, self._lz_c, self._built, *qp._step_arrays())
            self._fixed_table = _k.fixed_table(self._fixed)  # (their addresses: valid while _fixed holds them)
            self._fixed_rev = qp._packing
        # the step's data (fill), the verified candidates before DAQP (the previous active set, its successor,
        # dual updates: VerifiedQP.solve_buffered's step 1), the plan's states and the input of a verified one,
        # in one call; the half-plane rows are the core's staged dynamic rows (built in dense form when used)
        if _post is None:
            fcode, code = _k.mpc_step_t(xv, Rf, a, b, hp is not None, f is not None, clear, g_act, g_side, X, u,
                                        qp.primal_tol, qp.dual_tol, VALUE_LIMIT, self._fixed_table)
        else:  # a composed controller's step: its ℓ1 updates and Γ check in the same call (_kernel.control_step);
            # their codes into the caller's list (_post's last)
            tab, out, has_prev, xp, rp, l1_limit, codes = _post
            fcode, code, codes[0], codes[1] = _k.control_step(xv, Rf, a, b, hp is not None, f is not None, clear, g_act,
                                                              g_side, X, u, qp.primal_tol, qp.dual_tol, VALUE_LIMIT,
                                                              self._fixed_table, tab, out, has_prev, xp, rp, l1_limit)
        if fcode < 0:
            self._refuse(fcode, xv, R, hp)  # raises; nothing was written
        self._dyn_zero = hp is None
        k = self._k
        self._k += 1
        if code == _k.NONE:  # DAQP, the recovery QP or the failure policy read every dynamic row
            self._build_rows()
        if fcode > 0:
            qp.reset()
            res = QPResult(SolveStatus.INFEASIBLE, np.full(self.nz, np.nan), np.zeros(0, dtype=np.intp), np.zeros(0),
                           0, 0.0, self._minus_inf_reason(fcode), "", None)
            return self._failure(res, xv, R, Ur, t0, k)  # b = −inf cannot be relaxed: no recovery QP
        if code != _k.NONE:  # a verified candidate: the solution from the kernel's buffers (its plan's states in X)
            kkt: KKTReport | None
            z, kkt = qp._commit_candidate(code)
            z.setflags(write=False)  # (MPCSolution's Notes: a record; _plan's views of it, U and x0, inherit it)
            status, message, iterations, solver_time_s, path = _OPTIMAL, _OPTIMAL_MESSAGES[code], 0, 0.0, _PATHS[code]
        else:
            f_of = self._f_of(xv, Rf, f)
            res = qp._after_candidates(f_of, self._zu, g_act, g_side, dynamic_hinv=hp is not None)
            if not res.status.ok:
                return self._failure(res, xv, R, Ur, t0, k, f_of)
            z, kkt, status, message, iterations, solver_time_s, path = (res.z, res.kkt, res.status, res.message,
                                                                        res.iterations, res.solver_time_s, res.path)
            X = u = None  # (the kernel's X and u are not this solution's: _plan's recursion, u below)
        U, x0, X = self._plan(z, xv, X)
        if u is None:  # (as the kernel's: clipped to U, which a plan verified to within its tolerance may exceed)
            u = self._clip_to_u(U[0] + self.K @ (xv - x0) if self.tube else U[0])
            read_only(z, U, x0)  # (DAQP's: marked after _plan, whose compiled recursion takes z writeable)
        elif not self.tube:
            x0.setflags(write=False)  # (the measurement's copy)
        X.setflags(write=False)
        u.setflags(write=False)
        u0 = U[0]  # (theta below: a view of z, read-only too)
        # the solution owns z (a copy): its plan's inputs, u0, the tube's x0 and theta are views of it
        term = self.terminal
        sol = object.__new__(MPCSolution)  # the frozen dataclass without its per-field __setattr__
        sol.__dict__.update(
            status=status, message=message, u=u, u0=u0, x0=x0, x_plan=X, u_plan=U, iterations=iterations,
            solve_time_s=time.perf_counter() - t0, solver_time_s=solver_time_s, fallback=None,
            fallbacks_total=self._fallbacks, kkt=kkt, path=path, _cost_data=(X, U, R, Ur, self._cost_mats),
            theta=z[self._th] if term is not None else None, violation=None,
            _offset=(term.M_x, self.T_offset) if term is not None else None,
        )
        self._prev = sol
        self._shift = 0
        return sol

    # ------------------------------------------------------------------ recovery
    def _soft_qp(self) -> tuple[VerifiedQP, Index, Index, Index]:
        """The recovery QP (built on first use): z' = (z, ε_0 … ε_N); returns it, the row map of its constant
        rows onto the original rows (index, side: +1 upper, −1 lower, 0 hard copy), and the stage of each."""
        if self._recovery_qp is not None:
            return self._recovery_qp, self._soft_map, self._soft_side, self._soft_stage_dyn
        nz, N = self.nz, self.N
        ne = N + 1
        A0 = self._A_static_raw
        o = self._nu_rows
        stage = np.full(A0.shape[0], -1)
        stage[o : o + self._nx_rows] = self._row_stage_x
        o += self._nx_rows
        stage[o : o + self._ns_rows] = self._row_stage_s
        o += self._ns_rows + self._nz_rows
        stage[o : o + self._nt_rows] = N
        rows, idx, side = [], [], []
        for j in range(A0.shape[0]):
            a = A0[j]
            if stage[j] < 0:
                rows.append(np.concatenate([a, np.zeros(ne)]))
                idx.append(j)
                side.append(0)
                continue
            e = np.zeros(ne)
            e[stage[j]] = -np.linalg.norm(a)
            rows.append(np.concatenate([a, e]))  # a z − ‖a‖ ε ≤ bu
            rows.append(np.concatenate([-a, e]))  # −a z − ‖a‖ ε ≤ −bl
            idx += [j, j]
            side += [1, -1]
        for i in range(ne):  # ε_i ≥ 0
            e = np.zeros(nz + ne)
            e[nz + i] = 1.0
            rows.append(e)
            idx.append(-1)
            side.append(0)
        Hs = np.zeros((nz + ne, nz + ne))
        Hs[:nz, :nz] = self._H
        mu = float(np.max(np.abs(self._H)))
        Hs[nz:, nz:] = mu * np.eye(ne)
        self._soft_rho = self.recovery_penalty * mu
        self._recovery_qp = VerifiedQP(Hs, np.vstack(rows), self.qp.md, screening_capacity=None)
        self._recovery_qp._guard = self._guard
        self._soft_map, self._soft_side = np.asarray(idx), np.asarray(side)
        self._soft_stage_dyn = self._stages.copy()
        return self._recovery_qp, self._soft_map, self._soft_side, self._soft_stage_dyn

    def _recover(self, f: Array) -> QPResult:
        qp, idx, side, st_dyn = self._soft_qp()
        ne = self.N + 1
        ms = self.qp.ms
        sc = self.qp.static_scale
        bl = self.qp.bl_buffer[:ms] / sc  # this step's bounds, as the failed solve saw them
        bu = self.qp.bu_buffer[:ms] / sc
        rows = self.qp.dynamic_rows  # normalised (the recovery core normalises [rows, −ε] again)
        m2 = idx.size
        bl2 = np.full(m2 + qp.md, -np.inf)
        bu2 = np.full(m2 + qp.md, np.inf)
        hard = side == 0
        hj = idx[hard]
        own = hj >= 0
        hard_pos = np.flatnonzero(hard)
        bl2[hard_pos[own]] = bl[hj[own]]
        bu2[hard_pos[own]] = bu[hj[own]]
        bl2[hard_pos[~own]] = 0.0  # ε ≥ 0
        up = np.flatnonzero(side == 1)
        lo = np.flatnonzero(side == -1)
        bu2[up] = bu[idx[up]]
        bu2[lo] = -bl[idx[lo]]
        f2 = np.concatenate([f, np.full(ne, self._soft_rho)])
        dyn = None
        if qp.md:
            nrm = np.linalg.norm(rows, axis=1)
            E = np.zeros((qp.md, ne))
            E[np.arange(qp.md), st_dyn] = -nrm
            dyn = np.hstack([rows, E])
            bu2[m2:] = self.qp.bu_buffer[ms:]
        return qp.solve(f2, bl2, bu2, dyn, warm=False)

    def _stage_violation(self, z_soft: Array) -> Array:
        """The recovery plan's slack per stage, 0 where it is within the verification's primal tolerance (the
        stage is feasible to the accuracy every plan is verified to)."""
        eps = np.maximum(z_soft[self.nz :], 0.0)
        tol = self.qp.primal_tol * (1.0 + float(np.abs(z_soft).max()))
        eps[eps <= tol] = 0.0
        return eps

    def _failure(self, res: QPResult, x: Array, R: Array, Ur: Array | None, t0: float, k: int,
                 f_of: Callable[[], Array] | None = None) -> MPCSolution:
        what = (
            f"{'tube' if self.tube else 'nominal'} MPC solve failed at step k={k}: status {res.status.value} "
            f"({res.message}, {res.iterations} iterations)"
        )
        if self.on_failure == "raise":
            hint = " The state may be outside the feasible set: check constraints, Z and the reference."
            if res.status is SolveStatus.INFEASIBLE:
                raise MPCInfeasibleError(what + "." + hint, res.status)
            if res.feasible:  # DAQP failed where the phase-1 LP found a point
                hint = (" DAQP failed on a feasible problem: its optimum is ill-conditioned, as with constraints "
                        "far larger than the disturbances; choose units in which their extents are within ≈ 1e5 "
                        "of each other (docs/troubleshooting.md, 'Large coordinates, small disturbances').")
            else:
                hint = " Raise the iteration limit or check the problem data."
            raise MPCSolveError(what + "." + hint, res.status)
        self._fallbacks += 1
        nan = np.full(self.nu, np.nan)
        if self.on_failure == "recover" and f_of is not None:
            soft = self._recover(f_of())
            if soft.status.ok:
                U, x0, X = self._plan(soft.z[: self.nz], x)
                u = U[0] + self.K @ (x - x0) if self.tube else U[0].copy()
                return MPCSolution(
                    status=res.status, message=what + "; recovery QP applied", u=self._clip_to_u(u),
                    u0=U[0].copy(), x0=x0.copy(), x_plan=X, u_plan=U, iterations=res.iterations + soft.iterations,
                    solve_time_s=time.perf_counter() - t0, solver_time_s=res.solver_time_s + soft.solver_time_s,
                    fallback="recover", fallbacks_total=self._fallbacks, kkt=soft.kkt, path=soft.path,
                    violation=self._stage_violation(soft.z),
                )
        prev = self._prev
        j = self._shift + 1
        if self.on_failure == "hold" and prev is not None and j < self.N:
            self._shift = j
            U = np.vstack([prev.u_plan[j:], np.repeat(prev.u_plan[-1:], j, axis=0)])
            X = np.vstack([prev.x_plan[j:], np.repeat(prev.x_plan[-1:], j, axis=0)])
            x0 = X[0]
            u = U[0] + self.K @ (x - x0) if self.tube else U[0].copy()
            fb = "hold"
        else:
            # "ancillary", or "hold" with no previous plan left: feedback about the reference, no optimisation
            U = np.full((self.N, self.nu), np.nan)
            X = np.full((self.N + 1, self.nx), np.nan)
            x0 = R[0].copy()
            u0_ref = self.feedforward(R)[0] if Ur is None else Ur[0]
            u = u0_ref + self.K @ (x - R[0])
            fb = "ancillary"
        u = self._clip_to_u(u)
        return MPCSolution(
            status=res.status, message=what, u=u, u0=U[0].copy() if fb == "hold" else nan, x0=x0, x_plan=X,
            u_plan=U, iterations=res.iterations, solve_time_s=time.perf_counter() - t0,
            solver_time_s=res.solver_time_s, fallback=fb, fallbacks_total=self._fallbacks, kkt=res.kkt,
        )

    def _clip_to_u(self, v: Array) -> Array:
        """``v`` clipped to U: every input the MPC applies (the kernel's ``mpc_step`` compares in the same order,
        so a verified candidate's input is the same floats)."""
        lo, hi = self.input_lower, self.input_upper
        v = np.where(lo > v, lo, v)
        return np.where(hi < v, hi, v)

    @property
    @read_guarded
    def fallbacks(self) -> int:
        """The number of fallbacks since construction or :meth:`reset`."""
        return self._fallbacks

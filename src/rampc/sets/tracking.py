"""The invariant set for tracking: terminal ingredient of the tube MPC for tracking (Limon, Alvarado, Alamo,
Camacho 2008; tube version: Alvarado et al. 2007, Limon et al. 2010).

Steady states of ``x+ = A x + B u`` are parametrised as ``(x_s, u_s) = (M_x θ, M_u θ)`` with ``[M_x; M_u]`` a
basis of the null space of ``[A − I, B]``. Under the terminal law ``u = u_s + K(x − x_s)`` the augmented state
``w = (x, θ)`` evolves as ``w+ = Φ w`` with ``Φ = [[A + BK, B(M_u − K M_x)], [0, I]]``. The set is the maximal
positively invariant set of ``w+ = Φ w`` in which ``x ∈ X``, ``u ∈ U``, the mixed rows ``F_s x + G_s u ≤ h_s``
if any (a command envelope; all of them the tube's tightened sets) and the
artificial steady state lies in the λ-contracted sets (``λ < 1``, about their centres), which makes it finitely
determined (Gilbert & Tan 1991): rows ``H Φ^k w ≤ h`` are added for ``k = 0, 1, …`` until every row of a step is
redundant (one LP per row), and the result is certified by LPs: ``max_{w ∈ Ω} G_i Φ w ≤ g_i`` (invariance) and
``max_{w ∈ Ω} H_j w ≤ h_j`` (constraints). Block-diagonal systems (the quadrotor's axes) are computed per
block, and blocks equal bit for bit (its x and y axes) once; the certificate runs on the assembled set, each
LP on the variables of its objective's component of the assembled rows (the maximum over a product of sets is
the one over the factor the objective lives on), LPs equal bit for bit once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike
from scipy.optimize import linprog
from scipy.sparse.csgraph import connected_components

from rampc._blas import one_blas_thread
from rampc._checked import checked
from rampc._inputs import ReadOnlyRecord
from rampc.errors import ConfigurationError, SetComputationError
from rampc.linear.lti import Array, exact_key
from rampc.sets.polytope import HPolytope, lp_offset_scale


@dataclass(frozen=True)
class TrackingSet(ReadOnlyRecord):
    """The invariant set for tracking ``Ω = {(x, θ) : G_x x + G_θ θ ≤ g}`` with ``x_s = M_x θ``, ``u_s = M_u θ``.

    Parameters
    ----------
    G_x, G_theta : ndarray
        The rows on x (m, nx) and on θ (m, nθ).
    g : ndarray, shape (m,)
        The offsets.
    M_x, M_u : ndarray
        The steady-state parametrisation (:func:`steady_state_basis`).
    lam : float
        The contraction λ of the steady-state constraints.
    k_star : int
        The largest k whose rows were needed (per block: the largest).
    certified : bool
        Invariance and constraint satisfaction verified by LPs.
    certificate_margin : float
        The smallest slack of those checks (≥ −tol when certified).
    """

    G_x: Array
    G_theta: Array
    g: Array
    M_x: Array
    M_u: Array
    lam: float
    k_star: int
    certified: bool
    certificate_margin: float

    @property
    def n_theta(self) -> int:
        """The dimension of θ."""
        return self.M_x.shape[1]

    def contains(self, x: ArrayLike, theta: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether ``(x, θ)`` lies in Ω within a relative ``tol``."""
        w = self.G_x @ np.asarray(x, dtype=float) + self.G_theta @ np.asarray(theta, dtype=float)
        return bool(np.all(w <= self.g + tol * (1.0 + np.abs(self.g))))


@checked(shapes={"A": "n n", "B": "n m"})
def steady_state_basis(A: Array, B: Array) -> tuple[Array, Array]:
    """An orthonormal basis ``(M_x, M_u)`` of the steady states ``{(x, u) : x = A x + B u}``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix.
    B : ndarray, shape (n, m)
        Input matrix.

    Returns
    -------
    M_x : ndarray, shape (n, k)
        The state part of the basis.
    M_u : ndarray, shape (m, k)
        The input part.

    Raises
    ------
    SetComputationError
        The model has no steady state other than the origin.
    """
    nx = A.shape[0]
    N = sla.null_space(np.hstack([A - np.eye(nx), B]))
    if N.shape[1] == 0:
        raise SetComputationError("the model has no steady state other than the origin; tracking is impossible")
    return N[:nx], N[nx:]


def _lp_max(c: Array, A: Array, b: Array) -> float:
    """``max cᵀw s.t. A w ≤ b`` (inf if unbounded, nan if infeasible)."""
    res = linprog(-c, A_ub=A, b_ub=b, bounds=[(None, None)] * c.size, method="highs")
    if res.status == 3:
        return np.inf
    if res.status != 0:
        return np.nan
    return float(-res.fun)


def _mpi(Phi: Array, H: Array, h: Array, S: Array, s: Array, max_steps: int, tol: float) -> tuple[Array, Array, int]:
    """Maximal positively invariant set of ``w+ = Φw`` within ``H w ≤ h``, intersected with ``S w ≤ s``."""
    rows, rhs = [S, H], [s, h]
    Hk = H
    cur_A, cur_b = np.vstack(rows), np.concatenate(rhs)
    for k in range(1, max_steps + 1):
        Hk = Hk @ Phi
        added = False
        for i in range(Hk.shape[0]):
            v = _lp_max(Hk[i], cur_A, cur_b)
            if np.isnan(v):
                raise SetComputationError("the invariant set for tracking is empty (an LP was infeasible); "
                                          "loosen the constraints, shrink Z, or raise λ")
            if v <= h[i] + tol * (1.0 + abs(h[i])):
                continue
            cur_A = np.vstack([cur_A, Hk[i]])
            cur_b = np.append(cur_b, h[i])
            added = True
        if not added:
            return cur_A, cur_b, k - 1
    raise SetComputationError(f"the invariant set for tracking was not determined within {max_steps} steps; "
                              "use a smaller λ or a faster ancillary gain K")


def _remove_redundant(A: Array, b: Array, tol: float) -> tuple[Array, Array]:
    keep = np.ones(A.shape[0], dtype=bool)
    for i in range(A.shape[0]):
        keep[i] = False
        v = _lp_max(A[i], A[keep], b[keep])
        if not (v <= b[i] + tol * (1.0 + abs(b[i]))):
            keep[i] = True
    return A[keep], b[keep]


def _blocks(A: Array, B: Array, K: Array, F: Array, FU: Array | None = None) -> list[tuple[Array, Array]]:
    """Independent (state, input) blocks: coupled by A, B, K, a state row of ``F`` or a state–input row of
    ``FU`` (over ``(x, u)``)."""
    nx, nu = B.shape
    n = nx + nu
    P = np.zeros((n, n), dtype=bool)
    P[:nx, :nx] = (A != 0) | (A.T != 0)
    P[:nx, nx:] = (B != 0) | (K.T != 0)
    P[nx:, :nx] = P[:nx, nx:].T
    for row in F:
        idx = np.flatnonzero(row != 0)
        P[np.ix_(idx, idx)] = True
    for row in FU if FU is not None else ():
        idx = np.flatnonzero(row != 0)
        P[np.ix_(idx, idx)] = True
    k, lab = connected_components(P, directed=False)
    out = []
    for c in range(k):
        members = np.flatnonzero(lab == c)
        xs, us = members[members < nx], members[members >= nx] - nx
        if xs.size:
            out.append((xs, us))
    return out


@one_blas_thread
@checked(allow_inf=("u_lower", "u_upper"), shapes={"A": "n n", "B": "n m", "K": "m n", "u_lower": "m", "u_upper": "m"})
def tracking_invariant_set(
    A: ArrayLike,
    B: ArrayLike,
    K: ArrayLike,
    X: HPolytope,
    u_lower: ArrayLike,
    u_upper: ArrayLike,
    lam: float = 0.99,
    max_steps: int = 400,
    tol: float = 1e-9,
    mixed: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
) -> TrackingSet:
    """The invariant set for tracking of ``x+ = Ax + Bu`` under ``u = u_s + K(x − x_s)``, steady states λ-contracted.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    K : array_like, shape (m, n)
        The terminal gain (``A + BK`` Schur).
    X : HPolytope
        The state constraints (pass the tube's tightened X ⊖ Z); bounded.
    u_lower, u_upper : array_like, shape (m,)
        The input box (the tube's U ⊖ KZ); finite.
    lam : float, default 0.99
        The contraction of the steady-state constraints, in (0, 1).
    max_steps : int, default 400
        The largest k of the rows ``H Φ^k w ≤ h`` tried.
    tol : float, default 1e-9
        Redundancy and certificate tolerance.
    mixed : tuple (F_s, G_s, h_s) or None
        State–input rows ``F_s x + G_s u ≤ h_s`` (finite ``h_s``), with ``u = K x + (M_u − K M_x) θ`` inside the set
        and ``(F_s M_x + G_s M_u) θ`` λ-contracted for the steady state.

    Returns
    -------
    TrackingSet
        The set with its certificate.

    Raises
    ------
    ConfigurationError
        Bad shapes, ``A + BK`` not Schur, λ outside (0, 1), unbounded constraint sets.
    SetComputationError
        Empty, or not determined within ``max_steps``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    K = np.asarray(K, dtype=float)
    nx, nu = B.shape
    if A.shape != (nx, nx) or K.shape != (nu, nx) or X.dim != nx:
        raise ConfigurationError(f"shapes: A {A.shape}, B {B.shape}, K {K.shape}, X in R^{X.dim}")
    if not 0 < lam < 1:
        raise ConfigurationError(f"λ must be in (0, 1); got {lam}")
    if not 0 < tol < 1:
        raise ConfigurationError(f"tracking_invariant_set: tol must be in (0, 1); got {tol}")
    if max_steps < 1:
        raise ConfigurationError(f"tracking_invariant_set: max_steps must be ≥ 1; got {max_steps}")
    if max(abs(np.linalg.eigvals(A + B @ K))) >= 1:
        raise ConfigurationError("A + BK is not Schur: no invariant set for tracking under this K")
    lo = np.asarray(u_lower, dtype=float).ravel()
    hi = np.asarray(u_upper, dtype=float).ravel()
    fin = np.isfinite(X.g)
    F, g = X.F[fin], X.g[fin]
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise ConfigurationError("the invariant set for tracking needs a bounded input set U (finite bounds)")
    loose = X.unbounded_coordinates()
    if loose.size:
        raise ConfigurationError(f"the invariant set for tracking needs a bounded state set X (x[{int(loose[0])}] is "
                                 "unbounded); add bounds or use terminal_set='none'")
    Fs, Gs, hs = _mixed_rows(mixed, nx, nu)
    sigma, g, lo, hi, hs = _order_one(g, lo, hi, hs)  # (the set's offsets are scaled back at the end)
    FU = np.hstack([Fs, Gs])
    parts = []
    done: dict[tuple[bytes, ...], tuple] = {}  # blocks with the same data (a vehicle's x and y axes): once
    for xs, us in _blocks(A, B, K, F, FU):
        rows = np.flatnonzero(np.all(F[:, np.setdiff1d(np.arange(nx), xs)] == 0, axis=1) & np.any(F[:, xs] != 0,
                                                                                                    axis=1))
        Ab, Bb, Kb = A[np.ix_(xs, xs)], B[np.ix_(xs, us)], K[np.ix_(us, xs)]
        Fb, gb = F[np.ix_(rows, xs)], g[rows]
        inside = np.concatenate([xs, nx + us])
        mrows = np.flatnonzero(np.all(np.delete(FU, inside, axis=1) == 0, axis=1) & np.any(FU != 0, axis=1))
        mb = (Fs[np.ix_(mrows, xs)], Gs[np.ix_(mrows, us)], hs[mrows])
        data = (Ab, Bb, Kb, Fb, gb, lo[us], hi[us], *mb)
        key = exact_key(*data)
        if key not in done:
            done[key] = _block_set(Ab, Bb, Kb, Fb, gb, lo[us], hi[us], lam, max_steps, tol, mb)
        parts.append((xs, us, *done[key]))
    # assemble: θ ordered block by block
    n_theta = sum(p[2].shape[1] for p in parts)
    Mx = np.zeros((nx, n_theta))
    Mu = np.zeros((nu, n_theta))
    Gx_rows, Gt_rows, g_rows = [], [], []
    o = 0
    k_star = 0
    for xs, us, mx, mu, G, gg, ks in parts:
        nt = mx.shape[1]
        Mx[np.ix_(xs, np.arange(o, o + nt))] = mx
        if us.size:
            Mu[np.ix_(us, np.arange(o, o + nt))] = mu
        gx = np.zeros((G.shape[0], nx))
        gx[:, xs] = G[:, : xs.size]
        gt = np.zeros((G.shape[0], n_theta))
        gt[:, o : o + nt] = G[:, xs.size :]
        Gx_rows.append(gx)
        Gt_rows.append(gt)
        g_rows.append(gg)
        o += nt
        k_star = max(k_star, ks)
    Gx, Gt, gv = np.vstack(Gx_rows), np.vstack(Gt_rows), np.concatenate(g_rows)
    margin = _certify(A, B, K, Mx, Mu, Gx, Gt, gv, F, g, lo, hi, (Fs, Gs, hs))
    return TrackingSet(Gx, Gt, gv * sigma, Mx, Mu, float(lam), k_star, margin >= -CERTIFICATE_TOL, margin)


def _order_one(g: Array, lo: Array, hi: Array, hs: Array) -> tuple[float, Array, Array, Array, Array]:
    """The LPs' offsets on data of order 1: σ (:func:`~rampc.sets.polytope.lp_offset_scale`) and the state, input
    and mixed rows' offsets divided by it. HiGHS's tolerances and the redundancy test's are absolute, so a design
    in small units lost rows (in units of 1e-8: 6 rows instead of 68) and was "certified" with 7 % violations;
    x, u and θ scale alike by a power of two (exact)."""
    sigma = lp_offset_scale(g, lo, hi, hs)
    return sigma, g / sigma, lo / sigma, hi / sigma, hs / sigma


def _mixed_rows(mixed: tuple[ArrayLike, ArrayLike, ArrayLike] | None, nx: int, nu: int) -> tuple[Array, Array, Array]:
    if mixed is None:
        return np.zeros((0, nx)), np.zeros((0, nu)), np.zeros(0)
    Fs = np.atleast_2d(np.asarray(mixed[0], dtype=float))
    Gs = np.atleast_2d(np.asarray(mixed[1], dtype=float))
    hs = np.asarray(mixed[2], dtype=float).ravel()
    m = hs.size
    if Fs.shape != (m, nx) or Gs.shape != (m, nu):
        raise ConfigurationError(f"mixed rows must be F ({m}, {nx}), G ({m}, {nu}), h ({m},); got {Fs.shape}, "
                                 f"{Gs.shape}, {hs.shape}")
    if not np.isfinite(hs).all():
        raise ConfigurationError("mixed rows need finite offsets h_s")
    return Fs, Gs, hs


def _constraint_rows(Kb: Array, Mx: Array, Mu: Array, F: Array, g: Array, lo: Array, hi: Array,
                     nx: int, mixed: tuple[Array, Array, Array] | None = None) -> tuple[Array, Array]:
    """Rows on w = (x, θ): x ∈ X, u = K x + (M_u − K M_x) θ ∈ [lo, hi] (finite sides), F_s x + G_s u ≤ h_s."""
    nt = Mx.shape[1]
    rows, rhs = [np.hstack([F, np.zeros((F.shape[0], nt))])], [g]
    Cu = np.hstack([Kb, Mu - Kb @ Mx])
    if mixed is not None and mixed[2].size:
        rows.append(mixed[0] @ np.hstack([np.eye(nx), np.zeros((nx, nt))]) + mixed[1] @ Cu)
        rhs.append(mixed[2])
    for j in range(Cu.shape[0]):
        if np.isfinite(hi[j]):
            rows.append(Cu[j : j + 1])
            rhs.append(hi[j : j + 1])
        if np.isfinite(lo[j]):
            rows.append(-Cu[j : j + 1])
            rhs.append(-lo[j : j + 1])
    return np.vstack(rows), np.concatenate(rhs)


def _block_set(Ab, Bb, Kb, Fb, gb, lo, hi, lam, max_steps, tol, mixed=None):
    nx = Ab.shape[0]
    Mx, Mu = steady_state_basis(Ab, Bb)
    nt = Mx.shape[1]
    Phi = np.block([[Ab + Bb @ Kb, Bb @ (Mu - Kb @ Mx)], [np.zeros((nt, nx)), np.eye(nt)]])
    H, h = _constraint_rows(Kb, Mx, Mu, Fb, gb, lo, hi, nx, mixed)
    # steady state in the λ-contracted sets, about their centres: F x_s ≤ F c + λ(g − F c)
    c = HPolytope(Fb, gb).interior_point() if Fb.shape[0] else np.zeros(nx)
    S_rows, s_rhs = [], []
    if Fb.shape[0]:
        S_rows.append(np.hstack([np.zeros((Fb.shape[0], nx)), Fb @ Mx]))
        s_rhs.append(Fb @ c + lam * (gb - Fb @ c))
    uc = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    for j in range(Mu.shape[0]):
        if np.isfinite(hi[j]):
            S_rows.append(np.hstack([np.zeros((1, nx)), Mu[j : j + 1]]))
            s_rhs.append(np.array([uc[j] + lam * (hi[j] - uc[j])]))
        if np.isfinite(lo[j]):
            S_rows.append(np.hstack([np.zeros((1, nx)), -Mu[j : j + 1]]))
            s_rhs.append(np.array([-(uc[j] + lam * (lo[j] - uc[j]))]))
    if mixed is not None and mixed[2].size:  # about the same centre (c, u_c)
        Fs, Gs, hs = mixed
        cm = Fs @ c + Gs @ uc
        S_rows.append(np.hstack([np.zeros((hs.size, nx)), Fs @ Mx + Gs @ Mu]))
        s_rhs.append(cm + lam * (hs - cm))
    S = np.vstack(S_rows) if S_rows else np.zeros((0, nx + nt))
    s = np.concatenate(s_rhs) if s_rhs else np.zeros(0)
    G, gg, ks = _mpi(Phi, H, h, S, s, max_steps, tol)
    G, gg = _remove_redundant(G, gg, tol)
    return Mx, Mu, G, gg, ks


def _certify(A, B, K, Mx, Mu, Gx, Gt, g, F, gX, lo, hi, mixed=None) -> float:
    """min over the checks of (bound − LP max): invariance of each row under Φ, and every constraint row, on the
    assembled set (the whole system's Φ and constraint rows; NaN, an LP that failed, counts as −inf).

    Each LP ``max cᵀw s.t. G w ≤ g`` is solved on the variables of c's connected component of the rows' coupling
    (the non-zeros of G, GΦ and the constraint rows, found on the assembled data): the set is the product of its
    components' sets, so the maximum over it is the maximum over c's component (the other components' rows are
    feasible: each one's own LPs would fail otherwise). LPs equal bit for bit (identical components) are solved
    once."""
    nx, nt = A.shape[0], Mx.shape[1]
    G = np.hstack([Gx, Gt])
    Phi = np.block([[A + B @ K, B @ (Mu - K @ Mx)], [np.zeros((nt, nx)), np.eye(nt)]])
    H, h = _constraint_rows(K, Mx, Mu, F, gX, lo, hi, nx, mixed)
    checks = [*zip(G @ Phi, g, strict=True), *zip(H, h, strict=True)]
    nw = G.shape[1]
    link = np.zeros((nw, nw), dtype=bool)
    for M in (G, G @ Phi, H):
        nz = (M != 0).astype(np.int64)
        link |= (nz.T @ nz) > 0
    n_comp, comp = connected_components(link, directed=False)
    g_comp = [np.flatnonzero(np.any(G[:, comp != k] != 0, axis=1) == 0) for k in range(n_comp)]
    solved: dict[tuple[bytes, ...], float] = {}
    with_lp: set[int] = set()  # the components whose rows an LP has seen
    margin = np.inf
    for row, b in checks:
        sup = np.flatnonzero(row != 0)
        if sup.size == 0:
            v = 0.0
        else:
            k = int(comp[sup[0]])
            cols, r = np.flatnonzero(comp == k), g_comp[k]
            Gc, gc, c = G[np.ix_(r, cols)], g[r], row[cols]
            key = exact_key(Gc, gc, c)
            if key not in solved:
                solved[key] = _lp_max(c, Gc, gc)
            v = solved[key]
            with_lp.add(k)
        m = (b - v) / (1.0 + abs(b))
        margin = min(margin, m) if not np.isnan(m) else -np.inf
    for k in set(range(n_comp)) - with_lp:  # a component none of whose checks needed an LP: its rows' feasibility
        r, cols = g_comp[k], np.flatnonzero(comp == k)
        if r.size and np.isnan(_lp_max(np.zeros(cols.size), G[np.ix_(r, cols)], g[r])):
            margin = -np.inf
    return float(margin)


_CACHE: dict[tuple, TrackingSet] = {}


#: the relative slack below which a tracking set's certificate fails (:func:`_certify`'s margins are relative)
CERTIFICATE_TOL = 1e-7


@checked(allow_inf=("u_lower", "u_upper"), shapes={"A": "n n", "B": "n m", "K": "m n", "u_lower": "m", "u_upper": "m"})
def certify_tracking_set(A: ArrayLike, B: ArrayLike, K: ArrayLike, X: HPolytope, u_lower: ArrayLike,
                         u_upper: ArrayLike, S: TrackingSet,
                         mixed: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None) -> float:
    """The certificate of a given invariant set for tracking ``S`` for this model, gain and constraints: the
    smallest relative slack of its invariance under ``u = K x + (M_u − K M_x) θ`` and of every constraint row on
    it, by LPs (the checks :func:`tracking_invariant_set` runs on the set it computes).

    Parameters
    ----------
    A, B, K : array_like
        The model and the gain of the set's control law.
    X : HPolytope
        The (tightened) state constraints.
    u_lower, u_upper : array_like
        The (tightened) input box.
    S : TrackingSet
        The set.
    mixed : tuple (F_s, G_s, h_s) or None
        State–input rows, as in :func:`tracking_invariant_set`.

    Returns
    -------
    float
        The margin: ``≥ −CERTIFICATE_TOL`` ⇔ S is invariant and admissible for these data (NaN, an LP that
        failed, gives −inf).
    """
    A, B, K = (np.asarray(v, dtype=float) for v in (A, B, K))
    nx, nu = A.shape[0], B.shape[1]
    if not isinstance(S, TrackingSet):
        raise ConfigurationError(f"certify_tracking_set: S must be a TrackingSet; got {type(S).__name__}")
    if S.G_x.shape[1] != nx or S.M_x.shape[0] != nx or S.M_u.shape[0] != nu or X.dim != nx:
        raise ConfigurationError(f"certify_tracking_set: the set is for {S.G_x.shape[1]} states and "
                                 f"{S.M_u.shape[0]} inputs, the model has {nx} and {nu} (X in R^{X.dim})")
    lo = np.asarray(u_lower, dtype=float).ravel()
    hi = np.asarray(u_upper, dtype=float).ravel()
    fin = np.isfinite(X.g)
    Fs, Gs, hs = _mixed_rows(mixed, nx, nu)
    sigma, g, lo, hi, hs = _order_one(X.g[fin], lo, hi, hs)  # as in tracking_invariant_set
    return _certify(A, B, K, S.M_x, S.M_u, S.G_x, S.G_theta, S.g / sigma, X.F[fin], g, lo, hi, (Fs, Gs, hs))


def cached_tracking_set(A: Array, B: Array, K: Array, X: HPolytope, u_lower: Array, u_upper: Array,
                        lam: float, mixed: tuple[Array, Array, Array] | None = None) -> TrackingSet:
    """:func:`tracking_invariant_set`, computed once per design in this process (keyed by the exact data)."""
    key = (*exact_key(A, B, K, X.F, X.g, u_lower, u_upper, *(mixed or ())), float(lam))
    if key not in _CACHE:
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = tracking_invariant_set(A, B, K, X, u_lower, u_upper, lam=lam, mixed=mixed)
    return _CACHE[key]

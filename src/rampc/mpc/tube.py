"""Tube-based robust MPC (Mayne, Seron, Raković 2005), Section III-B of the paper."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rampc._blas import one_blas_thread
from rampc.errors import ConfigurationError, DesignConditionError, SetComputationError
from rampc.linear.lti import Array, as_matrix, dlqr, exact_key
from rampc.mpc.core import LinearMPC, _bound_vector, _check_weight, require_set_type
from rampc.mpc.qp import PRIMAL_TOL
from rampc.sets.mrpi import MRPIResult, certify, invariance_tolerance, mrpi_outer, support_by_pattern
from rampc.sets.polytope import HPolytope
from rampc.sets.zonotope import Zonotope

TUBE_MARGIN_MAX = 0.1
TUBE_MARGIN_FLOOR = 1e-6
"""The smallest κ of ``tube_margin="auto"`` (the value used before κ was derived from the design)."""
TUBE_MARGIN_SAFETY = 4.0
"""``tube_margin="auto"`` uses this multiple of the κ the floating-point argument requires."""


def check_tube_margin(value: Any, where: str = "tube_margin") -> float | str:
    """``value`` as the tube margin κ: ``"auto"``, or a real number in [0, 0.1] (any int or float type, numpy's
    too, not a bool); else a :class:`~rampc.errors.ConfigurationError` naming ``where``."""
    if isinstance(value, str) and value == "auto":
        return "auto"
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    v = float(value) if ok else math.nan
    if not (0.0 <= v <= TUBE_MARGIN_MAX):
        raise ConfigurationError(f"{where} must be \"auto\" or a number in [0, {TUBE_MARGIN_MAX}] (the relative "
                                 "enlargement of the tube Z; \"auto\", the default, derives it from the design, 0 "
                                 f"uses Z as computed); got {value!r}")
    return v


@dataclass(frozen=True)
class TubeMarginBasis:
    """How a :class:`TubeMPC`'s κ was chosen (``TubeMPC.tube_margin_basis``).

    Parameters
    ----------
    kappa : float
        The κ in use.
    source : str
        ``"given"`` (a number was passed), ``"derived"`` (``"auto"``: ``max(floor, safety · required)``),
        ``"floor"`` (``"auto"`` where the argument does not apply: X or U unbounded, or W flat in a direction
        that matters; κ = 1e-6, the floor) or ``"none"`` (``"auto"`` with a Z given without W: κ = 0).
    plan_bound : float
        ẑ, a bound on ``‖z‖∞`` of every plan (inputs in U, ``x_0`` in X, the artificial steady state's θ by
        ``‖(x_s, u_s)‖₂``); inf when X or U is unbounded; NaN when not computed.
    tolerance : float
        ``τ = ε_p (1 + ẑ)``, the largest row violation a verified plan may have.
    required : float
        The smallest κ for which the argument below holds (NaN when not derived).
    reason : str
        One line for reports.
    """

    kappa: float
    source: str
    plan_bound: float
    tolerance: float
    required: float
    reason: str


def _box_bound(X: HPolytope | None, n: int) -> Array:
    """``max(|lo_i|, |hi_i|)`` per coordinate of the H-polytope X (inf where unbounded): read off the rows on one
    coordinate, LPs (X's support on ±e_i) only for coordinates that other rows may bound."""
    if X is None or X.dim != n:
        return np.full(n, np.inf)
    fin = np.isfinite(X.g)
    F, g = X.F[fin], X.g[fin]
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    single = np.count_nonzero(F, axis=1) == 1
    for Fi, gi in zip(F[single], g[single], strict=True):
        j = int(np.flatnonzero(Fi)[0])
        if Fi[j] > 0:
            hi[j] = min(hi[j], gi / Fi[j])
        else:
            lo[j] = max(lo[j], gi / Fi[j])
    open_ = ~(np.isfinite(lo) & np.isfinite(hi))
    if open_.any() and not single.all():
        try:
            E = np.eye(n)[open_]
            h = np.atleast_1d(X.support(np.vstack([E, -E])))
        except SetComputationError:
            return np.full(n, np.inf)
        hi[open_] = np.minimum(hi[open_], h[: E.shape[0]])
        lo[open_] = np.maximum(lo[open_], -h[E.shape[0] :])
    return np.maximum(np.abs(lo), np.abs(hi))


def derive_tube_margin(A: ArrayLike, B: ArrayLike, K: ArrayLike, W: Zonotope, Z: Zonotope, state_constraints: Any,
                       input_lower: ArrayLike | None, input_upper: ArrayLike | None,
                       primal_tol: float = PRIMAL_TOL) -> TubeMarginBasis:
    """The κ of ``tube_margin="auto"``: the tube ``(1 + κ) Z`` absorbs the verification's tolerance.

    A verified plan satisfies every (normalised) row to within ``τ = ε_p (1 + ‖z‖∞) ≤ ε_p (1 + ẑ)``. So
    ``e = x − x_0`` may lie outside ``(1 + κ) Z`` by τ across a facet, which puts it in ``(1 + κ)(1 + s) Z``
    about Z's centre, ``s = τ / r`` with r the inradius of Z about its centre; and the plan's first nominal
    state ``x_1`` may cross a facet ``f`` of ``X ⊖ (1 + κ) Z`` by ``τ ‖fᵀ[A B]‖`` (the row of stage 1 on
    ``(x_0, u_0)``). For every unit direction ``d`` among Z's facet normals and X's, the next error
    ``A_K e + w`` has the margin ``(1 + κ) m_d + κ h_W(d)`` (``m_d = h_Z(d) − h_{A_K Z}(d) − h_W(d)``, Z's own
    margin) and loses ``τ ρ_d + (1 + κ) s h_{A_K Z̄}(d)`` (ρ_d = ``‖dᵀ[A B]‖`` on X's normals; 1 on Z's, where
    only the carry is lost: τ is kept to spare). κ with ``κ (h_W(d) + m_d − c_d) ≥ τ ρ_d + c_d − m_d``,
    ``c_d = s h_{A_K Z̄}(d)``, on all of them keeps the true state in X and the next error in ``(1 + κ) Z``
    exactly (up to the rounding of the plant's own update) whenever W holds. The applied input
    ``u = u_0 + K e``, which may leave U by ``δ_j = τ + s h_{KZ̄}(e_j)``, is clipped to U; the clip's change
    enters the loss as ``|dᵀB| δ``. The result is ``max(floor, safety · required)``. Stage constraints (mixed
    state-input rows) have no such margin: they hold to within the tolerance.

    Parameters
    ----------
    A, B : array_like
        The model ``x+ = A x + B u``.
    K : array_like
        The ancillary gain (``A_K = A + B K``).
    W : Zonotope
        The disturbance set.
    Z : Zonotope
        The disturbance-invariant set for ``A_K`` and W, before the enlargement.
    state_constraints : HPolytope or None
        X (None: unbounded, the floor).
    input_lower, input_upper : array_like or None
        U's bounds (None: unbounded, the floor).
    primal_tol : float, default 1e-10
        ε_p of the plans' verification.

    Returns
    -------
    TubeMarginBasis
        κ and how it was found.

    Raises
    ------
    ConfigurationError
        The derived κ exceeds 0.1 (the message names ẑ, τ and W's smallest half-width), or a bound is NaN or
        beyond the numeric domain.
    """
    A2, B2, K2 = (np.asarray(M, dtype=float) for M in (A, B, K))
    nu = B2.shape[1]
    ulo = _bound_vector("input_lower", input_lower, nu, -np.inf)  # (the checks and messages of LinearMPC)
    uhi = _bound_vector("input_upper", input_upper, nu, np.inf)
    X = state_constraints if isinstance(state_constraints, HPolytope) else None
    xf, xg = (X.F, X.g) if X is not None else (np.zeros((0, B2.shape[0])), np.zeros(0))
    key = exact_key(A2, B2, K2, W.c, W.G, Z.c, Z.G, ulo, uhi, [primal_tol], xf, xg, [X is None])
    hit = _MARGIN_CACHE.get(key)  # (a design built again, e.g. by a sweep: ≈ 0.6 ms saved)
    if hit is None:
        hit = _derive(A2, B2, K2, W, Z, X, ulo, uhi, primal_tol)
        if len(_MARGIN_CACHE) > 64:
            _MARGIN_CACHE.clear()
        _MARGIN_CACHE[key] = hit
    return hit


_MARGIN_CACHE: dict[tuple[bytes, ...], TubeMarginBasis] = {}


def _derive(A2: Array, B2: Array, K2: Array, W: Zonotope, Z: Zonotope, state_constraints: HPolytope | None,
            ulo: Array, uhi: Array, primal_tol: float) -> TubeMarginBasis:
    """:func:`derive_tube_margin` on checked arrays (not cached)."""
    nx = B2.shape[0]
    xhat = _box_bound(state_constraints, nx)
    uhat = np.maximum(np.abs(ulo), np.abs(uhi))
    zhat = math.sqrt(float(np.sum(xhat**2) + np.sum(uhat**2)))  # (≥ every |x̂_i|, |û_j|: bounds θ's entries too)

    def floor(why: str, tau: float = math.nan) -> TubeMarginBasis:
        return TubeMarginBasis(TUBE_MARGIN_FLOOR, "floor", zhat, tau, math.nan,
                               f"κ = {TUBE_MARGIN_FLOOR:g} (the floor): {why}")

    if not math.isfinite(zhat):
        return floor("X or U is unbounded, so no plan bound ẑ")
    tau = primal_tol * (1.0 + zhat)
    FZ, lo, up = Z.paired_facets()
    nrm = np.linalg.norm(FZ, axis=1)
    DZ = FZ / nrm[:, None]
    r = float(np.min((up - lo) / (2.0 * nrm), initial=math.inf))  # h_{Z̄}(±f̂) = (up − lo) / 2‖f‖
    if not r > 0:
        return floor("Z has an empty interior", tau)
    assert state_constraints is not None  # (xhat finite)
    fin = np.isfinite(state_constraints.g)
    FX = state_constraints.F[fin]
    DX = FX / np.linalg.norm(FX, axis=1)[:, None]
    nzf = DZ.shape[0]
    D = np.vstack([DZ, DX])  # the directions, Z's +f̂ standing for ±f̂ (the generator sums are symmetric)
    # the generator sums by the block pattern of the rows (Z's facets lie in its blocks; as in certify)
    DA = D @ (A2 + B2 @ K2)
    g_az = support_by_pattern(DA, np.zeros(nx), Z.G)  # h_{A_K Z̄}(d) = h_{A_K Z̄}(−d)
    c_az = DA @ Z.c
    g_w = np.abs(D @ W.G).sum(axis=1)
    c_w = D @ W.c
    h_zx = support_by_pattern(DX, Z.c, Z.G)
    # the directions +f̂, −f̂ (Z's normals), then X's normals
    h_z = np.concatenate([up / nrm, -lo / nrm, h_zx])
    sgn = np.concatenate([np.ones(nzf), -np.ones(nzf), np.ones(DX.shape[0])])
    idx = np.concatenate([np.arange(nzf), np.arange(nzf), nzf + np.arange(DX.shape[0])])
    h_azbar = g_az[idx]
    h_w = sgn * c_w[idx] + g_w[idx]
    m = h_z - (sgn * c_az[idx] + h_azbar) - h_w
    rho = np.concatenate([np.ones(2 * nzf), np.linalg.norm(DX @ np.hstack([A2, B2]), axis=1)])
    # the applied input is clipped to U: it moves by at most τ + s h_{KZ̄}(e_j) per input, which B carries on
    clip = np.abs(D @ B2)[idx] @ (tau + (tau / r) * np.abs(K2 @ Z.G).sum(axis=1))
    if not (h_w + m > 0).all():
        return floor("W and Z leave no margin to enlarge in some direction", tau)
    carry = (tau / r) * h_azbar
    den = h_w + m - carry
    with np.errstate(divide="ignore"):
        required = float(np.max(np.where(den > 0, (tau * rho + carry + clip - m) / np.where(den > 0, den, 1.0),
                                         np.inf)))
    kappa = max(TUBE_MARGIN_FLOOR, TUBE_MARGIN_SAFETY * required)
    if kappa > TUBE_MARGIN_MAX:
        raise ConfigurationError(
            'tube_margin="auto" needs ' + (f"κ = {kappa:.3g} > {TUBE_MARGIN_MAX}" if math.isfinite(kappa) else
                                           "more than any κ can give (the tolerance is comparable to Z itself)")
            + f": plans as large as ẑ = {zhat:.3g} are "
            f"verified to within τ = {tau:.3g}, which the disturbance set W (its smallest half-width in the "
            f"constraint directions {float(h_w.min()):.3g}) cannot absorb. Rescale the model's units so that the "
            "constraints' extent over W's is smaller, or pass tube_margin explicitly (0: Z as computed)")
    return TubeMarginBasis(kappa, "derived", zhat, tau, required,
                           f"κ = {kappa:.3g} = max({TUBE_MARGIN_FLOOR:g}, {TUBE_MARGIN_SAFETY:g} × {required:.3g}): "
                           f"plans up to ẑ = {zhat:.3g}, tolerance τ = {tau:.3g}")


class TubeMPC(LinearMPC):
    """Tube MPC (Mayne, Seron, Raković 2005): nominal initial state ``x_0`` free with ``x(k) ∈ x_0 ⊕ Z``; constraints
    ``X ⊖ Z``, ``U ⊖ KZ`` (21); applied input ``u_0* + K(x(k) − x_0*)``, clipped to U (a no-op in exact
    arithmetic; the plan holds U ⊖ KZ only to within its verification's tolerance).

    ``terminal_set="auto"`` (default) is "tracking" when the tightened sets are bounded, else "none";
    ``"tracking"``: terminal ingredients for tracking — an artificial steady state, an offset cost and the
    invariant set for tracking as terminal constraint — which make the tube MPC recursively feasible for any
    piecewise-constant reference while the disturbances stay in W (Limon et al. 2010, Theorem 1); ``"none"``:
    the paper's (20)–(21), without that guarantee.

    Parameters
    ----------
    A, B : array_like
        The model ``x+ = A x + B u`` (the paper: the ℓ1 ideal model ``(A_m, b_m k_g)``).
    Q, R : array_like
        Stage weights.
    horizon : int
        N ≥ 1.
    W : Zonotope or None
        The disturbance set (e.g. ``Zonotope.box(Γ)``), from which Z is the ε-outer mRPI approximation for
        ``A + B K``.
    Z : Zonotope or None
        A disturbance-invariant set given directly. With W too, it is certified (``A_K Z ⊕ W ⊆ Z`` on every
        facet, :func:`~rampc.sets.certify`; ``z_certificate_margin``) and refused with a
        :class:`~rampc.errors.DesignConditionError` when it is not invariant; without W nothing can be
        certified and the guarantee rests on the caller.
    K : array_like or None
        The ancillary gain (default: the LQR gain of (A, B, Q, R)).
    mrpi_epsilon : float, default 1e-3
        The accuracy of Z.
    max_generators : int or None
        Reduce Z to at most this many generators per block (certified outer reduction: fewer QP rows).
    tube_margin : "auto" or float, default "auto"
        Z computed from W is used enlarged, ``(1 + κ) Z``: strictly invariant, with a margin
        ``h_{(1+κ)Z}(d) − h_{A_K(1+κ)Z}(d) − h_W(d) = (1 + κ) m_d + κ h_W(d)`` in every direction d (m_d the
        mRPI set's own margin, which can be 0). Plans are verified to within ``ε_p (1 + ‖z‖∞)`` (ε_p = 1e-10), so
        an accepted plan may leave ``x − x_0`` outside the tube, and its first nominal state outside ``X ⊖ Z``,
        by that much; the margin absorbs it at the next step instead of carrying the true state outside X (by
        up to the tolerance; with κ = 0 the next problem can then be infeasible: 1 step in 10⁵ of
        ``tests/test_terminal.py``'s slow campaign). ``"auto"``: κ derived from the design
        (:func:`derive_tube_margin`: the largest plan the constraints allow, Z's shape and W), at least 1e-6;
        a number in [0, 0.1]: that κ. It costs κ·max_i h_Z(±e_i) of tightening (≈ 3e-7 of the quadrotor's 0.1 m
        tube) and is included in ``epsilon_achieved`` reported by :attr:`tube_epsilon`; the attribute
        ``tube_margin_basis`` (a :class:`TubeMarginBasis`) says how it was chosen. 0: Z as computed. A Z given
        with W is enlarged the same way once its certificate passed (the argument needs only its invariance);
        a Z given without W is used as given with ``"auto"`` (nothing to derive κ from) and enlarged by a
        number.
    terminal_set : str or TrackingSet, default "auto"
        See above.

    Other Parameters
    ----------------
    **kwargs
        Every other keyword of :class:`~rampc.mpc.LinearMPC`.

    Examples
    --------
    >>> import numpy as np
    >>> from rampc import TubeMPC
    >>> from rampc.sets import HPolytope, Zonotope
    >>> A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    >>> mpc = TubeMPC(A, B, np.eye(2), np.eye(1), 10, W=Zonotope.box([0.001, 0.01]),
    ...               state_constraints=HPolytope.box([-1, -1], [1, 1]), input_lower=[-2], input_upper=[2])
    >>> sol = mpc.solve([0.5, 0.0], np.zeros((11, 2)))
    >>> sol.status.value, bool(sol.kkt.ok)
    ('optimal', True)
    """

    tube = True

    @one_blas_thread
    def __init__(
        self,
        A: ArrayLike,
        B: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        horizon: int,
        *,
        W: Zonotope | None = None,
        Z: Zonotope | None = None,
        K: ArrayLike | None = None,
        mrpi_epsilon: float = 1e-3,
        max_generators: int | None = None,
        tube_margin: float | str = "auto",
        terminal_set: Any = "auto",
        **kwargs: Any,
    ) -> None:
        A2 = as_matrix("A", A)
        B2 = as_matrix("B", B, (A2.shape[0], None))
        if K is None:
            Q2, R2 = as_matrix("Q", Q, (A2.shape[0], A2.shape[0])), as_matrix("R", R, (B2.shape[1], B2.shape[1]))
            _check_weight("R", R2, definite=True)  # (before the Riccati solver sees them)
            _check_weight("Q", Q2)
            K_lqr, P_dare = dlqr(A2, B2, Q2, R2)
            Kmat = -K_lqr
            P_arg = kwargs.get("P", "dare")
            if isinstance(P_arg, str) and P_arg == "dare":
                kwargs["P"] = P_dare  # the same DARE: not solved again by LinearMPC
        else:
            Kmat = as_matrix("K", K, (B2.shape[1], A2.shape[0]))
        margin = check_tube_margin(tube_margin)
        for name, v, cls in (("W", W, Zonotope), ("Z", Z, Zonotope),
                             ("state_constraints", kwargs.get("state_constraints"), HPolytope)):
            require_set_type(name, v, cls)  # (before the mRPI set and κ read them)
        self.mrpi: MRPIResult | None = None
        #: the invariance certificate of a Z given with W (``min_f h_Z(f) − h_{A_K Z}(f) − h_W(f)``); None
        #: when Z was computed (see ``mrpi.certificate_margin``) or given without W (nothing to certify against)
        self.z_certificate_margin: float | None = None
        nan = math.nan
        if Z is None:
            if W is None:
                raise ConfigurationError("TubeMPC needs W (the disturbance set) or Z (an invariant set)")
            try:
                self.mrpi = mrpi_outer(A2 + B2 @ Kmat, W, mrpi_epsilon, max_generators=max_generators)
            except SetComputationError as e:
                if "facets" not in str(e):
                    raise
                raise SetComputationError(
                    f"the tube's invariant set Z cannot be used: {e}. Z enters the QP as the rows of its "
                    f"H-representation (x − x₀ ∈ Z), and an ε = {mrpi_epsilon:g} outer mRPI set of a block of 3 or "
                    "more coupled states has as many facets as pairs of its generators. Try a larger mrpi_epsilon, "
                    "faster ancillary poles (K; ancillary_frequency_rad_s in a design), max_generators "
                    "(mrpi_max_generators: a certified reduction, when one contracts), or pass Z directly; axes of "
                    "order ≤ 2 are the supported case (docs/troubleshooting.md, 'Axes of order 3 or more')"
                ) from None
            if not self.mrpi.certified:  # the Raković set is invariant by construction: this is a failure
                raise DesignConditionError(
                    f"the tube's invariant set Z failed its certificate: A_K Z ⊕ W ⊄ Z by "
                    f"{-self.mrpi.certificate_margin:.3g} on its worst facet (tolerance "
                    f"{invariance_tolerance(self.mrpi.Z):.3g}); try another K or mrpi_epsilon")
            Z = self.mrpi.Z
        elif W is not None:  # the guarantee rests on A_K Z ⊕ W ⊆ Z: checked, never assumed
            z_margin = certify(A2 + B2 @ Kmat, W, Z)
            tol = invariance_tolerance(Z)
            if not z_margin >= -tol:
                raise DesignConditionError(
                    f"the given Z is not robustly invariant for A + B K and W: A_K Z ⊕ W ⊄ Z by {-z_margin:.3g} "
                    f"on its worst facet (tolerance {tol:.3g}), so the real state can leave the tube and X. "
                    "Pass W alone (Z is then the certified ε-outer mRPI set), enlarge Z, or check K and W")
            self.z_certificate_margin = float(z_margin)
        if not isinstance(margin, str):  # a number: applied as given, with or without W
            basis = TubeMarginBasis(margin, "given", nan, nan, nan, f"κ = {margin:g} (given)")
        elif W is None:  # "auto" with nothing to derive κ from: Z as given
            basis = TubeMarginBasis(0.0, "none", nan, nan, nan, "κ = 0: Z given without W")
        else:  # "auto": Z computed, or given and certified (the same argument holds for both)
            basis = derive_tube_margin(A2, B2, Kmat, W, Z, kwargs.get("state_constraints"),
                                       kwargs.get("input_lower"), kwargs.get("input_upper"))
        if basis.kappa:
            Z = Z.scale(1.0 + basis.kappa)
        self.tube_margin: float = basis.kappa
        self.tube_margin_basis = basis
        self.W = W
        super().__init__(A2, B2, Q, R, horizon, K=Kmat, Z=Z, terminal_set=terminal_set, **kwargs)

    @property
    def tube_epsilon(self) -> float | None:
        """The ∞-norm distance of the tube Z in use from the mRPI set: the mRPI approximation's
        ``epsilon_achieved`` plus what ``tube_margin`` added (``κ·max_i h_Z(±e_i)``); None for a Z given
        directly."""
        if self.mrpi is None:
            return None
        lo, hi = self.mrpi.Z.interval_hull()
        return float(self.mrpi.epsilon_achieved + self.tube_margin * max(float(np.max(np.abs(lo))),
                                                                         float(np.max(np.abs(hi)))))

    @property
    def A_K(self) -> np.ndarray:
        """The closed loop of the ancillary feedback, ``A + B K``."""
        return self.A + self.B @ self.K

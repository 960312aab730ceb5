"""The uniform bounds of Section III-A: prediction error (12), Theorem 1 (13), Theorem 2 (16).

Every term is itemised so a user sees which one dominates. Constants the paper leaves free are parameters:
``w > 0`` and ``μ > 0`` of (12) (they come from the proof of Lemma 4 in the paper's reference [19] and are
not given a value in the paper; defaults 1) and the positive-definite ``R`` of the Lyapunov equation
``P = A_mᵀ P A_m + R + I`` (default ``I``).

``H1(z)`` with ``C(z) η̃(z) = H1(z) x̃(z)`` (Corollary 1 of [19]) is built as follows. Since ``x̃ = H(z) η̃``,
for any ``c0`` with ``c0ᵀ H(z) = N(z)/D(z)`` minimum phase, ``η̃ = D(z)/N(z) · c0ᵀ x̃`` and
``H1(z) = C(z) D(z)/N(z) c0ᵀ``. ``D(z) = det(zI − A_m)``; the numerator ``N`` is a free choice because the
Markov parameters ``c0ᵀ A_m^{k−1} b_m`` are linear in ``c0`` and (A_m, b_m) is controllable. We choose
``N(z) = z^{n−1}`` (all zeros at the origin): then ``H1`` is proper (C is strictly proper and ``D/N`` has
relative degree −1) and BIBO stable (its poles are those of C(z) and the origin). ``H1`` does not depend on
the scaling of ``c0``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.signal as ss
from numpy.typing import ArrayLike

from rampc._checked import checked
from rampc.adaptive.controller import L1AdaptiveController, input_to_state
from rampc.errors import ConfigurationError, DesignConditionError
from rampc.linear.lti import Array, StateSpace, as_matrix, controllability_matrix, tf2ss
from rampc.linear.norms import l1_norm


@checked(shapes={"A_m": "n n", "b_m": "n"})
def h1_coefficient(A_m: Array, b_m: Array) -> Array:
    """``c0`` with ``c0ᵀ (zI − A_m)^{-1} b_m = z^{n−1} / det(zI − A_m)`` (for ``H1`` of Theorem 2).

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        The closed-loop state matrix.
    b_m : ndarray, shape (n,)
        Input vector.

    Returns
    -------
    ndarray, shape (n,)
        ``c0``.
    """
    n = A_m.shape[0]
    d = np.real(np.poly(A_m))  # [1, d1, ..., dn]
    Mc = controllability_matrix(A_m, b_m)  # Markov parameters m_k = c0ᵀ A^{k-1} b = (Mcᵀ c0)_k
    T = np.zeros((n, n))
    for j in range(n):
        for i in range(j + 1):
            T[j, i] = d[j - i]
    target = np.zeros(n)
    target[0] = 1.0
    m = np.linalg.solve(T, target)
    return np.asarray(np.linalg.solve(Mc.T, m), dtype=float)


@checked()
def h1_transfer(ctrl: L1AdaptiveController) -> tuple[StateSpace, Array]:
    """``H1(z)`` of Theorem 2 (n inputs x̃, 1 output) with ``C η̃ = H1 x̃``, and the ``c0`` used.

    Parameters
    ----------
    ctrl : L1AdaptiveController
        The controller.

    Returns
    -------
    H1 : StateSpace
        The transfer function.
    c0 : ndarray, shape (n,)
        The coefficients (:func:`h1_coefficient`).
    """
    A_m, b = ctrl.design.A_m, ctrl.model.b_m
    n = A_m.shape[0]
    c0 = h1_coefficient(A_m, b)
    C = ctrl.filter
    numC, denC = ss.ss2tf(C.A, C.B, C.C, C.D)
    numC = np.atleast_2d(numC)[0]
    D = np.real(np.poly(A_m))
    N = np.zeros(n)
    N[0] = 1.0  # z^{n-1}
    T = tf2ss(np.polymul(numC, D), np.polymul(denC, N), C.dt)
    return T.scale_input(c0.reshape(1, n)), c0


@dataclass(frozen=True)
class IdealDeviationTerms:
    """The four terms of (16), each in the state's units.

    Parameters
    ----------
    reference : float
        The reference term.
    prediction : float
        The prediction-error term (through ``H H1``).
    parametric : float
        The term of the parametric uncertainty (``λθ``).
    disturbance : float
        The term of the disturbance (``λξ``).
    """

    reference: float  # ‖H(z) k_g (C(z) − 1)‖ℓ1 ‖r‖ℓ∞
    prediction: float  # ‖H(z) H1(z)‖ℓ1 ‖x̃‖ℓ∞
    parametric: float  # λθ (‖x̂‖ℓ∞ + ‖x̃‖ℓ∞)
    disturbance: float  # λξ

    @property
    def total(self) -> float:
        """The bound (16): the sum of the four terms."""
        return self.reference + self.prediction + self.parametric + self.disturbance

    @property
    def dominant(self) -> str:
        """The name of the largest term."""
        d = asdict(self)
        return max(d, key=lambda k: d[k])


@dataclass(frozen=True)
class L1BoundsReport:
    """The bounds (12), (13), (16) of one axis with every ingredient, for a reference with ``‖r‖∞ ≤ r_max``
    (:func:`l1_bounds`).

    Parameters
    ----------
    axis : str
        The axis name.
    r_max : float
        The reference bound.
    w, mu : float
        The constants of (12).
    lambda_min_P : float
        ``λmin(P)`` of (12).
    rho_max : float
        The largest ``‖ρ‖`` over Θ × Ξ.
    prediction_error : float
        The bound (12) on ``‖x̃‖ℓ∞``.
    prediction_error_used : float
        ``‖x̃‖ℓ∞`` as it enters (13) and (16): the bound (12), unless an observed value was passed (to check the
        implications of Theorems 1 and 2 on a given run).
    norm_C_l1, norm_G_l1, norm_HkgC_l1, norm_HkgCm1_l1, norm_HH1_l1 : float
        The certified ℓ1 norms that enter (11)–(16).
    lambda_theta, lambda_xi : float
        ``λθ``, ``λξ`` of (6).
    reference_system_bound : float
        (11).
    reference_deviation : float
        (13): ``‖x − x_ref‖ℓ∞``.
    state_bound : float
        ``‖x‖ ≤ (11) + (13)``.
    predictor_bound : float
        ``‖x̂‖ ≤ ‖x‖ + ‖x̃‖``.
    ideal_deviation : float
        (16): ``‖x − x_id‖ℓ∞``.
    ideal_deviation_terms : IdealDeviationTerms
        Its four terms.
    c0 : tuple of float
        The coefficients of ``H1`` (:func:`h1_coefficient`).
    """

    axis: str
    r_max: float
    w: float
    mu: float
    lambda_min_P: float
    rho_max: float
    prediction_error: float  # (12)
    prediction_error_used: float
    norm_C_l1: float
    norm_G_l1: float
    norm_HkgC_l1: float
    norm_HkgCm1_l1: float
    norm_HH1_l1: float
    lambda_theta: float
    lambda_xi: float
    reference_system_bound: float  # (11)
    reference_deviation: float  # (13)
    state_bound: float  # ‖x‖ ≤ (11) + (13)
    predictor_bound: float  # ‖x̂‖ ≤ ‖x‖ + ‖x̃‖
    ideal_deviation: float  # (16)
    ideal_deviation_terms: IdealDeviationTerms = field(repr=False)
    c0: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, object]:
        """Everything as plain JSON types, with the dominant term of (16)."""
        d = asdict(self)
        d["ideal_deviation_terms"] = asdict(self.ideal_deviation_terms)
        d["ideal_deviation_dominant_term"] = self.ideal_deviation_terms.dominant
        d["c0"] = list(self.c0)
        return d


@checked()
def prediction_error_bound(ctrl: L1AdaptiveController, w: float = 1.0, mu: float = 1.0,
                           R: ArrayLike | None = None) -> tuple[float, float]:
    """The bound (12): ``sqrt((e^{w ρ_max} − 1) / (μ λmin(P)))`` with ``P = A_mᵀ P A_m + R + I``.

    Parameters
    ----------
    ctrl : L1AdaptiveController
        The controller.
    w, mu : float, default 1.0
        The constants of (12), > 0.
    R : array_like or None
        Positive definite (identity by default).

    Returns
    -------
    bound : float
        (12).
    lambda_min : float
        ``λmin(P)``.
    """
    if not (w > 0 and mu > 0):
        raise ConfigurationError(f"(12) needs w > 0 and μ > 0; got w = {w}, μ = {mu}")
    n = ctrl.model.n
    Rm = np.eye(n) if R is None else as_matrix("R", R, (n, n))
    if np.min(np.linalg.eigvalsh(0.5 * (Rm + Rm.T))) <= 0:
        raise ConfigurationError("R of (12) must be positive definite")
    P = sla.solve_discrete_lyapunov(ctrl.design.A_m.T, Rm + np.eye(n))
    lam = float(np.min(np.linalg.eigvalsh(0.5 * (P + P.T))))
    with np.errstate(over="ignore"):  # w ρ_max beyond ≈ 709: the bound is +inf (no bound), not a warning
        return float(np.sqrt(np.expm1(w * ctrl.params.rho_max) / (mu * lam))), lam


@checked()
def l1_bounds(
    ctrl: L1AdaptiveController,
    r_max: float,
    *,
    x0: ArrayLike | None = None,
    w: float = 1.0,
    mu: float = 1.0,
    R: ArrayLike | None = None,
    observed_prediction_error: float | None = None,
    observed_predictor_norm: float | None = None,
) -> L1BoundsReport:
    """Evaluate (11), (12), (13) and (16) for references with ``‖r‖ℓ∞ ≤ r_max``.

    Parameters
    ----------
    ctrl : L1AdaptiveController
        The controller; (6) must hold.
    r_max : float
        The reference bound, ≥ 0.
    x0 : array_like or None
        The initial state (zero by default).
    w, mu : float, default 1.0
        The constants of (12).
    R : array_like or None
        The weight of the Lyapunov equation of (12) (identity by default).
    observed_prediction_error, observed_predictor_norm : float or None
        If given, ``‖x̃‖ℓ∞`` and ``‖x̂‖ℓ∞`` of a run are used in (13) and (16) in place of their a-priori bounds:
        the result then bounds that run's deviations by the theorems' derivations alone (independent of the loose
        constants of (12)).

    Returns
    -------
    L1BoundsReport
        Every bound with its ingredients.

    Raises
    ------
    DesignConditionError
        (6) does not hold.
    """
    if not (np.isfinite(r_max) and r_max >= 0):
        raise ConfigurationError(f"r_max must be ≥ 0; got {r_max}")
    d = ctrl.design
    if not d.condition_holds:
        raise DesignConditionError(f"bounds need (6): λθ = {d.lambda_theta:.4g} ≥ 1 on axis '{ctrl.model.name}'")
    xt12, lam = prediction_error_bound(ctrl, w, mu, R)
    xt = xt12 if observed_prediction_error is None else float(observed_prediction_error)
    H = input_to_state(d.A_m, ctrl.model.b_m, ctrl.model.dt)
    C = ctrl.filter
    nC = l1_norm(C).upper
    nHkgC = abs(d.k_g) * l1_norm(H @ C).upper
    Cm1 = StateSpace(C.A, C.B, C.C, C.D - 1.0, C.dt)
    nHkgCm1 = abs(d.k_g) * l1_norm(H @ Cm1).upper
    H1, c0 = h1_transfer(ctrl)
    nHH1 = l1_norm(H @ H1).upper
    lt, lx = d.lambda_theta, d.lambda_xi
    x_in = 0.0
    if x0 is not None:
        x = np.asarray(x0, dtype=float).ravel()
        for _ in range(100_000):
            x_in = max(x_in, float(np.max(np.abs(x))))
            x = d.A_m @ x
            if float(np.max(np.abs(x))) < 1e-12 * max(x_in, 1e-300):
                break
    ref_bound = (nHkgC * r_max + d.norm_G.upper * ctrl.params.L_xi + x_in) / (1.0 - lt)  # (11)
    ref_dev = nC / (1.0 - lt) * xt  # (13)
    x_bound = ref_bound + ref_dev
    xhat_bound = x_bound + xt if observed_predictor_norm is None else float(observed_predictor_norm)
    terms = IdealDeviationTerms(
        reference=nHkgCm1 * r_max,
        prediction=nHH1 * xt,
        parametric=lt * (xhat_bound + xt),
        disturbance=lx,
    )
    return L1BoundsReport(
        axis=ctrl.model.name,
        r_max=float(r_max),
        w=float(w),
        mu=float(mu),
        lambda_min_P=lam,
        rho_max=ctrl.params.rho_max,
        prediction_error=xt12,
        prediction_error_used=xt,
        norm_C_l1=nC,
        norm_G_l1=d.norm_G.upper,
        norm_HkgC_l1=nHkgC,
        norm_HkgCm1_l1=nHkgCm1,
        norm_HH1_l1=nHH1,
        lambda_theta=lt,
        lambda_xi=lx,
        reference_system_bound=ref_bound,
        reference_deviation=ref_dev,
        state_bound=x_bound,
        predictor_bound=xhat_bound,
        ideal_deviation=terms.total,
        ideal_deviation_terms=terms,
        c0=tuple(float(c) for c in c0),
    )

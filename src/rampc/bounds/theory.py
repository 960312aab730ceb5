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

The bounds are upper bounds in floating point too: each ℓ1 norm is the upper end of its certified interval
(:func:`~rampc.linear.l1_norm`), ``λmin(P)`` of (12) a certified lower bound for the exact solution of the Lyapunov
equation (:func:`lyapunov_lambda_min`), and the bounds' own sums, products and quotients are rounded upwards (a
result rounded to nearest, moved one unit in the last place up; ``1 − λθ`` moved down). Not bounded: the rounding
in forming the series systems ``H C``, ``H k_g (C − 1)``, ``H H1`` and ``k_g`` themselves (relative ≈ n ε).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.signal as ss
from numpy.typing import ArrayLike

from rampc._checked import checked
from rampc._inputs import integer
from rampc.adaptive.controller import L1AdaptiveController, input_to_state
from rampc.errors import ConfigurationError, DesignConditionError
from rampc.linear.lti import Array, StateSpace, as_matrix, as_vector, controllability_matrix, tf2ss
from rampc.linear.norms import _EPS, _down, _lyapunov_p, _tail_certificate, _up, l1_norm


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
        """The bound (16): the sum of the four terms (rounded upwards)."""
        return _up(_up(_up(self.reference + self.prediction) + self.parametric) + self.disturbance)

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
        ``λmin(P)`` of (12): a certified lower bound (:func:`lyapunov_lambda_min`).
    rho_max : float
        ``ρ_max = 4 max ‖ρ‖²`` over Θ × Ξ.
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


@checked(shapes={"A_m": "n n", "Q": "n n"})
def lyapunov_lambda_min(A_m: Array, Q: Array) -> tuple[float, float]:
    """A certified lower bound of ``λmin(P)`` for the exact solution of ``P = A_mᵀ P A_m + Q`` (A_m Schur, Q
    symmetric positive definite), and the computed ``λmin(P̂)``.

    ``P̂`` is scipy's solution. Its residual ``E = A_mᵀ P̂ A_m − P̂ + Q`` (computed, plus the bound
    ``γ_{2n+2}(|A_m|ᵀ|P̂||A_m| + |P̂| + |Q|)`` of that computation's rounding) bounds the distance to the exact P:
    ``D = P − P̂ = Σ_k (A_mᵀ)^k E A_m^k``, so ``‖D‖ ≤ ‖E‖ λmax(P_I)`` with ``P_I`` the solution for ``Q = I``,
    and ``λmax(P_I) ≤ λmax(P)/λmin(Q) ≤ (λmax(P̂) + ‖D‖)/λmin(Q)`` gives
    ``‖D‖ ≤ ‖E‖ λmax(P̂)/(λmin(Q) − ‖E‖)``. The eigenvalues of the symmetric ``P̂`` and Q are taken with the
    allowance ``8 n ε ‖·‖_F`` of a backward-stable solver. The series converges because A_m is certified Schur on
    the way: ``P̂ ≻ 0`` and ``A_mᵀ P̂ A_m − P̂ = E − Q ≺ 0`` (``‖E‖ < λmin(Q)``), Lyapunov's inequality. Then
    ``P ⪰ Q``, so ``λmin(Q)`` is a lower bound too; the larger of the two is returned. When the residual is too
    large for Lyapunov's inequality (``‖P̂‖`` near ``1/ε``: A_m far from normal, or a pole near the unit circle),
    A_m is certified Schur by the ℓ1 norm's tail certificate instead, and ``λmin(Q)`` is returned.

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        A Schur matrix.
    Q : ndarray, shape (n, n)
        Symmetric positive definite.

    Returns
    -------
    lower : float
        ``≤ λmin(P)`` of the exact solution.
    computed : float
        ``λmin(P̂)`` of scipy's solution (what (12) used before it was certified; it can exceed the exact value
        for far-from-normal A_m).

    Raises
    ------
    DesignConditionError
        Q is not positive definite, or A_m is not certified Schur (no finite P, or neither Lyapunov's inequality
        on P̂ nor the ℓ1 norm's tail certificate holds).
    """
    n = A_m.shape[0]
    Qs = 0.5 * (Q + Q.T)
    q_min = float(np.min(np.linalg.eigvalsh(Qs))) - 8 * n * _EPS * float(np.linalg.norm(Qs))
    if not q_min > 0:
        raise DesignConditionError(f"(12): Q (R + I of (12)) must be positive definite; its smallest eigenvalue is "
                                   f"≈ {q_min:.3g}")
    P = _lyapunov_p(A_m, "lyapunov", Qs)  # scipy's solver, warnings silenced: P̂ is checked, not trusted
    if P is None:
        raise DesignConditionError("(12): the Lyapunov equation P = A_mᵀ P A_m + Q has no finite solution; A_m "
                                   "must be Schur (its spectral radius < 1)")
    ev = np.linalg.eigvalsh(P)
    slack = 8 * n * _EPS * float(np.linalg.norm(P))
    E = A_m.T @ P @ A_m - P + Qs
    k = 2 * n + 2
    gam = k * _EPS / (1 - k * _EPS)
    Aa = np.abs(A_m)
    e_norm = _up(float(np.linalg.norm(E)) * (1 + 4 * n * _EPS)
                 + gam * float(np.linalg.norm(Aa.T @ np.abs(P) @ Aa + np.abs(P) + np.abs(Qs))) * (1 + 4 * n * _EPS))
    computed = float(ev[0])
    # A_mᵀ P̂ A_m − P̂ = E − Q ≺ 0 with P̂ ≻ 0 (Lyapunov): A_m is Schur, so the series of D converges and P ⪰ Q
    if not (e_norm < q_min and computed - slack > 0):
        # the residual is too large to certify anything from P̂ (‖P̂‖ ≈ 1/ε: far from normal, or a pole near the
        # unit circle); A_m is Schur if the ℓ1 norm's tail certificate holds, and then P ⪰ Q still bounds λmin(P)
        try:
            _tail_certificate(A_m)
        except DesignConditionError as e:
            raise DesignConditionError(
                f"(12): λmin(P) cannot be certified: scipy's P has λmin ≈ {computed:.3g} (allowance {slack:.2g}) "
                f"and residual ‖E‖ ≤ {e_norm:.3g} (λmin(Q) ≈ {q_min:.3g}), and A_m is not certified Schur ({e})"
            ) from e
        return q_min, computed
    lam_max = float(ev[-1]) + slack
    d_norm = e_norm * lam_max / (q_min - e_norm) * (1 + 4 * _EPS)
    lower = _down(computed - _up(slack + d_norm))
    return max(lower, q_min), computed


@checked(shapes={"A_m": "n n", "x0": "n"})
def free_response_sup(A_m: Array, x0: Array, max_steps: int = 100_000) -> float:
    """An upper bound of ``sup_k ‖A_m^k x0‖∞`` (the free response's term ``‖x_in‖ℓ∞`` of (11)), certified.

    The response is iterated in floating point with its rounding bounded, in the coordinates of the ℓ1 norm's tail
    certificate (``Ã = D⁻¹A_mD``, ``‖Ã‖_P ≤ γ < 1`` with ``P = LLᵀ``, :func:`~rampc.linear.l1_norm`'s module):
    the error ``e_k`` of the computed ``x̂_k`` has ``‖D⁻¹e_{k+1}‖_P ≤ γ‖D⁻¹e_k‖_P + ‖Lᵀ‖‖D⁻¹δ_k‖`` for the
    rounding ``|δ_k| ≤ γ_n|A_m||x̂_k|`` of one product, and every later state has
    ``‖x_j‖∞ ≤ c ‖D⁻¹x_k‖_P`` (``c = max d / σmin(L)``), since the P-norm does not grow. The iteration stops when
    that tail bound is below the largest state so far: that largest state (with its error) is then the supremum
    up to rounding; after ``max_steps`` the tail bound itself is returned (still an upper bound). No iteration count
    or relative threshold decides what is left out.

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        A Schur matrix.
    x0 : ndarray, shape (n,)
        The initial state.
    max_steps : int, default 100000
        The iterations before the tail bound is returned.

    Returns
    -------
    float
        ``≥ sup_k ‖A_m^k x0‖∞``.

    Raises
    ------
    DesignConditionError
        The tail certificate of A_m cannot be computed (A_m numerically at the edge of stability).
    """
    max_steps = integer(max_steps, "free_response_sup: max_steps", minimum=0)
    n = A_m.shape[0]
    if not np.any(x0):
        return 0.0
    L, gamma, _cond, dsc = _tail_certificate(A_m)
    gam_n = n * _EPS / (1 - n * _EPS)
    sv = np.linalg.svd(L, compute_uv=False)
    s_min = float(sv[-1]) * (1 - 8 * n * _EPS)
    l_norm = float(sv[0]) * (1 + 8 * n * _EPS)
    c = _up(float(np.max(dsc)) / s_min)
    Lt, Aa = L.T, np.abs(A_m)
    x = np.array(x0, dtype=float)
    err = 0.0  # ≥ ‖D⁻¹(x_k − x̂_k)‖_P
    sup, k = 0.0, 0
    while True:
        sup = max(sup, _up(float(np.max(np.abs(x), initial=0.0)) + c * err))
        y = x / dsc  # exact: d holds powers of two
        p_norm = float(np.linalg.norm(Lt @ y)) + gam_n * float(np.linalg.norm(np.abs(Lt) @ np.abs(y)))
        tail = _up(c * _up(p_norm * (1 + 4 * n * _EPS) + err))
        if tail <= sup or k == max_steps:  # (max(sup, tail) is sup in the first case)
            return max(sup, tail)
        delta = gam_n * (Aa @ np.abs(x))
        x = A_m @ x
        err = _up(gamma * err + l_norm * float(np.linalg.norm(delta / dsc)) * (1 + 4 * n * _EPS))
        k += 1


@checked()
def prediction_error_bound(ctrl: L1AdaptiveController, w: float = 1.0, mu: float = 1.0,
                           R: ArrayLike | None = None) -> tuple[float, float]:
    """The bound (12): ``sqrt((e^{w ρ_max} − 1) / (μ λmin(P)))`` with ``P = A_mᵀ P A_m + R + I``.

    ``λmin(P)`` is a certified lower bound for the exact P (:func:`lyapunov_lambda_min`) and the expression is
    rounded upwards (``ρ_max``, ``w ρ_max`` and ``expm1`` with a relative allowance of their rounding), so the
    value returned is not below (12) evaluated exactly.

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
        The lower bound of ``λmin(P)`` it used.
    """
    if not (w > 0 and mu > 0):
        raise ConfigurationError(f"(12) needs w > 0 and μ > 0; got w = {w}, μ = {mu}")
    n = ctrl.model.n
    Rm = np.eye(n) if R is None else as_matrix("R", R, (n, n))
    if np.min(np.linalg.eigvalsh(0.5 * (Rm + Rm.T))) <= 0:
        raise ConfigurationError("R of (12) must be positive definite")
    lam, _ = lyapunov_lambda_min(ctrl.design.A_m, Rm + np.eye(n))
    # ρ_max = 4 Σ max(lo², hi²) (n + 1 terms: relative error ≤ (n + 3) ε), then w ρ_max (one more), then expm1
    # (its relative error on the argument's error δ is ≤ δ e^x/(e^x − 1) ≤ δ (1 + x); its own ≤ 1 ulp)
    x = w * ctrl.params.rho_max
    with np.errstate(over="ignore"):  # w ρ_max beyond ≈ 709: the bound is +inf (no bound), not a warning
        num = float(np.expm1(x)) * (1 + ((n + 5) * _EPS) * (1 + x) + 2 * _EPS)
        bound = _up(float(np.sqrt(_up(_up(num) / _down(mu * lam)))))
    return bound, lam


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
    for name, v in (("observed_prediction_error", observed_prediction_error),
                    ("observed_predictor_norm", observed_predictor_norm)):
        if v is not None and not v >= 0:
            raise ConfigurationError(f"l1_bounds: {name} is a norm of a run, ≥ 0; got {v}")
    d = ctrl.design
    if not d.condition_holds:
        raise DesignConditionError(f"bounds need (6): λθ = {d.lambda_theta:.4g} ≥ 1 on axis '{ctrl.model.name}'")
    xt12, lam = prediction_error_bound(ctrl, w, mu, R)
    xt = xt12 if observed_prediction_error is None else float(observed_prediction_error)
    H = input_to_state(d.A_m, ctrl.model.b_m, ctrl.model.dt)
    C = ctrl.filter
    nC = l1_norm(C).upper
    nHkgC = _up(abs(d.k_g) * l1_norm(H @ C).upper)
    Cm1 = StateSpace(C.A, C.B, C.C, C.D - 1.0, C.dt)
    nHkgCm1 = _up(abs(d.k_g) * l1_norm(H @ Cm1).upper)
    H1, c0 = h1_transfer(ctrl)
    nHH1 = l1_norm(H @ H1).upper
    lt, lx = d.lambda_theta, d.lambda_xi  # (6), rounded upwards by the design
    x_in = 0.0 if x0 is None else free_response_sup(d.A_m, as_vector("x0", x0, ctrl.model.n))
    # rounded upwards: sums, products and quotients one ulp up, 1 − λθ one ulp down
    one_minus_lt = _down(1.0 - lt)
    ref_bound = _up(_up(_up(_up(nHkgC * r_max) + _up(d.norm_G.upper * ctrl.params.L_xi)) + x_in)
                    / one_minus_lt)  # (11)
    ref_dev = _up(_up(nC / one_minus_lt) * xt)  # (13)
    x_bound = _up(ref_bound + ref_dev)
    xhat_bound = _up(x_bound + xt) if observed_predictor_norm is None else float(observed_predictor_norm)
    terms = IdealDeviationTerms(
        reference=_up(nHkgCm1 * r_max),
        prediction=_up(nHH1 * xt),
        parametric=_up(lt * _up(xhat_bound + xt)),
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

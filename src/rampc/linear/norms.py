"""The ℓ1 (peak-to-peak) norm of a stable discrete-time system, with a certified truncation bound.

For ``y = G u`` with impulse response ``g(k)`` (``g(0) = D``, ``g(k) = C A^{k-1} B``) the induced
``ℓ∞ → ℓ∞`` norm is ``‖G‖ℓ1 = max_i Σ_j Σ_k |g_ij(k)|`` (max over outputs of summed absolute impulse
responses), the norm used in (6), (9), (10), (13) and (16) of the paper.

The infinite sum is truncated after ``K`` samples and the remainder is bounded, not guessed: with
``β = (1 + ρ(A))/2`` and ``P`` solving ``(A/β)ᵀ P (A/β) − P = −I``, ``‖A‖_P ≤ γ = β·sqrt(1 − 1/λmax(P)) < 1``,
so ``Σ_{k≥K} |c_i A^{k−1} b_j| ≤ ‖c_i‖_{P⁻¹} ‖A^{K−1} b_j‖_P / (1 − γ)``.

That γ holds for the exact P; the P a solver returns can be far from it when ``A`` is close to instability or
far from normal (``I − Aᵀ⊗Aᵀ`` nearly singular), and then it may not be positive definite, or ``‖A‖_P`` may
exceed 1. So the certificate is checked on the P actually used (:func:`_tail_certificate`): ``P = L Lᵀ``
(Cholesky: positive definite), ``‖A‖_P = ‖Lᵀ A L⁻ᵀ‖₂`` computed with an allowance for its rounding, and γ is
the larger of the two values; when that is not below 1, P is computed again by doubling
(``Σ_j (Aᵀ/β)^j (A/β)^j``, positive definite by construction), then both again for ``A`` balanced
(``D⁻¹ A D``, D a diagonal of powers of two; the impulse response is the same in those coordinates), each
checked the same way; when none certifies, the norm is refused with a
:class:`~rampc.errors.DesignConditionError` (no bound is claimed).

The partial sum's own floating-point rounding is bounded too and taken off ``lower`` and added to ``upper``:
for systems far from normal it can exceed the tail (a 2-state ``A`` with entries ≈ 2400 that cancel to a
spectral radius of 0.996, ``tests/test_linear.py``, has a partial sum in doubles off by 1e-4 relative). In the
certificate's coordinates each computed term ``c̃ Ã^i S`` differs from the exact one by its row's error (the
products' rounding ``|fl(xᵀy) − xᵀy| ≤ nε/(1 − nε) |x|ᵀ|y|``, carried on by Ã, which contracts the norm dual to
``‖·‖_P`` by γ), the exact row on the error of ``S = Ã^{k−1} B̃`` (the rounding of ``Ã^256`` by binary powering and
of each block's product, carried on by ``‖Ã^256‖_P ≤ γ^256``) and the product's own rounding; the sums' additions
add ``(blocks + log₂ terms + 2) ε`` of the sum. For the paper's ℓ1 systems the bound adds ≈ 5e-13 to each end
(their intervals hold the norm summed in 40-digit arithmetic); for the 2-state system above it is wide
(``[0, 5.1e7]`` around 675 822): what doubles can prove for a response that far from normal
(``cond(L) = √(λmax(P)/λmin(P))`` 1.4e5, against 11 for the paper's systems).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from rampc._inputs import ReadOnlyRecord, integer, real_number
from rampc.errors import ConfigurationError, DesignConditionError
from rampc.linear.lti import Array, StateSpace, spectral_radius


@dataclass(frozen=True)
class L1NormResult(ReadOnlyRecord):
    """``‖G‖ℓ1`` enclosed in ``[lower, upper]``.

    Attributes
    ----------
    lower
        the partial sum over the first ``n_samples`` samples less the bound on its rounding (a lower bound of the
        norm).
    upper
        the partial sum plus the bounds on its rounding and on the neglected tail (an upper bound of the norm).
    per_output_lower, per_output_upper
        the same per output row ``i``.
    truncation_bound
        ``upper − lower`` (the tail and the rounding, largest over the outputs).
    n_samples
        number of impulse-response samples summed.
    """

    lower: float
    upper: float
    per_output_lower: Array
    per_output_upper: Array
    truncation_bound: float
    n_samples: int

    @property
    def value(self) -> float:
        """The conservative value, ``upper``: what the design checks and bounds use."""
        return self.upper

    def __float__(self) -> float:
        return self.upper


_EPS = float(np.finfo(float).eps)


def _up(x: float) -> float:
    """``x`` (a sum, product or quotient rounded to nearest, within half a unit in the last place of the exact
    result) moved one unit in the last place up: an upper bound of the exact result."""
    return float(np.nextafter(x, np.inf))


def _down(x: float) -> float:
    """``x`` moved one unit in the last place down (a lower bound of the exact result rounded to ``x``)."""
    return float(np.nextafter(x, -np.inf))


def _tail_certificate(A: Array) -> tuple[Array, float, float, Array]:
    """``(L, γ, cond(L), d)`` with ``‖Ã x‖_P ≤ γ ‖x‖_P``, ``γ < 1`` for ``Ã = D⁻¹ A D`` (``D = diag(d)``, ``P = L Lᵀ``)
    and a Schur matrix ``A``, checked on the P returned (the module's docstring); DesignConditionError when no P
    certifies it. ``D`` is the identity unless the certificate failed on ``A`` itself: then ``A`` is balanced
    (``scipy.linalg.matrix_balance``: powers of two, exact), which makes a far-from-normal A (a chain of states
    coupled by large gains) one a P can be computed for."""
    n = A.shape[0]
    rho = spectral_radius(A)
    beta = max((1.0 + rho) / 2.0, 1e-3)
    tried = []
    for balanced in (False, True):
        if balanced:
            Ab, (d, _perm) = sla.matrix_balance(A, permute=False, separate=True)
            if (d == 1.0).all():
                break  # A is balanced already: nothing new to try
        else:
            Ab, d = A, np.ones(n)
        for how in ("lyapunov", "doubling"):
            P = _lyapunov_p(Ab / beta, how)
            cert = None if P is None else _contraction(Ab, P)
            label = f"{how}{', balanced' if balanced else ''}"
            if cert is None:
                tried.append(f"{label}: P not positive definite")
                continue
            L, verified, lam_min, lam_max = cert
            gamma = max(beta * np.sqrt(max(0.0, 1.0 - 1.0 / lam_max)), verified)
            if gamma < 1.0:
                return L, float(gamma), float(np.sqrt(lam_max / lam_min)), d
            tried.append(f"{label}: ‖A‖_P ≤ {gamma:.6g}")
    raise DesignConditionError(
        f"ℓ1 norm: its tail cannot be certified for this {n}-state system (spectral radius {rho:.12g}; no P with "
        f"‖A‖_P < 1 found: {'; '.join(tried)}): it is numerically at the edge of stability. Place the poles "
        "(or the filter's) faster, or sample more slowly")


def _lyapunov_p(At: Array, how: str, Q: Array | None = None) -> Array | None:
    """A solution of ``Atᵀ P At − P = −Q`` (``Q = I`` by default; symmetrised): scipy's solver, or Smith's doubling
    (the sum ``Σ_{j<2^k} (Atᵀ)^j Q At^j``, until ``At^{2^k}`` is negligible). None when it is not finite."""
    n = At.shape[0]
    Q = np.eye(n) if Q is None else Q
    with np.errstate(all="ignore"), warnings.catch_warnings():
        # scipy warns of an ill-conditioned solve (LinAlgWarning) or of perturbed coefficients (RuntimeWarning, the
        # bilinear method for n ≥ 10): the P is checked, not trusted, so the warnings say nothing to the caller
        warnings.simplefilter("ignore", sla.LinAlgWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        if how == "lyapunov":
            try:
                P = sla.solve_discrete_lyapunov(At.T, Q)
            except (np.linalg.LinAlgError, ValueError):
                return None
        else:
            P, Ak = Q.copy(), At.copy()
            for _ in range(200):
                P = P + Ak.T @ P @ Ak
                Ak = Ak @ Ak
                if not (np.isfinite(P).all() and np.isfinite(Ak).all()):
                    return None
                if np.abs(Ak).max() <= 1e-9:  # the rest of the sum, Akᵀ P_∞ Ak, is below 1e-18 ‖P_∞‖
                    break
    P = 0.5 * (P + P.T)
    return P if np.isfinite(P).all() else None


def _contraction(A: Array, P: Array) -> tuple[Array, float, float, float] | None:
    """``(L, ‖A‖_P, λmin(P), λmax(P))`` for ``P = L Lᵀ`` (None: P not positive definite), ``‖A‖_P = ‖Lᵀ A L⁻ᵀ‖₂``
    plus an allowance for the rounding of that product and of its norm, ``8 n ε (cond(L) ‖A‖_F + ‖M‖₂)``."""
    n = A.shape[0]
    lam = np.linalg.eigvalsh(P)
    if not lam[0] > 0:
        return None
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return None
    with np.errstate(all="ignore"):
        Mt = sla.solve_triangular(L, (L.T @ A).T, lower=True, check_finite=False)  # (Lᵀ A L⁻ᵀ)ᵀ = L⁻¹ (Lᵀ A)ᵀ
        if not np.isfinite(Mt).all():
            return None
        norm_m = float(np.linalg.norm(Mt, 2))
        cond_l = float(np.sqrt(lam[-1] / lam[0]))
        value = float(norm_m + 8 * n * np.finfo(float).eps * (cond_l * float(np.linalg.norm(A)) + norm_m))
    return (np.asarray(L, dtype=float), value, float(lam[0]), float(lam[-1])) if np.isfinite(value) else None


def _power_with_error(A: Array, m: int, gamma: float, cond_l: float, g_n: float) -> tuple[Array, float]:
    """``A^m`` by binary powering (squares, and products of the squares the bits of m pick) and
    ``δ ≥ ‖computed − exact‖_P``: with ``‖A^j‖_P ≤ γ^j``, the product of ``A^a + Δ_a`` and ``A^b + Δ_b`` is off by
    ``γ^a δ_b + γ^b δ_a + δ_a δ_b`` plus its own rounding E, ``‖E‖_P ≤ cond(L) ‖E‖_F ≤ cond(L) g_n ‖|X||Y|‖_F``."""

    def product(X: Array, a: int, dx: float, Y: Array, b: int, dy: float) -> tuple[Array, float]:
        rounding = cond_l * g_n * float(np.linalg.norm(np.abs(X) @ np.abs(Y)))
        return X @ Y, gamma**a * dy + gamma**b * dx + dx * dy + rounding

    result: tuple[Array, int, float] | None = None
    base, power, d_base = A.copy(), 1, 0.0
    while m:
        if m & 1:
            if result is None:
                result = (base, power, d_base)
            else:
                R, r, d_r = result
                R, d_r = product(R, r, d_r, base, power, d_base)
                result = (R, r + power, d_r)
        m >>= 1
        if m:
            base, d_base = product(base, power, d_base, base, power, d_base)
            power *= 2
    assert result is not None  # (m ≥ 1)
    return result[0], result[2]


def l1_norm(
    sys: StateSpace,
    *,
    atol: float = 1e-10,
    rtol: float = 1e-9,
    max_samples: int = 5_000_000,
    block: int = 256,
) -> L1NormResult:
    """ℓ1 norm of a Schur-stable discrete system with a certified truncation error.

    Parameters
    ----------
    sys : StateSpace
        The system; it must be Schur stable (else the norm is infinite and this raises).
    atol, rtol : float
        Stop once the certified tail of every output is ≤ ``max(atol, rtol·partial)``.
    max_samples : int
        Hard cap on summed samples; reaching it is not an error: ``upper`` stays certified.
    block : int
        Samples computed per vectorised block.

    Returns
    -------
    L1NormResult
        ``lower`` (the partial sum less the bound on its rounding), ``upper`` (the partial sum plus the bounds on
        its rounding and on the tail) and the samples used; the norm lies in ``[lower, upper]``.

    Raises
    ------
    DesignConditionError
        If ``A`` is not Schur stable (spectral radius reported), or no P certifies its tail (the module's
        docstring: numerically at the edge of stability).
    """
    if not isinstance(sys, StateSpace):
        raise ConfigurationError(f"l1_norm takes a StateSpace; got {type(sys).__name__}")
    block = integer(block, "l1_norm: block", minimum=1)
    max_samples = integer(max_samples, "l1_norm: max_samples", minimum=1)
    for name, t in (("atol", atol), ("rtol", rtol)):
        if not real_number(t, f"l1_norm: {name}") >= 0:
            raise ConfigurationError(f"l1_norm: {name} must be a number ≥ 0; got {t!r}")
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    n = A.shape[0]
    per_out = np.abs(D).sum(axis=1)
    if n == 0 or not np.any(B) or not np.any(C):
        return L1NormResult(
            float(per_out.max(initial=0.0)), float(per_out.max(initial=0.0)), per_out.copy(), per_out.copy(),
            0.0, 1
        )
    rho = spectral_radius(A)
    if rho >= 1.0:
        raise DesignConditionError(
            f"ℓ1 norm is infinite: the system is not Schur stable (spectral radius {rho:.6g} ≥ 1)"
        )
    L, gamma, cond_l, d = _tail_certificate(A)
    # everything in the coordinates of the certificate, x = D x̃ (powers of two: exact; the same impulse response)
    At, Bt, Ct = A * d[None, :] / d[:, None], B / d[:, None], C * d[None, :]
    eps = np.finfo(float).eps
    g_n = n * eps / (1.0 - n * eps)  # a computed product of length n: |fl(xᵀy) − xᵀy| ≤ g_n |x|ᵀ|y|
    sv = np.linalg.svd(L, compute_uv=False)
    s_max, s_min = float(sv[0]), float(sv[-1])  # ‖t‖_P = ‖Lᵀt‖ ≤ s_max‖t‖; the dual ‖r‖_* = ‖r L⁻ᵀ‖ ≤ ‖r‖/s_min
    # ‖c_i‖_* = ‖L⁻¹ c̃_iᵀ‖ (a triangular solve: the inverse of an ill-conditioned P is not formed), with the
    # allowance 8 n ε cond(L) for its rounding; ‖s‖_P = ‖Lᵀ s‖ below (never the root of a rounded-negative form)
    inflate = 1.0 + 8 * n * eps * cond_l
    c_dual = np.linalg.norm(sla.solve_triangular(L, Ct.T, lower=True, check_finite=False), axis=0) * inflate
    Lt = L.T
    # the rows c̃ Ã^i for i < block, and the bound φ_i ≥ ‖computed − exact‖_* of each (its products' rounding
    # carried on by Ã, which contracts the dual norm by γ): Φ = Σ_i φ_i per output
    p = C.shape[0]
    blocks = [Ct]
    for _ in range(block - 1):
        blocks.append(blocks[-1] @ At)
    CA = np.vstack(blocks)
    absCA = np.abs(CA)
    # row i's product adds an error of dual norm ≤ g_n ‖|Ã|‖₂ ‖row_{i−1}‖ / s_min, carried on with the factor γ per
    # row after it: Φ = Σ_{j < block−1} g_n ‖|Ã|‖₂ ‖row_j‖ (1 − γ^{block−1−j}) / ((1 − γ) s_min)
    row_norms = np.linalg.norm(CA, axis=1).reshape(block, p)[:-1]
    carry = (1.0 - gamma ** (block - 1 - np.arange(block - 1))) / (1.0 - gamma)
    Phi = g_n * float(np.linalg.norm(np.abs(At), 2)) / s_min * (carry @ row_norms)
    A_block, delta = _power_with_error(At, block, gamma, cond_l, g_n)
    absAb = np.abs(A_block)
    S = Bt.copy()  # D⁻¹ A^{k-1} B for the next sample k, computed
    psi = np.zeros(S.shape[1])  # ≥ ‖S − exact‖_P per input column
    err = np.zeros(p)  # ≥ the rounding of the partial sums (their terms; the sums' own additions below)
    s_here = np.linalg.norm(Lt @ S, axis=0) * inflate  # ‖S‖_P of the block's start (computed once per S)
    k, n_blocks = 1, 0
    while True:
        vals = np.abs(CA @ S).reshape(block, p, -1)
        per_out = per_out + vals.sum(axis=(0, 2))
        # a term c̃Ã^i S_j as computed differs from the exact one by the row's error (φ_i ‖S_j‖_P), the exact
        # row on S's error (γ^i ‖c̃‖_* ψ_j) and the product's rounding (g_n |row| |S_j|)
        err += (Phi * s_here.sum() + c_dual * psi.sum() / (1.0 - gamma)
                + g_n * (absCA @ np.abs(S)).reshape(block, p, -1).sum(axis=(0, 2)))
        # the next block's start: Ã^block's error on S, the product's rounding, S's own error carried on
        psi = (gamma**block * psi + delta * s_here
               + s_max * g_n * np.linalg.norm(absAb @ np.abs(S), axis=0))
        S = A_block @ S
        k += block
        n_blocks += 1
        s_here = np.linalg.norm(Lt @ S, axis=0) * inflate
        s_norm = s_here + psi  # ≥ ‖D⁻¹ A^{k-1} b_j‖_P, exact, per column j
        tail = c_dual * s_norm.sum() / (1.0 - gamma)
        if np.all(tail <= np.maximum(atol, rtol * per_out)) or k >= max_samples:
            break
    # the sums' own additions (pairwise within a block, one per block after): (blocks + log₂(terms) + 2) ε
    err = (err + (n_blocks + np.log2(block * S.shape[1]) + 2) * eps * per_out) * (1.0 + 1e-6)
    lower = np.maximum(per_out - err, 0.0)
    per_out = per_out + err
    upper = per_out + tail
    return L1NormResult(
        lower=float(lower.max()),
        upper=float(upper.max()),
        per_output_lower=lower,
        per_output_upper=upper,
        truncation_bound=float(np.max(upper) - np.max(lower)),
        n_samples=int(k),
    )

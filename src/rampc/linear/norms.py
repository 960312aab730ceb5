"""The ℓ1 (peak-to-peak) norm of a stable discrete-time system, with a certified truncation bound.

For ``y = G u`` with impulse response ``g(k)`` (``g(0) = D``, ``g(k) = C A^{k-1} B``) the induced
``ℓ∞ → ℓ∞`` norm is ``‖G‖ℓ1 = max_i Σ_j Σ_k |g_ij(k)|`` (max over outputs of summed absolute impulse
responses), the norm used in (6), (9), (10), (13) and (16) of the paper.

The infinite sum is truncated after ``K`` samples and the remainder is bounded, not guessed: with
``β = (1 + ρ(A))/2`` and ``P`` solving ``(A/β)ᵀ P (A/β) − P = −I``, ``‖A‖_P ≤ γ = β·sqrt(1 − 1/λmax(P)) < 1``,
so ``Σ_{k≥K} |c_i A^{k−1} b_j| ≤ ‖c_i‖_{P⁻¹} ‖A^{K−1} b_j‖_P / (1 − γ)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from rampc._inputs import ReadOnlyRecord
from rampc.errors import ConfigurationError, DesignConditionError
from rampc.linear.lti import Array, StateSpace, spectral_radius


@dataclass(frozen=True)
class L1NormResult(ReadOnlyRecord):
    """``‖G‖ℓ1`` enclosed in ``[lower, upper]``.

    Attributes
    ----------
    lower
        partial sum over the first ``n_samples`` samples (a lower bound of the norm).
    upper
        ``lower`` plus the certified bound on the neglected tail (an upper bound of the norm).
    per_output_lower, per_output_upper
        the same per output row ``i``.
    truncation_bound
        ``upper − lower`` (the largest tail over the outputs).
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


def _tail_certificate(A: Array) -> tuple[Array, float]:
    """Return ``(P, γ)`` with ``‖A x‖_P ≤ γ ‖x‖_P`` and ``γ < 1`` for a Schur matrix ``A``."""
    n = A.shape[0]
    rho = spectral_radius(A)
    beta = max((1.0 + rho) / 2.0, 1e-3)
    At = A / beta
    P = sla.solve_discrete_lyapunov(At.T, np.eye(n))
    P = 0.5 * (P + P.T)
    lam_max = float(np.max(np.linalg.eigvalsh(P)))
    gamma = beta * np.sqrt(max(0.0, 1.0 - 1.0 / lam_max))
    return P, float(gamma)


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
        ``lower`` (the partial sum), ``upper`` (partial sum plus the certified tail bound) and the samples used;
        the norm lies in ``[lower, upper]``.

    Raises
    ------
    DesignConditionError
        If ``A`` is not Schur stable (spectral radius reported).
    """
    if not isinstance(sys, StateSpace):
        raise ConfigurationError(f"l1_norm takes a StateSpace; got {type(sys).__name__}")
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
    P, gamma = _tail_certificate(A)
    Pinv = np.linalg.inv(P)
    c_dual = np.sqrt(np.einsum("ij,jk,ik->i", C, Pinv, C))  # ‖c_i‖_{P⁻¹}
    # Rows C A^j for j < block, stacked: (block·p, n)
    p = C.shape[0]
    blocks = [C]
    for _ in range(block - 1):
        blocks.append(blocks[-1] @ A)
    CA = np.vstack(blocks)
    A_block = np.linalg.matrix_power(A, block)
    S = B.copy()  # A^{k-1} B for the next sample k
    k = 1
    while True:
        vals = np.abs(CA @ S).reshape(block, p, -1)
        per_out = per_out + vals.sum(axis=(0, 2))
        S = A_block @ S
        k += block
        s_norm = np.sqrt(np.einsum("ij,jk,ki->i", S.T, P, S))  # ‖A^{k-1} b_j‖_P per input column j
        tail = c_dual * s_norm.sum() / (1.0 - gamma)
        if np.all(tail <= np.maximum(atol, rtol * per_out)) or k >= max_samples:
            break
    upper = per_out + tail
    return L1NormResult(
        lower=float(per_out.max()),
        upper=float(upper.max()),
        per_output_lower=per_out,
        per_output_upper=upper,
        truncation_bound=float(np.max(upper) - np.max(per_out)),
        n_samples=int(k),
    )

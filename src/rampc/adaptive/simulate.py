"""Simulators of the ℓ1 loop on the paper's plant (1), the closed-loop reference system (8) and the ideal
system (15), on one common time grid, for checking the bounds (12), (13), (16)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from rampc._checked import checked
from rampc.adaptive.controller import L1AdaptiveController
from rampc.linear.lti import Array, as_vector


@dataclass(frozen=True)
class L1LoopResult:
    """Time series of one ℓ1 closed-loop run of ``T`` steps (:func:`simulate_l1_paper_plant`).

    Parameters
    ----------
    x : ndarray, shape (T+1, n)
        The plant state.
    x_hat : ndarray, shape (T+1, n)
        The predictor (3).
    x_ref : ndarray, shape (T+1, n)
        The reference system (8).
    x_id : ndarray, shape (T+1, n)
        The ideal system (15).
    rho_hat : ndarray, shape (T, n+1)
        The estimates ``(θ̂, ξ̂)`` after each step.
    u : ndarray, shape (T,)
        The plant input.
    u_l1 : ndarray, shape (T,)
        Its adaptive component.
    r : ndarray, shape (T,)
        The reference.
    """

    x: Array
    x_hat: Array
    x_ref: Array
    x_id: Array
    rho_hat: Array
    u: Array
    u_l1: Array
    r: Array

    @property
    def prediction_error(self) -> float:
        """``‖x̃‖ℓ∞ = max_k ‖x̂(k) − x(k)‖∞``."""
        return float(np.max(np.abs(self.x_hat - self.x)))

    @property
    def reference_deviation(self) -> float:
        """``‖x_ref − x‖ℓ∞``."""
        return float(np.max(np.abs(self.x_ref - self.x)))

    @property
    def ideal_deviation(self) -> float:
        """``‖x_id − x‖ℓ∞``."""
        return float(np.max(np.abs(self.x_id - self.x)))

    @property
    def predictor_norm(self) -> float:
        """``‖x̂‖ℓ∞``."""
        return float(np.max(np.abs(self.x_hat)))


@checked()
def simulate_l1_paper_plant(
    ctrl: L1AdaptiveController,
    r: ArrayLike,
    theta: ArrayLike | Callable[[int], ArrayLike],
    xi: float | Callable[[int], float],
    x0: ArrayLike | None = None,
) -> L1LoopResult:
    """Run the ℓ1 controller on plant (1) and, alongside, the reference system (8) and the ideal system (15).

    Parameters
    ----------
    ctrl : L1AdaptiveController
        The controller (reset to ``x0`` first).
    r : array_like, shape (T,)
        The reference sequence ``r(0 … T−1)``.
    theta : array_like or callable
        θ of (1): constant, or a function ``k ↦ θ(k)``.
    xi : float or callable
        ξ of (1): constant, or a function ``k ↦ ξ(k)``.
    x0 : array_like or None
        The initial state (zero by default).

    Returns
    -------
    L1LoopResult
        The time series.
    """
    model = ctrl.model
    n = model.n
    rr = np.asarray(r, dtype=float).ravel()
    T = rr.size
    x = np.zeros(n) if x0 is None else as_vector("x0", x0, n)
    if callable(theta):
        th_fn = theta
    else:
        th_const = as_vector("theta", theta, n)

        def th_fn(k: int) -> ArrayLike:
            return th_const

    if callable(xi):
        xi_fn = xi
    else:
        xi_const = float(xi)

        def xi_fn(k: int) -> float:
            return xi_const

    A, b = model.A, model.b_m
    A_m, k_g = ctrl.design.A_m, ctrl.design.k_g
    Ac, Bc, Cc = ctrl.filter.A, ctrl.filter.B[:, 0], ctrl.filter.C[0]

    ctrl.reset(x)
    xs = np.empty((T + 1, n))
    xh = np.empty((T + 1, n))
    xref = np.empty((T + 1, n))
    xid = np.empty((T + 1, n))
    rho = np.empty((T + 1, n + 1))
    us = np.empty(T)
    ul1 = np.empty(T)
    xs[0] = xref[0] = xid[0] = x
    w_ref = np.zeros(ctrl.filter.n_states)
    for k in range(T):
        th = np.asarray(th_fn(k), dtype=float).ravel()
        xik = float(xi_fn(k))
        u = ctrl.step(xs[k], rr[k])
        st = ctrl._state()  # x̂, ρ̂ and u_ℓ1 of this step at once (this loop's own controller: no guarded reads)
        xh[k] = st[0]
        rho[k] = st[1]
        us[k] = u
        ul1[k] = st[4]
        xs[k + 1] = A @ xs[k] + b * (u + float(th @ xs[k]) + xik)
        # closed-loop reference system (8): the non-adaptive loop with the true θ, ξ
        sig = float(th @ xref[k]) + xik
        u_ref = -float(Cc @ w_ref)
        w_ref = Ac @ w_ref + Bc * (sig - k_g * rr[k])
        xref[k + 1] = A_m @ xref[k] + b * (u_ref + sig)
        # ideal system (15)
        xid[k + 1] = A_m @ xid[k] + b * k_g * rr[k]
    # last predictor value x̂(T) and estimate ρ̂(T), as the controller would compute them at k = T
    xe = np.append(xs[T - 1], 1.0) if T else np.append(x, 1.0)
    xh[T] = A_m @ xh[T - 1] + b * (ul1[T - 1] + float(rho[T - 1] @ xe)) if T else x
    rho[T] = rho[T - 1] if T else ctrl.rho_hat
    return L1LoopResult(xs, xh, xref, xid, rho, us, ul1, rr)

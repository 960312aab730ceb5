"""The discrete-time state-feedback ℓ1 adaptive controller of Section III-A: (3), (4), (5), checked by (6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from rampc.adaptive.params import AxisModel, ParameterBox
from rampc.errors import ConfigurationError, DesignConditionError, check_finite
from rampc.linear.filters import LowPassFilter, validate_filter
from rampc.linear.lti import Array, StateSpace, as_vector, reference_gain, spectral_radius
from rampc.linear.norms import L1NormResult, l1_norm


def input_to_state(A_m: Array, b_m: Array, dt: float) -> StateSpace:
    """``H(z) = (zI − A_m)^{-1} b_m`` of (7), all n states as outputs."""
    n = A_m.shape[0]
    return StateSpace(A_m, b_m.reshape(n, 1), np.eye(n), np.zeros((n, 1)), dt)


def one_minus(C: StateSpace) -> StateSpace:
    """``1 − C(z)`` for a SISO ``C``."""
    return StateSpace(C.A, C.B, -C.C, 1.0 - C.D, C.dt)


def g_transfer(A_m: Array, b_m: Array, C: StateSpace) -> StateSpace:
    """``G(z) = H(z)(1 − C(z))`` of (7)."""
    return input_to_state(A_m, b_m, C.dt) @ one_minus(C)


@dataclass(frozen=True)
class L1Design:
    """Offline quantities of one ℓ1 design (everything (6)-(16) need)."""

    A_m: Array
    b_m: Array
    k_m: Array
    k_g: float
    norm_G: L1NormResult
    lambda_theta: float
    lambda_xi: float

    @property
    def condition_holds(self) -> bool:
        """The ℓ1-norm condition (6): ``λθ < 1`` (λξ is finite by construction)."""
        return self.lambda_theta < 1.0 and np.isfinite(self.lambda_xi)


def _filter_ss(filt: StateSpace | LowPassFilter, dt: float) -> StateSpace:
    ss = filt.state_space() if isinstance(filt, LowPassFilter) else filt
    if not isinstance(ss, StateSpace):
        raise ConfigurationError(f"filter must be a LowPassFilter or a StateSpace; got {type(filt).__name__}")
    if abs(ss.dt - dt) > 1e-12 * max(1.0, dt):
        raise ConfigurationError(f"filter sample time {ss.dt} s differs from the model's {dt} s")
    validate_filter(ss)
    return ss


def design_quantities(model: AxisModel, k_m: ArrayLike, filt: StateSpace, params: ParameterBox) -> L1Design:
    """Compute ``A_m``, ``k_g``, ``‖G‖ℓ1``, ``λθ``, ``λξ`` (equations (2), (5), (6), (7))."""
    km = as_vector("k_m", k_m, model.n)
    A_m = model.A - np.outer(model.b_m, km)
    rho = spectral_radius(A_m)
    if rho >= 1.0:
        raise DesignConditionError(
            f"axis '{model.name}': A_m = A − b_m k_mᵀ is not Schur (spectral radius {rho:.6g} ≥ 1) "
            f"for k_m = {km.tolist()}; choose k_m by pole placement inside the unit circle or by dlqr"
        )
    k_g = reference_gain(A_m, model.b_m, model.c_m)
    nG = l1_norm(g_transfer(A_m, model.b_m, filt))
    return L1Design(
        A_m=A_m,
        b_m=model.b_m.copy(),
        k_m=km,
        k_g=k_g,
        norm_G=nG,
        lambda_theta=nG.upper * params.L_theta,
        lambda_xi=nG.upper * params.L_xi,
    )


def bandwidth_scan(
    model: AxisModel,
    k_m: ArrayLike,
    params: ParameterBox,
    bandwidths: ArrayLike | None = None,
    order: int = 1,
) -> list[dict[str, float | bool]]:
    """Which filter bandwidths ω [rad/s] satisfy the ℓ1 condition (6) for this Θ, Ξ.

    Returns one row per bandwidth: ``{"bandwidth_rad_s", "norm_G_l1", "lambda_theta", "lambda_xi",
    "condition_holds"}``. The default grid is 40 log-spaced values from 0.1 rad/s to 0.9·π/dt.
    (λθ need not be monotone in ω, so a grid is scanned rather than bisected.)
    """
    if bandwidths is None:
        bandwidths = np.geomspace(0.1, 0.9 * np.pi / model.dt, 40)
    rows: list[dict[str, float | bool]] = []
    for w in np.asarray(bandwidths, dtype=float).ravel():
        d = design_quantities(model, k_m, LowPassFilter(float(w), model.dt, order).state_space(), params)
        rows.append(
            {
                "bandwidth_rad_s": float(w),
                "norm_G_l1": d.norm_G.upper,
                "lambda_theta": d.lambda_theta,
                "lambda_xi": d.lambda_xi,
                "condition_holds": d.condition_holds,
            }
        )
    return rows


class L1AdaptiveController:
    """Discrete-time state-feedback ℓ1 adaptive controller for one axis (Section III-A).

    ``u(k) = −k_mᵀ x(k) + u_ℓ1(k)`` with

    * state predictor (3): ``x̂(k+1) = A_m x̂(k) + b_m (u_ℓ1(k) + θ̂ᵀ(k) x(k) + ξ̂(k))``;
    * adaptation law (4): ``ρ̂(k+1) = Proj_{Θ×Ξ}(ρ̂(k) + γ x_ext(k) [η(k) − ρ̂ᵀ(k) x_ext(k)] / (1 + xᵀ(k)x(k)))``
      with ``η(k) = b_0ᵀ (x(k+1) − A_m x(k) − b_m u_ℓ1(k))`` computed from measurements (γ = 1 in the paper);
    * control law (5): ``u_ℓ1(z) = −C(z)(η̂(z) − k_g r(z))``, ``η̂(k) = ρ̂ᵀ(k) x_ext(k)``, C(z) from zero state.

    Parameters
    ----------
    model : the known part of (1).
    k_m : feedback gain making ``A_m = A − b_m k_mᵀ`` Schur.
    filt : C(z), a :class:`LowPassFilter` or a strictly proper SISO :class:`StateSpace` with C(1) = 1.
    params : Θ × Ξ.
    rho0 : initial estimate ``ρ̂(0) ∈ Θ × Ξ`` (default: the projection of 0).
    adaptation_gain : γ ∈ (0, 2) scaling the update of (4); 1 is the paper's law.
    require_condition : refuse a design violating (6) (default True).

    Raises
    ------
    DesignConditionError
        A_m not Schur, (A, b_m) not controllable, C(z) not admissible, or (6) violated.
    """

    def __init__(
        self,
        model: AxisModel,
        k_m: ArrayLike,
        filt: StateSpace | LowPassFilter,
        params: ParameterBox,
        *,
        rho0: ArrayLike | None = None,
        adaptation_gain: float = 1.0,
        require_condition: bool = True,
    ) -> None:
        if params.n != model.n:
            raise ConfigurationError(
                f"axis '{model.name}': Θ has {params.n} dimensions but the state has {model.n}"
            )
        if not (0.0 < adaptation_gain < 2.0):
            raise ConfigurationError(f"adaptation_gain must be in (0, 2); got {adaptation_gain}")
        self.model = model
        self.params = params
        self.filter = _filter_ss(filt, model.dt)
        self.design = design_quantities(model, k_m, self.filter, params)
        if require_condition and not self.design.condition_holds:
            d = self.design
            raise DesignConditionError(
                f"ℓ1-norm condition (6) violated on axis '{model.name}': λθ = ‖G‖ℓ1·Lθ = "
                f"{d.norm_G.upper:.4g}·{params.L_theta:.4g} = {d.lambda_theta:.4g} ≥ 1. "
                "Raise the filter bandwidth (see rampc.adaptive.bandwidth_scan), change k_m, or shrink Θ."
            )
        if rho0 is None:
            rho_init = params.project(np.zeros(model.n + 1))
        else:
            rho_init = as_vector("rho0", rho0, model.n + 1)
            if not params.contains(rho_init):
                raise ConfigurationError(
                    f"axis '{model.name}': rho0 = {rho_init.tolist()} is outside Θ×Ξ "
                    f"[{params.lower.tolist()}, {params.upper.tolist()}]"
                )
        self._rho0 = rho_init
        self._gain = float(adaptation_gain)
        self._b0 = model.b0
        self._Ac, self._Bc, self._Cc = self.filter.A, self.filter.B[:, 0], self.filter.C[0]
        self.reset(np.zeros(model.n))

    # ------------------------------------------------------------------ design quantities
    @property
    def A_m(self) -> Array:
        return self.design.A_m.copy()

    @property
    def b_m(self) -> Array:
        return self.model.b_m.copy()

    @property
    def k_m(self) -> Array:
        return self.design.k_m.copy()

    @property
    def k_g(self) -> float:
        return self.design.k_g

    @property
    def ideal_model(self) -> tuple[Array, Array]:
        """``(A_m, b_m k_g)`` of the ideal system (15), as ``(n, n)`` and ``(n, 1)`` arrays: the MPC's model."""
        return self.design.A_m.copy(), (self.model.b_m * self.design.k_g).reshape(-1, 1)

    # ------------------------------------------------------------------ run-time
    def reset(self, x0: ArrayLike, r0: float | None = None) -> None:
        """Start at measured state ``x0``: ``x̂(0) = x0``, ``ρ̂(0) = ρ̂0``, C(z) at zero state (the paper).

        With ``r0`` the filter state starts instead at its equilibrium for the constant input
        ``η̂(0) − k_g r0``, so that ``u_ℓ1(0) = −(η̂(0) − k_g r0)``: a vehicle hovering at ``x0`` with reference
        ``r0`` is not kicked by the filter's start-up (the bounds (12)–(16) assume the zero start).
        """
        x = as_vector("x0", x0, self.model.n)
        self._x_hat = x.copy()
        self._rho = self._rho0.copy()
        self._w = np.zeros(self.filter.n_states)
        if r0 is not None:
            check_finite("r0", r0, f"on axis '{self.model.name}'")
            eta0 = float(self._rho[:-1] @ x + self._rho[-1])
            n_c = self.filter.n_states
            rhs = self._Bc * (eta0 - self.design.k_g * float(r0))
            self._w = np.asarray(np.linalg.solve(np.eye(n_c) - self._Ac, rhs), dtype=float)
        self._x_prev: Array | None = None
        self._u_l1 = 0.0
        self._k = 0
        self._eta_hat = 0.0

    def step(self, x: ArrayLike, r: float) -> float:
        """One sample: measured state ``x(k)`` [state units], reference ``r(k)`` → plant input ``u(k)``.

        Raises :class:`NonFiniteInputError` (and changes nothing) if ``x`` or ``r`` is not finite.
        """
        xk = np.array(x, dtype=float).ravel()
        if xk.size != self.model.n:
            raise ConfigurationError(
                f"axis '{self.model.name}': state must have {self.model.n} entries; got {xk.size}"
            )
        check_finite("measured state x", xk, f"on axis '{self.model.name}' at step k={self._k}")
        check_finite("reference r", r, f"on axis '{self.model.name}' at step k={self._k}")
        r = float(r)
        A_m, b = self.design.A_m, self.model.b_m
        if self._x_prev is not None:
            xp = self._x_prev
            xe = np.append(xp, 1.0)
            # predictor (3), advanced with the estimate of the previous step
            self._x_hat = A_m @ self._x_hat + b * (self._u_l1 + float(self._rho @ xe))
            # adaptation law (4) with η from measurements, then orthogonal projection onto Θ×Ξ
            eta = float(self._b0 @ (xk - A_m @ xp - b * self._u_l1))
            err = eta - float(self._rho @ xe)
            self._rho = self.params.project(self._rho + self._gain * xe * err / (1.0 + float(xp @ xp)))
        # control law (5): strictly proper C(z), so u_ℓ1(k) depends on inputs up to k−1
        self._eta_hat = float(self._rho[:-1] @ xk + self._rho[-1])
        u_l1 = -float(self._Cc @ self._w)
        self._w = self._Ac @ self._w + self._Bc * (self._eta_hat - self.design.k_g * r)
        self._u_l1 = u_l1
        self._x_prev = xk
        self._k += 1
        return float(-self.design.k_m @ xk + u_l1)

    # ------------------------------------------------------------------ readable state (copies)
    @property
    def theta_hat(self) -> Array:
        return self._rho[:-1].copy()

    @property
    def xi_hat(self) -> float:
        return float(self._rho[-1])

    @property
    def rho_hat(self) -> Array:
        return self._rho.copy()

    @property
    def x_hat(self) -> Array:
        """Predicted state ``x̂(k)`` of (3) at the last step."""
        return self._x_hat.copy()

    @property
    def u_l1(self) -> float:
        """Adaptive component ``u_ℓ1(k)`` of the last step."""
        return self._u_l1

    @property
    def eta_hat(self) -> float:
        return self._eta_hat

    @property
    def k(self) -> int:
        """Number of steps taken since the last reset."""
        return self._k

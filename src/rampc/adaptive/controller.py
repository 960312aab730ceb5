"""The discrete-time state-feedback ℓ1 adaptive controller of Section III-A: (3), (4), (5), checked by (6)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rampc import _kernel as _k
from rampc._checked import checked
from rampc._guard import CallGuard, busy, guarded, guarded_copies, read_guarded
from rampc._inputs import _F8, ReadOnlyRecord, real_array, real_number
from rampc.adaptive.params import AxisModel, ParameterBox
from rampc.errors import ConfigurationError, DesignConditionError, NonFiniteInputError, check_finite
from rampc.linear.filters import LowPassFilter, validate_filter
from rampc.linear.lti import Array, StateSpace, as_vector, reference_gain, spectral_radius
from rampc.linear.norms import _EPS, L1NormResult, _up, l1_norm

_LIMIT = 1e12  # the numeric domain of measurements and references (as the MPC's VALUE_LIMIT)


def _dot(a: Sequence[float], v: Sequence[float]) -> float:
    """``Σ a_i v_i`` from 0.0, left to right (not ``sum()``, which compensates floats from Python 3.12 on): the
    order of the compiled updates (``_kernel.l1_step2``, ``_kernel.l1_step_n``)."""
    acc = 0.0
    for x, y in zip(a, v, strict=True):
        acc += x * y
    return acc


def _total(v: Sequence[float]) -> float:
    """``Σ v_i`` from 0.0, left to right (see :func:`_dot`)."""
    acc = 0.0
    for x in v:
        acc += x
    return acc


def _in_domain(name: str, values: list[float], axis: str, k: int) -> None:
    """Raise :class:`~rampc.NonFiniteInputError` naming the first value that is NaN, infinite or beyond ``_LIMIT``."""
    for i, v in enumerate(values):
        if not -_LIMIT <= v <= _LIMIT:
            kind = "is not finite" if not math.isfinite(v) else f"is beyond the numeric domain |value| ≤ {_LIMIT:.0e}"
            raise NonFiniteInputError(
                f"{name}[{i}] = {v!r} on axis '{axis}' at step k={k} {kind}; check the sensor/estimator feeding "
                "it. Nothing was updated."
            )


@checked(shapes={"A_m": "n n", "b_m": "n"})
def input_to_state(A_m: Array, b_m: Array, dt: float) -> StateSpace:
    """``H(z) = (zI − A_m)^{-1} b_m`` of (7), all n states as outputs.

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        The closed-loop state matrix.
    b_m : ndarray, shape (n,)
        Input vector.
    dt : float
        Sample time [s].

    Returns
    -------
    StateSpace
        H.
    """
    n = A_m.shape[0]
    return StateSpace(A_m, b_m.reshape(n, 1), np.eye(n), np.zeros((n, 1)), dt)


def one_minus(C: StateSpace) -> StateSpace:
    """``1 − C(z)`` for a SISO ``C``."""
    return StateSpace(C.A, C.B, -C.C, 1.0 - C.D, C.dt)


@checked(shapes={"A_m": "n n", "b_m": "n"})
def g_transfer(A_m: Array, b_m: Array, C: StateSpace) -> StateSpace:
    """``G(z) = H(z)(1 − C(z))`` of (7).

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        The closed-loop state matrix.
    b_m : ndarray, shape (n,)
        Input vector.
    C : StateSpace
        The filter.

    Returns
    -------
    StateSpace
        G with all n states as outputs.
    """
    return input_to_state(A_m, b_m, C.dt) @ one_minus(C)


@dataclass(frozen=True)
class L1Design(ReadOnlyRecord):
    """Offline quantities of one ℓ1 design (everything (6)–(16) need; :func:`design_quantities`).

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        ``A − b_m k_mᵀ`` of (2).
    b_m : ndarray, shape (n,)
        Input vector.
    k_m : ndarray, shape (n,)
        State feedback.
    k_g : float
        Reference gain of (5).
    norm_G : L1NormResult
        The certified ``‖G‖ℓ1`` of (7).
    lambda_theta, lambda_xi : float
        ``λθ = ‖G‖ℓ1 Lθ`` and ``λξ = ‖G‖ℓ1 Lξ`` of (6), (9), (10), rounded upwards (from the upper end of the
        certified ‖G‖ℓ1), so that (6) is tested on an upper bound of λθ.
    """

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
        return bool(self.lambda_theta < 1.0 and np.isfinite(self.lambda_xi))


def _filter_ss(filt: StateSpace | LowPassFilter, dt: float) -> StateSpace:
    ss = filt.state_space() if isinstance(filt, LowPassFilter) else filt
    if not isinstance(ss, StateSpace):
        raise ConfigurationError(f"filter must be a LowPassFilter or a StateSpace; got {type(filt).__name__}")
    if abs(ss.dt - dt) > 1e-12 * max(1.0, dt):
        raise ConfigurationError(f"filter sample time {ss.dt} s differs from the model's {dt} s")
    validate_filter(ss)
    return ss


@checked()
def design_quantities(model: AxisModel, k_m: ArrayLike, filt: StateSpace, params: ParameterBox) -> L1Design:
    """Compute ``A_m``, ``k_g``, ``‖G‖ℓ1``, ``λθ``, ``λξ`` (equations (2), (5), (6), (7)).

    Parameters
    ----------
    model : AxisModel
        The nominal model ``(A, b_m)``.
    k_m : array_like, shape (n,)
        The state feedback (``A_m`` must be Schur).
    filt : StateSpace
        The filter C(z).
    params : ParameterBox
        Θ × Ξ.

    Returns
    -------
    L1Design
        The design quantities.

    Raises
    ------
    DesignConditionError
        ``A_m`` not Schur.
    """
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
        # rounded upwards, so that (6) is tested on an upper bound: L_θ is a sum of n terms (relative error ≤ nε),
        # then one product; L_ξ is exact
        lambda_theta=_up(nG.upper * params.L_theta * (1 + (model.n + 1) * _EPS)),
        lambda_xi=_up(nG.upper * params.L_xi),
    )


@checked()
def bandwidth_scan(
    model: AxisModel,
    k_m: ArrayLike,
    params: ParameterBox,
    bandwidths: ArrayLike | None = None,
    order: int = 1,
) -> list[dict[str, float | bool]]:
    """Which filter bandwidths ω [rad/s] satisfy the ℓ1 condition (6) for this Θ, Ξ.

    λθ need not be monotone in ω, so a grid is scanned rather than bisected.

    Parameters
    ----------
    model : AxisModel
        The axis's nominal model.
    k_m : array_like, shape (n,)
        The state feedback.
    params : ParameterBox
        Θ × Ξ.
    bandwidths : array_like or None
        The grid [rad/s]; default 40 log-spaced values from 0.1 rad/s to 0.9·π/dt.
    order : int, default 1
        The order of the low-pass filter.

    Returns
    -------
    list of dict
        One row per bandwidth: ``bandwidth_rad_s``, ``norm_G_l1``, ``lambda_theta``, ``lambda_xi``,
        ``condition_holds``.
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


@guarded_copies
class L1AdaptiveController:
    """Discrete-time state-feedback ℓ1 adaptive controller for one axis (Section III-A).

    ``u(k) = −k_mᵀ x(k) + u_ℓ1(k)`` with

    * state predictor (3): ``x̂(k+1) = A_m x̂(k) + b_m (u_ℓ1(k) + θ̂ᵀ(k) x(k) + ξ̂(k))``;
    * adaptation law (4): ``ρ̂(k+1) = Proj_{Θ×Ξ}(ρ̂(k) + γ x_ext(k) [η(k) − ρ̂ᵀ(k) x_ext(k)] / (1 + xᵀ(k)x(k)))``
      with ``η(k) = b_0ᵀ (x(k+1) − A_m x(k) − b_m u_ℓ1(k))`` computed from measurements (γ = 1 in the paper);
    * control law (5): ``u_ℓ1(z) = −C(z)(η̂(z) − k_g r(z))``, ``η̂(k) = ρ̂ᵀ(k) x_ext(k)``, C(z) from zero state.

    Parameters
    ----------
    model
        the known part of (1).
    k_m
        feedback gain making ``A_m = A − b_m k_mᵀ`` Schur.
    filt
        C(z), a :class:`~rampc.linear.LowPassFilter` or a strictly proper SISO
        :class:`~rampc.linear.StateSpace` with C(1) = 1.
    params
        Θ × Ξ.
    rho0
        initial estimate ``ρ̂(0) ∈ Θ × Ξ`` (default: the projection of 0).
    adaptation_gain
        γ ∈ (0, 2) scaling the update of (4); 1 is the paper's law.
    require_condition
        refuse a design violating (6) (default True).
    input_limits : (lo, hi) or None
        The limits of the plant input ``u``; when ``u`` saturates, the predictor (3) and C(z) are fed the input
        actually applied (anti-windup, ``docs/theory.md``). None (default): the paper's law exactly.

    Examples
    --------
    >>> import numpy as np
    >>> from rampc.design import QuadrotorDesign
    >>> ctrl = QuadrotorDesign().axes()[0].controller()       # the quadrotor's x axis
    >>> ctrl.reset(np.zeros(2))
    >>> u = ctrl.step(np.zeros(2), 0.5)                        # state [p, v], reference r = 0.5 m
    >>> abs(u) < 1e-12                                        # C(z) is strictly proper: no reaction yet
    True
    >>> ctrl.design.condition_holds                           # the ℓ1-norm condition (6)
    True

    Raises
    ------
    DesignConditionError
        A_m not Schur, (A, b_m) not controllable, C(z) not admissible, or (6) violated.
    """

    @checked(allow_inf=("input_limits",))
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
        input_limits: tuple[float, float] | None = None,
    ) -> None:
        if params.n != model.n:
            raise ConfigurationError(
                f"axis '{model.name}': Θ has {params.n} dimensions but the state has {model.n}"
            )
        if not (0.0 < adaptation_gain < 2.0):
            raise ConfigurationError(f"adaptation_gain must be in (0, 2); got {adaptation_gain}")
        self._guard = CallGuard()  # one call at a time (rampc._guard); a composed controller shares its own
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
        # the run-time constants as Python floats: one step is a few dozen float operations, and numpy's
        # per-call overhead (≈ 1 µs per call) would be most of its cost
        self._n = model.n
        self._c_Am = tuple(tuple(float(v) for v in row) for row in self.design.A_m)
        self._c_b = tuple(float(v) for v in model.b_m)
        self._c_b0 = tuple(float(v) for v in self._b0)
        self._c_km = tuple(float(v) for v in self.design.k_m)
        self._c_kg = float(self.design.k_g)
        self._c_lo = tuple(float(v) for v in params.lower)
        self._c_hi = tuple(float(v) for v in params.upper)
        self._c_Ac = tuple(tuple(float(v) for v in row) for row in self._Ac)
        self._c_Bc = tuple(float(v) for v in self._Bc)
        self._c_Cc = tuple(float(v) for v in self._Cc)
        # saturation-aware ℓ1 (anti-windup): the plant input is limited to [lo, hi]; the predictor and C(z) are fed
        # the input actually applied (see step); without limits the paper's law exactly
        self._input_limits: tuple[float, float] | None = None
        if input_limits is not None:
            lo_u, hi_u = (float(v) for v in input_limits)
            if not (lo_u < hi_u) or np.isnan(lo_u) or np.isnan(hi_u):
                raise ConfigurationError(f"axis '{model.name}': input_limits must be (lo, hi) with lo < hi; got "
                                         f"{input_limits}")
            self._input_limits = (lo_u, hi_u)
        self._cc2 = sum(c * c for c in self._c_Cc)
        # the update is one compiled call (_kernel.l1_step_n; l1_step2 for two states and a first-order C(z), the
        # paper's axes, which a composed controller also updates together) on the state kept in an array (layout:
        # _kernel._l1_new), the constants in another. _s is None only for a copy made to run the Python reference
        # (_step_n on lists; the tests' twin).
        self._fast2 = self._n == 2 and self.filter.n_states == 1
        lim = self._input_limits
        nc = self.filter.n_states
        Am_flat, Ac_flat = (v for row in self._c_Am for v in row), (v for row in self._c_Ac for v in row)
        self._cn = np.array((float(self._n), float(nc), *Am_flat, *self._c_b, *self._c_b0, *self._c_lo, *self._c_hi,
                             *self._c_km, *Ac_flat, *self._c_Bc, *self._c_Cc, self._c_kg, self._gain,
                             0.0 if lim is None else 1.0, *((0.0, 0.0) if lim is None else lim), self._cc2))
        self._s: Array | None = np.zeros(_k.l1_sizes(self._n, nc)[1])
        self._so = 3 * self._n + nc + 1  # the offset of u_ℓ1 in _s (then η̂, k, the saturated steps)
        self.reset(np.zeros(model.n))

    # ------------------------------------------------------------------ design quantities
    @property
    def input_limits(self) -> tuple[float, float] | None:
        """The plant input limits ``(lo, hi)`` of the anti-windup (None: the paper's law); fixed at construction."""
        return self._input_limits

    @property
    def step_function(self) -> Callable[[list[float], float], float]:
        """:meth:`step_floats` resolved once: the specialised two-state update when it applies (a host loop calling
        it directly saves one Python call per sample). It does not take the controller's guard (:meth:`step`
        does): call it from one thread only."""
        if self._s is None:
            return self._step_n
        return self._step2 if self._fast2 else self._step_general

    @property
    def A_m(self) -> Array:
        """``A_m = A − b_m k_mᵀ`` of (2) (a copy)."""
        return self.design.A_m.copy()

    @property
    def b_m(self) -> Array:
        """The input vector ``b_m`` of (1) (a copy)."""
        return self.model.b_m.copy()

    @property
    def k_m(self) -> Array:
        """The state feedback ``k_m`` (a copy)."""
        return self.design.k_m.copy()

    @property
    def k_g(self) -> float:
        """The reference gain ``k_g`` of (5)."""
        return self.design.k_g

    @property
    def ideal_model(self) -> tuple[Array, Array]:
        """``(A_m, b_m k_g)`` of the ideal system (15), as ``(n, n)`` and ``(n, 1)`` arrays: the MPC's model."""
        return self.design.A_m.copy(), (self.model.b_m * self.design.k_g).reshape(-1, 1)

    # ------------------------------------------------------------------ run-time
    @guarded
    def reset(self, x0: ArrayLike, r0: float | None = None) -> None:
        """Start at measured state ``x0``: ``x̂(0) = x0``, ``ρ̂(0) = ρ̂0``, C(z) at zero state (the paper).

        With ``r0`` the filter state starts instead at its equilibrium for the constant input
        ``η̂(0) − k_g r0``, so that ``u_ℓ1(0) = −(η̂(0) − k_g r0)``: a vehicle hovering at ``x0`` with reference
        ``r0`` is not kicked by the filter's start-up (the bounds (12)–(16) assume the zero start).
        """
        x = as_vector("x0", x0, self.model.n)
        _in_domain("x0", x.tolist(), self.model.name, 0)
        w = np.zeros(self.filter.n_states)
        if r0 is not None:
            r0 = real_number(r0, f"axis '{self.model.name}': reset's r0")
            check_finite("r0", r0, f"on axis '{self.model.name}'")
            _in_domain("r0", [float(r0)], self.model.name, 0)
            eta0 = float(self._rho0[:-1] @ x + self._rho0[-1])
            n_c = self.filter.n_states
            rhs = self._Bc * (eta0 - self.design.k_g * float(r0))
            w = np.asarray(np.linalg.solve(np.eye(n_c) - self._Ac, rhs), dtype=float)
        self._sat = 0
        if self._s is not None:  # in place: a composed controller holds this array (ComposedController._l1_S)
            self._s[:] = (*x.tolist(), *self._rho0.tolist(), *w.tolist(), *([0.0] * self._n), 0.0, 0.0, 0.0, 0.0)
            return
        self._x_hat: list[float] = x.tolist()
        self._rho: list[float] = self._rho0.tolist()
        self._w: list[float] = w.tolist()
        self._x_prev: list[float] | None = None
        self._u_l1 = 0.0
        self._k = 0
        self._eta_hat = 0.0

    def _state(self) -> tuple[list[float], list[float], list[float], list[float] | None, float, float, int]:
        """``(x̂, ρ̂, w, x(k−1) or None, u_ℓ1, η̂, k)`` as Python floats, whichever way the state is kept."""
        s = self._s
        if s is None:
            return self._x_hat, self._rho, self._w, self._x_prev, self._u_l1, self._eta_hat, self._k
        v = s.tolist()
        n, o = self._n, self._so
        return (v[0:n], v[n : 2 * n + 1], v[2 * n + 1 : o - n], (v[o - n : o] if v[o + 2] > 0 else None), v[o],
                v[o + 1], int(v[o + 2]))

    def step(self, x: ArrayLike, r: float) -> float:
        """One sample: measured state ``x(k)`` [state units], reference ``r(k)`` → plant input ``u(k)``.

        Raises :class:`~rampc.NonFiniteInputError` (and changes nothing) if ``x`` or ``r`` is NaN, infinite or beyond
        the numeric domain ``|value| ≤ 1e12``, or if the update would overflow; :class:`~rampc.ConcurrentUseError`
        (and changes nothing) while another thread is inside a call on this controller or on the composed
        controller it belongs to.
        """
        # (the checks read nothing the step changes; step_floats takes the guard)
        if type(x) is np.ndarray and (x.dtype is _F8 or x.dtype == _F8) and x.shape == (self._n,):
            xs = x.tolist()
        else:
            xk = real_array(x, f"axis '{self.model.name}': state").ravel()
            if xk.size != self._n:
                raise ConfigurationError(
                    f"axis '{self.model.name}': state must have {self._n} entries; got {xk.size}"
                )
            xs = xk.tolist()
        rf = r if type(r) is float else real_number(r, f"axis '{self.model.name}': reference r")
        return self.step_floats(xs, rf)

    def step_floats(self, xs: list[float], r: float) -> float:
        """:meth:`step` for a state given as a list of ``n`` Python floats (the composed controllers' path).
        Anything else (an array, a list of other values, a reference that is not a float) is refused by
        :meth:`step`'s checks, with the state unchanged; the fast path itself checks nothing it need not."""
        g = self._guard
        if not g.acquire(False) and not g.wait_for_copy():
            raise busy(f"axis '{self.model.name}': L1AdaptiveController's step")
        try:
            return self._step_floats(xs, r)
        finally:
            g.release()

    def _step_floats(self, xs: list[float], r: float) -> float:
        if type(xs) is not list or len(xs) != self._n or type(r) is not float:
            return self.step(xs, r)  # (its checks: a RampcError for anything that is not a real state)
        if self._fast2 and self._s is not None:
            if type(xs[0]) is float and type(xs[1]) is float:
                return self._step2(xs, r)
            return self.step(xs, r)
        if not all([type(v) is float for v in xs]):
            return self.step(xs, r)
        if self._s is None:
            return self._step_n(xs, r)
        return self._step_general(xs, r)

    def _step2(self, xs: list[float], r: float) -> float:
        """:meth:`_step_n` for two states and a first-order filter (the paper's axes): the same operations in the
        same order, compiled (``_kernel.l1_step2``), on the state array ``_s``."""
        code, u = _k.l1_step2(self._cn, self._s, xs[0], xs[1], r, _LIMIT)
        if code:
            self._refuse(code, xs, r)
        return u

    def _snapshot(self) -> Any:
        """The run-time state, for :meth:`_restore` (a composed controller's all-or-nothing step over its axes)."""
        if self._s is not None:
            return self._s.copy()
        return (self._x_hat, self._rho, self._w, self._x_prev, self._u_l1, self._k, self._eta_hat, self._sat)

    def _restore(self, snap: Any) -> None:
        if self._s is not None:
            self._s[:] = snap  # in place: a composed controller holds this array
        else:
            (self._x_hat, self._rho, self._w, self._x_prev, self._u_l1, self._k, self._eta_hat, self._sat) = snap

    def _step_general(self, xs: list[float], r: float) -> float:
        """:meth:`_step_n` for any other axis: the same operations in the same order, compiled
        (``_kernel.l1_step_n``), on the state array ``_s``."""
        code, u = _k.l1_step_n(self._cn, self._s, np.array(xs, dtype=float), r, _LIMIT)
        if code:
            self._refuse(code, xs, r)
        return u

    def _refuse(self, code: int, xs: list[float], r: float) -> None:
        """Raise the error of a refused sample (the kernel's code: 1 outside the numeric domain, 2 overflow)."""
        if code == 1:
            _in_domain("measured state x", xs, self.model.name, self.k)
            _in_domain("reference r", [r], self.model.name, self.k)
        self._overflow(xs, r)

    def _overflow(self, xs: list[float], r: float) -> None:
        raise NonFiniteInputError(
            f"axis '{self.model.name}' at step k={self.k}: the update from x = {xs}, r = {r} overflows "
            "(non-finite predictor, estimate or filter state); the sample was refused and nothing changed"
        )

    def _step_n(self, xs: list[float], r: float) -> float:
        """One step for any state and filter dimension (loops over Python floats)."""
        lim = _LIMIT
        n = self._n
        for v in xs:
            if not -lim <= v <= lim:
                _in_domain("measured state x", xs, self.model.name, self._k)
        if not -lim <= r <= lim:
            _in_domain("reference r", [r], self.model.name, self._k)
        rho = self._rho
        Am, b = self._c_Am, self._c_b
        xp = self._x_prev
        if xp is not None:
            u1 = self._u_l1
            xh = self._x_hat
            eta_prev = rho[n]
            for i in range(n):
                eta_prev += rho[i] * xp[i]
            # predictor (3), advanced with the estimate of the previous step
            s = u1 + eta_prev
            x_hat = [_dot(Am[i], xh) + b[i] * s for i in range(n)]
            # adaptation law (4) with η from measurements, then the orthogonal projection onto Θ×Ξ (a box)
            eta = 0.0
            nrm = 1.0
            for i in range(n):
                pred = b[i] * u1
                for j in range(n):
                    pred += Am[i][j] * xp[j]
                eta += self._c_b0[i] * (xs[i] - pred)
                nrm += xp[i] * xp[i]
            g = self._gain * (eta - eta_prev) / nrm
            lo, hi = self._c_lo, self._c_hi
            rho = [min(max(rho[i] + g * xp[i], lo[i]), hi[i]) for i in range(n)]
            rho.append(min(max(self._rho[n] + g, lo[n]), hi[n]))
        else:
            x_hat = self._x_hat
        # control law (5): strictly proper C(z), so u_ℓ1(k) depends on inputs up to k−1
        eta_hat = rho[n]
        u = 0.0
        for i in range(n):
            eta_hat += rho[i] * xs[i]
            u -= self._c_km[i] * xs[i]
        w = self._w
        u_l1 = 0.0
        for c, v in zip(self._c_Cc, w, strict=True):
            u_l1 -= c * v
        e = eta_hat - self._c_kg * r
        w_new = [_dot(row, w) + bc * e for row, bc in zip(self._c_Ac, self._c_Bc, strict=True)]
        u += u_l1
        sat = False
        if self.input_limits is not None:
            lo_u, hi_u = self.input_limits
            if u < lo_u or u > hi_u:
                # anti-windup: the share of u_ℓ1 that was not applied is removed from the predictor's input
                # (u_ℓ1 := u_applied + k_mᵀx) and from C(z)'s state (conditioning: w_c = w + d·C/‖C‖², so that
                # the filter's output −C·w_c is the applied share), then the filter advances from w_c
                ua = min(max(u, lo_u), hi_u)
                d = u - ua
                u_l1 -= d
                w_c = [v + d * c / self._cc2 for v, c in zip(w, self._c_Cc, strict=True)]
                w_new = [_dot(row, w_c) + bc * e for row, bc in zip(self._c_Ac, self._c_Bc, strict=True)]
                u = ua
                sat = True
        if not math.isfinite(u + eta_hat + _total(x_hat) + _total(w_new)):
            self._overflow(xs, r)
        # commit: the state changes only after every new value is known to be finite
        self._x_hat = x_hat
        self._rho = rho
        self._w = w_new
        self._eta_hat = eta_hat
        self._u_l1 = u_l1
        self._x_prev = xs
        self._k += 1
        self._sat += sat
        return u

    # ------------------------------------------------------------------ readable state (copies)
    @property
    @read_guarded
    def saturated_steps(self) -> int:
        """The steps since the last :meth:`reset` whose input the anti-windup limited (0 without input limits)."""
        return self._sat if self._s is None else int(self._s[self._so + 3])

    @property
    @read_guarded
    def theta_hat(self) -> Array:
        """The current estimate θ̂ (a copy)."""
        return np.array(self._state()[1][:-1])

    @property
    @read_guarded
    def xi_hat(self) -> float:
        """The current estimate ξ̂."""
        return float(self._state()[1][-1])

    @property
    @read_guarded
    def rho_hat(self) -> Array:
        """The current estimates ``ρ̂ = (θ̂, ξ̂)`` (a copy)."""
        return np.array(self._state()[1])

    @property
    @read_guarded
    def x_hat(self) -> Array:
        """Predicted state ``x̂(k)`` of (3) at the last step."""
        return np.array(self._state()[0])

    @property
    @read_guarded
    def u_l1(self) -> float:
        """Adaptive component ``u_ℓ1(k)`` of the last step."""
        return self._state()[4]

    @property
    @read_guarded
    def eta_hat(self) -> float:
        """``η̂(k) = θ̂ᵀx(k) + ξ̂`` of the last step."""
        return self._state()[5]

    @property
    @read_guarded
    def k(self) -> int:
        """Number of steps taken since the last reset."""
        return int(self._s[self._so + 2]) if self._s is not None else self._k

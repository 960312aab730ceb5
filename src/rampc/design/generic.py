"""The controller design of any plant made of independent axes ``x+ = A x + b_m (u + σ)``.

:class:`AxisDesign` is one axis's ℓ1 design (nominal model, state feedback, filter C(z), box Θ × Ξ);
:class:`MPCDesign` the outer MPC's weights and constraints on the stacked ideal models (15);
:class:`ControllerDesign` the whole, validated at construction, with one builder:
``design.build("rampc" | "ampc" | "l1_only" | "mpc_no_l1")`` → :class:`~rampc.closed_loop.ComposedController`.
RAMPC and AMPC built from one design share every weight and constraint; only the MPC differs (tube with
x_0 a decision, tightening by Z, terminal set — or nominal).

Conventions: each axis's states are its output and the output's derivatives (``[p, v]``); the stacked
state is the concatenation in axis order; the MPC's input is one ℓ1 reference per axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from rampc._checked import checked
from rampc._inputs import real_array, real_number
from rampc.adaptive.controller import L1AdaptiveController
from rampc.adaptive.params import AxisModel, ParameterBox
from rampc.closed_loop.controllers import CONTROLLERS, ComposedController
from rampc.config import check_field_types
from rampc.design.checks import _positive
from rampc.errors import ConfigurationError
from rampc.linear.filters import LowPassFilter
from rampc.linear.lti import Array, exact_key, place_poles, zoh
from rampc.sets.polytope import HPolytope
from rampc.sets.zonotope import Zonotope

ControllerKind = Literal["rampc", "ampc", "l1_only", "mpc_no_l1"]


@checked()
def discrete_poles(frequency_rad_s: float, damping: float, dt: float) -> Array:
    """The pair ``s = ω(−ζ ± j√(1−ζ²))`` mapped by ``z = e^{s dt}`` (ζ = 1: ``ω·{−1, −1.1}``, distinct poles).

    Parameters
    ----------
    frequency_rad_s : float
        ω [rad/s].
    damping : float
        ζ in (0, 1].
    dt : float
        The sample time [s].

    Returns
    -------
    ndarray, shape (2,)
        The discrete poles.
    """
    _check_pole_args(frequency_rad_s, damping, dt, "discrete_poles")
    root = np.sqrt(max(0.0, 1 - damping**2))
    if root == 0.0:
        return np.exp(frequency_rad_s * np.array([-1.0, -1.1]) * dt)
    return np.exp(frequency_rad_s * np.array([-damping + 1j * root, -damping - 1j * root]) * dt)


def _check_pole_args(frequency_rad_s: float, damping: float, dt: float, where: str) -> None:
    """Poles inside the unit circle need ω > 0, ζ ∈ (0, 1] and dt > 0 (ζ ≤ 0 would place unstable poles)."""
    if not frequency_rad_s > 0:
        raise ConfigurationError(f"{where}: frequency_rad_s must be > 0; got {frequency_rad_s}")
    if not 0 < damping <= 1:
        raise ConfigurationError(f"{where}: damping must be in (0, 1]; got {damping}")
    if not dt > 0:
        raise ConfigurationError(f"{where}: dt must be > 0 s; got {dt}")


def axis_poles(frequency_rad_s: float, damping: float, n: int, dt: float) -> Array:
    """The discrete poles placed for an axis of ``n`` states: the pair of :func:`discrete_poles` for two states,
    real poles ``−ω (1, 1.1, …)`` mapped by ``z = e^{s dt}`` for other sizes."""
    if n == 2:
        return discrete_poles(frequency_rad_s, damping, dt)  # (its checks)
    _check_pole_args(frequency_rad_s, damping, dt, "axis_poles")
    return np.exp(-frequency_rad_s * (1 + 0.1 * np.arange(n)) * dt)


@dataclass(frozen=True, eq=False)
class AxisDesign:
    """One axis's ℓ1 design: nominal model ``x+ = A x + b_m u``, gain ``k_m`` (``A_m = A − b_m k_mᵀ``), the filter C(z),
    the box Θ × Ξ and the adaptation gain of (4). Validated by building the controller once.

    Parameters
    ----------
    model : AxisModel
        The nominal model.
    k_m : ndarray, shape (n,)
        The state feedback (``A_m`` Schur).
    filter : LowPassFilter
        C(z).
    box : ParameterBox
        Θ × Ξ.
    adaptation_gain : float, default 1.0
        γ of (4), in (0, 2) (1 is the paper's law).
    input_limits : tuple of float or None
        The plant input's limits for the anti-windup (:class:`~rampc.adaptive.L1AdaptiveController`).
    """

    model: AxisModel
    k_m: Array
    filter: LowPassFilter
    box: ParameterBox
    adaptation_gain: float = 1.0
    input_limits: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        check_field_types(self, "AxisDesign")
        self.controller()  # every check of the ℓ1 controller (Schur A_m, shapes, box, filter) at construction

    @classmethod
    def from_continuous(cls, name: str, Ac: ArrayLike, Bc: ArrayLike, dt: float, *, pole_frequency_rad_s: float,
                        pole_damping: float, filter_bandwidth_rad_s: float, theta_min: Sequence[float],
                        theta_max: Sequence[float], xi_min: float, xi_max: float, filter_order: int = 1,
                        adaptation_gain: float = 1.0, state_names: tuple[str, ...] | None = None) -> AxisDesign:
        """From a continuous-time model (zero-order hold at ``dt``), the poles of A_m as ``(ω, ζ)``."""
        _positive("AxisDesign", dt=dt, pole_frequency_rad_s=pole_frequency_rad_s,
                  filter_bandwidth_rad_s=filter_bandwidth_rad_s, pole_damping=pole_damping)
        if pole_damping > 1:
            raise ConfigurationError(f"AxisDesign.pole_damping must be in (0, 1]; got {pole_damping}")
        A, B = zoh(real_array(Ac, "AxisDesign Ac"), real_array(Bc, "AxisDesign Bc").reshape(-1, 1), dt)
        n = A.shape[0]
        c = np.zeros(n)
        c[0] = 1.0
        names = state_names or tuple(f"{name}{i}" for i in range(n))
        model = AxisModel(A, B[:, 0], c, dt, name, names)
        k_m = place_poles(A, model.b_m, axis_poles(pole_frequency_rad_s, pole_damping, n, dt))
        return cls(model, k_m, LowPassFilter(filter_bandwidth_rad_s, dt, filter_order),
                   ParameterBox(real_array(theta_min, "AxisDesign theta_min"),
                                real_array(theta_max, "AxisDesign theta_max"),
                                real_number(xi_min, "AxisDesign xi_min"), real_number(xi_max, "AxisDesign xi_max")),
                   adaptation_gain)

    @property
    def name(self) -> str:
        """The axis name (the model's)."""
        return self.model.name

    def controller(self) -> L1AdaptiveController:
        """A fresh ℓ1 controller of this axis."""
        return L1AdaptiveController(self.model, self.k_m, self.filter, self.box, adaptation_gain=self.adaptation_gain,
                                    input_limits=self.input_limits)


@dataclass(frozen=True, eq=False)
class CommandConstraints:
    """Rows on what the plant is asked to do: ``E c + D x ≤ d``, with ``c`` the plant command of every axis
    (``c_a = −k_mᵀx_a + u_ℓ1,a``, the ℓ1 controller's output) and ``x`` the stacked state.

    The MPC plans with the ideal command ``c_id,a = −k_mᵀx_a + k_g r_a`` of the ideal model (15); the real
    command differs from it by the ℓ1 layer's adaptive share ``c_a − c_id,a``, bounded per axis by ``δ_a``
    (``adaptive_share``: ``"box"`` — :func:`adaptive_share_bound` from Θ × Ξ, the filter and X, a bound that
    holds by construction since the estimates are projected into Θ × Ξ; or ``δ`` given per axis, e.g. the
    share a stated heavier mass needs). The MPC's stage rows are then
    ``E c_id + D x ≤ d − |E| δ`` (:func:`command_stage_constraints`), tightened further by the tube
    (``tube_tightening=False``: not — the rows then hold for the plan only, see
    :class:`~rampc.mpc.StageConstraints`).

    Parameters
    ----------
    E : ndarray, shape (m, n_axes)
        Rows on the commands.
    D : ndarray, shape (m, nx)
        Rows on the stacked state.
    d : ndarray, shape (m,)
        Bounds (finite).
    adaptive_share : "box" or tuple of float
        The per-axis bound δ on the ℓ1 layer's share (see above).
    names : tuple of str
        Labels of the rows.
    tube_tightening : bool, default True
        Tighten the rows by the tube as well (False: on the plan only).
    """

    E: Array
    D: Array
    d: Array
    adaptive_share: str | tuple[float, ...] = "box"
    names: tuple[str, ...] = ()
    tube_tightening: bool = True

    def __post_init__(self) -> None:
        check_field_types(self, "CommandConstraints")
        E = np.atleast_2d(real_array(self.E, "CommandConstraints.E"))
        D = np.atleast_2d(real_array(self.D, "CommandConstraints.D"))
        d = real_array(self.d, "CommandConstraints.d").ravel()
        if E.shape[0] != d.size or D.shape[0] != d.size:
            raise ConfigurationError(f"CommandConstraints: E {E.shape}, D {D.shape}, d ({d.size},) need as many rows")
        if not (np.isfinite(E).all() and np.isfinite(D).all() and np.isfinite(d).all()):
            raise ConfigurationError("CommandConstraints: E, D and d must be finite")
        share = self.adaptive_share
        if isinstance(share, str):
            if share != "box":
                raise ConfigurationError(f"CommandConstraints.adaptive_share must be 'box' or one number ≥ 0 per "
                                         f"axis; got {share!r}")
        else:
            sh = tuple(real_array(share, "CommandConstraints.adaptive_share").ravel().tolist())
            if len(sh) != E.shape[1] or not all(np.isfinite(v) and v >= 0 for v in sh):
                raise ConfigurationError(f"CommandConstraints.adaptive_share must be {E.shape[1]} numbers ≥ 0 (one "
                                         f"per axis); got {list(share)}")
            object.__setattr__(self, "adaptive_share", sh)
        object.__setattr__(self, "E", E)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "d", d)


@checked()
def adaptive_share_bound(axis: AxisDesign | L1AdaptiveController, x_min: ArrayLike, x_max: ArrayLike) -> float:
    """The largest adaptive share ``|u_ℓ1 − k_g r|`` the ℓ1 layer of ``axis`` can add at steady reference, for
    states in the box ``[x_min, x_max]``: ``‖C‖ℓ1 · max |θᵀx + ξ|`` over ``(θ, ξ) ∈ Θ × Ξ`` and the box (exact for
    the maximum: the bilinear terms are independent, each extreme at a corner).

    ``u_ℓ1 = −C(z)(η̂ − k_g r)`` with ``η̂ = θ̂ᵀx + ξ̂`` and the estimates projected into Θ × Ξ, so the bound holds
    for every plant. It leaves out the filter lag on a moving reference, ``(1 − C(z)) k_g r``, which is zero
    for a constant reference and small for a smooth one.

    Parameters
    ----------
    axis : AxisDesign or L1AdaptiveController
        The axis.
    x_min, x_max : array_like, shape (n,)
        The state box (finite).

    Returns
    -------
    float
        δ, in the axis input's unit.
    """
    from rampc.linear.norms import l1_norm

    ctrl = axis.controller() if isinstance(axis, AxisDesign) else axis
    lo, hi = np.asarray(x_min, dtype=float).ravel(), np.asarray(x_max, dtype=float).ravel()
    if lo.size != ctrl.model.n or hi.size != ctrl.model.n or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise ConfigurationError(f"adaptive_share_bound: the state box of axis '{ctrl.model.name}' must have "
                                 f"{ctrl.model.n} finite bounds per side; got {lo.tolist()}, {hi.tolist()}")
    b = ctrl.params
    corners = np.stack([b.theta_min * lo, b.theta_min * hi, b.theta_max * lo, b.theta_max * hi])
    up = corners.max(axis=0).sum() + b.xi_max
    down = corners.min(axis=0).sum() + b.xi_min
    return float(l1_norm(ctrl.filter).upper * max(up, -down))


@checked()
def command_stage_constraints(cc: CommandConstraints, controllers: Sequence[L1AdaptiveController],
                              x_min: ArrayLike, x_max: ArrayLike) -> tuple[Any, Array]:
    """The MPC's :class:`~rampc.mpc.StageConstraints` of ``cc`` on the stacked ideal models, and the per-axis
    adaptive share ``δ`` used: rows ``E(−K_m x + k_g r) + D x ≤ d − |E| δ`` (see :class:`CommandConstraints`).

    Parameters
    ----------
    cc : CommandConstraints
        The rows on the commands.
    controllers : sequence of L1AdaptiveController
        The axes' controllers (their k_m, k_g, Θ × Ξ and filters), in order.
    x_min, x_max : array_like
        The stacked state box (for the worst-case share).

    Returns
    -------
    stage : StageConstraints
        The MPC's rows on (x, r).
    share : ndarray, shape (n_axes,)
        The adaptive share δ used.

    Raises
    ------
    EmptyTightenedSetError
        A row's bound is used up by the adaptive share (named with the numbers).
    """
    from rampc.errors import EmptyTightenedSetError
    from rampc.mpc.core import StageConstraints

    n_ax = len(controllers)
    orders = [c.model.n for c in controllers]
    nx = sum(orders)
    if cc.E.shape[1] != n_ax or cc.D.shape[1] != nx:
        raise ConfigurationError(f"CommandConstraints: E must have {n_ax} columns (axes) and D {nx} (states); got "
                                 f"{cc.E.shape}, {cc.D.shape}")
    lo, hi = np.asarray(x_min, dtype=float).ravel(), np.asarray(x_max, dtype=float).ravel()
    Cx = np.zeros((n_ax, nx))
    Cu = np.zeros((n_ax, n_ax))
    off = 0
    share = np.zeros(n_ax)
    for i, c in enumerate(controllers):
        idx = slice(off, off + orders[i])
        Cx[i, idx] = -c.k_m
        Cu[i, i] = c.k_g
        share[i] = (adaptive_share_bound(c, lo[idx], hi[idx]) if cc.adaptive_share == "box"
                    else float(cc.adaptive_share[i]))
        off += orders[i]
    h = cc.d - np.abs(cc.E) @ share
    names = cc.names or tuple(f"command row {j}" for j in range(cc.d.size))
    # a pair of opposite rows whose bounds cross leaves no command at all
    F, G = cc.E @ Cx + cc.D, cc.E @ Cu
    for j in range(h.size):
        for k in range(j + 1, h.size):
            if np.allclose(cc.E[j], -cc.E[k]) and np.allclose(cc.D[j], -cc.D[k]) and h[j] + h[k] < 0:
                raise EmptyTightenedSetError(
                    f"the command rows '{names[j]}' and '{names[k]}' are used up by the ℓ1 layer's adaptive share "
                    f"δ = {np.round(share, 4).tolist()}: bounds {cc.d[j]:.4g} and {cc.d[k]:.4g} shrink to {h[j]:.4g} "
                    f"and {h[k]:.4g}. Shrink Θ × Ξ, give the share per axis, or relax the limits.")
    return StageConstraints(F, G, h, tuple(names), tighten=cc.tube_tightening), share


@dataclass(frozen=True, eq=False)
class MPCDesign:
    """The outer MPC on the stacked ideal models: ``Q``, ``R``, ``P`` (array, ``"dare"``, or None = Q), the box X
    on the stacked state and U on the references (±inf: unbounded), the ancillary gain ``K`` (None: placed per
    axis at ``ω(−ζ ± j√(1−ζ²))``), the tube's mRPI accuracy and the terminal ingredients.

    Parameters
    ----------
    horizon : int
        N ≥ 1.
    Q, R : ndarray
        Stage weights (nx × nx, nu × nu).
    x_min, x_max : ndarray, shape (nx,)
        The box X (±inf: unbounded).
    u_min, u_max : ndarray, shape (nu,)
        The box U on the references.
    P : ndarray, "dare" or None
        The terminal weight (None: Q).
    K : ndarray or None
        The ancillary gain (None: placed per axis).
    ancillary_frequency_rad_s, ancillary_damping : float
        The poles of ``A + B K`` per axis when K is None.
    terminal_set : str, default "tracking"
        ``"tracking"`` or ``"none"``.
    terminal_lambda : float, default 0.95
        λ of the invariant set for tracking.
    mrpi_epsilon : float, default 2e-3
        The accuracy of Z.
    mrpi_max_generators : int, default 0
        > 0: a certified reduction of Z.
    tube_margin : "auto" or float, default "auto"
        κ of the tube MPC's ``(1 + κ) Z`` (:class:`~rampc.mpc.TubeMPC`; ``"auto"``: derived from the design,
        at least 1e-6; a number in [0, 0.1]; 0: Z as computed).
    on_failure : str, default "hold"
        The failure policy (:class:`~rampc.mpc.LinearMPC`).
    solver : str, default "daqp"
        The QP core.
    constraint_names : tuple of str or None
        Labels of X's rows.
    commands : CommandConstraints or None
        Rows on the plant commands (a command envelope).
    """

    horizon: int
    Q: Array
    R: Array
    x_min: Array
    x_max: Array
    u_min: Array
    u_max: Array
    P: Array | str | None = None
    K: Array | None = None
    ancillary_frequency_rad_s: float = 5.0
    ancillary_damping: float = 0.9
    terminal_set: str = "tracking"
    terminal_lambda: float = 0.95
    mrpi_epsilon: float = 2e-3
    mrpi_max_generators: int = 0
    tube_margin: float | str = "auto"
    on_failure: Literal["raise", "hold", "ancillary", "recover"] = "hold"
    solver: str = "daqp"
    constraint_names: tuple[str, ...] | None = None
    commands: CommandConstraints | None = None

    def __post_init__(self) -> None:
        check_field_types(self, "MPCDesign")
        if self.horizon < 1:
            raise ConfigurationError(f"MPCDesign.horizon must be ≥ 1; got {self.horizon}")
        Q, R = np.atleast_2d(real_array(self.Q, "MPCDesign.Q")), np.atleast_2d(real_array(self.R, "MPCDesign.R"))
        nx, nu = Q.shape[0], R.shape[0]
        if Q.shape != (nx, nx) or R.shape != (nu, nu):
            raise ConfigurationError(f"MPCDesign: Q must be square (nx, nx) and R (nu, nu); got {Q.shape}, {R.shape}")
        b = {}
        for nm, v, n in (("x_min", self.x_min, nx), ("x_max", self.x_max, nx), ("u_min", self.u_min, nu),
                         ("u_max", self.u_max, nu)):
            b[nm] = a = real_array(v, f"MPCDesign.{nm}").ravel()
            if a.size != n or np.isnan(a).any():
                raise ConfigurationError(f"MPCDesign.{nm} must have {n} non-NaN entries; got {a.tolist()}")
        for lo_nm, hi_nm in (("x_min", "x_max"), ("u_min", "u_max")):
            lo, hi = b[lo_nm], b[hi_nm]
            if not np.all(lo < hi):
                i = int(np.flatnonzero(~(lo < hi))[0])
                raise ConfigurationError(f"MPCDesign: {lo_nm}[{i}] = {lo[i]} must be < {hi_nm}[{i}] = {hi[i]}")
        _positive("MPCDesign", ancillary_frequency_rad_s=self.ancillary_frequency_rad_s,
                  mrpi_epsilon=self.mrpi_epsilon)
        if not (0 < self.ancillary_damping <= 1):
            raise ConfigurationError(f"MPCDesign.ancillary_damping must be in (0, 1]; got {self.ancillary_damping}")
        from rampc.mpc.tube import check_tube_margin

        check_tube_margin(self.tube_margin, "MPCDesign.tube_margin")

    @property
    def nx(self) -> int:
        """The state dimension (of Q)."""
        return int(np.atleast_2d(self.Q).shape[0])

    def state_set(self) -> HPolytope:
        """X as a polytope (only the finite bounds become rows)."""
        lo, hi = np.asarray(self.x_min, float), np.asarray(self.x_max, float)
        rows, b = [], []
        for i in range(lo.size):
            if np.isfinite(hi[i]):
                e = np.zeros(lo.size)
                e[i] = 1.0
                rows.append(e)
                b.append(hi[i])
        for i in range(lo.size):
            if np.isfinite(lo[i]):
                e = np.zeros(lo.size)
                e[i] = -1.0
                rows.append(e)
                b.append(-lo[i])
        return HPolytope(np.array(rows).reshape(-1, lo.size), np.array(b))


@dataclass(frozen=True, eq=False)
class ControllerDesign:
    """The controller design of any plant made of independent axes: axes (in order), the MPC (None: only
    ``l1_only`` can be built) and Γ, the one-step model-error box of the tube (needed for ``rampc``).

    Parameters
    ----------
    axes : tuple of AxisDesign
        The axes, in the stacked order.
    mpc : MPCDesign or None
        The outer MPC.
    gamma : ndarray or None
        Γ's half-widths, one per stacked state.
    state_names : tuple of str
        Labels of the stacked state.
    filter_start : str, default "equilibrium"
        C(z) at reset: ``"equilibrium"`` (holding the start) or ``"zero"`` (the paper's).

    Examples
    --------
    >>> import numpy as np
    >>> from rampc.design import AxisDesign, ControllerDesign, MPCDesign
    >>> axis = AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], 0.02, pole_frequency_rad_s=3,
    ...     pole_damping=0.85, filter_bandwidth_rad_s=20, theta_min=[-0.1, -0.5], theta_max=[0.1, 0.5],
    ...     xi_min=-1, xi_max=1)
    >>> mpc = MPCDesign(10, np.eye(2), np.eye(1), [-2, -1], [2, 1], [-3], [3])
    >>> ctrl = ControllerDesign((axis,), mpc, np.array([0.002, 0.02])).build("rampc")
    >>> ctrl.reset(np.zeros(2), lambda t: np.array([1.0]))
    >>> cmd = ctrl.step(0.0, np.zeros(2), lambda t: np.array([1.0]))
    >>> cmd.mpc.status.value
    'optimal'
    """

    axes: tuple[AxisDesign, ...]
    mpc: MPCDesign | None = None
    gamma: Array | None = None
    state_names: tuple[str, ...] = field(default=())
    filter_start: str = "equilibrium"

    def __post_init__(self) -> None:
        check_field_types(self, "ControllerDesign")
        if self.filter_start not in ("equilibrium", "zero"):
            raise ConfigurationError(f"ControllerDesign.filter_start must be 'equilibrium' or 'zero'; got "
                                     f"{self.filter_start!r}")
        if not self.axes:
            raise ConfigurationError("ControllerDesign needs at least one axis")
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ConfigurationError(f"ControllerDesign: axis names must be distinct; got {names}")
        dts = {a.model.dt for a in self.axes}
        if len(dts) != 1:
            raise ConfigurationError(f"ControllerDesign: every axis must have the same sample time; got {sorted(dts)}")
        nx = sum(a.model.n for a in self.axes)
        if self.mpc is not None and (self.mpc.nx != nx or np.atleast_2d(self.mpc.R).shape[0] != len(self.axes)):
            raise ConfigurationError(f"ControllerDesign: the MPC's Q is {self.mpc.nx}×{self.mpc.nx} and R "
                                     f"{np.atleast_2d(self.mpc.R).shape[0]}-square; the axes need nx = {nx}, nu = "
                                     f"{len(self.axes)}")
        if self.gamma is not None:
            g = real_array(self.gamma, "ControllerDesign.gamma").ravel()
            if g.size != nx or not (np.isfinite(g).all() and (g > 0).all()):
                raise ConfigurationError(f"ControllerDesign.gamma must be {nx} finite half-widths > 0 (one per "
                                         f"stacked state); got {g.tolist()}")

    @property
    def dt(self) -> float:
        """The sample time [s] (every axis's)."""
        return float(self.axes[0].model.dt)

    @property
    def nx(self) -> int:
        """The stacked state's dimension."""
        return int(sum(a.model.n for a in self.axes))

    @checked()
    def with_gamma(self, gamma: ArrayLike | Zonotope | None) -> ControllerDesign:
        """This design with Γ (half-widths, or a box zonotope centred at 0)."""
        import dataclasses

        return dataclasses.replace(self, gamma=_half_widths(gamma))

    @checked()
    def ideal_model(self, controllers: Sequence[L1AdaptiveController] | None = None) -> tuple[Array, Array]:
        """Block-diagonal ``(A, B)`` of the ideal models (15) of the axes."""
        return stacked_ideal_model(controllers or [a.controller() for a in self.axes])

    @checked()
    def make_mpc(self, kind: Literal["tube", "nominal"], controllers: Sequence[L1AdaptiveController] | None = None,
                 **overrides: Any) -> Any:
        """The outer MPC on the ideal models: ``"tube"`` (needs Γ) or ``"nominal"``, identical weights."""
        if self.mpc is None:
            raise ConfigurationError("this design has no MPC (ControllerDesign.mpc is None): only 'l1_only' can be "
                                     "built")
        return outer_mpc(kind, self.mpc, controllers or [a.controller() for a in self.axes], self.gamma, **overrides)

    @checked()
    def build(self, kind: ControllerKind | str = "rampc") -> ComposedController:
        """A fresh controller; ``rampc`` and ``ampc`` share every weight and constraint, only the MPC differs."""
        if kind not in CONTROLLERS:
            raise ConfigurationError(f"unknown controller {kind!r}; valid: {list(CONTROLLERS)}")
        l1 = {a.name: a.controller() for a in self.axes}
        cs = list(l1.values())
        fs = self.filter_start
        if kind == "rampc":
            return ComposedController(kind, l1, self.make_mpc("tube", cs), adaptive=True, gamma=self.gamma,
                                      filter_start=fs)
        if kind == "ampc":
            return ComposedController(kind, l1, self.make_mpc("nominal", cs), adaptive=True, filter_start=fs)
        if kind == "mpc_no_l1":
            return ComposedController(kind, l1, self.make_mpc("nominal", cs), adaptive=False, filter_start=fs)
        return ComposedController(kind, l1, None, adaptive=True, filter_start=fs)


def _half_widths(gamma: ArrayLike | Zonotope | None) -> Array | None:
    if gamma is None:
        return None
    if isinstance(gamma, Zonotope):
        hi = gamma.interval_hull()[1]
        return np.asarray(hi - gamma.c, dtype=float)
    return np.asarray(gamma, dtype=float).ravel()


def stacked_ideal_model(controllers: Sequence[L1AdaptiveController]) -> tuple[Array, Array]:
    """Block-diagonal ``(A, B)`` of the ideal models (15) of ``controllers`` (in axis order)."""
    mats = [c.ideal_model for c in controllers]
    return _block_diag([m[0] for m in mats]), _block_diag([m[1] for m in mats])


def _block_diag(blocks: Sequence[Array]) -> Array:
    """The 2-D ``blocks`` on the diagonal of a float matrix of zeros (``scipy.linalg.block_diag`` for float
    arrays, the same entries: a copy, no arithmetic)."""
    r = sum(b.shape[0] for b in blocks)
    c = sum(b.shape[1] for b in blocks)
    out = np.zeros((r, c))
    i = j = 0
    for b in blocks:
        out[i : i + b.shape[0], j : j + b.shape[1]] = b
        i, j = i + b.shape[0], j + b.shape[1]
    return out


@checked(shapes={"A": "n n", "B": "n m"})
def ancillary_gain(A: Array, B: Array, orders: Sequence[int], frequency_rad_s: float, damping: float,
                   dt: float) -> Array:
    """The ancillary gain K, block diagonal: per axis, the poles of ``A_a + b_a K_a`` at ``axis_poles`` (the pair
    for two states, real poles otherwise).

    Parameters
    ----------
    A, B : ndarray
        The stacked (block-diagonal) model.
    orders : sequence of int
        The state size of each axis, in order.
    frequency_rad_s, damping : float
        ω and ζ of the poles.
    dt : float
        The sample time [s].

    Returns
    -------
    ndarray, shape (n_axes, nx)
        K (``u = u_0 + K(x − x_0)``).
    """
    K = np.zeros((B.shape[1], A.shape[0]))
    if any(n < 1 for n in orders) or sum(orders) != A.shape[0] or len(orders) != B.shape[1]:
        raise ConfigurationError(f"ancillary_gain: orders {list(orders)} must be ≥ 1, sum to the {A.shape[0]} states "
                                 f"and give one axis per input ({B.shape[1]})")
    _check_pole_args(frequency_rad_s, damping, dt, "ancillary_gain")
    off = 0
    done: dict[tuple[bytes, ...], Array] = {}  # axes with the same model (a vehicle's x and y): placed once
    for i, n in enumerate(orders):
        idx = slice(off, off + n)
        Ai, bi = A[idx, idx], B[idx, i]
        key = exact_key(Ai, bi)
        if key not in done:
            done[key] = place_poles(Ai, bi, axis_poles(frequency_rad_s, damping, n, dt))
        K[i, idx] = -done[key]
        off += n
    return K


@checked()
def outer_mpc(kind: str, m: MPCDesign, controllers: Sequence[L1AdaptiveController],
              gamma: ArrayLike | Zonotope | None,
              **overrides: Any) -> Any:
    """The MPC of ``m`` on the stacked ideal models of ``controllers``.

    Parameters
    ----------
    kind : str
        ``"tube"`` (needs Γ) or ``"nominal"``.
    m : MPCDesign
        Weights and constraints.
    controllers : sequence of L1AdaptiveController
        The axes' ℓ1 controllers (their ideal models (15)).
    gamma : array_like, Zonotope or None
        Γ half-widths (W = box), or W itself.

    Other Parameters
    ----------------
    **overrides
        Replace constructor arguments of the MPC (e.g. ``horizon``).

    Returns
    -------
    TubeMPC or NominalMPC
        The MPC.
    """
    from rampc.mpc.nominal import NominalMPC
    from rampc.mpc.tube import TubeMPC

    A, B = stacked_ideal_model(controllers)
    dt = float(controllers[0].model.dt)
    orders = [c.model.n for c in controllers]
    K = ancillary_gain(A, B, orders, m.ancillary_frequency_rad_s, m.ancillary_damping, dt) if m.K is None \
        else real_array(m.K, "MPCDesign.K")
    P: Any = np.asarray(m.Q, float) if m.P is None else m.P
    common: dict[str, Any] = dict(
        P=P, state_constraints=m.state_set(), constraint_names=list(m.constraint_names) if m.constraint_names
        else None, input_lower=np.asarray(m.u_min, float), input_upper=np.asarray(m.u_max, float), K=K,
        solver=m.solver, on_failure=m.on_failure)
    if m.commands is not None:
        common["stage_constraints"], _ = command_stage_constraints(m.commands, controllers, m.x_min, m.x_max)
    common.update(overrides)
    N = common.pop("horizon", m.horizon)
    Q, R = np.asarray(m.Q, float), np.asarray(m.R, float)
    if kind == "tube":
        if gamma is None:
            raise ConfigurationError("the tube MPC (rampc) needs Γ: characterise it (rampc.bounds.characterize) and "
                                     "pass it as ControllerDesign.gamma / design.with_gamma(Γ)")
        W = gamma if isinstance(gamma, Zonotope) else Zonotope.box(np.asarray(gamma, float))
        return TubeMPC(A, B, Q, R, N, W=W, mrpi_epsilon=m.mrpi_epsilon, max_generators=m.mrpi_max_generators or None,
                       tube_margin=m.tube_margin, terminal_set=m.terminal_set, terminal_lambda=m.terminal_lambda,
                       **common)
    if kind == "nominal":
        return NominalMPC(A, B, Q, R, N, **common)
    raise ConfigurationError(f"unknown MPC kind {kind!r}; valid: ['tube', 'nominal']")

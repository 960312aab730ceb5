"""Tube-based robust MPC (Mayne, Seron, Raković 2005), Section III-B of the paper."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rampc.errors import ConfigurationError
from rampc.linear.lti import as_matrix, dlqr
from rampc.mpc.core import LinearMPC
from rampc.sets.mrpi import MRPIResult, mrpi_outer
from rampc.sets.zonotope import Zonotope

TUBE_MARGIN_MAX = 0.1


def check_tube_margin(value: Any, where: str = "tube_margin") -> float:
    """``value`` as the tube margin κ (a real number in [0, 0.1]: any int or float type, numpy's too, not a bool),
    else a :class:`~rampc.errors.ConfigurationError` naming ``where``."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    v = float(value) if ok else math.nan
    if not (0.0 <= v <= TUBE_MARGIN_MAX):
        raise ConfigurationError(f"{where} must be a number in [0, {TUBE_MARGIN_MAX}] (the relative enlargement of "
                                 f"the tube Z; default 1e-6, 0 for Z as computed); got {value!r}")
    return v


class TubeMPC(LinearMPC):
    """Tube MPC (Mayne, Seron, Raković 2005): nominal initial state ``x_0`` free with ``x(k) ∈ x_0 ⊕ Z``; constraints
    ``X ⊖ Z``, ``U ⊖ KZ`` (21); applied input ``u_0* + K(x(k) − x_0*)``.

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
        A disturbance-invariant set given directly (instead of W).
    K : array_like or None
        The ancillary gain (default: the LQR gain of (A, B, Q, R)).
    mrpi_epsilon : float, default 1e-3
        The accuracy of Z.
    max_generators : int or None
        Reduce Z to at most this many generators per block (certified outer reduction: fewer QP rows).
    tube_margin : float, default 1e-6
        Z computed from W is used enlarged, ``(1 + κ) Z`` with κ = ``tube_margin``: strictly invariant, with a
        margin ``h_{(1+κ)Z}(f) − h_{A_K(1+κ)Z}(f) − h_W(f) = (1 + κ) m_f + κ h_W(f)`` on each facet f (m_f the
        mRPI set's own margin, which can be 0). Plans are verified to within ``ε_p (1 + ‖z‖∞)`` (ε_p = 1e-10), so
        an accepted plan may leave ``x − x_0`` outside the tube by that much; the margin absorbs it at the next
        step instead of carrying the state outside X, where with κ = 0 the next problem can be infeasible by
        as much (1 step in 10⁵ of ``tests/test_terminal.py``'s slow campaign). It costs κ·max_i h_Z(±e_i) of
        tightening (≈ 1e-7 of the quadrotor's 0.1 m tube) and is included in ``epsilon_achieved`` reported
        by :attr:`tube_epsilon`. 0: Z as computed. Not applied to a Z given directly.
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
        tube_margin: float = 1e-6,
        terminal_set: Any = "auto",
        **kwargs: Any,
    ) -> None:
        A2 = as_matrix("A", A)
        B2 = as_matrix("B", B, (A2.shape[0], None))
        if K is None:
            K_lqr, P_dare = dlqr(A2, B2, as_matrix("Q", Q), as_matrix("R", R))
            Kmat = -K_lqr
            P_arg = kwargs.get("P", "dare")
            if isinstance(P_arg, str) and P_arg == "dare":
                kwargs["P"] = P_dare  # the same DARE: not solved again by LinearMPC
        else:
            Kmat = as_matrix("K", K, (B2.shape[1], A2.shape[0]))
        self.tube_margin = check_tube_margin(tube_margin)
        self.mrpi: MRPIResult | None = None
        if Z is None:
            if W is None:
                raise ConfigurationError("TubeMPC needs W (the disturbance set) or Z (an invariant set)")
            self.mrpi = mrpi_outer(A2 + B2 @ Kmat, W, mrpi_epsilon, max_generators=max_generators)
            Z = self.mrpi.Z.scale(1.0 + self.tube_margin) if self.tube_margin else self.mrpi.Z
        else:
            self.tube_margin = 0.0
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

"""Low-pass filters C(z) for the ℓ1 control law (5).

C(z) must be strictly proper, BIBO stable and have unit DC gain C(1) = 1; its state-space realisation
starts at zero. :class:`LowPassFilter` builds the cascade ``((1 − a)/(z − a))^m`` with ``a = exp(−ω dt)``;
:func:`validate_filter` checks any user realisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rampc._checked import check_fields, checked
from rampc.errors import ConfigurationError, DesignConditionError
from rampc.linear.lti import StateSpace, spectral_radius

MAX_FILTER_ORDER = 64
"""The highest order of :class:`LowPassFilter` (sections in series; the paper's filters are first-order)."""


@checked()
def validate_filter(C: StateSpace, tol: float = 1e-9) -> None:
    """Check that C(z) is admissible for the control law (5): SISO, Schur stable, strictly proper, unit DC gain.

    Parameters
    ----------
    C : StateSpace
        The filter.
    tol : float, default 1e-9
        Tolerance of the DC-gain and feed-through checks.

    Raises
    ------
    DesignConditionError
        Naming the property of C(z) that fails.
    """
    if C.n_inputs != 1 or C.n_outputs != 1:
        raise DesignConditionError(
            f"C(z) must be single-input single-output; got {C.n_inputs} inputs, {C.n_outputs} outputs"
        )
    if np.any(np.abs(C.D) > tol):
        raise DesignConditionError(f"C(z) must be strictly proper (D = 0); got D = {C.D.ravel().tolist()}")
    rho = spectral_radius(C.A) if C.n_states else 0.0
    if C.n_states == 0:
        raise DesignConditionError("C(z) must be strictly proper; a static gain is not")
    if rho >= 1.0:
        raise DesignConditionError(f"C(z) must be BIBO stable; its spectral radius is {rho:.6g} ≥ 1")
    dc = float(C.dcgain()[0, 0])
    if abs(dc - 1.0) > 1e-6:
        raise DesignConditionError(f"C(z) must have unit DC gain C(1) = 1; got C(1) = {dc:.9g}")


@dataclass(frozen=True)
class LowPassFilter:
    """``C(z) = ((1 − a)/(z − a))^order`` with ``a = exp(−bandwidth·dt)``.

    Parameters
    ----------
    bandwidth
        corner frequency ω of each section [rad/s], > 0.
    dt
        sample time [s].
    order
        number of identical first-order sections, ≥ 1.
    """

    bandwidth: float
    dt: float
    order: int = 1

    def __post_init__(self) -> None:
        check_fields(self)  # bandwidth and dt finite real numbers, order an integer (stored as Python numbers)
        if not self.bandwidth > 0:
            raise ConfigurationError(f"filter bandwidth must be > 0 rad/s; got {self.bandwidth}")
        if not self.dt > 0:
            raise ConfigurationError(f"filter dt must be > 0 s; got {self.dt}")
        if not 1 <= self.order <= MAX_FILTER_ORDER:
            raise ConfigurationError(f"filter order must be an integer in [1, {MAX_FILTER_ORDER}]; got {self.order}")

    @property
    def pole(self) -> float:
        """The discrete pole ``e^{−ω dt}`` of each first-order section."""
        return float(np.exp(-self.bandwidth * self.dt))

    def state_space(self) -> StateSpace:
        """C(z) as a :class:`~rampc.linear.StateSpace` (unit DC gain, strictly proper)."""
        a = self.pole
        m = int(self.order)
        A = np.diag(np.full(m, a)) + np.diag(np.full(m - 1, 1.0 - a), -1)
        B = np.zeros((m, 1))
        B[0, 0] = 1.0 - a
        Cm = np.zeros((1, m))
        Cm[0, -1] = 1.0
        ss = StateSpace(A, B, Cm, np.zeros((1, 1)), self.dt)
        validate_filter(ss)
        return ss

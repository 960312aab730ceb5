"""Run-time monitor of the model-error set Γ (the tube's premise ``γ(k) ∈ Γ = W``).

Every step, from the measured state, the one-step residual of the ideal model (17),
``γ(k−1) = x(k) − A_m x(k−1) − b_m k_g r(k−1)`` per axis, is compared with the box Γ. The tube MPC's
guarantees (``x − x_0* ∈ Z``, constraint satisfaction) are proved only while every residual stays in Γ; the
monitor does not change the control, it counts and records where the premise failed, so that a run reports it
beside its constraint violations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from rampc import _kernel as _k
from rampc._guard import CallGuard, guarded, guarded_copies, read_guarded
from rampc._inputs import ReadOnlyRecord, read_only, read_only_view, real_array
from rampc.errors import ConfigurationError, check_finite
from rampc.linear.lti import Array


@dataclass(frozen=True)
class GammaCheck(ReadOnlyRecord):
    """One step's check by the Γ monitor.

    Parameters
    ----------
    residual : ndarray, shape (n,)
        The one-step residual ``γ``.
    excess : ndarray, shape (n,)
        ``max(|γ| − Γ, 0)``.
    exceeded : bool
        Whether any component left Γ.
    """

    residual: Array
    excess: Array
    exceeded: bool


@guarded_copies
class GammaMonitor:
    """Counts exceedances of Γ by the one-step residual of ``x+ = A x + B r``.

    Parameters
    ----------
    A, B
        the ideal model (the MPC's model), ``(n, n)`` and ``(n, m)``.
    gamma
        half-widths of the box Γ, ``(n,)``, > 0.
    names
        component names for reports (default ``x0, x1, …``).
    """

    def __init__(self, A: ArrayLike, B: ArrayLike, gamma: ArrayLike, names: tuple[str, ...] | None = None) -> None:
        self._guard = CallGuard()  # one call at a time (rampc._guard); a composed controller shares its own
        self.A = np.atleast_2d(real_array(A, "GammaMonitor: A", copy=True))
        self.B = np.atleast_2d(real_array(B, "GammaMonitor: B", copy=True))
        self._gamma = real_array(gamma, "GammaMonitor: Γ", copy=True).ravel()  # (the kernels': writeable)
        n = self.A.shape[0]
        if self.A.shape != (n, n) or self.B.shape[0] != n or self._gamma.size != n:
            raise ConfigurationError(f"GammaMonitor: A {self.A.shape}, B {self.B.shape} and Γ ({self._gamma.size},) "
                                     "do not match")
        with np.errstate(over="ignore", divide="ignore"):
            inv = 1.0 / self._gamma  # (finite for every half-width ≥ ≈ 5.6e-309: the check's 1/Γ)
        if not (np.isfinite(self._gamma).all() and (self._gamma > 0).all() and np.isfinite(inv).all()):
            raise ConfigurationError(f"GammaMonitor: Γ half-widths must be finite and > 0, with a finite inverse "
                                     f"(≥ 5.6e-309); got {self._gamma.tolist()}")
        read_only(self.A, self.B)  # fixed at construction (the check uses its own product of them, _AB)
        self.gamma = read_only_view(self._gamma)
        """The half-widths of Γ (read-only: fixed at construction)."""
        self.names = names or tuple(f"x{i}" for i in range(n))
        self._AB = np.ascontiguousarray(np.hstack([self.A, self.B]).T)  # (x_prev, r_prev) @ [A B]ᵀ: one product
        self._inv_gamma = inv
        self._nr = self.B.shape[1]
        self._exceedances: Array = np.zeros(n, dtype=np.int64)
        self._max_excess: Array = np.zeros(n)
        self._max_ratio: Array = np.zeros(n)
        self.reset()

    @guarded
    def reset(self) -> None:
        """Forget the previous step and the counts."""
        self.steps = 0
        self.exceeded_steps = 0
        # in place: a composed controller's one-call step holds these arrays (ComposedController._post_table)
        self._exceedances[:] = 0
        self._max_excess[:] = 0.0
        self._max_ratio[:] = 0.0

    def __setstate__(self, state: dict[str, object]) -> None:
        # a copy (pickle, deepcopy): Γ a read-only view of the copy's own Γ again, A and B read-only again
        self.__dict__.update(state)
        read_only(self.A, self.B)
        self.gamma = read_only_view(self._gamma)

    @property
    @read_guarded
    def exceedances(self) -> Array:
        """Per component, the number of checked steps with ``|γ| > Γ`` (a copy: the counts go on)."""
        return self._exceedances.copy()

    @property
    @read_guarded
    def max_excess(self) -> Array:
        """Per component, the largest ``|γ| − Γ`` beyond Γ so far (0 inside; a copy)."""
        return self._max_excess.copy()

    @property
    @read_guarded
    def max_ratio(self) -> Array:
        """Per component, the largest ``|γ|/Γ`` so far (a copy)."""
        return self._max_ratio.copy()

    @guarded
    def check(self, x_prev: Array, r_prev: Array, x: Array) -> GammaCheck:
        """Residual of the step ``x_prev → x`` under ``r_prev``; updates the counts."""
        c = _k.as_kernel_array
        xp, rp, xv = (c(x_prev, "GammaMonitor.check: x_prev").reshape(-1), c(r_prev, "GammaMonitor.check: r_prev")
                      .reshape(-1), c(x, "GammaMonitor.check: x").reshape(-1))
        for name, v in (("x_prev", xp), ("r_prev", rp), ("x", xv)):  # (a NaN residual would count as inside Γ)
            check_finite(name, v, "in GammaMonitor.check")
        return self._check(xp, rp, xv)

    def _check(self, xp: Array, rp: Array, xv: Array) -> GammaCheck:
        """:meth:`check` on contiguous float vectors (the controller's own: no conversions)."""
        n = self.gamma.size
        if xp.size != n or xv.size != n or rp.size != self._nr:
            raise ConfigurationError(f"GammaMonitor.check: x_prev ({xp.size},), r_prev ({rp.size},), x ({xv.size},); "
                                     f"the model needs ({n},), ({self._nr},), ({n},)")
        g, excess = np.empty(n), np.empty(n)
        hit = _k.gamma_check(self._AB, self._gamma, self._inv_gamma, xp, rp, xv, self._max_ratio, self._max_excess,
                             self._exceedances, g, excess)
        read_only(g, excess)  # a record (the composed controller's one-call step passes read-only views)
        return self._record(g, excess, hit)

    def _record(self, g: Array, excess: Array, hit: bool) -> GammaCheck:
        """The counts of a step ``_kernel.gamma_check`` checked into ``g`` and ``excess`` (also called by a
        composed controller whose one-call step ran the check: ``_kernel.control_step``)."""
        self.steps += 1
        if hit:
            self.exceeded_steps += 1
        check = object.__new__(GammaCheck)  # the frozen dataclass without its per-field setattr
        check.__dict__.update(residual=g, excess=excess, exceeded=hit)
        return check

    @property
    @read_guarded
    def rate(self) -> float:
        """Fraction of checked steps with any component outside Γ (NaN before the first check)."""
        return self.exceeded_steps / self.steps if self.steps else float("nan")

    @read_guarded
    def stats(self) -> dict[str, object]:
        """Counts for a report: steps, rate, and per component the exceedances, their rate, the largest excess
        beyond Γ and the largest ``|γ|/Γ``."""
        return {
            "steps": self.steps,
            "gamma_exceedance_rate": self.rate,
            "per_component": {
                n: {"exceedances": int(self._exceedances[i]),
                    "rate": float(self._exceedances[i] / self.steps) if self.steps else float("nan"),
                    "max_excess": float(self._max_excess[i]), "max_ratio": float(self._max_ratio[i])}
                for i, n in enumerate(self.names)
            },
        }

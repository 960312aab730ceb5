"""The composed controllers of the quadrotor experiments (one-method interface: ``step``).

* ``rampc`` — robust adaptive MPC: tube MPC on the ℓ1 ideal model → its input is the reference of the
  per-axis ℓ1 controllers (the paper's proposal);
* ``ampc`` — adaptive MPC: nominal MPC (same cost, weights, constraints; x_0 = measurement, no tightening)
  → ℓ1;
* ``l1_only`` — the ℓ1 controllers alone, the desired position as their reference (no MPC, no constraints);
* ``mpc_no_l1`` — the nominal MPC driving the fixed inner loop ``u = −k_mᵀx + k_g r`` per axis (the ℓ1
  controller without adaptation and filter: exactly the ideal model if the plant were (1) with θ = ξ = 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from rampc.adaptive.controller import L1AdaptiveController
from rampc.closed_loop.monitor import GammaCheck, GammaMonitor
from rampc.errors import ConfigurationError
from rampc.linear.lti import Array
from rampc.mpc.core import LinearMPC, MPCSolution

CONTROLLERS = ("rampc", "ampc", "l1_only", "mpc_no_l1")
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class ControlOutput:
    """``u`` the plant command ``[a_x, a_y, v_z]``; ``r`` the ℓ1/inner-loop references; ``mpc`` the MPC step;
    ``gamma`` the Γ monitor's check of the last step (None without a monitor or on the first step)."""

    u: Array
    r: Array
    mpc: MPCSolution | None
    gamma: GammaCheck | None = None


class ComposedController:
    """An outer MPC (or none) over per-axis inner loops (ℓ1 or fixed)."""

    def __init__(
        self,
        name: str,
        l1: Mapping[str, L1AdaptiveController],
        mpc: LinearMPC | None,
        adaptive: bool,
        gamma: ArrayLike | None = None,
    ) -> None:
        """``gamma``: half-widths of Γ ``(6,)`` (the W of the tube) to monitor every step (see
        :class:`~rampc.closed_loop.monitor.GammaMonitor`); None: no monitor."""
        if name not in CONTROLLERS:
            raise ConfigurationError(f"unknown controller {name!r}; valid: {list(CONTROLLERS)}")
        self.name = name
        self.l1 = dict(l1)
        self._l1_list = tuple(self.l1[a] for a in AXES)
        self.monitor: GammaMonitor | None = None
        if gamma is not None:
            if mpc is not None:
                A, B = mpc.A, mpc.B
            else:
                import scipy.linalg as sla

                A = sla.block_diag(*[c.ideal_model[0] for c in self._l1_list])
                B = sla.block_diag(*[c.ideal_model[1] for c in self._l1_list])
            self.monitor = GammaMonitor(A, B, gamma, ("p_x", "v_x", "p_y", "v_y", "p_z", "v_z"))
        self._prev_xr: tuple[Array, Array] | None = None
        self.mpc = mpc
        self.adaptive = adaptive
        self.last: ControlOutput | None = None

    @property
    def uses_mpc(self) -> bool:
        return self.mpc is not None

    def reset(self, x0: Array) -> None:
        """Start hovering at ``x0``: each ℓ1 filter starts at the equilibrium of holding that position."""
        for i, a in enumerate(AXES):
            xa = x0[2 * i : 2 * i + 2]
            c = self.l1[a]
            c.reset(xa, r0=float(xa[0]))
        if self.mpc is not None:
            self.mpc.reset()
        if self.monitor is not None:
            self.monitor.reset()
        self._prev_xr = None
        self.last = None

    def step(self, x: Array, ref_window: Array, halfplanes: tuple[Array, Array] | None = None) -> ControlOutput:
        """Measured state ``x`` (6,), reference window ``(N+1, 6)`` (row 0 = now) → plant command."""
        sol = None
        if self.mpc is not None:
            sol = self.mpc.solve(x, ref_window, halfplanes=halfplanes)
            r = sol.u
        else:
            # ℓ1 alone: the desired positions are the references
            r = ref_window[0, 0::2].copy()
        xs = np.asarray(x, dtype=float).tolist()
        rs = np.asarray(r, dtype=float).tolist()
        if self.adaptive:
            cx, cy, cz = self._l1_list
            u = np.array([cx.step_floats(xs[0:2], rs[0]), cy.step_floats(xs[2:4], rs[1]),
                          cz.step_floats(xs[4:6], rs[2])])
        else:
            u = np.empty(3)
            for i, c in enumerate(self._l1_list):
                u[i] = float(-c.design.k_m @ x[2 * i : 2 * i + 2] + c.design.k_g * r[i])
        chk = None
        if self.monitor is not None:
            xa = np.asarray(x, dtype=float)
            if self._prev_xr is not None:
                chk = self.monitor.check(self._prev_xr[0], self._prev_xr[1], xa)
            self._prev_xr = (xa.copy(), np.array(rs))
        out = ControlOutput(u, np.array(rs), sol, chk)
        self.last = out
        return out

    def estimates(self) -> Array:
        """``[θ̂_x, ξ̂_x, θ̂_y, ξ̂_y, θ̂_z, ξ̂_z]`` flattened (9 numbers: 2 θ + 1 ξ per axis)."""
        return np.concatenate([self.l1[a].rho_hat for a in AXES])

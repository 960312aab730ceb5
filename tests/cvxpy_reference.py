"""An independent cvxpy formulation of rampc's nominal and tube MPC (test and benchmark use only).

Non-condensed (states are variables, dynamics as equalities), built once with Parameters, so that the
condensing, the least-distance transform and the solver of rampc are checked against a different path.
"""

from __future__ import annotations

import typing

import cvxpy as cp
import numpy as np

from rampc.mpc.core import LinearMPC

_HIGHS_TIGHT = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


def lp_support(c: np.ndarray, G: np.ndarray, row: np.ndarray) -> float:
    """``max rowᵀe over e ∈ c ⊕ G[−1, 1]^p`` by an LP (HiGHS), independent of the closed form Σ|rowᵀg|. HiGHS's
    default tolerances (1e-7) left generators of the quadrotor's tube (many small ones) inside their bounds, off
    by up to 2.4e-7 relative; at 1e-10 it agrees with the closed form to 1e-15 there."""
    from scipy.optimize import linprog

    res = linprog(-(row @ G), bounds=[(-1, 1)] * G.shape[1], method="highs", options=_HIGHS_TIGHT)
    assert res.status == 0, res.message
    return float(-res.fun + row @ c)


class CvxpyMPC:
    HIGH_ACCURACY: typing.ClassVar[dict[str, float]] = dict(
        tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11, tol_ktratio=1e-9, max_iter=400
    )

    def __init__(self, mpc: LinearMPC, solver: str = "CLARABEL", high_accuracy: bool = True) -> None:
        N, nx, nu = mpc.N, mpc.nx, mpc.nu
        self.mpc = mpc
        self.solver = solver
        self.solver_opts = dict(self.HIGH_ACCURACY) if (high_accuracy and solver == "CLARABEL") else {}
        self.x = cp.Parameter(nx)
        self.Xr = cp.Parameter((N + 1, nx))
        self.Ur = cp.Parameter((N, nu))
        self.a = cp.Parameter((N + 1, nx))
        self.b = cp.Parameter(N + 1)
        X = cp.Variable((N + 1, nx))
        U = cp.Variable((N, nu))
        self.X, self.U = X, U
        # whole-horizon (matrix) constraints: a few constraint objects instead of one per stage and row, which
        # halves cvxpy's per-solve overhead (the unpacking of every constraint's dual)
        cons = [X[1:] == X[:-1] @ mpc.A.T + U @ mpc.B.T]
        lo, hi = mpc.input_lower.copy(), mpc.input_upper.copy()
        F, g = mpc.X.F, mpc.X.g.copy()
        if mpc.tube:
            Z = mpc.Z
            KZ = Z.linear_map(mpc.K)
            lo = lo + KZ.support(-np.eye(nu))
            hi = hi - KZ.support(np.eye(nu))
            g = g - Z.support(F)
            HZ = Z.to_hpolytope()
            cons.append(HZ.F @ (self.x - X[0]) <= HZ.g)
            first = 0
        else:
            cons.append(X[0] == self.x)
            first = 1
        for j in range(nu):
            if np.isfinite(hi[j]):
                cons.append(U[:, j] <= hi[j])
            if np.isfinite(lo[j]):
                cons.append(U[:, j] >= lo[j])
        fin = np.isfinite(g)
        Xs = X[first:]
        if fin.any():
            cons.append(Xs @ F[fin].T <= np.tile(g[fin], (N + 1 - first, 1)))
        cons.append(cp.sum(cp.multiply(self.a[first:], Xs), axis=1) <= self.b[first:])
        sc = getattr(mpc, "stage_constraints", None)
        if sc is not None:  # F x_i + G u_i ≤ h on stages 0 … N−1, tightened by an LP support of Z (tube)
            h = sc.h.copy()
            if mpc.tube:
                h = h - np.array([lp_support(mpc.Z.c, mpc.Z.G, row) for row in sc.F + sc.G @ mpc.K])
            fs = np.isfinite(h)
            if fs.any():
                cons.append(X[:-1] @ sc.F[fs].T + U @ sc.G[fs].T <= np.tile(h[fs], (N, 1)))
        # errors as variables keep the problem DPP (a parameter inside quad_form is not)
        Ex = cp.Variable((N + 1, nx))
        Eu = cp.Variable((N, nu))
        cons += [Ex == X - self.Xr, Eu == U - self.Ur]
        # Σ ½ eᵢᵀ Q eᵢ over the stages as ½‖E L‖²_F with Q = L Lᵀ (Q and R are positive definite)
        Lq = np.linalg.cholesky(0.5 * (mpc.Q + mpc.Q.T))
        Lr = np.linalg.cholesky(0.5 * (mpc.R + mpc.R.T))
        cost = 0.5 * cp.sum_squares(Ex[:N] @ Lq) + 0.5 * cp.sum_squares(Eu @ Lr)
        cost += 0.5 * cp.quad_form(Ex[N], 0.5 * (mpc.P + mpc.P.T))
        self.theta = None
        if getattr(mpc, "terminal", None) is not None:  # terminal ingredients for tracking
            ts = mpc.terminal
            self.theta = th = cp.Variable(ts.n_theta)
            Es = cp.Variable(nx)
            cons += [Es == ts.M_x @ th - self.Xr[N], ts.G_x @ X[N] + ts.G_theta @ th <= ts.g]
            cost += 0.5 * cp.quad_form(Es, 0.5 * (mpc.T_offset + mpc.T_offset.T))
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        assert self.prob.is_dpp()

    def solve(self, x, x_ref, u_ref=None, halfplanes=None):
        mpc = self.mpc
        self.x.value = np.asarray(x, dtype=float)
        self.Xr.value = np.asarray(x_ref, dtype=float)
        self.Ur.value = mpc.feedforward(np.asarray(x_ref, dtype=float)) if u_ref is None else np.asarray(u_ref)
        if halfplanes is None:
            self.a.value = np.zeros((mpc.N + 1, mpc.nx))
            self.b.value = np.ones(mpc.N + 1)
        else:
            a = np.asarray(halfplanes[0], dtype=float)
            b = np.asarray(halfplanes[1], dtype=float).copy()
            if mpc.tube:
                b = b - mpc.Z.support(a) * np.any(a != 0, axis=1)
            zero = ~np.any(a != 0, axis=1)
            b[zero] = 1.0
            self.a.value = a
            self.b.value = b
        self.prob.solve(solver=self.solver, **self.solver_opts)
        status = self.prob.status
        if status not in ("optimal",):
            return status, None, None, None, None
        U = self.U.value
        X = self.X.value
        x0 = X[0]
        u = U[0] + mpc.K @ (np.asarray(x) - x0) if mpc.tube else U[0]
        return status, u, x0, U, float(self.prob.value)

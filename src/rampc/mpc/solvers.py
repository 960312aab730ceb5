"""QP backends for ``min ½zᵀHz + fᵀz  s.t.  bl ≤ [A_s; A_d] z ≤ bu`` with a constant Hessian, constant
rows ``A_s`` and a few rows ``A_d`` that change at every solve (the per-stage half-planes).

* ``daqp`` (default): DAQP (dual active-set, MIT licence) on the least-distance form. With ``H = RᵀR`` and
  ``y = R z`` the QP is ``min ½‖y‖² + (R⁻ᵀf)ᵀy`` s.t. ``bl ≤ A R⁻¹ y ≤ bu``: ``A_s R⁻¹`` is computed once, so
  a step costs only the new rows and vector updates. One persistent DAQP workspace; the warm start is the
  previous *successful* solve's active set, passed explicitly (a failed solve resets it).
* ``osqp``: OSQP (ADMM, Apache-2.0) on the same data, warm-started with the previous successful (x, y).

The choice of DAQP is by measurement: ``benchmarks/bench_mpc.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from rampc.errors import ConfigurationError, SolveStatus
from rampc.linear.lti import Array

INF = 1e20

_DAQP_STATUS = {
    1: SolveStatus.OPTIMAL,
    2: SolveStatus.OPTIMAL,  # soft-optimal (no soft constraints are used)
    -1: SolveStatus.INFEASIBLE,
    -4: SolveStatus.ITERATION_LIMIT,
}


@dataclass(frozen=True)
class QPResult:
    status: SolveStatus
    z: Array
    iterations: int
    solver_time_s: float
    message: str


class DAQPBackend:
    name = "daqp"

    def __init__(
        self, H: Array, A_static: Array, n_dynamic: int, iter_limit: int = 2000, primal_tol: float = 1e-9
    ) -> None:
        import daqp

        n = H.shape[0]
        self._n = n
        self._R = sla.cholesky(H, lower=False)  # H = RᵀR
        self._Rinv = sla.solve_triangular(self._R, np.eye(n), lower=False)
        self._ms = A_static.shape[0]
        self._md = int(n_dynamic)
        m = self._ms + self._md
        self._M = np.zeros((m, n))
        self._M[: self._ms] = A_static @ self._Rinv
        self._bu = np.full(m, INF)
        self._bl = np.full(m, -INF)
        self._model = daqp.Model()
        self._model.setup(np.eye(n), np.zeros(n), self._M, self._bu, self._bl)
        s = self._model.settings
        s["iter_limit"] = int(iter_limit)
        s["primal_tol"] = float(primal_tol)  # near-parallel facets of Z make x_0 sensitive to violations
        self._model.settings = s
        self._cold = np.zeros(m, dtype=np.int32)
        self._warm: np.ndarray | None = None
        self._last_lam: Array | None = None

    @property
    def dynamic_transform(self) -> Array:
        """``R⁻¹``: callers may pre-multiply rows that change per solve (``A_d R⁻¹``) to save work."""
        return self._Rinv

    def reset_warm_start(self) -> None:
        self._warm = None

    def set_iteration_limit(self, n: int) -> None:
        s = self._model.settings
        s["iter_limit"] = int(n)
        self._model.settings = s

    def solve(self, f: Array, bl: Array, bu: Array, A_dyn_transformed: Array, warm: bool = True) -> QPResult:
        """``A_dyn_transformed`` is ``A_d R⁻¹`` (see :attr:`dynamic_transform`)."""
        ms = self._ms
        v = self._Rinv.T @ f  # R⁻ᵀ f
        sense = self._warm if (warm and self._warm is not None) else self._cold
        if np.array_equal(self._M[ms:], A_dyn_transformed):  # rows unchanged: skip DAQP's O(m·n) row update
            self._model.update(f=v, bupper=bu, blower=bl, sense=sense)
        else:
            self._M[ms:] = A_dyn_transformed
            self._model.update(f=v, A=self._M, bupper=bu, blower=bl, sense=sense)
        t0 = time.perf_counter()
        y, _fval, flag, info = self._model.solve()
        dt = time.perf_counter() - t0
        status = _DAQP_STATUS.get(int(flag), SolveStatus.SOLVER_ERROR)
        y = np.asarray(y, dtype=float)
        z = self._Rinv @ y if y.size == self._n else np.full(self._n, np.nan)
        if status.ok and not np.all(np.isfinite(z)):
            status = SolveStatus.NON_FINITE
        self._last_lam = np.asarray(info.get("lam", np.zeros(0)), dtype=float)
        return QPResult(status, z, int(info.get("iterations", 0)), dt, f"daqp exitflag {int(flag)}")

    def accept(self, res: QPResult) -> None:
        """Keep the active set of a successful solve for the next warm start (never called on failure)."""
        lam = self._last_lam
        if lam is None or lam.size != self._M.shape[0]:
            self._warm = None
            return
        sense = np.zeros(lam.size, dtype=np.int32)
        sense[lam > 0] = 1  # upper bound active
        sense[lam < 0] = 3  # lower bound active (ACTIVE | LOWER)
        self._warm = sense


class OSQPBackend:
    name = "osqp"

    def __init__(self, H: Array, A_static: Array, n_dynamic: int, eps: float = 1e-7, max_iter: int = 50000) -> None:
        import scipy.sparse as sp

        self._n = H.shape[0]
        self._As = A_static
        self._md = int(n_dynamic)
        self._P = sp.triu(sp.csc_matrix(H), format="csc")
        self._eps, self._max_iter = eps, max_iter
        self._prob: Any = None
        self._warm: tuple[Array, Array] | None = None
        self._Rinv = np.eye(self._n)
        self._sp = sp
        self._last: tuple[Array, Array] | None = None

    @property
    def dynamic_transform(self) -> Array:
        return self._Rinv

    def reset_warm_start(self) -> None:
        self._warm = None

    def set_iteration_limit(self, n: int) -> None:
        self._max_iter = int(n)
        if self._prob is not None:
            self._prob.update_settings(max_iter=int(n))

    def solve(self, f: Array, bl: Array, bu: Array, A_dyn_transformed: Array, warm: bool = True) -> QPResult:
        import osqp

        A = np.vstack([self._As, A_dyn_transformed])
        # dense pattern so that the sparsity structure never changes between solves
        Asp = self._sp.csc_matrix(np.where(A == 0, 1e-300, A))
        l = np.maximum(bl, -INF)
        u = np.minimum(bu, INF)
        if self._prob is None:
            self._prob = osqp.OSQP()
            self._prob.setup(self._P, f, Asp, l, u, eps_abs=self._eps, eps_rel=self._eps, max_iter=self._max_iter,
                             verbose=False, polishing=True, warm_starting=True)
        else:
            self._prob.update(q=f, l=l, u=u, Ax=Asp.data)
        if warm and self._warm is not None:
            self._prob.warm_start(x=self._warm[0], y=self._warm[1])
        t0 = time.perf_counter()
        res = self._prob.solve()
        dt = time.perf_counter() - t0
        text = str(res.info.status).lower()
        if text == "solved":
            status = SolveStatus.OPTIMAL
        elif "primal infeasible" in text:
            status = SolveStatus.INFEASIBLE
        elif "maximum iterations" in text or "inaccurate" in text or "time limit" in text:
            status = SolveStatus.ITERATION_LIMIT  # an inaccurate answer is not applied
        else:
            status = SolveStatus.SOLVER_ERROR
        z = np.asarray(res.x, dtype=float) if res.x is not None else np.full(self._n, np.nan)
        if status.ok and not np.all(np.isfinite(z)):
            status = SolveStatus.NON_FINITE
        y = np.asarray(res.y, dtype=float) if res.y is not None else np.zeros(A.shape[0])
        self._last = (z, y)
        return QPResult(status, z, int(res.info.iter), dt, f"osqp {res.info.status}")

    def accept(self, res: QPResult) -> None:
        if self._last is not None:
            self._warm = (self._last[0].copy(), self._last[1].copy())


def make_backend(name: str, H: Array, A_static: Array, n_dynamic: int) -> DAQPBackend | OSQPBackend:
    if name == "daqp":
        return DAQPBackend(H, A_static, n_dynamic)
    if name == "osqp":
        return OSQPBackend(H, A_static, n_dynamic)
    raise ConfigurationError(f"unknown solver {name!r}; valid: ['daqp', 'osqp']")

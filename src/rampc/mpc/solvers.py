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
    """DAQP on the least-distance form, with exact constraint screening.

    Of the constant rows only ``capacity`` enter DAQP at a time: on a cold start those with the smallest
    normalised slack at the unconstrained optimum ``y = −R⁻ᵀf``; warm, the previous selection (which holds the
    previous active set). After a solve every constant row is checked; violated rows are swapped in and the
    QP is solved again (warm) until none is violated. The result is exactly the optimum of the full QP: it
    is the unique optimum of a relaxation and feasible for the full problem; an infeasible relaxation proves
    the full QP infeasible. DAQP's per-solve row update is O(rows · n), so fewer rows is most of the speed.
    """

    name = "daqp"

    def __init__(
        self,
        H: Array,
        A_static: Array,
        n_dynamic: int,
        iter_limit: int = 2000,
        primal_tol: float = 1e-9,
        capacity: int | None = None,
    ) -> None:
        import daqp

        n = H.shape[0]
        self._n = n
        self._R = sla.cholesky(H, lower=False)  # H = RᵀR
        self._Rinv = sla.solve_triangular(self._R, np.eye(n), lower=False)
        self._Ms = np.ascontiguousarray(A_static @ self._Rinv)
        self._ms = self._Ms.shape[0]
        self._norm = np.maximum(np.linalg.norm(self._Ms, axis=1), 1e-300)
        self._inv_norm = 1.0 / self._norm
        self._tol = 1e-8 * self._norm
        self._md = int(n_dynamic)
        cap = self._ms if capacity is None else min(self._ms, int(capacity))
        self._iter_limit = int(iter_limit)
        self._primal_tol = float(primal_tol)
        self._daqp = daqp
        self._setup(cap)
        self._warm_ok = False
        self._slot_sense = np.zeros(self._cap + self._md, dtype=np.int32)
        self.rounds = 0  # screening rounds of the last solve (1 = no violated row)

    def _setup(self, cap: int) -> None:
        self._cap = cap
        m = cap + self._md
        self._sel = np.arange(cap)
        self._A = np.zeros((m, self._n))
        self._A[:cap] = self._Ms[:cap]
        self._bu = np.full(m, INF)
        self._bl = np.full(m, -INF)
        self._model = self._daqp.Model()
        self._model.setup(np.eye(self._n), np.zeros(self._n), self._A, self._bu, self._bl)
        st = self._model.settings
        st["iter_limit"] = self._iter_limit
        st["primal_tol"] = self._primal_tol  # near-parallel facets of Z make x_0 sensitive to violations
        self._model.settings = st

    @property
    def dynamic_transform(self) -> Array:
        """``R⁻¹``: callers pre-multiply the rows that change per solve (``A_d R⁻¹``)."""
        return self._Rinv

    def reset_warm_start(self) -> None:
        self._warm_ok = False

    def set_iteration_limit(self, n: int) -> None:
        self._iter_limit = int(n)
        st = self._model.settings
        st["iter_limit"] = int(n)
        self._model.settings = st

    def solve(self, f: Array, bl: Array, bu: Array, A_dyn_transformed: Array, warm: bool = True) -> QPResult:
        """Rows of ``bl, bu``: the constant rows then the dynamic ones; ``A_dyn_transformed = A_d R⁻¹``.

        Warm: the previous selection of constant rows and the previous active set are kept (violated rows
        are swapped in after the solve). Cold: the rows nearest to activity at the unconstrained optimum.
        """
        ms, cap, md = self._ms, self._cap, self._md
        v = self._Rinv.T @ f  # R⁻ᵀ f
        use_warm = warm and self._warm_ok
        bls, bus = bl[:ms], bu[:ms]
        A = self._A
        A[cap:] = A_dyn_transformed
        if use_warm:
            sel = self._sel
            sense = self._slot_sense
        else:
            if cap < ms:
                My = self._Ms @ (-v)
                slack = np.minimum(bus - My, My - bls) * self._inv_norm
                sel = np.argpartition(slack, cap - 1)[:cap]
                A[:cap] = self._Ms[sel]
            else:
                sel = self._sel
            sense = np.zeros(cap + md, dtype=np.int32)
        solver_time = 0.0
        iters = 0
        for rnd in range(1, 50):  # noqa: B007  (rnd is reported after the loop)
            self._bl[:cap], self._bu[:cap] = bls[sel], bus[sel]
            self._bl[cap:], self._bu[cap:] = bl[ms:], bu[ms:]
            self._model.update(f=v, A=A, bupper=self._bu, blower=self._bl, sense=sense)
            t0 = time.perf_counter()
            y, _fval, flag, info = self._model.solve()
            solver_time += time.perf_counter() - t0
            iters += int(info.get("iterations", 0))
            status = _DAQP_STATUS.get(int(flag), SolveStatus.SOLVER_ERROR)
            y = np.asarray(y, dtype=float)
            if not status.ok or y.size != self._n or not np.isfinite(y).all():
                if status.ok:
                    status = SolveStatus.NON_FINITE
                self._warm_ok = False
                return QPResult(status, np.full(self._n, np.nan), iters, solver_time, f"daqp exitflag {int(flag)}")
            lam = np.asarray(info["lam"], dtype=float)
            if cap == ms:
                break
            My = self._Ms @ y
            viol = np.flatnonzero(((My - bus) > self._tol) | ((bls - My) > self._tol))
            if viol.size == 0:
                break
            # swap violated rows in for the inactive selected rows with the largest slack (grow if needed)
            sense = _sense_from(lam)
            inactive = np.flatnonzero(lam[:cap] == 0)
            if viol.size > inactive.size:
                active_rows = sel[lam[:cap] != 0]
                self._setup(min(ms, cap + 2 * viol.size + 16))
                cap = self._cap
                A = self._A
                A[cap:] = A_dyn_transformed
                slack_y = np.minimum(bus - My, My - bls) * self._inv_norm
                slack_y[active_rows] = -np.inf
                slack_y[viol] = -np.inf
                new_sel = np.argpartition(slack_y, cap - 1)[:cap]
                full = np.zeros(ms, dtype=np.int32)
                full[sel] = sense[: sel.size]
                sense = np.concatenate([full[new_sel], sense[sel.size :]])
                sel = new_sel
                A[:cap] = self._Ms[sel]
                continue
            slack_sel = np.minimum(bus[sel] - My[sel], My[sel] - bls[sel])[inactive]
            out = inactive[np.argsort(-slack_sel)[: viol.size]]
            sel = sel.copy()
            sel[out] = viol
            sense[out] = 0
            A[out] = self._Ms[viol]
        else:
            self._warm_ok = False
            return QPResult(SolveStatus.SOLVER_ERROR, np.full(self._n, np.nan), iters, solver_time,
                            "daqp: constraint screening did not settle")
        self.rounds = rnd
        self._pending = (sel, lam)
        z = self._Rinv @ y
        return QPResult(status, z, iters, solver_time, f"daqp exitflag {int(flag)}")

    def accept(self, res: QPResult) -> None:
        """Keep the row selection and active set of a successful solve as the next warm start (never called on
        failure)."""
        sel, lam = self._pending
        self._sel = sel
        self._slot_sense = _sense_from(lam)
        self._warm_ok = True


def _sense_from(lam: Array) -> np.ndarray:
    sense = np.zeros(lam.size, dtype=np.int32)
    sense[lam > 0] = 1  # upper bound active
    sense[lam < 0] = 3  # lower bound active (ACTIVE | LOWER)
    return sense


class OSQPBackend:
    name = "osqp"

    def __init__(self, H: Array, A_static: Array, n_dynamic: int, eps: float = 1e-6, max_iter: int = 50000) -> None:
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
                             verbose=False, polishing=False, warm_starting=True)
        else:
            self._prob.update(q=f, l=l, u=u, Ax=Asp.data)
        if warm and self._warm is not None:
            self._prob.warm_start(x=self._warm[0], y=self._warm[1])
        t0 = time.perf_counter()
        res = self._prob.solve(raise_error=False)  # the status is checked below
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


def make_backend(
    name: str, H: Array, A_static: Array, n_dynamic: int, screening_capacity: int | None = None
) -> DAQPBackend | OSQPBackend:
    if name == "daqp":
        return DAQPBackend(H, A_static, n_dynamic, capacity=screening_capacity)
    if name == "osqp":
        return OSQPBackend(H, A_static, n_dynamic)
    raise ConfigurationError(f"unknown solver {name!r}; valid: ['daqp', 'osqp']")

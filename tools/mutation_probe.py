"""Mutation probe of the checks the guarantees rest on: does the suite notice when one of them is broken?

Each mutant is one exact text substitution in ``src/rampc`` that weakens a check: the verification's primal,
dual, complementarity or stationarity term, the switch to all rows after screening, the phase-1 LP's proof of
infeasibility, the numeric domain, the input clip, the ℓ1 update's refusals and projection, the Γ monitor, the
certificates' tolerances, the Recorder's slack, the resets. For each, the working tree's committed state is
checked out into a temporary git worktree, the mutant applied there, and the named test files run (``-x``, two
processes); the mutant is *killed* when a test fails, *survived* when all pass. A surviving mutant is either a
missing test or an equivalent mutant (one that cannot change a result: say which in its ``note``).

A second group (``--group method``) mutates the method itself rather than its checks: the ℓ1 norm and its
certified tail, the bounds (11)–(16), the ℓ1 law (3)–(5) (changed alike in both of its implementations, the
Python reference and the kernel, so that only a test of what the law does can notice), the tightening X ⊖ Z,
U ⊖ KZ and of the mixed rows and half-planes, the ancillary law, the mRPI set and its certificate, the terminal
set, the obstacle's half-planes, Γ's boxes and monitor; a third (``--group report``) what the experiments
report: the reference windows, the tracking error and collisions, the claims' verdicts; a fourth (``--group
design``) what a design and the experiments' world rest on: the any-plant design's poles, output row, command rows
and builder, Γ's characterisation (schedule, excitations, seeds, which box, the (16) reference bound, the
coverage statement), the parameter box's constants, the reference trajectories, the quadrotor simulator. These
three run against the whole default suite.

    python tools/mutation_probe.py                 # the checks' mutants (≈ 35–90 min on 2 cores)
    python tools/mutation_probe.py --group method  # the method's (≈ 75 min)
    python tools/mutation_probe.py --group report  # the experiments' windows, metrics and verdicts
    python tools/mutation_probe.py --group design  # the design, Γ's characterisation, the references, the plant
    python tools/mutation_probe.py --list          # ids, groups, files and notes
    python tools/mutation_probe.py k_dual_off l_finite --out /tmp/mut.json

A mutant whose text no longer occurs exactly once in the source (the code moved on) is reported ``stale`` and
skipped: update its ``old`` text. Not part of the test suite (each mutant recompiles the kernel: ≈ 1 min).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

QP = ("tests/test_qp_differential.py", "tests/test_mpc_faults.py", "tests/test_mpc_step_paths.py",
      "tests/test_kernel.py", "tests/test_mpc.py", "tests/test_stage_constraints.py", "tests/test_terminal.py")
L1 = ("tests/test_l1_controller.py", "tests/test_kernel.py", "tests/test_any_plant.py")
SETS = ("tests/test_sets.py", "tests/test_terminal.py", "tests/test_construction.py")
LOOP = ("tests/test_any_plant.py", "tests/test_kernel.py", "tests/test_l1_controller.py", "tests/test_records.py",
        "tests/test_mpc_faults.py", "tests/test_checked.py", "tests/test_experiments.py",
        "tests/test_tube_validation.py")
K, Q, C = "src/rampc/_kernel.py", "src/rampc/mpc/qp.py", "src/rampc/mpc/core.py"


@dataclass(frozen=True)
class Mutant:
    id: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    note: str = ""
    more: tuple[tuple[str, str, str], ...] = ()  # further (file, old, new) edits of the same mutant
    group: str = "checks"

    def edits(self) -> tuple[tuple[str, str, str], ...]:
        return ((self.file, self.old, self.new), *self.more)


MUTANTS = (
    Mutant("k_primal_and", K, "rep) and primal <= tol_p\n", "rep)\n", QP,
           "the primal term dropped from the check on every row (how DAQP's answers are verified)"),
    Mutant("k_dual_off", K, "wrong = -lam[j] * side[j]", "wrong = 0.0 * lam[j]", QP,
           "no wrong-sign multiplier detected (neither the relative test nor the move)"),
    Mutant("k_dual_move_off", K, "return dual <= dtol and comp <= tol_p and move <= tol_p",
           "return dual <= dtol and comp <= tol_p", QP,
           "a wrong-sign multiplier held to the relative test alone (its row's move not checked)"),
    Mutant("q_ldp_shift_off", Q, "return e if abs(e) > 8 else 0", "return 0", QP,
           "DAQP's unknown not scaled (a cost × 1e12 made it call solvable QPs infeasible)"),
    Mutant("c_hessian_floor", C, "sla.cholesky(H - 1e-12 * float(np.max(np.abs(H))) * np.eye(nz), lower=False)",
           "sla.cholesky(H - 1e-12 * max(1.0, float(np.max(np.abs(H)))) * np.eye(nz), lower=False)", QP,
           "the Hessian's definiteness test with its old floor of 1 (Q, R × 1e-12: 'singular')"),
    Mutant("l_dlqr_no_rescale", "src/rampc/linear/lti.py", "        shift = round(math.log2(peak))\n",
           "        shift = 0\n", ("tests/test_linear.py", *QP),
           "dlqr's weights solved as given at every scale (scipy's P misses the check at × 1e∓12)"),
    Mutant("k_comp_off", K, "return dual <= dtol and comp <= tol_p", "return dual <= dtol", QP,
           "complementarity not checked"),
    Mutant("l_controllable_floor", "src/rampc/linear/lti.py", "s[-1] > tol * s[0])",
           "s[-1] > tol * max(1.0, s[0]))", ("tests/test_linear.py",),
           "the controllability test with its old floor of 1 (a jerk axis at 1 kHz: 'not controllable')"),
    Mutant("l_refgain_absolute", "src/rampc/linear/lti.py", "    if not abs(dc) > 1e-12 * scale:\n",
           "    if not abs(dc) > 1e-12:\n", ("tests/test_linear.py",),
           "the reference gain's DC-gain test absolute again (b_m in other units: 'no DC gain')"),
    Mutant("n_contraction_unchecked", "src/rampc/linear/norms.py",
           "        gamma = max(beta * np.sqrt(max(0.0, 1.0 - 1.0 / lam_max)), verified)\n",
           "        gamma = beta * np.sqrt(max(0.0, 1.0 - 1.0 / lam_max))\n", ("tests/test_linear.py",),
           "the ℓ1 norm's tail contraction taken from the Lyapunov formula, not checked on its P"),
    Mutant("n_rounding_unbounded", "src/rampc/linear/norms.py",
           "    lower = np.maximum(per_out - err, 0.0)\n    per_out = per_out + err\n",
           "    lower = per_out.copy()\n", ("tests/test_linear.py",),
           "the ℓ1 norm's interval without the partial sums' rounding"),
    Mutant("k_ptol_loose", K,
           "    tol_p = ptol * zscale\n    rep[0], rep[1], rep[2], rep[3] = primal / zscale, math.nan, math.nan, "
           "math.nan\n    if primal > tol_p and not complete:",
           "    tol_p = 1e-4 * zscale\n    rep[0], rep[1], rep[2], rep[3] = primal / zscale, math.nan, math.nan, "
           "math.nan\n    if primal > tol_p and not complete:", QP, "the primal tolerance 1e-4 instead of 1e-10"),
    Mutant("k_watched_ptol", K, "    if primal > tol_p:\n        return False, x_ready",
           "    if primal > 1e-4 * zscale:\n        return False, x_ready", QP,
           "equivalent: the watched rows' check is a pre-filter; every candidate it passes is checked on every row"),
    Mutant("q_stat_off", Q, "ok = bool(ok) and stat <= self.stationarity_tol and math.isfinite(stat)",
           "ok = bool(ok)", QP, "stationarity not checked"),
    Mutant("q_no_full_fallback", Q, "            if attempt >= 2 * self._rounds:", "            if False:", QP,
           "screening never switches to all rows (defect 2 of issue 8)"),
    Mutant("q_always_infeasible", Q, "        if tau > tol:\n", "        if True:\n", QP,
           "every DAQP failure on all rows reported infeasible"),
    Mutant("q_tau_zero", Q, "        if tau > tol:\n", "        if tau > 0.0:\n", QP,
           "equivalent in practice: HiGHS reports τ* = 0 below its feasibility tolerance (1e-7), so 0 < τ* ≤ "
           "the verification's tolerance does not occur on data of order 1"),
    Mutant("q_screen_ptol", Q,
           "            tol_p = self.primal_tol * (1.0 + float(np.max(np.abs(zd))))\n"
           "            bad = np.flatnonzero(viol > tol_p)",
           "            tol_p = 1e-3 * (1.0 + float(np.max(np.abs(zd))))\n"
           "            bad = np.flatnonzero(viol > tol_p)", QP,
           "equivalent: a screened answer is verified on every row before it is accepted; only the rounds change"),
    Mutant("q_value_limit", Q, "VALUE_LIMIT = 1e12\n", "VALUE_LIMIT = 1e300\n", QP, "no numeric domain"),
    Mutant("q_fail_guess", Q, "        self._guess = (_EMPTY_I, _EMPTY_I)\n        return QPResult(status, "
           "np.full(self.n, np.nan)", "        return QPResult(status, np.full(self.n, np.nan)", QP,
           "the warm start kept after a failure"),
    Mutant("c_ksr", C, "            if not rho_k < 1.0:", "            if not rho_k < 1.5:", QP,
           "a K with spectral radius up to 1.5 accepted"),
    Mutant("c_psd", C, "    if not definite and not low >= -1e-12 * scale:",
           "    if not definite and not low >= -1e-2 * scale:", QP, "an indefinite weight within 1e-2 accepted"),
    Mutant("c_clip", C, "        u = self._clip_to_u(u)\n        return MPCSolution(", "        return MPCSolution(",
           QP, "a fallback's input not clipped to U"),
    Mutant("c_reset_prev", C, "        self._prev = None\n        self._shift = 0\n        self._fallbacks = 0\n",
           "        self._shift = 0\n        self._fallbacks = 0\n", QP, "reset() keeps the previous plan"),
    Mutant("c_reset_qp", C, "        self.qp.reset()\n        self._prev = None\n", "        self._prev = None\n", QP,
           "reset() keeps the QP core's warm start"),
    Mutant("c_fast_fills", C, "                and qp.fills == self._fills_seen)", ")", QP,
           "the usual call's path taken after the core's buffers were written by another call"),
    Mutant("c_fcode", C, "        if fcode > 0:\n            qp.reset()",
           "        if fcode > 99:\n            qp.reset()", QP, "a half-plane with b = −inf not reported infeasible"),
    Mutant("c_hold_shift", C, "            self._shift = j\n", "", QP, "'hold' does not advance along its plan"),
    Mutant("l_finite", K, "    if not math.isfinite(u + eta_hat + sx + sww):\n        return 2, math.nan",
           "    if False:\n        return 2, math.nan", L1, "an overflowing ℓ1 update applied"),
    Mutant("l_r_nan", K, "    if not abs(r) <= limit:\n        return 1, math.nan",
           "    if abs(r) > limit:\n        return 1, math.nan", L1, "a NaN reference passes the domain test"),
    Mutant("l_proj_lo", K, "            v = c[olo + i] if c[olo + i] > v else v  # (Python",
           "            v = v  # (Python", L1, "the projection (4) without its lower bounds"),
    Mutant("l_nrm", K, "        nrm = 1.0\n        for i in range(n):\n            pred",
           "        nrm = 2.0\n        for i in range(n):\n            pred", L1, "the normaliser of (4) changed"),
    Mutant("l_reset_sat", "src/rampc/adaptive/controller.py", "        self._sat = 0\n        if self._s is not None:",
           "        if self._s is not None:", LOOP, "reset() keeps the saturation count"),
    Mutant("g_gamma", K, "        if e > 0.0:\n            hit = True", "        if e > 1e-3:\n            hit = True",
           LOOP, "the Γ monitor blind below 1e-3"),
    Mutant("m_reset_ratio", "src/rampc/closed_loop/monitor.py", "        self._max_ratio[:] = 0.0\n", "", LOOP,
           "the Γ monitor's reset keeps the largest ratio"),
    Mutant("cc_reset_prev", "src/rampc/closed_loop/controllers.py",
           "        self._prev_xr = None\n        self._t_prev = None\n", "        self._t_prev = None\n", LOOP,
           "a composed controller's reset keeps the previous step (the Γ check's)"),
    Mutant("cc_reset_mpc", "src/rampc/closed_loop/controllers.py",
           "        if self.mpc is not None:\n            self.mpc.reset()\n        if self.monitor",
           "        if self.monitor", LOOP, "a composed controller's reset keeps the MPC's state"),
    Mutant("s_inv_rtol", "src/rampc/sets/mrpi.py", "INVARIANCE_RTOL = 1e-9\n", "INVARIANCE_RTOL = 1e-3\n", SETS,
           "the invariance certificate's tolerance 1e-3 of the offsets"),
    Mutant("s_reduce_abs", "src/rampc/sets/zonotope.py",
           "        keep = norms > tol * float(np.abs(self.G).max(initial=0))", "        keep = norms > tol", SETS,
           "an absolute floor for zero generators"),
    Mutant("s_lp_scale", "src/rampc/sets/polytope.py",
           "    return math.ldexp(1.0, math.frexp(float(v.max()))[1]) if v.size else 1.0", "    return 1.0", SETS,
           "the set LPs on unscaled offsets"),
    Mutant("t_zcert", "src/rampc/mpc/tube.py", "            if not z_margin >= -tol:",
           "            if not z_margin >= -1e3:", SETS, "a given Z with W not certified"),
    Mutant("r_xslack", "src/rampc/closed_loop/simulate.py", "        self._x_slack = 1e-9 * mag",
           "        self._x_slack = 1e-9", ("tests/test_records.py", "tests/test_any_plant.py"),
           "the Recorder's state slack absolute"),
)


ALL = ("tests",)  # the method's and the report's mutants face the whole default suite
N, B, CT = "src/rampc/linear/norms.py", "src/rampc/bounds/theory.py", "src/rampc/adaptive/controller.py"
SP, ZO, PO = "src/rampc/sets/mrpi.py", "src/rampc/sets/zonotope.py", "src/rampc/sets/polytope.py"
TR, EM = "src/rampc/sets/tracking.py", "src/rampc/bounds/empirical.py"


def _in_group(group: str):
    """The constructor of a group's mutants: each faces the whole default suite (:data:`ALL`)."""

    def make(id: str, file: str, old: str, new: str, note: str, *more: tuple[str, str, str]) -> Mutant:
        return Mutant(id, file, old, new, ALL, note, tuple(more), group)

    return make


_method, _report, _design = _in_group("method"), _in_group("report"), _in_group("design")


#: the method itself: the paper's equations, the tube's tightening, the sets, the bounds, the obstacle's half-planes,
#: Γ. Where the ℓ1 law has two implementations (the Python reference and the kernel) a mutant changes both alike:
#: the agreement tests cannot kill it, only a test of what the law does (or of the paper's equations) can.
METHOD = (
    _method("n_abs", N, "vals = np.abs(CA @ S).reshape(block, p, -1)", "vals = (CA @ S).reshape(block, p, -1)",
            "ℓ1 norm: the impulse response summed without absolute values"),
    _method("n_tail", N, "    upper = per_out + tail\n", "    upper = per_out + 0.0 * tail\n",
            "ℓ1 norm: the upper bound without the certified tail"),
    _method("n_gamma", N, "gamma = beta * np.sqrt(max(0.0, 1.0 - 1.0 / lam_max))",
            "gamma = beta * max(0.0, 1.0 - 1.0 / lam_max)",
            "ℓ1 norm: a contraction rate γ too small (tail underestimated)"),
    _method("n_D", N, "    per_out = np.abs(D).sum(axis=1)\n    if n == 0",
            "    per_out = 0.0 * D.sum(axis=1)\n    if n == 0",
            "ℓ1 norm: the feedthrough D left out"),
    _method("b_13", B, "ref_dev = _up(_up(nC / one_minus_lt) * xt)  # (13)", "ref_dev = _up(nC * xt)  # (13)",
            "(13) without its factor 1/(1 − λθ)"),
    _method("b_16_param", B, "parametric=_up(lt * _up(xhat_bound + xt)),", "parametric=_up(lt * xhat_bound),",
            "(16): the parametric term without ‖x̃‖"),
    _method("b_16_dist", B, "        disturbance=lx,\n", "        disturbance=0.0,\n", "(16) without λξ"),
    _method("b_11_x0", B, "ctrl.params.L_xi)) + x_in)", "ctrl.params.L_xi)) + 0.0)",
            "(11) without the initial state's term"),
    _method("b_11_cutoff", B, "        if tail <= sup:\n", "        if True:\n",
            "(11): the free response's supremum cut off after its first state (no tail bound)"),
    _method("b_12_w", B, "x = w * ctrl.params.rho_max", "x = ctrl.params.rho_max", "(12) ignores w"),
    _method("b_12_lyap", B, "lyapunov_lambda_min(ctrl.design.A_m, Rm + np.eye(n))",
            "lyapunov_lambda_min(ctrl.design.A_m, Rm)", "(12): P = A_mᵀPA_m + R instead of + R + I"),
    _method("b_12_uncertified", B, "    return max(lower, q_min), computed\n", "    return computed, computed\n",
            "(12): λmin of scipy's P trusted (not a lower bound for the exact P)"),
    _method("b_kg", B, "nHkgC = _up(abs(d.k_g) * l1_norm(H @ C).upper)", "nHkgC = _up(l1_norm(H @ C).upper)",
            "(11) without |k_g|"),
    _method("L_adapt_sign", CT, "g = self._gain * (eta - eta_prev) / nrm", "g = self._gain * (eta_prev - eta) / nrm",
            "(4): the adaptation's sign flipped (both implementations)",
            (K, "g = gain * (eta - eta_prev) / nrm", "g = gain * (eta_prev - eta) / nrm")),
    _method("L_normaliser", CT, "nrm += xp[i] * xp[i]", "nrm += 0.0 * xp[i]",
            "(4) without its normaliser 1 + xᵀx (both implementations)",
            (K, "nrm += s[sp + i] * s[sp + i]", "nrm += 0.0 * s[sp + i]")),
    _method("L_kg", CT, "e = eta_hat - self._c_kg * r", "e = eta_hat - r", "(5) without k_g (both implementations)",
            (K, "e = eta_hat - kg * r", "e = eta_hat - r")),
    _method("L_predictor", CT, "s = u1 + eta_prev\n", "s = u1\n", "(3): the predictor without θ̂ᵀx + ξ̂ (both)",
            (K, "sm = u1 + eta_prev\n", "sm = u1\n")),
    _method("t_u_lower", C, "lo_t, hi_t = lo + h_lo, hi - h_up", "lo_t, hi_t = lo, hi - h_up",
            "U ⊖ KZ: the lower input bound not tightened"),
    _method("t_x", C, "self.X_t = X.pontryagin_difference(Z, names) if X.F.shape[0] else X", "self.X_t = X",
            "X ⊖ Z: the state constraints not tightened"),
    _method("t_stage_gk", C, "tight = Z.support(sc_in.F + sc_in.G @ self.K)", "tight = Z.support(sc_in.F)",
            "mixed rows tightened by h_Z(F) instead of h_Z(F + GK)"),
    _method("t_halfplane", K, "rhs = b - tube_support(mf, mi, a)", "rhs = b - 0.0 * tube_support(mf, mi, a)",
            "half-planes (obstacles) not tightened by Z"),
    _method("t_ancillary", K, "v += K[i, j] * (x[j] - X[0, j])", "v += K[i, j] * (X[0, j] - x[j])",
            "the ancillary feedback u₀ + K(x − x₀) with its sign flipped"),
    _method("t_support_abs", K, "h[i] += abs(a[i, j]) * colsum[j]", "h[i] += a[i, j] * colsum[j]",
            "the half-planes' tightening h_Z(a) without |a|"),
    _method("t_support_centre", K, "    if mi[M_CENTRED] == 0:\n        h += a @", "    if False:\n        h += a @",
            "the half-planes' tightening ignores Z's centre"),
    _method("z_support", ZO, "h = D @ self.c + np.abs(D @ self.G).sum(axis=1)",
            "h = D @ self.c + (D @ self.G).sum(axis=1)",
            "a zonotope's support without |dᵀg|"),
    _method("p_pontryagin", PO, "g_new = self.g - h", "g_new = self.g - 0.5 * h", "P ⊖ S by half of S's support"),
    _method("s_mrpi_scale", SP, "Z = Zonotope(np.zeros(n), gens / (1.0 - alpha)).reduced()",
            "Z = Zonotope(np.zeros(n), gens).reduced()", "the mRPI set F_s without its factor 1/(1 − α)"),
    _method("s_mrpi_eps", SP, "ok = (al < 1.0) & (al / (1.0 - al) * Ms <= eps)", "ok = (al < 1.0)",
            "the mRPI recursion stops before its accuracy ε is met"),
    _method("s_cert_w", SP, "s_w = np.abs(F @ W.G).sum(axis=1)", "s_w = 0.0 * np.abs(F @ W.G).sum(axis=1)",
            "the invariance certificate without W's generators"),
    _method("s_cert_lo", SP, "return float(min(np.min(m_up, initial=np.inf), np.min(m_lo, initial=np.inf)))",
            "return float(np.min(m_up, initial=np.inf))", "the invariance certificate on one facet of each pair"),
    _method("s_track_inv", TR, "checks = [*zip(G @ Phi, g, strict=True), *zip(H, h, strict=True)]",
            "checks = [*zip(H, h, strict=True)]", "the terminal set's certificate without invariance"),
    _method("s_track_mpi", TR, "            if v <= h[i] + tol * (1.0 + abs(h[i])):\n                continue",
            "            if True:\n                continue", "the terminal set: no rows added by the MPI recursion"),
    _method("o_keep_out", K, "return -(keep_out + (nx_ * cx + ny_ * cy))", "return -(nx_ * cx + ny_ * cy)",
            "the obstacle's half-planes without the keep-out radius"),
    _method("o_shift", K, "q = min(i + 1, k - 1)  # the plan moved", "q = i  # the plan moved",
            "the half-planes at the previous plan not moved one stage on"),
    _method("g_abs", K, "        a = abs(g[i])\n", "        a = g[i]\n", "the Γ monitor: negative residuals ignored"),
    _method("g_input", K, "w += r_prev[j] * AB[nx + j, i]", "w += 0.0 * r_prev[j]",
            "the Γ monitor's residual without the input term B r"),
    _method("e_abs", EM, "v = np.abs(np.asarray(values, dtype=float))", "v = np.asarray(values, dtype=float)",
            "Γ's box from signed residuals"),
    _method("e_residual", EM, "return x[1:] - x[:-1] @ A.T - r @ B.T", "return x[1:] - x[:-1] @ A - r @ B.T",
            "the residual (17) with A transposed"),
)


RF, OB, SI, CL = ("src/rampc/trajectories/reference.py", "src/rampc/closed_loop/obstacles.py",
                  "src/rampc/closed_loop/simulate.py", "src/rampc/experiments/claims.py")

#: what the experiments report: the reference windows the controllers see, the metrics, the claims' verdicts
REPORT = (
    _report("r_window_shift", RF, "out[:-1] = last[2][1:]", "out[:-1] = last[2][:-1]",
            "consecutive windows of a callable or arrays keep the old first row instead of moving on"),
    _report("r_window_table", RF, "return tab[4][j : j + N + 1].copy()", "return tab[4][j + 1 : j + N + 2].copy()",
            "a trajectory's window one row ahead"),
    _report("o_clearance", OB, "return d - self.keep_out_m", "return d - self.radius_m",
            "the clearance without the vehicle's radius (collisions under-reported)"),
    _report("m_collision", SI, 'out["collision"] = bool(np.min(clr) < 0)',
            'out["collision"] = bool(np.min(clr) < -0.05)',
            "a collision counted only 5 cm deep"),
    _report("m_error", SI, "return np.linalg.norm(self.ref[:, cols] - self.x_true[:, cols], axis=1)",
            "return np.abs(self.ref[:, cols] - self.x_true[:, cols]).max(axis=1)",
            "e by the largest coordinate instead of the Euclidean distance"),
    _report("v_p1_paired", CL,
            'wins = _e(row["rampc"]) < _e(row["ampc"]) and (frac is None or frac >= PAIRED_FRACTION)',
            'wins = _e(row["rampc"]) < _e(row["ampc"])', "P1 without the paired-seed requirement"),
    _report("v_p3", CL, 'if r["collisions"] == 0 and a["collisions"] > 0:', 'if r["collisions"] == 0:',
            "P3 reproduced when AMPC does not collide either"),
    _report("v_p4_all", CL, "verdict = REPRODUCED if len(far) == len(ratios) else (PARTLY if far else NOT)",
            "verdict = REPRODUCED if far else NOT", "P4 reproduced on one axis"),
    _report("v_p5_factor", CL, 'r["mpc_no_l1_degradation"] >= DEGRADATION_FACTOR * r["rampc_degradation"]',
            'r["mpc_no_l1_degradation"] >= r["rampc_degradation"]', "P5 without its factor 2"),
)

GE, CH, TL = "src/rampc/design/generic.py", "src/rampc/bounds/characterize.py", "src/rampc/trajectories/library.py"
PQ, DQ, PA = "src/rampc/plants/quadrotor.py", "src/rampc/design/quadrotor.py", "src/rampc/adaptive/params.py"
SK, PP = "src/rampc/plants/stacked.py", "src/rampc/plants/paper.py"


#: the simulator's relative air speed and its y, z accelerations in the model without motors (the motors model
#: repeats the lines after other ones)
_REL = "tmax)\n        rx, ry, rz = s[3] - wind[0], s[4] - wind[1], s[5] - wind[2]\n"
_YZ = ("ay_t = (-T * sr - d1y * ry - d2y * abs(ry) * ry) / m\n"
       "        az_t = (T * cr * cp - d1z * rz - d2z * abs(rz) * rz) / m - G\n        return [s[3]")


#: what a user's design and the experiments' world rest on: the any-plant design (poles, the output row, the
#: command rows' adaptive share, the stacked X, which MPC each controller gets), Γ's characterisation (the step
#: schedule, the excitations, the seeds, the box Γ is taken from, the (16) reference bound, the coverage
#: statement), the parameter box's constants of (7) and (12), the reference trajectories and the quadrotor
#: simulator (drag, wind, mass, the z axis's nominal model).
DESIGN = (
    _design("d_poles_root", GE, "    root = np.sqrt(max(0.0, 1 - damping**2))\n",
            "    root = np.sqrt(max(0.0, 1 - damping))\n", "discrete_poles: the imaginary part √(1 − ζ) for √(1 − ζ²)"),
    _design("d_axis_poles", GE, "np.exp(-frequency_rad_s * (1 + 0.1 * np.arange(n)) * dt)",
            "np.exp(-frequency_rad_s * (1 + 0.1 * np.arange(n)))", "axis_poles for n ≠ 2 without the sample time"),
    _design("d_output_row", GE, "        c[0] = 1.0\n", "        c[-1] = 1.0\n",
            "from_continuous: the output is the last state instead of the first"),
    _design("d_share_xi", GE, "up = corners.max(axis=0).sum() + b.xi_max", "up = corners.max(axis=0).sum()",
            "adaptive_share_bound: the upward share without ξ_max"),
    _design("d_share_filter", GE, "return float(l1_norm(ctrl.filter).upper * max(up, -down))",
            "return float(max(up, -down))", "adaptive_share_bound without ‖C‖ℓ1"),
    _design("d_share_absE", GE, "h = cc.d - np.abs(cc.E) @ share", "h = cc.d - cc.E @ share",
            "command rows tightened by E δ instead of |E| δ"),
    _design("d_cmd_kg", GE, "        Cu[i, i] = c.k_g\n", "        Cu[i, i] = 1.0\n",
            "the ideal command −k_mᵀx + r without k_g"),
    _design("d_state_lo", GE, "                b.append(-lo[i])", "                b.append(lo[i])",
            "MPCDesign.state_set: the lower bounds' sign"),
    _design("d_ampc_adaptive", GE,
            'return ComposedController(kind, l1, self.make_mpc("nominal", cs), adaptive=True, filter_start=fs)',
            'return ComposedController(kind, l1, self.make_mpc("nominal", cs), adaptive=False, filter_start=fs)',
            "the design's AMPC without adaptation (an MPC without ℓ1)"),
    _design("d_rampc_gamma", GE, "adaptive=True, gamma=self.gamma,", "adaptive=True, gamma=None,",
            "the design's RAMPC without Γ (no Γ monitor)"),
    _design("d_anc_cache", GE, "        key = exact_key(Ai, bi)\n", "        key = (bytes(n),)\n",
            "ancillary_gain: axes of one order share the first one's gain"),
    _design("d_tube_eps", GE, "W=W, mrpi_epsilon=m.mrpi_epsilon,", "W=W,", "the tube ignores MPCDesign.mrpi_epsilon"),
    _design("d_terminal_lambda", GE, "terminal_lambda=m.terminal_lambda,", "",
            "the tube ignores MPCDesign.terminal_lambda"),
    _design("d_z_gain", DQ, "        Bc = np.array([[0.0], [1.0 / tau]])", "        Bc = np.array([[0.0], [1.0]])",
            "the quadrotor's z model: v_z → v_z,c with gain 1/τ instead of 1"),
    _design("c_both_signs", CH, "for sign in (1.0, -1.0))", "for sign in (1.0,))",
            "the standard schedule's steps in one direction only"),
    _design("c_step_at", CH, "refs[int(self.at_s / dt) :, self.axis] += self.amplitude",
            "refs[:, self.axis] += self.amplitude", "a step test's step at t = 0 instead of at_s"),
    _design("c_ramp", CH, "ramp = np.clip(t / self.ramp_s, 0, 1)[:, None] if self.ramp_s > 0 else np.ones((T, 1))",
            "ramp = np.ones((T, 1))", "the excitations without their ramp-in"),
    _design("c_rmax_exc", CH, "        seed += 1\n        r_max = np.maximum(r_max, np.max(np.abs(refs), axis=0))\n",
            "        seed += 1\n", "(16)'s reference bound without the excitations' references"),
    _design("c_seed_steps", CH, "        seed += 1\n        i, a = st.axis", "        i, a = st.axis",
            "every step test on the plant of one seed"),
    _design("c_method", CH, 'box = self.residual[axis] if self.method == "residual" else self.step_deviation[axis]',
            "box = self.residual[axis]", "Γ from the residual box whatever the method"),
    _design("c_ref_bound_axis", CH, "float(reference_bounds[i])", "float(reference_bounds[0])",
            "(16) of every axis for the first axis's reference bound"),
    _design("c_dev_margin", CH, "deviation_box(steps_x[a], steps_r[a], A, B, plan.margin)",
            "deviation_box(steps_x[a], steps_r[a], A, B, 1.0)", "the step-deviation box without the margin"),
    _design("c_cov_components", CH, "coverage_statement(resid[a].samples, c.model.n,",
            "coverage_statement(resid[a].samples, 1,", "the coverage statement for one component per axis"),
    _design("c_runs_ceil", CH, "excitation_runs = max(1, int(np.ceil(required_samples(",
            "excitation_runs = max(1, int(np.floor(required_samples(",
            "too few excitation runs for the coverage target (floor)"),
    _design("c_flight_box", CH, "        r_runs.append(r[:-1])\n", "        r_runs.append(r[1:])\n",
            "flight_residual_box: the reference of the next step instead of the one applied"),
    _design("p_stack_unchecked", SK, '        check_finite("StackedPlant.step command", u)\n', "",
            "StackedPlant steps its parts before the whole command is checked"),
    _design("p_box_unchecked", PP, "        if box is None or box.contains(np.append(th, xi)):\n",
            "        if True:\n", "PaperPlant does not check θ, ξ against its box"),
    _design("e_required", EM, "return int(np.ceil(np.log(beta / components) / np.log1p(-epsilon)))",
            "return int(np.ceil(np.log(beta) / np.log1p(-epsilon)))", "required_samples without the union bound"),
    _design("e_confidence", EM, "beta = float(min(1.0, components * (1.0 - epsilon) ** samples))",
            "beta = float(min(1.0, (1.0 - epsilon) ** samples))", "the coverage confidence without the union bound"),
    _design("e_ideal_from", EM, "devs = [x - ideal_response(x[0], r, A, B)",
            "devs = [x - ideal_response(0 * x[0], r, A, B)",
            "the paper's step deviation: the ideal model from 0 instead of the run's start"),
    _design("a_L_theta", PA, "return float(np.sum(np.maximum(np.abs(self.theta_min), np.abs(self.theta_max))))",
            "return float(np.max(np.maximum(np.abs(self.theta_min), np.abs(self.theta_max))))",
            "L_θ of (7) by the largest entry instead of the 1-norm"),
    _design("a_rho_max", PA, "return float(4.0 * np.sum(np.maximum(self.lower**2, self.upper**2)))",
            "return float(np.sum(np.maximum(self.lower**2, self.upper**2)))", "ρ_max of (12) without its 4"),
    _design("w_accel_chain", TL, "a = ddp * (sd**2)[:, None] + dp * sdd[:, None]", "a = ddp * (sd**2)[:, None]",
            "the reference's acceleration without the ramp's s̈ term"),
    _design("w_window_hold", TL, "        out[t > self.duration_s + 1e-9, 1::2] = 0.0\n", "",
            "a window past the trajectory's end keeps the end's velocity"),
    _design("q_drag_x", PQ, _REL + "        ax_t = (T * cr * sp - d1x", _REL + "        ax_t = (T * cr * sp + d1x",
            "the simulator's linear x drag pushes (no motors model)"),
    _design("q_wind_dir", PQ, _REL, _REL.replace(" - wind", " + wind"),
            "the wind blows the other way (no motors model)"),
    _design("q_mass", PQ, _YZ, _YZ.replace(") / m\n", ") / m_nom\n").replace(") / m - G", ") / m_nom - G"),
            "y and z accelerate with the nominal mass, not the true one (no motors model)"),
)


def run(mutants: list[Mutant], out: Path | None) -> int:
    results = []
    with tempfile.TemporaryDirectory(prefix="rampc_mut_") as tmp:
        wt = Path(tmp) / "wt"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(wt), "HEAD"], check=True)
        try:
            for m in mutants:
                subprocess.run(["git", "-C", str(wt), "checkout", "-q", "--", "src"], check=True)
                counts = [((wt / f).read_text().count(old), f) for f, old, _ in m.edits()]
                if any(c != 1 for c, _ in counts):
                    results.append({"id": m.id, "verdict": "stale", "seconds": 0, "failed": []})
                    print(f"{m.id:22s} stale (its text occurs {counts} times)", flush=True)
                    continue
                for f, old, new in m.edits():
                    (wt / f).write_text((wt / f).read_text().replace(old, new))
                # the kernel's compiled code is cached by its source's stamp: a mutant of the kernel compiles it
                # afresh; the others share one cache (the kernel as committed, recompiled once after a kernel mutant)
                kernel = any(f == K for f, _, _ in m.edits())
                env = dict(os.environ, PYTHONPATH=str(wt / "src"),
                           NUMBA_CACHE_DIR=str(Path(tmp) / (f"nb_{m.id}" if kernel else "nb_shared")))
                t0 = time.perf_counter()
                r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-n", "2",
                                    "--dist", "loadfile", *m.tests], cwd=wt, env=env, capture_output=True,
                                   text=True)
                lines = (r.stdout + r.stderr).splitlines()
                failed = [ln for ln in lines if ln.startswith(("FAILED", "ERROR"))]
                # pytest: 0 all passed, 1 failures; with -x under xdist an early stop is 2 (interrupted)
                verdict = "survived" if r.returncode == 0 else ("killed" if failed else f"error (rc {r.returncode})")
                dt = time.perf_counter() - t0
                results.append({"id": m.id, "verdict": verdict, "seconds": round(dt), "failed": failed[:3],
                                "note": m.note})
                print(f"{m.id:22s} {verdict:9s} {dt:5.0f} s  {failed[0] if failed else m.note}", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)], check=False)
    survived = [r["id"] for r in results if r["verdict"] == "survived"]
    print(f"{sum(r['verdict'] == 'killed' for r in results)} killed, {len(survived)} survived"
          + (f": {', '.join(survived)}" if survived else ""))
    if out is not None:
        out.write_text(json.dumps(results, indent=1) + "\n")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("ids", nargs="*", help="mutant ids (default: those of --group)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--out", type=Path, help="write the results as JSON")
    ap.add_argument("--group", choices=("checks", "method", "report", "design", "all"), default="checks",
                    help="without ids: the checks' mutants (default), the method's, the report's, the design's, or all")
    a = ap.parse_args()
    everyone = (*MUTANTS, *METHOD, *REPORT, *DESIGN)
    if a.list:
        for m in everyone:
            print(f"{m.id:22s} {m.group:7s} {m.file:40s} {m.note}")
        return 0
    known = {m.id: m for m in everyone}
    unknown = [i for i in a.ids if i not in known]
    if unknown:
        ap.error(f"unknown mutant ids {unknown}; --list shows them")
    chosen = [known[i] for i in a.ids] if a.ids else [m for m in everyone if a.group in (m.group, "all")]
    return run(chosen, a.out)


if __name__ == "__main__":
    raise SystemExit(main())

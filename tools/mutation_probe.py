"""Mutation probe of the checks the guarantees rest on: does the suite notice when one of them is broken?

Each mutant is one exact text substitution in ``src/rampc`` that weakens a check: the verification's primal,
dual, complementarity or stationarity term, the switch to all rows after screening, the phase-1 LP's proof of
infeasibility, the numeric domain, the input clip, the ℓ1 update's refusals and projection, the Γ monitor, the
certificates' tolerances, the Recorder's slack, the resets. For each, the working tree's committed state is
checked out into a temporary git worktree, the mutant applied there, and the named test files run (``-x``, two
processes); the mutant is *killed* when a test fails, *survived* when all pass. A surviving mutant is either a
missing test or an equivalent mutant (one that cannot change a result: say which in its ``note``).

    python tools/mutation_probe.py                 # every mutant (≈ 35 min on 2 cores)
    python tools/mutation_probe.py --list          # ids, files and notes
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


MUTANTS = (
    Mutant("k_primal_and", K, "rep) and primal <= tol_p\n", "rep)\n", QP,
           "the primal term dropped from the check on every row (how DAQP's answers are verified)"),
    Mutant("k_dual_off", K, "dual = max(dual, -lam[j] * side[j])", "dual = max(dual, 0.0 * lam[j])", QP,
           "no wrong-sign multiplier detected"),
    Mutant("k_comp_off", K, "return dual <= dtol and comp <= tol_p", "return dual <= dtol", QP,
           "complementarity not checked"),
    Mutant("k_ptol_loose", K,
           "    tol_p = ptol * zscale\n    rep[0], rep[1], rep[2] = primal / zscale, math.nan, math.nan\n"
           "    if primal > tol_p and not complete:",
           "    tol_p = 1e-4 * zscale\n    rep[0], rep[1], rep[2] = primal / zscale, math.nan, math.nan\n"
           "    if primal > tol_p and not complete:", QP, "the primal tolerance 1e-4 instead of 1e-10"),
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


def run(mutants: list[Mutant], out: Path | None) -> int:
    results = []
    with tempfile.TemporaryDirectory(prefix="rampc_mut_") as tmp:
        wt = Path(tmp) / "wt"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(wt), "HEAD"], check=True)
        try:
            for m in mutants:
                subprocess.run(["git", "-C", str(wt), "checkout", "-q", "--", "src"], check=True)
                p = wt / m.file
                src = p.read_text()
                if src.count(m.old) != 1:
                    results.append({"id": m.id, "verdict": "stale", "seconds": 0, "failed": []})
                    print(f"{m.id:22s} stale (its text occurs {src.count(m.old)} times)", flush=True)
                    continue
                p.write_text(src.replace(m.old, m.new))
                env = dict(os.environ, PYTHONPATH=str(wt / "src"), NUMBA_CACHE_DIR=str(Path(tmp) / f"nb_{m.id}"))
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
    ap.add_argument("ids", nargs="*", help="mutant ids (default: all)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--out", type=Path, help="write the results as JSON")
    a = ap.parse_args()
    if a.list:
        for m in MUTANTS:
            print(f"{m.id:22s} {m.file:40s} {m.note}")
        return 0
    known = {m.id: m for m in MUTANTS}
    unknown = [i for i in a.ids if i not in known]
    if unknown:
        ap.error(f"unknown mutant ids {unknown}; --list shows them")
    return run([known[i] for i in a.ids] if a.ids else list(MUTANTS), a.out)


if __name__ == "__main__":
    raise SystemExit(main())

"""Scale fuzz of the MPC's QP core: the same problem in other units or with its cost scaled must give the same
answers.

Each random object (the differential test's models, ``tests/test_qp_differential.py``: tube or nominal, 2
states, stable or unstable, boxes, screening capacities, terminal set or none) is built twice: as drawn, and
with the states in units ``S`` times smaller (``x' = S x``: ``B' = S B``, ``Q' = Q/S²``, X, W, ε of the mRPI set,
the references, the measurements and the half-planes' offsets times S) and the cost times ``c`` (``Q, R → cQ,
cR``). Both are reused over one sequence of problems (warm starts, half-planes, resets), and each problem's
status, applied input u and tube x_0 (over S) are compared: a *mismatch* is a different status or a difference
beyond 1e-6 (relative to 1 + the largest entry). A change of units or of the cost's scale poses the same QP,
so mismatches are the core's (or the design's) scale dependence.

``--tube-margin`` fixes κ (a number) instead of deriving it (``"auto"``): the derived κ grows with ‖z‖∞, so in
other units it is another tube (by design, ``docs/troubleshooting.md``, "Scales of the weights and of the units").

    python tools/scale_fuzz.py --cost 1e-9                      # cost × 1e-9, 8 objects × 150 problems
    python tools/scale_fuzz.py --units 1000 --tube-margin 1e-6  # states in mm instead of m
    python tools/scale_fuzz.py --units 1e-3 --cost 1e12 --seed 3 --objects 20

Prints one line per object (its draw, the statuses it saw, its mismatches) and the total; exits 1 when any
object mismatched. Not part of the test suite (≈ 1 s per object); the sequences it found are
(``test_a_scaled_cost_gives_the_same_plans``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import test_qp_differential as T
from rampc import NominalMPC, TubeMPC
from rampc.errors import ConfigurationError, DesignConditionError, SetComputationError
from rampc.sets import HPolytope, Zonotope


def build(kind: str, model: dict, S: float, c: float, kappa: float | str):
    """The object of ``model`` with its states in units S times smaller and its cost times c."""
    m = model
    kw = dict(state_constraints=HPolytope.box(S * m["lo"], S * m["hi"]), input_lower=m["ulo"],
              input_upper=m["uhi"], on_failure="raise", screening_capacity=m["capacity"])
    A, B, Q, R = m["A"], S * m["B"], c * m["Q"] / S**2, c * m["R"]
    if kind == "tube":
        return TubeMPC(A, B, Q, R, m["N"], W=Zonotope.box(S * m["W"]), mrpi_epsilon=1e-3 * S,
                       terminal_set=m["terminal"], tube_margin=kappa, **kw)
    return NominalMPC(A, B, Q, R, m["N"], **kw)


def run_object(draw: dict, S: float, c: float, kappa: float | str, n_problems: int):
    """One object and its scaled twin over one sequence: ``(counts, mismatches)``, or None without a model
    (no tube, no LQR or no terminal set for 20 draws)."""
    rng = np.random.default_rng(draw["seed"])
    nx, nu, N = 2, draw["nu"], draw["N"]
    for _ in range(20):
        A, B = T._random_model(rng, nx, nu, draw["unstable"])
        model = dict(A=A, B=B, Q=np.diag(rng.uniform(0.5, 10.0, nx)), R=np.diag(rng.uniform(0.1, 2.0, nu)),
                     hi=rng.uniform(2.0, 5.0, nx), lo=-rng.uniform(2.0, 5.0, nx), ulo=-rng.uniform(1.0, 4.0, nu),
                     uhi=rng.uniform(1.0, 4.0, nu), W=rng.uniform(0.005, 0.04, nx), N=N,
                     capacity=draw["capacity"], terminal=draw["terminal"])
        try:
            base = build(draw["kind"], model, 1.0, 1.0, kappa)
            twin = build(draw["kind"], model, S, c, kappa)
            break
        except (SetComputationError, DesignConditionError, ConfigurationError):
            continue
    else:
        return None
    counts: dict[str, int] = {}
    bad: list[str] = []
    phase = rng.uniform(0, 2 * np.pi)
    for j in range(n_problems):
        if rng.random() < 0.05:
            base.reset()
            twin.reset()
        t = 0.1 * (j + np.arange(N + 1)) + phase
        amp = rng.uniform(0.3, 4.0)
        ref = np.stack([amp * np.sin(t + i) for i in range(nx)], axis=1)
        x = ref[0] + rng.normal(0, 0.2, nx)
        hp = T._halfplanes(rng, base, ref) if rng.random() < 0.6 else None
        warm = bool(rng.random() < 0.85)
        s1, a = T._ours(base, x, ref, hp, warm)  # (the differential test's solve: status, solution)
        s2, b = T._ours(twin, S * x, S * ref, None if hp is None else (hp[0], S * hp[1]), warm)
        counts[s1[:100]] = counts.get(s1[:100], 0) + 1
        if s1 != s2:
            bad.append(f"problem {j}: {s1[:100]} | {s2[:100]}")
        elif s1 == "optimal":
            du = float(np.max(np.abs(a.u - b.u)))
            dx = float(np.max(np.abs(a.x0 - b.x0 / S)))
            if du > 1e-6 * (1 + np.max(np.abs(a.u))) or dx > 1e-6 * (1 + np.max(np.abs(a.x0))):
                bad.append(f"problem {j}: |Δu| {du:.2e}, |Δx0| {dx:.2e} (paths {a.path}, {b.path})")
    return counts, bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--units", type=float, default=1.0, help="S: the states' values times S (default 1)")
    ap.add_argument("--cost", type=float, default=1.0, help="c: Q and R times c (default 1)")
    ap.add_argument("--tube-margin", default="auto", help='κ of the tubes: "auto" (derived) or a number')
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", type=int, default=8)
    ap.add_argument("--problems", type=int, default=150)
    args = ap.parse_args(argv)
    if not (args.units > 0 and args.cost > 0):
        ap.error("--units and --cost must be positive")
    kappa: float | str = args.tube_margin if args.tube_margin == "auto" else float(args.tube_margin)
    rng = np.random.default_rng(args.seed)
    total = 0
    for _ in range(args.objects):
        draw = dict(seed=int(rng.integers(2**31)), kind=str(rng.choice(["tube", "tube", "nominal"])),
                    nu=int(rng.choice([1, 2])), N=int(rng.integers(2, 13)), unstable=bool(rng.random() < 0.5),
                    capacity=[1, 3, 8, -1, None][int(rng.integers(5))],
                    terminal=str(rng.choice(["tracking", "none"])))
        out = run_object(draw, args.units, args.cost, kappa, args.problems)
        if out is None:
            print(draw, "no model")
            continue
        counts, bad = out
        total += len(bad)
        print(draw, counts, f"{len(bad)} mismatches", bad[:3])
    print(f"units × {args.units:g}, cost × {args.cost:g}, κ {kappa}: {total} mismatches")
    return 1 if total else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Monte-Carlo check of the bounds (12), (13), (16) on the paper's plant (1).

Each run draws θ, ξ (the vertices of Θ × Ξ first, then uniform draws, half of them time-varying inside the
box) and a bounded reference (piecewise-constant steps plus a sinusoid, ``‖r‖∞ ≤ r_max``), simulates the
ℓ1 loop with the reference system (8) and the ideal system (15), and compares the observed deviations with

* the a-priori bounds (12), (13), (16), and
* (13) and (16) evaluated with the run's observed ``‖x̃‖ℓ∞`` and ``‖x̂‖ℓ∞``: this checks the derivations of
  Theorems 1 and 2 independently of the (very loose) constants of (12).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from rampc.adaptive.controller import L1AdaptiveController
from rampc.adaptive.simulate import simulate_l1_paper_plant
from rampc.bounds.theory import l1_bounds


@dataclass(frozen=True)
class BoundCheckSummary:
    axis: str
    runs: int
    steps: int
    r_max: float
    violations: int  # runs where any observed value exceeded any bound
    max_ratio_prediction_error_12: float
    max_ratio_reference_deviation_13: float
    max_ratio_ideal_deviation_16: float
    max_ratio_reference_deviation_13_observed: float
    max_ratio_ideal_deviation_16_observed: float
    max_observed_prediction_error: float
    max_observed_reference_deviation: float
    max_observed_ideal_deviation: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _reference(rng: np.random.Generator, steps: int, r_max: float) -> np.ndarray:
    hold = int(rng.integers(20, 200))
    levels = rng.uniform(-1.0, 1.0, size=steps // hold + 1)
    r = np.repeat(levels, hold)[:steps]
    k = np.arange(steps)
    r = 0.6 * r + 0.4 * np.sin(2 * np.pi * k / rng.uniform(50, 500) + rng.uniform(0, 2 * np.pi))
    return r_max * r / max(1.0, float(np.max(np.abs(r))))


def _parameter_source(
    ctrl: L1AdaptiveController, rho: np.ndarray, rng: np.random.Generator, varying: bool, steps: int
) -> tuple[Callable[[int], np.ndarray], Callable[[int], float]]:
    n = ctrl.model.n
    if not varying:
        th, xi = rho[:n].copy(), float(rho[n])
        return (lambda k: th), (lambda k: xi)
    lo, hi = ctrl.params.lower, ctrl.params.upper
    path = np.empty((steps, n + 1))
    cur = rho.copy()
    for k in range(steps):
        cur = np.clip(cur + rng.normal(0, 0.02, n + 1) * (hi - lo), lo, hi)
        path[k] = cur
    return (lambda k: path[k, :n]), (lambda k: float(path[k, n]))


def check_bounds(
    ctrl: L1AdaptiveController,
    *,
    runs: int,
    steps: int,
    r_max: float,
    rng: np.random.Generator,
) -> BoundCheckSummary:
    """Run the Monte Carlo; ratios are observed/bound (≤ 1 means the bound held)."""
    verts = ctrl.params.vertices()
    apriori = l1_bounds(ctrl, r_max)
    worst = dict.fromkeys(("p12", "r13", "i16", "r13o", "i16o", "xt", "xr", "xi"), 0.0)
    violations = 0
    for i in range(runs):
        if i < len(verts):
            rho, varying = verts[i], False
        else:
            rho, varying = ctrl.params.sample(rng, 1)[0], bool(i % 2)
        th, xi = _parameter_source(ctrl, rho, rng, varying, steps)
        res = simulate_l1_paper_plant(ctrl, _reference(rng, steps, r_max), th, xi)
        obs = l1_bounds(
            ctrl, r_max, observed_prediction_error=res.prediction_error, observed_predictor_norm=res.predictor_norm
        )
        ratios = {
            "p12": res.prediction_error / apriori.prediction_error,
            "r13": res.reference_deviation / apriori.reference_deviation,
            "i16": res.ideal_deviation / apriori.ideal_deviation,
            "r13o": res.reference_deviation / max(obs.reference_deviation, 1e-300),
            "i16o": res.ideal_deviation / max(obs.ideal_deviation, 1e-300),
        }
        if any(v > 1.0 for v in ratios.values()):
            violations += 1
        for k, v in ratios.items():
            worst[k] = max(worst[k], v)
        worst["xt"] = max(worst["xt"], res.prediction_error)
        worst["xr"] = max(worst["xr"], res.reference_deviation)
        worst["xi"] = max(worst["xi"], res.ideal_deviation)
    return BoundCheckSummary(
        axis=ctrl.model.name,
        runs=runs,
        steps=steps,
        r_max=r_max,
        violations=violations,
        max_ratio_prediction_error_12=worst["p12"],
        max_ratio_reference_deviation_13=worst["r13"],
        max_ratio_ideal_deviation_16=worst["i16"],
        max_ratio_reference_deviation_13_observed=worst["r13o"],
        max_ratio_ideal_deviation_16_observed=worst["i16o"],
        max_observed_prediction_error=worst["xt"],
        max_observed_reference_deviation=worst["xr"],
        max_observed_ideal_deviation=worst["xi"],
    )

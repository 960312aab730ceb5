"""`rampc analyze`: the ℓ1 design of each quadrotor axis, the condition (6) and the bounds term by term."""

from __future__ import annotations

from typing import Any

import numpy as np

from rampc.adaptive.controller import bandwidth_scan
from rampc.bounds.montecarlo import check_bounds
from rampc.bounds.theory import l1_bounds
from rampc.experiments.axes import AXES, axis_controller
from rampc.experiments.config import ScenarioConfig


def reference_bound(cfg: ScenarioConfig, axis: str) -> float:
    """``‖r‖∞``: the MPC's input box (the ℓ1 reference) bounds it."""
    i = AXES.index(axis)
    return float(max(abs(cfg.mpc.input_min_m[i]), abs(cfg.mpc.input_max_m[i])))


HOVER_M = (0.0, 0.0, 1.2)
"""The experiments' start (hover) position per axis: the default initial state of (11) and (16)."""


def _bounds_dict(rep: Any) -> dict[str, Any]:
    return {
        "prediction_error": rep.prediction_error,
        "reference_deviation": rep.reference_deviation,
        "ideal_deviation": rep.ideal_deviation,
        "ideal_deviation_terms": {
            "reference": rep.ideal_deviation_terms.reference,
            "prediction": rep.ideal_deviation_terms.prediction,
            "parametric": rep.ideal_deviation_terms.parametric,
            "disturbance": rep.ideal_deviation_terms.disturbance,
        },
        "ideal_deviation_dominant_term": rep.ideal_deviation_terms.dominant,
        "constants": {"w": rep.w, "mu": rep.mu, "lambda_min_P": rep.lambda_min_P, "rho_max": rep.rho_max},
        "norms": {
            "C": rep.norm_C_l1,
            "H_kg_C": rep.norm_HkgC_l1,
            "H_kg_(C-1)": rep.norm_HkgCm1_l1,
            "H_H1": rep.norm_HH1_l1,
        },
    }


def analyze(cfg: ScenarioConfig, x0: dict[str, tuple[float, float]] | None = None) -> dict[str, Any]:
    """Per axis: the design, (6), and the bounds (11)–(16) from the initial state ``x0[axis]`` (default: hovering
    at :data:`HOVER_M`, zero velocity), for the adaptation gain in use (``bounds``) and for the paper's gain 1
    (``bounds_paper_gain``, the law (12) is proved for)."""
    import dataclasses

    from rampc.experiments.config import L1Config

    out: dict[str, Any] = {"dt_s": cfg.dt, "axes": {}}
    for i, a in enumerate(AXES):
        ctrl = axis_controller(a, cfg.dt, cfg.l1)
        d = ctrl.design
        xa = list(x0[a]) if x0 and a in x0 else [HOVER_M[i], 0.0]
        rep = l1_bounds(ctrl, reference_bound(cfg, a), x0=xa)
        paper_l1 = L1Config(**{**{f.name: getattr(cfg.l1, f.name) for f in dataclasses.fields(cfg.l1)},
                               a: dataclasses.replace(cfg.l1.axis(a), adaptation_gain=1.0)})
        rep_paper = l1_bounds(axis_controller(a, cfg.dt, paper_l1), reference_bound(cfg, a), x0=xa)
        scan = bandwidth_scan(ctrl.model, d.k_m, ctrl.params, order=cfg.l1.axis(a).filter_order)
        ok = [row["bandwidth_rad_s"] for row in scan if row["condition_holds"]]
        out["axes"][a] = {
            "k_m": d.k_m.tolist(),
            "k_g": d.k_g,
            "A_m_eigenvalues_abs": np.abs(np.linalg.eigvals(d.A_m)).tolist(),
            "filter_bandwidth_rad_s": cfg.l1.axis(a).filter_bandwidth_rad_s,
            "norm_G_l1": d.norm_G.upper,
            "norm_G_l1_truncation": d.norm_G.truncation_bound,
            "L_theta": ctrl.params.L_theta,
            "L_xi": ctrl.params.L_xi,
            "lambda_theta": d.lambda_theta,
            "lambda_xi": d.lambda_xi,
            "condition_holds": bool(d.condition_holds),
            "admissible_bandwidth_range_rad_s": [min(ok), max(ok)] if ok else None,
            "r_max": rep.r_max,
            "x0": xa,
            "adaptation_gain": cfg.l1.axis(a).adaptation_gain,
            "bounds": _bounds_dict(rep),
            "bounds_paper_gain": _bounds_dict(rep_paper),
            "bounds_note": (
                "(12) is proved for the paper's law (4) with gain 1 (bounds_paper_gain); with the gain in use "
                f"({cfg.l1.axis(a).adaptation_gain}) the same formulas are evaluated but not proved. Both hold for "
                f"‖r‖∞ ≤ r_max = {rep.r_max} from x0 = {xa}; (12) is not uniform in r and x0 (docs/theory.md)."
            ),
        }
    return out


def validate_l1(cfg: ScenarioConfig, runs: int, steps: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"seed": seed, "axes": {}}
    for a in AXES:
        ctrl = axis_controller(a, cfg.dt, cfg.l1)
        out["axes"][a] = check_bounds(ctrl, runs=runs, steps=steps, r_max=reference_bound(cfg, a), rng=rng).to_dict()
    return out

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


def analyze(cfg: ScenarioConfig) -> dict[str, Any]:
    out: dict[str, Any] = {"dt_s": cfg.dt, "axes": {}}
    for a in AXES:
        ctrl = axis_controller(a, cfg.dt, cfg.l1)
        d = ctrl.design
        rep = l1_bounds(ctrl, reference_bound(cfg, a))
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
            "bounds": {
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
            },
        }
    return out


def validate_l1(cfg: ScenarioConfig, runs: int, steps: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"seed": seed, "axes": {}}
    for a in AXES:
        ctrl = axis_controller(a, cfg.dt, cfg.l1)
        out["axes"][a] = check_bounds(ctrl, runs=runs, steps=steps, r_max=reference_bound(cfg, a), rng=rng).to_dict()
    return out

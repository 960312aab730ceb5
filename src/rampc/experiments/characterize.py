"""Γ characterisation: step responses of the ℓ1-controlled quadrotor against the ideal model (the paper's
method) and the one-step residual set (what the tube needs), per axis, compared with the bound (16)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rampc.bounds.empirical import GammaBox, coverage_statement, deviation_box, required_samples, residual_box
from rampc.bounds.theory import l1_bounds
from rampc.closed_loop.controllers import AXES
from rampc.experiments.analysis import reference_bound
from rampc.experiments.axes import axis_controllers
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.scenario import make_plant, obstacle_plant_config
from rampc.linear.lti import Array
from rampc.sets.zonotope import Zonotope

HOME = np.array([0.0, 0.0, 1.2])


@dataclass(frozen=True)
class Characterization:
    """Per axis: the step-deviation box, the residual box, the (16) bound; and W for the tube."""

    step_deviation: dict[str, GammaBox]
    residual: dict[str, GammaBox]
    step_residual: dict[str, GammaBox]
    theory_ideal_deviation: dict[str, float]
    method: str
    runs: dict[str, list[dict[str, Any]]]
    coverage: dict[str, dict[str, Any]] | None = None
    conditions: dict[str, Any] | None = None

    def gamma(self, axis: str) -> Array:
        box = self.residual[axis] if self.method == "residual" else self.step_deviation[axis]
        return box.half_widths

    def W(self) -> Zonotope:
        return Zonotope.box(np.concatenate([self.gamma(a) for a in AXES]))

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "gamma": {a: self.gamma(a).tolist() for a in AXES},
            "step_deviation": {a: b.to_dict() for a, b in self.step_deviation.items()},
            "residual": {a: b.to_dict() for a, b in self.residual.items()},
            "step_residual": {a: b.to_dict() for a, b in self.step_residual.items()},
            "theory_ideal_deviation_16": self.theory_ideal_deviation,
            "coverage": self.coverage,
            "conditions": self.conditions,
        }


def _run_l1(cfg: ScenarioConfig, refs: Array, seed: int) -> tuple[Array, Array]:
    """ℓ1 controllers of all axes on the quadrotor with references ``refs`` (T, 3); measured states (T+1, 6)."""
    plant = make_plant(cfg, obstacle_plant_config(cfg, seed))
    ctrls = axis_controllers(cfg.dt, cfg.l1)
    x = plant.reset(HOME, np.random.default_rng([cfg.seed, seed, 11]))
    for i, a in enumerate(AXES):
        ctrls[a].reset(x[2 * i : 2 * i + 2], r0=float(x[2 * i]))
    xs = np.empty((refs.shape[0] + 1, 6))
    xs[0] = x
    for k in range(refs.shape[0]):
        u = [ctrls[a].step(x[2 * i : 2 * i + 2], float(refs[k, i])) for i, a in enumerate(AXES)]
        x = plant.step(u)
        xs[k + 1] = x
    return xs, refs


def characterize(cfg: ScenarioConfig, seed_offset: int = 1000, excitation_runs: int | None = None) -> Characterization:
    """Step experiments (each axis, each amplitude, both signs) and smooth random excitations.

    * step deviation (the paper's method): ``max |x − x_id|`` over the step responses;
    * residual (W of the tube, by default): ``max |x(k+1) − A_m x(k) − b_m k_g r(k)|`` over the smooth
      excitations. Steps are *not* used for it: at a reference jump the ideal model's velocity jumps by
      ``b_m k_g Δr`` within one sample, so the step residual measures the step size rather than the model
      error (it is reported as ``step_residual`` to show this).

    Conditions: the obstacle task's wind (speed, turbulence) at the nominal mass, with seeds distinct from the
    evaluation seeds (reported in ``conditions``). ``excitation_runs`` (default) follows from the coverage
    target ``gamma.coverage_epsilon``/``coverage_beta``: enough samples for
    :func:`~rampc.bounds.empirical.coverage_statement` to hold at that target; a smaller explicit number is
    allowed (``--quick``) and its weaker confidence is reported.
    """
    g = cfg.gamma
    dt = cfg.dt
    ctrls = axis_controllers(dt, cfg.l1)
    T = int(round(g.step_duration_s / dt))
    xs_axis: dict[str, list[Array]] = {a: [] for a in AXES}
    rs_axis: dict[str, list[Array]] = {a: [] for a in AXES}
    steps_x: dict[str, list[Array]] = {a: [] for a in AXES}
    steps_r: dict[str, list[Array]] = {a: [] for a in AXES}
    runs: dict[str, list[dict[str, Any]]] = {a: [] for a in AXES}
    seed = seed_offset
    for i, a in enumerate(AXES):
        for amp in g.step_amplitudes_m:
            for sign in (1.0, -1.0):
                refs = np.tile(HOME, (T, 1))
                refs[int(0.5 / dt) :, i] += sign * amp
                xs, rs = _run_l1(cfg, refs, seed)
                seed += 1
                sl = slice(2 * i, 2 * i + 2)
                steps_x[a].append(xs[:, sl])
                steps_r[a].append(rs[:, i : i + 1])
                runs[a].append({"amplitude_m": sign * amp, "max_abs_position_m": float(np.max(np.abs(
                    xs[:, 2 * i] - HOME[i])))})
    # smooth random excitations on all axes at once (sums of sinusoids, like the tracking trajectories)
    Te = int(round(g.excitation_duration_s / dt))
    n_required = required_samples(2, g.coverage_epsilon, g.coverage_beta)
    if excitation_runs is None:
        excitation_runs = max(1, int(np.ceil(n_required / Te)))
    t = np.arange(Te) * dt
    ramp = np.clip(t / 2.0, 0, 1)[:, None]
    for j in range(excitation_runs):
        rng = np.random.default_rng([cfg.seed, seed_offset, 5, j])
        refs = np.tile(HOME, (Te, 1))
        for i in range(3):
            for _ in range(3):
                f = rng.uniform(0.05, 0.3)
                refs[:, i] += (0.5 if i < 2 else 0.25) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
        refs = HOME + (refs - HOME) * ramp
        xs, rs = _run_l1(cfg, refs, seed)
        seed += 1
        for i, a in enumerate(AXES):
            xs_axis[a].append(xs[:, 2 * i : 2 * i + 2])
            rs_axis[a].append(rs[:, i : i + 1])
    step_dev: dict[str, GammaBox] = {}
    resid: dict[str, GammaBox] = {}
    step_res: dict[str, GammaBox] = {}
    theory: dict[str, float] = {}
    for a in AXES:
        A, B = ctrls[a].ideal_model
        step_dev[a] = deviation_box(steps_x[a], steps_r[a], A, B, g.margin)
        resid[a] = residual_box(xs_axis[a], rs_axis[a], A, B, g.margin)
        step_res[a] = residual_box(steps_x[a], steps_r[a], A, B, g.margin)
        theory[a] = l1_bounds(ctrls[a], reference_bound(cfg, a)).ideal_deviation
    coverage = {a: {**coverage_statement(resid[a].samples, 2, g.coverage_epsilon),
                    "required_samples_for_target": n_required, "target_beta": g.coverage_beta,
                    "excitation_runs": excitation_runs} for a in AXES}
    pc = obstacle_plant_config(cfg, seed_offset)
    conditions = {"wind_speed_m_s": cfg.obstacle.wind_speed_m_s, "turbulence_std_m_s": pc.turbulence_std_m_s,
                  "mass_kg": pc.mass_kg, "nominal_mass_kg": pc.nominal_mass_kg,
                  "note": "Γ is characterised at these conditions with smooth excitations (sums of sinusoids); "
                          "runs under other conditions (the disturbed tracking: +30 % mass, 3 m/s wind) or with "
                          "sharper manoeuvres (the obstacle detour) are outside what it covers, and the Γ monitor "
                          "reports how often their residual leaves Γ"}
    return Characterization(step_dev, resid, step_res, theory, g.method, runs, coverage, conditions)

"""Actuator authority study: the documented small quadrotor at +30 % mass, RAMPC with and without the command
envelope, on the obstacle task (seeds) and the six tracking trajectories (``rampc authority``).

Both variants share everything but the envelope in the MPC (the ℓ1 anti-windup is on in both): the same Γ
(characterised on the small quadrotor at its nominal mass, the obstacle task's wind), weights, constraints,
seeds and plant. The envelope variant derives
its limits from the vehicle's stated numbers (:class:`~rampc.plants.envelope.VehicleLimits`) and its adaptive
share from the mass it is designed to carry and the task's wind
(:func:`~rampc.plants.envelope.quadrotor_adaptive_share`);
its rows hold for the plan (``tube_tightening = false``): the tube-tightened envelope of this vehicle is empty
(the numbers are in the result's ``design`` entry).

The ℓ1 design of x and y for this vehicle has its filter C(z) at :data:`SMALL_FILTER_BANDWIDTH_RAD_S` instead of
20 rad/s, for both variants: the motors model's attitude loop (PD at 2/τ_att plus motor lag) lags ≈ 30° more
at 14 rad/s than the first-order autopilot, and at 20 rad/s the lateral ℓ1 loop chatters on it (measured on
the circle at the nominal mass: standard deviation of the command increments 0.16 / 0.51 m/s² on x / y at
20 rad/s, 0.08 / 0.07 at 10 rad/s; 0.05 with ideal actuators); (6) holds at both.

What a run counts: floor contact (true altitude ≤ 0), the true altitude below the MPC's ``z ≥ position_min``
(a state-constraint violation on z), the longest run of consecutive fallback steps, obstacle collision, the
share of integration steps with saturated motors.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from rampc.design.quadrotor import EnvelopeConfig
from rampc.errors import ConfigurationError, EmptyTightenedSetError, SetComputationError
from rampc.experiments.config import ScenarioConfig
from rampc.plants.envelope import quadrotor_adaptive_share
from rampc.plants.quadrotor import QuadrotorParams
from rampc.trajectories import TRAJECTORY_NAMES

VARIANTS = ("envelope", "no_envelope")
SMALL_FILTER_BANDWIDTH_RAD_S = 10.0
MAX_CONSECUTIVE_FALLBACKS = 5
""""A few consecutive infeasible/fallback steps": the largest run a passing variant may have."""


def envelope_config(cfg: ScenarioConfig, mass_scale_max: float) -> EnvelopeConfig:
    """The envelope of the study for the configured plant: carry ``mass_scale_max`` × the nominal mass, 0.5 m/s²
    of vertical margin, 5 % of each motor for the attitude torques, the adaptive share for that mass and the
    obstacle task's wind, rows on the plan, the ℓ1 anti-windup on."""
    share = quadrotor_adaptive_share(cfg.plant, mass_scale_max,
                                     cfg.obstacle.wind_speed_m_s + 3.0 * cfg.obstacle.turbulence_std_m_s)
    return EnvelopeConfig(enabled=True, mass_scale_max=mass_scale_max, vertical_margin_m_s2=0.5, torque_reserve=0.05,
                          adaptive_share=share, anti_windup=True, tube_tightening=False)


def study_configs(mass_scale: float = 1.3, base: ScenarioConfig | None = None) -> dict[str, ScenarioConfig]:
    """``"nominal"`` (the small quadrotor at its nominal mass: Γ is characterised there) and the two variants at
    ``mass_scale`` × the nominal mass."""
    base = base or ScenarioConfig()
    if base.plant_model != "quadrotor":
        raise ConfigurationError("the authority study flies the project's quadrotor (plant_model = 'quadrotor')")
    bw = SMALL_FILTER_BANDWIDTH_RAD_S
    l1 = dataclasses.replace(base.l1, x=dataclasses.replace(base.l1.x, filter_bandwidth_rad_s=bw),
                             y=dataclasses.replace(base.l1.y, filter_bandwidth_rad_s=bw))
    nominal = dataclasses.replace(base, plant=QuadrotorParams.small_quadrotor(1.0), l1=l1)
    heavy = dataclasses.replace(base, plant=QuadrotorParams.small_quadrotor(mass_scale), l1=l1)
    env = envelope_config(nominal, mass_scale)
    return {"nominal": nominal, "envelope": dataclasses.replace(heavy, envelope=env),
            "no_envelope": dataclasses.replace(heavy, envelope=dataclasses.replace(env, enabled=False))}


def _run(spec: dict[str, Any]) -> dict[str, Any]:
    from rampc.experiments.runner import run_obstacle, run_tracking
    from rampc.sets.zonotope import Zonotope

    cfg: ScenarioConfig = spec["cfg"]
    W = Zonotope.box(np.asarray(spec["gamma"]))
    if spec["task"] == "obstacle":
        res = run_obstacle(cfg, W, "rampc", spec["seed"])
    else:
        res = run_tracking(cfg, W, spec["task"], "rampc", seed=spec["seed"])
    m = res.metrics()
    z = res.x_true[:, 4]
    z_min_allowed = cfg.mpc.position_min_m[2]
    out = {"variant": spec["variant"], "task": spec["task"], "seed": spec["seed"],
           "min_altitude_m": float(z.min()), "floor_contact": bool(z.min() <= 0.0),
           "z_violation_steps": int(np.sum(z < z_min_allowed - 1e-9)),
           "longest_fallback_run": int(m["longest_fallback_run"]), "fallbacks": int(m["fallbacks"]),
           "motor_saturation_fraction": float(m.get("motor_saturation_fraction", 0.0)),
           "mean_position_error_m": float(m["mean_position_error_m"]),
           "gamma_exceedance_rate": float(m.get("gamma_exceedance_rate", float("nan")))}
    if spec["task"] == "obstacle":
        out["collision"] = bool(m["collision"])
        out["min_clearance_m"] = float(m["min_clearance_m"])
    return out


def run_authority(seeds: int = 20, trajectories: Sequence[str] = TRAJECTORY_NAMES, mass_scale: float = 1.3,
                  base: ScenarioConfig | None = None, workers: int = 1,
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The study (module docstring): ``seeds`` obstacle runs and one run per trajectory, per variant.

    Returns a JSON-ready dict: ``design`` (Γ, the envelope's numbers, the tube-tightened envelope's fate),
    ``runs`` (one entry per run) and ``summary`` per variant (counts and the pass verdict).
    """
    from rampc.design.quadrotor import QuadrotorDesign
    from rampc.experiments.characterize import characterize

    if seeds < 1:
        raise ConfigurationError(f"authority: seeds must be ≥ 1; got {seeds}")
    bad = [t for t in trajectories if t not in TRAJECTORY_NAMES]
    if bad:
        raise ConfigurationError(f"authority: unknown trajectories {bad}; valid: {list(TRAJECTORY_NAMES)}")
    if not (np.isfinite(mass_scale) and mass_scale >= 1.0):
        raise ConfigurationError(f"authority: mass_scale must be a finite number ≥ 1; got {mass_scale}")
    say = progress or (lambda _s: None)
    cfgs = study_configs(mass_scale, base)
    env_cfg = cfgs["envelope"].envelope
    qd = QuadrotorDesign.from_scenario(cfgs["envelope"])  # the vehicle's limits and the envelope, as RAMPC's
    env = qd.command_envelope()
    v = qd.vehicle
    say("characterising Γ on the small quadrotor at its nominal mass")
    gamma = [float(v) for v in characterize(cfgs["nominal"]).gamma_vector()]
    try:  # the guarantee the tube would give: the envelope tightened by Z as well
        QuadrotorDesign.from_scenario(dataclasses.replace(
            cfgs["envelope"], envelope=dataclasses.replace(env_cfg, tube_tightening=True)), gamma).build("rampc")
        tightened = "non-empty"
    except (EmptyTightenedSetError, SetComputationError) as e:
        tightened = f"empty: {type(e).__name__}: {e}"
    design = {"gamma": gamma, "mass_scale": mass_scale, "a_h_max_m_s2": env.a_h_max, "a_z_max_m_s2": env.a_z_max,
              "a_z_min_m_s2": env.a_z_min, "adaptive_share": list(env_cfg.adaptive_share),
              "torque_reserve": env_cfg.torque_reserve, "tube_tightened_envelope": tightened,
              "l1_filter_bandwidth_xy_rad_s": SMALL_FILTER_BANDWIDTH_RAD_S,
              "thrust_to_weight_at_mass": v.thrust_to_weight / mass_scale}
    specs = [{"variant": var, "task": "obstacle", "seed": s, "cfg": cfgs[var], "gamma": gamma}
             for var in VARIANTS for s in range(seeds)]
    specs += [{"variant": var, "task": t, "seed": 0, "cfg": cfgs[var], "gamma": gamma}
              for var in VARIANTS for t in trajectories]
    say(f"{len(specs)} runs on {workers} worker(s)")
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            runs = list(ex.map(_run, specs))
    else:
        runs = [_run(s) for s in specs]
    summary = {var: summarize([r for r in runs if r["variant"] == var]) for var in VARIANTS}
    return {"design": design, "runs": runs, "summary": summary}


def summarize(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts over one variant's runs and whether it meets the study's bar (no floor contact, no z violation,
    no fallback run longer than :data:`MAX_CONSECUTIVE_FALLBACKS`, no collision)."""
    obstacle = [r for r in runs if r["task"] == "obstacle"]
    out = {
        "runs": len(runs),
        "floor_contacts": sum(r["floor_contact"] for r in runs),
        "runs_with_z_violation": sum(r["z_violation_steps"] > 0 for r in runs),
        "longest_fallback_run": max((r["longest_fallback_run"] for r in runs), default=0),
        "collisions": sum(r.get("collision", False) for r in obstacle),
        "obstacle_runs": len(obstacle),
        "min_altitude_m": min((r["min_altitude_m"] for r in runs), default=float("nan")),
        "motor_saturation_fraction_max": max((r["motor_saturation_fraction"] for r in runs), default=0.0),
        "motor_saturation_fraction_median": float(np.median([r["motor_saturation_fraction"] for r in runs]))
        if runs else 0.0,
    }
    out["passes"] = bool(out["floor_contacts"] == 0 and out["runs_with_z_violation"] == 0 and out["collisions"] == 0
                         and out["longest_fallback_run"] <= MAX_CONSECUTIVE_FALLBACKS)
    return out


def authority_markdown(result: dict[str, Any]) -> str:
    """A short report of :func:`run_authority`'s result."""
    d, s = result["design"], result["summary"]
    lines = [
        "# Actuator authority: the small quadrotor at "
        f"{d['mass_scale']:g} × its nominal mass (thrust-to-weight {d['thrust_to_weight_at_mass']:.2f})",
        "",
        f"Envelope: horizontal ≤ {d['a_h_max_m_s2']:.2f} m/s², vertical [{d['a_z_min_m_s2']:.2f}, "
        f"{d['a_z_max_m_s2']:.2f}] m/s² (nominal-mass autopilot units), adaptive share "
        f"{[round(v, 3) for v in d['adaptive_share']]}; tube-tightened envelope: {d['tube_tightened_envelope']}.",
        "",
        "| variant | runs | floor contacts | runs below z_min | longest fallback run | collisions | min altitude "
        "[m] | motor saturation (median / max) | meets the bar |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for var in VARIANTS:
        v = s[var]
        lines.append(f"| {var} | {v['runs']} | {v['floor_contacts']} | {v['runs_with_z_violation']} | "
                     f"{v['longest_fallback_run']} | {v['collisions']}/{v['obstacle_runs']} | "
                     f"{v['min_altitude_m']:.2f} | {v['motor_saturation_fraction_median']:.2f} / "
                     f"{v['motor_saturation_fraction_max']:.2f} | {'yes' if v['passes'] else 'no'} |")
    lines += ["", "| variant | task | seed | min altitude [m] | longest fallback run | collision | motor saturation | "
              "mean error [m] |", "|---|---|---|---|---|---|---|---|"]
    for r in result["runs"]:
        lines.append(f"| {r['variant']} | {r['task']} | {r['seed']} | {r['min_altitude_m']:.2f} | "
                     f"{r['longest_fallback_run']} | {r.get('collision', '')} | {r['motor_saturation_fraction']:.2f} | "
                     f"{r['mean_position_error_m']:.3f} |")
    return "\n".join(lines) + "\n"

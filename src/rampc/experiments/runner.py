"""Experiment runs as pure functions of (config, Γ, task, controller, seed): safe to run in processes."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from rampc.closed_loop.simulate import SimulationResult, simulate
from rampc.config import from_dict
from rampc.errors import EmptyTightenedSetError
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.scenario import (  # noqa: F401  (DISTURBED: re-exported for the report)
    DISTURBED,
    disturbed_conditions,
    make_controller,
    make_plant,
    obstacle_conditions,
    obstacle_task,
    x_bounds,
)
from rampc.sets.zonotope import Zonotope
from rampc.trajectories.library import TRAJECTORY_NAMES, make_trajectory
from rampc.trajectories.reference import Reference


def tracking_seed(cfg: ScenarioConfig, trajectory: str, condition: str = "nominal", seed: int = 0) -> list[int]:
    """The plant's seed of a tracking run: the same for every controller (same noise, same turbulence);
    seed 0 is the single run of earlier releases."""
    base = [cfg.seed, 100 + TRAJECTORY_NAMES.index(trajectory), 0 if condition == "nominal" else 1]
    return base if seed == 0 else [*base, seed]


def start_offset(cfg: ScenarioConfig, trajectory: str, seed: int) -> np.ndarray:
    """The start position offset of a tracking run (zero for seed 0; uniform in ±initial_offset_m per axis)."""
    if seed == 0 or cfg.tracking.initial_offset_m == 0:
        return np.zeros(3)
    rng = np.random.default_rng([cfg.seed, 300 + TRAJECTORY_NAMES.index(trajectory), seed])
    return rng.uniform(-cfg.tracking.initial_offset_m, cfg.tracking.initial_offset_m, 3)


def run_tracking(cfg: ScenarioConfig, W: Zonotope | None, trajectory: str, controller: str,
                 condition: str = "nominal", keep_plans_at_s: tuple[float, ...] = (), seed: int = 0
                 ) -> SimulationResult:
    """One tracking run; ``seed`` selects the plant's noise/turbulence and the start offset (0: none)."""
    traj = make_trajectory(trajectory, cfg.tracking.duration_s, cfg.tracking.speed_scale)
    plant = make_plant(cfg, None if condition == "nominal" else disturbed_conditions())
    ctrl = make_controller(controller, cfg, W)
    rng = np.random.default_rng(tracking_seed(cfg, trajectory, condition, seed))
    x0 = traj.states([0.0])[0]
    off = start_offset(cfg, trajectory, seed)
    x0[0::2] += off
    res = simulate(ctrl, plant, Reference.sampled(traj, cfg.dt), rng, task=trajectory, X_bounds=x_bounds(cfg),
                   keep_plans_at_s=keep_plans_at_s, x0=x0)
    return dataclasses.replace(res, meta={**res.meta, "condition": condition, "seed": seed,
                                          "start_offset_m": off.tolist()})


def run_obstacle(cfg: ScenarioConfig, W: Zonotope | None, controller: str, seed: int,
                 keep_plans_at_s: tuple[float, ...] = ()) -> SimulationResult:
    det, cyl = obstacle_task(cfg)
    cond = obstacle_conditions(cfg, seed)
    plant = make_plant(cfg, cond)
    ctrl = make_controller(controller, cfg, W)
    if ctrl.uses_mpc:  # the obstacle is a constraint of the controller; simulate() only measures clearance
        ctrl.add_obstacle(cyl)
    rng = np.random.default_rng([cfg.seed, 500 + seed])
    res = simulate(ctrl, plant, Reference.sampled(det.trajectory(), cfg.dt), rng, task="obstacle", obstacle=cyl,
                   X_bounds=x_bounds(cfg),
                   keep_plans_at_s=keep_plans_at_s)
    return dataclasses.replace(res, meta={**res.meta, "seed": seed, "wind_mean_m_s": list(cond.wind_mean_m_s or ())})


def job(spec: dict[str, Any]) -> dict[str, Any]:
    """Process-pool entry point: run one spec, save its series, return its metrics."""
    cfg = from_dict(ScenarioConfig, spec["config"])
    W = Zonotope.box(spec["gamma"]) if spec.get("gamma") is not None else None
    keep = tuple(spec.get("keep_plans_at_s", ()))
    head = {"name": spec["name"], "task": spec["task"], "controller": spec["controller"], "seed": spec.get("seed"),
            "condition": spec.get("condition", "nominal"), "variant": spec.get("variant")}
    try:
        if spec["task"] == "obstacle":
            res = run_obstacle(cfg, W, spec["controller"], spec["seed"], keep)
        else:
            res = run_tracking(cfg, W, spec["task"], spec["controller"], spec.get("condition", "nominal"), keep,
                               seed=int(spec.get("seed") or 0))
    except EmptyTightenedSetError as e:
        if not spec.get("variant"):
            raise
        # another variant's design may not be buildable (the paper's step-response Γ can empty U ⊖ KZ): a result
        return {**head, "metrics": None, "failed": f"{type(e).__name__}: {e}", "wall_time_s": 0.0}
    out_dir = spec.get("out_dir")
    if out_dir:
        stem = Path(out_dir) / spec["name"]
        res.save(stem)
        if spec.get("csv", True):
            res.save_csv(stem.with_suffix(".csv"))
    return {**head, "metrics": res.metrics(), "wall_time_s": res.meta["wall_time_s"]}

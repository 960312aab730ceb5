"""`rampc reproduce`: the paper's Section IV in simulation, end to end.

Γ characterisation → six tracking trajectories × four controllers (nominal plant) and two of them with
+30 % mass and 3 m/s wind → the obstacle task over seeds → ℓ1 analysis; writes ``summary.json``, per-run
CSV/npz series, the effective config, figures and ``report.md``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from rampc import __version__
from rampc.closed_loop.controllers import CONTROLLERS
from rampc.config import dumps_toml
from rampc.experiments.analysis import analyze
from rampc.experiments.characterize import Characterization, characterize
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.runner import job
from rampc.experiments.scenario import Conditions, condition_description, make_controller
from rampc.mpc.tube import TubeMPC

SCHEMA_VERSION = 1
DISTURBED_TRAJECTORIES = ("circle", "figure_eight")
OBSTACLE_SNAPSHOTS_S = (2.0, 3.6)


class Progress:
    """A plain progress bar on stderr (no extra dependency)."""

    def __init__(self, total: int, label: str, enabled: bool = True, log: Callable[[str], None] | None = None,
                 every_s: float = 5.0) -> None:
        self.total, self.done, self.label, self.enabled = total, 0, label, enabled
        self.t0 = time.perf_counter()
        self._log, self._every, self._last = log, every_s, self.t0
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            # no bar (not a terminal): a count line every few seconds and at the end
            now = time.perf_counter()
            if self._log is not None and (self.done >= self.total or now - self._last >= self._every):
                self._last = now
                self._log(f"{self.label} {self.done}/{self.total} ({now - self.t0:.1f} s)")
            return
        w = 30
        f = self.done / max(self.total, 1)
        el = time.perf_counter() - self.t0
        sys.stderr.write(f"\r{self.label:<12} [{'#' * int(w * f):<{w}}] {self.done}/{self.total}  {el:5.1f} s")
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    def advance(self, n: int = 1) -> None:
        self.done += n
        self._draw()


def quick_config(cfg: ScenarioConfig) -> ScenarioConfig:
    """The ``--quick`` variant: shorter runs, fewer seeds and a lighter characterisation."""
    import dataclasses

    return dataclasses.replace(
        cfg,
        tracking=dataclasses.replace(cfg.tracking, duration_s=6.0),
        obstacle=dataclasses.replace(cfg.obstacle, seeds=3),
        gamma=dataclasses.replace(cfg.gamma, step_amplitudes_m=(0.5,), excitation_duration_s=10.0),
    )


def _specs(cfg: ScenarioConfig, gamma: list[float], out: Path) -> list[dict[str, Any]]:
    base = {"config": cfg.to_dict(), "gamma": gamma, "out_dir": str(out / "runs")}
    specs: list[dict[str, Any]] = []
    for tr in cfg.tracking.trajectories:
        for c in CONTROLLERS:
            keep = (5.0,) if tr == "circle" else ()
            specs.append({**base, "task": tr, "controller": c, "condition": "nominal", "name": f"track_{tr}_{c}",
                          "keep_plans_at_s": keep})
    for tr in DISTURBED_TRAJECTORIES:
        if tr in cfg.tracking.trajectories:
            for c in CONTROLLERS:
                specs.append({**base, "task": tr, "controller": c, "condition": "disturbed",
                              "name": f"track_{tr}_{c}_disturbed"})
    if cfg.mpc.terminal_set == "tracking":  # what the terminal ingredients cost: RAMPC without them
        cfg_none = cfg.replace(mpc=dataclasses.replace(cfg.mpc, terminal_set="none"))
        for tr in cfg.tracking.trajectories:
            specs.append({**base, "config": cfg_none.to_dict(), "task": tr, "controller": "rampc",
                          "condition": "nominal", "variant": "terminal_none", "name": f"track_{tr}_rampc_noterminal"})
    for s in range(cfg.obstacle.seeds):
        for c in CONTROLLERS:
            specs.append({**base, "task": "obstacle", "controller": c, "seed": s, "name": f"obstacle_s{s:02d}_{c}",
                          "keep_plans_at_s": OBSTACLE_SNAPSHOTS_S if s == 0 else (), "csv": s == 0})
    return specs


def run_specs(specs: list[dict[str, Any]], workers: int, progress: Progress) -> list[dict[str, Any]]:
    results: list[dict[str, Any]] = []
    if workers <= 1:
        for sp in specs:
            results.append(job(sp))
            progress.advance()
        return results
    with ProcessPoolExecutor(max_workers=workers) as ex:
        futs = [ex.submit(job, sp) for sp in specs]
        for f in as_completed(futs):
            results.append(f.result())
            progress.advance()
    order = {sp["name"]: i for i, sp in enumerate(specs)}
    return sorted(results, key=lambda r: order[r["name"]])


def _median(xs: list[float]) -> float | None:
    return float(np.median(xs)) if xs else None


def residual_exceedance(cfg: ScenarioConfig, ch: Characterization, out: Path) -> dict[str, Any]:
    """How often the one-step model error of the RAMPC tracking runs left Γ (per run, axis, component)."""
    from rampc.bounds.empirical import fraction_outside, residuals
    from rampc.closed_loop.simulate import SimulationResult
    from rampc.experiments.axes import axis_controllers

    ctrls = axis_controllers(cfg.dt, cfg.l1)
    res: dict[str, Any] = {}
    for p in sorted((out / "runs").glob("track_*_rampc*.npz")):
        r = SimulationResult.load(p.with_suffix(""))
        per_axis = {}
        for i, a in enumerate(("x", "y", "z")):
            A, B = ctrls[a].ideal_model
            g = residuals(r.x_meas[:, 2 * i : 2 * i + 2], r.r[:-1, i : i + 1], A, B)
            f = fraction_outside(g, ch.gamma(a))
            per_axis[a] = {"position": float(f[0]), "velocity": float(f[1])}
        res[p.stem] = per_axis
    return res


def summarize(cfg: ScenarioConfig, ch: Characterization, tube: TubeMPC, results: list[dict[str, Any]],
              analysis: dict[str, Any], wall: dict[str, float]) -> dict[str, Any]:
    axes = ("x", "y", "z")
    z_hi = tube.Z.interval_hull()[1] if tube.Z is not None else np.zeros(6)
    summary: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "version": __version__,
        "seed": cfg.seed,
        "gamma": {a: {"position_m": float(ch.gamma(a)[0]), "velocity_m_s": float(ch.gamma(a)[1])} for a in axes},
        "plant": condition_description(cfg, Conditions()),
        "gamma_method": ch.method,
        "gamma_characterization": ch.to_dict(),
        "z_extent": {a: {"position_m": float(z_hi[2 * i]), "velocity_m_s": float(z_hi[2 * i + 1])}
                     for i, a in enumerate(axes)},
        "mrpi": {"s": tube.mrpi.s if tube.mrpi else None, "epsilon_achieved": tube.mrpi.epsilon_achieved
                 if tube.mrpi else None, "certified": bool(tube.mrpi.certified) if tube.mrpi else None,
                 "generators": tube.Z.n_generators if tube.Z is not None else None},
        "tracking": {},
        "tracking_disturbed": {},
        "obstacle": {},
        "l1_analysis": {a: {k: analysis["axes"][a][k] for k in ("k_m", "k_g", "norm_G_l1", "lambda_theta",
                                                                "lambda_xi", "condition_holds")} for a in axes},
        "wall_time_s": wall,
    }
    for r in results:
        if r["task"] == "obstacle":
            continue
        if r.get("variant") == "terminal_none":
            summary.setdefault("tracking_terminal_none", {}).setdefault(r["task"], {})[r["controller"]] = r["metrics"]
            continue
        key = "tracking" if r["condition"] == "nominal" else "tracking_disturbed"
        summary[key].setdefault(r["task"], {})[r["controller"]] = r["metrics"]
    for c in CONTROLLERS:
        rs = [r for r in results if r["task"] == "obstacle" and r["controller"] == c]
        if not rs:
            continue
        clr = [r["metrics"]["min_clearance_m"] for r in rs]
        summary["obstacle"][c] = {
            "seeds": len(rs),
            "collision_rate": float(np.mean([r["metrics"]["collision"] for r in rs])),
            "collisions": int(sum(r["metrics"]["collision"] for r in rs)),
            "min_clearance_m": float(np.min(clr)),
            "median_min_clearance_m": float(np.median(clr)),
            "mean_position_error_m": float(np.mean([r["metrics"]["mean_position_error_m"] for r in rs])),
            "constraint_violations": int(sum(r["metrics"]["constraint_violations"] for r in rs)),
            "fallbacks": int(sum(r["metrics"]["fallbacks"] for r in rs)),
            "solve_ms_median": _median([r["metrics"]["solve_ms_median"] for r in rs
                                        if r["metrics"]["solve_ms_median"] is not None]),
            "per_seed_min_clearance_m": clr,
        }
        rates = [r["metrics"]["gamma_exceedance_rate"] for r in rs if r["metrics"].get("gamma_exceedance_rate")
                 is not None]
        if rates:  # the Γ monitor (RAMPC): the fraction of steps whose one-step residual left Γ
            summary["obstacle"][c]["gamma_exceedance_rate"] = float(np.mean(rates))
            summary["obstacle"][c]["gamma_exceedance_rate_max"] = float(np.max(rates))
    tr = summary["tracking"]
    better = [t for t in tr if "rampc" in tr[t] and "ampc" in tr[t]
              and tr[t]["rampc"]["mean_position_error_m"] < tr[t]["ampc"]["mean_position_error_m"]]
    ob = summary["obstacle"]
    summary["claims"] = {
        "rampc_better_than_ampc_on": better,
        "rampc_better_count": len(better),
        "trajectories": len(tr),
        "paper_tracking_claim": "RAMPC achieves a smaller e than AMPC on 5 of 6 trajectories",
        "tracking_claim_reproduced": len(better) >= 5 if len(tr) == 6 else None,
        "paper_obstacle_claim": "AMPC collides with the obstacle, RAMPC avoids it",
        "obstacle_claim_reproduced": bool(ob.get("rampc", {}).get("collisions", 1) == 0
                                          and ob.get("ampc", {}).get("collisions", 0) > 0),
    }
    return summary


def reproduce(
    cfg: ScenarioConfig,
    out: Path,
    *,
    quick: bool = False,
    workers: int | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> tuple[dict[str, Any], Characterization, ScenarioConfig]:
    """Run everything and write ``summary.json``, the runs and the config; returns (summary, Γ, config).

    Figures and ``report.md`` are made on top of this by :func:`rampc.reports.markdown.write_all`
    (``rampc reproduce`` does both), keeping the experiments free of plotting.
    """
    say = log or (lambda s: print(s, file=sys.stderr))
    if quick:
        cfg = quick_config(cfg)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(dumps_toml(cfg.to_dict()))
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    say(f"rampc {__version__}: reproduce into {out} (seed {cfg.seed}{', quick' if quick else ''})")
    say("characterising Γ (step responses and residual excitation)")
    ch = characterize(cfg, excitation_runs=1 if quick else None)  # None: as many as the coverage target needs
    wall["characterize"] = time.perf_counter() - t0
    W = ch.W()
    tube_ctrl = make_controller("rampc", cfg, W)
    tube = tube_ctrl.mpc
    assert isinstance(tube, TubeMPC)
    gamma = [float(v) for v in np.concatenate([ch.gamma(a) for a in ("x", "y", "z")])]
    specs = _specs(cfg, gamma, out)
    n_workers = workers if workers is not None else min(2, os.cpu_count() or 1)
    t1 = time.perf_counter()
    say(f"simulations: {len(specs)} runs on {n_workers} worker(s)")
    results = run_specs(specs, n_workers, Progress(len(specs), "simulations", progress, log=None if progress else say))
    wall["simulations"] = time.perf_counter() - t1
    analysis = analyze(cfg)
    summary = summarize(cfg, ch, tube, results, analysis, wall)
    summary["residual_outside_gamma"] = residual_exceedance(cfg, ch, out)
    (out / "characterization.json").write_text(json.dumps(ch.to_dict(), indent=2))
    wall["total"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary, ch, cfg

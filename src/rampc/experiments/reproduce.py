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
from rampc.errors import EmptyTightenedSetError
from rampc.experiments.analysis import analyze
from rampc.experiments.characterize import Characterization, characterize
from rampc.experiments.claims import VARIANTS, departures, evaluate_claims, variant_config
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.runner import job
from rampc.experiments.scenario import Conditions, condition_description, make_controller
from rampc.mpc.tube import TubeMPC

SCHEMA_VERSION = 1
DISTURBED_TRAJECTORIES = ("circle", "figure_eight")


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
    return dataclasses.replace(
        cfg,
        tracking=dataclasses.replace(cfg.tracking, duration_s=6.0, seeds=min(cfg.tracking.seeds, 2)),
        obstacle=dataclasses.replace(cfg.obstacle, seeds=3),
        gamma=dataclasses.replace(cfg.gamma, step_amplitudes_m=(0.5,), excitation_duration_s=10.0),
    )


def _run_name(prefix: str, seed: int) -> str:
    return prefix if seed == 0 else f"{prefix}_s{seed}"


# the controllers whose numbers a variant changes (mpc_no_l1 has no adaptation, no filter, no Γ, no terminal set)
VARIANT_CONTROLLERS = ("rampc", "ampc", "l1_only")


def _specs(cfg: ScenarioConfig, gamma: list[float], out: Path) -> list[dict[str, Any]]:
    base = {"config": cfg.to_dict(), "gamma": gamma, "out_dir": str(out / "runs")}
    specs: list[dict[str, Any]] = []
    seeds = range(cfg.tracking.seeds)
    for tr in cfg.tracking.trajectories:
        for c in CONTROLLERS:
            for sd in seeds:
                keep = (5.0,) if tr == "circle" and sd == 0 else ()
                specs.append({**base, "task": tr, "controller": c, "condition": "nominal", "seed": sd,
                              "name": _run_name(f"track_{tr}_{c}", sd), "keep_plans_at_s": keep, "csv": sd == 0})
    for tr in DISTURBED_TRAJECTORIES:
        if tr in cfg.tracking.trajectories:
            for c in CONTROLLERS:
                for sd in seeds:
                    specs.append({**base, "task": tr, "controller": c, "condition": "disturbed", "seed": sd,
                                  "name": _run_name(f"track_{tr}_{c}_disturbed", sd), "csv": sd == 0})
    if cfg.mpc.terminal_set == "tracking":  # what the terminal ingredients cost: RAMPC without them
        cfg_none = cfg.replace(mpc=dataclasses.replace(cfg.mpc, terminal_set="none"))
        for tr in cfg.tracking.trajectories:
            for sd in seeds:
                specs.append({**base, "config": cfg_none.to_dict(), "task": tr, "controller": "rampc",
                              "condition": "nominal", "variant": "terminal_none", "seed": sd,
                              "name": _run_name(f"track_{tr}_rampc_noterminal", sd), "csv": False})
    # obstacle seed 0 keeps every plan: the figure picks its snapshots by event (approach, passage, exit)
    t_all = tuple(k * cfg.dt for k in range(int(round(60.0 / cfg.dt))))
    for s in range(cfg.obstacle.seeds):
        for c in CONTROLLERS:
            specs.append({**base, "task": "obstacle", "controller": c, "seed": s, "name": f"obstacle_s{s:02d}_{c}",
                          "keep_plans_at_s": t_all if s == 0 else (), "csv": s == 0})
    return specs


def _variant_specs(vcfg: ScenarioConfig, variant: str, gamma: list[float],
                   controllers: tuple[str, ...] = VARIANT_CONTROLLERS) -> list[dict[str, Any]]:
    """The headline runs of another variant (not saved): the six trajectories × seeds and the obstacle task for
    the controllers the variant changes."""
    base = {"config": vcfg.to_dict(), "gamma": gamma, "out_dir": None, "variant": variant}
    specs: list[dict[str, Any]] = []
    for tr in vcfg.tracking.trajectories:
        for c in controllers:
            for sd in range(vcfg.tracking.seeds):
                specs.append({**base, "task": tr, "controller": c, "condition": "nominal", "seed": sd,
                              "name": f"{variant}_{_run_name(f'track_{tr}_{c}', sd)}"})
    for sd in range(vcfg.obstacle.seeds):
        for c in controllers:
            specs.append({**base, "task": "obstacle", "controller": c, "seed": sd,
                          "name": f"{variant}_obstacle_s{sd:02d}_{c}"})
    return specs


def aggregate_seeds(rs: list[dict[str, Any]]) -> dict[str, Any]:
    """One tracking cell over its seeds: ``mean_position_error_m`` is the mean of e over seeds (the meaning of
    the single-run key of earlier releases), with its standard deviation and the per-seed values; RMSE mean,
    max error max, violations and fallbacks summed, solve-time median of medians and p99 max."""
    rs = sorted(rs, key=lambda r: int(r.get("seed") or 0))
    ms = [r["metrics"] for r in rs]
    e = np.array([m["mean_position_error_m"] for m in ms])
    med = [m["solve_ms_median"] for m in ms if m["solve_ms_median"] is not None]
    p99 = [m["solve_ms_p99"] for m in ms if m["solve_ms_p99"] is not None]
    out: dict[str, Any] = {
        "seeds": len(ms),
        "mean_position_error_m": float(np.mean(e)),
        "std_position_error_m": float(np.std(e, ddof=1)) if e.size > 1 else 0.0,
        "per_seed": e.tolist(),
        "rmse_m": float(np.mean([m["rmse_m"] for m in ms])),
        "max_error_m": float(np.max([m["max_error_m"] for m in ms])),
        "constraint_violations": int(sum(m["constraint_violations"] for m in ms)),
        "solve_ms_median": float(np.median(med)) if med else None,
        "solve_ms_p99": float(np.max(p99)) if p99 else None,
        "fallbacks": int(sum(m["fallbacks"] for m in ms)),
    }
    lf = [m["longest_fallback_run"] for m in ms if m.get("longest_fallback_run") is not None]
    if lf:
        out["longest_fallback_run"] = int(max(lf))
    sat = [m["motor_saturation_fraction"] for m in ms if m.get("motor_saturation_fraction") is not None]
    if sat:
        out["motor_saturation_fraction"] = float(np.mean(sat))
    g = [m["gamma_exceedance_rate"] for m in ms if m.get("gamma_exceedance_rate") is not None]
    if g:
        out["gamma_exceedance_rate"] = float(np.mean(g))
        out["gamma_max_ratio"] = float(np.max([m["gamma_max_ratio"] for m in ms if m.get("gamma_max_ratio")
                                               is not None]))
    return out


def paired(row: dict[str, Any], a: str, b: str) -> dict[str, Any]:
    """The paired comparison of two controllers over the same seeds: d = e_b − e_a per seed."""
    ea, eb = np.asarray(row[a]["per_seed"]), np.asarray(row[b]["per_seed"])
    d = eb - ea
    return {"controllers": [a, b], "seeds": int(d.size), f"{a}_better_fraction": float(np.mean(d > 0)),
            "mean_difference_m": float(np.mean(d)), "std_difference_m": float(np.std(d, ddof=1)) if d.size > 1 else 0.0,
            "per_seed_difference_m": d.tolist()}


def variant_headline(vcfg: ScenarioConfig, variant: str, ch: Characterization, results: list[dict[str, Any]],
                     main: dict[str, Any], not_buildable: dict[str, str] | None = None) -> dict[str, Any]:
    """Tracking e per controller (mean ± std over seeds) and obstacle collisions of another variant;
    ``mpc_no_l1`` is the main run's (no part of it changes between variants)."""
    rs = [r for r in results if r.get("variant") == variant]
    nb = not_buildable or {}
    tracking: dict[str, dict[str, Any]] = {}
    for tr in vcfg.tracking.trajectories:
        for c in VARIANT_CONTROLLERS:
            cell = [r for r in rs if r["task"] == tr and r["controller"] == c]
            failed = [r["failed"] for r in cell if r.get("failed")] + ([nb[c]] if c in nb else [])
            if failed:
                tracking.setdefault(tr, {})[c] = {"seeds": 0, "not_buildable": failed[0]}
            elif cell:
                agg = aggregate_seeds(cell)
                tracking.setdefault(tr, {})[c] = {k: agg[k] for k in ("seeds", "mean_position_error_m",
                                                                      "std_position_error_m", "per_seed",
                                                                      "fallbacks", "constraint_violations")}
        if tr in main["tracking"] and "mpc_no_l1" in main["tracking"][tr]:
            m = main["tracking"][tr]["mpc_no_l1"]
            tracking.setdefault(tr, {})["mpc_no_l1"] = {k: m[k] for k in ("seeds", "mean_position_error_m",
                                                                          "std_position_error_m", "per_seed",
                                                                          "fallbacks", "constraint_violations")}
    obstacle = {}
    for c in VARIANT_CONTROLLERS:
        cell = [r for r in rs if r["task"] == "obstacle" and r["controller"] == c]
        failed = [r["failed"] for r in cell if r.get("failed")] + ([nb[c]] if c in nb else [])
        if failed:
            obstacle[c] = {"seeds": 0, "not_buildable": failed[0]}
        elif cell:
            clr = [r["metrics"]["min_clearance_m"] for r in cell]
            obstacle[c] = {"seeds": len(cell), "collisions": int(sum(r["metrics"]["collision"] for r in cell)),
                           "min_clearance_m": float(np.min(clr)),
                           "fallbacks": int(sum(r["metrics"]["fallbacks"] for r in cell))}
    if "mpc_no_l1" in main["obstacle"]:
        m = main["obstacle"]["mpc_no_l1"]
        obstacle["mpc_no_l1"] = {k: m[k] for k in ("seeds", "collisions", "min_clearance_m", "fallbacks")}
    return {"gamma_method": ch.method,
            "gamma": {a: ch.gamma(a).tolist() for a in ch.axes},
            "changes": departures(vcfg)[:4],
            "tracking": tracking, "obstacle": obstacle,
            "note": "mpc_no_l1 is the main run's: it has no adaptation, no filter, no Γ and no terminal set"}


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
                 "generators": tube.Z.n_generators if tube.Z is not None else None,
                 "tube_margin": float(tube.tube_margin), "tube_margin_basis": tube.tube_margin_basis.reason},
        "tracking": {},
        "tracking_disturbed": {},
        "obstacle": {},
        "l1_analysis": {a: {k: analysis["axes"][a][k] for k in ("k_m", "k_g", "norm_G_l1", "lambda_theta",
                                                                "lambda_xi", "condition_holds")} for a in axes},
        "wall_time_s": wall,
    }
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in results:
        if r["task"] == "obstacle" or r.get("variant") not in (None, "terminal_none"):
            continue
        key = ("tracking_terminal_none" if r.get("variant") == "terminal_none" else
               "tracking" if r["condition"] == "nominal" else "tracking_disturbed")
        groups.setdefault((key, r["task"], r["controller"]), []).append(r)
    for (key, task, c), rs in groups.items():
        summary.setdefault(key, {}).setdefault(task, {})[c] = aggregate_seeds(rs)
    summary["tracking_paired"] = {t: paired(row, "rampc", "ampc") for t, row in summary["tracking"].items()
                                  if "rampc" in row and "ampc" in row}
    for c in CONTROLLERS:
        rs = [r for r in results if r["task"] == "obstacle" and r["controller"] == c and not r.get("variant")]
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
            "longest_fallback_run": int(max(r["metrics"].get("longest_fallback_run", 0) for r in rs)),
            "solve_ms_median": _median([r["metrics"]["solve_ms_median"] for r in rs
                                        if r["metrics"]["solve_ms_median"] is not None]),
            "per_seed_min_clearance_m": clr,
        }
        sat = [r["metrics"]["motor_saturation_fraction"] for r in rs
               if r["metrics"].get("motor_saturation_fraction") is not None]
        if sat:  # plants that report actuator saturation (the motors model, rotorpy)
            summary["obstacle"][c]["motor_saturation_fraction"] = float(np.mean(sat))
        rates = [r["metrics"]["gamma_exceedance_rate"] for r in rs if r["metrics"].get("gamma_exceedance_rate")
                 is not None]
        if rates:  # the Γ monitor (RAMPC): the fraction of steps whose one-step residual left Γ
            summary["obstacle"][c]["gamma_exceedance_rate"] = float(np.mean(rates))
            summary["obstacle"][c]["gamma_exceedance_rate_max"] = float(np.max(rates))
    claims = evaluate_claims(summary)
    p1, p3 = claims["P1"], claims["P3"]
    summary["claims"] = {
        **claims,
        # the keys of earlier releases, now decided with the spread over seeds (P1) and from P3
        "rampc_better_than_ampc_on": [t for t, r in p1["measured"]["trajectories"].items() if r["rampc_better"]],
        "rampc_better_count": p1["measured"]["rampc_better_count"],
        "trajectories": p1["measured"]["of"],
        "paper_tracking_claim": p1["statement"],
        "tracking_claim_reproduced": p1["verdict"] == "reproduced",
        "paper_obstacle_claim": p3["statement"],
        "obstacle_claim_reproduced": p3["verdict"] == "reproduced",
    }
    summary["departures"] = departures(cfg)
    return summary


def reproduce(
    cfg: ScenarioConfig,
    out: Path,
    *,
    quick: bool = False,
    workers: int | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
    variant: str = "ours",
    compare_variant: bool = True,
) -> tuple[dict[str, Any], Characterization, ScenarioConfig]:
    """Run everything and write ``summary.json``, the runs and the config; returns (summary, Γ, config).

    ``variant``: ``"ours"`` (``cfg`` as given) or ``"paper"`` (:func:`~rampc.experiments.claims.paper_variant` of
    it). With ``compare_variant`` the other variant's headline numbers are computed beside (its own Γ; tracking
    e per controller over the same seeds, obstacle collisions) into ``summary["variants"]``; both effective
    configs are saved (``config.toml``, ``config_<other>.toml``).

    Figures and ``report.md`` are made on top of this by :func:`rampc.reports.markdown.write_all`
    (``rampc reproduce`` does both), keeping the experiments free of plotting.
    """
    from rampc.errors import ConfigurationError

    if variant not in VARIANTS:
        raise ConfigurationError(f"variant must be one of {list(VARIANTS)}; got {variant!r}")
    say = log or (lambda s: print(s, file=sys.stderr))
    if quick:
        cfg = quick_config(cfg)
    base_cfg = cfg
    cfg = variant_config(base_cfg, variant)
    other = next(v for v in VARIANTS if v != variant)
    ocfg = variant_config(base_cfg, other) if compare_variant else None
    if quick and ocfg is not None:  # the smoke test: one seed of the other variant
        ocfg = ocfg.replace(tracking=dataclasses.replace(ocfg.tracking, seeds=1))
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(dumps_toml(cfg.to_dict()))
    if ocfg is not None:
        (out / f"config_{other}.toml").write_text(dumps_toml(ocfg.to_dict()))
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    say(f"rampc {__version__}: reproduce into {out} (seed {cfg.seed}, variant {variant}"
        f"{', quick' if quick else ''})")
    say("characterising Γ (step responses and residual excitation)")
    ch = characterize(cfg, excitation_runs=1 if quick else None)  # None: as many as the coverage target needs
    och = characterize(ocfg, excitation_runs=1 if quick else None) if ocfg is not None else None
    wall["characterize"] = time.perf_counter() - t0
    W = ch.W()
    tube_ctrl = make_controller("rampc", cfg, W)
    tube = tube_ctrl.mpc
    assert isinstance(tube, TubeMPC)
    gamma = [float(v) for v in ch.gamma_vector()]
    specs = _specs(cfg, gamma, out)
    not_buildable: dict[str, str] = {}
    if ocfg is not None and och is not None:
        # the other variant's tube may not exist (the paper's step-response Γ can empty U ⊖ KZ): checked once here
        ctrls: tuple[str, ...] = VARIANT_CONTROLLERS
        try:
            make_controller("rampc", ocfg, och.W())
        except EmptyTightenedSetError as e:
            not_buildable["rampc"] = f"{type(e).__name__}: {e}"
            ctrls = tuple(c for c in ctrls if c != "rampc")
        specs += _variant_specs(ocfg, other, [float(v) for v in och.gamma_vector()], ctrls)
    n_workers = workers if workers is not None else min(2, os.cpu_count() or 1)
    t1 = time.perf_counter()
    say(f"simulations: {len(specs)} runs on {n_workers} worker(s)")
    results = run_specs(specs, n_workers, Progress(len(specs), "simulations", progress, log=None if progress else say))
    wall["simulations"] = time.perf_counter() - t1
    analysis = analyze(cfg)
    summary = summarize(cfg, ch, tube, results, analysis, wall)
    summary["variant"] = variant
    summary["variants"] = {}
    if ocfg is not None and och is not None:
        summary["variants"][other] = variant_headline(ocfg, other, och, results, summary, not_buildable)
    summary["residual_outside_gamma"] = residual_exceedance(cfg, ch, out)
    (out / "characterization.json").write_text(json.dumps(ch.to_dict(), indent=2))
    wall["total"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary, ch, cfg

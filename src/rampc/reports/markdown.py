"""``report.md`` of `rampc reproduce`: the figures, the tables and whether the paper's claims held."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rampc.closed_loop.controllers import CONTROLLERS
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.runner import DISTURBED


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f} %"


def _f(v: Any, nd: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def write_all(cfg: ScenarioConfig, out: Path, summary: dict[str, Any], ch: Any, quick: bool = False) -> Path:
    """Figures (``rampc.plotting``), then ``report.md``; the figure list and time go into ``summary.json``."""
    import json
    import time

    from rampc.plotting.figures import make_figures

    t = time.perf_counter()
    summary["figures"] = make_figures(cfg, out, summary, ch)
    summary["wall_time_s"]["figures"] = time.perf_counter() - t
    summary["wall_time_s"]["total"] = summary["wall_time_s"].get("total", 0.0) + summary["wall_time_s"]["figures"]
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return write_report(cfg, out, summary, quick=quick)


def _figure(L: list[str], name: str, alt: str) -> None:
    """A figure of the report with its one-sentence caption (what to look at)."""
    from rampc.plotting.figures import CAPTIONS

    L.append(f"\n![{alt}]({name})\n\n*{CAPTIONS[name]}*\n")


def _measured_text(cid: str, cl: dict[str, Any]) -> str:
    """One line of the measured numbers behind a claim's verdict."""
    m = cl.get("measured") or {}
    if cid == "P1" and m:
        frac = [r["rampc_better_seed_fraction"] for r in m["trajectories"].values()]
        fr = "" if any(f is None for f in frac) else f"; RAMPC wins on {min(frac):.0%}–{max(frac):.0%} of the seeds"
        return f"RAMPC better on {m['rampc_better_count']} of {m['of']} trajectories{fr}"
    if cid == "P2" and m:
        r = m["ampc_over_rampc_e"]
        return (f"e(AMPC)/e(RAMPC) = {min(r.values()):.2f}–{max(r.values()):.2f}; within "
                f"[{m['band'][0]:.2f}, {m['band'][1]:.2f}] on {len(m['within_band'])} of {len(r)}")
    if cid == "P3" and m:
        return (f"collisions: RAMPC {m['rampc_collisions']}/{m['seeds']}, AMPC {m['ampc_collisions']}/{m['seeds']} "
                f"seeds; min clearance RAMPC {m['rampc_min_clearance_m']:.3f} m")
    if cid == "P4" and m:
        return "(16) / step deviation: " + ", ".join(f"{a} {v:.1e}" for a, v in
                                                      m["bound_over_step_deviation"].items())
    if cid == "P5" and m:
        d = m["degradation_e_disturbed_over_nominal"]
        return "e disturbed / nominal: " + "; ".join(
            f"{t} RAMPC {r['rampc_degradation']:.2f}×, MPC without ℓ1 {r['mpc_no_l1_degradation']:.2f}×"
            for t, r in d.items())
    return "–"


def _claims_section(L: list[str], s: dict[str, Any]) -> None:
    c = s["claims"]
    ids = [k for k in ("P1", "P2", "P3", "P4", "P5") if isinstance(c.get(k), dict)]
    L.append("## The paper's claims, checked\n")
    L.append("Each verdict is computed from the numbers below by `rampc.experiments.claims` (thresholds stated "
             "there): reproduced, partly, or not reproduced — with the measured reason when not.\n")
    L.append("| | claim of the paper | measured here | verdict | why, when not |\n|---|---|---|---|---|")
    for k in ids:
        cl = c[k]
        L.append(f"| {k} | {cl['statement']} | {_measured_text(k, cl)} | **{cl['verdict']}** | "
                 f"{cl.get('reason') or ''} |")
    L.append("")
    bad = [k for k in ids if c[k]["verdict"] != "reproduced"]
    if bad:
        L.append(f"**Not (fully) reproduced in this simulation: {', '.join(bad)}** (reasons in the table).\n")


def _departures_section(L: list[str], s: dict[str, Any]) -> None:
    dep = s.get("departures") or []
    if not dep:
        return
    L.append("## Where this run departs from the paper\n")
    L.append("Generated from the effective configuration (`config.toml`):\n")
    L.append("| what | paper | this run |\n|---|---|---|")
    for d in dep:
        L.append(f"| {d['what']} | {d['paper']} | {d['ours']} |")
    L.append("")


def _cell(m: dict[str, Any] | None) -> str:
    if not m:
        return "–"
    if m.get("not_buildable"):
        return "not buildable"
    if "std_position_error_m" in m and m.get("seeds", 1) > 1:
        return f"{m['mean_position_error_m']:.3f} ± {m['std_position_error_m']:.3f}"
    return f"{m['mean_position_error_m']:.3f}"


def _variant_section(L: list[str], s: dict[str, Any]) -> None:
    vs = s.get("variants") or {}
    main = s.get("variant", "ours")
    for name, v in vs.items():
        L.append(f"## The {name} variant beside this run ({main})\n")
        ch = "; ".join(f"{d['what']}: {d['ours']}" for d in v.get("changes", []))
        L.append(f"What it changes: {ch}. Its Γ ({v['gamma_method']} method): "
                 + ", ".join(f"{a} {g[0]:.3g} m / {g[1]:.3g} m/s" for a, g in v["gamma"].items())
                 + f". {v.get('note', '')}.\n")
        nb = {c: m["not_buildable"] for row in v["tracking"].values() for c, m in row.items()
              if m.get("not_buildable")}
        for c, msg in nb.items():
            L.append(f"**{c} cannot be built in the {name} variant**: {msg}\n")
        ctrls = [c for c in CONTROLLERS if any(c in row for row in v["tracking"].values())]
        L.append("| trajectory | " + " | ".join(f"{c}: {main} / {name}" for c in ctrls) + " |")
        L.append("|---|" + "---|" * len(ctrls))
        for tr, row in v["tracking"].items():
            L.append(f"| {tr} | " + " | ".join(f"{_cell(s['tracking'].get(tr, {}).get(c))} / {_cell(row.get(c))}"
                                               for c in ctrls) + " |")
        ob = v.get("obstacle") or {}
        L.append("\nObstacle collisions (" + main + " / " + name + "): " + ", ".join(
            f"{c} {s['obstacle'][c]['collisions']}/{s['obstacle'][c]['seeds']} / "
            + ("not buildable" if m.get("not_buildable") else f"{m['collisions']}/{m['seeds']}")
            for c, m in ob.items() if c in s["obstacle"]) + ".\n")


def write_report(cfg: ScenarioConfig, out: Path, s: dict[str, Any], quick: bool = False) -> Path:
    L: list[str] = []
    L.append("# rampc reproduce — robust adaptive MPC on a simulated quadrotor\n")
    L.append(f"rampc {s['version']}, seed {s['seed']}{' — **quick mode** (short runs, few seeds)' if quick else ''}. "
             f"Everything below is what this simulation gave; the effective configuration is `config.toml`.\n")
    pl = s.get("plant") or {"plant": "quadrotor"}
    if pl.get("plant") == "rotorpy":
        L.append(f"**Plant: rotorpy's multirotor** (third-party simulator; vehicle `{pl.get('vehicle')}`, true mass "
                 f"× {pl.get('mass_scale')}, wind model `{pl.get('wind_model')}`) behind rampc's nominal-mass "
                 "autopilot (`rampc.plants.rotorpy`); Γ was characterised on this plant.\n")
    else:
        L.append("**Plant: the project's quadrotor** (`rampc.plants.Quadrotor`, `docs/quadrotor.md`).\n")
    ob = s["obstacle"]
    _claims_section(L, s)
    _departures_section(L, s)
    _variant_section(L, s)
    L.append("## Model error Γ\n")
    L.append(f"Characterised on the ℓ1-controlled quadrotor (method used for the tube: **{s['gamma_method']}**; "
             f"margin {s['gamma_characterization']['residual']['x']['margin']}). Step deviation is the paper's "
             "measurement (‖x − x_id‖ after reference steps); the one-step residual is the disturbance of (17) that "
             "the tube's Z must absorb; the step residual shows why steps are not used for W (a reference jump "
             "moves the ideal model's velocity within one sample).\n")
    L.append("| axis | Γ position [m] | Γ velocity [m/s] | step deviation (pos, vel) | step residual (pos, vel) "
             "| bound (16) | Z extent (pos, vel) |\n|---|---|---|---|---|---|---|")
    gc = s["gamma_characterization"]
    for a in ("x", "y", "z"):
        sd = gc["step_deviation"][a]["observed_max"]
        sr = gc["step_residual"][a]["observed_max"]
        L.append(f"| {a} | {s['gamma'][a]['position_m']:.4f} | {s['gamma'][a]['velocity_m_s']:.4f} | "
                 f"{sd[0]:.3f}, {sd[1]:.3f} | {sr[0]:.4f}, {sr[1]:.3f} | {gc['theory_ideal_deviation_16'][a]:.3g} | "
                 f"{s['z_extent'][a]['position_m']:.3f}, {s['z_extent'][a]['velocity_m_s']:.3f} |")
    L.append(f"\nThe bound (16) is many orders of magnitude above what is observed (its (12) term uses e^(wρmax)); "
             f"the paper's 'lessons learned' say the same. Z: ε-outer mRPI, s = {s['mrpi']['s']} terms, "
             f"{s['mrpi']['generators']} generators, certified: {_f(s['mrpi']['certified'])}"
             + (f"; used enlarged by 1 + κ, {s['mrpi']['tube_margin_basis']} (the plans' verification tolerance "
                "absorbed: docs/theory.md)" if s["mrpi"].get("tube_margin_basis") else "") + ".\n")
    ex = s.get("residual_outside_gamma", {})
    if ex:
        worst = max(((k, a, c, v) for k, d in ex.items() for a, dd in d.items() for c, v in dd.items()),
                    key=lambda t: t[3])
        L.append(f"During the RAMPC tracking runs the one-step model error left Γ in at most "
                 f"{100 * worst[3]:.1f} % of the steps ({worst[0]}, axis {worst[1]}, {worst[2]}): Γ is an "
                 "empirical set, not a guarantee, and the tube's invariance argument holds only while it does.\n")
    cov = (gc.get("coverage") or {}).get("x")
    if cov:
        L.append(f"Coverage (scenario approach, per axis): {cov['statement']} "
                 f"({cov['excitation_runs']} excitation runs; target confidence 1 − {cov['target_beta']:.0e}).\n")
    cond = gc.get("conditions")
    if cond:
        mass = (f"mass {cond['mass_kg']} kg" if "mass_kg" in cond else
                f"{cond.get('vehicle')} at {cond.get('mass_scale')} × its nominal mass")
        L.append(f"Characterised on the {cond.get('plant', 'quadrotor')} plant at: wind {cond['wind_speed_m_s']} m/s, "
                 f"turbulence {cond['turbulence_std_m_s']} m/s, {mass}. {cond['note']}.\n")
    _figure(L, "model_error.png", "model error")
    L.append("## Tracking (nominal plant)\n")
    L.append("Average position error e [m] (the paper's metric), per trajectory and controller; identical weights "
             f"(q = {cfg.mpc.q}, r = {cfg.mpc.r}, p = {cfg.mpc.p}, N = {cfg.mpc.horizon}) and constraints for the "
             "MPCs.\n")
    n_seeds = next(iter(next(iter(s["tracking"].values())).values())).get("seeds", 1)
    L.append(f"Mean ± standard deviation over {n_seeds} seeds (measurement noise, turbulence, start offset); the "
             "last column is the paired comparison: the share of seeds on which RAMPC's e is below AMPC's.\n")
    L.append("| trajectory | " + " | ".join(CONTROLLERS) + " | RAMPC < AMPC (seeds) |")
    L.append("|---|" + "---|" * (len(CONTROLLERS) + 1))
    for tr, row in s["tracking"].items():
        pr = (s.get("tracking_paired") or {}).get(tr)
        frac = f"{pr['rampc_better_fraction']:.0%} of {pr['seeds']}" if pr else "–"
        L.append(f"| {tr} | " + " | ".join(_cell(row[cn]) for cn in CONTROLLERS) + f" | {frac} |")
    best = {tr: min(row, key=lambda cn: row[cn]["mean_position_error_m"]) for tr, row in s["tracking"].items()}
    L.append("\nLowest e per trajectory: " + ", ".join(f"{tr}: {cn}" for tr, cn in best.items()) + ". ")
    nonad = [tr for tr, row in s["tracking"].items()
             if row["mpc_no_l1"]["mean_position_error_m"] <= row["rampc"]["mean_position_error_m"]]
    if nonad:
        L.append(f"On the nominal plant the non-adaptive MPC is at least as accurate as RAMPC on {len(nonad)} of "
                 f"{len(s['tracking'])} trajectories ({', '.join(nonad)}): the ℓ1 layer pays off under model "
                 "error (next section), not here. Why AMPC trails RAMPC in this simulation: docs/quadrotor.md.\n")
    L.append("\nΓ left = the share of steps whose one-step model residual left Γ (the tube's premise; RAMPC's "
             "run-time monitor), beside the constraint violations it is meant to prevent.\n")
    L.append("\n| trajectory | controller | RMSE [m] | max error [m] | violations | Γ left | solve median / p99 [ms] | "
             "fallbacks | longest fallback run | motors saturated |\n|---|---|---|---|---|---|---|---|---|---|")
    for tr, row in s["tracking"].items():
        for cn in CONTROLLERS:
            m = row[cn]
            L.append(f"| {tr} | {cn} | {_f(m['rmse_m'])} | {_f(m['max_error_m'])} | {m['constraint_violations']} | "
                     f"{_pct(m.get('gamma_exceedance_rate'))} | "
                     f"{_f(m['solve_ms_median'])} / {_f(m['solve_ms_p99'])} | {m['fallbacks']} | "
                     f"{m.get('longest_fallback_run', '–')} | {_pct(m.get('motor_saturation_fraction'))} |")
    _figure(L, "tracking_error.png", "tracking error")
    _figure(L, "trajectories_3d.png", "trajectories")
    tn = s.get("tracking_terminal_none") or {}
    if tn:
        L.append("## Terminal ingredients for tracking: what they cost\n")
        L.append("RAMPC's tube MPC has an artificial steady state, an offset cost and the invariant set for tracking "
                 "as terminal constraint (recursive feasibility for any piecewise-constant reference, Limon et al. "
                 "2010; not in the paper). The same runs without them (the paper's (20)–(21)):\n")
        L.append("| trajectory | e with [m] | e without [m] | ratio | violations with / without | fallbacks with / "
                 "without |\n|---|---|---|---|---|---|")
        for tr, row in tn.items():
            w, wo = s["tracking"][tr]["rampc"], row["rampc"]
            L.append(f"| {tr} | {w['mean_position_error_m']:.4f} | {wo['mean_position_error_m']:.4f} | "
                     f"{w['mean_position_error_m'] / wo['mean_position_error_m']:.3f} | "
                     f"{w['constraint_violations']} / {wo['constraint_violations']} | {w['fallbacks']} / "
                     f"{wo['fallbacks']} |")
        L.append("")
    if s["tracking_disturbed"]:
        L.append(f"## Adaptation: +{round(100 * (DISTURBED['mass_factor'] - 1))} % mass and "
                 f"{DISTURBED['wind_m_s']} m/s wind\n")
        L.append("| trajectory | controller | e nominal [m] | e disturbed [m] | ratio | violations | Γ left |\n"
                 "|---|---|---|---|---|---|---|")
        for tr, row in s["tracking_disturbed"].items():
            for cn in CONTROLLERS:
                en = s["tracking"][tr][cn]["mean_position_error_m"]
                ed = row[cn]["mean_position_error_m"]
                L.append(f"| {tr} | {cn} | {en:.3f} | {ed:.3f} | {ed / en:.2f} | {row[cn]['constraint_violations']} | "
                         f"{_pct(row[cn].get('gamma_exceedance_rate'))} |")
        _figure(L, "estimates.png", "estimates")
    L.append("## Obstacle avoidance\n")
    o = cfg.obstacle
    L.append(f"Cylinder radius {o.radius_m} m at {tuple(o.center_m)}, vehicle radius {o.vehicle_radius_m} m; the "
             f"desired path wraps around it at {o.path_radius_m} m from the axis (grazing the inflated cylinder) at "
             f"{o.speed_m_s} m/s; wind {o.wind_speed_m_s} m/s from a seeded direction plus turbulence "
             f"σ = {o.turbulence_std_m_s} m/s. One half-plane per stage, tangent to the inflated cylinder at the "
             "previous plan, tightened by Z for RAMPC only. Collision: the position (plus the vehicle radius) inside "
             "the cylinder at any integration instant.\n")
    L.append("| controller | seeds | collisions | collision rate | min clearance [m] | median min clearance [m] | "
             "e [m] | fallbacks (longest run) | motors saturated | Γ left (mean / max over seeds) |\n"
             "|---|---|---|---|---|---|---|---|---|---|")
    for cn, m in ob.items():
        gl = (f"{_pct(m['gamma_exceedance_rate'])} / {_pct(m['gamma_exceedance_rate_max'])}"
              if "gamma_exceedance_rate" in m else "–")
        L.append(f"| {cn} | {m['seeds']} | {m['collisions']} | {m['collision_rate']:.2f} | "
                 f"{m['min_clearance_m']:.3f} | {m['median_min_clearance_m']:.3f} | {m['mean_position_error_m']:.3f} "
                 f"| {m['fallbacks']} ({m.get('longest_fallback_run', '–')}) | "
                 f"{_pct(m.get('motor_saturation_fraction'))} | {gl} |")
    _figure(L, "obstacle_top.png", "obstacle")
    L.append("## ℓ1 design (rampc analyze)\n")
    L.append("| axis | k_m | k_g | ‖G‖ℓ1 | λθ | λξ | (6) holds |\n|---|---|---|---|---|---|---|")
    for a, d in s["l1_analysis"].items():
        L.append(f"| {a} | {', '.join(f'{k:.3f}' for k in d['k_m'])} | {d['k_g']:.3f} | {d['norm_G_l1']:.4f} | "
                 f"{d['lambda_theta']:.4f} | {d['lambda_xi']:.4f} | {_f(d['condition_holds'])} |")
    w = s["wall_time_s"]
    L.append(f"\nWall time: characterisation {w.get('characterize', 0):.1f} s, simulations "
             f"{w.get('simulations', 0):.1f} s, figures {w.get('figures', 0):.1f} s.\n")
    path = out / "report.md"
    path.write_text("\n".join(L))
    return path

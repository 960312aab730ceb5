"""Figures of `rampc reproduce` (PNG, matplotlib Agg). Core modules never import this package."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Rectangle

from rampc.bounds.empirical import residuals
from rampc.closed_loop.controllers import CONTROLLERS
from rampc.closed_loop.simulate import SimulationResult
from rampc.experiments.axes import axis_controllers
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.scenario import obstacle_task

COLORS = {"rampc": "#1f5fbf", "ampc": "#e07b00", "l1_only": "#7f7f7f", "mpc_no_l1": "#2ca02c"}
LABELS = {"rampc": "RAMPC (tube MPC + ℓ1)", "ampc": "AMPC (nominal MPC + ℓ1)", "l1_only": "ℓ1 only",
          "mpc_no_l1": "nominal MPC, no ℓ1"}


def _save(fig: Any, out: Path, name: str, dpi: int) -> str:
    """Lay out, write ``out/name`` and close the figure; returns the file name."""
    fig.tight_layout()
    fig.savefig(out / name, dpi=dpi)
    plt.close(fig)
    return name


def _load(out: Path, name: str) -> SimulationResult | None:
    p = out / "runs" / name
    return SimulationResult.load(p) if p.with_suffix(".npz").exists() else None


def fig_trajectories(out: Path, summary: dict[str, Any]) -> str:
    names = list(summary["tracking"])
    fig = plt.figure(figsize=(15, 9))
    for i, tr in enumerate(names):
        ax = fig.add_subplot(2, 3, i + 1, projection="3d")
        first = _load(out, f"track_{tr}_rampc")
        if first is None:
            continue
        ax.plot(first.ref[:, 0], first.ref[:, 2], first.ref[:, 4], "k--", lw=1.2, label="desired")
        for c in ("rampc", "ampc", "mpc_no_l1"):
            r = _load(out, f"track_{tr}_{c}")
            if r is not None:
                ax.plot(r.x_true[:, 0], r.x_true[:, 2], r.x_true[:, 4], color=COLORS[c], lw=1.0, label=LABELS[c])
        pts = first.ref[:, 0::2]
        mid = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
        span = max(1.0, float(np.max(pts.max(axis=0) - pts.min(axis=0)))) / 2 + 0.2
        ax.set_xlim(mid[0] - span, mid[0] + span)
        ax.set_ylim(mid[1] - span, mid[1] + span)
        ax.set_zlim(mid[2] - span, mid[2] + span)
        e = summary["tracking"][tr]
        ax.set_title(f"{tr}\ne: RAMPC {e['rampc']['mean_position_error_m']:.3f} m, "
                     f"AMPC {e['ampc']['mean_position_error_m']:.3f} m", fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        if i == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Tracking: desired and flown trajectories (nominal plant)")
    return _save(fig, out, "trajectories_3d.png", 110)


def fig_tracking_error(out: Path, summary: dict[str, Any]) -> str:
    tr = summary["tracking"]
    names = list(tr)
    fig, ax = plt.subplots(figsize=(11, 5))
    w = 0.2
    x = np.arange(len(names))
    for j, c in enumerate(CONTROLLERS):
        vals = [tr[n][c]["mean_position_error_m"] for n in names]
        bars = ax.bar(x + (j - 1.5) * w, vals, w, color=COLORS[c], label=LABELS[c])
        for b, v in zip(bars, vals, strict=True):
            ax.text(b.get_x() + b.get_width() / 2, v, f"{v:.3f}", ha="center", va="bottom", fontsize=6, rotation=90)
    ax.set_xticks(x)
    ax.set_xticklabels(names)
    ax.set_ylabel("average position error e [m]")
    ax.set_yscale("log")
    ax.set_title("Tracking error per trajectory and controller (cf. Fig. 3 of the paper)")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4)
    ax.grid(axis="y", alpha=0.3, which="both")
    return _save(fig, out, "tracking_error.png", 120)


def fig_obstacle(cfg: ScenarioConfig, out: Path, summary: dict[str, Any], snapshots: tuple[float, ...]) -> str:
    _, cyl = obstacle_task(cfg)
    runs = {c: _load(out, f"obstacle_s00_{c}") for c in ("rampc", "ampc")}
    zx = summary["z_extent"]["x"]["position_m"]
    zy = summary["z_extent"]["y"]["position_m"]
    fig, axes = plt.subplots(1, len(snapshots) + 1, figsize=(6 * len(snapshots) + 6, 5.5))
    for ax, ts in zip(axes[:-1], snapshots, strict=True):
        ax.add_patch(Circle(cyl.center_m, cyl.radius_m, color="k"))
        ax.add_patch(Circle(cyl.center_m, cyl.keep_out_m, fill=False, ls=":", color="k", lw=1))
        ref = next(iter(r for r in runs.values() if r is not None)).ref
        ax.plot(ref[:, 0], ref[:, 2], color="red", lw=1.5, label="desired")
        for c, r in runs.items():
            if r is None:
                continue
            k = int(round(ts / r.dt))
            ax.plot(r.x_true[: k + 1, 0], r.x_true[: k + 1, 2], color=COLORS[c], lw=2, label=f"{LABELS[c]}: flown")
            plan = r.plans.get(k)
            if plan is not None:
                ax.plot(plan[:, 0], plan[:, 2], "--", color=COLORS[c], lw=1.5, label=f"{c}: predicted")
                if c == "rampc":
                    for p in plan[::3]:
                        ax.add_patch(Rectangle((p[0] - zx, p[2] - zy), 2 * zx, 2 * zy, fill=False,
                                               color=COLORS[c], alpha=0.35, lw=0.8))
                    ax.plot(plan[0, 0], plan[0, 2], "o", color="m", ms=5, label="RAMPC nominal x₀*")
            hit = np.flatnonzero(r.clearance_m[: k + 1] < 0)
            if hit.size:
                ax.plot(r.x_true[hit[0], 0], r.x_true[hit[0], 2], "x", color="red", ms=12, mew=3,
                        label=f"{c}: collision")
        ax.set_aspect("equal")
        ax.set_xlim(-2.3, 1.3)
        ax.set_ylim(-1.3, 1.3)
        ax.set_title(f"t = {ts:.2f} s (seed 0; boxes: tube Z around the RAMPC plan)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=6, loc="lower left")
    ax = axes[-1]
    for c in CONTROLLERS:
        r = _load(out, f"obstacle_s00_{c}")
        if r is not None:
            ax.plot(r.t, r.clearance_m, color=COLORS[c], label=LABELS[c])
    ax.axhline(0, color="k", lw=1)
    ax.set_ylim(-0.3, 0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("clearance to the inflated cylinder [m]")
    ob = summary["obstacle"]
    ax.set_title("clearance, seed 0; collision rate over seeds: " + ", ".join(
        f"{c} {ob[c]['collisions']}/{ob[c]['seeds']}" for c in ob))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.suptitle("Obstacle avoidance from above (cf. Fig. 5 of the paper)")
    return _save(fig, out, "obstacle_top.png", 110)


def fig_estimates(out: Path) -> str | None:
    nom, dis = _load(out, "track_circle_rampc"), _load(out, "track_circle_rampc_disturbed")
    if nom is None:
        return None
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    names = ["θ̂_p", "θ̂_v", "ξ̂"]
    for col, (r, title) in enumerate(((nom, "nominal plant"), (dis, "+30 % mass, 3 m/s wind along x"))):
        if r is None:
            continue
        for i, a in enumerate("xyz"):
            ax = axes[i, col]
            for j in range(3):
                ax.plot(r.t, r.rho_hat[:, 3 * i + j], label=names[j])
            ax.set_ylabel(f"axis {a}")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(f"RAMPC ℓ1 estimates, circle, {title}")
                ax.legend(fontsize=7, ncol=3)
        axes[2, col].set_xlabel("t [s]")
    return _save(fig, out, "estimates.png", 110)


def fig_model_error(cfg: ScenarioConfig, out: Path, summary: dict[str, Any]) -> str | None:
    r = _load(out, "track_circle_rampc_disturbed") or _load(out, "track_circle_rampc")
    if r is None:
        return None
    ctrls = axis_controllers(cfg.dt, cfg.l1)
    fig, axes = plt.subplots(2, 3, figsize=(14, 6), sharex=True)
    for i, a in enumerate("xyz"):
        A, B = ctrls[a].ideal_model
        g = residuals(r.x_meas[:, 2 * i : 2 * i + 2], r.r[:-1, i : i + 1], A, B)
        gam = summary["gamma"][a]
        for j, (lab, key) in enumerate((("position [m]", "position_m"), ("velocity [m/s]", "velocity_m_s"))):
            ax = axes[j, i]
            ax.plot(r.t[:-1], g[:, j], lw=0.6, color="#1f5fbf")
            ax.axhline(gam[key], color="r", ls="--", lw=1)
            ax.axhline(-gam[key], color="r", ls="--", lw=1, label="±Γ (tube's W)")
            out_frac = float(np.mean(np.abs(g[:, j]) > gam[key]))
            ax.set_title(f"axis {a}, {lab}: outside Γ in {100 * out_frac:.1f} % of steps", fontsize=9)
            ax.grid(alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("One-step deviation from the ideal model (15) during RAMPC flight vs Γ "
                 f"({r.task}, {r.meta.get('condition', '')}); (16) bounds: " + ", ".join(
                     f"{a} {summary['gamma_characterization']['theory_ideal_deviation_16'][a]:.2g}" for a in "xyz"))
    return _save(fig, out, "model_error.png", 110)


def plot_run(result: SimulationResult, path: str | Path) -> Path:
    """One run at a glance: positions vs reference, ℓ1 references r, commands u and estimates, per axis."""
    fig, axes = plt.subplots(4, 3, figsize=(14, 10), sharex=True)
    for i, a in enumerate("xyz"):
        ax = axes[0, i]
        ax.plot(result.t, result.ref[:, 2 * i], "k--", lw=1, label="desired")
        ax.plot(result.t, result.x_true[:, 2 * i], color=COLORS.get(result.controller, "C0"), label="flown")
        if np.isfinite(result.x0_plan).any():
            ax.plot(result.t, result.x0_plan[:, 2 * i], ":", color="m", lw=1, label="MPC x₀*")
        ax.set_title(f"p_{a} [m]")
        axes[1, i].plot(result.t, result.r[:, i])
        axes[1, i].set_title(f"r_{a} (ℓ1 reference) [m]")
        axes[2, i].plot(result.t, result.u[:, i])
        axes[2, i].set_title(f"u_{a} [{'m/s' if a == 'z' else 'm/s²'}]")
        for j, lab in enumerate(("θ̂_p", "θ̂_v", "ξ̂")):
            axes[3, i].plot(result.t, result.rho_hat[:, 3 * i + j], label=lab)
        axes[3, i].set_title(f"estimates, axis {a}")
        axes[3, i].set_xlabel("t [s]")
        for r in range(4):
            axes[r, i].grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[3, 0].legend(fontsize=7)
    m = result.metrics()
    fig.suptitle(f"{result.controller} on {result.task}: e = {m['mean_position_error_m']:.3f} m, "
                 f"fallbacks {m['fallbacks']}, violations {m['constraint_violations']}")
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p


def make_figures(cfg: ScenarioConfig, out: Path, summary: dict[str, Any], ch: Any) -> list[str]:
    from rampc.experiments.reproduce import OBSTACLE_SNAPSHOTS_S

    figs = [
        fig_trajectories(out, summary),
        fig_tracking_error(out, summary),
        fig_obstacle(cfg, out, summary, OBSTACLE_SNAPSHOTS_S),
        fig_estimates(out),
        fig_model_error(cfg, out, summary),
    ]
    return [f for f in figs if f]

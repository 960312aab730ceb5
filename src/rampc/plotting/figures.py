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


STYLES = {"rampc": "-", "ampc": "-.", "l1_only": (0, (1, 1)), "mpc_no_l1": ":"}
UNITS = {"x": ("1/s²", "1/s", "m/s²"), "y": ("1/s²", "1/s", "m/s²"), "z": ("1/s", "(m/s)/(m/s)", "m/s")}
"""Units of θ̂_p, θ̂_v, ξ̂ per axis: the ℓ1 input is an acceleration on x, y and a velocity on z."""


def _save(fig: Any, out: Path, name: str, dpi: int) -> str:
    """Write ``out/name`` (the figure is laid out by its constrained layout) and close it; returns the name."""
    fig.savefig(out / name, dpi=dpi)
    plt.close(fig)
    return name


def _load(out: Path, name: str) -> SimulationResult | None:
    p = out / "runs" / name
    return SimulationResult.load(p) if p.with_suffix(".npz").exists() else None


def build_trajectories(out: Path, summary: dict[str, Any]) -> Any:
    """Desired and flown paths in 3-D, one panel per trajectory, equal aspect, one shared legend."""
    names = list(summary["tracking"])
    fig = plt.figure(figsize=(15, 10), layout="constrained")
    handles: dict[str, Any] = {}
    for i, tr in enumerate(names):
        ax = fig.add_subplot(2, 3, i + 1, projection="3d")
        first = _load(out, f"track_{tr}_rampc")
        if first is None:
            continue
        (h,) = ax.plot(first.ref[:, 0], first.ref[:, 2], first.ref[:, 4], color="k", ls="--", lw=1.0, zorder=1)
        handles["desired"] = h
        for c in ("ampc", "mpc_no_l1", "rampc"):  # RAMPC drawn last: on top
            r = _load(out, f"track_{tr}_{c}")
            if r is not None:
                (h,) = ax.plot(r.x_true[:, 0], r.x_true[:, 2], r.x_true[:, 4], color=COLORS[c], ls=STYLES[c],
                               lw=1.6 if c == "rampc" else 1.2)
                handles[LABELS[c]] = h
        pts = first.ref[:, 0::2]
        lo, hi = pts.min(axis=0) - 0.15, pts.max(axis=0) + 0.15
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-3)))  # equal aspect: metres are metres on every axis
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(plt.MaxNLocator(3))
        ax.tick_params(labelsize=7)
        e = summary["tracking"][tr]
        ax.set_title(f"{tr}: e RAMPC {e['rampc']['mean_position_error_m']:.3f} m, AMPC "
                     f"{e['ampc']['mean_position_error_m']:.3f} m", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("y [m]", fontsize=8)
        ax.set_zlabel("z [m]", fontsize=8)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=4, fontsize=10)
    fig.suptitle("Tracking, nominal plant, seed 0: desired (dashed black) and flown paths")
    return fig


def _bars(ax: Any, table: dict[str, Any], title: str) -> None:
    names = list(table)
    w = 0.2
    x = np.arange(len(names))
    top = 0.0
    for j, c in enumerate(CONTROLLERS):
        vals = np.array([table[n][c]["mean_position_error_m"] for n in names])
        err = np.array([table[n][c].get("std_position_error_m", 0.0) for n in names])
        ax.bar(x + (j - 1.5) * w, vals, w, yerr=err, capsize=2, color=COLORS[c], label=LABELS[c],
               error_kw={"lw": 0.8})
        for xi, v, e in zip(x + (j - 1.5) * w, vals, err, strict=True):
            ax.text(xi, v + e, f" {v:.3f}", ha="center", va="bottom", fontsize=7, rotation=90)
        top = max(top, float(np.max(vals + err)))
    ax.set_ylim(0, top * 1.35)
    ax.set_xticks(x)
    ax.set_xticklabels(names, fontsize=9)
    ax.set_ylabel("average position error e [m]")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)


def build_tracking_error(summary: dict[str, Any]) -> Any:
    """Fig. 3 analogue: e per trajectory and controller on a linear axis, ±1 std over seeds; disturbed beside."""
    dis = summary.get("tracking_disturbed") or {}
    fig, axes = plt.subplots(1, 2 if dis else 1, figsize=(15 if dis else 11, 5.5), layout="constrained",
                             gridspec_kw={"width_ratios": [3, 1]} if dis else None, squeeze=False)
    n = next(iter(next(iter(summary["tracking"].values())).values())).get("seeds", 1)
    _bars(axes[0, 0], summary["tracking"], f"nominal plant (mean ± 1 std over {n} seeds)")
    if dis:
        _bars(axes[0, 1], dis, "+30 % mass, 3 m/s wind")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=10)
    fig.suptitle("Tracking error per trajectory and controller (cf. Fig. 3 of the paper)")
    return fig


def obstacle_events(r: SimulationResult, center_x: float, lead_m: float = 0.5) -> list[tuple[str, float]]:
    """Snapshot times chosen by the task's events along the desired path: the approach (the reference
    ``lead_m`` before the cylinder's axis), the passage (the reference at the far side) and the exit (the
    reference back ``lead_m`` past the axis)."""
    x = r.ref[:, 0]
    k_pass = int(np.argmax(x))
    before = np.flatnonzero(x[: k_pass + 1] >= center_x - lead_m)
    k_app = int(before[0]) if before.size else 0
    after = np.flatnonzero(x[k_pass:] <= center_x - lead_m)
    k_exit = k_pass + int(after[0]) if after.size else len(x) - 1
    return [("approach", float(r.t[k_app])), ("passage", float(r.t[k_pass])), ("exit", float(r.t[k_exit]))]


def build_obstacle(cfg: ScenarioConfig, out: Path, summary: dict[str, Any]) -> Any:
    """Fig. 5 analogue: the obstacle from above at three events of RAMPC's seed-0 run, with both MPCs' plans
    (the tube Z drawn around RAMPC's), and the clearance over time."""
    _, cyl = obstacle_task(cfg)
    runs = {c: _load(out, f"obstacle_s00_{c}") for c in ("rampc", "ampc")}
    base = runs["rampc"] or runs["ampc"]
    zx = summary["z_extent"]["x"]["position_m"]
    zy = summary["z_extent"]["y"]["position_m"]
    fig, axes = plt.subplots(2, 2, figsize=(13, 11), layout="constrained")
    events = obstacle_events(base, cyl.center_m[0]) if base is not None else []
    handles: dict[str, Any] = {}
    for ax, (ev, ts) in zip(axes.flat[:3], events, strict=False):
        ax.add_patch(Circle(cyl.center_m, cyl.radius_m, color="k"))
        ax.add_patch(Circle(cyl.center_m, cyl.keep_out_m, fill=False, ls=":", color="k", lw=1))
        assert base is not None
        (h,) = ax.plot(base.ref[:, 0], base.ref[:, 2], color="red", lw=1.2, zorder=2)
        handles["desired path"] = h
        for c, r in runs.items():
            if r is None:
                continue
            k = int(round(ts / r.dt))
            (h,) = ax.plot(r.x_true[: k + 1, 0], r.x_true[: k + 1, 2], color=COLORS[c], lw=2, zorder=3)
            handles[f"{LABELS[c]}: flown"] = h
            plan = r.plans.get(k)
            if plan is not None:
                (h,) = ax.plot(plan[:, 0], plan[:, 2], "--", color=COLORS[c], lw=1.8, zorder=5)
                handles[f"{LABELS[c]}: predicted"] = h
                if c == "rampc":
                    for p in plan[::3]:
                        ax.add_patch(Rectangle((p[0] - zx, p[2] - zy), 2 * zx, 2 * zy, fill=False,
                                               color=COLORS[c], alpha=0.4, lw=0.8, zorder=4))
                    (h,) = ax.plot(plan[0, 0], plan[0, 2], "o", color="m", ms=5, zorder=6)
                    handles["RAMPC nominal x₀*; boxes: the tube Z"] = h
            hit = np.flatnonzero(r.clearance_m[: k + 1] < 0)
            if hit.size:
                (h,) = ax.plot(r.x_true[hit[0], 0], r.x_true[hit[0], 2], "x", color="red", ms=12, mew=3, zorder=7)
                handles["first collision"] = h
        ax.set_aspect("equal")
        ax.set_xlim(-2.3, 1.3)
        ax.set_ylim(-1.3, 1.3)
        ax.set_title(f"{ev}: t = {ts:.2f} s (seed 0)", fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    ax = axes[1, 1]
    for c in CONTROLLERS:
        r = _load(out, f"obstacle_s00_{c}")
        if r is not None:
            ax.plot(r.t, r.clearance_m, color=COLORS[c], ls=STYLES[c], label=LABELS[c])
    for _, ts in events:
        ax.axvline(ts, color="0.6", lw=0.8)
    ax.axhline(0, color="k", lw=1)
    ax.set_ylim(-0.3, 0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("clearance to the inflated cylinder [m]")
    ob = summary["obstacle"]
    ax.set_title("clearance, seed 0 (grey: the snapshot times)\ncollisions over seeds: " + ", ".join(
        f"{c} {ob[c]['collisions']}/{ob[c]['seeds']}" for c in ob), fontsize=10)
    ax.legend(fontsize=9, loc="upper right")
    ax.grid(alpha=0.3)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=3, fontsize=9)
    fig.suptitle("Obstacle avoidance from above (cf. Fig. 5 of the paper)")
    return fig


def build_estimates(out: Path) -> Any | None:
    """RAMPC's ℓ1 estimates on the circle, one panel per quantity and axis (with its unit), nominal and
    disturbed plant in each."""
    nom, dis = _load(out, "track_circle_rampc"), _load(out, "track_circle_rampc_disturbed")
    if nom is None:
        return None
    fig, axes = plt.subplots(3, 3, figsize=(14, 9), sharex=True, layout="constrained")
    names = ("θ̂_p", "θ̂_v", "ξ̂")
    for r, ls, lab in ((nom, "-", "nominal plant"), (dis, "--", "+30 % mass, 3 m/s wind along x")):
        if r is None:
            continue
        for i in range(3):
            for j in range(3):
                axes[j, i].plot(r.t, r.rho_hat[:, 3 * i + j], ls=ls, color="#1f5fbf" if ls == "-" else "#e07b00",
                                lw=1.0, label=lab)
    for i, a in enumerate("xyz"):
        axes[0, i].set_title(f"axis {a}", fontsize=10)
        axes[2, i].set_xlabel("t [s]")
        for j in range(3):
            axes[j, i].set_ylabel(f"{names[j]} [{UNITS[a][j]}]")
            axes[j, i].grid(alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=10)
    fig.suptitle("RAMPC's ℓ1 estimates on the circle (projection onto Θ × Ξ)")
    return fig


def build_model_error(cfg: ScenarioConfig, out: Path, summary: dict[str, Any]) -> Any | None:
    """The one-step residual of RAMPC's flight against Γ, per axis and component."""
    r = _load(out, "track_circle_rampc_disturbed") or _load(out, "track_circle_rampc")
    if r is None:
        return None
    ctrls = axis_controllers(cfg.dt, cfg.l1)
    fig, axes = plt.subplots(2, 3, figsize=(14, 6.5), sharex=True, layout="constrained")
    for i, a in enumerate("xyz"):
        A, B = ctrls[a].ideal_model
        g = residuals(r.x_meas[:, 2 * i : 2 * i + 2], r.r[:-1, i : i + 1], A, B)
        gam = summary["gamma"][a]
        for j, (lab, key) in enumerate((("position [m]", "position_m"), ("velocity [m/s]", "velocity_m_s"))):
            ax = axes[j, i]
            ax.plot(r.t[:-1], g[:, j], lw=0.6, color="#1f5fbf", label="one-step residual γ")
            ax.axhline(gam[key], color="r", ls="--", lw=1)
            ax.axhline(-gam[key], color="r", ls="--", lw=1, label="±Γ (the tube's W)")
            out_frac = float(np.mean(np.abs(g[:, j]) > gam[key]))
            ax.set_title(f"axis {a}: outside Γ in {100 * out_frac:.1f} % of steps", fontsize=9)
            ax.set_ylabel(f"γ, {lab}")
            ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=10)
    b16 = summary["gamma_characterization"]["theory_ideal_deviation_16"]
    fig.suptitle(f"One-step deviation from the ideal model (15) in RAMPC's flight vs Γ ({r.task}, "
                 f"{r.meta.get('condition', '')}); bound (16): " + ", ".join(f"{a} {b16[a]:.2g}" for a in "xyz"))
    return fig


CAPTIONS = {
    "tracking_error.png": "Compare the bar heights per trajectory (linear axis, error bars ±1 std over seeds); the "
                          "right panel shows how each controller's e changes under +30 % mass and 3 m/s wind.",
    "trajectories_3d.png": "Where a flown path leaves the dashed desired path, and whose it is (colour and line "
                           "style; RAMPC is drawn on top).",
    "obstacle_top.png": "Whether each plan (dashed) and flown path (solid) stays outside the dotted inflated "
                        "cylinder at approach, passage and exit; the boxes are RAMPC's tube Z around its plan.",
    "estimates.png": "How the estimates move when the plant changes (dashed: +30 % mass, 3 m/s wind): the adaptation "
                     "that compensates the model error, per quantity with its unit.",
    "model_error.png": "How often the one-step residual leaves ±Γ during RAMPC's flight: the premise of the tube's "
                       "guarantee, measured.",
}
"""One sentence per figure of the report: what to look at."""


def report_figures(cfg: ScenarioConfig, out: Path, summary: dict[str, Any]) -> list[tuple[str, Any]]:
    """The report's figures as (file name, builder); builders return the Figure (None: no data)."""
    return [
        ("tracking_error.png", lambda: build_tracking_error(summary)),
        ("trajectories_3d.png", lambda: build_trajectories(out, summary)),
        ("obstacle_top.png", lambda: build_obstacle(cfg, out, summary)),
        ("estimates.png", lambda: build_estimates(out)),
        ("model_error.png", lambda: build_model_error(cfg, out, summary)),
    ]


def make_figures(cfg: ScenarioConfig, out: Path, summary: dict[str, Any], ch: Any) -> list[str]:
    names = []
    for name, build in report_figures(cfg, out, summary):
        fig = build()
        if fig is not None:
            names.append(_save(fig, out, name, 110))
    return names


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

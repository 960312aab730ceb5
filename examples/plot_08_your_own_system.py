"""
Your own system: design, characterise Γ, fly
=============================================

RAMPC is not tied to the quadrotor. This example takes a two-axis positioning stage whose axes are each a plant
of the paper's form (1), ``x⁺ = A x + b_m (u + θᵀx + ξ)``: a carriage on rails (a double integrator in
position and velocity) and a lift with viscous damping. The true θ (a gain error on position and velocity) and
ξ (a constant load) are unknown to the controllers; only their box Θ × Ξ is.

The workflow is the one for any system: design each axis's ℓ1 controller (``AxisDesign``), characterise the
model-error bound Γ on the plant (``characterize``, step tests and smooth excitations), build RAMPC and AMPC
from one ``ControllerDesign`` (the same weights, constraints and Γ), and fly both on the same plant.
"""

import matplotlib.pyplot as plt
import numpy as np

from rampc.bounds import CharacterizationPlan, characterize, flight_residual_box
from rampc.closed_loop import simulate
from rampc.design import AxisDesign, ControllerDesign, MPCDesign
from rampc.errors import EmptyTightenedSetError
from rampc.plants import PaperPlant, StackedPlant

dt = 0.02
box = dict(theta_min=[-0.5, -0.8], theta_max=[0.5, 0.8], xi_min=-3.0, xi_max=3.0)  # Θ × Ξ of each axis
axes = (AxisDesign.from_continuous("carriage", [[0, 1], [0, 0]], [[0], [1]], dt, pole_frequency_rad_s=3.0,
                                   pole_damping=0.9, filter_bandwidth_rad_s=25.0, **box),
        AxisDesign.from_continuous("lift", [[0, 1], [0, -0.8]], [[0], [1]], dt, pole_frequency_rad_s=3.0,
                                   pole_damping=0.9, filter_bandwidth_rad_s=25.0, **box))
truth = {"carriage": ([-0.4, 0.5], 1.5), "lift": ([0.3, -0.6], -2.0)}  # (θ, ξ): in the box, unknown


def plant(seed: int = 0) -> StackedPlant:
    """The truth: one plant (1) per axis, stacked (deterministic, so the seed is unused)."""
    return StackedPlant([PaperPlant(ax.model.A, ax.model.b_m, *truth[ax.name], dt=dt, box=ax.box) for ax in axes])


for ax in axes:
    c = ax.controller()
    print(f"{ax.name}: λθ = {c.design.lambda_theta:.3f} < 1 (condition (6)), k_g = {c.design.k_g:.3f}")

# %%
# Γ from step responses and excitations on the plant
# ---------------------------------------------------
# (the steps up to the MPC's input bound 4; Γ is the one-step residual over the excitations, the project's default)
plan = CharacterizationPlan.standard((0.0, 0.0), dt, step_amplitudes=(1.0, 2.0, 4.0), step_duration_s=3.0,
                                     excitation_duration_s=10.0, excitation_amplitudes=(2.0, 2.0),
                                     coverage_epsilon=0.05, coverage_beta=1e-3)
ch = characterize(plant, axes, plan)
gamma = ch.gamma_vector()
print("Γ =", np.array2string(gamma, precision=4))

# %%
# RAMPC and AMPC: the same design, weights, constraints and Γ
# -----------------------------------------------------------
# Each axis's velocity is limited to ±0.6 (a state constraint). The carriage's reference, ``1.2 sin(0.6 t)``,
# asks for up to 0.72 near each zero crossing.
mpc = MPCDesign(horizon=20, Q=np.diag([20.0, 1.0, 20.0, 1.0]), R=0.1 * np.eye(2),
                x_min=[-2.0, -0.6, -2.0, -0.6], x_max=[2.0, 0.6, 2.0, 0.6], u_min=[-4.0, -4.0], u_max=[4.0, 4.0])
design = ControllerDesign(axes, mpc, gamma=gamma)
z_half = design.build("rampc").mpc.Z.interval_hull()[1]
print(f"Z: velocity half-widths {z_half[1]:.3f}, {z_half[3]:.3f}: RAMPC's plan keeps |v| ≤ "
      f"{0.6 - z_half[1]:.3f}, {0.6 - z_half[3]:.3f}, so that the real state, within Z of the plan, keeps 0.6")


def smooth(t: float) -> np.ndarray:
    return np.array([1.2 * np.sin(0.6 * t), 0.5 + 0.4 * np.sin(0.8 * t)])


def report(kind: str, res) -> None:
    m = res.metrics()
    v = np.abs(res.x_true[:, [1, 3]]).max()
    print(f"{kind:5}: mean error {m['mean_position_error_m']:.4f}, max |v| {v:.3f} (limit 0.6), "
          f"steps over the limit {int(np.sum(np.abs(res.x_true[:, [1, 3]]) > 0.6 + 1e-9))}, "
          f"fallbacks {m['fallbacks']}" + (f", Γ exceeded on {m['gamma_exceedance_rate']:.1%} of steps"
                                           if "gamma_exceedance_rate" in m else ""))


runs = {}
for kind in ("rampc", "ampc"):
    runs[kind] = simulate(design.build(kind), plant(), smooth, duration_s=20.0, x0=np.array([0.0, 0.0, 0.5, 0.0]))
    report(kind, runs[kind])

# %%
# Positions and velocities
# ------------------------
# AMPC tracks closely: its plan rides the velocity limit in every fast phase of the reference, so the model
# error pushes the real velocity just over it there, and in the first 1.5 s, while the estimates converge from
# zero, it oscillates far beyond it. RAMPC keeps the limit but for 3 steps at its start, and pays with a lag (its
# plan is held inside the tightened bound). Its Γ monitor counts the steps whose model error exceeded Γ: the first
# ones (the MPC's first command moves r from 0 to 1.6 at once, while the estimates converge) and a few at each
# turnaround of the carriage, where r changes fastest; only the first broke the limit.
fig, axs = plt.subplots(2, 2, figsize=(9, 5), sharex=True)
for j, name in enumerate(("carriage", "lift")):
    r0 = runs["rampc"]
    axs[0, j].plot(r0.t, r0.ref[:, 2 * j], "k--", lw=1, label="reference")
    for kind, style in (("ampc", "C3-"), ("rampc", "C0-")):
        res = runs[kind]
        axs[0, j].plot(res.t, res.x_true[:, 2 * j], style, label=kind.upper())
        axs[1, j].plot(res.t, res.x_true[:, 2 * j + 1], style, label=kind.upper())
    for sign in (-1, 1):
        axs[1, j].axhline(0.6 * sign, color="k", lw=0.8, ls=":")
    axs[0, j].set(title=name, ylabel="position")
    axs[1, j].set(xlabel="t [s]", ylabel="velocity (limit ±0.6)")
axs[0, 0].legend(fontsize=8)
fig.tight_layout()
plt.show()

# %%
# When the premise fails: set-point jumps
# ---------------------------------------
# Γ was characterised on smooth excitations. A reference that jumps makes the MPC move the ℓ1 controller's
# reference r in jumps, which the low-pass filter C(z) delays by a few samples while the ideal model (15) follows
# at once: the model error then exceeds Γ, the tube's premise. RAMPC's Γ monitor reports it, and the MPC's
# fallbacks count the steps it could not solve.


def jumps(t: float) -> np.ndarray:
    return np.array([1.2 if int(t // 4.0) % 2 == 0 else -1.2, 0.5])


jump_run = simulate(design.build("rampc"), plant(), jumps, duration_s=16.0, x0=np.array([0.0, 0.0, 0.5, 0.0]))
report("rampc", jump_run)

# %%
# Γ measured on such flights (``flight_residual_box``: the residual of (17) over the flights' states and the
# references r applied) is far larger than the excitations' Γ: about ``b_m k_g Δr`` for the largest jump of r.
# Here it exceeds what the velocity limit leaves, and the design is refused with a typed error. A tube cannot
# cover set-point jumps with this filter: fly references the ideal model can follow, or design a faster C(z).
flown = flight_residual_box([jump_run], axes)
print("Γ from the jump flight:", np.array2string(flown.half_widths, precision=4))
try:
    design.with_gamma(flown.half_widths).build("rampc")
except EmptyTightenedSetError as e:
    print("refused:", str(e)[:140], "…")

"""
ℓ1 design of a double integrator: the condition (6), the filter bandwidth and the bounds
========================================================================================

One axis ``x+ = A x + b_m (u + θᵀx + ξ)`` with a double integrator as the known part. We place the poles of
``A_m = A − b_m k_mᵀ``, pick the box Θ × Ξ of the uncertainty, scan the bandwidth of the low-pass filter C(z)
for the ℓ1-norm condition (6) ``λθ = ‖G‖ℓ1 Lθ < 1``, and evaluate the uniform bounds (12), (13) and (16) for
a reference of amplitude 1.
"""

import matplotlib.pyplot as plt
import numpy as np

from rampc.adaptive import AxisModel, L1AdaptiveController, ParameterBox, bandwidth_scan
from rampc.bounds import l1_bounds
from rampc.design import discrete_poles
from rampc.linear import LowPassFilter, place_poles, zoh

dt = 0.02
A, B = zoh(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), dt)
model = AxisModel(A, B[:, 0], np.array([1.0, 0.0]), dt, "x", ("p [m]", "v [m/s]"))
k_m = place_poles(model.A, model.b_m, discrete_poles(3.0, 0.85, dt))  # ω = 3 rad/s, ζ = 0.85
box = ParameterBox(np.array([-0.1, -0.6]), np.array([0.1, 0.2]), -4.0, 4.0)

# %%
# Which bandwidths satisfy (6)?
# -----------------------------
# λθ is computed with the certified ℓ1 norm of ``G = H(1 − C)``; the condition fails for slow filters.
rows = bandwidth_scan(model, k_m, box, np.geomspace(0.5, 100.0, 30))
w = np.array([r["bandwidth_rad_s"] for r in rows])
lam = np.array([r["lambda_theta"] for r in rows])
ok = np.array([r["condition_holds"] for r in rows])
print(f"(6) holds for bandwidths ≥ {w[ok].min():.2f} rad/s on this grid")

fig, ax = plt.subplots(figsize=(6, 3.2))
ax.loglog(w, lam, "o-", ms=3)
ax.axhline(1.0, color="k", lw=0.8, ls="--", label="λθ = 1")
ax.fill_between(w, lam.min() / 2, 1.0, where=ok, color="tab:green", alpha=0.1, label="(6) holds")
ax.set(xlabel="filter bandwidth ω [rad/s]", ylabel="λθ = ‖G‖ℓ1 Lθ", title="The ℓ1-norm condition (6)")
ax.legend()
fig.tight_layout()

# %%
# The bounds, a priori and for a run
# ----------------------------------
# (12) bounds the prediction error ``x̃ = x̂ − x`` a priori; its constant ``e^{w ρ_max}`` makes it very loose for
# a box this wide (ξ up to 4). (13) and (16) then bound the distance to the reference system and to the ideal
# model (15), the one the MPC plans with. Evaluated with a run's *observed* ``‖x̃‖``, the same theorems give
# sharp bounds: here for plant (1) with θ = (0.03, −0.4), ξ = 1.5 and a ±1 square-wave reference.
from rampc.adaptive.simulate import simulate_l1_paper_plant  # noqa: E402

r = np.where((np.arange(1500) // 250) % 2 == 0, 1.0, -1.0)
bws = [5.0, 10.0, 20.0, 40.0]
apriori, sharp, observed = [], [], []
for bw in bws:
    ctrl = L1AdaptiveController(model, k_m, LowPassFilter(bw, dt), box)
    run = simulate_l1_paper_plant(ctrl, r, [0.03, -0.4], 1.5)
    xt = float(np.abs(run.x_hat - run.x).max())
    rep = l1_bounds(ctrl, r_max=1.0)
    rep_obs = l1_bounds(ctrl, r_max=1.0, observed_prediction_error=xt,
                        observed_predictor_norm=float(np.abs(run.x_hat).max()))
    apriori.append(rep.ideal_deviation)
    sharp.append(rep_obs.ideal_deviation)
    observed.append(float(np.abs(run.x - run.x_id).max()))
    print(f"ω = {bw:4.0f} rad/s: (16) a priori {rep.ideal_deviation:.3g}, with the observed ‖x̃‖ = {xt:.2g}: "
          f"{rep_obs.ideal_deviation:.3g}; observed ‖x − x_id‖ = {observed[-1]:.3g}")

fig, ax = plt.subplots(figsize=(6, 3.2))
ax.loglog(bws, apriori, "s-", label="(16) a priori")
ax.loglog(bws, sharp, "o-", label="(16) with the run's ‖x̃‖")
ax.loglog(bws, observed, "^-", label="observed ‖x − x_id‖∞")
ax.set(xlabel="filter bandwidth ω [rad/s]", ylabel="ℓ∞ deviation", title="Distance to the ideal model (15)")
ax.legend(fontsize=8)
fig.tight_layout()
plt.show()

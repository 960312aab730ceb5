"""
RAMPC on the quadrotor: a circle with +30 % mass and wind
=========================================================

The project's nonlinear quadrotor (attitude lag, command delay, drag, motion-capture noise) with a mass 30 %
above the one its autopilot believes and a 3 m/s wind. Γ is characterised on the nominal vehicle first; then
RAMPC (tube MPC → ℓ1) and AMPC (nominal MPC → ℓ1) fly the same circle with the same weights, constraints,
plant and noise.
"""

import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from rampc.closed_loop import simulate
from rampc.design import QuadrotorDesign
from rampc.experiments.characterize import characterize
from rampc.experiments.config import ScenarioConfig
from rampc.plants import Quadrotor, QuadrotorParams
from rampc.trajectories import Reference, make_trajectory

cfg = ScenarioConfig()
gamma = characterize(cfg).gamma_vector()  # on the nominal plant (a few seconds)
print("Γ [p_x, v_x, p_y, v_y, p_z, v_z]:", np.round(gamma, 4))
design = QuadrotorDesign.from_scenario(cfg, gamma)

plant_params = dataclasses.replace(QuadrotorParams(), mass_kg=1.3 * 0.5, wind_mean_m_s=(3.0, 0.0, 0.0))
traj = make_trajectory("circle", 12.0)
results = {}
for name in ("rampc", "ampc"):
    res = simulate(design.build(name), Quadrotor(plant_params, design.dt), Reference.sampled(traj, design.dt),
                   np.random.default_rng(1))
    results[name] = res
    m = res.metrics()
    print(f"{name:6}: mean position error {m['mean_position_error_m']:.3f} m, max {m['max_error_m']:.3f} m, "
          f"fallbacks {m['fallbacks']}, step {m['solve_ms_median']:.2f} ms (median)")

# %%
# The paths and the error over time
fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
ref = results["rampc"].ref
axes[0].plot(ref[:, 0], ref[:, 2], "k--", lw=1, label="desired")
for name, c in (("rampc", "C0"), ("ampc", "C1")):
    x = results[name].x_true
    axes[0].plot(x[:, 0], x[:, 2], c, lw=1.2, label=name.upper())
    axes[1].plot(results[name].t, results[name].position_error(), c, label=name.upper())
axes[0].set(xlabel="x [m]", ylabel="y [m]", title="+30 % mass, 3 m/s wind", aspect="equal")
axes[0].legend(fontsize=8)
axes[1].set(xlabel="t [s]", ylabel="position error [m]", title="tracking error")
axes[1].legend(fontsize=8)
fig.tight_layout()
plt.show()

"""
The obstacle task: the tube around the plan
===========================================

A U-turn around a vertical cylinder. The obstacle is a constraint of the controller: per stage, the tangent
half-plane of the cylinder at the previous plan's point (a convexification), tightened by the tube. We plot
the flown path, the cylinder (grown by the vehicle's radius), and at a few times the MPC's nominal plan with
the tube's cross-section ``x_i ⊕ Z`` (projected onto the positions) around it.
"""

import matplotlib.pyplot as plt
import numpy as np

from rampc.closed_loop import Cylinder, simulate
from rampc.design import QuadrotorDesign
from rampc.experiments.characterize import characterize
from rampc.experiments.config import ScenarioConfig
from rampc.plants import Quadrotor, QuadrotorParams
from rampc.trajectories import ObstacleDetour, Reference

cfg = ScenarioConfig()
gamma = characterize(cfg).gamma_vector()
design = QuadrotorDesign.from_scenario(cfg, gamma)
rampc = design.build("rampc")
cylinder = Cylinder((0.0, 0.0), 0.3, 0.2)
rampc.add_obstacle(cylinder)
detour = ObstacleDetour((0.0, 0.0), 0.5, 1.0, 2.0, 1.0)
plant = Quadrotor(QuadrotorParams(wind_mean_m_s=(0.0, 1.5, 0.0), turbulence_std_m_s=0.3), design.dt)
res = simulate(rampc, plant, Reference.sampled(detour.trajectory(), design.dt), np.random.default_rng(3),
               obstacle=cylinder, keep_plans_at_s=(2.5, 3.3, 4.1))
m = res.metrics()
print(f"min clearance {m['min_clearance_m']:.3f} m, collision: {m['collision']}, fallbacks {m['fallbacks']}")

# %%
# The tube's cross-section in the (x, y) plane is the projection of Z onto the positions
Zxy = rampc.mpc.Z.project([0, 2])
V = Zxy.vertices_2d()
fig, ax = plt.subplots(figsize=(6.5, 5))
th = np.linspace(0, 2 * np.pi, 200)
ax.fill(0.3 * np.cos(th), 0.3 * np.sin(th), color="0.5", label="obstacle")
ax.plot(0.5 * np.cos(th), 0.5 * np.sin(th), "0.5", ls=":", lw=1, label="obstacle + vehicle radius")
ax.plot(res.ref[:, 0], res.ref[:, 2], "k--", lw=1, label="desired")
ax.plot(res.x_true[:, 0], res.x_true[:, 2], "C0", lw=1.5, label="RAMPC (flown)")
for j, (_, plan) in enumerate(sorted(res.plans.items())):
    ax.plot(plan[:, 0], plan[:, 2], "C1.-", ms=3, lw=0.8, label="nominal plan" if j == 0 else None)
    for p in plan[::4]:
        ax.fill(V[:, 0] + p[0], V[:, 1] + p[2], color="C1", alpha=0.15, lw=0)
ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="Plans with their tube x_i ⊕ Z")
ax.legend(fontsize=7, loc="lower left")
fig.tight_layout()
plt.show()

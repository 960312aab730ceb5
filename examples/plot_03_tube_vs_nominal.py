"""
Tube MPC versus nominal MPC under disturbances at the vertices of W
===================================================================

A double integrator with a state bound ``v ≤ 1`` and a disturbance ``w ∈ W`` added every step. The nominal MPC
plans on the model as if it were exact and drives the state onto the bound; the disturbance then pushes it
over. The tube MPC plans a nominal trajectory in ``X ⊖ Z`` with the nominal initial state free
(``x(k) ∈ x_0 ⊕ Z``) and applies ``u = u_0 + K(x − x_0)``: the real state stays in the tube around the plan and
inside X. The disturbance is the worst kind, a vertex of W chosen at random each step.
"""

import matplotlib.pyplot as plt
import numpy as np

from rampc import NominalMPC, TubeMPC
from rampc.sets import HPolytope, Zonotope

A = np.array([[1.0, 0.1], [0.0, 1.0]])
B = np.array([[0.005], [0.1]])
Q, R = np.diag([10.0, 1.0]), np.array([[0.1]])
X = HPolytope.box([-5.0, -1.0], [5.0, 1.0])  # position free-ish, velocity |v| ≤ 1
w_half = np.array([0.002, 0.03])
W = Zonotope.box(w_half)
kw = dict(state_constraints=X, input_lower=[-4.0], input_upper=[4.0], on_failure="ancillary")
tube = TubeMPC(A, B, Q, R, 15, W=W, **kw)
nominal = NominalMPC(A, B, Q, R, 15, **kw)
print(f"Z: p ∈ ±{tube.Z.interval_hull()[1][0]:.3f} m, v ∈ ±{tube.Z.interval_hull()[1][1]:.3f} m/s")

# %%
# The same disturbance sequence for both
# --------------------------------------
rng = np.random.default_rng(0)
T = 120
w_seq = w_half * rng.choice([-1.0, 1.0], (T, 2))
target = np.tile([4.0, 0.0], (16, 1))  # far away: both MPCs want to go at the velocity bound
runs = {}
for name, mpc in (("tube", tube), ("nominal", nominal)):
    x = np.array([-4.0, 0.0])
    xs, x0s = [x], []
    for k in range(T):
        sol = mpc.solve(x, target)
        x0s.append(sol.x0)
        x = A @ x + B @ sol.u + w_seq[k]
        xs.append(x)
    runs[name] = (np.array(xs), np.array(x0s))
    v = runs[name][0][:, 1]
    print(f"{name:8}: max v = {v.max():.3f} m/s, steps above the bound: {int(np.sum(v > 1.0 + 1e-12))}")

# %%
# Velocity: the nominal MPC rides on the bound and crosses it; the tube keeps a margin
t = np.arange(T + 1) * 0.1
fig, ax = plt.subplots(figsize=(7, 3.4))
for name, style in (("nominal", "C3-"), ("tube", "C0-")):
    ax.plot(t, runs[name][0][:, 1], style, label=f"{name} MPC")
xs_t, x0_t = runs["tube"]
zh = tube.Z.interval_hull()[1][1]
ax.fill_between(t[:-1], x0_t[:, 1] - zh, x0_t[:, 1] + zh, color="C0", alpha=0.15, label="tube x₀ ⊕ Z (v)")
ax.axhline(1.0, color="k", lw=0.8, ls="--", label="bound v ≤ 1")
ax.set(xlabel="t [s]", ylabel="v [m/s]", title="Disturbances at the vertices of W", ylim=(-0.2, 1.15))
ax.legend(loc="lower right", fontsize=8)
fig.tight_layout()
plt.show()

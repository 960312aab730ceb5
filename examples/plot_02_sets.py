"""
The disturbance-invariant set Z and the tightened constraints
=============================================================

For the ideal model of one quadrotor axis (the ℓ1 closed loop ``(A_m, b_m k_g)``) and an ancillary gain K, the
tube MPC needs Z, an outer approximation of the minimal robust positively invariant set of ``A + B K`` under
the one-step model error ``W = Γ``, certified by support functions; then the constraints are tightened,
``X ⊖ Z`` and ``U ⊖ KZ``. We plot Z, the state box X and X ⊖ Z.
"""

import matplotlib.pyplot as plt
import numpy as np

from rampc.design import QuadrotorDesign, ancillary_gain
from rampc.sets import HPolytope, Zonotope, mrpi_outer

design = QuadrotorDesign(dt=0.02)
ctrl = design.axes()[0].controller()  # the x axis
A, B = ctrl.ideal_model
K = ancillary_gain(A, B, [2], 5.0, 0.9, 0.02)  # poles of A + BK at 5 rad/s, ζ = 0.9
W = Zonotope.box([0.0019, 0.0525])  # Γ of the x axis [m, m/s] (rampc characterize)
res = mrpi_outer(A + B @ K, W, 2e-3)
Z = res.Z
print(f"Z: {Z.G.shape[1]} generators, ε = {res.epsilon_achieved:.2g}, certified: {res.certified}")
lo, hi = Z.interval_hull()
print(f"interval hull of Z: p ∈ ±{hi[0]:.4f} m, v ∈ ±{hi[1]:.4f} m/s")

# %%
# Tightening: the state box minus Z, the input box minus KZ
# ---------------------------------------------------------
X = HPolytope.box([-3.0, -2.5], [3.0, 2.5])
Xt = X.pontryagin_difference(Z)
KZ = Z.linear_map(K)
print(f"U = [-3.5, 3.5] m shrinks by {KZ.support(np.eye(1))[0]:.4f} m on each side")

fig, axes = plt.subplots(1, 2, figsize=(8, 3.4))
V = Z.vertices_2d()
axes[0].fill(V[:, 0], V[:, 1], alpha=0.4, label="Z")
axes[0].set(xlabel="p [m]", ylabel="v [m/s]", title="Z (the tube's cross-section)")
axes[0].legend()
for P, name, style in [(X, "X", "k-"), (Xt, "X ⊖ Z", "C1--")]:
    Vp = P.vertices()
    c = Vp.mean(axis=0)
    order = np.argsort(np.arctan2(Vp[:, 1] - c[1], Vp[:, 0] - c[0]))
    Vp = Vp[np.r_[order, order[:1]]]
    axes[1].plot(Vp[:, 0], Vp[:, 1], style, label=name)
axes[1].set(xlabel="p [m]", ylabel="v [m/s]", title="state constraints")
axes[1].legend()
fig.tight_layout()
plt.show()

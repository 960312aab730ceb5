"""
RAMPC on a third-party simulator: rotorpy, stepped by the host
==============================================================

rampc's controllers do not own the simulation: a host loop measures the state, calls
``controller.step(t, state, reference)`` once per control period and applies ``cmd.u``. Here the host steps
rotorpy's ``Multirotor`` (the hummingbird parameters, +30 % mass, 2 m/s wind) at 200 Hz;
``rampc.plants.rotorpy.ctatt_command`` turns the paper's commands ``[a_x, a_y, v_z]`` into rotorpy's
collective thrust and attitude using the *nominal* mass — the model error the ℓ1 layer must absorb. Γ is the
one characterised on rotorpy (``rampc characterize --plant rotorpy``). RAMPC and the ℓ1 controllers alone
(tracking the desired position directly) fly the same circle.
"""

import matplotlib.pyplot as plt
import numpy as np
from rotorpy.vehicles.hummingbird_params import quad_params
from rotorpy.vehicles.multirotor import Multirotor

from rampc.design import QuadrotorDesign
from rampc.plants.rotorpy import ctatt_command

design = QuadrotorDesign(dt=0.02).with_gamma([0.0023, 0.0545, 0.0022, 0.0507, 0.0019, 0.0523])


def circle(t):
    return np.array([np.sin(t), -np.cos(t), 1.0]), np.array([np.cos(t), np.sin(t), 0.0])


def state(s):
    return np.column_stack([s["x"], s["v"]]).ravel()  # → [p_x, v_x, p_y, v_y, p_z, v_z]


def fly(kind, seconds=10.0):
    ctrl = design.build(kind)
    quad = Multirotor(dict(quad_params, mass=1.3 * quad_params["mass"]), control_abstraction="cmd_ctatt")
    s = dict(quad.initial_state, x=np.array([0.0, -1.0, 1.0]), wind=np.array([2.0, 0.0, 0.0]))
    ctrl.reset(state(s), circle)
    path, errors, step_ms = [], [], []
    for k in range(int(seconds / design.dt)):
        cmd = ctrl.step(k * design.dt, state(s), circle)
        step_ms.append(cmd.step_ms)
        for _ in range(4):  # rotorpy's own integrator at 200 Hz
            s = quad.step(s, ctatt_command(cmd.u, s, quad_params["mass"]), 0.005)
        path.append(s["x"].copy())
        errors.append(np.linalg.norm(s["x"] - circle((k + 1) * design.dt)[0]))
    return np.array(path), np.array(errors), np.array(step_ms)


runs = {kind: fly(kind) for kind in ("rampc", "l1_only")}
for kind, (_, e, ms) in runs.items():
    print(f"{kind:8}: mean position error after 2 s {e[100:].mean():.3f} m; controller step {np.median(ms):.2f} ms "
          f"(median)")

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
t = np.linspace(0, 2 * np.pi, 200)
axes[0].plot(np.sin(t), -np.cos(t), "k--", lw=1, label="desired")
for (kind, (p, e, _)), c in zip(runs.items(), ("C0", "C2"), strict=True):
    axes[0].plot(p[:, 0], p[:, 1], c, lw=1.2, label=kind)
    axes[1].plot(np.arange(e.size) * design.dt, e, c, label=kind)
axes[0].set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="rotorpy hummingbird, +30 % mass")
axes[0].legend(fontsize=8)
axes[1].set(xlabel="t [s]", ylabel="position error [m]", title="tracking error")
axes[1].legend(fontsize=8)
fig.tight_layout()
plt.show()

"""The envelope's second check on a third-party simulator: rotorpy's crazyflie at +30 % mass, RAMPC with and without
the command envelope (Γ characterised on the crazyflie at its nominal mass, cached in ./gamma_crazyflie.json).

    python benchmarks/authority_rotorpy.py BANDWIDTH TASKS SEEDS     # e.g. 10 obstacle 4

BANDWIDTH is the x, y filter C(z) [rad/s]; TASKS a comma list of "obstacle" and trajectory names.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from rampc.design import EnvelopeConfig
from rampc.experiments.characterize import characterize
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.runner import run_obstacle, run_tracking
from rampc.plants.rotorpy import RotorpyParams
from rampc.sets.zonotope import Zonotope


def main(bandwidth: float, tasks: list[str], seeds: int) -> None:
    t0 = time.time()
    base = ScenarioConfig()
    l1 = dataclasses.replace(base.l1, x=dataclasses.replace(base.l1.x, filter_bandwidth_rad_s=bandwidth),
                             y=dataclasses.replace(base.l1.y, filter_bandwidth_rad_s=bandwidth))
    rp = RotorpyParams(vehicle="crazyflie", max_tilt_deg=35.0)
    nominal = dataclasses.replace(base, plant_model="rotorpy", rotorpy=rp, l1=l1)
    cache = Path("gamma_crazyflie.json")
    if cache.exists():
        gamma = json.loads(cache.read_text())
    else:
        gamma = [float(v) for v in characterize(nominal).gamma_vector()]
        cache.write_text(json.dumps(gamma))
    print("gamma", np.round(gamma, 4), f"{time.time() - t0:.0f} s", flush=True)
    W = Zonotope.box(gamma)
    env = EnvelopeConfig(enabled=True, mass_scale_max=1.3, vertical_margin_m_s2=0.5, torque_reserve=0.05,
                         adaptive_share=(1.2, 1.2, 0.3 * 9.81 / 3.333), anti_windup=True, tube_tightening=False)
    heavy = dataclasses.replace(nominal, rotorpy=dataclasses.replace(rp, mass_scale=1.3))
    for name, e in (("envelope", env), ("no_envelope", dataclasses.replace(env, enabled=False))):
        cfg = dataclasses.replace(heavy, envelope=e)
        for task in tasks:
            for seed in range(seeds):
                r = (run_obstacle(cfg, W, "rampc", seed) if task == "obstacle"
                     else run_tracking(cfg, W, task, "rampc", seed=seed))
                m = r.metrics()
                print(f"{name} {task} {seed}: lowest altitude {r.x_true[:, 4].min():.2f} m, longest fallback run "
                      f"{m['longest_fallback_run']}, collision {m.get('collision')}, rotor saturation "
                      f"{m.get('motor_saturation_fraction', 0):.2f}, e {m['mean_position_error_m']:.3f} m "
                      f"({time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main(float(sys.argv[1]), sys.argv[2].split(","), int(sys.argv[3]))

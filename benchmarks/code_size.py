"""The size of the compiled control step: machine instructions per function in the kernel's entry points.

A step that starts after other work pays for fetching its code (``bench_cold.py``); this counts what there is
to fetch. Numba compiles every jitted callee into each entry point's own module, so ``control_step`` (the
composed controller's fused step) and ``mpc_step_t`` (``LinearMPC.solve`` alone) each hold a full copy of the
active-set core. The kernel is compiled afresh into a temporary cache (numba does not disassemble cached code),
so a run takes ≈ 1 min; numba's own code-generation settings apply (e.g. ``NUMBA_OPT=2``,
``NUMBA_LOOP_VECTORIZE=0``, ``NUMBA_SLP_VECTORIZE=0`` set in the environment).

    python benchmarks/code_size.py [--top 12]
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import tempfile

_LABEL = re.compile(r"^([_A-Za-z0-9.$]+):\s*$")
_NAME = re.compile(r"(?:rampc7_kernel|numba\w*?)\d+([A-Za-z_][A-Za-z0-9_]*?)B\d")


def functions(asm: str) -> collections.Counter:
    """Instructions per function symbol in numba's assembly listing."""
    count: collections.Counter = collections.Counter()
    cur = None
    for line in asm.splitlines():
        m = _LABEL.match(line)
        if m and not line.startswith(".L"):
            cur = m.group(1)
        elif cur and line.startswith("\t") and not line.startswith("\t."):
            count[cur] += 1
    return count


def short(symbol: str) -> str:
    m = _NAME.search(symbol)
    return m.group(1) if m else symbol[:60]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--top", type=int, default=12)
    args = ap.parse_args()
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="rampc-code-size-")
    import numpy as np

    from rampc import _kernel as K
    from rampc.closed_loop import Cylinder
    from rampc.experiments.config import ScenarioConfig
    from rampc.experiments.scenario import make_controller, make_plant
    from rampc.sets import Zonotope
    from rampc.trajectories.library import make_trajectory

    cfg = ScenarioConfig()
    ctrl = make_controller("rampc", cfg, Zonotope.box([0.003, 0.04] * 3))
    ctrl.add_obstacle(Cylinder((0.0, 0.0), 0.7, 0.2))
    mpc = make_controller("rampc", cfg, Zonotope.box([0.003, 0.04] * 3)).mpc
    traj = make_trajectory("circle", duration_s=5.0)
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
    ctrl.reset(x)
    for k in range(50):  # the closed loop compiles the fused step; the MPC alone its own entry point
        co = ctrl.step(k * cfg.dt, x, traj)
        mpc.solve(x, co.window)
        x = plant.step(co.u)
    for name in ("control_step", "mpc_step_t"):
        f = getattr(K, name)
        for sig in f.signatures:
            c = functions(f.inspect_asm(sig))
            own = {short(s): n for s, n in c.items()}
            print(f"{name}: {sum(c.values())} instructions in {len(c)} functions; largest: "
                  + ", ".join(f"{short(s)} {n}" for s, n in c.most_common(args.top)))
            if not own:
                print("  (nothing disassembled: was the kernel loaded from a cache?)")


if __name__ == "__main__":
    main()

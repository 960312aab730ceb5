"""In-process A/B of the control step against an earlier revision, on the same recorded problems, interleaved.

On a shared machine the speed of separate runs drifts by ±50 % from minute to minute; only a comparison made
side by side in one process is worth quoting. This script exports ``src/rampc`` of ``REV`` (any git revision)
to a temporary folder as the package ``rampc_rev`` and the working tree's as ``rampc_new`` (imports rewritten;
both compiled afresh in the process, so that the two sides differ only in their code), records a closed loop of
the benchmark's scenario (``bench_mpc.py``: circle, obstacle, N steps) with the installed package, and
replays every problem through both versions in alternating order: the tube MPC alone and the whole step
(``step_window``). It prints the median / p90 / p99 per version, the ratio of the medians, and the largest
difference of the applied inputs.

``--closed-loop``: instead of the replay, both versions fly the scenario at once, each its own quadrotor with the
host's call ``step(t, x, reference)``, alternating which steps first; the whole step and the MPC's own time.

``--anti-windup``: both versions with the anti-windup's input limits on the x and y axes (``envelope.anti_windup``).

``--pickled``: in the replay, the recorded problems after a pickle round trip (what a host gets that receives its
states from a pipe, a queue or a file: arrays whose float64 dtype is an object of their own).

``--cold``: in the replay, every timed call right after a read of a 64 MB array (the caches emptied of the
step's code and data: what a step costs after other work, ``bench_cold.py``'s ``read64``).

``--build``: instead of the steps, the construction of the benchmark's tube MPC (``make_mpc('tube', …)``, the
invariant set for tracking from each package's cache after its first build), the two versions alternately
(``--builds`` each); prints the median / p90 per version, their ratio, and the arrays of the two MPCs that differ
(every array attribute of the MPC and of the objects it holds, compared bit for bit; work buffers, which
differ between builds of one version (three more builds each), are left out).

    python benchmarks/ab_revision.py REV [--horizon 20] [--steps 1500] [--passes 2] [--closed-loop] [--anti-windup]
                                         [--cold] [--pickled] [--build [--builds 40]]
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def export_revision(rev: str, dest: Path) -> None:
    """``src/rampc`` at ``rev`` as the package ``dest/rampc_rev``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src/rampc"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    _rename(dest / "src" / "rampc", dest / "rampc_rev")


def export_working_tree(dest: Path) -> None:
    """The working tree's ``src/rampc`` as the package ``dest/rampc_new``: compiled into its own fresh cache
    like the revision's, so that neither version has its code loaded from numba's cache and the other compiled
    in the process (with the working tree's own package on one side, the same code measured 3 % faster on
    that side in ``--cold`` runs)."""
    shutil.copytree(ROOT / "src" / "rampc", dest / "src_new", ignore=shutil.ignore_patterns("__pycache__"))
    _rename(dest / "src_new", dest / "rampc_new")


def _rename(src: Path, pkg: Path) -> None:
    src.rename(pkg)
    pat = re.compile(r"\brampc(?=[.\s])")
    for f in pkg.rglob("*.py"):
        f.write_text(pat.sub(pkg.name, f.read_text()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev")
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--passes", type=int, default=2)
    ap.add_argument("--closed-loop", action="store_true", help="both versions in a closed loop, interleaved")
    ap.add_argument("--anti-windup", action="store_true", help="both versions with envelope.anti_windup on")
    ap.add_argument("--cold", action="store_true", help="every timed call right after a 64 MB read")
    ap.add_argument("--pickled", action="store_true", help="the replayed problems after a pickle round trip")
    ap.add_argument("--build", action="store_true", help="the tube MPC's construction instead of the steps")
    ap.add_argument("--builds", type=int, default=40, help="constructions per version with --build")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="rampc_ab_"))
    export_revision(args.rev, tmp)
    export_working_tree(tmp)
    sys.path.insert(0, str(tmp))
    import importlib

    from bench_mpc import W_BENCH, bench_config, record_closed_loop

    N = args.horizon
    cfg = bench_config(N)

    def version(pkg: str) -> object:
        """A controller of the benchmark's scenario built by the package ``pkg`` (rampc_rev or rampc_new)."""
        config = importlib.import_module(f"{pkg}.experiments.config")
        c = config.ScenarioConfig()
        c = dataclasses.replace(c, mpc=dataclasses.replace(c.mpc, horizon=N, on_failure="hold"))
        if args.anti_windup:
            c = dataclasses.replace(c, envelope=dataclasses.replace(c.envelope, anti_windup=True))
        W = importlib.import_module(f"{pkg}.sets").Zonotope(np.asarray(W_BENCH.c), np.asarray(W_BENCH.G))
        return importlib.import_module(f"{pkg}.experiments.scenario").make_controller("rampc", c, W)

    if args.anti_windup:
        cfg = dataclasses.replace(cfg, envelope=dataclasses.replace(cfg.envelope, anti_windup=True))
    if args.build:
        build(args.rev, N, args.builds)
        return
    if args.closed_loop:
        closed_loop(args.rev, version("rampc_rev"), version("rampc_new"), cfg, args.steps)
        return
    problems = record_closed_loop(N, args.steps, 0)["problems"]
    if args.pickled:
        import pickle

        problems = pickle.loads(pickle.dumps(problems))
    objs = {
        "rev_mpc": version("rampc_rev").mpc,
        "new_mpc": version("rampc_new").mpc,
        "rev_step": version("rampc_rev"),
        "new_step": version("rampc_new"),
    }
    objs["rev_step"].reset(problems[0][0])
    objs["new_step"].reset(problems[0][0])
    times: dict[str, list[float]] = {k: [] for k in objs}
    big = np.ones(8_000_000) if args.cold else None  # 64 MB
    du = 0.0
    for _ in range(args.passes):
        for k, (xk, w, hp) in enumerate(problems):
            us = {}
            for pair in (("rev_mpc", "new_mpc"), ("rev_step", "new_step")):
                for name in (pair if k % 2 else pair[::-1]):
                    o = objs[name]
                    if big is not None:
                        big.sum()
                    t0 = time.perf_counter()
                    out = o.solve(xk, w, halfplanes=hp) if name.endswith("mpc") else o.step_window(xk, w, hp)
                    times[name].append(time.perf_counter() - t0)
                    us[name] = out.u
            du = max(du, float(np.max(np.abs(us["rev_mpc"] - us["new_mpc"]))))
    for name, v in times.items():
        a = np.asarray(v) * 1e3
        print(f"{name:9s} median {np.median(a):.4f}  p90 {np.percentile(a, 90):.4f}  p99 {np.percentile(a, 99):.4f} ms")
    r_mpc = np.median(times["new_mpc"]) / np.median(times["rev_mpc"])
    r_step = np.median(times["new_step"]) / np.median(times["rev_step"])
    print(f"median ratio (working tree / {args.rev}): MPC {r_mpc:.3f}, step {r_step:.3f}; max |Δu| {du:.2e}")


def closed_loop(rev: str, old, new, cfg, steps: int) -> None:
    """Both controllers (the revision's and the working tree's) fly the benchmark's circle past its obstacle,
    each its own plant from the same start, stepping alternately (which one first alternates)."""
    from bench_mpc import OBSTACLE

    from rampc.experiments.scenario import make_plant

    loops = {}
    for name, ctrl in (("rev", old), ("new", new)):
        ctrl.add_obstacle(_own(ctrl, "closed_loop").Cylinder(OBSTACLE.center_m, OBSTACLE.radius_m,
                                                              OBSTACLE.vehicle_radius_m))
        # the trajectory of the controller's own package (its reference checks the type)
        traj = _own(ctrl, "trajectories.library").make_trajectory("circle", duration_s=max(20.0, steps * cfg.dt))
        plant = make_plant(cfg)
        x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
        ctrl.reset(x)
        loops[name] = {"ctrl": ctrl, "traj": traj, "plant": plant, "x": x, "step": [], "mpc": []}
    for k in range(steps):
        for name in (("rev", "new") if k % 2 else ("new", "rev")):
            lp = loops[name]
            t0 = time.perf_counter()
            co = lp["ctrl"].step(k * cfg.dt, lp["x"], lp["traj"])
            lp["step"].append(time.perf_counter() - t0)
            lp["mpc"].append(co.mpc.solve_time_s)
            lp["x"] = lp["plant"].step(co.u)
    for name in ("rev", "new"):
        for what in ("step", "mpc"):
            a = np.asarray(loops[name][what][20:]) * 1e3
            print(f"{name} {what:4s} median {np.median(a):.4f}  p90 {np.percentile(a, 90):.4f}  p99 "
                  f"{np.percentile(a, 99):.4f} ms")
    r = {w: np.median(loops["new"][w][20:]) / np.median(loops["rev"][w][20:]) for w in ("step", "mpc")}
    print(f"closed loop, median ratio (working tree / {rev}): MPC {r['mpc']:.3f}, step {r['step']:.3f}")


def build(rev: str, N: int, builds: int) -> None:
    """The benchmark's tube MPC built by both versions alternately (which one first alternates)."""
    import importlib

    from bench_mpc import W_BENCH, bench_config

    makers = {}
    for pkg in ("rampc_rev", "rampc_new"):
        axes = importlib.import_module(f"{pkg}.experiments.axes")
        setup = importlib.import_module(f"{pkg}.experiments.mpc_setup")
        c = importlib.import_module(f"{pkg}.experiments.config").ScenarioConfig()
        mc = dataclasses.replace(c.mpc, horizon=N, on_failure="hold")
        l1 = axes.axis_controllers(bench_config(N).dt, c.l1)
        W = importlib.import_module(f"{pkg}.sets").Zonotope(np.asarray(W_BENCH.c), np.asarray(W_BENCH.G))
        makers[pkg] = (lambda setup=setup, mc=mc, l1=l1, W=W, dt=c.dt: setup.make_mpc("tube", mc, l1, dt, W=W))
    built = {pkg: make() for pkg, make in makers.items()}  # (the invariant set for tracking: computed once)
    times: dict[str, list[float]] = {pkg: [] for pkg in makers}
    for k in range(builds):
        for pkg in (("rampc_rev", "rampc_new") if k % 2 else ("rampc_new", "rampc_rev")):
            t0 = time.perf_counter()
            makers[pkg]()
            times[pkg].append(time.perf_counter() - t0)
    for pkg, v in times.items():
        a = np.asarray(v) * 1e3
        print(f"{pkg} build median {np.median(a):.3f}  p90 {np.percentile(a, 90):.3f} ms")
    ratio = np.median(times["rampc_new"]) / np.median(times["rampc_rev"])
    scratch: set[str] = set()  # work buffers (np.empty): they differ between builds of one version
    for pkg in makers:
        for _ in range(3):
            scratch |= set(differing_arrays(built[pkg], makers[pkg]()))
    diff = [name for name in differing_arrays(built["rampc_rev"], built["rampc_new"]) if name not in scratch]
    print(f"build median ratio (working tree / {rev}): {ratio:.3f}; arrays that differ: {diff or 'none'} "
          f"({len(scratch)} work buffers, which differ between builds of one version, not compared; a buffer that "
          "np.empty happened to fill alike in those builds can still be listed)")


def differing_arrays(a, b, name: str = "mpc") -> list[str]:
    """The array attributes in which ``a`` and ``b`` differ bit for bit (shape, dtype or bytes), with those of the
    objects of their own packages they hold (``mpc.qp._kf``)."""
    return [n for n, x, y in _arrays(a, b, name)
            if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes()]


def _arrays(a, b, name: str, depth: int = 0, seen: set | None = None):
    """Pairs of array attributes of ``a`` and ``b`` (and of the objects of their own packages they hold)."""
    seen = set() if seen is None else seen
    if id(a) in seen or depth > 3 or not hasattr(a, "__dict__"):
        return
    seen.add(id(a))
    for k, va in sorted(vars(a).items()):
        vb = vars(b).get(k)
        if isinstance(va, np.ndarray) and va.dtype != object:
            yield f"{name}.{k}", va, np.asarray(vb)
        elif hasattr(va, "__dict__") and type(va).__module__.split(".")[0].startswith("rampc"):
            yield from _arrays(va, vb, f"{name}.{k}", depth + 1, seen)


def _own(ctrl, module: str):
    """The module ``module`` of the controller's own package (rampc or rampc_rev)."""
    import importlib

    return importlib.import_module(type(ctrl).__module__.split(".")[0] + "." + module)

if __name__ == "__main__":
    main()

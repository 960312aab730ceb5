"""Results are records and designs are fixed: no array a controller returns or exposes can be written to change
what it does next (DESIGN.md: never mutate a caller's array, never return a view of internal state).

Found by a probe of the step path (a caller writing into every array a step returned, against an untouched
twin): writing into a command's ``r`` changed the next step's Γ check (the monitor kept the same array as the
previous reference), and writing into ``cmd.mpc.x_plan`` changed the next step's obstacle half-planes (built
around the previous plan) and so its input. The MPC's, the monitor's, the ℓ1 designs' and the terminal set's
arrays were writeable too, though the compiled step holds packed copies of them: writing into ``mpc.K`` or
``monitor.gamma`` would have split the Python fallbacks or the reports from what the kernel does.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from rampc.closed_loop import Command, Cylinder
from rampc.closed_loop.monitor import GammaCheck, GammaMonitor
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.scenario import make_controller, make_plant
from rampc.mpc import MPCSolution
from rampc.sets import Zonotope
from rampc.trajectories.library import make_trajectory

CFG = ScenarioConfig()
W = Zonotope.box([0.003, 0.04] * 3)
FAR = (30, 31)  # two measurements far outside X: the failure policy's fallbacks (the step's separate calls)
#: VerifiedQP's buffered form: the caller writes the bounds and rows in place (documented, verified per solve)
IN_PLACE_API = {"bl_buffer", "bu_buffer", "dynamic_rows", "dynamic_hinv_rows"}


def _arrays(obj, prefix: str = "cmd") -> dict[str, np.ndarray]:
    """Every array of a command, its MPC solution and its Γ check, by name."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            out[f"{prefix}.{f.name}"] = v
        elif isinstance(v, (MPCSolution, GammaCheck)):
            out.update(_arrays(v, f"{prefix}.{f.name}"))
    return out


def _controller(name: str, policy: str):
    cfg = dataclasses.replace(CFG, mpc=dataclasses.replace(CFG.mpc, on_failure=policy))
    c = make_controller(name, cfg, W)
    if c.uses_mpc:
        c.add_obstacle(Cylinder((0.0, 0.0), 0.7, 0.2))
    return c


def _fly(c, steps: int, *, keep: bool = True):
    """The benchmark's circle past the obstacle; each command with a copy of its arrays as they were returned."""
    traj = make_trajectory("circle", duration_s=8.0)
    plant = make_plant(CFG)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
    c.reset(x)
    kept = []
    for k in range(steps):
        xm = x + 50.0 if k in FAR else x
        co = c.step(k * CFG.dt, xm, traj)
        if keep:
            kept.append((co, {n: v.copy() for n, v in _arrays(co).items()}))
        x = plant.step(co.u)
    return kept, x, traj


@pytest.mark.parametrize("name", ["rampc", "ampc", "l1_only", "mpc_no_l1"])
@pytest.mark.parametrize("policy", ["hold", "ancillary"])
def test_every_array_a_step_returns_is_read_only_and_later_steps_leave_it_as_returned(name: str, policy: str):
    c = _controller(name, policy)
    kept, _, _ = _fly(c, 60)
    fallbacks = sum(co.fallback for co, _ in kept)
    assert fallbacks >= (1 if c.uses_mpc else 0)  # the separate calls ran too, not only the one-call step
    assert {"cmd.u", "cmd.r", "cmd.estimates"} <= set(kept[-1][1]) or not c.adaptive
    for k, (co, snap) in enumerate(kept):
        for n, v in _arrays(co).items():
            if n == "cmd.window":  # the controller's own window copy, read by nothing after the step
                continue
            assert not v.flags.writeable, f"step {k}: {n} is writeable"
            with pytest.raises(ValueError, match="read-only"):
                v[...] = 0.0
            assert np.array_equal(v, snap[n], equal_nan=True), f"step {k}: {n} changed after it was returned"


def test_the_step_paths_fixed_arrays_are_read_only_and_the_monitors_counts_are_copies():
    c = _controller("rampc", "hold")
    _fly(c, 5, keep=False)
    mpc, mon = c.mpc, c.monitor
    found = []
    objects = {"mpc": mpc, "mpc.terminal": mpc.terminal, "mpc.Z": mpc.Z, "mpc.qp": mpc.qp, "monitor": mon}
    for axis, l1 in c.l1.items():
        objects[f"l1[{axis}].design"] = l1.design
        objects[f"l1[{axis}].design.norm_G"] = l1.design.norm_G
        objects[f"l1[{axis}].params"] = l1.params
    for label, obj in objects.items():
        names = {k for k in vars(obj) if not k.startswith("_")} | {
            k for k, v in vars(type(obj)).items() if isinstance(v, property) and not k.startswith("_")}
        for n in sorted(names - IN_PLACE_API):
            v = getattr(obj, n)
            if isinstance(v, np.ndarray):
                found.append(f"{label}.{n}")
                if getattr(obj, n) is v:  # the object's own array (a property's fresh copy may be writeable)
                    assert not v.flags.writeable, f"{label}.{n} is writeable"
    for n in ("mpc.A", "mpc.K", "mpc.input_upper", "mpc.terminal.G_x", "monitor.gamma", "l1[x].design.k_m",
              "mpc.qp.static_scale"):
        assert n in found
    before = str(mon.stats())
    for n in ("exceedances", "max_excess", "max_ratio"):
        getattr(mon, n)[...] = 7  # a copy: the counts go on unchanged
    assert str(mon.stats()) == before


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_controller_keeps_its_arrays_read_only_and_steps_like_the_original(how: str):
    """Copied mid-run with its reference (the controller caches the reference's sampled table by identity: a
    controller copied alone samples the copy's table afresh, equal to rounding). With an obstacle: pickling a
    controller with obstacles raised "Can't pickle local object 'cylinder_generator.<locals>.gen1'" before the
    generator became a class (CylinderGenerator)."""
    c = _controller("rampc", "hold")
    _, x, traj = _fly(c, 20, keep=False)
    d, traj_d = copy.deepcopy((c, traj)) if how == "deepcopy" else pickle.loads(pickle.dumps((c, traj)))
    for obj in (d.mpc, d.monitor):
        for n in ("A", "B", "K", "gamma"):
            v = getattr(obj, n, None)
            if v is not None:
                assert not v.flags.writeable, n
    assert not d.mpc.terminal.G_x.flags.writeable and not d.mpc.qp.static_scale.flags.writeable
    for v in (d.mpc.Z.G, d.mpc.Z.c, d.mpc.X.F, d.mpc.X_t.g, d.l1["x"].model.A, d.l1["x"].params.theta_max,
              d.l1["x"].design.k_m, d.l1["x"].design.norm_G.per_output_upper):  # the sets and the ℓ1 designs
        assert not v.flags.writeable
    assert all(not v.flags.writeable for n, v in _arrays(d.last).items() if n != "cmd.window")
    for k in range(20, 30):
        a, b = c.step(k * CFG.dt, x, traj), d.step(k * CFG.dt, x, traj_d)
        for (n, va), vb in zip(_arrays(a).items(), _arrays(b).values(), strict=True):
            assert np.array_equal(va, vb, equal_nan=True), (k, n)
            assert not vb.flags.writeable or n == "cmd.window"


def test_records_built_by_hand_copy_the_callers_arrays_and_never_mark_them():
    u, r = np.array([1.0, 2.0]), np.array([0.5, 0.5])
    cmd = Command(u=u, r=r, mpc=None)
    chk = GammaCheck(residual=u, excess=r, exceeded=False)
    assert u.flags.writeable and r.flags.writeable  # the caller's arrays are untouched
    for v in (cmd.u, cmd.r, chk.residual, chk.excess):
        assert not v.flags.writeable
    u[0] = 9.0  # the caller's later write does not reach the records
    assert cmd.u[0] == 1.0 and chk.residual[0] == 1.0


def test_a_monitors_fixed_data_is_its_own_copy():
    A, B, g = np.eye(2), np.ones((2, 1)), np.array([0.1, 0.2])
    mon = GammaMonitor(A, B, g)
    assert A.flags.writeable and g.flags.writeable
    g[0] = 5.0  # the caller's array: the monitor keeps its own Γ
    assert mon.gamma[0] == 0.1
    chk = mon.check(np.zeros(2), np.zeros(1), np.array([0.15, 0.0]))
    assert chk.exceeded and not chk.residual.flags.writeable and mon.exceedances.tolist() == [1, 0]


def test_every_trajectory_and_a_controller_with_several_obstacles_pickle_and_sample_alike():
    """The paths were closures ("Can't pickle local object '_circle.<locals>.p'"): a trajectory could not reach a
    worker process, nor a controller that had stepped on one (it caches the reference)."""
    from rampc.trajectories.library import TRAJECTORY_NAMES, ObstacleDetour

    t = np.linspace(0.0, 25.0, 501)
    trajs = [make_trajectory(n, 20.0, 1.3) for n in TRAJECTORY_NAMES]
    trajs.append(ObstacleDetour((0.0, 0.0), 0.9, 0.8, 2.0, 1.0).trajectory())
    for tr in trajs:
        back = pickle.loads(pickle.dumps(tr))
        for a, b in zip(tr.sample(t), back.sample(t), strict=True):
            assert np.array_equal(a, b), tr.name
    c = _controller("rampc", "hold")
    c.add_obstacle(Cylinder((1.5, 0.0), 0.3, 0.2))  # two cylinders: the general form of the generator
    _, x, traj = _fly(c, 10, keep=False)
    d, traj_d = pickle.loads(pickle.dumps((c, traj)))
    for k in range(10, 15):
        assert np.array_equal(c.step(k * CFG.dt, x, traj).u, d.step(k * CFG.dt, x, traj_d).u)


def test_a_controller_copied_alone_samples_the_reference_afresh_and_steps_like_the_original():
    """ComposedController's Notes: the copy does not recognise the original reference (its cache key is the
    reference's identity) and samples it afresh; on the grid t = k dt a row's time is (k + i) dt whenever it is
    sampled (Reference.window), so the copy's window and steps are the original's bit for bit. (Before, the
    fresh rows at t + i dt differed from the table's j dt by rounding: windows by 1e-15, inputs by 2.5e-12
    after 20 steps through the ℓ1 loops.)"""
    c = _controller("rampc", "hold")
    _, x, traj = _fly(c, 20, keep=False)
    d = copy.deepcopy(c)
    for k in range(20, 40):
        a, b = c.step(k * CFG.dt, x, traj), d.step(k * CFG.dt, x, traj)
        assert np.array_equal(a.window, b.window) and np.array_equal(a.u, b.u), k


def test_stage_constraints_hold_read_only_copies_of_the_callers_rows():
    """StageConstraints kept the caller's F, G and h themselves, writeable: a later write by the caller changed
    what ``mpc.stage_constraints`` reports while the MPC's packed rows stayed as built."""
    from rampc.mpc import StageConstraints

    F, G, h = np.array([[0.3, 1.0]]), np.array([[1.0]]), np.array([3.0])
    sc = StageConstraints(F, G, h)
    assert F.flags.writeable and sc.F is not F
    for v in (sc.F, sc.G, sc.h, pickle.loads(pickle.dumps(sc)).F):
        assert not v.flags.writeable
    F[0, 0] = 9.0
    assert sc.F[0, 0] == 0.3

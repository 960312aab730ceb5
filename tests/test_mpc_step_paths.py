"""The fast control step, tested the way a closed loop uses it.

The step writes its data straight into the QP core's buffers, evaluates the constant rows by blocks, tries the
previous active set, dual updates and its successor (one stage earlier) before DAQP, takes a separable form of
Z's support when it applies, samples a Trajectory ahead and builds its result objects without the frozen dataclasses'
per-field setattr. Each of these is checked here against the plain form it replaces, and the whole closed loop
against an independent solver at every step.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cvxpy_reference import CvxpyMPC
from mpc_fixtures import circle_window, obstacle_halfplanes, quad_mpc
from rampc import TubeMPC
from rampc import _kernel as _k
from rampc.closed_loop import Command, Cylinder
from rampc.closed_loop.monitor import GammaCheck
from rampc.closed_loop.obstacles import cylinder_generator
from rampc.errors import ConfigurationError, NonFiniteInputError
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.scenario import make_controller, make_plant
from rampc.mpc import MPCSolution, StageConstraints
from rampc.sets import HPolytope, Zonotope
from rampc.trajectories import Reference
from rampc.trajectories.library import make_trajectory


def _tube(rng: np.random.Generator, *, terminal: str, stage: bool, one_sided_u: bool) -> TubeMPC:
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    ulo = -np.inf if one_sided_u else -2.0
    sc = StageConstraints(np.array([[0.3, 1.0]]), np.array([[1.0]]), np.array([3.0])) if stage else None
    return TubeMPC(A, B, np.diag([5.0, 1.0]), np.array([[0.5]]), int(rng.integers(3, 9)),
                   W=Zonotope.box([0.01, 0.02]), state_constraints=HPolytope.box([-4.0, -2.0], [4.0, 2.0]),
                   input_lower=[ulo], input_upper=[2.0], terminal_set=terminal, stage_constraints=sc)


@pytest.mark.parametrize("terminal", ["none", "tracking"])
@pytest.mark.parametrize("stage", [False, True])
@pytest.mark.parametrize("one_sided_u", [False, True])
def test_block_evaluation_equals_the_dense_rows(terminal: str, stage: bool, one_sided_u: bool) -> None:
    if one_sided_u and terminal == "tracking":
        pytest.skip("the invariant set for tracking needs a bounded U")
    rng = np.random.default_rng(3)
    mpc = _tube(rng, terminal=terminal, stage=stage, one_sided_u=one_sided_u)
    qp = mpc.qp
    for _ in range(50):
        z = rng.normal(size=mpc.nz) * 10.0 ** rng.uniform(-3, 3)
        out = qp.row_values(z)[: qp.ms]
        dense = qp._A[: qp.ms] @ z
        np.testing.assert_allclose(out, dense, rtol=1e-12, atol=1e-12 * np.abs(z).max())


def test_block_evaluation_of_the_quadrotor_tube_and_nominal() -> None:
    rng = np.random.default_rng(4)
    for kind in ("tube", "nominal"):
        mpc = quad_mpc(kind)
        qp = mpc.qp
        for _ in range(20):
            z = rng.normal(size=mpc.nz)
            out = qp.row_values(z)[: qp.ms]
            np.testing.assert_allclose(out, qp._A[: qp.ms] @ z, rtol=1e-12, atol=1e-12)


def test_successor_map_moves_each_staged_row_one_stage_earlier() -> None:
    mpc = quad_mpc("tube")
    succ = mpc.qp._succ
    assert succ is not None
    ms, nu = mpc.qp.ms, mpc.nu
    # half-planes: stage i → i − 1, stage 0 has none
    hp = np.arange(ms, mpc.qp.m)
    assert succ[hp[0]] == -1
    np.testing.assert_array_equal(succ[hp[1:]], hp[:-1])
    # inputs: u_i,j → u_{i−1},j
    u_rows = np.arange(mpc._nu_rows)
    np.testing.assert_array_equal(succ[u_rows[nu:]], u_rows[:-nu])
    assert (succ[u_rows[:nu]] == -1).all()
    # the tube's and the terminal set's rows continue as themselves
    o = mpc._nu_rows + mpc._nx_rows + mpc._ns_rows
    stay = np.arange(o, ms)
    np.testing.assert_array_equal(succ[stay], stay)


def test_separable_support_equals_the_zonotope_support() -> None:
    mpc = quad_mpc("tube")
    rng = np.random.default_rng(5)
    N = mpc.N
    x = np.zeros(mpc.nx)
    R = circle_window(0, N)
    for normals in ("positions", "dense"):
        a = np.zeros((N + 1, mpc.nx))
        if normals == "positions":  # one coordinate per generator of Z (the obstacle's form): separable
            a[:, [0, 2]] = rng.normal(size=(N + 1, 2))
        else:  # position and velocity of one axis share generators: the general form
            a = rng.normal(size=(N + 1, mpc.nx))
        b = rng.uniform(1.0, 3.0, N + 1)
        mpc._fill(x, R, None, (a, b))
        rows = mpc.qp.dynamic_rows
        norms = np.linalg.norm(np.matmul(a[:, None, :], mpc._Mx_hp)[:, 0, :], axis=1)
        expect = (b - mpc.Z.support(a)) / norms
        np.testing.assert_allclose(mpc.qp.bu_buffer[mpc.qp.ms :], expect, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(rows, axis=1), 1.0, rtol=1e-12)
    # both forms were taken: no generator of Z has two non-zeros among the positions' columns, many among all
    assert ((mpc._ZG[[0, 2]] != 0).sum(axis=0) <= 1).all()
    assert ((mpc._ZG != 0).sum(axis=0) > 1).any()


def test_the_core_used_directly_does_not_corrupt_the_next_mpc_step() -> None:
    """The MPC keeps its constant bounds in the core's buffers; a direct call of the core's copying ``solve``
    overwrites them, and the MPC must notice and restore them (the ``fills`` counter)."""
    mpc, fresh = quad_mpc("tube"), quad_mpc("tube")
    N = mpc.N
    x = np.array([0.05, 0.0, -1.0, 0.1, 1.0, 0.0])
    R = circle_window(0, N)
    hp = obstacle_halfplanes(R)
    s0 = mpc.solve(x, R, halfplanes=hp)
    qp = mpc.qp
    qp.solve(np.zeros(qp.n), np.full(qp.m, -1.0), np.full(qp.m, 1.0), np.zeros((qp.md, qp.n)))
    mpc.reset()
    s1 = mpc.solve(x, R, halfplanes=hp)
    s2 = fresh.solve(x, R, halfplanes=hp)
    np.testing.assert_array_equal(s1.u, s2.u)
    np.testing.assert_array_equal(s0.u, s2.u)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_a_copied_mpc_keeps_its_buffers_shared_and_steps_like_the_original(how: str, kind: str) -> None:
    """The core's buffers (bounds, dynamic rows, their H⁻¹ rows) are views the MPC and the kernel share; a copy
    (deepcopy, pickle) rebuilds them as views of its own arrays, so that a copy taken mid-run, and then driven
    through steps with and without half-planes and a direct call of its core, steps bit for bit like the
    original (before, a copy's writes through a detached view never reached its kernel)."""
    import copy
    import pickle

    mpc = quad_mpc(kind)
    N = mpc.N
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)
    rng = np.random.default_rng(4)
    x = circle_window(0, N)[0]
    plan = None
    for k in range(0, 20, 2):
        R = circle_window(k, N)
        s = mpc.solve(x, R, halfplanes=gen(R, plan))
        plan = s.x_plan
        x = s.x_plan[1] + rng.normal(scale=0.003, size=mpc.nx)
    cp = copy.deepcopy(mpc) if how == "deepcopy" else pickle.loads(pickle.dumps(mpc))
    for m in (mpc, cp):
        q = m.qp
        assert np.shares_memory(q.bl_buffer, q._bb) and np.shares_memory(q.bu_buffer, q._bb)
        assert np.shares_memory(q.dynamic_rows, q._A) and np.shares_memory(q.dynamic_hinv_rows, q._kf)
    assert not np.shares_memory(cp.qp._bb, mpc.qp._bb)
    # the copy's kernel calls take its own arrays (the fixed arguments go by address: _kernel.fixed_table): a step
    # of the copy leaves the original's memory as it was
    before = [a.copy() for a in mpc._fixed]
    cp.solve(x, circle_window(20, N), halfplanes=gen(circle_window(20, N), plan))
    for a, b in zip(mpc._fixed, before, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(cp._fixed, mpc._fixed, strict=True):
        assert not np.shares_memory(a, b)
    for k in range(20, 100, 2):
        R = circle_window(k, N)
        hp = gen(R, plan) if (k // 10) % 3 != 1 else None
        if k == 60:  # a direct call of each core overwrites its buffers: each MPC must restore its own
            for m in (mpc, cp):
                q = m.qp
                q.solve(np.zeros(q.n), np.full(q.m, -1.0), np.full(q.m, 1.0), np.zeros((q.md, q.n)))
        s1, s2 = mpc.solve(x, R, halfplanes=hp), cp.solve(x, R, halfplanes=hp)
        assert s1.status == s2.status
        np.testing.assert_array_equal(s1.u, s2.u)
        if s1.ok:
            plan = s1.x_plan
            x = s1.x_plan[1] + rng.normal(scale=0.003, size=mpc.nx)


def _field_names(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


_W_QUAD = Zonotope.box([0.003, 0.04] * 3)  # the quadrotor's model error bound in these closed loops


def _flying(cfg: ScenarioConfig, duration_s: float):
    """The quadrotor's controller (with the obstacle), a circle and the plant reset at its start: (ctrl, traj,
    plant, x)."""
    ctrl = make_controller("rampc", cfg, _W_QUAD)
    ctrl.add_obstacle(Cylinder((0.0, 0.0), 0.7, 0.2))
    traj = make_trajectory("circle", duration_s=duration_s)
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
    ctrl.reset(x)
    return ctrl, traj, plant, x


def test_fast_constructors_build_every_field() -> None:
    cfg = ScenarioConfig()
    ctrl, traj, plant, x = _flying(cfg, 2.0)
    for k in range(3):
        co = ctrl.step(k * cfg.dt, x, traj)
        x = plant.step(co.u)
    assert set(vars(co)) == _field_names(Command)
    assert co.gamma is not None and set(vars(co.gamma)) == _field_names(GammaCheck)
    assert co.mpc is not None
    assert set(vars(co.mpc)) - {"_offset", "cost"} == _field_names(MPCSolution)
    # the same values as the dataclass constructor
    sol = co.mpc
    rebuilt = MPCSolution(**{n: getattr(sol, n) for n in _field_names(MPCSolution)})
    object.__setattr__(rebuilt, "_offset", vars(sol)["_offset"])  # what the dataclass path sets after construction
    assert rebuilt.cost == sol.cost
    np.testing.assert_array_equal(rebuilt.x_s, sol.x_s)


def test_trajectory_rows_sampled_ahead_equal_fresh_samples_and_callables_are_not_called_ahead() -> None:
    traj = make_trajectory("figure_eight", duration_s=8.0)
    dt, N, orders = 0.02, 20, (2, 2, 2)
    ref = Reference(traj)
    ref.AHEAD_ROWS = 100  # (tables of 121 rows: 101 windows each)
    sampled: list[int] = []
    rows = ref._rows
    ref._rows = lambda ts, o: (sampled.append(len(ts)), rows(ts, o))[1]  # type: ignore[method-assign]
    for k in range(400):  # past the end of the trajectory and across the tables of rows
        w = ref.window(k * dt, N, dt, orders)
        fresh = Reference(traj).window(k * dt, N, dt, orders)
        np.testing.assert_array_equal(w, fresh)  # on the grid k dt a row's time is (k + i) dt: the same floats
        w[:] = np.nan  # the window is the caller's copy
    # one table per N + 1 + AHEAD_ROWS rows: 400 windows from four vectorised samples
    assert sampled == [N + 1 + 100] * 4
    assert np.isfinite(ref.window(0.0, N, dt, orders)).all()
    # a time that is not finite is refused with a typed error, with a table in hand or not (not a ValueError
    # of the table's row index), and the table still serves
    for t_bad in (np.nan, np.inf, -np.inf):
        for r in (ref, Reference(traj)):
            with pytest.raises(NonFiniteInputError, match="sample times must be finite"):
                r.window(t_bad, N, dt, orders)
    for bad_N, bad_dt in ((N, 0.0), (N, -dt), (N, np.nan), (-1, dt)):  # (no table with dt = 0: no division by 0)
        for _ in range(2):
            with pytest.raises(ConfigurationError, match="N ≥ 0 and a sample time dt > 0"):
                ref.window(0.0, bad_N, bad_dt, orders)
    n_sampled = len(sampled)  # (the table sampled at t = 0 above)
    np.testing.assert_array_equal(ref.window(5 * dt, N, dt, orders), Reference(traj).window(5 * dt, N, dt, orders))
    assert len(sampled) == n_sampled
    calls: list[float] = []

    def live(t: float):
        calls.append(t)
        return np.array([np.sin(t), 0.0, 1.0])

    ref = Reference(live)
    for k in range(30):
        w = ref.window(k * dt, N, dt, orders)
        assert max(calls) <= k * dt + N * dt + 1e-3  # at most the window's last row (and its finite differences)
        # the consecutive windows' rows (one new row a step) are a fresh window's, bit for bit
        np.testing.assert_array_equal(w, Reference(live).window(k * dt, N, dt, orders))


@pytest.mark.parametrize(("horizon", "steps", "every", "expected", "image_first"), [
    (20, 300, 3, {"warm", "updated"}, False),
    (50, 160, 10, {"warm", "updated"}, False),
    # the successor's image tried right after the previous set at every step (the order `candidates` takes after
    # a step the first updates did not solve): it verifies at N = 40 (steps 1 and 149)
    (40, 160, 10, {"warm", "shifted", "updated"}, True),
])
def test_closed_loop_every_step_matches_an_independent_solver_and_exercises_every_path(
    horizon: int, steps: int, every: int, expected: set[str], image_first: bool
) -> None:
    """Steps of the default quadrotor's tube MPC past an obstacle (the benchmark's loop): the applied u against
    cvxpy + Clarabel at high accuracy (every few steps, and at every step the successor's image verified), and
    the warm, successor and updated paths all taken, in both orders of the candidates."""
    cfg = ScenarioConfig()
    cfg = dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, on_failure="raise", horizon=horizon))
    W = Zonotope.box([0.003, 0.04] * 3)
    ctrl = make_controller("rampc", cfg, W)
    ctrl.add_obstacle(Cylinder((0.0, 0.0), 0.7, 0.2))
    oracle = CvxpyMPC(make_controller("rampc", cfg, W).mpc, high_accuracy=True)
    traj = make_trajectory("circle", duration_s=8.0)
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
    ctrl.reset(x)
    paths: dict[str, int] = {}
    worst = 0.0
    for k in range(steps):
        hp = ctrl.halfplanes(ctrl.window(k * cfg.dt, traj))
        if image_first:
            ctrl.mpc.qp._ki[_k.Q_IMAGE_FIRST] = 1
        co = ctrl.step(k * cfg.dt, x, traj)
        sol = co.mpc
        assert sol is not None and sol.ok
        paths[sol.path] = paths.get(sol.path, 0) + 1
        if k % every == 0 or sol.path == "shifted":
            st, u_ref, *_ = oracle.solve(x, co.window, halfplanes=hp)
            assert st == "optimal"
            worst = max(worst, float(np.max(np.abs(sol.u - u_ref))))
        x = plant.step(co.u)
    assert worst < 1e-6, worst
    assert expected <= set(paths), paths


def test_input_limits_are_fixed_at_construction() -> None:
    cfg = ScenarioConfig()
    ctrl = make_controller("rampc", cfg, Zonotope.box([0.003, 0.04] * 3))
    c = ctrl.l1["x"]
    with pytest.raises(AttributeError):
        c.input_limits = (-1.0, 1.0)  # type: ignore[misc]


def test_reset_forgets_the_candidates_order_and_then_equals_a_fresh_object() -> None:
    """The candidates' order is state between steps (``_kernel.candidates``: the image first after a step the
    first updates did not solve). Along the benchmark's loop at N = 50 it is set on some steps; after ``reset()``
    it is cleared, and the next steps equal a fresh object's bit for bit, paths included."""
    cfg = ScenarioConfig()
    cfg = dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, on_failure="raise", horizon=50))
    ctrl, traj, plant, x = _flying(cfg, 8.0)
    flags = []
    for k in range(120):
        co = ctrl.step(k * cfg.dt, x, traj)
        flags.append(int(ctrl.mpc.qp._ki[_k.Q_IMAGE_FIRST]))
        x = plant.step(co.u)
    assert 1 in flags and 0 in flags, flags
    ctrl.mpc.qp._ki[_k.Q_IMAGE_FIRST] = 1  # whatever the last step left
    ctrl.reset(x, traj, 120 * cfg.dt)
    assert ctrl.mpc.qp._ki[_k.Q_IMAGE_FIRST] == 0
    fresh = make_controller("rampc", cfg, _W_QUAD)
    fresh.reset(x, traj, 120 * cfg.dt)
    # the same problems to both (the window and half-planes from the reused controller: a reference sampled ahead
    # from another start time differs from a fresh one's by rounding, ~1e-12 here)
    for k in range(120, 160):
        w = ctrl.window(k * cfg.dt, traj)
        hp = ctrl.halfplanes(w)
        ca, cb = ctrl.step_window(x, w, hp), fresh.step_window(x, w, hp)
        assert np.array_equal(ca.u, cb.u) and ca.mpc.path == cb.mpc.path, (k, ca.u - cb.u)
        x = plant.step(ca.u)


def _fields(sol: MPCSolution) -> dict:
    """Every field of a solution but its timings (arrays as bytes: compared bit for bit)."""
    def plain(v):
        if isinstance(v, np.ndarray):
            return v.shape, v.tobytes()
        return tuple(plain(w) for w in v) if isinstance(v, tuple) else v

    return {f.name: plain(getattr(sol, f.name)) for f in dataclasses.fields(sol)
            if f.name not in ("solve_time_s", "solver_time_s")}


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_the_usual_call_and_any_other_form_of_the_same_data_give_the_same_steps(kind: str) -> None:
    """solve checks the host's usual call (float64 arrays of the right shapes, writeable, the state C-contiguous)
    without its general input checks; lists, a strided state, a (1, nx) state, read-only arrays, a window as nested
    lists and half-planes as lists or read-only take the general checks. Both give the same solutions bit for bit,
    step after step (half-planes on and off, a failure, a reset, cold starts), and neither compiles another kernel
    (a strided or read-only array is another type to numba)."""
    fast, other = quad_mpc(kind), quad_mpc(kind)
    signatures = None
    x = circle_window(0, fast.N)[0]

    def readonly(v):
        w = v.copy()
        w.setflags(write=False)
        return w

    forms = [lambda v: v.tolist(), lambda v: np.repeat(v, 2)[::2], lambda v: v.reshape(1, -1), readonly]
    for k in range(60):
        R = circle_window(k, fast.N)
        hp = obstacle_halfplanes(R) if (k // 7) % 2 else None
        if k == 30:
            for m in (fast, other):
                m.reset()
        if k == 45:
            x = x + 40.0  # far outside X: a failure, then the hold policy
        s1 = fast.solve(x, R, halfplanes=hp, warm_start=k % 11 != 5)
        hp2 = None if hp is None else ((hp[0].tolist(), list(hp[1])) if k % 4 else (readonly(hp[0]), readonly(hp[1])))
        R2 = (R.tolist(), R, readonly(R))[k % 3]
        s2 = other.solve(forms[k % 4](x), R2, halfplanes=hp2, warm_start=k % 11 != 5)
        assert _fields(s1) == _fields(s2), f"step {k}"
        x = s1.x_plan[1] if s1.status.ok else x - 40.0
        if signatures is None:  # (the compiled kernel's, once loaded; none when it runs as plain Python)
            signatures = len(getattr(_k.mpc_step_t, "signatures", ()))
    assert len(getattr(_k.mpc_step_t, "signatures", ())) == signatures


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_arrays_that_came_through_pickle_take_the_usual_calls_path(kind: str, monkeypatch) -> None:
    """An array unpickled (a state sent through a pipe or a queue, a recorded loop loaded again) has a float64
    dtype object of its own: equal to float64's, not the same object. solve's usual call accepts it (before, every
    step of such a host took the general checks, ≈ 20 % of a replayed step), with the same solutions bit for bit
    as the arrays it was pickled from; the ℓ1 axis's usual call too."""
    import pickle

    from rampc.mpc.core import LinearMPC

    checked = []
    orig = LinearMPC._check_inputs

    def counting(self, *args):
        checked.append(self)
        return orig(self, *args)

    monkeypatch.setattr(LinearMPC, "_check_inputs", counting)
    a, b = quad_mpc(kind), quad_mpc(kind)
    x = circle_window(0, a.N)[0]
    for k in range(12):
        R = circle_window(k, a.N)
        hp = obstacle_halfplanes(R) if k % 3 else None
        xp, Rp, hpp = pickle.loads(pickle.dumps((x, R, hp)))
        assert xp.dtype == np.float64 and xp.dtype is not np.dtype(np.float64)  # (what this test is about)
        s1 = a.solve(x, R, halfplanes=hp)
        s2 = b.solve(xp, Rp, halfplanes=hpp)
        assert _fields(s1) == _fields(s2), f"step {k}"
        x = s1.x_plan[1].copy()  # (the plan's arrays are read-only: the general checks' case)
    assert len(checked) == 2  # each MPC's first step: its buffers' first fill (_linear_term), then the usual call
    # reused as a loop does: after reset(), and after a failed step (far outside X: the hold policy), the unpickled
    # host still takes the general checks no more often than the in-process one, with the same solutions
    checked.clear()
    for m in (a, b):
        m.reset()
    for k in range(12, 24):
        R = circle_window(k, a.N)
        xk = x + 40.0 if k == 15 else x
        hp = obstacle_halfplanes(R) if k % 3 else None
        xp, Rp, hpp = pickle.loads(pickle.dumps((xk, R, hp)))
        s1 = a.solve(xk, R, halfplanes=hp)
        s2 = b.solve(xp, Rp, halfplanes=hpp)
        assert _fields(s1) == _fields(s2), f"step {k}"
        if k == 15:
            assert not s1.status.ok
        else:
            x = s1.x_plan[1].copy()
    assert sum(m is b for m in checked) == sum(m is a for m in checked) <= 2
    ctrl = make_controller("rampc", ScenarioConfig(), Zonotope.box([0.003, 0.04] * 3))
    ax = ctrl.l1["x"]
    ax.reset(np.zeros(2))
    xs = pickle.loads(pickle.dumps(np.array([0.01, 0.0])))
    monkeypatch.setattr("rampc.adaptive.controller.real_array", None)  # (the general path would call it)
    assert np.isfinite(ax.step(xs, 0.1))


def test_read_only_and_strided_inputs_of_the_generators_and_the_monitor_compile_nothing_new() -> None:
    """The cylinders' generator, ``Cylinder.halfplanes`` and ``GammaMonitor.check`` take read-only, strided and
    Fortran-ordered arrays (copied to the kernels' type, :func:`rampc._kernel.as_kernel_array`) with the same
    results as plain ones, without another compiled specialisation of their kernels."""
    from rampc.closed_loop.monitor import GammaMonitor

    def ro(v):
        w = np.array(v)
        w.setflags(write=False)
        return w

    R = circle_window(3, 12)
    plan = R + 0.01
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), 6, 0, 2)
    cyl = Cylinder((0.2, -0.1), 0.5, 0.1)
    mon, twin = (GammaMonitor(np.eye(6), np.ones((6, 3)), np.full(6, 0.05)) for _ in range(2))
    xp, rp, x = R[0], R[1, :3], R[1]
    want = (gen(R, plan), cyl.halfplanes(R[:, [0, 2]]), twin.check(xp, rp, x))
    kernels = [getattr(_k, n) for n in ("plan_tangents", "tangent_halfplanes", "gamma_check")]
    before = [len(getattr(f, "signatures", ())) for f in kernels]
    for form in (ro, lambda v: np.asfortranarray(v), lambda v: np.repeat(np.asarray(v), 2, axis=-1)[..., ::2]):
        got = (gen(form(R), form(plan)), cyl.halfplanes(form(R[:, [0, 2]])), mon.check(form(xp), form(rp), form(x)))
        for g, w in zip(got[0] + got[1], want[0] + want[1], strict=True):
            assert np.array_equal(g, w)
        assert np.array_equal(got[2].residual, want[2].residual) and got[2].exceeded == want[2].exceeded
        twin.check(xp, rp, x)  # (the twin's counts follow the monitor's)
    assert [len(getattr(f, "signatures", ())) for f in kernels] == before
    assert mon.steps == 3 and twin.steps == 4


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_the_cost_of_a_solution_does_not_follow_a_window_the_caller_overwrites(kind: str) -> None:
    """A host that reuses one window array (and input reference) in place: each solution's cost, computed on first
    access, is still that of the data it was solved for (solve keeps copies, on the usual call's path too)."""
    mpc, twin = quad_mpc(kind), quad_mpc(kind)
    buf = np.empty((mpc.N + 1, mpc.nx))
    ubuf = np.empty((mpc.N, mpc.nu))
    sols, want = [], []
    for k in range(4):
        R = circle_window(k, mpc.N)
        buf[:] = R
        Ur = mpc.feedforward(R) + 0.01 * k
        ubuf[:] = Ur
        sols.append(mpc.solve(R[0], buf, u_ref=ubuf if k % 2 else None))
        want.append(twin.solve(R[0], R.copy(), u_ref=Ur.copy() if k % 2 else None).cost)
    buf[:] = 0.0
    ubuf[:] = 0.0
    assert [s.cost for s in sols] == want

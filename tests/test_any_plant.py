"""The plant-agnostic API: the builder, a host loop that is not simulate(), references in every form, Γ of any
plant, and the rotorpy plant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import double_integrator
from rampc.adaptive import ParameterBox
from rampc.bounds.characterize import CharacterizationPlan, StepTest, SumOfSines, characterize
from rampc.closed_loop import Cylinder, GammaMonitor, RateMismatchError, Recorder, simulate
from rampc.design import AxisDesign, ControllerDesign, MPCDesign, QuadrotorDesign
from rampc.errors import ConfigurationError, NonFiniteInputError
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.scenario import make_plant, x_bounds
from rampc.linear import LowPassFilter, place_poles
from rampc.plants import PaperPlant, Quadrotor, QuadrotorParams
from rampc.trajectories import make_trajectory
from rampc.trajectories.reference import Reference

GAMMA = (0.0019, 0.0525, 0.0022, 0.048, 0.0018, 0.045)  # the default characterisation's Γ (rounded)


def _metrics_without_timing(m: dict) -> dict:
    return {k: v for k, v in m.items() if not k.startswith("solve_ms")}


def test_host_loop_matches_simulate_bit_for_bit() -> None:
    """RAMPC from the builder, flown by a hand-written loop (the host's own stepping, reference as a callable),
    gives exactly simulate()'s metrics on the same seed; e is also recomputed by hand."""
    design = QuadrotorDesign(dt=0.02).with_gamma(GAMMA)
    traj = make_trajectory("circle", duration_s=4.0)
    params = QuadrotorParams(mass_kg=0.65, wind_mean_m_s=(1.0, 0.0, 0.0))

    ctrl_a = design.build("rampc")
    ctrl_a.add_obstacle(Cylinder((0.0, 1.6), 0.3), vehicle_radius=0.2)
    res = simulate(ctrl_a, Quadrotor(params, 0.02), traj, np.random.default_rng(7))

    ctrl_b = design.build("rampc")
    ctrl_b.add_obstacle(Cylinder((0.0, 1.6), 0.3), vehicle_radius=0.2)
    plant = Quadrotor(params, 0.02)
    x = plant.reset(traj.states([0.0])[0], np.random.default_rng(7))
    ctrl_b.reset(x)
    rec = Recorder(ctrl_b)
    errors = []
    for k in range(200):
        t = k * 0.02
        cmd = ctrl_b.step(t, x, traj)
        rec.record(cmd, x, plant.true_state)
        errors.append(np.linalg.norm(cmd.window[0, 0::2] - plant.true_state[0::2]))
        x = plant.step(cmd.u)
        rec.record_plant(plant.true_state, plant.substep_positions)
    mine = rec.result()
    assert _metrics_without_timing(mine.metrics()) == _metrics_without_timing(res.metrics())
    np.testing.assert_array_equal(mine.u, res.u)
    assert mine.metrics()["mean_position_error_m"] == pytest.approx(float(np.mean(errors)), abs=1e-12)
    assert res.metrics()["fallbacks"] == 0


def test_the_experiments_build_through_the_design() -> None:
    from rampc.experiments.scenario import make_controller
    from rampc.sets.zonotope import Zonotope

    cfg = ScenarioConfig()
    a = make_controller("ampc", cfg, Zonotope.box(GAMMA))
    b = QuadrotorDesign.from_scenario(cfg, GAMMA).build("ampc")
    x = np.array([0.1, 0.0, -0.2, 0.1, 1.0, 0.0])
    traj = make_trajectory("figure_eight")
    for c in (a, b):
        c.reset(x)
    np.testing.assert_array_equal(a.step(0.0, x, traj).u, b.step(0.0, x, traj).u)


@pytest.mark.parametrize("offset", [0.5, 0.25, 0.75, 1e-12, 0.5 - 1e-12])
def test_array_windows_of_a_host_off_the_sample_grid_are_consecutive_samples(offset) -> None:
    """A host whose clock is off the arrays' grid by a fraction of a period: every window is N + 1 consecutive
    samples, one sample on per step (before: np.rint rounded a half period to even, windows k, k, k + 2, k + 2)."""
    dt, N = 0.02, 6
    P = np.column_stack([np.arange(40.0), -np.arange(40.0), np.ones(40)])
    ref = Reference(P, dt=dt)
    first = None
    for k in range(20):
        w = ref.window((k + offset) * dt, N, dt, (2, 2, 2))[:, 0]
        first = w[0] if first is None else first
        np.testing.assert_array_equal(w, first + k + np.arange(N + 1), err_msg=str((offset, k)))
        fresh = Reference(P, dt=dt).window((k + offset) * dt, N, dt, (2, 2, 2))[:, 0]  # (sampled afresh)
        np.testing.assert_array_equal(fresh, w)
    assert first == (1.0 if offset >= 0.5 - 1e-9 else 0.0)


def test_reference_forms_give_the_same_windows() -> None:
    dt, N = 0.02, 20
    traj = make_trajectory("lissajous", duration_s=3.0)
    ts = np.arange(0, 151) * dt  # samples up to the end (3 s)
    p, v, a = traj.sample(ts)

    def fn(t: float):
        pp, vv, aa = traj.sample(np.array([min(t, 3.0)]))
        return pp[0], vv[0], aa[0]

    forms = [Reference(traj), Reference(fn, end_s=3.0), Reference((p, v, a), dt), Reference({"p": p, "v": v}, dt)]
    orders = (2, 2, 2)
    for t in (0.0, 0.5, 2.6, 3.0, 3.5):
        w0 = forms[0].window(t, N, dt, orders)
        for f in forms[1:]:
            np.testing.assert_allclose(f.window(t, N, dt, orders), w0, atol=1e-9, rtol=0)
    # a finite reference ends at rest: after the end, the end position with zero velocity
    w = forms[2].window(2.9, N, dt, orders)
    assert np.all(w[6:, 1::2] == 0.0)
    np.testing.assert_array_equal(w[6:, 0::2], np.tile(p[-1], (N - 5, 1)))
    # positions only: velocity by differences, still a motion (not zeros)
    wp = Reference(p, dt).window(1.0, N, dt, orders)
    np.testing.assert_allclose(wp[:, 1::2], forms[0].window(1.0, N, dt, orders)[:, 1::2], atol=5e-3)


def test_zero_ramp_trajectory_starts_at_full_speed() -> None:
    traj = dataclasses.replace(make_trajectory("circle", duration_s=2.0), ramp_s=0.0)
    w = traj.window(0, 5, 0.02)
    assert np.all(np.isfinite(w))
    assert np.hypot(w[0, 1], w[0, 3]) == pytest.approx(2 * np.pi / 6.0, rel=1e-6)  # R ω at t = 0
    with pytest.raises(ConfigurationError, match="ramp_s"):
        dataclasses.replace(traj, ramp_s=-1.0)


def test_moving_start_and_reset_reuse() -> None:
    design = QuadrotorDesign().with_gamma(GAMMA)
    c = design.build("rampc")
    traj = make_trajectory("circle", duration_s=5.0)
    x = traj.states([1.0])[0]  # moving at 1 m/s
    c.reset(x, traj, t=1.0)
    u1 = [c.step(1.0 + k * 0.02, x, traj).u for k in range(3)]
    c.reset(x, traj, t=1.0)  # the same object after reset: the same answers
    u2 = [c.step(1.0 + k * 0.02, x, traj).u for k in range(3)]
    np.testing.assert_array_equal(np.array(u1), np.array(u2))


def test_a_host_clock_counting_from_the_epoch_is_on_time_and_a_clock_too_coarse_is_refused() -> None:
    """``t = t₀ + k dt`` with t₀ = 1.7e9 s (Unix time): on time, the same commands as from t₀ = 0 (before: the
    rounding of t, 2.4e-7 s, broke the 1e-6 dt tolerance and the first step raised RateMismatchError); where
    doubles are further apart than 1e-3 dt, a RateMismatchError that says so, and nothing changed."""
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    hold = lambda t: np.array([0.0, 0.0, 1.0])  # noqa: E731
    us = []
    for t0 in (0.0, 1.7e9):
        c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
        c.reset(x)
        us.append([c.step(t0 + k * 0.02, x, hold).u for k in range(200)])
    np.testing.assert_array_equal(np.array(us[0]), np.array(us[1]))
    c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
    c.reset(x)
    with pytest.raises(RateMismatchError, match="too coarse"):
        c.step(1e15, x, hold)
    assert c.last is None
    c.step(0.0, x, hold)
    with pytest.raises(RateMismatchError, match=r"dt = 0\.02"):
        c.step(1.7e9, x, hold)


def test_bad_host_inputs_are_typed_errors() -> None:
    c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c.reset(x)
    hold = lambda t: np.array([0.0, 0.0, 1.0])  # noqa: E731
    c.step(0.0, x, hold)
    with pytest.raises(RateMismatchError, match=r"dt = 0\.02"):
        c.step(0.03, x, hold)
    with pytest.raises(NonFiniteInputError, match="reference"):
        c.step(0.02, x, lambda t: np.array([0.0, np.nan, 1.0]))
    with pytest.raises(ConfigurationError, match=r"reference.*2 entries"):
        c.step(0.02, x, lambda t: np.array([0.0, 1.0]))
    with pytest.raises(ConfigurationError, match="reference"):
        c.step(0.02, x, lambda t: (np.zeros(3), np.zeros(4)))
    with pytest.raises(ConfigurationError, match="dt"):
        Reference(np.zeros((5, 3)))  # arrays without their sample time
    # a plant at another rate
    with pytest.raises(RateMismatchError, match=r"plant steps every 0\.01"):
        simulate(c, Quadrotor(QuadrotorParams(), 0.01), make_trajectory("circle", 1.0))
    # the state and obstacle checks
    with pytest.raises(ConfigurationError, match="6 entries"):
        c.reset(np.zeros(4))
    with pytest.raises(ConfigurationError, match="no MPC"):
        QuadrotorDesign().build("l1_only").add_obstacle(Cylinder((0, 0), 0.3))
    with pytest.raises(ConfigurationError, match="needs Γ"):
        QuadrotorDesign().build("rampc")
    with pytest.raises(ConfigurationError, match="unknown controller"):
        QuadrotorDesign().build("pid")
    with pytest.raises(ConfigurationError, match="plant_model"):
        ScenarioConfig(plant_model="gazebo")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="gamma"):
        QuadrotorDesign(gamma=(0.1, 0.1))


def _paper_axis(dt: float = 0.02) -> AxisDesign:
    m = double_integrator(dt)
    km = place_poles(m.A, m.b_m, np.exp(np.array([-3 + 2j, -3 - 2j]) * dt))
    return AxisDesign(m, km, LowPassFilter(20.0, dt), ParameterBox([-0.05, -0.6], [0.05, 0.1], -2.5, 2.5), 1.0)


def test_generic_design_flies_the_papers_plant() -> None:
    """One axis, the generic ControllerDesign, the tube MPC on its ideal model: any (A, b_m), not only quadrotors."""
    ax = _paper_axis()
    mpc = MPCDesign(horizon=15, Q=10 * np.eye(2), R=np.eye(1), x_min=[-2.0, -1.5], x_max=[2.0, 1.5],
                    u_min=[-3.0], u_max=[3.0])
    design = ControllerDesign((ax,), mpc, gamma=np.array([0.002, 0.05]))
    plant = PaperPlant(ax.model.A, ax.model.b_m, [0.03, -0.4], 1.0, dt=0.02)
    res = {}
    for kind in ("rampc", "l1_only"):
        c = design.build(kind)
        res[kind] = simulate(c, plant, lambda t: np.array([np.sin(0.5 * t)]), duration_s=8.0,
                             x0=np.zeros(2)).metrics()
    assert res["rampc"]["fallbacks"] == 0
    assert res["rampc"]["constraint_violations"] == 0
    assert np.isfinite(res["l1_only"]["mean_position_error_m"])


def test_characterize_the_papers_plant_with_known_uncertainty() -> None:
    """On (1) with known θ, ξ: the residual γ = b_m·(uncompensated uncertainty) lies along b_m, the step
    residual obeys |γ| ≤ (1 + ‖A_m‖∞) max|x − x_id| (γ(k) = e(k+1) − A_m e(k)), and the step deviation stays
    below the bound (16)."""
    ax = _paper_axis()
    theta, xi = np.array([0.03, -0.4]), 1.5

    def factory(seed: int) -> PaperPlant:
        return PaperPlant(ax.model.A, ax.model.b_m, theta, xi, dt=0.02)

    plan = CharacterizationPlan(
        home=(0.0,), steps=(StepTest(0, 0.5, 3.0), StepTest(0, -0.5, 3.0)),
        excitations=(SumOfSines(6.0, ((0, 0.3, 0.2, 0.0), (0, 0.2, 0.45, 1.0))),), margin=1.0)
    ch = characterize(factory, (ax,), plan, {"theta": theta.tolist(), "xi": xi})
    b = np.abs(ax.model.b_m)
    obs = np.asarray(ch.residual["x"].observed_max)
    np.testing.assert_allclose(obs / b, obs[0] / b[0], rtol=1e-6)  # along b_m
    A_m = ax.controller().ideal_model[0]
    step_dev = np.asarray(ch.step_deviation["x"].observed_max)
    step_res = np.asarray(ch.step_residual["x"].observed_max)
    assert np.max(step_res) <= (1 + np.linalg.norm(A_m, np.inf)) * np.max(step_dev) + 1e-12
    assert np.max(step_dev) <= ch.theory_ideal_deviation["x"]
    assert ch.coverage is not None and ch.coverage["x"]["samples"] == 300
    assert ch.conditions == {"theta": [0.03, -0.4], "xi": 1.5}
    assert ch.gamma_vector().shape == (2,)


# ----------------------------------------------------------------------------- rotorpy
from rampc.plants.rotorpy import rotorpy_available  # noqa: E402

needs_rotorpy = pytest.mark.skipif(not rotorpy_available(), reason="the rotorpy extra (pip install 'rampc[rotorpy]')")


def _rotorpy_cfg() -> ScenarioConfig:
    cfg = ScenarioConfig(plant_model="rotorpy")
    return cfg.replace(
        tracking=dataclasses.replace(cfg.tracking, duration_s=5.0),
        gamma=dataclasses.replace(cfg.gamma, step_amplitudes_m=(0.5,), step_duration_s=2.0,
                                  excitation_duration_s=10.0),
    )


@pytest.fixture(scope="module")
def rotorpy_gamma():
    from rampc.experiments.characterize import characterize as characterize_cfg

    return characterize_cfg(_rotorpy_cfg(), excitation_runs=1)


@needs_rotorpy
def test_rotorpy_characterisation_gives_gamma_with_coverage(rotorpy_gamma) -> None:
    ch = rotorpy_gamma
    for a in ("x", "y", "z"):
        g = ch.gamma(a)
        assert g.shape == (2,) and np.all(g > 0) and np.all(np.isfinite(g))
        assert "statement" in ch.coverage[a] and ch.coverage[a]["samples"] == 500
    assert ch.conditions["plant"] == "rotorpy" and ch.conditions["vehicle"] == "hummingbird"


@needs_rotorpy
def test_rampc_flies_rotorpy_with_mass_error_and_wind(rotorpy_gamma) -> None:
    """5 s of the circle on rotorpy's hummingbird, +30 % mass, 3 m/s wind: no MPC failure, and a smaller e than
    the ℓ1 controller alone."""
    from rampc.experiments.runner import run_tracking

    cfg = _rotorpy_cfg()
    W = rotorpy_gamma.W()
    m = {c: run_tracking(cfg, W, "circle", c, "disturbed").metrics() for c in ("rampc", "l1_only")}
    assert m["rampc"]["fallbacks"] == 0
    assert m["rampc"]["mean_position_error_m"] < m["l1_only"]["mean_position_error_m"]


@needs_rotorpy
def test_rotorpy_plant_uses_the_nominal_mass() -> None:
    """Hover command at +30 % mass: the autopilot asks for the nominal weight, so the heavier vehicle sinks
    (what the ℓ1 layer must compensate); at the nominal mass it holds."""
    from rampc.plants.rotorpy import RotorpyParams, RotorpyQuadrotor

    sink = {}
    for scale in (1.0, 1.3):
        p = RotorpyQuadrotor(RotorpyParams(mass_scale=scale, position_noise_std_m=0.0), 0.02)
        p.reset([0.0, 0.0, 1.0])
        for _ in range(25):
            p.step([0.0, 0.0, 0.0])
        sink[scale] = 1.0 - p.true_state[4]
    assert abs(sink[1.0]) < 0.01
    assert sink[1.3] > 0.05
    with pytest.raises(ConfigurationError, match="vehicle"):
        RotorpyParams(vehicle="tello")  # type: ignore[arg-type]
    cfg = ScenarioConfig(plant_model="rotorpy")
    assert make_plant(cfg).dt == cfg.dt
    assert x_bounds(cfg)[0].shape == (6,)


@needs_rotorpy
@pytest.mark.slow
def test_full_reproduce_on_rotorpy(tmp_path) -> None:
    """`rampc reproduce --plant rotorpy`: the six trajectories and the obstacle task on rotorpy with Γ
    characterised on rotorpy (≈ 22 min on 2 cores: 370 runs, both variants; the README states its numbers)."""
    from rampc.experiments.reproduce import reproduce
    from rampc.experiments.schema import validate_summary

    s, ch, _ = reproduce(ScenarioConfig(plant_model="rotorpy"), tmp_path, workers=2, progress=False,
                         log=lambda t: None)
    validate_summary(s)
    assert s["plant"]["plant"] == "rotorpy" and ch.conditions["plant"] == "rotorpy"
    assert len(s["tracking"]) == 6
    for traj, row in s["tracking"].items():
        assert row["rampc"]["fallbacks"] == 0, traj
    assert s["obstacle"]["rampc"]["seeds"] == 20


def test_obstacles_are_the_controllers_constraints() -> None:
    """Two cylinders: per stage the nearest one's tangent half-plane; a generator is called with the window and
    the previous verified plan; the half-planes reach the MPC (its plan keeps out of the cylinder)."""
    from rampc.closed_loop.obstacles import cylinder_generator

    near, far = Cylinder((1.0, 0.0), 0.2, 0.1), Cylinder((-5.0, 0.0), 0.2, 0.1)
    gen = cylinder_generator((near, far), 6, 0, 2)
    window = np.zeros((21, 6))
    window[:, 0] = np.linspace(0.0, 0.6, 21)
    a, b = gen(window, None)
    one_a, one_b = near.halfplanes(window[:, [0, 2]])
    np.testing.assert_array_equal(a, one_a)
    np.testing.assert_array_equal(b, one_b)
    seen = []

    def spy(w, plan):
        seen.append(plan is None)
        return near.halfplanes(w[:, [0, 2]])

    c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
    c.add_halfplane_generator(spy)
    with pytest.raises(ConfigurationError, match="one half-plane per stage"):
        c.add_obstacle(far)  # a cylinder and a generator would be two rows per stage
    assert c.obstacles == ()  # the refused cylinder was not taken
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c.reset(x)
    goal = lambda t: np.array([0.95, 0.0, 1.0])  # noqa: E731 — the goal is inside the obstacle (off its axis)
    for k in range(3):
        cmd = c.step(k * 0.02, x, goal)
    assert seen == [True, False, False]  # the previous verified plan from the second step on
    d = np.linalg.norm(cmd.mpc.x_plan[:, [0, 2]] - np.array(near.center_m), axis=1)
    assert np.all(d >= near.keep_out_m - 1e-6)
    c.clear_obstacles()
    assert c.obstacles == () and c.halfplanes(cmd.window) is None


def test_a_reference_or_vehicle_on_an_obstacles_axis_keeps_the_constraint() -> None:
    """A point on a cylinder's axis has no tangent direction. Its half-plane takes the direction toward the
    vehicle, so a goal at the centre gives plans that stop outside the cylinder; a vehicle on the axis gets a
    constraint it cannot meet (a recorded fallback). Before: a zero row, the constraint dropped: the plan flew
    into the cylinder and a vehicle at its centre was told OPTIMAL."""
    cyl = Cylinder((1.0, 0.0), 0.2, 0.1)
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
    c.add_obstacle(cyl)
    goal = lambda t: np.array([1.0, 0.0, 1.0])  # noqa: E731 — on the axis
    c.reset(x, goal)
    for k in range(5):
        cmd = c.step(k * 0.02, x, goal)
        assert cmd.mpc.ok and cmd.mpc.fallback is None
        d = np.linalg.norm(cmd.mpc.x_plan[:, [0, 2]] - np.array(cyl.center_m), axis=1)
        assert d.min() >= cyl.keep_out_m - 1e-6, k
    inside = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c.reset(inside, goal)
    cmd = c.step(0.0, inside, goal)
    assert not cmd.mpc.ok and cmd.mpc.fallback is not None


@pytest.mark.parametrize("bad", ["complex", "complex list", "text", "ragged"])
def test_a_controller_with_an_obstacle_refuses_a_state_that_is_not_real_numbers_without_a_warning(bad) -> None:
    """The cylinders' half-planes read the state's position before the MPC checks the state: a complex or text
    state must reach the MPC's typed error, not a ComplexWarning or a wrong message from the half-planes."""
    import warnings

    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    state = {"complex": x + 1j, "complex list": list(x + 1j), "text": x.astype(str), "ragged": [[0.0, 1.0], [2.0]]}
    c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
    c.add_obstacle(Cylinder((0.5, 0.5), 0.1))
    c.reset(x)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(ConfigurationError, match="state"):
            c.step(0.0, state[bad], lambda t: np.array([0.0, 0.0, 1.0]))
    # (only the warnings of the conversion: a first compile in this process may warn on its own)
    assert not [w for w in seen if issubclass(w.category, np.exceptions.ComplexWarning)], [str(w) for w in seen]
    assert c.last is None


def test_an_obstacle_beyond_the_numeric_domain_is_refused_when_added() -> None:
    c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
    c.add_obstacle(Cylinder((0.0, 1.0), 0.3))
    for far in (Cylinder((1e13, 0.0), 0.3), Cylinder((0.0, 0.0), 2e12), Cylinder((8e11, 8e11), 0.3)):
        with pytest.raises(ConfigurationError, match="numeric domain"):
            c.add_obstacle(far)
    assert c.obstacles == (Cylinder((0.0, 1.0), 0.3),)


def test_a_plan_that_is_not_finite_is_not_used_for_the_half_planes() -> None:
    """After a step without a finite plan (a fallback's NaN plan), the cylinders' half-planes are the window's
    tangents, and a user's generator is called with plan None (the generator's contract)."""
    from rampc.closed_loop.obstacles import cylinder_generator

    near = Cylinder((1.0, 0.0), 0.2, 0.1)
    seen: list[bool] = []

    def spy(w, plan):
        seen.append(plan is None)
        return near.halfplanes(w[:, [0, 2]])

    goal = lambda t: np.array([0.4, 0.3, 1.0])  # noqa: E731
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    for add in ("add_obstacle", "add_halfplane_generator"):
        c = QuadrotorDesign().with_gamma(GAMMA).build("rampc")
        getattr(c, add)(near if add == "add_obstacle" else spy)
        c.reset(x)
        for k in range(2):
            cmd = c.step(k * 0.02, x, goal)
        assert cmd.mpc.ok
        finite = c.halfplanes(cmd.window)
        nan_plan = dataclasses.replace(cmd.mpc, x_plan=np.full_like(cmd.mpc.x_plan, np.nan))
        object.__setattr__(cmd, "mpc", nan_plan)  # as after a fallback without a plan
        a, b = c.halfplanes(cmd.window)
        want = cylinder_generator((near,), 6, 0, 2)(cmd.window, None)
        np.testing.assert_array_equal(a, want[0])
        np.testing.assert_array_equal(b, want[1])
        if add == "add_obstacle":  # (the finite plan's tangents differ from the window's)
            assert not np.array_equal(finite[0], want[0])
    assert seen == [True, False, False, True]


def test_plants_refuse_a_bad_start_and_accept_a_moving_one() -> None:
    from rampc.plants.base import quadrotor_start

    p = Quadrotor(QuadrotorParams(position_noise_std_m=0.0), 0.02)
    with pytest.raises(ConfigurationError, match=r"Quadrotor\.reset: state must be a position \(3\)"):
        p.reset(np.zeros(4))
    with pytest.raises(NonFiniteInputError, match=r"Quadrotor\.reset state"):
        p.reset([0.0, np.nan, 1.0])
    m = p.reset([0.1, 1.0, 0.2, 0.0, 1.0, -0.5])  # moving start: the measurement carries the velocity
    np.testing.assert_array_equal(m, [0.1, 1.0, 0.2, 0.0, 1.0, -0.5])
    np.testing.assert_array_equal(quadrotor_start([1.0, 2.0, 3.0], "x"), [1.0, 0.0, 2.0, 0.0, 3.0, 0.0])


def test_a_refused_sample_changes_no_axis_on_the_axis_by_axis_route() -> None:
    """Axes that are not the paper's (a second-order C(z)) step one by one, not in the batched call: a sample the
    second axis refuses (NaN) must leave the first axis unchanged too, and the controller then steps bit for bit
    as a copy that never saw the sample."""
    import copy

    dt = 0.02
    m = double_integrator(dt)
    km = place_poles(m.A, m.b_m, np.exp(np.array([-3 + 2j, -3 - 2j]) * dt))
    ax = AxisDesign(m, km, LowPassFilter(20.0, dt, 2), ParameterBox([-0.05, -0.6], [0.05, 0.1], -2.5, 2.5), 1.0)
    ay = dataclasses.replace(ax, model=dataclasses.replace(m, name="y"))
    c = ControllerDesign((ax, ay)).build("l1_only")
    assert not c._l1_batch  # the axis-by-axis route
    c.reset(np.zeros(4))

    def ref(t: float) -> np.ndarray:
        return np.array([0.5, -0.5])

    for k in range(5):
        c.step(k * dt, np.array([0.1, 0.0, -0.1, 0.0]) * k, ref)
    twin = copy.deepcopy(c)
    with pytest.raises(NonFiniteInputError, match="axis 'y'"):
        c.step(5 * dt, np.array([0.1, 0.0, np.nan, 0.0]), ref)
    assert all(np.array_equal(a._s, b._s) for a, b in zip(c._l1_list, twin._l1_list, strict=True))
    for k in range(5, 15):
        x = np.array([0.1, 0.02, -0.1, -0.02]) * k
        assert np.array_equal(c.step(k * dt, x, ref).u, twin.step(k * dt, x, ref).u)


_AXIS = dict(pole_frequency_rad_s=3, pole_damping=0.85, filter_bandwidth_rad_s=20, theta_min=[-0.1, -0.5],
             theta_max=[0.1, 0.5], xi_min=-1, xi_max=1)
_MPC = (10, np.eye(2), np.eye(1), [-2, -1], [2, 1], [-3], [3])


@pytest.mark.parametrize("build", [
    lambda: AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], "0.02", **_AXIS),
    lambda: AxisDesign.from_continuous("x", [[0, 1j], [0, 0]], [[0], [1]], 0.02, **_AXIS),
    lambda: AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], 0.02, **(_AXIS | {"pole_damping": None})),
    lambda: AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], 0.02, **(_AXIS | {"pole_damping": 1e300})),
    lambda: AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], 0.02, **(_AXIS | {"xi_max": "1"})),
    lambda: MPCDesign("10", *_MPC[1:]),
    lambda: MPCDesign(*_MPC, mrpi_epsilon=None),
    lambda: MPCDesign(*_MPC, mrpi_max_generators=-1.0),
    lambda: MPCDesign(*_MPC, on_failure=np.zeros(3)),
    lambda: MPCDesign(*_MPC, constraint_names=1.0),
    lambda: MPCDesign(*_MPC, commands=0.0),
    lambda: MPCDesign(*_MPC[:5], np.inf, [3]),
    lambda: MPCDesign(*_MPC, terminal_lambda="abc"),
    lambda: ControllerDesign(1.0, MPCDesign(*_MPC), np.array([0.002, 0.02])),
    lambda: ControllerDesign(("x",), MPCDesign(*_MPC), np.array([0.002, 0.02])),
    lambda: ControllerDesign((_axis(),), MPCDesign(*_MPC), "abc"),
    lambda: ControllerDesign((_axis(),), dataclasses.replace(MPCDesign(*_MPC), K="abc"),
                             np.array([0.002, 0.02])).build("rampc"),
])
def test_the_generic_design_refuses_bad_values_with_a_configuration_error(build) -> None:
    """Found by a fuzz of AxisDesign, MPCDesign and ControllerDesign (before: TypeError, ValueError, IndexError,
    AttributeError and OverflowError from inside numpy and the builders; the fields now checked by their type
    hints as a config file is, rampc.config.check_field_types)."""
    with pytest.raises(ConfigurationError):
        build()


def _axis() -> AxisDesign:
    return AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], 0.02, **_AXIS)


@pytest.mark.parametrize("call", [
    lambda p: p.step(np.array([0.1, 0.0, 1.0]) + 1j), lambda p: p.step(np.array([True, False, True])),
    lambda p: p.step(np.array(["0.1", "0", "1"])), lambda p: p.step({}), lambda p: p.step("abc"),
    lambda p: p.reset({}), lambda p: p.reset(np.array([1.2, 0.0, 1.0]) + 1j),
    lambda p: p.reset(np.array([1.2, 0.0, 1.0]), "seed"), lambda p: p.reset(np.array([1.2, 0.0, 1.0]), 3),
    lambda p: p.step(None),
    lambda p: PaperPlant(_axis().model.A, _axis().model.b_m, [0.03, -0.4], 1.0, dt=0.02).step(0.1 + 1j),
    lambda p: PaperPlant(_axis().model.A, _axis().model.b_m, [0.03, -0.4], 1.0, dt=0.02).step("0.1"),
    lambda p: Reference(make_trajectory("circle", duration_s=5.0)).window("0", 20, 0.02, (2, 2, 1)),
    lambda p: Reference(make_trajectory("circle", duration_s=5.0)).window(None, 20, 0.02, (2, 2, 1)),
    lambda p: Reference(make_trajectory("circle", duration_s=5.0)).window(1j, 20, 0.02, (2, 2, 1)),
    lambda p: Reference(make_trajectory("circle", duration_s=5.0)).window(0.0, "20", 0.02, (2, 2, 1)),
    lambda p: Reference(lambda t: np.array([1j, 0.0, 1.0])).window(0.0, 20, 0.02, (2, 2, 1)),
    lambda p: Reference(lambda t: "abc").window(0.0, 20, 0.02, (2, 2, 1)),
    lambda p: make_trajectory("circle", duration_s="10"), lambda p: make_trajectory("circle", duration_s=-1.0),
    lambda p: make_trajectory("circle", speed_scale=np.nan),
])
def test_plants_and_references_refuse_what_is_not_real_numbers(call) -> None:
    """Found by a fuzz of the simulators and references: a complex, boolean or text command was flown (the
    imaginary part dropped, digits read as numbers), a dict or text raised float()'s errors, a string seed the
    plant's AttributeError, a text or None time numpy's UFuncTypeError, a text duration was kept as a string."""
    plant = make_plant(ScenarioConfig())
    plant.reset(np.array([1.2, 0.0, 1.0]), np.random.default_rng(0))
    with pytest.raises((ConfigurationError, NonFiniteInputError)):
        call(plant)


@pytest.mark.parametrize("call", [
    lambda c, p, r: simulate(c, p, r, duration_s=1e300),  # (before: ran until the Recorder's lists filled memory)
    lambda c, p, r: simulate(c, p, r, duration_s="1"), lambda c, p, r: simulate(c, p, r, duration_s=-1.0),
    lambda c, p, r: simulate(c, p, r, duration_s=0.2, x0="abc"),
    lambda c, p, r: simulate(c, p, r, duration_s=0.2, obstacle={}),
    lambda c, p, r: simulate(c, p, r, duration_s=0.2, X_bounds=1.0),
    lambda c, p, r: simulate(c, p, r, duration_s=0.2, X_bounds=(np.zeros(2), np.ones(2))),
    lambda c, p, r: simulate(c, p, r, duration_s=0.2, keep_plans_at_s={}),
    lambda c, p, r: simulate(1.0, p, r, duration_s=0.2), lambda c, p, r: simulate(c, [1.0], r, duration_s=0.2),
    lambda c, p, r: c.add_obstacle(Cylinder((0.0, 0.0), 0.5, 0.1), vehicle_radius=1j),
    lambda c, p, r: GammaMonitor(np.eye(2), np.ones((2, 1)), [1j, 1.0]),
    lambda c, p, r: GammaMonitor(np.eye(2), np.ones((2, 1)), [1e-320, 1.0]),  # (1/Γ = inf)
    lambda c, p, r: StepTest(0, 0.1, "1.0"), lambda c, p, r: StepTest(None, 0.1, 1.0),
    lambda c, p, r: StepTest(0, 0.1, 1.0, at_s=2.0), lambda c, p, r: StepTest(0, 0.1, 1e300),
    lambda c, p, r: SumOfSines(1e300, ((0, 0.1, 1.0, 0.0),)), lambda c, p, r: SumOfSines(2.0, ((0, 0.1, -1.0, 0.0),)),
    lambda c, p, r: SumOfSines(2.0, "terms"), lambda c, p, r: SumOfSines(2.0, ((0, 0.1, 1.0, 0.0),), ramp_s=None),
])
def test_simulate_and_characterization_inputs_are_refused_with_a_configuration_error(call) -> None:
    """Found by a fuzz of simulate(), the Γ monitor and the characterisation plan's tests: durations beyond the
    limit ran unbounded; other types raised AttributeError, KeyError, IndexError or float()'s errors, or (StepTest,
    SumOfSines: no checks) were kept and failed later inside a run."""
    cfg = ScenarioConfig()
    from rampc.experiments.scenario import make_controller
    from rampc.sets import Zonotope

    ctrl = make_controller("rampc", cfg, Zonotope.box([0.003, 0.04] * 3))
    with pytest.raises(ConfigurationError):
        call(ctrl, make_plant(cfg), make_trajectory("circle", duration_s=2.0))


def _units_design(s: float, kind: str):
    """One double-integrator axis with every quantity of length in units of ``1/s`` metres (X, U, Ξ, Γ, ε)."""
    axis = AxisDesign.from_continuous("x", [[0, 1], [0, 0]], [[0], [1]], 0.02, pole_frequency_rad_s=3,
                                      pole_damping=0.85, filter_bandwidth_rad_s=20, theta_min=[-0.1, -0.5],
                                      theta_max=[0.1, 0.5], xi_min=-s, xi_max=s)
    m = MPCDesign(20, np.eye(2), np.eye(1), [-2 * s, -2 * s], [2 * s, 2 * s], [-3 * s], [3 * s],
                  mrpi_epsilon=2e-3 * s)
    return ControllerDesign((axis,), m, np.array([0.002, 0.05]) * s).build(kind)


def _fly_in_units(s: float, kind: str, steps: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """The commands (in metres) and the last estimates ρ̂ (ξ̂ in metres) of a plant with θ = (0.05, −0.2),
    ξ = 0.3 tracking sin t."""
    c = _units_design(s, kind)
    x, ref, us = np.array([0.5, 0.0]) * s, (lambda t: np.array([s * np.sin(t)])), []
    c.reset(x, ref)
    for k in range(steps):
        u = float(c.step(k * 0.02, x, ref).u[0])
        a = u + np.array([0.05, -0.2]) @ x + 0.3 * s
        x = np.array([x[0] + 0.02 * x[1] + 0.0002 * a, x[1] + 0.02 * a])
        us.append(u / s)
    rho = c.l1["x"].rho_hat / np.array([1.0, 1.0, s]) if kind != "mpc_no_l1" else np.zeros(3)
    return np.array(us), rho


def test_the_mpc_is_unit_invariant_and_the_adaptation_law_4_is_not() -> None:
    """The same design in metres, millimetres, kilometres or micrometres: the MPC (without the ℓ1 layer) gives
    the same commands to 1e-9: its sets and certificates scale with the design (only the derived tube margin κ
    grows in small units, 4.2e-4 in km against 1.7e-6, inactive here). The ℓ1 layer does
    not, and cannot while it is the paper's (4): its normaliser 1 + xᵀx and its direction x_ext = [x; 1] weigh
    the states against the constant 1, so in small units the uncertainty goes into ξ̂ and in large units into
    θ̂ (docs/troubleshooting.md, "Units and the adaptation law (4)")."""
    base, _ = _fly_in_units(1.0, "mpc_no_l1")
    for s in (1e-3, 1e3, 1e6):
        u, _ = _fly_in_units(s, "mpc_no_l1")
        assert np.max(np.abs(u - base)) <= 1e-9 * np.max(np.abs(base)), s
    u1, rho1 = _fly_in_units(1.0, "l1_only", 500)
    small, rho_small = _fly_in_units(1e-3, "l1_only", 500)
    large, rho_large = _fly_in_units(1e3, "l1_only", 500)
    assert np.max(np.abs(small - u1)) > 1e-4 * np.max(np.abs(u1))  # the law's own units, not round-off
    assert np.max(np.abs(large - u1)) > 1e-2 * np.max(np.abs(u1))
    assert np.max(np.abs(rho1[:2])) > 0.05 and abs(rho1[2]) > 0.1  # metres: both θ̂ and ξ̂ take a share
    assert np.max(np.abs(rho_small[:2])) < 0.01 < abs(rho_small[2])  # small units: (almost) all of it in ξ̂
    assert abs(rho_large[2]) < 0.01 < np.max(np.abs(rho_large[:2]))  # large units: in θ̂


@pytest.mark.parametrize("scale", [1e-8, 1.0, 1e8])
def test_the_recorders_state_check_is_relative_to_the_box(scale: float) -> None:
    """The violation count's slack for rounding is 1e-9 of the box's own magnitude. An absolute 1e-9 missed a
    state 3 % beyond a box of ±2e-8 and counted the rounding of one of ±2e8 as a violation (both fail on
    c3a4663)."""
    c = _units_design(scale, "mpc_no_l1")
    lo, hi = np.array([-2.0, -2.0]) * scale, np.array([2.0, 2.0]) * scale
    rec = Recorder(c, X_bounds=(lo, hi))
    x = np.zeros(2)
    c.reset(x, lambda t: np.zeros(1))
    for nxt in (np.array([2.0, 0.0]), np.array([2.0 * (1 + 1e-12), 0.0]), np.array([2.06, 0.0]),
                np.array([-2.0 * (1 + 1e-12), 0.0]), np.array([0.0, -2.06])):
        rec.record(c.step(len(rec) * 0.02, x, lambda t: np.zeros(1)), x)
        rec.record_plant(nxt * scale)
    assert rec.result().state_violation.tolist() == [False, False, True, False, True]

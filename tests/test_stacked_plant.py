"""Plants of single axes stacked into one (`StackedPlant`), and the box Θ × Ξ of the paper's plant (1): what a
stacked step computes, that a multi-axis design flies and is characterised on it, and that every refusal changes
nothing (or says that the parts are out of step until the next reset)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import two_axes
from rampc.adaptive import ParameterBox
from rampc.bounds.characterize import CharacterizationPlan, StepTest, SumOfSines, characterize
from rampc.closed_loop import simulate
from rampc.design import ControllerDesign, MPCDesign
from rampc.errors import ConfigurationError, NonFiniteInputError
from rampc.plants import PaperPlant, Plant, StackedPlant

DT = 0.02
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([DT**2 / 2, DT])
BOX = ParameterBox([-0.05, -0.6], [0.05, 0.1], -2.5, 2.5)


def _parts(xi: tuple[float, float] = (0.8, -1.2)) -> list[PaperPlant]:
    return [PaperPlant(A, B, [0.02, -0.3], xi[0], dt=DT, box=BOX),
            PaperPlant(A, B, [-0.03, 0.05], xi[1], dt=DT, box=BOX)]


def test_a_stacked_step_is_its_parts_steps_concatenated() -> None:
    rng = np.random.default_rng(3)
    plant = StackedPlant(_parts())
    ref = _parts()
    assert isinstance(plant, Plant) and plant.n == 4 and plant.m == 2 and plant.dt == DT
    x0 = rng.normal(size=4)
    np.testing.assert_array_equal(plant.reset(x0), np.concatenate([ref[0].reset(x0[:2]), ref[1].reset(x0[2:])]))
    for _ in range(50):
        u = rng.normal(size=2)
        got = plant.step(u)
        want = np.concatenate([ref[0].step(u[0]), ref[1].step(u[1])])
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(plant.true_state, want)


def _two_axis_design() -> ControllerDesign:
    axes = two_axes(DT)
    mpc = MPCDesign(horizon=15, Q=10 * np.eye(4), R=np.eye(2), x_min=[-2.0, -1.5, -2.0, -1.5],
                    x_max=[2.0, 1.5, 2.0, 1.5], u_min=[-3.0, -3.0], u_max=[3.0, 3.0])
    return ControllerDesign(axes, mpc, gamma=np.array([0.002, 0.05, 0.002, 0.05]))


def test_a_two_axis_design_flies_and_is_characterised_on_a_stacked_plant() -> None:
    """The multi-axis any-plant route end to end with the library's own plants: simulate() flies RAMPC on two
    plants (1), and characterize() gives Γ of the same stack; the flight is the same as stepping the parts by
    hand with the controller's commands."""
    design = _two_axis_design()
    axes = design.axes

    def plant(seed: int = 0) -> StackedPlant:
        return StackedPlant([PaperPlant(ax.model.A, ax.model.b_m, [0.02, -0.3], 0.8, dt=DT, box=ax.box)
                             for ax in axes])

    ctrl = design.build("rampc")
    res = simulate(ctrl, plant(), lambda t: np.array([np.sin(0.5 * t), 0.5 * np.cos(0.4 * t)]), duration_s=4.0,
                   x0=np.zeros(4))
    m = res.metrics()
    assert m["fallbacks"] == 0 and m["constraint_violations"] == 0
    assert res.u.shape == (200, 2) and np.isfinite(res.u).all()
    # the same commands applied to the parts one by one give the recorded states
    parts = [PaperPlant(ax.model.A, ax.model.b_m, [0.02, -0.3], 0.8, dt=DT) for ax in axes]
    x = np.concatenate([p.reset(np.zeros(2)) for p in parts])
    for k in range(200):
        np.testing.assert_array_equal(res.x_true[k], x)
        x = np.concatenate([p.step(res.u[k, i]) for i, p in enumerate(parts)])

    plan = CharacterizationPlan(home=(0.0, 0.0), steps=(StepTest(0, 1.0, 1.0, at_s=0.25),
                                                        StepTest(1, -1.0, 1.0, at_s=0.25)),
                                excitations=(SumOfSines(1.0, ((0, 0.3, 0.5, 0.0), (1, 0.3, 0.7, 0.0))),), margin=1.0)
    ch = characterize(plant, axes, plan)
    g = ch.gamma_vector()
    assert g.shape == (4,) and np.isfinite(g).all() and (g > 0).all()


class _Recording:
    """A plant without n or true_state that keeps what it was given."""

    def __init__(self, n: int, dt: float = DT) -> None:
        self.dt = dt
        self.x = np.zeros(n)
        self.rngs: list[object] = []
        self.commands: list[np.ndarray] = []

    def reset(self, state, rng=None):
        self.rngs.append(rng)
        self.x = np.array(state, dtype=float)
        return self.x.copy()

    def step(self, command):
        self.commands.append(np.array(command, dtype=float))
        self.x = self.x + np.sum(command)
        return self.x.copy()


def test_sizes_rng_and_true_state_of_parts_without_n() -> None:
    a, b = _Recording(3), _Recording(1)
    with pytest.raises(ConfigurationError, match=r"part 0 \(_Recording\) has no n; pass states"):
        StackedPlant([a, b])
    plant = StackedPlant([a, b], states=np.array([3, 1]), inputs=(2, 1))
    assert plant.n == 4 and plant.m == 3
    assert not hasattr(plant, "true_state")  # a part has none: simulate() records the measurements
    g = np.random.default_rng(0)
    plant.reset([1.0, 2.0, 3.0, 4.0], g)
    assert a.rngs == [g] and b.rngs == [g]
    plant.reset(np.zeros(4))
    assert a.rngs[-1] is None and b.rngs[-1] is None
    np.testing.assert_array_equal(plant.step([1.0, 2.0, 5.0]), [3.0, 3.0, 3.0, 5.0])
    np.testing.assert_array_equal(a.commands[-1], [1.0, 2.0])
    np.testing.assert_array_equal(b.commands[-1], [5.0])


@pytest.mark.parametrize(("args", "kw", "match"), [
    (([],), {}, "at least one plant"),
    (("ab",), {}, "must be a list of plants"),
    (([object()],), {}, r"part 0 \(object\) is not a plant"),
    (([PaperPlant(A, B, [0, 0], 0.0, dt=DT), PaperPlant(A, B, [0, 0], 0.0, dt=0.01)],), {},
     r"part 1 steps every 0\.01 s but part 0 every 0\.02 s"),
    (([PaperPlant(A, B, [0, 0], 0.0, dt=DT)],), {"states": [2, 2]}, "states has 2 entries for 1 plants"),
    (([PaperPlant(A, B, [0, 0], 0.0, dt=DT)],), {"inputs": [0]}, r"inputs\[0\]"),
    (([PaperPlant(A, B, [0, 0], 0.0, dt=DT)],), {"states": [1.5]}, r"states\[0\]"),
    (([PaperPlant(A, B, [0, 0], 0.0, dt=DT)],), {"states": 2}, "states must be a list"),
])
def test_a_bad_stack_is_refused_naming_the_part(args, kw, match) -> None:
    with pytest.raises(ConfigurationError, match=match):
        StackedPlant(*args, **kw)


@pytest.mark.parametrize(("command", "error", "match"), [
    ([1.0], ConfigurationError, "command must have 2 entries"),
    ([1.0, np.nan], NonFiniteInputError, "not finite"),
    ([1.0, np.inf], NonFiniteInputError, "not finite"),
    ([1.0, 1j], ConfigurationError, "complex"),
    ("ab", ConfigurationError, "command"),
])
def test_a_refused_command_steps_no_part(command, error, match) -> None:
    plant, fresh = StackedPlant(_parts()), StackedPlant(_parts())
    x0 = np.array([0.1, -0.2, 0.3, 0.0])
    plant.reset(x0)
    fresh.reset(x0)
    plant.step([0.5, -0.5])
    fresh.step([0.5, -0.5])
    with pytest.raises(error, match=match):
        plant.step(command)
    for _ in range(5):  # as if the refused command had never been given
        np.testing.assert_array_equal(plant.step([0.2, 0.1]), fresh.step([0.2, 0.1]))


def test_a_bad_start_is_refused() -> None:
    plant = StackedPlant(_parts())
    with pytest.raises(ConfigurationError, match=r"state must have 4 entries \(\[2, 2\] by part\); got 3"):
        plant.reset(np.zeros(3))
    with pytest.raises(NonFiniteInputError):
        plant.reset([0.0, np.nan, 0.0, 0.0])


def test_a_part_that_refuses_after_others_stepped_stops_the_stack_until_reset() -> None:
    """Part 1's ξ(k) leaves its box at k = 3 after part 0 has stepped: the error is raised, every later step is
    refused (the parts are out of step), and a reset gives the same run as a fresh stack."""
    def parts() -> list[PaperPlant]:
        return [PaperPlant(A, B, [0.0, 0.0], 0.5, dt=DT, box=BOX),
                PaperPlant(A, B, [0.0, 0.0], lambda k: 1.0 * k, dt=DT, box=BOX)]

    plant = StackedPlant(parts())
    plant.reset(np.zeros(4))
    for _ in range(3):
        plant.step([0.1, 0.1])
    with pytest.raises(ConfigurationError, match=r"ξ\(k=3\) = 3\.0 is outside the box"):
        plant.step([0.1, 0.1])
    with pytest.raises(ConfigurationError, match=r"out of step \(part 1 refused its command after parts 0–0"):
        plant.step([0.1, 0.1])
    fresh = StackedPlant(parts())
    np.testing.assert_array_equal(plant.reset(np.ones(4)), fresh.reset(np.ones(4)))
    for _ in range(3):
        np.testing.assert_array_equal(plant.step([0.1, -0.1]), fresh.step([0.1, -0.1]))


def test_the_papers_plant_refuses_theta_or_xi_outside_its_box_and_changes_nothing() -> None:
    with pytest.raises(ConfigurationError, match=r"θ = \[0\.2, 0\.0\], ξ = 0\.5 is outside the box"):
        PaperPlant(A, B, [0.2, 0.0], 0.5, dt=DT, box=BOX)
    with pytest.raises(ConfigurationError, match=r"ξ = -3\.0 is outside"):
        PaperPlant(A, B, [0.0, 0.0], -3.0, dt=DT, box=BOX)
    with pytest.raises(ConfigurationError, match="box has 3 θ entries for a plant of 2 states"):
        PaperPlant(A, B, [0.0, 0.0], 0.0, dt=DT, box=ParameterBox([-1, -1, -1], [1, 1, 1], -1, 1))
    with pytest.raises(ConfigurationError, match=r"box must be a rampc\.adaptive\.ParameterBox"):
        PaperPlant(A, B, [0.0, 0.0], 0.0, dt=DT, box=(-1, 1))  # type: ignore[arg-type]
    # a time-varying θ leaves the box at k = 4: refused there, with the state and the step count unchanged
    p = PaperPlant(A, B, lambda k: [0.0, 0.1 - 0.2 * k], 0.0, dt=DT, box=BOX)
    q = PaperPlant(A, B, lambda k: [0.0, 0.1 - 0.2 * k], 0.0, dt=DT)
    p.reset([0.1, 0.2])
    q.reset([0.1, 0.2])
    for _ in range(4):
        np.testing.assert_array_equal(p.step(0.3), q.step(0.3))  # inside the box: the same run as without it
    before = p.state
    with pytest.raises(ConfigurationError, match=r"θ\(k=4\) = \[0\.0, -0\.7000000000000001\]"):
        p.step(0.3)
    np.testing.assert_array_equal(p.state, before)
    with pytest.raises(ConfigurationError, match=r"k=4"):  # still at k = 4
        p.step(0.3)


def test_gamma_from_flights_is_the_residual_box_of_17_over_the_flights() -> None:
    """flight_residual_box: the one-step residual ``x(k+1) − A_m x(k) − b_m k_g r(k)`` of each axis over the
    flights' measured states and applied references, written out here; and its refusals."""
    from rampc.bounds import flight_residual_box
    from rampc.bounds.empirical import residuals

    design = _two_axis_design()
    axes = design.axes

    def plant() -> StackedPlant:
        return StackedPlant([PaperPlant(ax.model.A, ax.model.b_m, [0.02, -0.3], 0.8, dt=DT, box=ax.box)
                             for ax in axes])

    runs = [simulate(design.build(kind), plant(), lambda t, a=a: np.array([a * np.sin(t), 0.3]), duration_s=2.0,
                     x0=np.zeros(4)) for kind, a in (("rampc", 1.0), ("ampc", 0.5), ("l1_only", 0.8))]
    box = flight_residual_box(runs, design, margin=1.5)
    want = np.zeros(4)
    for res in runs:
        for i, ax in enumerate(axes):
            A, B = ax.controller().ideal_model
            g = residuals(res.x_meas[:, 2 * i : 2 * i + 2], res.r[:-1, i : i + 1], A, B)
            want[2 * i : 2 * i + 2] = np.maximum(want[2 * i : 2 * i + 2], np.abs(g).max(axis=0))
    np.testing.assert_allclose(box.observed_max, want, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(box.half_widths, 1.5 * want, rtol=1e-12, atol=1e-15)
    assert box.samples == 3 * 99
    with pytest.raises(ConfigurationError, match="non-empty list"):
        flight_residual_box([], design)
    with pytest.raises(ConfigurationError, match="margin must be a finite number ≥ 1"):
        flight_residual_box(runs, design, margin=0.5)
    nol1 = simulate(design.build("mpc_no_l1"), plant(), lambda t: np.array([0.2, 0.3]), duration_s=1.0,
                    x0=np.zeros(4))
    with pytest.raises(ConfigurationError, match="'mpc_no_l1', which has no ℓ1 loop"):
        flight_residual_box([nol1], design)
    with pytest.raises(ConfigurationError, match=r"results\[0\] is not a SimulationResult"):
        flight_residual_box([object()], design)
    with pytest.raises(ConfigurationError, match=r"states \(100, 4\) and references \(100, 2\); the design needs "
                                                 r"\(T, 2\)"):
        flight_residual_box(runs[:1], axes[:1])

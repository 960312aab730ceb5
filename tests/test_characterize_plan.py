"""Γ's characterisation, what it runs and what it reports, against the definitions written out here: the paper's
step schedule (every axis, amplitude and sign), the step and the excitations' references, the runs' seeds, the
boxes' margin, which box Γ is, the reference bound of (16), the coverage statement; and the parameter box's
constants L_θ of (7) and ρ_max of (12)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from conftest import two_axes
from rampc.adaptive import ParameterBox
from rampc.bounds import l1_bounds
from rampc.bounds.characterize import CharacterizationPlan, StepTest, SumOfSines, characterize
from rampc.bounds.empirical import coverage_statement, deviation_box, ideal_response, required_samples
from rampc.plants import PaperPlant, StackedPlant

DT = 0.02
THETA, XI = (np.array([0.02, -0.3]), np.array([-0.03, 0.05])), (0.8, -1.2)


def _two_plants(axes, seed: int, log: list[int]) -> StackedPlant:
    """Two copies of plant (1), one per axis, stacked; the seed of each plant built is logged."""
    log.append(seed)
    return StackedPlant([PaperPlant(a.model.A, a.model.b_m, THETA[i], XI[i], dt=DT) for i, a in enumerate(axes)])


def test_the_standard_schedule_steps_every_axis_by_every_amplitude_both_ways() -> None:
    plan = CharacterizationPlan.standard((0.5, -1.0), DT, step_amplitudes=(0.25, 1.0), excitation_duration_s=1.0,
                                         coverage_epsilon=0.05, coverage_beta=1e-3)
    got = sorted((s.axis, s.amplitude) for s in plan.steps)
    assert got == sorted((i, sign * a) for i in (0, 1) for a in (0.25, 1.0) for sign in (1.0, -1.0))
    T = round(1.0 / DT)
    need = required_samples(2, 0.05, 1e-3)
    runs = len(plan.excitations)
    assert runs * T >= need > (runs - 1) * T  # the fewest runs that give the coverage target's samples
    assert runs >= 2  # (so that a rounding down would show)


def test_a_step_and_an_excitation_are_the_references_their_docstrings_write() -> None:
    home = np.array([0.5, -1.0])
    st = StepTest(1, 0.7, 2.0, at_s=0.37)
    refs = st.references(home, DT)
    k0 = int(0.37 / DT)
    assert refs.shape == (100, 2)
    assert np.array_equal(refs[:k0], np.tile(home, (k0, 1)))
    assert np.array_equal(refs[k0:, 0], np.full(100 - k0, 0.5)) and np.allclose(refs[k0:, 1], -0.3, atol=1e-15)
    terms = ((0, 0.4, 0.2, 0.3), (0, 0.1, 0.55, 1.0), (1, 0.25, 0.1, 2.0))
    ex = SumOfSines(3.0, terms, ramp_s=1.5)
    t = np.arange(150) * DT
    ramp = np.minimum(t / 1.5, 1.0)
    expected = np.tile(home, (150, 1))
    for axis, a, f, ph in terms:
        expected[:, axis] += ramp * a * np.sin(2 * np.pi * f * t + ph)
    assert np.allclose(ex.references(home, DT), expected, rtol=0, atol=1e-14)


def _plan(**kw) -> CharacterizationPlan:
    args = dict(home=(0.1, -0.2), steps=(StepTest(0, 0.2, 1.0), StepTest(1, -0.3, 1.0)),
                excitations=(SumOfSines(2.0, ((0, 0.6, 0.3, 0.0), (1, 0.2, 0.5, 1.0)), ramp_s=0.5),), margin=1.5,
                seed_offset=70)
    args.update(kw)
    return CharacterizationPlan(**args)


@pytest.mark.parametrize("method", ["residual", "step"])
def test_characterize_reports_what_its_plan_and_docstring_say(method: str) -> None:
    axes = two_axes(DT)
    log: list[int] = []
    plan = _plan(method=method)
    ch = characterize(lambda seed: _two_plants(axes, seed, log), axes, plan)
    assert log == [70, 71, 72]  # the j-th run on the plant of seed seed_offset + j
    for a in ("x", "y"):
        for box in (ch.step_deviation[a], ch.residual[a], ch.step_residual[a]):
            assert np.array_equal(box.half_widths, 1.5 * box.observed_max) and box.margin == 1.5
        assert ch.coverage[a]["components"] == 2 and ch.coverage[a]["samples"] == ch.residual[a].samples == 100
    chosen = ch.residual if method == "residual" else ch.step_deviation
    assert np.array_equal(ch.gamma_vector(), np.concatenate([chosen["x"].half_widths, chosen["y"].half_widths]))
    # (16) for the largest reference of every run (the excitation's 0.1 + 0.6 on x exceeds its step's 0.3), from home
    home = np.array(plan.home)
    refs = [s.references(home, DT) for s in plan.steps] + [e.references(home, DT) for e in plan.excitations]
    r_max = np.max(np.abs(np.vstack(refs)), axis=0)
    assert r_max[0] > 0.3
    for i, (a, ax) in enumerate(zip(("x", "y"), axes, strict=True)):
        bound = l1_bounds(ax.controller(), float(r_max[i]), x0=[home[i], 0.0]).ideal_deviation
        assert ch.theory_ideal_deviation[a] == pytest.approx(bound, rel=1e-12)
    # with reference bounds given: each axis's own
    ch2 = characterize(lambda seed: _two_plants(axes, seed, []), axes, plan, reference_bounds=(1.0, 2.5))
    for i, (a, ax) in enumerate(zip(("x", "y"), axes, strict=True)):
        bound = l1_bounds(ax.controller(), (1.0, 2.5)[i]).ideal_deviation
        assert ch2.theory_ideal_deviation[a] == pytest.approx(bound, rel=1e-12)


def test_the_step_deviation_runs_the_ideal_model_from_the_runs_own_start() -> None:
    A = np.array([[1.0, 0.02], [-0.1, 0.9]])
    B = np.array([[0.0], [0.1]])
    rng = np.random.default_rng(2)
    r = rng.uniform(-1.0, 1.0, (60, 1))
    x0 = np.array([1.5, -0.7])
    e = np.vstack([np.zeros((1, 2)), rng.uniform(-0.01, 0.01, (60, 2))])
    x = ideal_response(x0, r, A, B) + e
    box = deviation_box([x], [r], A, B, 1.0)
    assert np.allclose(box.observed_max, np.abs(e).max(axis=0), rtol=0, atol=1e-15)


@pytest.mark.parametrize(("samples", "components", "eps"), [(1000, 2, 0.005), (40, 3, 0.1), (7, 1, 0.3)])
def test_the_coverage_confidence_and_the_samples_it_needs_follow_c_1_minus_eps_to_the_n(samples, components,
                                                                                       eps) -> None:
    cov = coverage_statement(samples, components, eps)
    assert cov["confidence"] == pytest.approx(1.0 - min(1.0, components * (1.0 - eps) ** samples), rel=0, abs=1e-15)
    assert cov["violation_probability_bound"] == pytest.approx(min(1.0, components * eps))
    n = required_samples(components, eps, 1e-4)  # the fewest samples with c (1 − ε)^n ≤ β
    assert components * (1.0 - eps) ** n <= 1e-4 < components * (1.0 - eps) ** (n - 1)


def test_the_parameter_box_constants_are_their_maxima_over_the_corners() -> None:
    b = ParameterBox([-0.3, 0.05, -2.0], [0.1, 0.4, 0.5], -1.5, 0.25)
    corners = [np.array(c) for c in itertools.product(*zip(b.lower, b.upper, strict=True))]
    assert b.L_theta == pytest.approx(max(float(np.abs(c[:3]).sum()) for c in corners), rel=1e-15)  # (7)
    assert b.L_xi == pytest.approx(max(abs(float(c[3])) for c in corners), rel=1e-15)
    assert b.rho_max == pytest.approx(4 * max(float(c @ c) for c in corners), rel=1e-15)  # (12)
    assert math.isclose(b.L_theta, 0.3 + 0.4 + 2.0)

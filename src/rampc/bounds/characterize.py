"""Γ characterisation of any plant: the paper's step responses and the one-step residual excitation, run on
the ℓ1-controlled plant, per axis, compared with the bound (16).

* step deviation (the paper's method): ``max |x − x_id|`` over step responses of the reference;
* residual (the tube's W, by default): ``max |x(k+1) − A_m x(k) − b_m k_g r(k)|`` over smooth excitations.
  Steps are *not* used for it: at a reference jump the ideal model's velocity jumps by ``b_m k_g Δr``
  within one sample, so the step residual measures the step size rather than the model error (it is
  reported as ``step_residual`` to show this).

The schedule and the signals are data (:class:`StepTest`, :class:`SumOfSines`, :class:`CharacterizationPlan`);
the plant comes from a factory ``seed ↦ Plant`` that embodies the conditions (mass, wind, ...), which are
recorded as given. Every run starts at rest at ``plan.home`` with the ℓ1 filters at their hold equilibrium.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rampc._inputs import real_number
from rampc.bounds.empirical import GammaBox, coverage_statement, deviation_box, required_samples, residual_box
from rampc.bounds.theory import l1_bounds
from rampc.config import check_field_types
from rampc.design.checks import MAX_DURATION_S, _at_most, _positive
from rampc.design.generic import stacked_ideal_model
from rampc.errors import ConfigurationError, check_finite
from rampc.linear.lti import Array
from rampc.plants.base import Plant
from rampc.sets.zonotope import Zonotope


@dataclass(frozen=True)
class StepTest:
    """A step of ``amplitude`` on one axis at ``at_s``, the other axes held; it lasts ``duration_s``.

    Parameters
    ----------
    axis : int
        The axis index.
    amplitude : float
        The step [the axis output's unit].
    duration_s : float
        The run's duration [s].
    at_s : float, default 0.5
        When the step happens [s].
    """

    axis: int
    amplitude: float
    duration_s: float
    at_s: float = 0.5

    def __post_init__(self) -> None:
        check_field_types(self, "StepTest")
        if self.axis < 0:
            raise ConfigurationError(f"StepTest.axis must be an axis index ≥ 0; got {self.axis}")
        _positive("StepTest", duration_s=self.duration_s)
        _at_most("StepTest.duration_s", self.duration_s, MAX_DURATION_S, "simulated seconds of one test")
        if not (0 <= self.at_s < self.duration_s):
            raise ConfigurationError(f"StepTest.at_s must be in [0, duration_s = {self.duration_s}); got {self.at_s}")

    def references(self, home: Array, dt: float) -> Array:
        """The references ``(T, n_axes)`` of this test at the sample time ``dt`` (``home`` on the other axes)."""
        T = int(round(self.duration_s / dt))
        refs = np.tile(np.asarray(home, dtype=float), (T, 1))
        refs[int(self.at_s / dt) :, self.axis] += self.amplitude
        return refs


@dataclass(frozen=True)
class SumOfSines:
    """A smooth excitation ``home + ramp(t)·Σ a sin(2π f t + φ)`` per axis, ``ramp(t) = min(t / ramp_s, 1)``.

    Parameters
    ----------
    duration_s : float
        The run's duration [s].
    terms
        tuple of (axis, amplitude, frequency_hz, phase_rad)
        The sine terms.
    ramp_s : float, default 2.0
        The ramp-in time [s].
    """

    duration_s: float
    terms: tuple[tuple[int, float, float, float], ...]
    ramp_s: float = 2.0

    def __post_init__(self) -> None:
        check_field_types(self, "SumOfSines")
        _positive("SumOfSines", duration_s=self.duration_s)
        _at_most("SumOfSines.duration_s", self.duration_s, MAX_DURATION_S, "simulated seconds of one excitation")
        if self.ramp_s < 0:
            raise ConfigurationError(f"SumOfSines.ramp_s must be ≥ 0; got {self.ramp_s}")
        for i, (axis, _a, f, _ph) in enumerate(self.terms):
            if axis < 0 or not f > 0:
                raise ConfigurationError(f"SumOfSines.terms[{i}] = {self.terms[i]}: (axis ≥ 0, amplitude, frequency "
                                         "> 0 [Hz], phase [rad]) expected")

    def references(self, home: Array, dt: float) -> Array:
        """The references ``(T, n_axes)`` of this excitation at the sample time ``dt``, about ``home``."""
        T = int(round(self.duration_s / dt))
        t = np.arange(T) * dt
        ramp = np.clip(t / self.ramp_s, 0, 1)[:, None] if self.ramp_s > 0 else np.ones((T, 1))
        h = np.asarray(home, dtype=float)
        refs = np.tile(h, (T, 1))
        for axis, a, f, ph in self.terms:
            refs[:, axis] += a * np.sin(2 * np.pi * f * t + ph)
        return h + (refs - h) * ramp


@dataclass(frozen=True)
class CharacterizationPlan:
    """What :func:`characterize` runs: step tests, excitations, the hold position, the margin on the boxes, the coverage
    target, the method whose box is Γ, and the seeds.

    Parameters
    ----------
    home : tuple of float
        The hold position, one per axis.
    steps : tuple of StepTest
        The step tests.
    excitations : tuple of SumOfSines
        The smooth excitations for the residuals.
    margin : float, default 1.2
        The factor on the observed maxima.
    method : str, default "residual"
        Which box is Γ: ``"residual"`` (one-step residuals of all runs) or ``"step"`` (the paper's step deviation).
    coverage_epsilon, coverage_beta : float
        The scenario-approach target: a new residual outside Γ with probability ≤ ε, at confidence 1 − β.
    seed, seed_offset : int
        The plant of the j-th run is built with the seed ``seed_offset + j`` (and ``seed`` for the excitations).
    """

    home: tuple[float, ...]
    steps: tuple[StepTest, ...]
    excitations: tuple[SumOfSines, ...]
    margin: float = 1.2
    method: str = "residual"
    coverage_epsilon: float = 0.005
    coverage_beta: float = 1e-6
    seed: int = 0
    seed_offset: int = 1000

    def __post_init__(self) -> None:
        if self.method not in ("residual", "step"):
            raise ConfigurationError(f"CharacterizationPlan.method must be 'residual' or 'step'; got {self.method!r}")
        if not self.excitations and self.method == "residual":
            raise ConfigurationError("the residual method needs at least one excitation")
        if not self.steps and self.method == "step":
            raise ConfigurationError("the step method needs at least one step test")
        n = len(self.home)
        for s in self.steps:
            if not 0 <= s.axis < n:
                raise ConfigurationError(f"StepTest.axis = {s.axis} is not an axis index (0 … {n - 1})")
        for e in self.excitations:
            for term in e.terms:
                if not 0 <= term[0] < n:
                    raise ConfigurationError(f"SumOfSines term axis {term[0]} is not an axis index (0 … {n - 1})")

    @classmethod
    def standard(cls, home: Sequence[float], dt: float, *, step_amplitudes: Sequence[float] = (0.25, 0.5, 1.0),
                 step_duration_s: float = 4.0, excitation_duration_s: float = 20.0,
                 excitation_amplitudes: Sequence[float] | None = None, excitation_runs: int | None = None,
                 margin: float = 1.2, method: str = "residual", coverage_epsilon: float = 0.005,
                 coverage_beta: float = 1e-6, seed: int = 0, seed_offset: int = 1000,
                 components: int = 2) -> CharacterizationPlan:
        """The paper's schedule: every axis, every amplitude, both signs, then smooth random excitations on all
        axes at once (3 sines per axis, 0.05–0.3 Hz, amplitude ``excitation_amplitudes[axis]``, default 0.5);
        ``excitation_runs`` (None) follows from the coverage target for ``components`` states per axis."""
        n = len(home)
        amps = list(excitation_amplitudes) if excitation_amplitudes is not None else [0.5] * n
        if len(amps) != n:
            raise ConfigurationError(f"excitation_amplitudes needs {n} entries (one per axis); got {len(amps)}")
        steps = tuple(StepTest(i, sign * a, step_duration_s) for i in range(n) for a in step_amplitudes
                      for sign in (1.0, -1.0))
        Te = int(round(excitation_duration_s / dt))
        if excitation_runs is None:
            excitation_runs = max(1, int(np.ceil(required_samples(components, coverage_epsilon, coverage_beta) / Te)))
        exc = []
        for j in range(excitation_runs):
            rng = np.random.default_rng([seed, seed_offset, 5, j])
            terms = []
            for i in range(n):
                for _ in range(3):
                    f = float(rng.uniform(0.05, 0.3))
                    terms.append((i, float(amps[i]), f, float(rng.uniform(0, 2 * np.pi))))
            exc.append(SumOfSines(excitation_duration_s, tuple(terms)))
        return cls(tuple(float(h) for h in home), steps, tuple(exc), margin, method, coverage_epsilon, coverage_beta,
                   seed, seed_offset)


@dataclass(frozen=True)
class Characterization:
    """The result of :func:`characterize`: per axis the step-deviation box, the residual box, the (16) bound, and W for
    the tube (:meth:`~rampc.bounds.Characterization.gamma_vector`, :attr:`~rampc.bounds.Characterization.W`).

    Parameters
    ----------
    step_deviation : dict of str to GammaBox
        Per axis, ``max |x − x_id|`` over the step tests (the paper's method), times the margin.
    residual : dict of str to GammaBox
        Per axis, the one-step residual box over all runs (Γ of this project's default method).
    step_residual : dict of str to GammaBox
        Per axis, the one-step residual box over the step tests only.
    theory_ideal_deviation : dict of str to float
        Per axis, the a-priori bound (16).
    method : str
        Which box is Γ: ``"residual"`` or ``"step"``.
    runs : dict of str to list of dict
        What was run (per kind), for the record.
    coverage : dict or None
        Per axis, the scenario-approach statement of the residual box (:func:`coverage_statement`).
    conditions : dict or None
        The plant conditions the characterisation covers (recorded from the caller).
    axes : tuple of str
        The axis names, in the stacked order.
    """

    step_deviation: dict[str, GammaBox]
    residual: dict[str, GammaBox]
    step_residual: dict[str, GammaBox]
    theory_ideal_deviation: dict[str, float]
    method: str
    runs: dict[str, list[dict[str, Any]]]
    coverage: dict[str, dict[str, Any]] | None = None
    conditions: dict[str, Any] | None = None
    axes: tuple[str, ...] = ("x", "y", "z")

    def gamma(self, axis: str) -> Array:
        """Γ's half-widths per axis (the box of ``method``)."""
        box = self.residual[axis] if self.method == "residual" else self.step_deviation[axis]
        return box.half_widths

    def gamma_vector(self) -> Array:
        """Γ half-widths stacked in axis order (what :class:`~rampc.design.ControllerDesign` takes)."""
        return np.concatenate([self.gamma(a) for a in self.axes])

    def W(self) -> Zonotope:
        """Γ as a box zonotope in the stacked state (the tube's W)."""
        return Zonotope.box(self.gamma_vector())

    def to_dict(self) -> dict[str, Any]:
        """Everything as plain JSON types."""
        return {
            "method": self.method,
            "gamma": {a: self.gamma(a).tolist() for a in self.axes},
            "step_deviation": {a: b.to_dict() for a, b in self.step_deviation.items()},
            "residual": {a: b.to_dict() for a, b in self.residual.items()},
            "step_residual": {a: b.to_dict() for a, b in self.step_residual.items()},
            "theory_ideal_deviation_16": self.theory_ideal_deviation,
            "coverage": self.coverage,
            "conditions": self.conditions,
        }


def _axes_of(design: Any) -> tuple[Any, ...]:
    """The :class:`~rampc.design.AxisDesign` tuple of a ControllerDesign, a QuadrotorDesign or a sequence."""
    if hasattr(design, "controller_design"):
        design = design.controller_design()
    if hasattr(design, "axes") and not callable(design.axes):
        return tuple(design.axes)
    return tuple(design)


def _run(plant_factory: Callable[[int], Plant], axes: Sequence[Any], plan: CharacterizationPlan, refs: Array,
         seed: int, x0: Array) -> Array:
    """The ℓ1 controllers of every axis on a fresh plant with references ``refs`` (T, n); measured states."""
    plant = plant_factory(seed)
    ctrls = [a.controller() for a in axes]
    x = np.asarray(plant.reset(x0, np.random.default_rng([plan.seed, seed, 11])), dtype=float)
    orders = [c.model.n for c in ctrls]
    offs = np.cumsum([0, *orders[:-1]])
    if x.size != sum(orders):
        raise ConfigurationError(f"the plant's measurement has {x.size} entries; the design's axes have "
                                 f"{sum(orders)} states")
    for i, c in enumerate(ctrls):
        c.reset(x[offs[i] : offs[i] + orders[i]], r0=float(x[offs[i]]))
    xs = np.empty((refs.shape[0] + 1, x.size))
    xs[0] = x
    for k in range(refs.shape[0]):
        u = [c.step(x[offs[i] : offs[i] + orders[i]], float(refs[k, i])) for i, c in enumerate(ctrls)]
        x = np.asarray(plant.step(np.asarray(u)), dtype=float)
        xs[k + 1] = x
    return xs


def characterize(plant_factory: Callable[[int], Plant], design: Any, plan: CharacterizationPlan,
                 conditions: Mapping[str, Any] | None = None,
                 progress: Callable[[int, int], None] | None = None, *,
                 reference_bounds: Sequence[float] | None = None) -> Characterization:
    """Characterise Γ on any plant: run ``plan`` on plants from ``plant_factory(seed)`` with the ℓ1 controllers of
    ``design``.

    The (16) bound is for ``‖r‖∞ ≤`` the plan's largest reference from the hold state, or, with
    ``reference_bounds`` (one per axis, e.g. the MPC's input box: what the closed loop may command), for those
    from the bound's default initial state.

    Parameters
    ----------
    plant_factory : callable
        ``seed ↦`` a fresh :class:`~rampc.plants.Plant` at the design's rate.
    design
        ControllerDesign, QuadrotorDesign or sequence of AxisDesign
        Whose ℓ1 controllers fly the tests.
    plan : CharacterizationPlan
        What to run.
    conditions : mapping or None
        The plant's conditions, recorded in the result.
    progress : callable or None
        ``(done, total) ↦ None``, called after each run.
    reference_bounds : sequence of float or None
        Per axis, the reference bound of (16).

    Returns
    -------
    Characterization
        The per-axis boxes, the (16) bound, and the coverage statement of the residual box (scenario approach).
    """
    axes = _axes_of(design)
    names = tuple(a.name for a in axes)
    if len(plan.home) != len(axes):
        raise ConfigurationError(f"the plan holds {len(plan.home)} axes; the design has {len(axes)} ({names})")
    dt = float(axes[0].model.dt)
    ctrls = [a.controller() for a in axes]
    orders = [c.model.n for c in ctrls]
    offs = np.cumsum([0, *orders[:-1]])
    home = np.asarray(plan.home, dtype=float)
    x0 = np.zeros(sum(orders))
    x0[offs] = home
    total = len(plan.steps) + len(plan.excitations)
    done = 0
    steps_x: dict[str, list[Array]] = {a: [] for a in names}
    steps_r: dict[str, list[Array]] = {a: [] for a in names}
    exc_x: dict[str, list[Array]] = {a: [] for a in names}
    exc_r: dict[str, list[Array]] = {a: [] for a in names}
    runs: dict[str, list[dict[str, Any]]] = {a: [] for a in names}
    r_max = np.abs(home).copy()
    seed = plan.seed_offset
    for st in plan.steps:
        refs = st.references(home, dt)
        xs = _run(plant_factory, axes, plan, refs, seed, x0)
        seed += 1
        i, a = st.axis, names[st.axis]
        sl = slice(offs[i], offs[i] + orders[i])
        steps_x[a].append(xs[:, sl])
        steps_r[a].append(refs[:, i : i + 1])
        r_max = np.maximum(r_max, np.max(np.abs(refs), axis=0))
        runs[a].append({"amplitude_m": st.amplitude, "max_abs_position_m": float(np.max(np.abs(
            xs[:, offs[i]] - home[i])))})
        done += 1
        if progress:
            progress(done, total)
    for ex in plan.excitations:
        refs = ex.references(home, dt)
        xs = _run(plant_factory, axes, plan, refs, seed, x0)
        seed += 1
        r_max = np.maximum(r_max, np.max(np.abs(refs), axis=0))
        for i, a in enumerate(names):
            exc_x[a].append(xs[:, offs[i] : offs[i] + orders[i]])
            exc_r[a].append(refs[:, i : i + 1])
        done += 1
        if progress:
            progress(done, total)
    step_dev: dict[str, GammaBox] = {}
    resid: dict[str, GammaBox] = {}
    step_res: dict[str, GammaBox] = {}
    theory: dict[str, float] = {}
    coverage: dict[str, dict[str, Any]] = {}
    n_required = {a: required_samples(c.model.n, plan.coverage_epsilon, plan.coverage_beta)
                  for a, c in zip(names, ctrls, strict=True)}
    for i, (a, c) in enumerate(zip(names, ctrls, strict=True)):
        A, B = c.ideal_model
        if steps_x[a]:
            step_dev[a] = deviation_box(steps_x[a], steps_r[a], A, B, plan.margin)
            step_res[a] = residual_box(steps_x[a], steps_r[a], A, B, plan.margin)
        if exc_x[a]:
            resid[a] = residual_box(exc_x[a], exc_r[a], A, B, plan.margin)
            coverage[a] = {**coverage_statement(resid[a].samples, c.model.n, plan.coverage_epsilon),
                           "required_samples_for_target": n_required[a], "target_beta": plan.coverage_beta,
                           "excitation_runs": len(plan.excitations)}
        if reference_bounds is not None:
            theory[a] = l1_bounds(c, float(reference_bounds[i])).ideal_deviation
        else:
            theory[a] = l1_bounds(c, float(r_max[i]), x0=x0[offs[i] : offs[i] + orders[i]]).ideal_deviation
    return Characterization(step_dev, resid, step_res, theory, plan.method, runs, coverage or None,
                            dict(conditions) if conditions is not None else None, names)


def flight_residual_box(results: Sequence[Any], design: Any, margin: float = 1.2) -> GammaBox:
    """Γ from closed-loop flights: the box of the one-step residuals ``γ(k) = x(k+1) − A_m x(k) − b_m k_g r(k)``
    of (17), per state, over the flights' measured states and the ℓ1 references the controller applied.

    :func:`characterize` measures the residual on smooth excitations; a closed loop's MPC may move the reference
    r faster (a set-point change, a turnaround), which the filter C(z) delays while the ideal model (15) follows at
    once, and its residual is then larger. Flights on the references the controller will fly — with a controller
    that needs no Γ (``"ampc"``, ``"l1_only"``) or with a provisional Γ — give a Γ for those references (an
    empirical box of these flights, with no coverage statement: the steps of a flight are not independent).

    Parameters
    ----------
    results : sequence of SimulationResult
        Flights of controllers with the ℓ1 inner loop (``rampc``, ``ampc``, ``l1_only``) of ``design``, each at
        least two steps long (:func:`~rampc.closed_loop.simulate`, or a host loop's
        :class:`~rampc.closed_loop.Recorder`).
    design
        ControllerDesign, QuadrotorDesign or sequence of AxisDesign whose ideal models the residual is taken of.
    margin : float, default 1.2
        The factor on the largest residual, ≥ 1.

    Returns
    -------
    GammaBox
        Its ``half_widths`` (stacked in axis order) are a Γ for :class:`~rampc.design.ControllerDesign`.

    Raises
    ------
    ConfigurationError
        No flights, a flight of a controller without the ℓ1 loop, at another sample time, or of another state or
        axis count, or a margin below 1.
    """
    axes = _axes_of(design)
    margin = real_number(margin, "flight_residual_box: margin")
    if not (np.isfinite(margin) and margin >= 1.0):
        raise ConfigurationError(f"flight_residual_box: margin must be a finite number ≥ 1; got {margin}")
    if isinstance(results, (str, bytes)) or not isinstance(results, Sequence) or not results:
        raise ConfigurationError("flight_residual_box: results must be a non-empty list of SimulationResult")
    A, B = stacked_ideal_model([a.controller() for a in axes])
    nx, n_axes = B.shape
    dt = float(axes[0].model.dt)
    x_runs, r_runs = [], []
    for j, res in enumerate(results):
        for attr in ("x_meas", "r", "dt", "controller"):
            if not hasattr(res, attr):
                raise ConfigurationError(f"flight_residual_box: results[{j}] is not a SimulationResult (no {attr})")
        if res.controller == "mpc_no_l1":
            raise ConfigurationError(f"flight_residual_box: results[{j}] is a flight of 'mpc_no_l1', which has no ℓ1 "
                                     "loop: its inner loop is not the ideal model (15)")
        if abs(float(res.dt) - dt) > 1e-9 * dt:
            raise ConfigurationError(f"flight_residual_box: results[{j}] ran at dt = {res.dt} s; the design's is "
                                     f"{dt} s")
        x = np.asarray(res.x_meas, dtype=float)
        r = np.asarray(res.r, dtype=float)
        if x.ndim != 2 or x.shape[1] != nx or r.shape != (x.shape[0], n_axes) or x.shape[0] < 2:
            raise ConfigurationError(f"flight_residual_box: results[{j}] has states {x.shape} and references "
                                     f"{r.shape}; the design needs (T, {nx}) and (T, {n_axes}) with T ≥ 2")
        check_finite(f"flight_residual_box: results[{j}]'s states and references",
                     np.concatenate([x.ravel(), r.ravel()]))
        x_runs.append(x)
        r_runs.append(r[:-1])
    return residual_box(x_runs, r_runs, A, B, margin)

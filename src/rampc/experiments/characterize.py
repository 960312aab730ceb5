"""Γ characterisation of the experiments' plant (``rampc characterize``): the library's
:func:`rampc.bounds.characterize.characterize` on the configured plant at the obstacle task's wind."""

from __future__ import annotations

from collections.abc import Callable

from rampc.bounds.characterize import Characterization, CharacterizationPlan
from rampc.bounds.characterize import characterize as characterize_plant
from rampc.design.quadrotor import AXES, QuadrotorDesign
from rampc.experiments.analysis import reference_bound
from rampc.experiments.config import ScenarioConfig
from rampc.plants.base import Plant

__all__ = ["HOME", "Characterization", "characterization_plan", "characterize"]

HOME = (0.0, 0.0, 1.2)


def characterization_plan(cfg: ScenarioConfig, seed_offset: int = 1000,
                          excitation_runs: int | None = None) -> CharacterizationPlan:
    """The ``[gamma]`` section as a plan: steps of every amplitude and sign on every axis, smooth excitations
    (0.5 m per sine on x, y; 0.25 m on z), as many as the coverage target needs unless ``excitation_runs``."""
    g = cfg.gamma
    return CharacterizationPlan.standard(
        HOME, cfg.dt, step_amplitudes=g.step_amplitudes_m, step_duration_s=g.step_duration_s,
        excitation_duration_s=g.excitation_duration_s, excitation_amplitudes=(0.5, 0.5, 0.25),
        excitation_runs=excitation_runs, margin=g.margin, method=g.method, coverage_epsilon=g.coverage_epsilon,
        coverage_beta=g.coverage_beta, seed=cfg.seed, seed_offset=seed_offset)


def characterize(cfg: ScenarioConfig, seed_offset: int = 1000, excitation_runs: int | None = None,
                 plant_factory: Callable[[int], Plant] | None = None) -> Characterization:
    """Step experiments and smooth random excitations on the configured plant (``cfg.plant_model``).

    Conditions: the obstacle task's wind (speed, turbulence) at the nominal mass, with seeds distinct from the
    evaluation seeds (reported in ``conditions``). ``excitation_runs`` (default) follows from the coverage
    target ``gamma.coverage_epsilon``/``coverage_beta``; a smaller explicit number is allowed (``--quick``)
    and its weaker confidence is reported.
    """
    from rampc.experiments.scenario import condition_description, make_plant, obstacle_conditions

    if plant_factory is None:
        def plant_factory(seed: int) -> Plant:
            return make_plant(cfg, obstacle_conditions(cfg, seed))

    plan = characterization_plan(cfg, seed_offset, excitation_runs)
    cond = condition_description(cfg, obstacle_conditions(cfg, seed_offset))
    cond["note"] = ("Γ is characterised at these conditions with smooth excitations (sums of sinusoids); runs under "
                    "other conditions (the disturbed tracking: +30 % mass, 3 m/s wind) or with sharper manoeuvres "
                    "(the obstacle detour) are outside what it covers, and the Γ monitor reports how often their "
                    "residual leaves Γ")
    return characterize_plant(plant_factory, QuadrotorDesign.from_scenario(cfg), plan, cond,
                              reference_bounds=[reference_bound(cfg, a) for a in AXES])

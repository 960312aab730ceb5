"""Sweep specifications (TOML) and their expansion into runs with stable ids.

```toml
name = "robustness"
tasks = ["circle", "obstacle"]            # trajectory names and/or "obstacle"
controllers = ["rampc", "ampc"]
seeds = 3                                  # an integer n (seeds 0..n−1) or a list
[base]                                     # overrides of the scenario (any key of `rampc reproduce`'s config)
[base.tracking]
duration_s = 10.0
[grid]                                     # cartesian product
mass_factor = [0.6, 1.0, 1.4]              # plant mass = nominal × factor (the controllers are not told)
wind_speed_m_s = [0.0, 2.5, 5.0]           # mean wind, direction drawn from the run's seed
"mpc.horizon" = [10, 20]                   # any dotted key of the scenario
[random]                                   # seeded uniform draws, each combined with every grid point
draws = 4
seed = 1
[random.params]
"obstacle.path_radius_m" = [0.5, 0.7]
```

Parameters that change the *plant* (``mass_factor``, ``wind_speed_m_s``, ``plant.*``, ``obstacle.wind_*``,
``obstacle.turbulence_*``) are the truth the controllers do not know: Γ is characterised on the *design*
scenario (everything else), once per distinct design. A run's id is the SHA-256 of its effective
configuration, task, controller and seed: the same run always has the same id, so a rerun skips it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rampc.closed_loop.controllers import CONTROLLERS
from rampc.config import load_toml, merge, to_dict
from rampc.errors import ConfigurationError
from rampc.experiments.config import ScenarioConfig
from rampc.trajectories.library import TRAJECTORY_NAMES

MAX_RUNS = 1_000_000
"""A sweep larger than this is refused before anything is allocated (``--allow-large`` lifts it)."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v)


SPEC_KEYS = {"name", "description", "tasks", "controllers", "seeds", "base", "grid", "random"}
VIRTUAL = {"mass_factor", "wind_speed_m_s"}
PLANT_PREFIXES = ("plant.", "obstacle.wind_", "obstacle.turbulence_")
TASKS = (*TRAJECTORY_NAMES, "obstacle")


def canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=float)


def digest(obj: Any) -> str:
    return hashlib.sha256(canonical(obj).encode()).hexdigest()[:20]


def _set_path(d: dict[str, Any], path: str, value: Any) -> None:
    keys = path.split(".")
    cur = d
    for k in keys[:-1]:
        nxt = cur.setdefault(k, {})
        if not isinstance(nxt, dict):
            raise ConfigurationError(f"sweep parameter {path!r}: {k!r} is a value, not a table")
        cur = nxt
    cur[keys[-1]] = value


def is_plant_param(name: str) -> bool:
    return name in VIRTUAL or name.startswith(PLANT_PREFIXES)


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: the design scenario (for Γ), the effective scenario (the truth), task, controller, seed.

    Parameters
    ----------
    sweep : str
        The sweep's name.
    task : str
        A trajectory name or ``"obstacle"``.
    controller : str
        One of the controllers (``rampc``, ``ampc``, ``l1_only``, ``mpc_no_l1``).
    seed : int
        The run's seed.
    params : dict
        The swept parameters of this point (dotted config keys → values).
    design : dict
        The scenario the controller is designed for (Γ is characterised on it).
    config : dict
        The effective scenario the plant runs (design plus the point's truth).
    id : str
        Content hash of the run (deduplicates reruns).
    design_id : str
        Content hash of the design (Γ is characterised once per design).
    """

    sweep: str
    task: str
    controller: str
    seed: int
    params: dict[str, Any]
    design: dict[str, Any]
    config: dict[str, Any]
    id: str = ""
    design_id: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The run as plain JSON types."""
        return {"sweep": self.sweep, "task": self.task, "controller": self.controller, "seed": self.seed,
                "params": self.params, "design": self.design, "config": self.config, "id": self.id,
                "design_id": self.design_id}


@dataclass(frozen=True)
class SweepSpec:
    """A sweep: tasks × controllers × seeds over a grid and random draws of scenario parameters (a TOML spec,
    :func:`load_sweep_spec`; :meth:`~rampc.campaigns.SweepSpec.runs` expands it).

    Parameters
    ----------
    name : str
        The sweep's name (the database's default file name).
    tasks : tuple of str
        Trajectory names and/or ``"obstacle"``.
    controllers : tuple of str
        The controllers to compare.
    seeds : tuple of int
        The seeds of every point.
    base : dict
        Scenario overrides shared by every point (config sections).
    grid : dict
        Dotted config keys → lists of values (the Cartesian product).
    random_draws : int
        Random points drawn in addition to the grid.
    random_seed : int
        Seed of those draws.
    random_params : dict
        Dotted config keys → ``(low, high)`` of the uniform draws.
    description : str
        Free text for the report.
    """
    name: str
    tasks: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    random_draws: int = 0
    random_seed: int = 0
    random_params: dict[str, tuple[float, float]] = field(default_factory=dict)
    description: str = ""

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SweepSpec:
        """A validated spec from a TOML dict (a class method; unknown keys are refused)."""
        unknown = sorted(set(d) - SPEC_KEYS)
        if unknown:
            raise ConfigurationError(f"unknown key(s) {unknown} in the sweep spec; valid keys: {sorted(SPEC_KEYS)}")
        name = d.get("name")
        if not isinstance(name, str) or not name:
            raise ConfigurationError("the sweep spec needs a non-empty 'name'")
        tasks = tuple(d.get("tasks", ("circle",)))
        for t in tasks:
            if t not in TASKS:
                raise ConfigurationError(f"sweep task {t!r} is not one of {list(TASKS)}")
        ctrls = tuple(d.get("controllers", CONTROLLERS))
        for c in ctrls:
            if c not in CONTROLLERS:
                raise ConfigurationError(f"sweep controller {c!r} is not one of {list(CONTROLLERS)}")
        seeds_raw = d.get("seeds", 1)
        if _is_int(seeds_raw):
            if seeds_raw < 1:
                raise ConfigurationError(f"seeds must be an integer ≥ 1 or a list of seeds ≥ 0; got {seeds_raw}")
            seeds = tuple(range(seeds_raw))
        elif isinstance(seeds_raw, list) and seeds_raw and all(_is_int(v) and v >= 0 for v in seeds_raw):
            seeds = tuple(int(v) for v in seeds_raw)
        else:
            raise ConfigurationError(f"seeds must be an integer ≥ 1 or a non-empty list of integers ≥ 0; got "
                                     f"{seeds_raw!r}")
        grid = d.get("grid", {})
        if not isinstance(grid, dict):
            raise ConfigurationError(f"[grid] must be a table of parameter = [values]; got {grid!r}")
        for k, v in grid.items():
            if not isinstance(v, list) or not v:
                raise ConfigurationError(f"grid parameter {k!r} needs a non-empty list of values; got {v!r}")
        rnd = d.get("random", {})
        if not isinstance(rnd, dict):
            raise ConfigurationError(f"[random] must be a table (draws, seed, params); got {rnd!r}")
        unknown = sorted(set(rnd) - {"draws", "seed", "params"})
        if unknown:
            raise ConfigurationError(f"unknown key(s) {unknown} in [random]; valid keys: ['draws', 'params', 'seed']")
        for key in ("draws", "seed"):
            v = rnd.get(key, 0)
            if not (_is_int(v) and v >= 0):
                raise ConfigurationError(f"random.{key} must be an integer ≥ 0; got {v!r}")
        rparams = {}
        params = rnd.get("params", {})
        if not isinstance(params, dict):
            raise ConfigurationError(f"random.params must be a table of parameter = [low, high]; got {params!r}")
        for k, v in params.items():
            if not (isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v) and v[0] <= v[1]):
                raise ConfigurationError(f"random parameter {k!r} needs [low, high] with low ≤ high; got {v!r}")
            rparams[k] = (float(v[0]), float(v[1]))
        n_points = 1
        for v in grid.values():
            n_points *= len(v)
        if rparams:
            n_points *= max(1, int(rnd.get("draws", 0)))
        n_runs = n_points * len(seeds) * len(tasks) * len(ctrls)
        if n_runs > MAX_RUNS and not os.environ.get("RAMPC_ALLOW_LARGE"):
            raise ConfigurationError(
                f"the sweep expands to {n_runs:.3g} runs (grid points × draws × seeds × tasks × controllers), above "
                f"the limit {MAX_RUNS:.0e}; shrink the grid or pass --allow-large"
            )
        spec = cls(name=name, tasks=tasks, controllers=ctrls, seeds=seeds, base=d.get("base", {}) or {},
                   grid={k: list(v) for k, v in grid.items()}, random_draws=int(rnd.get("draws", 0)),
                   random_seed=int(rnd.get("seed", 0)), random_params=rparams,
                   description=str(d.get("description", "")))
        # the base must be a valid scenario (refused here, before anything runs)
        from rampc.config import from_dict

        try:
            from_dict(ScenarioConfig, spec.base)
        except ConfigurationError as e:
            raise ConfigurationError(f"[base] of the sweep spec: {e}") from None
        return spec

    def validate_on_client(self) -> None:
        """Every grid value and random range applied to the base scenario, one key at a time (so a bad key or
        value is refused here, before a cluster starts, not on a worker)."""
        from rampc.config import from_dict

        base_cfg = merge(to_dict(ScenarioConfig()), self.base)
        values = {k: list(v) for k, v in self.grid.items()}
        for k, (lo, hi) in self.random_params.items():
            values.setdefault(k, []).extend([lo, hi])
        for k, vals in values.items():
            for v in vals:
                eff = json.loads(json.dumps(base_cfg))
                if k == "mass_factor":
                    if not (_is_num(v) and v > 0):
                        raise ConfigurationError(f"grid parameter mass_factor must be a number > 0; got {v!r}")
                    continue
                if k == "wind_speed_m_s":
                    if not (_is_num(v) and v >= 0):
                        raise ConfigurationError(f"grid parameter wind_speed_m_s must be a number ≥ 0; got {v!r}")
                    continue
                try:
                    _set_path(eff, k, v)
                    from_dict(ScenarioConfig, eff)
                except ConfigurationError as e:
                    raise ConfigurationError(f"sweep parameter {k!r} = {v!r}: {e}") from None

    def points(self) -> list[dict[str, Any]]:
        """Parameter combinations: the grid, each combined with every random draw."""
        keys = list(self.grid)
        combos = [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*(self.grid[k] for k in keys))]
        if self.random_draws and self.random_params:
            rng = np.random.default_rng(self.random_seed)
            draws = [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self.random_params.items()}
                     for _ in range(self.random_draws)]
            combos = [{**c, **dr} for c in combos for dr in draws]
        return combos or [{}]

    def runs(self) -> list[RunSpec]:
        """The runs the spec expands to (grid × random draws × tasks × controllers × seeds)."""
        out = []
        base_cfg = to_dict(ScenarioConfig())
        for point in self.points():
            design = merge(base_cfg, self.base)
            for k, v in point.items():
                if not is_plant_param(k):
                    _set_path(design, k, v)
            design_id = digest(design)
            for seed in self.seeds:
                eff = json.loads(json.dumps(design))
                eff["seed"] = int(seed)
                for k, v in point.items():
                    if k == "mass_factor":
                        eff["plant"]["mass_kg"] = eff["plant"]["nominal_mass_kg"] * float(v)
                    elif k == "wind_speed_m_s":
                        eff["obstacle"]["wind_speed_m_s"] = float(v)
                        psi = float(np.random.default_rng([int(seed), 77]).uniform(0, 2 * np.pi))
                        eff["plant"]["wind_mean_m_s"] = [float(v) * np.cos(psi), float(v) * np.sin(psi), 0.0]
                    elif is_plant_param(k):
                        _set_path(eff, k, v)
                for task in self.tasks:
                    for c in self.controllers:
                        rid = digest({"config": eff, "task": task, "controller": c, "seed": int(seed)})
                        out.append(RunSpec(self.name, task, c, int(seed), dict(point), design, eff, rid, design_id))
        return out


def load_sweep_spec(path: str | Path | None) -> SweepSpec:
    """A sweep spec file, or the default spec shipped with rampc.

    Parameters
    ----------
    path : str, Path or None
        The TOML file; ``None``: the shipped robustness sweep.

    Returns
    -------
    SweepSpec
        The validated spec.
    """
    if path is None:
        path = Path(__file__).resolve().parents[1] / "data" / "robustness.toml"
    return SweepSpec.from_dict(load_toml(path))

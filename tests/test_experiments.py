from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rampc.cli.main import main
from rampc.config import dumps_toml, from_dict
from rampc.errors import ConfigurationError
from rampc.experiments.characterize import characterize
from rampc.experiments.config import ScenarioConfig, load_scenario
from rampc.experiments.runner import run_obstacle, run_tracking


@pytest.fixture(scope="module")
def cfg_W():
    cfg = ScenarioConfig()
    return cfg, characterize(cfg).W()


# Recorded with the default scenario (seed 0) when the obstacle test was written; AMPC's outcome is not a
# requirement, it is asserted as recorded so that a change in behaviour is noticed and explained.
AMPC_RECORDED_COLLISIONS = {0: True, 1: True, 2: True, 3: False, 4: False}


@pytest.mark.parametrize("seed", sorted(AMPC_RECORDED_COLLISIONS))
def test_obstacle_claim_regression(cfg_W, seed: int) -> None:
    cfg, W = cfg_W
    r = run_obstacle(cfg, W, "rampc", seed).metrics()
    assert r["min_clearance_m"] > 0
    assert r["collision"] is False
    assert r["constraint_violations"] == 0
    a = run_obstacle(cfg, W, "ampc", seed).metrics()
    assert a["collision"] is AMPC_RECORDED_COLLISIONS[seed]


def test_l1_layer_adapts_on_the_quadrotor(cfg_W) -> None:
    """+30 % mass, 3 m/s wind: the ℓ1-based controllers stay within 2× of their nominal e; the non-adaptive
    MPC degrades more."""
    cfg, W = cfg_W
    cfg = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, duration_s=12.0))
    ratios = {}
    for c in ("rampc", "ampc", "mpc_no_l1"):
        e_nom = run_tracking(cfg, W, "circle", c, "nominal").metrics()["mean_position_error_m"]
        e_dis = run_tracking(cfg, W, "circle", c, "disturbed").metrics()["mean_position_error_m"]
        ratios[c] = e_dis / e_nom
    print("e disturbed / e nominal:", ratios)
    assert ratios["rampc"] < 2.0
    assert ratios["ampc"] < 2.0
    assert ratios["mpc_no_l1"] > max(ratios["rampc"], ratios["ampc"])


def test_unknown_config_key_lists_valid_keys(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text("[obstacle]\nradius = 0.4\n")
    with pytest.raises(ConfigurationError, match=r"unknown key\(s\) \['radius'\] in \[obstacle\]; valid keys: "):
        load_scenario(p)


def test_invalid_value_names_the_parameter(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text("[mpc]\nhorizon = 0\n")
    with pytest.raises(ConfigurationError, match=r"mpc\.horizon must be ≥ 1; got 0"):
        load_scenario(p)
    p.write_text("[plant]\nmass_kg = 'heavy'\n")
    with pytest.raises(ConfigurationError, match=r"plant\.mass_kg must be a number"):
        load_scenario(p)


def test_config_round_trip(tmp_path: Path) -> None:
    cfg = dataclasses.replace(ScenarioConfig(seed=7), mpc=dataclasses.replace(ScenarioConfig().mpc, q=3.5))
    p = tmp_path / "c.toml"
    p.write_text(dumps_toml(cfg.to_dict()))
    assert load_scenario(p) == cfg
    assert from_dict(ScenarioConfig, cfg.to_dict()) == cfg


def test_cli_bad_config_exit_code_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "c.toml"
    p.write_text("[tracking]\nspeed = 2\n")
    assert main(["track", "--trajectory", "circle", "--config", str(p)]) == 2
    assert "valid keys" in capsys.readouterr().err
    assert main(["track", "--trajectory", "spiral"]) == 2


def test_simulation_result_round_trip(cfg_W, tmp_path: Path) -> None:
    from rampc.closed_loop import SimulationResult

    cfg, W = cfg_W
    cfg = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, duration_s=1.0))
    r = run_tracking(cfg, W, "circle", "rampc", keep_plans_at_s=(0.5,))
    r.save(tmp_path / "run")
    back = SimulationResult.load(tmp_path / "run")
    np.testing.assert_array_equal(back.x_true, r.x_true)
    assert set(back.plans) == {25}
    assert back.metrics() == r.metrics()


def test_plot_run_writes_png(cfg_W, tmp_path: Path) -> None:
    from rampc.plotting.figures import plot_run

    cfg, W = cfg_W
    cfg = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, duration_s=1.0))
    p = plot_run(run_tracking(cfg, W, "helix", "ampc"), tmp_path / "run.png")
    assert p.stat().st_size > 10_000


def test_gamma_monitor_counts_exactly() -> None:
    from rampc.closed_loop.monitor import GammaMonitor

    A, B = np.eye(2), np.zeros((2, 1))
    m = GammaMonitor(A, B, [0.1, 0.2])
    chk = [m.check(np.zeros(2), np.zeros(1), np.array(x)) for x in ([0.05, 0.0], [0.15, 0.0], [0.0, -0.3], [0.1, 0.2])]
    assert [c.exceeded for c in chk] == [False, True, True, False]  # on the boundary is inside
    assert m.steps == 4 and m.rate == 0.5
    st = m.stats()["per_component"]
    assert st["x0"]["exceedances"] == 1 and st["x1"]["exceedances"] == 1
    assert st["x0"]["max_excess"] == pytest.approx(0.05) and st["x1"]["max_ratio"] == pytest.approx(1.5)
    # any excess counts, however small, in any units: 1e-9 beyond Γ = 0.1, and 50 % beyond a Γ of micrometres
    assert m.check(np.zeros(2), np.zeros(1), np.array([0.1 + 1e-9, 0.0])).exceeded
    tiny = GammaMonitor(A, B, [1e-6, 2e-6])
    c = tiny.check(np.zeros(2), np.zeros(1), np.array([1.5e-6, 0.0]))
    assert c.exceeded and c.excess[0] == pytest.approx(5e-7) and tiny.exceedances.tolist() == [1, 0]
    # reset forgets every running statistic: counts, the largest excess and the largest ratio
    m.reset()
    m.check(np.zeros(2), np.zeros(1), np.array([0.05, 0.0]))
    assert m.steps == 1 and m.exceedances.tolist() == [0, 0] and m.max_ratio.tolist() == [0.5, 0.0]
    assert m.stats()["per_component"]["x0"]["max_excess"] == 0.0


def test_gamma_monitor_reports_a_plant_outside_the_characterised_conditions(cfg_W) -> None:
    """Γ characterised on the nominal plant: a 60 % heavier vehicle leaves it more often (reported per run)."""
    import dataclasses

    from rampc.experiments.runner import run_tracking

    cfg, W = cfg_W
    short = cfg.replace(tracking=dataclasses.replace(cfg.tracking, duration_s=8.0))
    heavy = short.replace(plant=dataclasses.replace(cfg.plant, mass_kg=1.6 * cfg.plant.nominal_mass_kg))
    m_nom = run_tracking(short, W, "figure_eight", "rampc").metrics()
    m_heavy = run_tracking(heavy, W, "figure_eight", "rampc").metrics()
    assert m_heavy["gamma_exceedance_rate"] > m_nom["gamma_exceedance_rate"]
    assert m_heavy["gamma_max_ratio"] > 1.0
    assert "gamma_exceedance_rate" not in run_tracking(short, W, "figure_eight", "ampc").metrics()  # no monitor


def test_gamma_coverage_statement_follows_the_scenario_bound() -> None:
    from rampc.bounds.empirical import coverage_statement, required_samples

    n = required_samples(2, 0.005, 1e-6)
    assert 2 * (1 - 0.005) ** n <= 1e-6 < 2 * (1 - 0.005) ** (n - 1)
    assert coverage_statement(n, 2, 0.005)["confidence"] >= 1 - 1e-6
    assert coverage_statement(n // 10, 2, 0.005)["confidence"] < 1 - 1e-6


def test_characterize_json_reports_samples_gamma_coverage_and_conditions(capsys) -> None:
    from rampc.cli.main import main

    assert main(["characterize", "--json", "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    for a in ("x", "y", "z"):
        cov = d["coverage"][a]
        assert cov["samples"] >= cov["required_samples_for_target"]  # the runs follow from the target
        assert cov["confidence"] >= 1 - cov["target_beta"] and "i.i.d." in cov["statement"]
        assert len(d["gamma"][a]) == 2 and d["residual"][a]["samples"] == cov["samples"]
    assert d["conditions"]["mass_kg"] == d["conditions"]["nominal_mass_kg"] and "outside" in d["conditions"]["note"]


@pytest.mark.parametrize("section, key, value", [
    ("mpc", "horizon", "20"), ("mpc", "horizon", 20.0), ("mpc", "horizon", None), ("mpc", "q", None),
    ("mpc", "q", "10"), ("mpc", "q", 1 + 0j), ("mpc", "q", [10.0]), ("mpc", "position_min_m", 0.0),
    ("mpc", "position_min_m", (0.0, 0.0)), ("mpc", "terminal", "PI"), ("mpc", "q", True),
    ("tracking", "seeds", 2.5), ("obstacle", "radius_m", "0.3"), ("gamma", "margin", {}),
])
def test_the_python_api_refuses_a_config_value_as_the_config_file_does(section, key, value) -> None:
    """The design's dataclasses check their fields' types as a config file's values are checked (one converter,
    rampc.config.check_field_types): the same ConfigurationError, with the same message, either way. Before,
    MPCConfig(horizon="20") raised '<' not supported between str and int, MPCConfig(q=None) numpy's isfinite
    TypeError, MPCConfig(position_min_m=0.0) 'float' object is not subscriptable."""
    from rampc.design.quadrotor import MPCConfig
    from rampc.experiments.config import GammaConfig, ObstacleConfig, TrackingConfig

    cls = {"mpc": MPCConfig, "tracking": TrackingConfig, "obstacle": ObstacleConfig, "gamma": GammaConfig}[section]
    value = list(value) if isinstance(value, tuple) else value  # (a list either way: the same repr)
    with pytest.raises(ConfigurationError) as api:
        cls(**{key: value})
    if value is None or isinstance(value, complex | dict):  # TOML has no such values
        assert f"{section}.{key}" in str(api.value)
        return
    with pytest.raises(ConfigurationError) as toml:
        from_dict(ScenarioConfig, {section: {key: value}})
    assert str(api.value) == str(toml.value)


def test_the_python_api_takes_numpy_scalars_and_arrays_as_plain_numbers() -> None:
    from rampc.design.quadrotor import MPCConfig

    m = MPCConfig(horizon=np.int64(25), q=np.float32(8.0), position_min_m=np.array([-2.0, -2.0, 0.1]))
    assert type(m.horizon) is int and m.horizon == 25 and type(m.q) is float and m.q == 8.0
    assert m.position_min_m == (-2.0, -2.0, 0.1) and all(type(v) is float for v in m.position_min_m)
    assert m == MPCConfig(horizon=25, q=8.0, position_min_m=(-2.0, -2.0, 0.1))

from __future__ import annotations

import json

import pytest

from rampc.cli.main import main
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.tube_validation import validate_tube


def _check(res: dict) -> None:
    t, n = res["tube"], res["nominal"]
    assert t["infeasible"] == 0
    assert t["tube_misses"] == 0
    assert t["state_violations"] == 0
    assert t["input_violations"] == 0
    assert t["fallbacks"] == 0
    assert t["max_p_x_m"] <= res["halfplane_p_x_max_m"] + 1e-9
    # the nominal MPC, same scenario and weights, does violate X (most under the adversarial disturbance)
    assert n["state_violations"] > 0
    assert n["state_violations_by_mode"]["adversarial"] > 0


def test_tube_keeps_state_in_tube_and_constraints_nominal_violates() -> None:
    _check(validate_tube(ScenarioConfig(), runs=6, steps=250, seed=1))


@pytest.mark.slow
def test_tube_monte_carlo_thousands_of_steps() -> None:
    res = validate_tube(ScenarioConfig(), runs=60, steps=500, seed=2)
    assert res["tube"]["steps"] == 30_000
    _check(res)


def test_cli_validate_tube_json_shape_and_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "tube", "--runs", "3", "--steps", "150", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("runs", "steps", "infeasible", "tube_misses", "state_violations", "input_violations", "fallbacks"):
        assert key in out["tube"]
    for key in ("runs", "steps", "infeasible", "state_violations", "input_violations"):
        assert key in out["nominal"]

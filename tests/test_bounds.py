from __future__ import annotations

import numpy as np
import pytest

from conftest import make_controller
from rampc.adaptive.controller import input_to_state
from rampc.bounds import h1_transfer, l1_bounds, prediction_error_bound
from rampc.bounds.montecarlo import check_bounds
from rampc.experiments.axes import AXES, axis_controller
from rampc.experiments.config import ScenarioConfig


def test_h1_satisfies_c_eta_equals_h1_xtilde(rng: np.random.Generator) -> None:
    ctrl = make_controller()
    H1, _c0 = h1_transfer(ctrl)
    assert np.max(np.abs(np.linalg.eigvals(H1.A))) < 1  # BIBO stable
    eta = rng.standard_normal(300)
    H = input_to_state(ctrl.design.A_m, ctrl.model.b_m, ctrl.model.dt)
    xt, _ = H.simulate(eta[:, None])
    _, lhs = ctrl.filter.simulate(eta[:, None])
    _, rhs = H1.simulate(xt[:-1])
    np.testing.assert_allclose(lhs, rhs, atol=1e-10)


def test_bound_12_matches_formula() -> None:
    ctrl = make_controller()
    b, lam = prediction_error_bound(ctrl, w=0.5, mu=2.0)
    assert b == pytest.approx(np.sqrt(np.expm1(0.5 * ctrl.params.rho_max) / (2.0 * lam)))


def test_bounds_16_terms_add_up() -> None:
    rep = l1_bounds(make_controller(), 2.0)
    t = rep.ideal_deviation_terms
    assert rep.ideal_deviation == pytest.approx(t.reference + t.prediction + t.parametric + t.disturbance)
    assert t.disturbance == pytest.approx(rep.lambda_xi)
    d = rep.to_dict()
    assert d["ideal_deviation_dominant_term"] in {"reference", "prediction", "parametric", "disturbance"}


@pytest.mark.parametrize("gain", [1.0, None])  # the paper's law (4), and the configured gain
@pytest.mark.parametrize("axis", AXES)
def test_monte_carlo_bounds_never_violated(axis: str, gain: float | None) -> None:
    import dataclasses

    cfg = ScenarioConfig()
    l1 = cfg.l1
    if gain is not None:
        l1 = dataclasses.replace(l1, **{axis: dataclasses.replace(l1.axis(axis), adaptation_gain=gain)})
    ctrl = axis_controller(axis, cfg.dt, l1)
    s = check_bounds(ctrl, runs=12, steps=600, r_max=3.0, rng=np.random.default_rng(7))
    assert s.violations == 0
    assert s.max_ratio_prediction_error_12 <= 1
    assert s.max_ratio_reference_deviation_13 <= 1
    assert s.max_ratio_ideal_deviation_16 <= 1
    # the observed-x̃ versions are the sharp test of the theorems' derivations
    assert 0 < s.max_ratio_reference_deviation_13_observed <= 1
    assert 0 < s.max_ratio_ideal_deviation_16_observed <= 1
    assert s.max_observed_prediction_error > 0  # uncertainty did act


def test_bound_12_holds_on_its_domain_and_is_not_uniform_in_r() -> None:
    """(12) does not depend on r, but the observed prediction error grows linearly with it: the bound holds on
    the experiments' domain (‖r‖∞ ≤ 3 m on z) and fails far outside it (gain 1, the paper's law)."""
    import dataclasses

    from rampc.bounds.montecarlo import check_bounds
    from rampc.experiments.axes import axis_controller
    from rampc.experiments.config import ScenarioConfig

    cfg = ScenarioConfig()
    l1 = dataclasses.replace(cfg.l1, z=dataclasses.replace(cfg.l1.z, adaptation_gain=1.0))
    ctrl = axis_controller("z", cfg.dt, l1)
    ratio = {r: check_bounds(ctrl, runs=4, steps=400, r_max=r, rng=np.random.default_rng(0)).to_dict()[
        "max_ratio_prediction_error_12"] for r in (3.0, 3e4, 3e5)}
    assert ratio[3.0] < 1e-3  # on the domain: holds, by far
    assert ratio[3e5] > 1.0  # far outside: violated
    assert 5.0 < ratio[3e5] / ratio[3e4] < 20.0  # growing linearly with r (the bound is constant in r)


def test_analyze_reports_x0_and_both_gains(capsys) -> None:
    import json

    from rampc.cli.main import main

    assert main(["analyze", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["axes"]
    assert d["z"]["x0"] == [1.2, 0.0] and d["x"]["x0"] == [0.0, 0.0]
    for a in ("x", "y", "z"):
        assert d[a]["adaptation_gain"] == 0.02 and "bounds_paper_gain" in d[a] and "proved" in d[a]["bounds_note"]
    # the initial-state term of (11) enters (16) (through ‖x̂‖): starting at 1.2 m gives a larger bound than at 0
    from rampc.experiments.analysis import analyze
    from rampc.experiments.config import ScenarioConfig

    at0 = analyze(ScenarioConfig(), x0={"z": (0.0, 0.0)})["axes"]["z"]["bounds"]["ideal_deviation_terms"]
    assert d["z"]["bounds"]["ideal_deviation_terms"]["parametric"] > at0["parametric"]

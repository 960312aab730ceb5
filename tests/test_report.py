"""The report's verdicts are derived from its numbers, and its figures do not mislead."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from rampc.experiments.claims import departures, evaluate_claims, paper_variant
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.schema import validate_summary

FIXTURE = Path(__file__).parent / "data" / "summary_quick.json"  # a recorded `rampc reproduce --quick` summary


@pytest.fixture()
def summary() -> dict:
    return json.loads(FIXTURE.read_text())


def _verdicts(s: dict) -> dict[str, str]:
    return {k: v["verdict"] for k, v in evaluate_claims(s).items()}


def test_recorded_verdicts_follow_from_the_recorded_numbers(summary: dict) -> None:
    validate_summary(summary)
    assert _verdicts(summary) == {k: summary["claims"][k]["verdict"] for k in ("P1", "P2", "P3", "P4", "P5")}


def _set_e(s: dict, traj: str, ctrl: str, value: float, key: str = "tracking") -> None:
    cell = s[key][traj][ctrl]
    cell["mean_position_error_m"] = value
    cell["per_seed"] = [value] * len(cell["per_seed"])


def test_changing_a_number_flips_each_verdict(summary: dict) -> None:
    base = _verdicts(summary)
    assert base["P1"] == "reproduced" and base["P2"] == "not reproduced"
    s = copy.deepcopy(summary)  # P1: AMPC better on two trajectories → 4 of 6
    for t in ("circle", "helix"):
        _set_e(s, t, "ampc", 0.5 * s["tracking"][t]["rampc"]["mean_position_error_m"])
    assert _verdicts(s)["P1"] != "reproduced"
    s = copy.deepcopy(summary)  # P1 with the spread: better by the mean but on only half the seeds
    for t in s["tracking"]:
        r = s["tracking"][t]["rampc"]["per_seed"]
        s["tracking"][t]["ampc"]["per_seed"] = [r[0] - 1e-3] + [x + 1e-3 for x in r[1:]]
    assert _verdicts(s)["P1"] == "partly"
    s = copy.deepcopy(summary)  # P2: AMPC within 10 % of RAMPC everywhere → similar
    for t in s["tracking"]:
        _set_e(s, t, "ampc", 1.1 * s["tracking"][t]["rampc"]["mean_position_error_m"])
    assert _verdicts(s)["P2"] == "reproduced"
    s = copy.deepcopy(summary)  # P3: one RAMPC collision
    s["obstacle"]["rampc"].update(collisions=1, collision_rate=1 / 3)
    assert _verdicts(s)["P3"] == "partly"
    s["obstacle"]["rampc"].update(collisions=3, collision_rate=1.0)
    assert _verdicts(s)["P3"] == "not reproduced"
    s = copy.deepcopy(summary)  # P4: a bound (16) as small as the step deviation
    for a in "xyz":
        s["gamma_characterization"]["theory_ideal_deviation_16"][a] = 2.0 * max(
            s["gamma_characterization"]["step_deviation"][a]["observed_max"])
    assert _verdicts(s)["P4"] == "not reproduced"
    s = copy.deepcopy(summary)  # P5: the non-adaptive MPC does not degrade
    for t in s["tracking_disturbed"]:
        _set_e(s, t, "mpc_no_l1", s["tracking"][t]["mpc_no_l1"]["mean_position_error_m"], "tracking_disturbed")
    assert _verdicts(s)["P5"] == "not reproduced"


def test_each_verdict_at_its_boundary(summary: dict) -> None:
    """The verdicts at the edges the first test does not reach: P3 when neither controller collides (RAMPC
    avoiding the obstacle shows nothing then), P4 when (16) is far above the step deviation on one axis only,
    P5 when the MPC without ℓ1 degrades more than RAMPC but by less than the factor 2 (and by more)."""
    s = copy.deepcopy(summary)  # P3: no collision at all
    s["obstacle"]["ampc"].update(collisions=0, collision_rate=0.0)
    assert _verdicts(s)["P3"] == "not reproduced"
    s = copy.deepcopy(summary)  # P4: far on x only
    gc = s["gamma_characterization"]
    for a in "yz":
        gc["theory_ideal_deviation_16"][a] = 2.0 * max(gc["step_deviation"][a]["observed_max"])
    assert _verdicts(s)["P4"] == "partly"
    for factor, verdict in ((1.5, "not reproduced"), (2.5, "reproduced")):
        s = copy.deepcopy(summary)  # P5: the MPC without ℓ1 degrades `factor` × as much as RAMPC
        for t in s["tracking_disturbed"]:
            deg = _e_of(s, "tracking_disturbed", t, "rampc") / _e_of(s, "tracking", t, "rampc")
            _set_e(s, t, "mpc_no_l1", factor * deg * _e_of(s, "tracking", t, "mpc_no_l1"), "tracking_disturbed")
        assert _verdicts(s)["P5"] == verdict, factor


def _e_of(s: dict, key: str, traj: str, ctrl: str) -> float:
    return float(s[key][traj][ctrl]["mean_position_error_m"])


def test_report_prints_the_derived_verdicts(summary: dict, tmp_path: Path) -> None:
    from rampc.reports.markdown import write_report

    s = copy.deepcopy(summary)
    s["obstacle"]["rampc"].update(collisions=2, collision_rate=2 / 3)
    s["claims"].update(evaluate_claims(s))
    text = write_report(ScenarioConfig(), tmp_path, s).read_text()
    p3 = next(line for line in text.splitlines() if line.startswith("| P3 |"))
    assert "**partly**" in p3 and "RAMPC collides in 2 of 3 seeds" in p3
    assert "Where this run departs from the paper" in text
    assert "The paper variant beside this run" in text


def test_departures_follow_the_config() -> None:
    ours = {d["what"]: d["ours"] for d in departures(ScenarioConfig())}
    paper = {d["what"]: d["ours"] for d in departures(paper_variant(ScenarioConfig()))}
    assert ours["adaptation gain of the law (4)"].startswith("0.02")
    assert paper["adaptation gain of the law (4)"] == "1"
    assert paper["filter C(z) at start"] == "zero initial state"
    assert paper["terminal ingredients of the tube MPC"] == "none"
    assert "step responses" in paper["Γ (the tube's W)"]

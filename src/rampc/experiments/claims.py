"""The paper's claims as data, each decided from the measured numbers of ``summary.json``; the departures of
this simulation from the paper, generated from the effective configuration; the paper-faithful variant.

Every verdict is a pure function of the summary (``evaluate_claims``): changing a number changes the verdict,
and the report only prints what this module decided. Verdicts: ``reproduced``, ``partly``, ``not reproduced``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rampc.experiments.config import ScenarioConfig

REPRODUCED, PARTLY, NOT = "reproduced", "partly", "not reproduced"
SIMILAR_BAND = 1.25  # "similar" e: AMPC/RAMPC within [1/1.25, 1.25]
PAIRED_FRACTION = 0.8  # a trajectory counts for "RAMPC better" when RAMPC wins on ≥ 80 % of the paired seeds
CONSERVATIVE_FACTOR = 10.0  # "far more conservative": (16) ≥ 10 × the step-response deviation
DEGRADATION_FACTOR = 2.0  # the ℓ1 layer's benefit: the non-adaptive MPC degrades ≥ 2 × more than RAMPC


def _e(cell: dict[str, Any]) -> float:
    return float(cell["mean_position_error_m"])


def _paired_fraction(tr: dict[str, Any], a: str, b: str) -> float | None:
    pa, pb = tr[a].get("per_seed"), tr[b].get("per_seed")
    if not pa or not pb or len(pa) != len(pb):
        return None
    return float(np.mean(np.asarray(pa) < np.asarray(pb)))


def claim_p1(s: dict[str, Any]) -> dict[str, Any]:
    tr = s["tracking"]
    rows: dict[str, dict[str, Any]] = {}
    for t, row in tr.items():
        frac = _paired_fraction(row, "rampc", "ampc")
        wins = _e(row["rampc"]) < _e(row["ampc"]) and (frac is None or frac >= PAIRED_FRACTION)
        rows[t] = {"rampc_e_m": _e(row["rampc"]), "ampc_e_m": _e(row["ampc"]),
                   "rampc_better_seed_fraction": frac, "rampc_better": bool(wins)}
    n = sum(bool(r["rampc_better"]) for r in rows.values())
    by_mean = sum(bool(r["rampc_e_m"] < r["ampc_e_m"]) for r in rows.values())
    need = 5 if len(rows) == 6 else int(np.ceil(5 / 6 * len(rows)))
    verdict = REPRODUCED if n >= need else (PARTLY if by_mean >= need or n >= need / 2 else NOT)
    reason = "" if verdict == REPRODUCED else (
        f"RAMPC has the smaller mean e on {by_mean} and wins on ≥ {PAIRED_FRACTION:.0%} of the seeds on {n} of "
        f"{len(rows)} trajectories")
    return {"statement": "RAMPC achieves a smaller e than AMPC on 5 of 6 trajectories",
            "measured": {"trajectories": rows, "rampc_better_count": n, "of": len(rows),
                         "paired_fraction_required": PAIRED_FRACTION},
            "verdict": verdict, "reason": reason}


def claim_p2(s: dict[str, Any]) -> dict[str, Any]:
    tr = s["tracking"]
    ratio = {t: _e(row["ampc"]) / _e(row["rampc"]) for t, row in tr.items()}
    inside = [t for t, r in ratio.items() if 1 / SIMILAR_BAND <= r <= SIMILAR_BAND]
    need = 5 if len(ratio) == 6 else int(np.ceil(5 / 6 * len(ratio)))
    verdict = REPRODUCED if len(inside) >= need else (PARTLY if len(inside) >= need / 2 else NOT)
    lo, hi = min(ratio.values()), max(ratio.values())
    reason = "" if verdict == REPRODUCED else (
        f"AMPC's e is {lo:.2f}–{hi:.2f}× RAMPC's (similar: within [{1 / SIMILAR_BAND:.2f}, {SIMILAR_BAND}]) on "
        f"{len(ratio) - len(inside)} of {len(ratio)} trajectories. Measured cause (docs/quadrotor.md, the plant's "
        "dynamics removed one by one): the command delay, the attitude lag and the lag of C(z) make the nominal "
        "MPC's outer feedback (x_0 = measurement) oscillate; with an almost ideal plant the two are equal")
    return {"statement": "RAMPC and AMPC track with similar accuracy (RAMPC slightly better)",
            "measured": {"ampc_over_rampc_e": ratio, "band": [1 / SIMILAR_BAND, SIMILAR_BAND],
                         "within_band": inside},
            "verdict": verdict, "reason": reason}


def claim_p3(s: dict[str, Any]) -> dict[str, Any]:
    ob = s["obstacle"]
    r, a = ob["rampc"], ob["ampc"]
    if r["collisions"] == 0 and a["collisions"] > 0:
        verdict, reason = REPRODUCED, ""
    elif r["collision_rate"] < a["collision_rate"]:
        verdict, reason = PARTLY, f"RAMPC collides in {r['collisions']} of {r['seeds']} seeds (fewer than AMPC)"
    else:
        verdict = NOT
        reason = (f"RAMPC collides in {r['collisions']}/{r['seeds']} seeds, AMPC in {a['collisions']}/{a['seeds']}")
    return {"statement": "AMPC collides with the obstacle, RAMPC avoids it",
            "measured": {"rampc_collisions": r["collisions"], "ampc_collisions": a["collisions"], "seeds": r["seeds"],
                         "rampc_min_clearance_m": r["min_clearance_m"], "ampc_min_clearance_m": a["min_clearance_m"]},
            "verdict": verdict, "reason": reason}


def claim_p4(s: dict[str, Any]) -> dict[str, Any]:
    gc = s.get("gamma_characterization") or {}
    theory = gc.get("theory_ideal_deviation_16") or {}
    step = gc.get("step_deviation") or {}
    ratios = {}
    for a, bound in theory.items():
        if a in step and np.isfinite(bound):
            dev = float(max(step[a]["observed_max"]))
            ratios[a] = float(bound) / dev if dev > 0 else float("inf")
    if not ratios:
        return {"statement": "the bound (16) is far more conservative than the step-response model error",
                "measured": {}, "verdict": NOT, "reason": "no step responses or no (16) bound in this run"}
    far = [a for a, r in ratios.items() if r >= CONSERVATIVE_FACTOR]
    verdict = REPRODUCED if len(far) == len(ratios) else (PARTLY if far else NOT)
    reason = "" if verdict == REPRODUCED else (
        f"(16) is below {CONSERVATIVE_FACTOR:g} × the step deviation on {sorted(set(ratios) - set(far))}")
    return {"statement": "the bound (16) is far more conservative than the step-response model error",
            "measured": {"bound_over_step_deviation": ratios, "factor_required": CONSERVATIVE_FACTOR},
            "verdict": verdict, "reason": reason}


def claim_p5(s: dict[str, Any]) -> dict[str, Any]:
    dis = s.get("tracking_disturbed") or {}
    rows = {}
    for t, row in dis.items():
        nom = s["tracking"][t]
        rows[t] = {"rampc_degradation": _e(row["rampc"]) / _e(nom["rampc"]),
                   "mpc_no_l1_degradation": _e(row["mpc_no_l1"]) / _e(nom["mpc_no_l1"])}
    if not rows:
        return {"statement": "the ℓ1 layer keeps the accuracy under model error (mass, wind)", "measured": {},
                "verdict": NOT, "reason": "no disturbed runs in this configuration"}
    ok = [t for t, r in rows.items() if r["mpc_no_l1_degradation"] >= DEGRADATION_FACTOR * r["rampc_degradation"]]
    verdict = REPRODUCED if len(ok) == len(rows) else (PARTLY if ok else NOT)
    reason = "" if verdict == REPRODUCED else (
        f"the non-adaptive MPC degrades less than {DEGRADATION_FACTOR:g} × RAMPC's degradation on "
        f"{sorted(set(rows) - set(ok))}")
    return {"statement": "the ℓ1 layer keeps the accuracy under model error (mass, wind): RAMPC degrades far less "
                         "from nominal to disturbed than the same MPC without ℓ1",
            "measured": {"degradation_e_disturbed_over_nominal": rows, "factor_required": DEGRADATION_FACTOR},
            "verdict": verdict, "reason": reason}


CLAIMS = {"P1": claim_p1, "P2": claim_p2, "P3": claim_p3, "P4": claim_p4, "P5": claim_p5}


def evaluate_claims(s: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Every claim of :data:`CLAIMS` decided from the summary ``s``."""
    return {k: f(s) for k, f in CLAIMS.items()}


# ---------------------------------------------------------------------------- departures and the paper variant
PAPER_GAIN = 1.0


def paper_variant(cfg: ScenarioConfig) -> ScenarioConfig:
    """The paper-faithful variant: adaptation gain 1 (law (4)), Γ from step responses, the filter C(z) starting at
    zero, no terminal ingredients ((20)–(21)); everything else as ``cfg``."""
    l1 = cfg.l1
    l1 = dataclasses.replace(l1, x=dataclasses.replace(l1.x, adaptation_gain=PAPER_GAIN),
                             y=dataclasses.replace(l1.y, adaptation_gain=PAPER_GAIN),
                             z=dataclasses.replace(l1.z, adaptation_gain=PAPER_GAIN), filter_start="zero")
    return cfg.replace(l1=l1, gamma=dataclasses.replace(cfg.gamma, method="step"),
                       mpc=dataclasses.replace(cfg.mpc, terminal_set="none"))


VARIANTS = ("ours", "paper")


def variant_config(cfg: ScenarioConfig, variant: str) -> ScenarioConfig:
    if variant == "paper":
        return paper_variant(cfg)
    return cfg


def departures(cfg: ScenarioConfig) -> list[dict[str, str]]:
    """What this run does differently from the paper, from the effective configuration."""
    gains = sorted({cfg.l1.axis(a).adaptation_gain for a in "xyz"})
    p = cfg.plant
    rows = [
        {"what": "adaptation gain of the law (4)", "paper": "1",
         "ours": ", ".join(f"{g:g}" for g in gains) + ("" if gains == [PAPER_GAIN] else
                                                       " (gain 1 chatters with the simulated attitude lag and "
                                                       "command delay: docs/quadrotor.md)")},
        {"what": "Γ (the tube's W)", "paper": "from step responses (max |x − x_id|)",
         "ours": ("one-step residuals of smooth excitations" if cfg.gamma.method == "residual" else
                  "from step responses") + f", margin × {cfg.gamma.margin:g}"},
        {"what": "filter C(z) at start", "paper": "zero initial state",
         "ours": "zero initial state" if cfg.l1.filter_start == "zero" else
         "equilibrium of holding the start position (no start-up kick)"},
        {"what": "terminal ingredients of the tube MPC", "paper": "none ((20)–(21))",
         "ours": "none" if cfg.mpc.terminal_set == "none" else
         f"artificial steady state, offset cost, invariant set for tracking (λ = {cfg.mpc.terminal_lambda:g})"},
    ]
    if cfg.plant_model == "rotorpy":
        rows.append({"what": "plant", "paper": "Parrot Bebop 2 in a motion-capture arena",
                     "ours": f"rotorpy's multirotor ({cfg.rotorpy.vehicle}) behind rampc's nominal-mass autopilot"})
    else:
        rows.append({"what": "plant", "paper": "Parrot Bebop 2 in a motion-capture arena",
                     "ours": f"simulated quadrotor: {p.command_delay_s * 1e3:g} ms command delay, attitude lag "
                             f"τ = {p.attitude_time_constant_s:g} s, {p.position_noise_std_m * 1e3:g} mm position "
                             "noise, drag, wind (docs/quadrotor.md)"})
    rows += [
        {"what": "tracking trajectories", "paper": "six (Fig. 2; not in the text)",
         "ours": f"our six: {', '.join(cfg.tracking.trajectories)} ({cfg.tracking.duration_s:g} s each)"},
        {"what": "repetitions", "paper": "one flight per trajectory and controller",
         "ours": f"{cfg.tracking.seeds} seeds per trajectory × controller (noise, turbulence, start offset ≤ "
                 f"{cfg.tracking.initial_offset_m:g} m), {cfg.obstacle.seeds} seeds for the obstacle"},
    ]
    return rows

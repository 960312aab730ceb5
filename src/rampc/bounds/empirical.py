"""Empirical model-error sets Γ for the ℓ1-controlled system ("Lessons learned" of the paper).

* ``deviation_box``: the paper's characterisation — apply steps to the ℓ1-controlled system, run the ideal
  model (15) from the same state with the same reference, take the largest deviation per state component.
  This bounds ``‖x − x_id‖`` (an accumulated error, comparable with (16)).
* ``residual_box``: the one-step model residual ``γ(k) = x(k+1) − A_m x(k) − b_m k_g r(k)`` of (17): the
  disturbance the tube MPC's set Z must absorb (W = Γ), per state component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rampc._checked import checked
from rampc.errors import ConfigurationError
from rampc.linear.lti import Array


@dataclass(frozen=True)
class GammaBox:
    """A symmetric box: ``half_widths`` (per state component) = ``margin`` × the observed maximum.

    Parameters
    ----------
    half_widths : ndarray, shape (n,)
        The box.
    observed_max : ndarray, shape (n,)
        The largest observed magnitude per component.
    margin : float
        The factor applied.
    samples : int
        The number of samples observed.
    """

    half_widths: Array
    observed_max: Array
    margin: float
    samples: int

    def to_dict(self) -> dict[str, object]:
        """The box as plain lists (for JSON)."""
        return {"half_widths": self.half_widths.tolist(), "observed_max": self.observed_max.tolist(),
                "margin": self.margin, "samples": self.samples}


def _check_runs(x_runs: list[Array], r_runs: list[Array], A: Array, B: Array, where: str) -> None:
    """As many state runs as reference runs, at least one, each ``x`` of shape (T+1, n) and its ``r`` (T, m)."""
    if not x_runs or len(x_runs) != len(r_runs):
        raise ConfigurationError(f"{where}: need as many state runs as reference runs, at least one; got "
                                 f"{len(x_runs)} and {len(r_runs)}")
    n, m = A.shape[0], B.shape[1]
    for i, (x, r) in enumerate(zip(x_runs, r_runs, strict=True)):
        if x.ndim != 2 or x.shape[1] != n or x.shape[0] < 2 or r.ndim != 2 or r.shape != (x.shape[0] - 1, m):
            raise ConfigurationError(f"{where}: run {i} must have x of shape (T+1, {n}) with T ≥ 1 and r of shape "
                                     f"(T, {m}); got {x.shape} and {r.shape}")


def _box(values: Array, margin: float) -> GammaBox:
    if margin < 1.0:
        raise ConfigurationError(f"margin must be ≥ 1; got {margin}")
    v = np.abs(np.asarray(values, dtype=float))
    if v.ndim != 2 or v.shape[0] == 0:
        raise ConfigurationError(f"need a non-empty (samples, states) array; got shape {v.shape}")
    mx = v.max(axis=0)
    return GammaBox(margin * mx, mx, float(margin), int(v.shape[0]))


def required_samples(components: int, epsilon: float, beta: float) -> int:
    """Samples n with ``components · (1 − ε)^n ≤ β`` (see :func:`coverage_statement`)."""
    if not (0 < epsilon < 1 and 0 < beta < 1 and components >= 1):
        raise ConfigurationError(f"need 0 < ε < 1, 0 < β < 1, components ≥ 1; got {epsilon}, {beta}, {components}")
    return int(np.ceil(np.log(beta / components) / np.log1p(-epsilon)))


@checked()
def coverage_statement(samples: int, components: int, epsilon: float) -> dict[str, object]:
    """What a max-based box of ``samples`` residuals says about a new residual (the scenario approach).

    Each component's half-width ``h_j = max_k |γ_j(k)|`` is the solution of a scenario program with one
    decision variable, so if the samples are independent and identically distributed, the probability that a
    new ``|γ_j|`` exceeds ``h_j`` is ``> ε`` with probability at most ``(1 − ε)^n`` (Campi & Garatti 2008,
    Theorem 1 with d = 1). By the union bound over the ``c`` components: with confidence at least
    ``1 − c(1 − ε)^n``, a new residual leaves the box with probability at most ``c·ε``. A margin ≥ 1 only
    enlarges the box. Closed-loop residuals are correlated in time and depend on the operating condition, so
    the i.i.d. premise is an idealisation: the run-time monitor (:class:`~rampc.closed_loop.GammaMonitor`)
    measures the actual exceedance rate.

    Parameters
    ----------
    samples : int
        The number n of residual samples per component.
    components : int
        The number c of components of the box.
    epsilon : float
        The violation level ε.

    Returns
    -------
    dict
        ``samples``, ``components``, ``epsilon``, ``violation_probability_bound`` (c·ε), ``confidence``, a
        ``statement`` and its ``reference``.
    """
    if not (0 < epsilon < 1 and components >= 1 and samples >= 1):
        raise ConfigurationError(f"coverage_statement: need samples ≥ 1, components ≥ 1 and 0 < ε < 1; got "
                                 f"{samples}, {components}, {epsilon}")
    beta = float(min(1.0, components * (1.0 - epsilon) ** samples))
    return {
        "samples": int(samples), "components": int(components), "epsilon": float(epsilon),
        "violation_probability_bound": float(min(1.0, components * epsilon)), "confidence": 1.0 - beta,
        "statement": (f"if the {samples} samples are i.i.d.: with confidence ≥ 1 − {beta:.2e}, a new one-step "
                      f"residual leaves Γ with probability ≤ {min(1.0, components * epsilon):.3g}"),
        "reference": "scenario approach, Campi & Garatti (2008), d = 1 per component, union bound",
    }


def residuals(x: Array, r: Array, A: Array, B: Array) -> Array:
    """``γ(k) = x(k+1) − A x(k) − B r(k)`` for a trajectory ``x`` (T+1, n) under inputs ``r`` (T, m)."""
    return x[1:] - x[:-1] @ A.T - r @ B.T


@checked(shapes={"A": "n n", "B": "n m"})
def residual_box(x_runs: list[Array], r_runs: list[Array], A: Array, B: Array, margin: float) -> GammaBox:
    """The box of the one-step residuals ``γ(k) = x(k+1) − A x(k) − B r(k)`` of (17) over runs.

    Parameters
    ----------
    x_runs : list of ndarray, each (T+1, n)
        The measured states of each run.
    r_runs : list of ndarray, each (T, m)
        The references applied.
    A, B : ndarray
        The ideal model ``(A_m, b_m k_g)``.
    margin : float
        The factor on the observed maximum.

    Returns
    -------
    GammaBox
        The box.
    """
    _check_runs(x_runs, r_runs, A, B, "residual_box")
    return _box(np.vstack([residuals(x, r, A, B) for x, r in zip(x_runs, r_runs, strict=True)]), margin)


def fraction_outside(values: Array, half_widths: Array) -> Array:
    """Per component, the fraction of samples with ``|value| > half_width``."""
    return np.mean(np.abs(values) > np.asarray(half_widths)[None, :], axis=0)


def ideal_response(x0: Array, r: Array, A: Array, B: Array) -> Array:
    """The ideal model (15) from ``x0`` under ``r``: (T+1, n)."""
    out = np.empty((r.shape[0] + 1, x0.size))
    out[0] = x0
    for k in range(r.shape[0]):
        out[k + 1] = A @ out[k] + B @ r[k]
    return out


@checked(shapes={"A": "n n", "B": "n m"})
def deviation_box(x_runs: list[Array], r_runs: list[Array], A: Array, B: Array, margin: float) -> GammaBox:
    """The paper's step method: the box of ``x − x_id`` over runs, ``x_id`` the ideal model (15) from the same start.

    Parameters
    ----------
    x_runs : list of ndarray, each (T+1, n)
        The measured states of each run.
    r_runs : list of ndarray, each (T, m)
        The references applied.
    A, B : ndarray
        The ideal model ``(A_m, b_m k_g)``.
    margin : float
        The factor on the observed maximum.

    Returns
    -------
    GammaBox
        The box.
    """
    _check_runs(x_runs, r_runs, A, B, "deviation_box")
    devs = [x - ideal_response(x[0], r, A, B) for x, r in zip(x_runs, r_runs, strict=True)]
    return _box(np.vstack(devs), margin)

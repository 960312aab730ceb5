from __future__ import annotations

import decimal
import itertools
from fractions import Fraction

import numpy as np
import pytest

from conftest import impulse_response as _impulse
from conftest import l1_of_impulse as _l1
from conftest import make_controller
from rampc.adaptive.controller import input_to_state
from rampc.bounds import h1_transfer, l1_bounds, prediction_error_bound
from rampc.bounds.montecarlo import check_bounds
from rampc.errors import DesignConditionError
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


def _series(g2: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """The impulse response of G2(z) G1(z) (first G1), by convolution of the responses: (T, p2, m1)."""
    T = g1.shape[0]
    out = np.zeros((T, g2.shape[1], g1.shape[2]))
    for k in range(T):
        out[k] = np.einsum("jab,jbc->ac", g2[: k + 1], g1[k::-1])
    return out


@pytest.mark.parametrize("observed", [None, 0.013])
def test_the_bounds_equal_the_papers_formulas_on_brute_force_norms(observed: float | None) -> None:
    """(11), (12), (13) and (16) as the paper states them, each ℓ1 norm a brute-force sum of an impulse response
    made here (convolutions of H = (zI − A_m)⁻¹b_m, C(z), 1 − C(z) and H1), P of (12) solved by scipy, k_g, ρ_max,
    L_θ, L_ξ and ‖x_in‖ computed here; w, μ, R ≠ I and x0 ≠ 0 so that each constant shows. ‖x̂‖ ≤ (11) + (13) +
    ‖x̃‖ is the library's stated choice for the ‖x̂‖ of (16), and its reference term ‖H k_g (C − 1)‖ the one the
    proof derives (the theorem's statement writes ‖H(1 − C k_g)‖)."""
    import scipy.linalg as sla

    from rampc.bounds import h1_transfer

    ctrl = make_controller()
    A, b, c = ctrl.model.A, ctrl.model.b_m, ctrl.model.c_m
    A_m = A - np.outer(b, ctrl.k_m)
    n, T = b.size, 3000
    k_g = 1.0 / (c @ np.linalg.solve(np.eye(n) - A_m, b))
    lo, hi = ctrl.params.lower, ctrl.params.upper
    L_theta = float(np.sum(np.maximum(np.abs(lo[:n]), np.abs(hi[:n]))))
    L_xi = float(max(abs(lo[n]), abs(hi[n])))
    rho_max = 4.0 * float(np.sum(np.maximum(lo**2, hi**2)))  # 4 max ‖ρ‖² over the box (its corners)
    w, mu, R, x0, r_max = 0.7, 1.3, np.diag([2.0, 0.5]), np.array([0.4, -0.2]), 2.0

    F = ctrl.filter
    gH = _impulse(A_m, b[:, None], np.eye(n), np.zeros((n, 1)), T)
    gC = _impulse(F.A, F.B, F.C, F.D, T)
    one = np.zeros((T, 1, 1))
    one[0] = 1.0
    H1, _ = h1_transfer(ctrl)
    gH1 = _impulse(H1.A, H1.B, H1.C, H1.D, T)
    assert np.abs(gH[-1]).max() < 1e-30 and np.abs(gC[-1]).max() < 1e-30 and np.abs(gH1[-1]).max() < 1e-30
    nC, nG = _l1(gC), _l1(_series(gH, one - gC))
    nHC, nHCm1, nHH1 = _l1(_series(gH, gC)), _l1(_series(gH, gC - one)), _l1(_series(gH, gH1))
    lam_t, lam_x = nG * L_theta, nG * L_xi  # (6)
    P = sla.solve_discrete_lyapunov(A_m.T, R + np.eye(n))  # P = A_mᵀ P A_m + R + I
    xt12 = np.sqrt(np.expm1(w * rho_max) / (mu * np.linalg.eigvalsh(P).min()))  # (12)
    xt = xt12 if observed is None else observed
    x_in = max(np.abs(np.linalg.matrix_power(A_m, k) @ x0).max() for k in range(T))
    ref11 = (abs(k_g) * nHC * r_max + nG * L_xi + x_in) / (1.0 - lam_t)  # (11)
    dev13 = nC / (1.0 - lam_t) * xt  # (13)
    xhat = ref11 + dev13 + xt
    dev16 = abs(k_g) * nHCm1 * r_max + nHH1 * xt + lam_t * (xhat + xt) + lam_x  # (16)

    rep = l1_bounds(ctrl, r_max, x0=x0, w=w, mu=mu, R=R, observed_prediction_error=observed)
    close = {"rel": 1e-7}
    assert rep.prediction_error == pytest.approx(xt12, **close)
    assert rep.lambda_theta == pytest.approx(lam_t, **close)
    assert rep.lambda_xi == pytest.approx(lam_x, **close)
    assert rep.reference_system_bound == pytest.approx(ref11, **close)
    assert rep.reference_deviation == pytest.approx(dev13, **close)
    assert rep.predictor_bound == pytest.approx(xhat, **close)
    assert rep.ideal_deviation == pytest.approx(dev16, **close)
    t = rep.ideal_deviation_terms
    for got, want in ((t.reference, abs(k_g) * nHCm1 * r_max), (t.prediction, nHH1 * xt),
                      (t.parametric, lam_t * (xhat + xt)), (t.disturbance, lam_x)):
        assert got == pytest.approx(want, **close)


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


def test_gamma_boxes_are_the_largest_magnitudes_of_the_residual_17_and_of_the_step_deviation() -> None:
    """``residual_box``: margin × max_k |x(k+1) − A x(k) − B r(k)| per component; ``deviation_box``: margin ×
    max_k |x(k) − x_id(k)|, x_id the ideal model (15) from the same start; both written out here on a
    non-symmetric A over two runs whose largest residual and deviation are negative (a box from signed values, or
    from Aᵀ, differs)."""
    from rampc.bounds.empirical import deviation_box, residual_box

    rng = np.random.default_rng(11)
    A, B = np.array([[0.9, 0.2], [-0.1, 0.8]]), np.array([[0.1], [0.3]])
    xs, rs = [], []
    for run in range(2):
        T = 40
        r = rng.uniform(-1, 1, (T, 1))
        g = rng.uniform(-0.05, 0.05, (T, 2))
        g[17 + run] = [-0.4, -0.3] if run == 0 else [0.02, -0.35]
        x = np.empty((T + 1, 2))
        x[0] = rng.uniform(-1, 1, 2)
        for k in range(T):
            x[k + 1] = A @ x[k] + B @ r[k] + g[k]
        xs.append(x)
        rs.append(r)
    box = residual_box(xs, rs, A, B, 1.5)
    np.testing.assert_allclose(box.observed_max, [0.4, 0.35], rtol=1e-12)
    np.testing.assert_allclose(box.half_widths, [0.6, 0.525], rtol=1e-12)
    assert box.samples == 80 and box.margin == 1.5
    dev = []
    for x, r in zip(xs, rs, strict=True):
        xi = x[0].copy()
        for k in range(r.shape[0] + 1):
            dev.append(x[k] - xi)
            if k < r.shape[0]:
                xi = A @ xi + B @ r[k]
    dev = np.array(dev)
    want = np.abs(dev).max(axis=0)
    assert np.all(np.abs(dev.min(axis=0)) == want)  # the largest deviations are negative
    dbox = deviation_box(xs, rs, A, B, 1.2)
    np.testing.assert_allclose(dbox.observed_max, want, rtol=1e-12)
    np.testing.assert_allclose(dbox.half_widths, 1.2 * want, rtol=1e-12)


def _exact_p(A_m: np.ndarray, Q: np.ndarray) -> list[list[Fraction]]:
    """The exact solution of ``P = A_mᵀ P A_m + Q`` for the floats given (rational arithmetic: the Kronecker
    system ``(I − A_mᵀ ⊗ A_mᵀ) vec P = vec Q`` by Gaussian elimination in fractions)."""
    n = A_m.shape[0]
    A = [[Fraction(float(v)) for v in row] for row in A_m]
    N = n * n
    M = [[Fraction(int(r == c)) for c in range(N)] + [Fraction(float(Q[r // n, r % n]))] for r in range(N)]
    for r in range(N):  # row (i, j) of vec P: P_ij − Σ_kl A_ki P_kl A_lj = Q_ij
        i, j = divmod(r, n)
        for c in range(N):
            k, m = divmod(c, n)
            M[r][c] -= A[k][i] * A[m][j]
    for c in range(N):
        piv = next(r for r in range(c, N) if M[r][c] != 0)
        M[c], M[piv] = M[piv], M[c]
        for r in range(N):
            if r != c and M[r][c] != 0:
                f = M[r][c] / M[c][c]
                M[r] = [a - f * b for a, b in zip(M[r], M[c], strict=True)]
    return [[M[i * n + j][N] / M[i * n + j][i * n + j] for j in range(n)] for i in range(n)]


def _det(M: list[list[Fraction]]) -> Fraction:
    if len(M) == 1:
        return M[0][0]
    return sum(((-1) ** j * M[0][j] * _det([row[:j] + row[j + 1:] for row in M[1:]]) for j in range(len(M))),
               Fraction(0))


def _at_least(P: list[list[Fraction]], lam: float) -> bool:
    """Whether ``λmin(P) ≥ lam`` exactly: ``P − lam I`` positive semidefinite (every principal minor ≥ 0)."""
    n = len(P)
    S = [[P[i][j] - (Fraction(lam) if i == j else 0) for j in range(n)] for i in range(n)]
    return all(_det([[S[i][j] for j in idx] for i in idx]) >= 0
               for k in range(1, n + 1) for idx in itertools.combinations(range(n), k))


def test_lambda_min_of_12_is_a_lower_bound_for_the_exact_lyapunov_solution() -> None:
    """(12) divides by λmin(P) of the exact ``P = A_mᵀ P A_m + R + I``. λmin of scipy's P exceeded the exact value
    for far-from-normal A_m (checked here in rational arithmetic), which makes (12) too small; the certified lower
    bound (from the residual of scipy's P) never exceeds it, and for the paper's axes it is within 1e-10 of the
    computed value (2e-12 for x)."""
    from rampc.bounds import lyapunov_lambda_min
    from rampc.design.quadrotor import L1Config, axis_controllers

    for c in axis_controllers(0.02, L1Config()).values():
        A_m, Q = c.design.A_m, 2.0 * np.eye(c.model.n)
        lower, computed = lyapunov_lambda_min(A_m, Q)
        assert _at_least(_exact_p(A_m, Q), lower)
        assert computed * (1 - 1e-10) <= lower <= computed
    rng = np.random.default_rng(51)
    old_above = from_residual = from_q = refused = 0
    for _ in range(150):
        n = int(rng.integers(2, 4))
        T = np.triu(rng.normal(0, 10 ** rng.uniform(0, 3), (n, n)), 1)
        T[np.diag_indices(n)] = (1 - 10 ** rng.uniform(-6, -1)) * rng.uniform(0.2, 1, n) * rng.choice([-1, 1], n)
        U, _ = np.linalg.qr(rng.normal(size=(n, n)))
        A_m = U @ T @ U.T
        R = rng.normal(size=(n, n))
        Q = np.eye(n) + R @ R.T * rng.uniform(0, 3)
        try:
            lower, computed = lyapunov_lambda_min(A_m, Q)
        except DesignConditionError:  # neither P̂'s residual nor the ℓ1 tail certificate proves A_m Schur in doubles
            refused += 1
            continue
        P = _exact_p(A_m, Q)
        assert _at_least(P, lower), (A_m.tolist(), Q.tolist(), lower, computed)
        q_min = np.linalg.eigvalsh(Q).min()
        assert lower >= q_min * (1 - 1e-12)  # P ⪰ Q: never below λmin(Q)
        from_residual += lower > q_min
        from_q += lower <= q_min
        old_above += not _at_least(P, computed)
    assert old_above > 0  # the uncertified value was above the exact λmin(P) for some of these
    assert from_residual > 50 and from_q > 5  # both routes taken
    assert refused < 30


def _exact_sup(A: np.ndarray, x0: np.ndarray, steps: int) -> Fraction:
    """``max_{k < steps} ‖A^k x0‖∞`` in 60-digit decimal arithmetic (the floats given converted exactly; the
    rounding of 1000s of steps stays below 1e-55 relative)."""
    with decimal.localcontext() as ctx:
        ctx.prec = 60
        M = [[decimal.Decimal(float(v)) for v in row] for row in A]
        x = [decimal.Decimal(float(v)) for v in x0]
        best = decimal.Decimal(0)
        for _ in range(steps):
            best = max(best, max(abs(v) for v in x))
            x = [sum((M[i][j] * x[j] for j in range(len(x))), decimal.Decimal(0)) for i in range(len(x))]
    return Fraction(best)


def test_the_free_response_term_of_11_is_an_upper_bound_with_no_cut_off() -> None:
    """‖x_in‖ℓ∞ of (11) is ``sup_k ‖A_m^k x0‖∞``. It was the largest state before the first one below 1e-12 of it:
    for ``A = [[0.9, 1e13], [0, 0.9]]`` and an x0 whose first step cancels to 8e-14, that loop stopped at 1.0,
    while the response grows again to 3.138 (``0.9^k (k − 1)``). The certified iteration (the ℓ1 tail certificate's
    P-norm bounds everything after it) returns 3.138, above the exact supremum by < 1e-12 relative; so it does for
    the paper's x axis, random far-from-normal matrices and x0 = 0."""
    from rampc.bounds import free_response_sup
    from rampc.design.quadrotor import L1Config, axis_controllers

    A, x0 = np.array([[0.9, 1e13], [0.0, 0.9]]), np.array([1.0, -0.9e-13])
    exact = _exact_sup(A, x0, 400)  # the terms after 400 are below 0.9^400 · 400 < 1e-15
    got = free_response_sup(A, x0)
    assert exact * (1 - Fraction(1, 10**50)) <= Fraction(got) <= exact * (1 + Fraction(1, 10**12))
    assert float(exact) == pytest.approx(3.1381059609, rel=1e-10)
    c = axis_controllers(0.02, L1Config())["x"]
    x0 = np.array([0.4, -0.2])
    exact = _exact_sup(c.design.A_m, x0, 1500)
    got = Fraction(free_response_sup(c.design.A_m, x0))
    assert exact * (1 - Fraction(1, 10**50)) <= got <= exact * (1 + Fraction(1, 10**12))
    assert free_response_sup(c.design.A_m, np.zeros(2)) == 0.0
    rng = np.random.default_rng(11)
    for _ in range(20):
        T = np.triu(rng.normal(0, 30, (2, 2)), 1)
        T[np.diag_indices(2)] = rng.uniform(-0.95, 0.95, 2)
        U, _ = np.linalg.qr(rng.normal(size=(2, 2)))
        A, x0 = U @ T @ U.T, rng.normal(size=2)
        got = free_response_sup(A, x0)
        exact = _exact_sup(A, x0, 800)  # spectral radius ≤ 0.95: the rest is below the largest state by far
        assert exact * (1 - Fraction(1, 10**50)) <= Fraction(got) <= exact * (1 + Fraction(1, 10**9)), A.tolist()


def test_bounds_refuse_an_initial_state_of_the_wrong_size_and_a_negative_observed_norm() -> None:
    """(numpy's matmul ValueError escaped before, and negative observed norms were used)"""
    from rampc.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match="x0"):
        l1_bounds(make_controller(), 1.0, x0=[1.0, 2.0, 3.0])
    # an observed norm below 0 gave negative "bounds" (13) and (16)
    for name in ("observed_prediction_error", "observed_predictor_norm"):
        with pytest.raises(ConfigurationError, match=rf"{name} is a norm of a run, ≥ 0; got -1\.0"):
            l1_bounds(make_controller(), 1.0, **{name: -1.0})


def test_condition_6_is_tested_on_an_upper_bound_of_lambda_theta() -> None:
    """λθ = ‖G‖ℓ1 L_θ and λξ = ‖G‖ℓ1 L_ξ of (6), computed in floats, are rounded upwards: not below the exact
    product of the certified ‖G‖ℓ1 (its upper end) and the box's L_θ, L_ξ (here in rational arithmetic)."""
    from rampc.design.quadrotor import L1Config, axis_controllers

    for c in axis_controllers(0.02, L1Config()).values():
        d, box = c.design, c.params
        L_theta = sum((max(abs(Fraction(float(a))), abs(Fraction(float(b))))
                       for a, b in zip(box.theta_min, box.theta_max, strict=True)), Fraction(0))
        L_xi = max(abs(Fraction(box.xi_min)), abs(Fraction(box.xi_max)))
        assert Fraction(d.lambda_theta) >= Fraction(d.norm_G.upper) * L_theta
        assert Fraction(d.lambda_xi) >= Fraction(d.norm_G.upper) * L_xi
        assert d.lambda_theta <= d.norm_G.upper * box.L_theta * (1 + 1e-15)

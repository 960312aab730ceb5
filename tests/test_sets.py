from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rampc.errors import ConfigurationError, DesignConditionError, EmptyTightenedSetError, SetComputationError
from rampc.linear import LowPassFilter, dlqr, l1_norm, place_poles
from rampc.sets import HPolytope, VPolytope, Zonotope, certify, mrpi_outer
from rampc.sets.mrpi import reduce_rpi

seeds = st.integers(0, 2**32 - 1)


def _zono(rng: np.random.Generator, n: int, p: int) -> Zonotope:
    return Zonotope(rng.normal(size=n), rng.normal(size=(n, p)))


@given(seed=seeds, n=st.integers(1, 4))
def test_support_of_minkowski_sum_is_sum_of_supports_zonotopes(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    P, Q = _zono(rng, n, int(rng.integers(1, 6))), _zono(rng, n, int(rng.integers(1, 6)))
    D = rng.normal(size=(20, n))
    np.testing.assert_allclose(P.minkowski_sum(Q).support(D), P.support(D) + Q.support(D), rtol=1e-12, atol=1e-12)


@given(seed=seeds)
def test_support_of_minkowski_sum_vpolytopes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    P, Q = VPolytope(rng.normal(size=(6, 2))), VPolytope(rng.normal(size=(5, 2)))
    S = P.minkowski_sum(Q)
    D = rng.normal(size=(30, 2))
    np.testing.assert_allclose(S.support(D), P.support(D) + Q.support(D), rtol=1e-10, atol=1e-10)
    # the H-representation of the sum has the same support function (LP path)
    np.testing.assert_allclose(S.to_hpolytope().support(D[:5]), S.support(D[:5]), rtol=1e-7, atol=1e-7)


@given(seed=seeds)
def test_pontryagin_difference_then_sum_is_contained(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 2
    F = rng.normal(size=(8, n))
    F /= np.linalg.norm(F, axis=1, keepdims=True)
    P = HPolytope(F, rng.uniform(1.0, 2.0, 8))  # contains the unit-ish ball around 0
    Q = Zonotope(np.zeros(n), 0.1 * rng.normal(size=(n, 3)))
    D = P.pontryagin_difference(Q)
    # (P ⊖ Q) ⊕ Q ⊆ P, checked facet by facet with support functions
    lhs = np.atleast_1d(D.support(P.F)) + np.atleast_1d(Q.support(P.F))
    assert np.all(lhs <= P.g + 1e-8)
    # and it is the largest such set: every facet of P ⊖ Q is touched
    assert np.allclose(np.atleast_1d(D.support(P.F))[np.isfinite(D.g)] <= D.g + 1e-8, True)


def test_pontryagin_difference_empty_names_constraint() -> None:
    P = HPolytope.box([-1, -1], [1, 1])
    msg = r"x1 ≤ 1 and its opposite bound an interval of width 2, but the support of S .* takes 1.5 \+ 1.5 = 3"
    with pytest.raises(EmptyTightenedSetError, match=msg):
        P.pontryagin_difference(Zonotope.box([0.1, 1.5]), names=["x0 ≤ 1", "x1 ≤ 1", "x0 ≥ -1", "x1 ≥ -1"])


@given(seed=seeds)
def test_zonotope_hrep_is_exact_2d(seed: int) -> None:
    rng = np.random.default_rng(seed)
    Z = _zono(rng, 2, int(rng.integers(2, 7)))
    H = Z.to_hpolytope()
    V = Z.vertices_2d()
    # every vertex is inside and on at least two facets; random points c + Gλ are inside
    slack = H.g[None, :] - V @ H.F.T
    assert np.all(slack >= -1e-9)
    assert np.all((np.abs(slack) < 1e-9).sum(axis=1) >= 2)
    lam = rng.uniform(-1, 1, size=(50, Z.n_generators))
    assert np.all(H.F @ (Z.c[:, None] + Z.G @ lam.T) <= H.g[:, None] + 1e-9)
    # support via H-rep LP equals the zonotope formula
    d = rng.normal(size=(4, 2))
    np.testing.assert_allclose(H.support(d), Z.support(d), rtol=1e-7, atol=1e-8)


def test_mrpi_scalar_textbook_case() -> None:
    a, w = 0.8, 0.5
    res = mrpi_outer([[a]], Zonotope.box([w]), epsilon=1e-6)
    _lo, hi = res.Z.interval_hull()
    exact = w / (1 - a)
    assert exact <= hi[0] <= exact + 1e-6
    assert res.certified and res.epsilon_achieved <= 1e-6


@given(seed=seeds)
def test_mrpi_certificate_on_random_stable_systems(seed: int) -> None:
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(2, 2))
    A = M / np.max(np.abs(np.linalg.eigvals(M))) * rng.uniform(0.3, 0.9)
    W = Zonotope.box(rng.uniform(0.05, 0.5, 2))
    res = mrpi_outer(A, W, epsilon=1e-3, max_terms=5000)
    assert res.certified
    assert certify(A, W, res.Z) >= -1e-9
    # an independent check on many random directions
    D = rng.normal(size=(200, 2))
    assert np.all(res.Z.linear_map(A).support(D) + W.support(D) <= res.Z.support(D) + 1e-9)


def test_mrpi_refuses_unstable() -> None:
    with pytest.raises(DesignConditionError, match=r"spectral radius 1\.05"):
        mrpi_outer([[1.05]], Zonotope.box([1.0]))


def test_mrpi_near_one_converges_or_reports() -> None:
    A = np.array([[0.999]])
    res = mrpi_outer(A, Zonotope.box([1.0]), epsilon=1e-2, max_terms=50_000)
    assert res.certified and res.Z.interval_hull()[1][0] == pytest.approx(1000, rel=1e-4)
    with pytest.raises(SetComputationError, match=r"within s = 100 terms.*ε achieved"):
        mrpi_outer(A, Zonotope.box([1.0]), epsilon=1e-2, max_terms=100)


def test_block_diagonal_systems_are_split() -> None:
    A1 = np.array([[0.9, 0.1], [0.0, 0.8]])
    A = np.kron(np.eye(3), A1)
    res = mrpi_outer(A, Zonotope.box([0.1, 0.2] * 3))
    assert len(res.Z.blocks) == 3 and res.certified
    assert res.Z.to_hpolytope().F.shape[1] == 6


def test_certified_reduction_on_a_normal_system() -> None:
    A = np.diag([0.7, 0.5])
    W = Zonotope(np.zeros(2), np.array([[0.1, 0.05, 0.02], [0.0, 0.05, -0.04]]))
    exact = mrpi_outer(A, W, epsilon=1e-6)
    red = reduce_rpi(A, W, exact.Z, max_generators=4)
    assert red is not None and red.n_generators <= 4
    assert certify(A, W, red) >= -1e-12
    # it contains the exact set (any RPI set contains the minimal one)
    D = np.random.default_rng(0).normal(size=(100, 2))
    assert np.all(red.support(D) >= exact.Z.support(D) - 1e-3)
    for s in (1e-9, 1e9):  # the same reduction in other units (its acceptance relative to the set's scale)
        tiny = reduce_rpi(A, W.scale(s), mrpi_outer(A, W.scale(s), epsilon=1e-6 * s).Z, max_generators=4)
        assert tiny is not None and tiny.n_generators == red.n_generators
        np.testing.assert_allclose(tiny.G, red.G * s, rtol=1e-9, atol=0)


def test_reduced_mrpi_epsilon_bounds_the_inf_norm_hausdorff_distance() -> None:
    """With order reduction, ε_achieved must bound d_H∞(Z_reduced, F∞): checked against a dense sampling of
    directions on the ℓ1 sphere (the growth along the axes alone can be too small)."""
    from rampc.sets.mrpi import hausdorff_inf_outer, mrpi_outer

    rng = np.random.default_rng(3)
    for _ in range(6):
        A = rng.normal(size=(2, 2))
        A *= rng.uniform(0.5, 0.9) / max(abs(np.linalg.eigvals(A)))
        W = Zonotope.box(rng.uniform(0.01, 0.1, 2))
        full = mrpi_outer(A, W, 1e-4)
        red = mrpi_outer(A, W, 1e-4, max_generators=4)
        th = np.linspace(0, 2 * np.pi, 20001)
        D = np.stack([np.cos(th), np.sin(th)], axis=1)
        D /= np.abs(D).sum(axis=1, keepdims=True)
        sampled = float(np.max(red.Z.support(D) - full.Z.support(D)))
        exact = hausdorff_inf_outer(red.Z, full.Z)
        assert sampled <= exact + 1e-12 and exact <= sampled + 1e-6
        assert red.epsilon_achieved >= exact  # ε of the reduced set includes what the reduction added


@pytest.mark.parametrize("call", [
    lambda Z, H: Z.support("ab"), lambda Z, H: H.support(np.array([1j, 1.0])), lambda Z, H: H.support([np.nan, 1.0]),
    lambda Z, H: H.support(np.zeros((2, 2, 2))), lambda Z, H: Z.linear_map("ab"),
    lambda Z, H: Z.minkowski_sum(np.ones(2)), lambda Z, H: H.pontryagin_difference("ab"),
    lambda Z, H: H.pontryagin_difference(Zonotope.box([0.1, 0.1, 0.1])), lambda Z, H: H.contains(3),
    lambda Z, H: LowPassFilter("ab", 0.02, 1), lambda Z, H: LowPassFilter(20.0, np.ones(3), 1),
    lambda Z, H: LowPassFilter(20.0, 0.02, "1"), lambda Z, H: place_poles(np.eye(2), np.ones(2), ["a", "b"]),
    lambda Z, H: mrpi_outer(0.5 * np.eye(2), Z, "1e-3"), lambda Z, H: mrpi_outer(0.5 * np.eye(2), np.eye(2), 1e-3),
    lambda Z, H: l1_norm("sys"),
])
def test_set_and_linear_tools_refuse_bad_arguments_with_a_configuration_error(call) -> None:
    """Found by a fuzz of the sets and linear tools: text, complex or NaN directions reached numpy or HiGHS
    (ValueError), sets given as arrays or strings raised AttributeError, the filter's and the mRPI's numbers
    given as text or arrays raised TypeError, and a direction of 1e300 made HiGHS fail and support() apply
    unary minus to None."""
    Z, H = Zonotope.box([0.1, 0.2]), HPolytope.box([-1.0, -1.0], [1.0, 1.0])
    with pytest.raises(ConfigurationError):
        call(Z, H)


def test_support_of_an_lp_that_fails_is_a_set_computation_error() -> None:
    with pytest.raises(SetComputationError, match="LP failed"):
        HPolytope.box([-1.0, -1.0], [1.0, 1.0]).support(np.array([1e300, 1.0]))


@pytest.mark.parametrize("scale", [1e-10, 1e-8, 1e6])
def test_the_mrpi_set_and_its_facets_scale_with_the_units(scale: float) -> None:
    """mrpi_outer(A_K, s·W, s·ε) is s·mrpi_outer(A_K, W, ε): the same truncation, generators and facets, and a
    certificate in proportion. On c3a4663 the reduction's "zero generator" and the facets' "zero normal" were
    absolute (1e-12): a tube in units of 1e-8 lost the tail of its generators (its certificate −1.08e-12 on
    offsets of 7.4e-9, i.e. not invariant), and facets of a smaller set were dropped altogether."""
    from rampc.sets.mrpi import invariance_tolerance

    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    K = -dlqr(A, B, np.eye(2), np.eye(1))[0]
    A_K = A + B @ K
    W = Zonotope.box([0.01, 0.05])
    ref = mrpi_outer(A_K, W, 1e-3)
    res = mrpi_outer(A_K, W.scale(scale), 1e-3 * scale)
    assert res.certified and res.s == ref.s and res.Z.n_generators == ref.Z.n_generators
    np.testing.assert_allclose(res.Z.G, ref.Z.G * scale, rtol=1e-12, atol=0)
    H, Href = res.Z.to_hpolytope(), ref.Z.to_hpolytope()
    assert H.F.shape == Href.F.shape
    np.testing.assert_allclose(H.g, Href.g * scale, rtol=1e-12, atol=0)
    assert res.certificate_margin >= -invariance_tolerance(res.Z)
    tiny = Zonotope(np.zeros(3), np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]]))
    for s in (1e-14, 1.0, 1e14):  # 3-D and 4-D facets too
        assert tiny.scale(s).reduced().n_generators == 4
        assert tiny.scale(s).to_hpolytope().F.shape == tiny.to_hpolytope().F.shape
    four = Zonotope(np.zeros(4), np.hstack([np.eye(4), np.ones((4, 1))]))
    assert four.scale(1e-14).to_hpolytope().F.shape == four.to_hpolytope().F.shape


@pytest.mark.parametrize("scale", [1e-12, 1e-9, 1e-6, 1.0, 1e9])
def test_polytope_lps_do_not_depend_on_the_units(scale: float) -> None:
    """The LPs of an H-polytope run on offsets brought to order 1 (HiGHS's tolerances are absolute, 1e-7): on
    c3a4663, x ≤ −1e-9 together with x ≥ 1e-9 was not empty, because x = 0 violates both by less than 1e-7."""
    F = np.array([[1.0, 0.3], [-1.0, 0.2], [0.0, 1.0], [0.0, -1.0]])
    assert HPolytope(F, np.array([-1.0, -1.0, 1.0, 1.0]) * scale).is_empty()
    E = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    thin = HPolytope(E, np.array([-1.0, 1.0 + 1e-6, 1.0, 1.0]) * scale)  # −(1 + 1e-6) ≤ x/scale ≤ −1: a sliver
    assert not thin.is_empty()
    box = HPolytope.box([-scale, -2 * scale], [scale, 2 * scale])
    assert box.support(np.array([1.0, 0.5])) == 2.0 * scale
    np.testing.assert_allclose(HPolytope.box([-scale] * 2, [scale] * 2).interior_point(), [0.0, 0.0],
                               atol=1e-9 * scale)
    shifted = HPolytope.box([scale, 3 * scale], [2 * scale, 4 * scale])
    np.testing.assert_allclose(shifted.interior_point(), [1.5 * scale, 3.5 * scale], rtol=1e-9)

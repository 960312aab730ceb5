"""The construction's fast paths against plain reference computations written here.

The tube MPC's construction (mRPI set, certificate, H-representation, the tube's paired facets, tightening) was
made faster by batching and vectorising (issue 8); each piece is compared with the textbook form of the same
computation, on random data including the cases the fast path treats specially (duplicate rows, zero rows,
coupled blocks). ``paired_rows`` keeps its row-by-row rule (the tube's 816 rows no longer go through it) and is
pinned to a transcription of that rule.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.sparse.csgraph import connected_components

from rampc import _blas
from rampc.sets import HPolytope, Zonotope, certify, mrpi_outer
from rampc.sets.mrpi import components, support_by_pattern
from rampc.sets.polytope import paired_rows


def _mrpi_reference(A: np.ndarray, G: np.ndarray, eps: float) -> tuple[int, float, np.ndarray]:
    """Raković et al. 2005 term by term: the first s with α(s)/(1 − α(s))·M(s) ≤ ε; Z's generators."""
    Wz = Zonotope(np.zeros(A.shape[0]), G)
    H = Wz.to_hpolytope()
    gens, Ai, s = [G], np.eye(A.shape[0]), 1
    while True:
        Ai = A @ Ai
        alpha = max(np.abs(f @ Ai @ G).sum() / gi for f, gi in zip(H.F, H.g, strict=True))
        M = np.abs(np.hstack(gens)).sum(axis=1).max()
        if alpha < 1 and alpha / (1 - alpha) * M <= eps:
            return s, alpha, np.hstack(gens) / (1 - alpha)
        gens.append(Ai @ G)
        s += 1


@pytest.mark.parametrize("seed", range(40))
def test_mrpi_batches_equal_the_term_by_term_recursion(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3))  # (in 3-D the set's facets grow as p²: the certificate's limit, not tested here)
    A = rng.normal(size=(n, n))
    A *= rng.uniform(0.2, 0.9) / max(abs(np.linalg.eigvals(A)))
    G = np.diag(rng.uniform(0.01, 1.0, n)) if seed % 2 else rng.normal(size=(n, n + 1))
    eps = float(rng.choice([1e-2, 1e-3]))
    s, alpha, Gz = _mrpi_reference(A, G, eps)
    res = mrpi_outer(A, Zonotope(np.zeros(n), G), eps)
    assert res.s == s
    assert res.alpha == pytest.approx(alpha, rel=1e-12)
    D = rng.normal(size=(50, n))
    ref = Zonotope(np.zeros(n), Gz).support(D)
    assert np.allclose(res.Z.support(D), ref, rtol=1e-12, atol=1e-14)
    assert res.certified


def test_mrpi_of_coupled_and_separate_blocks_agree() -> None:
    """A block-diagonal system split into blocks gives the same set as each block alone."""
    A1 = np.array([[0.9, 0.1], [-0.2, 0.7]])
    A2 = np.array([[0.5]])
    A = np.zeros((3, 3))
    A[:2, :2], A[2:, 2:] = A1, A2
    W = Zonotope.box([0.1, 0.2, 0.3])
    res = mrpi_outer(A, W, 1e-4)
    r1 = mrpi_outer(A1, Zonotope.box([0.1, 0.2]), 1e-4)
    r2 = mrpi_outer(A2, Zonotope.box([0.3]), 1e-4)
    E = np.vstack([np.eye(3), -np.eye(3), np.ones((1, 3))])
    h = np.atleast_1d(res.Z.support(E))
    h12 = np.atleast_1d(r1.Z.support(E[:, :2])) + np.atleast_1d(r2.Z.support(E[:, 2:]))
    assert np.allclose(h, h12, rtol=1e-12)


@pytest.mark.parametrize("seed", range(20))
def test_support_by_pattern_equals_the_dense_support(seed: int) -> None:
    rng = np.random.default_rng(seed)
    parts = [Zonotope(rng.normal(size=k), rng.normal(size=(k, int(rng.integers(1, 6))))) for k in (1, 2, 3)]
    Z = Zonotope.product(parts)
    D = rng.normal(size=(30, Z.dim)) * (rng.random((30, Z.dim)) < 0.5)
    dense = D @ Z.c + np.abs(D @ Z.G).sum(axis=1)
    assert np.allclose(support_by_pattern(D, Z.c, Z.G), dense, rtol=1e-13, atol=1e-13)
    # identical blocks (twins share their product) with the same rows: the same values on both, bit for bit, and
    # each what its block alone gives (centred: the centre's term is 0 in both)
    P = Zonotope(np.zeros(2), parts[1].G)
    Z2 = Zonotope.product([P, P, P, parts[0]])
    E, E2 = rng.normal(size=(12, 2)), rng.normal(size=(12, 2))  # the third block's rows differ: not a twin
    D2 = np.zeros((37, 7))
    D2[:12, :2], D2[12:24, 2:4], D2[24:36, 4:6], D2[36, 6] = E, E, E2, 1.0
    got = support_by_pattern(D2, Z2.c, Z2.G)
    alone = support_by_pattern(E, P.c, P.G)
    assert got[:12].tobytes() == got[12:24].tobytes() == alone.tobytes()
    assert got[24:36].tobytes() == support_by_pattern(E2, P.c, P.G).tobytes()
    assert np.allclose(got, D2 @ Z2.c + np.abs(D2 @ Z2.G).sum(axis=1), rtol=1e-13, atol=1e-13)


def test_certify_matches_the_dense_certificate_with_coupling() -> None:
    rng = np.random.default_rng(3)
    A = np.diag([0.5, 0.6, 0.7, 0.8])
    A[0, 3] = 1e-3  # a coupling between the blocks: the certificate must see it
    W = Zonotope.box([0.01, 0.02, 0.01, 0.02])
    Z = Zonotope.product([Zonotope(np.zeros(2), rng.normal(size=(2, 5)) * 0.1) for _ in range(2)])
    H = Z.to_hpolytope()
    dense = float(np.min(H.g - np.atleast_1d(Z.linear_map(A).support(H.F)) - np.atleast_1d(W.support(H.F))))
    assert certify(A, W, Z) == pytest.approx(dense, rel=1e-12, abs=1e-15)


def _paired_reference(F: np.ndarray, g: np.ndarray, tol: float = 1e-12):
    """Row by row: a row not yet taken keeps its place and takes the last row with the opposite normal."""
    m = F.shape[0]
    scale = np.maximum(np.abs(F).max(axis=1, initial=0.0), 1e-300)
    Fn = F / scale[:, None]
    key = {tuple((np.round(r, 12) + 0.0).tolist()): i for i, r in enumerate(Fn)}
    used = np.zeros(m, dtype=bool)
    rows, lo, up = [], [], []
    for i in range(m):
        if used[i]:
            continue
        used[i] = True
        j = key.get(tuple((np.round(-Fn[i], 12) + 0.0).tolist()))
        if j is not None and not used[j] and float(np.max(np.abs(Fn[j] + Fn[i]))) <= tol:
            used[j] = True
            rows.append(F[i]), up.append(g[i]), lo.append(-g[j] * scale[i] / scale[j])
        else:
            rows.append(F[i]), up.append(g[i]), lo.append(-np.inf)
    return np.array(rows).reshape(-1, F.shape[1]), np.array(lo), np.array(up)


@pytest.mark.parametrize("seed", range(60))
def test_paired_rows_equal_the_row_by_row_pairing(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m, n = int(rng.integers(0, 16)), int(rng.integers(1, 4))
    if seed % 3 == 0:  # duplicates and zero rows: the sequential rule decides
        F = rng.integers(-2, 3, size=(m, n)).astype(float) * rng.choice([1.0, 0.5, 3.0], size=(m, 1))
    else:  # distinct normals, some negated copies at another scale
        F = rng.normal(size=(m, n))
        k = int(rng.integers(0, m + 1))
        F[:k] = -F[rng.permutation(m)[:k]] * rng.choice([1.0, 2.0], size=(k, 1))
    g = rng.normal(size=m)
    for got, ref in zip(paired_rows(F, g), _paired_reference(F, g), strict=True):
        assert got.shape == ref.shape and np.array_equal(got, ref)


@pytest.mark.parametrize("seed", range(30))
def test_is_empty_agrees_with_the_lp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 4))
    m = int(rng.integers(1, 8))
    P = HPolytope(rng.normal(size=(m, n)), rng.normal(size=m))
    res = linprog(np.zeros(n), A_ub=P.F, b_ub=P.g, bounds=[(None, None)] * n, method="highs")
    assert P.is_empty() == (res.status == 2)


def test_is_empty_of_boxes() -> None:
    box = HPolytope.box([1.0, 2.0], [3.0, 2.5])  # the origin is outside; its centre is a witness
    assert not box.is_empty()
    empty = HPolytope(np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0]))  # x ≤ −1 and x ≥ 1
    assert empty.is_empty()


def test_components_number_like_scipy() -> None:
    rng = np.random.default_rng(0)
    for t in range(400):
        n = int(rng.integers(1, 10 if t < 300 else 40))
        P = rng.random((n, n)) < rng.uniform(0, 0.4 if t < 300 else 0.05)
        if t % 4 == 0:  # a path through a random order of the nodes (as many label rounds as nodes)
            perm = rng.permutation(n)
            P[perm[:-1], perm[1:]] = True
        k, lab = connected_components(P, directed=False)
        ref = [np.flatnonzero(lab == i) for i in range(k)]
        got = components(P)
        assert len(got) == len(ref) and all(np.array_equal(a, b) for a, b in zip(got, ref, strict=True))


def _reduced_reference(G: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Zonotope.reduced's generators written out: the canonical sign, groups of equal rounded directions in
    sorted order, each group's generators summed by bincount in column order."""
    norms = np.linalg.norm(G, axis=0)
    keep = norms > tol * max(1.0, float(np.abs(G).max(initial=0)))
    U = G[:, keep] / norms[keep]
    idx = np.argmax(np.abs(U) > 1e-9, axis=0)
    U = U * np.sign(U[idx, np.arange(U.shape[1])])
    keys = [tuple(col) for col in np.round(U, 10).T]
    groups = sorted(set(keys))
    inv = np.array([groups.index(k) for k in keys], dtype=np.intp)
    S = U * norms[keep]
    return np.stack([np.bincount(inv, weights=S[r], minlength=len(groups)) for r in range(G.shape[0])])


@pytest.mark.parametrize("seed", range(3))
def test_reduced_equals_the_grouped_sums_bit_for_bit(seed: int) -> None:
    """With and without parallel generators (the set without any takes a shortcut: its generators in the
    groups' order, −0.0 turned into 0.0 as the sums do)."""
    rng = np.random.default_rng(seed)
    for t in range(300):
        n, p = int(rng.integers(1, 4)), int(rng.integers(1, 25))
        G = rng.normal(size=(n, p)) * (rng.random((n, p)) > 0.3)
        G[G == 0] = -0.0 if t % 2 else 0.0
        if t % 3 == 0 and p > 1:  # parallel pairs
            G[:, -1] = -2.5 * G[:, 0]
        if not np.any(np.linalg.norm(G, axis=0) > 1e-12 * max(1.0, float(np.abs(G).max()))):
            continue
        ref = _reduced_reference(G)
        got = Zonotope(np.zeros(n), G).reduced().G
        assert got.shape == ref.shape and got.tobytes() == ref.tobytes()


def test_reduced_is_remembered_and_exact() -> None:
    rng = np.random.default_rng(1)
    G = rng.normal(size=(2, 4))
    Z = Zonotope(np.zeros(2), np.hstack([G, -2.0 * G[:, :1], np.zeros((2, 1))]))
    R = Z.reduced()
    assert R.n_generators == 4 and R.reduced() is R
    D = rng.normal(size=(20, 2))
    assert np.allclose(R.support(D), Z.support(D), rtol=1e-13)
    P = Zonotope.product([R, Zonotope.box([0.5]).reduced()])
    assert P.reduced() is P
    fresh = Zonotope(P.c, P.G, P.blocks)  # the same data without the mark: the same facets
    assert np.array_equal(P.to_hpolytope().F, fresh.to_hpolytope().F)
    assert np.array_equal(P.to_hpolytope().g, fresh.to_hpolytope().g)


def test_blas_limit_inside_the_constructors_and_restored() -> None:
    tpc = pytest.importorskip("threadpoolctl")
    ctl = tpc.ThreadpoolController()
    blas = [i for i in ctl.info() if i["user_api"] == "blas"]
    if not blas:
        pytest.skip("no BLAS found by threadpoolctl")
    before = [i["num_threads"] for i in blas]
    seen = []

    @_blas.one_blas_thread
    def probe() -> None:
        seen.extend(i["num_threads"] for i in tpc.ThreadpoolController().info() if i["user_api"] == "blas")

    probe()
    assert seen and all(t == 1 for t in seen)
    assert [i["num_threads"] for i in tpc.ThreadpoolController().info() if i["user_api"] == "blas"] == before
    os.environ["RAMPC_BLAS_THREADS"] = "0"
    try:
        seen.clear()
        probe()
        assert seen == before
    finally:
        del os.environ["RAMPC_BLAS_THREADS"]


@pytest.mark.parametrize("seed", range(20))
def test_paired_facets_are_the_paired_rows_of_the_hrep(seed: int) -> None:
    """Zonotope.paired_facets (used for the tube's rows x − x_0 ∈ Z) equals pairing its H-representation."""
    rng = np.random.default_rng(seed)
    dims = rng.integers(1, 4, size=int(rng.integers(1, 4)))
    parts = [Zonotope(rng.normal(size=k), rng.normal(size=(k, int(rng.integers(k, 6))))) for k in dims]
    Z = Zonotope.product(parts) if len(parts) > 1 else parts[0]
    H = Z.to_hpolytope()
    F_ref, lo_ref, up_ref = paired_rows(H.F, H.g)
    F, lo, up = Z.paired_facets()
    assert np.array_equal(F, F_ref) and np.array_equal(up, up_ref)
    assert np.allclose(lo, lo_ref, rtol=1e-15, atol=0)  # −g·s/s there, −g here
    x = rng.normal(size=(200, Z.dim)) * 3
    inside_h = np.all(x @ H.F.T <= H.g, axis=1)
    inside_p = np.all((x @ F.T <= up) & (x @ F.T >= lo), axis=1)
    assert np.array_equal(inside_h, inside_p)


@pytest.mark.parametrize("bad", ["two", "-1", "1.5"])
def test_bad_blas_thread_setting_is_refused_by_name(bad: str, monkeypatch: pytest.MonkeyPatch) -> None:
    from rampc.errors import ConfigurationError

    monkeypatch.setenv("RAMPC_BLAS_THREADS", bad)
    with pytest.raises(ConfigurationError, match="RAMPC_BLAS_THREADS"):
        mrpi_outer(np.array([[0.5]]), Zonotope.box([0.1]))


def test_blas_limit_restored_after_concurrent_constructions() -> None:
    """Constructors in several threads at once: the pool is limited while any runs and restored after all."""
    import threading

    tpc = pytest.importorskip("threadpoolctl")
    ctl = tpc.ThreadpoolController()
    if not [i for i in ctl.info() if i["user_api"] == "blas"]:
        pytest.skip("no BLAS found by threadpoolctl")

    def threads() -> list[int]:
        return [i["num_threads"] for i in tpc.ThreadpoolController().info() if i["user_api"] == "blas"]

    before = threads()
    inside: list[list[int]] = []
    errors: list[BaseException] = []
    gate = threading.Barrier(4)

    @_blas.one_blas_thread
    def work() -> None:
        gate.wait(timeout=30)
        inside.append(threads())
        mrpi_outer(np.array([[0.5, 0.1], [0.0, 0.6]]), Zonotope.box([0.1, 0.2]), 1e-3)

    def run() -> None:
        try:
            for _ in range(5):
                work()
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    ts = [threading.Thread(target=run) for _ in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(timeout=120)
    assert not errors
    assert inside and all(all(n == 1 for n in v) for v in inside)
    assert threads() == before


def test_blas_limit_restored_by_a_thread_other_than_the_one_that_set_it() -> None:
    """The interleaving behind a rare failure of the test above, made deterministic: thread A sets the limit and
    stays alive, thread B is the last one out and restores it. threadpoolctl (≥ 3.7) ignores a pool change from
    any thread but the one that first set a limit, so a restore through its limiter did nothing here and the
    pool stayed at one thread. Afterwards the caller's own threadpoolctl limits must still work."""
    import threading

    tpc = pytest.importorskip("threadpoolctl")
    if not [i for i in tpc.ThreadpoolController().info() if i["user_api"] == "blas"]:
        pytest.skip("no BLAS found by threadpoolctl")

    def threads() -> list[int]:
        return [i["num_threads"] for i in tpc.ThreadpoolController().info() if i["user_api"] == "blas"]

    before = threads()
    if max(before) < 2:
        pytest.skip("the BLAS pool has one thread already: a lost restore could not be seen")
    a_in, b_in, a_out, done = (threading.Event() for _ in range(4))
    seen: dict[str, list[int]] = {}

    def a() -> None:
        with _blas.blas_threads_limited():
            a_in.set()
            b_in.wait(10)
        a_out.set()
        done.wait(10)  # A stays alive while B restores

    def b() -> None:
        a_in.wait(10)
        with _blas.blas_threads_limited():
            b_in.set()
            a_out.wait(10)
            seen["inside"] = threads()
        seen["after"] = threads()

    ta, tb = threading.Thread(target=a), threading.Thread(target=b)
    ta.start()
    tb.start()
    tb.join(30)
    try:
        assert seen["inside"] == [1] * len(before)
        assert seen["after"] == before
        with tpc.threadpool_limits(limits=1, user_api="blas"):  # the caller's limits are not blocked by ours
            assert threads() == [1] * len(before)
        assert threads() == before
    finally:
        done.set()
        ta.join(30)


def test_bad_blas_thread_setting_on_the_command_line_exits_2_before_any_work(
    tmp_path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from rampc.cli.main import main

    monkeypatch.setenv("RAMPC_BLAS_THREADS", "two")
    out = tmp_path / "run"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [err[0]] and "RAMPC_BLAS_THREADS" in err[0] and "'two'" in err[0]
    assert not out.exists()  # nothing written


@pytest.mark.parametrize("seed", range(20))
def test_the_facet_rows_of_w_give_the_alpha_of_its_h_representation(seed: int) -> None:
    """The mRPI recursion's rows of W (in 2-D its generators turned by 90°, unreduced: parallel, repeated and zero
    generators kept) give α(s) = max_i h_{A^s W}(f_i)/g_i equal to the exact H-representation's."""
    from rampc.sets.mrpi import _facets_of

    rng = np.random.default_rng(seed)
    n = 1 + seed % 2
    G = rng.normal(size=(n, int(rng.integers(n, 5))))
    G = np.hstack([G, -2.5 * G[:, :1], np.zeros((n, 1)), G[:, -1:]])  # parallel, zero and repeated generators
    W = Zonotope(np.zeros(n), G)
    F, g = _facets_of(W)
    H = Zonotope(np.zeros(n), G).to_hpolytope()
    assert np.allclose(g, W.support(F), rtol=1e-13)  # every row is a valid inequality of W, tight
    for _ in range(5):
        As = rng.normal(size=(n, n))
        AW = W.linear_map(As)
        a_rows = np.max(np.atleast_1d(AW.support(F)) / g)
        a_hrep = np.max(np.atleast_1d(AW.support(H.F)) / H.g)
        assert a_rows == pytest.approx(a_hrep, rel=1e-12)


def test_a_degenerate_or_off_centre_w_is_refused_as_before() -> None:
    from rampc.errors import ConfigurationError, SetComputationError

    A = np.array([[0.5, 0.1], [0.0, 0.4]])
    with pytest.raises(SetComputationError, match="degenerate"):  # parallel generators: a segment
        mrpi_outer(A, Zonotope(np.zeros(2), np.array([[1.0, -2.0], [0.5, -1.0]])))
    with pytest.raises(SetComputationError, match="degenerate"):  # one generator
        mrpi_outer(A, Zonotope(np.zeros(2), np.array([[1.0, 0.0], [0.5, 0.0]])))
    with pytest.raises(ConfigurationError, match="interior"):  # the origin outside W
        mrpi_outer(A, Zonotope(np.array([3.0, 0.0]), np.eye(2)))


def test_blocks_are_valid_is_the_partition_rule() -> None:
    """A zonotope's blocks are used when they partition the coordinates and no generator has non-zeros in two
    blocks; checked against the rule written out generator by generator."""

    def rule(Z: Zonotope) -> bool:
        flat = [i for b in Z.blocks for i in b]
        if sorted(flat) != list(range(Z.dim)):
            return False
        owner = {i: k for k, b in enumerate(Z.blocks) for i in b}
        return all(len({owner[i] for i in np.flatnonzero(Z.G[:, j])}) <= 1 for j in range(Z.n_generators))

    rng = np.random.default_rng(3)
    seen = {True: 0, False: 0}
    for _ in range(3000):
        n, p = int(rng.integers(1, 6)), int(rng.integers(0, 7))
        G = rng.normal(size=(n, p)) * (rng.random((n, p)) < 0.4)
        perm = rng.permutation(n)
        cuts = sorted(rng.choice(np.arange(1, n), size=int(rng.integers(0, n)), replace=False)) if n > 1 else []
        blocks = [tuple(int(i) for i in b) for b in np.split(perm, cuts)]
        if rng.random() < 0.15 and len(blocks) > 1:
            blocks = blocks[:-1]  # a coordinate in no block
        if rng.random() < 0.1:
            blocks = [*blocks, blocks[0]]  # a block twice
        Z = Zonotope(np.zeros(n), G, tuple(blocks))
        want = rule(Z)
        assert Z._blocks_are_valid() == want
        seen[want] += 1
    assert min(seen.values()) > 300


def test_the_linear_terms_blocks_are_the_connected_components_of_its_non_zeros() -> None:
    """``core._blocks`` (the blocks of G_zu that the kernel multiplies): the bipartite row–column components of the
    non-zeros (scipy's numbering as the oracle), rows and columns ascending, in the order of their first row."""
    from scipy.sparse import coo_matrix

    from rampc.mpc.core import _blocks

    rng = np.random.default_rng(4)
    for _ in range(1000):
        nr, nc = (int(v) for v in rng.integers(1, 12, size=2))
        G = rng.normal(size=(nr, nc)) * (rng.random((nr, nc)) < rng.uniform(0, 0.4))
        ri, ci = np.nonzero(G)
        graph = coo_matrix((np.ones(ri.size), (ri, nr + ci)), shape=(nr + nc, nr + nc))
        _n, lab = connected_components(graph, directed=False)
        ref = [(np.flatnonzero(lab[:nr] == c), np.flatnonzero(lab[nr:] == c)) for c in np.unique(lab[nr + ci])]
        got = _blocks(G)
        assert len(got) == len(ref)
        for (r1, c1), (r2, c2) in zip(got, ref, strict=True):
            assert np.array_equal(r1, r2) and np.array_equal(c1, c2)
        S = np.zeros_like(G)
        for r, c in got:
            S[np.ix_(r, c)] += G[np.ix_(r, c)]
        assert np.array_equal(S, G)


def test_a_singular_condensed_hessian_is_refused() -> None:
    """The Hessian's check (λ_min(H) > 1e-12·max(1, max|H|), by a Cholesky factor of H − τI): with Q = P = 0 the
    tube's x_0 has no cost; a tiny positive weight passes."""
    from rampc.errors import ConfigurationError
    from rampc.mpc import TubeMPC

    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    kw = dict(W=Zonotope.box([1e-3, 1e-3]), K=np.array([[-10.0, -5.0]]), input_lower=[-1.0], input_upper=[1.0])
    with pytest.raises(ConfigurationError, match="singular"):
        TubeMPC(A, B, np.zeros((2, 2)), np.eye(1), 5, P=np.zeros((2, 2)), **kw)
    TubeMPC(A, B, 1e-6 * np.eye(2), np.eye(1), 5, P=np.zeros((2, 2)), **kw)


def test_the_rows_products_by_groups_equal_the_dense_product() -> None:
    """``H⁻¹Âᵀ`` of the constant rows by groups of rows on their non-zero columns = the dense product (random
    groups, some touching few columns, some none); so is what a tube MPC's QP core packs from the kinds of rows
    its structure names; a structure whose sizes do not add up is refused."""
    from rampc import _kernel as K
    from rampc.mpc import TubeMPC
    from rampc.mpc.qp import _rows_times

    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(2, 30))
        sizes = [int(k) for k in rng.integers(0, 15, size=int(rng.integers(1, 5)))]
        A = np.vstack([rng.normal(size=(k, n)) * (rng.random(n) < rng.uniform(0.05, 1.0)) for k in sizes] +
                      [np.zeros((0, n))])
        X = rng.normal(size=(n, n))
        bounds = list(np.cumsum([0, *sizes]))
        got = _rows_times(A, X, bounds)
        np.testing.assert_allclose(got, A @ X, rtol=1e-13, atol=1e-13 * (1 + np.abs(A @ X).max(initial=0.0)))
    A2, B2 = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
    mpc = TubeMPC(A2, B2, np.eye(2), np.eye(1), 8, W=Zonotope.box([1e-3, 1e-3]), K=np.array([[-10.0, -5.0]]),
                  state_constraints=HPolytope.box([-1.0, -2.0], [1.0, 2.0]), input_lower=[-1.0], input_upper=[1.0])
    qp = mpc.qp
    o = int(qp._ki[K.Q_OHA])
    packed = qp._kf[o : o + qp.ms * qp.n].reshape(qp.ms, qp.n)
    dense = qp._A[: qp.ms] @ qp._Hinv
    assert mpc._nz_rows > 0 and mpc._nx_rows > 0 and mpc._nu_rows > 0  # selected, staged and factored rows
    np.testing.assert_allclose(packed, dense, rtol=1e-13, atol=1e-13 * np.abs(dense).max())
    from rampc.errors import ConfigurationError
    from rampc.mpc.qp import VerifiedQP

    with pytest.raises(ConfigurationError, match="describe 0 rows"):
        VerifiedQP(np.eye(2), np.eye(2), 0, static_blocks=(None, None, None, None))
    with pytest.raises(ConfigurationError, match="StagedRows or None; got str"):
        VerifiedQP(np.eye(2), np.eye(2), 0, static_blocks=(None, None, None, "not staged rows"))
    with pytest.raises(ConfigurationError, match="StagedRows or None; got tuple"):
        VerifiedQP(np.eye(2), np.eye(2), 0).set_static_blocks(None, None, None, (1, 2))


@pytest.mark.parametrize("seed", range(8))
def test_blocks_of_one_shape_share_the_recursion_and_give_each_blocks_own_set(seed: int) -> None:
    """Blocks of the same shape run the recursion together (one call per term for all of them); each block's s,
    α and set equal, bit for bit, what the block alone gives — also when their s differ by far (a slow and a fast
    block) and when blocks of another shape are in between. A block that cannot reach ε names its own numbers."""
    from rampc.errors import SetComputationError

    rng = np.random.default_rng(seed)
    shapes = [2, 2, 1, 2, 1]
    mats, boxes = [], []
    for n in shapes:
        M = rng.normal(size=(n, n))
        mats.append(M * rng.uniform(0.2, 0.97) / max(abs(np.linalg.eigvals(M))))
        boxes.append(rng.uniform(0.01, 0.5, n))
    nt = sum(shapes)
    A = np.zeros((nt, nt))
    o = 0
    for M in mats:
        A[o : o + M.shape[0], o : o + M.shape[0]] = M
        o += M.shape[0]
    res = mrpi_outer(A, Zonotope.box(np.concatenate(boxes)), 1e-3)
    alone = [mrpi_outer(M, Zonotope.box(w), 1e-3) for M, w in zip(mats, boxes, strict=True)]
    o = 0
    for r in alone:
        n = r.Z.dim
        cols = np.flatnonzero(np.any(res.Z.G[o : o + n] != 0, axis=0))
        assert np.array_equal(res.Z.G[o : o + n][:, cols], r.Z.G)
        o += n
    assert res.s == max(r.s for r in alone) and res.alpha == max(r.alpha for r in alone)
    assert res.certified
    slow = np.array([[0.999, 0.0], [0.001, 0.998]])  # a block of the same shape that needs far more terms
    A2 = np.zeros((4, 4))
    A2[:2, :2], A2[2:, 2:] = mats[0], slow
    with pytest.raises(SetComputationError, match=r"within s = 300 terms: α\(s\) = 0\.7") as e:
        mrpi_outer(A2, Zonotope.box([0.1, 0.1, 0.1, 0.1]), 1e-6, max_terms=300)
    with pytest.raises(SetComputationError) as e1:
        mrpi_outer(slow, Zonotope.box([0.1, 0.1]), 1e-6, max_terms=300)
    assert str(e.value) == str(e1.value)


def test_certify_on_the_paired_facets_equals_every_facet_written_out() -> None:
    """The certificate takes the generator sums once per pair ±f of Z's facets; the same value as
    ``min_f h_Z(f) − h_{A_K Z}(f) − h_W(f)`` over every facet of the H-representation, to rounding (random sets,
    centred or not, product sets with blocks); mismatched dimensions are refused."""
    from rampc.errors import ConfigurationError

    rng = np.random.default_rng(6)
    for t in range(600):
        n = int(rng.integers(1, 4))
        Z = Zonotope(rng.normal(size=n) * (t % 2), rng.normal(size=(n, int(rng.integers(n, n + 5)))))
        if t % 5 == 0:
            Z = Zonotope.product([Z, Zonotope.box(rng.uniform(0.1, 1.0, 2))])
        A = rng.normal(size=(Z.dim, Z.dim)) * 0.5
        W = Zonotope(rng.normal(size=Z.dim) * 0.1 * (t % 3 == 0), rng.normal(size=(Z.dim, 2)) * 0.1)
        H = Z.to_hpolytope()
        ref = float(np.min(H.g - (np.atleast_1d(Z.linear_map(A).support(H.F)) + np.atleast_1d(W.support(H.F)))))
        assert certify(A, W, Z) == pytest.approx(ref, rel=1e-12, abs=1e-14)
    with pytest.raises(ConfigurationError, match="do not match"):
        certify(np.eye(2), Zonotope.box([0.1]), Zonotope.box([1.0, 1.0]))


@pytest.mark.parametrize("seed", range(4))
def test_identical_blocks_are_computed_once_and_give_what_each_gives_alone(seed: int, monkeypatch) -> None:
    """Blocks equal bit for bit (a vehicle's x and y axes) share one recursion, one finished set and one set of
    facets; the product is what the blocks give alone, and so are the H-representation's blocks and the ancillary
    gain's rows. A block that differs from its twin in one bit of A or W is computed on its own."""
    import rampc.sets.mrpi as mrpi
    import rampc.sets.zonotope as zonotope
    from rampc.design.generic import ancillary_gain

    rng = np.random.default_rng(seed)
    M = rng.normal(size=(2, 2))
    M *= rng.uniform(0.3, 0.95) / max(abs(np.linalg.eigvals(M)))
    w = rng.uniform(0.01, 0.3, 2)
    near = M.copy()
    near[0, 1] = np.nextafter(near[0, 1], np.inf)  # one bit away: not a twin
    mats = [M, M, near, M]
    A = np.zeros((8, 8))
    for k, Mk in enumerate(mats):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = Mk
    calls = {"finish": 0, "facets": 0}
    finish, facets = mrpi._mrpi_finish, zonotope.Zonotope._facets_dense

    def count_finish(*a, **k):
        calls["finish"] += 1
        return finish(*a, **k)

    def count_facets(self, *a, **k):
        calls["facets"] += 1
        return facets(self, *a, **k)

    monkeypatch.setattr(mrpi, "_mrpi_finish", count_finish)
    monkeypatch.setattr(zonotope.Zonotope, "_facets_dense", count_facets)
    res = mrpi_outer(A, Zonotope.box(np.tile(w, 4)), 1e-3)
    assert calls["finish"] == 2  # M once, near once
    # W's four equal blocks once (the α of the recursion), Z's blocks twice (M, near: the certificate's facets)
    assert calls["facets"] == 3
    H = res.Z.to_hpolytope()
    monkeypatch.undo()
    o = 0
    for Mk in mats:
        alone = mrpi_outer(Mk, Zonotope.box(w), 1e-3)
        cols = np.flatnonzero(np.any(res.Z.G[o : o + 2] != 0, axis=0))
        assert np.array_equal(res.Z.G[o : o + 2][:, cols], alone.Z.G)
        Ha = alone.Z.to_hpolytope()
        rows = np.flatnonzero(np.any(H.F[:, o : o + 2] != 0, axis=1))
        assert np.array_equal(H.F[rows][:, o : o + 2], Ha.F) and np.array_equal(H.g[rows], Ha.g)
        o += 2
    B = np.zeros((8, 4))
    B[1::2, :] = np.eye(4) * 0.1
    K = ancillary_gain(A, B, [2, 2, 2, 2], 8.0, 0.8, 0.01)
    for k, Mk in enumerate(mats):
        Kk = ancillary_gain(Mk, B[2 * k : 2 * k + 2, k : k + 1], [2], 8.0, 0.8, 0.01)
        assert np.array_equal(K[k, 2 * k : 2 * k + 2], Kk[0])


def test_a_scaled_zonotope_keeps_its_reduction_and_scales_its_facets() -> None:
    """``Z.scale(s)`` for s > 0: reduced stays reduced, the H-representation and the paired facets (when Z has
    them) are Z's with the offsets times s — the same set as the facets computed afresh, to rounding."""
    res = mrpi_outer(np.array([[0.9, 0.1], [0.0, 0.8]]), Zonotope.box([0.01, 0.02]), 1e-4)
    Z = res.Z
    H = Z.to_hpolytope()
    S = Z.scale(1.25)
    assert "_reduced_tol" in S.__dict__
    Fp, lo, up = S.paired_facets()
    assert np.array_equal(lo, Z.paired_facets()[1] * 1.25)
    assert np.array_equal(Fp, Z.paired_facets()[0]) and np.array_equal(up, Z.paired_facets()[2] * 1.25)
    assert np.array_equal(S.to_hpolytope().g, H.g * 1.25)
    fresh = Zonotope(S.c, S.G, S.blocks)
    np.testing.assert_allclose(fresh.to_hpolytope().g, S.to_hpolytope().g, rtol=1e-14)
    np.testing.assert_allclose(fresh.paired_facets()[2], up, rtol=1e-14)
    assert "_paired_cache" not in Z.scale(-1.0).__dict__  # a reflection derives nothing


def test_a_third_order_axis_tube_says_why_it_cannot_be_built_and_the_nominal_mpc_builds() -> None:
    """A jerk-input axis: the tube's Z would need ≈ 138 000 facets as QP rows; a SetComputationError that says
    what to try (docs/troubleshooting.md), and AMPC on the same design builds and steps."""
    from rampc.design import AxisDesign, ControllerDesign, MPCDesign
    from rampc.errors import SetComputationError

    axis = AxisDesign.from_continuous("x", [[0, 1, 0], [0, 0, 1], [0, 0, 0]], [[0], [0], [1]], 0.02,
                                      pole_frequency_rad_s=3, pole_damping=0.85, filter_bandwidth_rad_s=20,
                                      theta_min=[-0.1] * 3, theta_max=[0.1] * 3, xi_min=-1, xi_max=1)
    design = ControllerDesign((axis,), MPCDesign(10, np.eye(3), np.eye(1), [-2] * 3, [2] * 3, [-3], [3]),
                              np.full(3, 0.002))
    with pytest.raises(SetComputationError, match="Axes of order 3 or more"):
        design.build("rampc")
    ampc = design.build("ampc")
    ampc.reset(np.zeros(3))
    assert ampc.step(0.0, np.zeros(3), lambda t: np.array([0.5])).mpc.ok

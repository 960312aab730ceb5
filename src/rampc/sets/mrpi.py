"""ε-outer approximation of the minimal robust positively invariant set (Raković, Kerrigan, Kouramas,
Mayne 2005) for ``e+ = A_K e + w``, ``w ∈ W``.

With ``F_s = ⊕_{i<s} A_K^i W``, ``α(s) = max_i h_W(A_K^{sᵀ} f_i)/g_i`` over the facets ``f_iᵀ w ≤ g_i`` of
W and ``M(s) = max_j max(h_{F_s}(e_j), h_{F_s}(−e_j))``, the first ``s`` with
``α(s)/(1−α(s))·M(s) ≤ ε`` gives ``Z = (1−α)⁻¹ F_s``: RPI, and ``F∞ ⊆ Z ⊆ F∞ ⊕ B∞(ε)``. For a zonotope W,
Z is a zonotope (exact support functions). A block-diagonal ``A_K`` with a box W is split per block.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rampc._blas import one_blas_thread
from rampc._checked import checked
from rampc._inputs import integer, real_number
from rampc.errors import ConfigurationError, DesignConditionError, SetComputationError
from rampc.linear.lti import Array, as_matrix, exact_key, spectral_radius
from rampc.sets.zonotope import Zonotope


@dataclass(frozen=True)
class MRPIResult:
    """Z with its certificate (:func:`mrpi_outer`).

    Parameters
    ----------
    Z : Zonotope
        The invariant set.
    s : int
        The Raković truncation index (per block: the largest).
    alpha : float
        The Raković contraction ``A_K^s W ⊆ α W`` (per block: the largest).
    epsilon_requested, epsilon_achieved : float
        The requested accuracy and the achieved ``α/(1−α)·M(s)`` (≤ requested; including an order reduction).
    certified : bool
        ``A_K Z ⊕ W ⊆ Z`` verified by support functions on every facet normal of Z.
    certificate_margin : float
        ``min_i (h_Z(f_i) − h_{A_K Z}(f_i) − h_W(f_i))`` (≥ −:func:`invariance_tolerance` when certified).
    reduced_from : int, default 0
        Number of generators before order reduction (0 if none was applied).
    """

    Z: Zonotope
    s: int
    alpha: float
    epsilon_requested: float
    epsilon_achieved: float
    certified: bool
    certificate_margin: float
    reduced_from: int = 0


def reduce_rpi(A_K: Array, W: Zonotope, Z: Zonotope, max_generators: int) -> Zonotope | None:
    """A robustly invariant set with at most ``max_generators`` generators, near ``Z``.

    For ``m = n, …, max_generators − n``: keep the ``m`` longest generators of ``Z`` and replace the rest by
    their interval hull (Girard's outer reduction, ``Z_m ⊇ Z``), then scale by the smallest ``λ`` with
    ``A_K (λZ_m) ⊕ W ⊆ λZ_m``, i.e. ``λ = max_f h_W(f) / (h_{Z_m}(f) − h_{A_K Z_m}(f))`` over the facets f of
    ``Z_m`` (possible when ``A_K`` contracts ``Z_m`` on every facet). Every RPI set contains the minimal one,
    so ``λZ_m`` is a valid tube set; the candidate with the smallest interval hull is returned (None if no
    candidate contracts). Its certificate is re-checked by :func:`certify`.
    """
    n = Z.dim
    G = Z.G
    if G.shape[1] <= max_generators:
        return None
    order = np.argsort(-np.linalg.norm(G, axis=0))
    best: Zonotope | None = None
    best_size = np.inf
    for m in range(n, max_generators - n + 1):
        keep = G[:, order[:m]]
        rest = np.abs(G[:, order[m:]]).sum(axis=1)
        Zm = Zonotope(Z.c, np.hstack([keep, np.diag(rest)])).reduced()
        H = Zm.to_hpolytope()
        gap = H.g - np.atleast_1d(Zm.linear_map(A_K).support(H.F))
        if np.any(gap <= 1e-12 * np.max(np.abs(H.g))):
            continue
        lam = float(np.max(np.atleast_1d(W.support(H.F)) / gap)) * (1.0 + 1e-9)
        cand = Zm.scale(lam)
        if not certify(A_K, W, cand) >= -invariance_tolerance(cand):
            continue
        lo, hi = cand.interval_hull()
        size = float(np.sum(hi - lo))
        if size < best_size:
            best, best_size = cand, size
    return best


@checked()
def hausdorff_inf_outer(Zo: Zonotope, Z: Zonotope) -> float:
    """∞-norm Hausdorff distance of zonotopes ``Zo ⊇ Z``: ``max_{‖d‖₁ = 1} h_Zo(d) − h_Z(d)``.

    Exact in 2-D: on each edge of the ℓ1 sphere the difference of support functions is piecewise linear with
    kinks where ``d ⟂ g`` for a generator g of either set, so its maximum is at a kink or an edge end (growth
    along the coordinate axes alone is not enough: the difference is not convex). In other dimensions, the
    valid upper bound ``max_i h_Zo(±e_i) ∓ c_i`` (``h_Z(d) ≥ dᵀc`` since Z contains its centre c).

    Parameters
    ----------
    Zo : Zonotope
        The outer set.
    Z : Zonotope
        The inner set.

    Returns
    -------
    float
        The distance (exact in 2-D, an upper bound otherwise).
    """
    n = Zo.dim
    if n != 2:
        E = np.vstack([np.eye(n), -np.eye(n)])
        return float(np.max(np.atleast_1d(Zo.support(E)) - np.atleast_1d(E @ Z.c)))
    verts = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    G = np.hstack([Zo.G, Z.G])
    dirs = [verts]
    for j in range(4):
        p, q = verts[j], verts[(j + 1) % 4]
        den = (p - q) @ G
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (p @ G) / den
        t = t[np.isfinite(t) & (t > 0) & (t < 1)]
        dirs.append((1 - t)[:, None] * p + t[:, None] * q)
    D = np.vstack(dirs)
    return float(np.max(np.atleast_1d(Zo.support(D)) - np.atleast_1d(Z.support(D))))


def _facets_of(W: Zonotope) -> tuple[Array, Array]:
    """Rows ``F x ≤ g`` of W that contain its facets (for ``α(s) = max_i h_{A^s W}(f_i) / g_i``: rows that are not
    facets, or repeated ones, leave that maximum unchanged, since ``h_{A^s W}(f) ≤ α h_W(f)`` holds for every f
    once it holds on the facets). In 1-D and 2-D the facets of W's generators as they are (no reduction: a 2-D
    zonotope's facet normals are its generators turned by 90°); otherwise, or when those rows do not describe a
    full-dimensional set with the origin inside, the exact H-representation (and its errors)."""
    if W.dim <= 2 and W.dim <= W.n_generators <= 10000:  # (2p facet rows: within to_hpolytope's max_facets)
        F, g = W._facets_dense(20000, reduce=False)
        if F.shape[0] >= 2 * W.dim and np.all(g > 0):
            return F, g
    H = W.to_hpolytope()
    return H.F, H.g


def _checked_facets(W: Zonotope) -> tuple[Array, Array]:
    F, g = _facets_of(W)
    if np.any(g <= 0):
        raise ConfigurationError("W must contain the origin in its interior (every facet offset > 0)")
    if np.any(np.abs(W.c) > 0):
        raise ConfigurationError("W must be centred at the origin for the mRPI approximation")
    return F, g


def _mrpi_recursion(A: Array, G: Array, F: Array, g: Array, eps: float, max_s: int
                    ) -> tuple[NDArray[np.intp], Array, Array, Array]:
    """The recursion of Raković et al. (2005) for B blocks of the same shape at once: ``A`` (B, n, n), W's
    generators ``G`` (B, n, m) and facet rows ``F`` (B, f, n), ``g`` (B, f). Returns per block the first s with
    ``α(s) < 1`` and ``α(s)/(1 − α(s))·M(s) ≤ ε``, α(s), M(s), and the terms ``A^k G_W`` (B, ≥ s, n, m).

    The terms ``A^s G_W`` in batches: ``α(s) = max_i Σ|f_iᵀ A^s G_W| / g_i`` and
    ``M(s) = max_j Σ_{k<s} Σ|(A^k G_W)_j·|`` (the support of F_s on ±e_j) for the whole batch at once. The blocks
    share the calls (each value is the one the block alone gives: the same products and sums, per block); a
    block keeps the first s it meets, the batches go on until every block has one."""
    nb, n, m = G.shape
    terms = np.empty((nb, 64, n, m))  # A^k G_W, k = 0, 1, … (grown as needed)
    terms[:, 0] = G
    cum = np.abs(G).sum(axis=2)  # Σ_{k<s} Σ|(A^k G_W)_j·|, for the next s
    s_out = np.zeros(nb, dtype=np.intp)
    a_out, m_out = np.zeros(nb), np.zeros(nb)
    s, batch = 1, 16
    while True:
        hi = min(s + batch, max_s + 1)
        if hi > terms.shape[1]:
            grown = np.empty((nb, max(hi, 2 * terms.shape[1]), n, m))
            grown[:, :s] = terms[:, :s]
            terms = grown
        for k in range(s, hi):
            np.matmul(A, terms[:, k - 1], out=terms[:, k])
        T = terms[:, s:hi]  # A^s G_W … A^(hi−1) G_W: (B, b, n, m)
        R = np.abs(T).sum(axis=3)  # the rows' sums of each term
        al = np.max(np.abs(np.matmul(F[:, None], T)).sum(axis=3) / g[:, None, :], axis=2)  # f_iᵀ A^s G_W
        C = np.cumsum(np.concatenate([cum[:, None, :], R[:, :-1]], axis=1), axis=1)  # C[b] = Σ_{k<s+b}, in order
        Ms = np.max(C, axis=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            ok = (al < 1.0) & (al / (1.0 - al) * Ms <= eps)
        todo = np.flatnonzero(s_out == 0)
        for x in todo:
            if ok[x].any():
                j = int(np.argmax(ok[x]))
                s_out[x], a_out[x], m_out[x] = s + j, al[x, j], Ms[x, j]
        todo = np.flatnonzero(s_out == 0)
        if todo.size == 0:
            return s_out, a_out, m_out, terms
        if hi > max_s:
            first = int(todo[0])
            a_l, M_l = float(al[first, -1]), float(Ms[first, -1])
            ach = a_l / (1.0 - a_l) * M_l if a_l < 1 else np.inf
            raise SetComputationError(
                f"mRPI approximation did not reach ε = {eps:.3g} within s = {max_s} terms: α(s) = {a_l:.4g}, "
                f"ε achieved = {ach:.4g}. Raise max_terms or ε, or use a faster ancillary gain K."
            )
        cum = C[:, -1] + R[:, -1]
        s, batch = hi, max(_next_batch(al[x], float(Ms[x, -1]), eps, batch) for x in todo)


def _mrpi_finish(A: Array, W: Zonotope, terms: Array, s: int, alpha: float, M: float, max_generators: int | None
                 ) -> tuple[Zonotope, int, float, float, int]:
    n = A.shape[0]
    gens = terms[:s].transpose(1, 0, 2).reshape(n, -1)  # [G_W, A G_W, …, A^(s−1) G_W]
    Z = Zonotope(np.zeros(n), gens / (1.0 - alpha)).reduced()
    eps_ach = alpha / (1.0 - alpha) * M
    n_before = 0
    if max_generators is not None:
        Zo = reduce_rpi(A, W, Z, max_generators)
        if Zo is not None:
            # distance of the reduced set from F∞ in the ∞-norm: ε plus d_H(Zo, Z) (triangle inequality)
            eps_ach += hausdorff_inf_outer(Zo, Z)
            n_before = Z.n_generators
            Z = Zo
    return Z, s, alpha, eps_ach, n_before


def _next_batch(al: Array, M: float, eps: float, batch: int) -> int:
    """How many terms the mRPI recursion computes next: from the decay of α over the last batch, the terms
    until ``α/(1−α)·M ≤ ε`` (+10 %, with M grown 5 %), between 4 and 4× the last batch; doubling when α does
    not decay geometrically there. Only the work per batch depends on it, never the result."""
    b = al.size
    a_end, a_mid = float(al[-1]), float(al[b // 2])
    if b >= 4 and 0.0 < a_end < min(a_mid, 1.0):
        rate = (a_end / a_mid) ** (1.0 / (b - 1 - b // 2))
        target = eps / (1.05 * M + eps)  # α/(1−α)·M ≤ ε ⇔ α ≤ ε/(M + ε)
        if target < a_end and rate < 1.0:
            need = np.log(target / a_end) / np.log(rate)
            return int(min(max(1.1 * need + 2.0, 4.0), 4.0 * batch))
    return 2 * batch


def _blocks(A: Array, W: Zonotope) -> list[np.ndarray]:
    tol = 1e-12 * max(1.0, float(np.max(np.abs(A))))  # round-off couplings (e.g. from a DARE) are not structure
    pattern = (np.abs(A) > tol) | (np.abs(A.T) > tol)
    Gp = np.abs(W.G) > 0
    pattern = pattern | ((Gp.astype(int) @ Gp.T.astype(int)) > 0)
    return components(pattern)


def components(pattern: Array) -> list[np.ndarray]:
    """The connected components of the undirected graph with adjacency ``pattern | patternᵀ`` (n × n boolean),
    each as its sorted node indices, in the order of their smallest node (as scipy's ``connected_components``
    numbers them). Each node takes the smallest label among itself and its neighbours until no label changes
    (as many rounds as the graph's diameter, each one vectorised: for the small graphs of a system's coupling
    structure); every node then carries the smallest node of its component."""
    adj = np.asarray(pattern, dtype=bool)
    adj = adj | adj.T
    n = adj.shape[0]
    label = np.arange(n)
    while True:
        new = np.where(adj, label, n).min(axis=1, initial=n)
        np.minimum(new, label, out=new)
        if np.array_equal(new, label):
            break
        label = new
    heads = np.flatnonzero(label == np.arange(n))  # each component's smallest node, ascending
    order = np.argsort(label, kind="stable")  # nodes by component, ascending within each
    cuts = np.searchsorted(label[order], heads[1:])
    return np.split(order, cuts) if n else []


@checked(shapes={"A_K": "n n"})
def certify(A_K: ArrayLike, W: Zonotope, Z: Zonotope, tol: float = 1e-9) -> float:
    """The invariance certificate of Z: ``min over facets f of Z: h_Z(f) − h_{A_K Z}(f) − h_W(f)``.

    Parameters
    ----------
    A_K : array_like, shape (n, n)
        The closed-loop matrix ``A + B K``.
    W : Zonotope
        The disturbance set.
    Z : Zonotope
        The candidate invariant set.
    tol : float, default 1e-9
        Tolerance used for the facet enumeration.

    Returns
    -------
    float
        The margin; ``≥ −tol`` ⇔ ``A_K Z ⊕ W ⊆ Z``.
    """
    A = as_matrix("A_K", A_K)
    if A.shape != (Z.dim, Z.dim) or W.dim != Z.dim:
        raise ConfigurationError(f"certify: A_K {A.shape}, W in R^{W.dim} and Z in R^{Z.dim} do not match")
    # Z's facets come in opposite pairs ±f (Z.paired_facets: lo ≤ fᵀx ≤ up): the generator sums Σ_j |fᵀM g_j| are
    # those of −f, only the centre terms change sign (the same values as on every facet written out)
    F, lo, up = Z.paired_facets()
    FA = F @ A  # h_{A_K Z}(f) = h_Z(A_Kᵀ f)
    s_az = support_by_pattern(FA, np.zeros(Z.dim), Z.G)
    l_az = FA @ Z.c
    s_w = np.abs(F @ W.G).sum(axis=1)
    l_w = F @ W.c
    m_up = up - ((l_az + s_az) + (l_w + s_w))
    m_lo = -lo - ((-l_az + s_az) + (-l_w + s_w))
    return float(min(np.min(m_up, initial=np.inf), np.min(m_lo, initial=np.inf)))


#: a certificate's tolerance relative to the set's scale (:func:`invariance_tolerance`)
INVARIANCE_RTOL = 1e-9


def invariance_tolerance(Z: Zonotope) -> float:
    """The tolerance of Z's invariance certificate (:func:`certify`): ``1e-9`` of Z's largest facet offset, since
    the certificate's rounding grows with the set's scale (a Z in millimetres and the same Z in micrometres are
    certified alike).

    Parameters
    ----------
    Z : Zonotope
        The set whose certificate (``min_f h_Z(f) − h_{A_K Z}(f) − h_W(f)``) is judged.

    Returns
    -------
    float
        The tolerance: the certificate passes when it is at least its negative.
    """
    _, lo, up = Z.paired_facets()
    return INVARIANCE_RTOL * max(float(np.max(np.abs(lo), initial=0.0)), float(np.max(np.abs(up), initial=0.0)))


def support_by_pattern(D: Array, c: Array, G: Array) -> Array:
    """``h(d) = dᵀc + Σ_j |dᵀ g_j|`` for every row d of ``D``, skipping the exact zeros of a block structure.

    Rows with the same non-zero coordinates are taken together, and only the generators with a non-zero entry
    on those coordinates enter their product (the others contribute exactly 0): for a product set with
    facets per block (an mRPI set per axis), a fraction of the dense ``D G``.
    """
    nz = D != 0
    if D.shape[1] <= 62:  # each row's pattern as the bits of one integer
        code = nz.astype(np.int64) @ (np.int64(1) << np.arange(D.shape[1], dtype=np.int64))
        _, first, inv = np.unique(code, return_index=True, return_inverse=True)
        pats = nz[first]
    else:
        pats, inv = np.unique(nz, axis=0, return_inverse=True)
    inv = inv.ravel()
    h = D @ c
    done: dict[tuple[bytes, ...], Array] = {}  # equal products (the facets of identical blocks): once
    for k in range(pats.shape[0]):
        rows = np.flatnonzero(inv == k)
        coords = np.flatnonzero(pats[k])
        if coords.size == 0:
            continue
        gens = np.flatnonzero(np.any(G[coords] != 0, axis=0))
        Dk, Gk = D[np.ix_(rows, coords)], G[np.ix_(coords, gens)]
        key = exact_key(Dk, Gk)
        if key not in done:
            done[key] = np.abs(Dk @ Gk).sum(axis=1)
        h[rows] += done[key]
    return h


@one_blas_thread
def mrpi_outer(
    A_K: ArrayLike,
    W: Zonotope,
    epsilon: float = 1e-3,
    max_terms: int = 20000,
    max_generators: int | None = None,
) -> MRPIResult:
    """ε-outer mRPI approximation Z for ``e+ = A_K e + w``, ``w ∈ W`` (W a zonotope centred at 0; Raković et al. 2005).

    Parameters
    ----------
    A_K : array_like, shape (n, n)
        The Schur-stable closed-loop matrix.
    W : Zonotope
        The disturbance set.
    epsilon : float, default 1e-3
        The accuracy in the ∞-norm (Hausdorff distance to the true mRPI set).
    max_terms : int, default 20000
        The largest truncation index tried.
    max_generators : int or None
        Per block, enables the certified outer order reduction ``reduce_rpi``; the reported
        ``epsilon_achieved`` then includes what the reduction added.

    Returns
    -------
    MRPIResult
        Z with its certificate.

    Raises
    ------
    DesignConditionError
        ``A_K`` is not Schur (its spectral radius is reported).
    SetComputationError
        ε not reached within ``max_terms`` (the message says how far it got).
    """
    epsilon = real_number(epsilon, "mrpi epsilon")
    max_terms = integer(max_terms, "mrpi max_terms", minimum=1)
    if max_generators is not None:
        max_generators = integer(max_generators, "max_generators", minimum=1)
    if not isinstance(W, Zonotope):
        raise ConfigurationError(f"mrpi_outer: W must be a Zonotope; got {type(W).__name__}")
    A = as_matrix("A_K", A_K)
    if A.shape[0] != A.shape[1] or A.shape[0] != W.dim:
        raise ConfigurationError(f"A_K must be {W.dim}×{W.dim} to match W; got {A.shape}")
    rho = spectral_radius(A)
    if rho >= 1.0:
        raise DesignConditionError(
            f"A_K is not Schur (spectral radius {rho:.6g} ≥ 1): no bounded invariant set exists; "
            "choose an ancillary gain K that stabilises A + B K"
        )
    if not (epsilon > 0):
        raise ConfigurationError(f"epsilon must be > 0; got {epsilon}")
    # the blocks (coupled by A or by W's generators), their W and facet rows; the recursion runs once for the
    # blocks of the same shape (the quadrotor's three axes)
    # blocks equal bit for bit (a vehicle's identical x and y axes) are computed once: the same data give the same
    # set, facets and numbers
    blocks: list[tuple[np.ndarray, Array, Zonotope, Array, Array]] = []
    twin: list[int] = []  # twin[q]: the first block with q's data
    seen_w: dict[tuple[bytes, ...], tuple[Array, Array]] = {}
    seen: dict[tuple[bytes, ...], int] = {}
    for idx in _blocks(A, W):
        cols = np.flatnonzero(np.any(W.G[idx] != 0, axis=0))
        Wb = Zonotope(W.c[idx], W.G[np.ix_(idx, cols)])
        Ab = A[np.ix_(idx, idx)]
        kw = exact_key(Wb.c, Wb.G)
        if kw not in seen_w:
            seen_w[kw] = _checked_facets(Wb)
        key = (*kw, *exact_key(Ab))
        twin.append(seen.setdefault(key, len(blocks)))
        blocks.append((idx, Ab, Wb, *seen_w[kw]))
    groups: dict[tuple[int, ...], list[int]] = {}
    for q, (_idx, _Ab, Wb, F, _g) in enumerate(blocks):
        if twin[q] == q:
            groups.setdefault((Wb.dim, Wb.n_generators, F.shape[0]), []).append(q)
    found: dict[int, tuple[int, float, float, Array]] = {}
    for members in groups.values():
        s_, a_, M_, T_ = _mrpi_recursion(np.stack([blocks[q][1] for q in members]),
                                         np.stack([blocks[q][2].G for q in members]),
                                         np.stack([blocks[q][3] for q in members]),
                                         np.stack([blocks[q][4] for q in members]), epsilon, max_terms)
        for x, q in enumerate(members):
            found[q] = (int(s_[x]), float(a_[x]), float(M_[x]), T_[x])
    parts, smax, amax, emax, nred = [], 0, 0.0, 0.0, 0
    order: list[int] = []
    done: dict[int, tuple[Zonotope, int, float, float, int]] = {}
    for q, (idx, Ab, Wb, _F, _g) in enumerate(blocks):
        if twin[q] not in done:
            s, a, M, T = found[q]
            done[q] = _mrpi_finish(Ab, Wb, T, s, a, M, max_generators)
        Zb, s, a, e, nb = done[twin[q]]
        nred += nb
        parts.append(Zb)
        order.extend(idx.tolist())
        smax, amax, emax = max(smax, s), max(amax, a), max(emax, e)
    Zp = Zonotope.product(parts)
    if order != list(range(A.shape[0])):  # undo the block permutation
        P = np.zeros((A.shape[0], A.shape[0]))
        P[order, np.arange(len(order))] = 1.0
        Zp = Zonotope(P @ Zp.c, P @ Zp.G, tuple(tuple(order[i] for i in b) for b in Zp.blocks))
    margin = certify(A, W, Zp)
    return MRPIResult(Zp, smax, amax, float(epsilon), emax, margin >= -invariance_tolerance(Zp), margin, nred)

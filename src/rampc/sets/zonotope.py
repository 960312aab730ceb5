"""Zonotopes ``{c + G λ : ‖λ‖∞ ≤ 1}``: exact linear maps, Minkowski sums and support functions.

Cartesian products keep their block structure so that the H-representation is assembled per block
(a product's facets are the facets of its factors).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike

from rampc._inputs import ReadOnlyRecord, integer, real_array, real_number, tolerance
from rampc.errors import ConfigurationError, SetComputationError
from rampc.linear.lti import Array, exact_key
from rampc.sets.polytope import HPolytope, _directions


@dataclass(frozen=True)
class Zonotope(ReadOnlyRecord):
    """The zonotope ``{c + G λ : ‖λ‖∞ ≤ 1}``.

    Parameters
    ----------
    c : ndarray, shape (n,)
        Centre.
    G : ndarray, shape (n, p)
        Generators (columns).
    blocks : tuple of tuple of int, default ()
        Optional independent coordinate blocks (a product of lower-dimensional zonotopes, e.g. one per axis):
        operations that need facets work block by block.

    Examples
    --------
    >>> import numpy as np
    >>> from rampc.sets import Zonotope
    >>> Z = Zonotope.box([0.1, 0.5])
    >>> float(Z.support(np.array([1.0, 1.0])))
    0.6
    """

    c: Array
    G: Array
    blocks: tuple[tuple[int, ...], ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        c = real_array(self.c, "zonotope centre c", copy=True).ravel()
        G = real_array(self.G, "zonotope generators G", copy=True)
        if G.ndim == 1:
            G = G.reshape(-1, 1)
        if G.size == 0:
            G = np.zeros((c.size, 0))
        if G.shape[0] != c.size:
            raise ConfigurationError(f"generators must have {c.size} rows; got shape {G.shape}")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(G))):
            raise ConfigurationError("zonotope data must be finite")
        c.setflags(write=False)
        G.setflags(write=False)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "G", G)

    @classmethod
    def box(cls, half_widths: ArrayLike, center: ArrayLike | None = None) -> Zonotope:
        """The box ``center ± half_widths`` as a zonotope (a class method)."""
        w = np.abs(real_array(half_widths, "box half-widths").ravel())
        c = np.zeros(w.size) if center is None else real_array(center, "box centre").ravel()
        return cls(c, np.diag(w), tuple((i,) for i in range(w.size)))

    @classmethod
    def product(cls, parts: list[Zonotope]) -> Zonotope:
        """Cartesian product ``Z_1 × … × Z_k`` (block-diagonal generators)."""
        n = sum(p.dim for p in parts)
        c = np.concatenate([p.c for p in parts])
        G = np.zeros((n, sum(p.n_generators for p in parts)))
        blocks = []
        r = k = 0
        for p in parts:
            G[r : r + p.dim, k : k + p.n_generators] = p.G
            blocks.append(tuple(range(r, r + p.dim)))
            r += p.dim
            k += p.n_generators
        out = cls(c, G, tuple(blocks))
        tols = {p.__dict__.get("_reduced_tol") for p in parts}
        tol = tols.pop() if len(tols) == 1 else None
        if tol is not None:  # reduced factors: no zero column, none parallel to another
            out._mark_reduced(float(tol))
        return out

    @property
    def dim(self) -> int:
        """The dimension n."""
        return int(self.c.size)

    @property
    def n_generators(self) -> int:
        """The number p of generators."""
        return int(self.G.shape[1])

    def support(self, d: ArrayLike) -> Array | float:
        """``h(d) = dᵀc + Σ_j |dᵀ g_j|``."""
        D, single = _directions(d, self.dim)
        h = D @ self.c + np.abs(D @ self.G).sum(axis=1)
        return float(h[0]) if single else h

    def linear_map(self, M: ArrayLike) -> Zonotope:
        """The image ``M Z`` (a zonotope)."""
        M2 = np.atleast_2d(real_array(M, "linear map M"))
        if M2.ndim != 2 or M2.shape[1] != self.dim:
            raise ConfigurationError(f"linear map needs {self.dim} columns; got {M2.shape}")
        return Zonotope(M2 @ self.c, M2 @ self.G)

    def scale(self, s: float) -> Zonotope:
        """``s Z``: centre and generators multiplied by ``s``. For ``s > 0`` the result keeps what Z knows: a
        reduced Z gives a reduced sZ (no two generators become parallel), and Z's paired facets, when computed,
        give sZ's (the same normals, the offsets times s: ``h_{sZ}(f) = s h_Z(f)``)."""
        if type(s) is not float:
            s = real_number(s, "Zonotope.scale: s")
        if not np.isfinite(s):
            raise ConfigurationError(f"Zonotope.scale: s must be finite; got {s}")
        out = Zonotope(self.c * s, self.G * s, self.blocks)
        if s > 0:
            if "_reduced_tol" in self.__dict__:
                out._mark_reduced(self.__dict__["_reduced_tol"])
            hpoly = self.__dict__.get("_hpoly_cache", {})
            for key, (F, lo, up) in self.__dict__.get("_paired_cache", {}).items():
                if key not in hpoly:
                    continue  # (the two are computed together: an unpickled set may lack one)
                paired = (F, lo * s, up * s)
                for a in paired[1:]:
                    a.setflags(write=False)
                out.__dict__.setdefault("_paired_cache", {})[key] = paired
                out.__dict__.setdefault("_hpoly_cache", {})[key] = HPolytope(hpoly[key].F, hpoly[key].g * s)
        return out

    def minkowski_sum(self, other: Zonotope) -> Zonotope:
        """``Z ⊕ other`` (the generators side by side)."""
        if not isinstance(other, Zonotope):
            raise ConfigurationError(f"Zonotope.minkowski_sum takes a Zonotope; got {type(other).__name__}")
        if other.dim != self.dim:
            raise ConfigurationError(f"Minkowski sum of sets in R^{self.dim} and R^{other.dim}")
        return Zonotope(self.c + other.c, np.hstack([self.G, other.G]))

    def interval_hull(self) -> tuple[Array, Array]:
        """The tightest box around Z: ``(lower, upper)``."""
        r = np.abs(self.G).sum(axis=1)
        return self.c - r, self.c + r

    def reduced(self, tol: float = 1e-12) -> Zonotope:
        """Same set: drop zero generators and merge parallel ones (exact). A reduced zonotope is its own
        reduction (remembered: reducing it again returns it)."""
        tol = tolerance(tol, "Zonotope.reduced: tol")
        if self.__dict__.get("_reduced_tol") == tol:
            return self
        norms = np.linalg.norm(self.G, axis=0)
        # zero relative to the set's own scale: an absolute floor dropped whole generators of a set in small
        # units (a tube in units of 1e-8 lost its tail and with it its invariance)
        keep = norms > tol * float(np.abs(self.G).max(initial=0))
        G = self.G[:, keep]
        if G.shape[1] == 0:
            return Zonotope(self.c, G, self.blocks)._mark_reduced(tol)
        nrm = norms[keep]
        U = G / nrm
        # canonical sign: first significant entry positive
        idx = np.argmax(np.abs(U) > 1e-9, axis=0)
        sgn = np.sign(U[idx, np.arange(U.shape[1])])
        U = U * sgn
        keys = np.round(U, 10)
        # group equal keys: the columns sorted lexicographically (first row first), a new group at each change;
        # group ids in sorted key order (as np.unique(keys.T, axis=0) numbers them)
        order = np.lexsort(keys[::-1])
        ks = keys[:, order]
        new_group = np.ones(order.size, dtype=bool)
        new_group[1:] = np.any(ks[:, 1:] != ks[:, :-1], axis=0)
        inv = np.empty(order.size, dtype=np.intp)
        inv[order] = np.cumsum(new_group) - 1
        k = int(inv.max()) + 1
        S = U * nrm  # the generators with the canonical sign; the parallel ones summed (in column order)
        if k == order.size:  # no two parallel: each group's sum is 0.0 + its one generator (−0.0 becomes 0.0)
            merged = S[:, order] + 0.0
        else:
            merged = np.stack([np.bincount(inv, weights=S[r], minlength=k).astype(float) for r in range(self.dim)])
        return Zonotope(self.c, merged, self.blocks)._mark_reduced(tol)

    def _mark_reduced(self, tol: float) -> Zonotope:
        self.__dict__["_reduced_tol"] = tol
        return self

    def _facets_dense(self, max_facets: int, reduce: bool = True) -> tuple[Array, Array]:
        """``(F, g)`` with the facets ``F x ≤ g`` of the set, ``F = [N; −N]``. ``reduce=False`` takes the
        generators as they are (parallel ones give repeated rows: a valid description, not a minimal one)."""
        n = self.dim
        Z = self.reduced() if reduce else self
        G = Z.G
        p = G.shape[1]
        if n == 1:
            F = np.array([[1.0], [-1.0]])
            return F, np.atleast_1d(Z.support(F))
        if p < n:
            raise SetComputationError(
                f"zonotope in R^{n} with {p} generators is degenerate (no full-dimensional H-representation)"
            )
        from math import comb

        count = comb(p, n - 1)
        if 2 * count > max_facets:
            raise SetComputationError(
                f"H-representation would need up to {2 * count} facets (> max_facets = {max_facets}); "
                "split the set into blocks or raise max_facets"
            )
        if n == 2:  # the facet normals are the generators turned by 90° (no SVD needed)
            N = np.stack([-G[1], G[0]], axis=1)
            N = N[np.linalg.norm(N, axis=1) > 1e-12 * float(np.abs(G).max())]
        elif n == 3:  # cross products of generator pairs
            i, j = np.triu_indices(p, 1)
            N = np.cross(G[:, i].T, G[:, j].T)
            nrm = np.linalg.norm(N, axis=1)
            scale = np.linalg.norm(G[:, i], axis=0) * np.linalg.norm(G[:, j], axis=0)
            N = N[nrm > 1e-12 * np.maximum(scale, 1e-300)]
        else:
            normals = []
            for S in combinations(range(p), n - 1):
                M = G[:, S].T  # (n-1, n)
                _, s, Vt = np.linalg.svd(M)
                if s.size and s[-1] < 1e-12 * s[0]:
                    continue
                normals.append(Vt[-1])
            N = np.array(normals)
        N = N / np.linalg.norm(N, axis=1, keepdims=True)
        # h(±f) = ±fᵀc + Σ_j |fᵀg_j|: the sum once for both signs (the same floating-point values)
        s = np.abs(N @ G).sum(axis=1)
        Nc = N @ Z.c
        return np.vstack([N, -N]), np.concatenate([Nc + s, -Nc + s])

    def to_hpolytope(self, max_facets: int = 20000) -> HPolytope:
        """Exact H-representation (per block for a Cartesian product); computed once per set."""
        if type(max_facets) is not int or max_facets < 1:
            max_facets = integer(max_facets, "to_hpolytope: max_facets", minimum=1)
        cache = self.__dict__.setdefault("_hpoly_cache", {})
        if max_facets not in cache:
            cache[max_facets] = self._to_hpolytope(max_facets)
        return cache[max_facets]

    def paired_facets(self, max_facets: int = 20000) -> tuple[Array, Array, Array]:
        """The H-representation as double-sided rows ``lo ≤ F' x ≤ up``: each facet normal with its opposite
        (a zonotope is centrally symmetric: every facet has one). Returns ``(F', lo, up)``, the rows of
        :meth:`to_hpolytope` with ``F = [F'; −F']`` per block and ``g = [up; −lo]``."""
        if type(max_facets) is not int or max_facets < 1:
            max_facets = integer(max_facets, "paired_facets: max_facets", minimum=1)
        paired = self.__dict__.get("_paired_cache", {})
        if max_facets not in paired:  # (computed with the H-representation; an unpickled set may lack it)
            self.__dict__.setdefault("_hpoly_cache", {})[max_facets] = self._to_hpolytope(max_facets)
        return self.__dict__["_paired_cache"][max_facets]

    def _to_hpolytope(self, max_facets: int) -> HPolytope:
        blocks = self.blocks if self.blocks and self._blocks_are_valid() else (tuple(range(self.dim)),)
        Fs, gs = [], []
        Fp, lo, up = [], [], []
        done: dict[tuple[bytes, ...], tuple[Array, Array]] = {}  # blocks with the same data (identical axes): once
        for b in blocks:
            idx = np.array(b)
            cols = np.flatnonzero(np.any(self.G[idx] != 0, axis=0))
            c_b, G_b = self.c[idx], self.G[np.ix_(idx, cols)]
            key = exact_key(c_b, G_b)
            if key not in done:
                sub = Zonotope(c_b, G_b)
                if "_reduced_tol" in self.__dict__:  # a valid block of a reduced set: its columns are the same vectors
                    sub._mark_reduced(self.__dict__["_reduced_tol"])
                done[key] = sub._facets_dense(max_facets)
            F, g = done[key]
            Ff = np.zeros((F.shape[0], self.dim))
            Ff[:, idx] = F
            Fs.append(Ff)
            gs.append(g)
            k = F.shape[0] // 2  # _facets_dense returns [N; −N]
            Fp.append(Ff[:k])
            up.append(g[:k])
            lo.append(-g[k:])
        paired = (np.vstack(Fp), np.concatenate(lo), np.concatenate(up))
        for a in paired:
            a.setflags(write=False)  # cached and shared, like the set's own data
        self.__dict__.setdefault("_paired_cache", {})[max_facets] = paired
        return HPolytope(np.vstack(Fs), np.concatenate(gs))

    def _blocks_are_valid(self) -> bool:
        """Whether the blocks partition the coordinates and no generator has non-zeros in two blocks."""
        sizes = [len(b) for b in self.blocks]
        if min(sizes, default=1) == 0 or sum(sizes) != self.dim:
            return False
        idx = np.fromiter((i for b in self.blocks for i in b), dtype=np.intp, count=self.dim)
        # dim indices, each in range and none twice: every coordinate in exactly one block
        if self.dim and (idx.min() < 0 or idx.max() >= self.dim or np.bincount(idx, minlength=self.dim).max() != 1):
            return False
        label = np.empty(self.dim, dtype=np.intp)
        label[idx] = np.repeat(np.arange(len(sizes)), sizes)
        if self.G.shape[1] == 0:
            return True
        nz = self.G != 0  # each generator's non-zeros must carry one block's label
        lab = label[:, None]
        lo = np.where(nz, lab, self.dim).min(axis=0)
        hi = np.where(nz, lab, -1).max(axis=0)
        used = nz.any(axis=0)
        return bool(np.all(lo[used] == hi[used]))

    def contains_point(self, x: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether ``x ∈ Z``, within ``tol`` (on the facet description of Z)."""
        H = self.to_hpolytope()
        return H.contains_point(x, tol)

    def vertices_2d(self) -> Array:
        """Vertices of a 2-D zonotope in counter-clockwise order (for plots)."""
        if self.dim != 2:
            raise ConfigurationError(f"vertices_2d needs a 2-D zonotope; this one is {self.dim}-D")
        G = self.reduced().G
        G = np.where((G[1] < 0) | ((G[1] == 0) & (G[0] < 0)), -G, G)
        ang = np.arctan2(G[1], G[0])
        G = G[:, np.argsort(ang)]
        start = self.c - G.sum(axis=1)
        pts = [start]
        for j in range(G.shape[1]):
            pts.append(pts[-1] + 2 * G[:, j])
        for j in range(G.shape[1]):
            pts.append(pts[-1] - 2 * G[:, j])
        return np.array(pts[:-1])

    def project(self, idx: ArrayLike) -> Zonotope:
        """The projection onto the coordinates ``idx``."""
        i = np.atleast_1d(np.asarray(idx)) if not isinstance(idx, dict | str | bytes) else np.asarray([idx])
        if i.dtype.kind not in "iu" or i.ndim != 1 or i.size == 0 or (i < 0).any() or (i >= self.dim).any():
            raise ConfigurationError(f"Zonotope.project: idx must be coordinates in 0…{self.dim - 1} (integers); got "
                                     f"{idx!r:.60}")
        return Zonotope(self.c[i], self.G[i])

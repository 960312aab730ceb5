"""H-polytopes ``{x : F x ≤ g}`` and V-polytopes (convex hulls of points).

Support functions of H-polytopes are LPs (HiGHS through scipy); Pontryagin differences ``P ⊖ S`` of an
H-polytope by any compact set with a support function are exact: ``{x : F x ≤ g − h_S(F_i)}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

from rampc._checked import check_fields
from rampc._inputs import ReadOnlyRecord, point, real_array, tolerance
from rampc.errors import ConfigurationError, EmptyTightenedSetError, SetComputationError
from rampc.linear.lti import Array, as_matrix


class SupportSet(Protocol):
    @property
    def dim(self) -> int: ...

    def support(self, d: ArrayLike) -> Array | float: ...


def _directions(d: ArrayLike, dim: int) -> tuple[Array, bool]:
    D = real_array(d, "support direction")
    single = D.ndim == 1
    D = np.atleast_2d(D)
    if D.ndim != 2 or D.shape[1] != dim:
        raise ConfigurationError(f"support direction must have {dim} entries; got shape {np.shape(d)}")
    if not np.isfinite(D).all():
        bad = D[~np.isfinite(D).all(axis=1)][:3].tolist()
        raise ConfigurationError(f"support directions must be finite; got {bad}")
    return D, single


def _check_set(what: str, S: object, dim: int) -> None:
    """Refuse an argument that is not a set of dimension ``dim`` (anything with ``dim`` and ``support``)."""
    if not (hasattr(S, "support") and isinstance(getattr(S, "dim", None), int)):
        raise ConfigurationError(f"{what} takes a set (Zonotope, HPolytope or VPolytope); got {type(S).__name__}")
    if S.dim != dim:  # type: ignore[attr-defined]
        raise ConfigurationError(f"{what}: the sets live in R^{dim} and R^{S.dim}")  # type: ignore[attr-defined]


@dataclass(frozen=True)
class HPolytope(ReadOnlyRecord):
    """The polytope ``{x : F x ≤ g}``; rows with ``g = +inf`` are allowed (and ignored).

    Parameters
    ----------
    F : ndarray, shape (m, n)
        Row normals.
    g : ndarray, shape (m,)
        Offsets (``+inf``: no bound; NaN is refused).
    """

    F: Array
    g: Array

    def __post_init__(self) -> None:
        F = real_array(self.F, "H-polytope normals F", copy=True)
        if F.ndim != 2:
            raise ConfigurationError(f"F must be a matrix; got shape {F.shape}")
        g = real_array(self.g, "H-polytope offsets g", copy=True).ravel()
        if g.size != F.shape[0]:
            raise ConfigurationError(f"g must have {F.shape[0]} entries (one per row of F); got {g.size}")
        if not np.all(np.isfinite(F)) or np.any(np.isnan(g)):
            raise ConfigurationError("H-polytope data contains NaN (or inf in F)")
        F.setflags(write=False)
        g.setflags(write=False)
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "g", g)

    @classmethod
    def box(cls, lower: ArrayLike, upper: ArrayLike) -> HPolytope:
        """The box ``lower ≤ x ≤ upper`` (±inf: no bound)."""
        lo = real_array(lower, "box lower bounds").ravel()
        hi = real_array(upper, "box upper bounds").ravel()
        if lo.size != hi.size:
            raise ConfigurationError(f"box bounds differ in length: {lo.size} vs {hi.size}")
        if np.any(lo > hi):
            i = int(np.flatnonzero(lo > hi)[0])
            raise ConfigurationError(f"box is empty: lower[{i}] = {lo[i]} > upper[{i}] = {hi[i]}")
        n = lo.size
        return cls(np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([hi, -lo]))

    @property
    def dim(self) -> int:
        """The dimension n."""
        return int(self.F.shape[1])

    def _finite(self) -> tuple[Array, Array]:
        m = np.isfinite(self.g)
        return self.F[m], self.g[m]

    def _finite_scaled(self) -> tuple[Array, Array, float]:
        """The finite rows with their offsets divided by σ, the power of two that brings the largest into
        [0.5, 1): HiGHS's tolerances are absolute (1e-7), so an LP on offsets of 1e-9 took a point violating
        them all for feasible. A point of the scaled set times σ is a point of this one (exactly)."""
        F, g = self._finite()
        sigma = lp_offset_scale(g)
        return F, g / sigma, sigma

    def support(self, d: ArrayLike) -> Array | float:
        """``h(d) = max_{x∈P} dᵀx`` (+inf if unbounded in d); raises on an empty polytope."""
        D, single = _directions(d, self.dim)
        F, g, sigma = self._finite_scaled()
        out = np.empty(D.shape[0])
        for i, di in enumerate(D):
            res = linprog(-di, A_ub=F, b_ub=g, bounds=[(None, None)] * self.dim, method="highs")
            if res.status == 2:
                raise SetComputationError("support function of an empty H-polytope")
            if res.status not in (0, 3):  # (e.g. a direction of 1e300: HiGHS cannot scale it)
                raise SetComputationError(f"support function in direction {i}: the LP failed ({res.message}); "
                                          "scale the direction (h(λd) = λ h(d))")
            out[i] = np.inf if res.status == 3 else -res.fun * sigma
        return float(out[0]) if single else out

    def unbounded_coordinates(self) -> NDArray[np.intp]:
        """Indices ``i`` along which ``x_i`` is unbounded above or below (2n LPs; empty: bounded)."""
        E = np.vstack([np.eye(self.dim), -np.eye(self.dim)])
        h = np.atleast_1d(self.support(E))
        return np.flatnonzero(~np.isfinite(h[: self.dim]) | ~np.isfinite(h[self.dim :]))

    def is_empty(self) -> bool:
        """Whether no point satisfies the rows: ``False`` at once when a candidate point satisfies every row (the
        origin, or the least-squares centre of the two-sided rows' midpoints: a box's centre), else an LP."""
        F, g = self._finite()
        if F.shape[0] == 0 or np.all(g >= 0):
            return False
        Fp, lo, up = paired_rows(F, g)
        both = np.isfinite(lo)
        if both.any():
            x = np.linalg.lstsq(Fp[both], 0.5 * (lo[both] + up[both]), rcond=None)[0]
            if np.all(F @ x <= g):
                return False
        res = linprog(np.zeros(self.dim), A_ub=F, b_ub=g / lp_offset_scale(g), bounds=[(None, None)] * self.dim,
                      method="highs")  # (on offsets of order 1: _finite_scaled)
        return bool(res.status == 2)

    def contains_point(self, x: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether ``x`` satisfies every row within ``tol``."""
        xv = point(x, self.dim, "contains_point: x")
        tol = tolerance(tol, "contains_point: tol")
        F, g = self._finite()
        return bool(np.all(F @ xv <= g + tol))

    def contains(self, other: SupportSet, tol: float = 1e-9) -> bool:
        """``other ⊆ self``, exact through the support of ``other`` on every facet normal of ``self``."""
        _check_set("contains", other, self.dim)
        tol = tolerance(tol, "contains: tol")
        F, g = self._finite()
        h = np.atleast_1d(other.support(F))
        return bool(np.all(h <= g + tol))

    def pontryagin_difference(self, S: SupportSet, names: list[str] | None = None) -> HPolytope:
        """``P ⊖ S = {x : x ⊕ S ⊆ P}``, exact; refuses an empty result naming the constraint."""
        _check_set("pontryagin_difference", S, self.dim)
        if names is not None and (not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names)
                                  or len(names) != self.F.shape[0]):
            raise ConfigurationError(f"pontryagin_difference: names must be a list of {self.F.shape[0]} strings, one "
                                     f"per row; got {names!r:.60}")
        h = np.atleast_1d(S.support(self.F))
        g_new = self.g - h
        out = HPolytope(self.F, g_new)
        if out.is_empty():
            label = (lambda i: names[i]) if names else (lambda i: f"row {i}")
            Fp, lo, up = paired_rows(self.F, self.g)
            hp = np.atleast_1d(S.support(Fp))
            hm = np.atleast_1d(S.support(-Fp))
            width = up - lo
            shrink = hp + hm
            bad = np.flatnonzero(np.isfinite(width) & (width < shrink))
            if bad.size:
                i = int(bad[np.argmax((shrink - width)[bad])])
                r_up = int(np.flatnonzero(np.all(np.isclose(self.F, Fp[i]), axis=1))[0])
                raise EmptyTightenedSetError(
                    f"P ⊖ S is empty: the constraint {label(r_up)} and its opposite bound an interval of width "
                    f"{width[i]:.6g}, but the support of S in the two directions takes {hp[i]:.6g} + {hm[i]:.6g} "
                    f"= {shrink[i]:.6g}. Shrink the disturbance set (Γ, the tube's W) or relax the constraint."
                )
            raise EmptyTightenedSetError(
                "P ⊖ S is empty: the tightened rows F x ≤ g − h_S(F) have no common point; the largest "
                f"tightening is {float(np.max(h)):.6g} on {label(int(np.argmax(h)))}. Shrink the disturbance set."
            )
        return out

    def linear_map_inverse(self, M: ArrayLike) -> HPolytope:
        """``{x : M x ∈ P}``."""
        M2 = as_matrix("M", M)
        if M2.shape[0] != self.dim or not np.isfinite(M2).all():
            raise ConfigurationError(f"linear_map_inverse: M must be a finite matrix with {self.dim} rows; got shape "
                                     f"{M2.shape}")
        return HPolytope(self.F @ M2, self.g)

    def intersect(self, other: HPolytope) -> HPolytope:
        """The intersection (the rows of both)."""
        _check_set("intersect", other, self.dim)
        if not isinstance(other, HPolytope):
            raise ConfigurationError(f"intersect takes an HPolytope; got {type(other).__name__}")
        return HPolytope(np.vstack([self.F, other.F]), np.concatenate([self.g, other.g]))

    def interior_point(self) -> Array:
        """Chebyshev centre (raises if empty or unbounded)."""
        F, g, sigma = self._finite_scaled()
        nrm = np.linalg.norm(F, axis=1)
        c = np.zeros(self.dim + 1)
        c[-1] = -1.0
        res = linprog(c, A_ub=np.hstack([F, nrm[:, None]]), b_ub=g, bounds=[(None, None)] * self.dim + [(0, None)],
                      method="highs")
        if res.status != 0:
            raise SetComputationError(f"no Chebyshev centre (HiGHS status {res.status}: {res.message})")
        return np.asarray(res.x[:-1]) * sigma

    def vertices(self) -> Array:
        """Vertices of a bounded polytope (2-D / 3-D use; any dimension works for small cases)."""
        F, g = self._finite()
        x0 = self.interior_point()
        hs = HalfspaceIntersection(np.hstack([F, -g[:, None]]), x0)
        V = hs.intersections
        if self.dim == 2:
            hull = ConvexHull(V)
            return np.asarray(V[hull.vertices])
        return np.unique(np.round(V, 12), axis=0)


@dataclass(frozen=True)
class VPolytope(ReadOnlyRecord):
    """The convex hull of the rows of ``V``.

    Parameters
    ----------
    V : ndarray, shape (k, n)
        The points (vertices or a superset of them).
    """

    V: Array

    def __post_init__(self) -> None:
        check_fields(self)
        V = np.atleast_2d(np.array(self.V, dtype=float, copy=True))
        if not np.all(np.isfinite(V)):
            raise ConfigurationError("V-polytope vertices must be finite")
        V.setflags(write=False)
        object.__setattr__(self, "V", V)

    @property
    def dim(self) -> int:
        """The dimension n."""
        return int(self.V.shape[1])

    def support(self, d: ArrayLike) -> Array | float:
        """The support function ``h(d) = max_v dᵀv`` for one or several directions (rows of ``d``)."""
        D, single = _directions(d, self.dim)
        h = (self.V @ D.T).max(axis=0)
        return float(h[0]) if single else h

    def minkowski_sum(self, other: VPolytope) -> VPolytope:
        """The Minkowski sum (all pairwise sums of the points)."""
        S = (self.V[:, None, :] + other.V[None, :, :]).reshape(-1, self.dim)
        if S.shape[0] > self.dim + 1:
            try:
                S = S[ConvexHull(S).vertices]
            except Exception:  # degenerate (lower-dimensional) sums keep all points
                pass
        return VPolytope(S)

    def to_hpolytope(self) -> HPolytope:
        """The facet description (scipy's convex hull; full-dimensional sets)."""
        hull = ConvexHull(self.V)
        return HPolytope(hull.equations[:, :-1], -hull.equations[:, -1])


def lp_offset_scale(*offsets: ArrayLike) -> float:
    """The power of two σ that brings the largest finite non-zero offset into [0.5, 1) (1.0 if there is none): an
    LP on offsets divided by σ, its solution times σ, is the same LP on data of order 1 (exact in floating
    point), where HiGHS's absolute tolerances (1e-7) mean what they say."""
    v = np.concatenate([np.abs(np.asarray(o, dtype=float)).ravel() for o in offsets])
    v = v[np.isfinite(v) & (v > 0)]
    return math.ldexp(1.0, math.frexp(float(v.max()))[1]) if v.size else 1.0


def paired_rows(F: Array, g: Array, tol: float = 1e-12) -> tuple[Array, Array, Array]:
    """Write ``F x ≤ g`` as double-sided rows ``lo ≤ F' x ≤ up`` by pairing opposite normals (exact).

    Returns ``(F', lo, up)``; unpaired rows get ``lo = −inf``.
    """
    F = np.asarray(F, dtype=float)
    g = np.asarray(g, dtype=float)
    m, n = F.shape
    used = np.zeros(m, dtype=bool)
    rows, lo, up = [], [], []
    scale = np.maximum(np.abs(F).max(axis=1, initial=0.0), 1e-300)
    Fn = F / scale[:, None]
    keys = (np.round(Fn, 12) + 0.0).tolist()  # + 0.0: −0.0 and 0.0 hash alike
    neg = (np.round(-Fn, 12) + 0.0).tolist()
    key = {tuple(r): i for i, r in enumerate(keys)}
    for i in range(m):
        if used[i]:
            continue
        used[i] = True
        j = key.get(tuple(neg[i]))
        if j is not None and not used[j] and float(np.max(np.abs(Fn[j] + Fn[i]))) <= tol:
            used[j] = True
            rows.append(F[i])
            up.append(g[i])
            lo.append(-g[j] * scale[i] / scale[j])
        else:
            rows.append(F[i])
            up.append(g[i])
            lo.append(-np.inf)
    return np.array(rows).reshape(-1, n), np.array(lo), np.array(up)

"""Discrete-time LTI systems in state-space form, and the helpers the paper needs.

Conventions: ``x(k+1) = A x(k) + B u(k)``, ``y(k) = C x(k) + D u(k)``; sample time ``dt`` in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from rampc._checked import check_fields, checked
from rampc._inputs import ReadOnlyRecord, real_array
from rampc.errors import ConfigurationError, DesignConditionError

Array = NDArray[np.float64]


def exact_key(*arrays: ArrayLike) -> tuple[bytes, ...]:
    """A hashable key of the exact data of ``arrays`` (as float64): each one's shape and bytes. Equal keys mean
    equal data bit for bit, so a computation on them can be reused (identical blocks of a system, computed once)."""
    out: list[bytes] = []
    for a in arrays:
        v = np.ascontiguousarray(a, dtype=float)
        out += [str(v.shape).encode(), v.tobytes()]
    return tuple(out)


def as_matrix(name: str, value: ArrayLike, shape: tuple[int | None, int | None] | None = None) -> Array:
    """Return ``value`` as a 2-D float array (a copy), checking its shape and finiteness (real numbers only:
    :func:`rampc._inputs.real_array`)."""
    arr = real_array(value, name, copy=True)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise ConfigurationError(f"{name} must be a matrix; got an array with shape {np.shape(value)}")
    if shape is not None:
        for i, want in enumerate(shape):
            if want is not None and arr.shape[i] != want:
                want_txt = ", ".join("?" if s is None else str(s) for s in shape)
                raise ConfigurationError(f"{name} must have shape ({want_txt}); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"{name} contains NaN or inf")
    return arr


def as_vector(name: str, value: ArrayLike, n: int | None = None) -> Array:
    """Return ``value`` as a 1-D float array (a copy), checking its length and finiteness (real numbers only)."""
    arr = real_array(value, name, copy=True).ravel()
    if n is not None and arr.size != n:
        raise ConfigurationError(f"{name} must have {n} entries; got {arr.size} (shape {np.shape(value)})")
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"{name} contains NaN or inf: {arr.tolist()}")
    return arr


@checked(shapes={"A": "n n"})
def spectral_radius(A: ArrayLike) -> float:
    """Largest eigenvalue modulus of a square matrix.

    Parameters
    ----------
    A : array_like, shape (n, n)
        A square matrix.

    Returns
    -------
    float
        ``max |λ_i(A)|``.
    """
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@checked(shapes={"A": "n n"})
def is_schur(A: ArrayLike, margin: float = 0.0) -> bool:
    """Whether every eigenvalue of ``A`` lies strictly inside the circle of radius ``1 − margin``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        A square matrix.
    margin : float, default 0.0
        Stability margin.

    Returns
    -------
    bool
        True for a Schur-stable ``A`` (with the margin).
    """
    if not 0 <= margin < 1:
        raise ConfigurationError(f"is_schur: margin must be in [0, 1); got {margin}")
    return spectral_radius(A) < 1.0 - margin


@checked(shapes={"A": "n n", "B": "n ..."})
def controllability_matrix(A: ArrayLike, B: ArrayLike) -> Array:
    """``[B, AB, …, A^{n−1}B]``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        The state matrix.
    B : array_like, shape (n, m)
        The input matrix (a vector is read as one column).

    Returns
    -------
    ndarray, shape (n, n·m)
        The controllability matrix; ``(A, B)`` is controllable iff its rank is n.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    cols = [B]
    for _ in range(A.shape[0] - 1):
        cols.append(A @ cols[-1])
    return np.hstack(cols)


@checked(shapes={"A": "n n", "B": "n ..."})
def is_controllable(A: ArrayLike, B: ArrayLike, tol: float = 1e-9) -> bool:
    """Whether ``(A, B)`` is controllable: the rank test on ``[B, AB, …, A^{n−1}B]``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    tol : float, default 1e-9
        Relative tolerance of the rank test: the smallest singular value must exceed ``tol`` times the largest
        (relative only, so the answer does not depend on the unit of the input: a triple integrator sampled at
        1 kHz has singular values 1.7e-3, 1.4e-6, 4.1e-10 and is controllable).

    Returns
    -------
    bool
        True when the controllability matrix has rank n.
    """
    if not 0 <= tol < 1:
        raise ConfigurationError(f"is_controllable: tol must be in [0, 1); got {tol}")
    Mc = controllability_matrix(A, B)
    s = np.linalg.svd(Mc, compute_uv=False)
    return bool(s.size and s[-1] > tol * s[0]) and np.linalg.matrix_rank(Mc) == np.shape(A)[0]


@dataclass(frozen=True)
class StateSpace(ReadOnlyRecord):
    """A discrete-time LTI system ``x+ = A x + B u``, ``y = C x + D u`` with sample time ``dt`` [s].

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix.
    B : ndarray, shape (n, m)
        Input matrix.
    C : ndarray, shape (p, n)
        Output matrix.
    D : ndarray, shape (p, m)
        Feed-through matrix.
    dt : float, default 1.0
        Sample time [s].
    """

    A: Array
    B: Array
    C: Array
    D: Array
    dt: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self)
        A = as_matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ConfigurationError(f"A must be square; got shape {A.shape}")
        B = as_matrix("B", self.B, (n, None))
        C = as_matrix("C", np.atleast_2d(self.C), (None, n)) if n else np.zeros((np.shape(self.D)[0], 0))
        D = as_matrix("D", self.D, (C.shape[0], B.shape[1]))
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigurationError(f"dt must be a positive number of seconds; got {self.dt}")
        for name, val in (("A", A), ("B", B), ("C", C), ("D", D)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)

    @property
    def n_states(self) -> int:
        """The number of states."""
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        """The number of inputs."""
        return int(self.B.shape[1])

    @property
    def n_outputs(self) -> int:
        """The number of outputs."""
        return int(self.C.shape[0])

    def is_stable(self) -> bool:
        """Whether A is Schur stable."""
        return is_schur(self.A)

    def series(self, other: StateSpace) -> StateSpace:
        """``other ∘ self``: the output of ``self`` drives ``other`` (transfer function ``other(z) self(z)``)."""
        if other.n_inputs != self.n_outputs:
            raise ConfigurationError(
                f"series: {self.n_outputs} outputs cannot drive a system with {other.n_inputs} inputs"
            )
        n1, n2 = self.n_states, other.n_states
        A = np.block([[self.A, np.zeros((n1, n2))], [other.B @ self.C, other.A]])
        B = np.vstack([self.B, other.B @ self.D])
        C = np.hstack([other.D @ self.C, other.C])
        D = other.D @ self.D
        return StateSpace(A, B, C, D, self.dt)

    def __matmul__(self, other: StateSpace) -> StateSpace:
        """``self @ other`` is the transfer-function product ``self(z) other(z)``."""
        return other.series(self)

    def __sub__(self, other: StateSpace) -> StateSpace:
        """Parallel connection ``self(z) − other(z)`` (same input and output sizes)."""
        if (self.n_inputs, self.n_outputs) != (other.n_inputs, other.n_outputs):
            raise ConfigurationError("parallel connection needs equal input and output sizes")
        A = sla.block_diag(self.A, other.A)
        B = np.vstack([self.B, other.B])
        C = np.hstack([self.C, -other.C])
        return StateSpace(A, B, C, self.D - other.D, self.dt)

    def scale_output(self, M: ArrayLike) -> StateSpace:
        """The system with its outputs multiplied by the matrix ``M`` (``y → M y``)."""
        M = np.atleast_2d(np.asarray(M, dtype=float))
        return StateSpace(self.A, self.B, M @ self.C, M @ self.D, self.dt)

    def scale_input(self, M: ArrayLike) -> StateSpace:
        """The system with its inputs multiplied by the matrix ``M`` (``u → M u``)."""
        M = np.atleast_2d(np.asarray(M, dtype=float))
        return StateSpace(self.A, self.B @ M, self.C, self.D @ M, self.dt)

    def dcgain(self) -> Array:
        """``C (I − A)^{-1} B + D``; requires 1 not to be an eigenvalue of A."""
        n = self.n_states
        return self.C @ np.linalg.solve(np.eye(n) - self.A, self.B) + self.D

    def impulse(self, n_samples: int) -> Array:
        """Impulse response ``h(k)``, shape ``(n_samples, n_outputs, n_inputs)``; ``h(0) = D``."""
        out = np.empty((n_samples, self.n_outputs, self.n_inputs))
        if n_samples == 0:
            return out
        out[0] = self.D
        S = self.B.copy()
        for k in range(1, n_samples):
            out[k] = self.C @ S
            S = self.A @ S
        return out

    def simulate(self, u: ArrayLike, x0: ArrayLike | None = None) -> tuple[Array, Array]:
        """Simulate from ``x0`` (zero by default); ``u`` has shape ``(T, n_inputs)``. Returns ``(x, y)``."""
        U = np.asarray(u, dtype=float).reshape(-1, self.n_inputs)
        x = np.zeros(self.n_states) if x0 is None else as_vector("x0", x0, self.n_states)
        xs = np.empty((U.shape[0] + 1, self.n_states))
        ys = np.empty((U.shape[0], self.n_outputs))
        xs[0] = x
        for k, uk in enumerate(U):
            ys[k] = self.C @ x + self.D @ uk
            x = self.A @ x + self.B @ uk
            xs[k + 1] = x
        return xs, ys


@checked()
def tf2ss(num: ArrayLike, den: ArrayLike, dt: float) -> StateSpace:
    """SISO transfer function in powers of ``z`` (highest first) → controllable-canonical state space.

    Parameters
    ----------
    num, den : array_like
        Numerator and denominator coefficients, highest power first; ``len(num) ≤ len(den)``.
    dt : float
        Sample time [s].

    Returns
    -------
    StateSpace
        A realisation with one input and one output.
    """
    nu: Array = np.atleast_1d(np.asarray(num, dtype=float))
    de: Array = np.atleast_1d(np.asarray(den, dtype=float))
    nu = np.asarray(np.trim_zeros(nu, "f"), dtype=float) if np.any(nu) else np.zeros(1)
    de = np.asarray(np.trim_zeros(de, "f"), dtype=float)
    if de.size == 0:
        raise ConfigurationError("transfer function denominator is zero")
    if nu.size > de.size:
        raise ConfigurationError(
            f"transfer function is improper: numerator degree {nu.size - 1} > denominator degree {de.size - 1}"
        )
    nu = nu / de[0]
    de = de / de[0]
    n = de.size - 1
    nu = np.concatenate([np.zeros(de.size - nu.size), nu])
    D = np.array([[nu[0]]])
    if n == 0:
        return StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), D, dt)
    b = nu[1:] - nu[0] * de[1:]
    A = np.zeros((n, n))
    A[0, :] = -de[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = b.reshape(1, n)
    return StateSpace(A, B, C, D, dt)


@checked(shapes={"A_c": "n n", "B_c": "n m"})
def zoh(A_c: ArrayLike, B_c: ArrayLike, dt: float) -> tuple[Array, Array]:
    """Zero-order-hold discretisation of ``ẋ = A_c x + B_c u`` with sample time ``dt`` [s].

    Parameters
    ----------
    A_c : array_like, shape (n, n)
        Continuous-time state matrix.
    B_c : array_like, shape (n, m)
        Continuous-time input matrix.
    dt : float
        Sample time [s], > 0.

    Returns
    -------
    A : ndarray, shape (n, n)
        ``e^{A_c dt}``.
    B : ndarray, shape (n, m)
        ``∫₀^dt e^{A_c s} ds B_c``.
    """
    A_c = as_matrix("A_c", A_c)
    n = A_c.shape[0]
    B_c = as_matrix("B_c", B_c, (n, None))
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigurationError(f"dt must be a positive number of seconds; got {dt}")
    m = B_c.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A_c * dt
    M[:n, n:] = B_c * dt
    E = sla.expm(M)
    return E[:n, :n].copy(), E[:n, n:].copy()


def dlqr(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike) -> tuple[Array, Array]:
    """Discrete LQR: ``u = −K x`` optimal for ``Σ xᵀQx + uᵀRu`` on ``x+ = A x + B u``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight, positive semidefinite.
    R : array_like, shape (m, m)
        Input weight, positive definite.

    Returns
    -------
    K : ndarray, shape (m, n)
        The optimal gain (``u = −K x``).
    P : ndarray, shape (n, n)
        The stabilising solution of the discrete algebraic Riccati equation.
    """
    A = as_matrix("A", A)
    B = as_matrix("B", B, (A.shape[0], None))
    Q = as_matrix("Q", Q, A.shape)
    R = as_matrix("R", R, (B.shape[1], B.shape[1]))
    # K is the same for c·Q, c·R (c > 0) and P is c times as large, but scipy's solver is not: with both weights
    # × 1e-12 or × 1e12 its P missed the verification below (relative residual 6e-8 and 1e-8; × 1e±20: 0.6 and
    # 1e-4). Weights whose largest entry is outside [2⁻¹⁶, 2¹⁶] are solved divided by the power of two nearest to
    # it (exact: the same equation), P multiplied back; weights inside are solved as given (the same floats as
    # before this rescaling existed)
    peak = max(float(np.max(np.abs(Q), initial=0.0)), float(np.max(np.abs(R), initial=0.0)))
    shift = 0
    if 0.0 < peak < math.inf and not 2.0**-16 <= peak <= 2.0**16:
        shift = round(math.log2(peak))
        Q, R = np.ldexp(Q, -shift), np.ldexp(R, -shift)
    try:
        with np.errstate(all="ignore"):  # (its result is verified below, with the numbers, instead)
            P = sla.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignConditionError(
            f"the discrete Riccati equation has no stabilising solution ({exc}); "
            "check that (A, B) is stabilisable and Q ⪰ 0, R ≻ 0"
        ) from exc
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    # verified: the equation's residual relative to its terms (≈ 1e-15 for sane weights; scipy's solver returns
    # a wrong P without a word once Q and R span ≈ 100 decades), and the closed loop A − B K Schur stable
    APA = A.T @ P @ A
    res = float(np.max(np.abs(APA - P - A.T @ P @ B @ K + Q), initial=0.0))
    scale = max(float(np.max(np.abs(Q), initial=0.0) + np.max(np.abs(APA), initial=0.0)
                      + np.max(np.abs(P), initial=0.0)), np.finfo(float).tiny)
    rho = spectral_radius(A - B @ K)
    if not (np.isfinite(res) and res <= DARE_RESIDUAL_TOL * scale):
        qr = np.linalg.eigvalsh(0.5 * (Q + Q.T)).max() / np.linalg.eigvalsh(0.5 * (R + R.T)).min()
        raise DesignConditionError(
            f"the discrete Riccati equation's solution is not accurate: relative residual "
            f"{res / scale:.2e} (tolerance {DARE_RESIDUAL_TOL:.0e}); the weights' ratio λmax(Q)/λmin(R) "
            f"is {qr:.3g}: rescale Q and R to within ≈ 1e12 of each other"
        )
    if not rho < 1.0:
        raise DesignConditionError(
            f"the Riccati solution does not stabilise the loop: spectral radius of A − BK is {rho:.6g} ≥ 1, so a mode "
            "of A on or outside the unit circle is not penalised by Q ((A, Q) not detectable) or (A, B) is not "
            "stabilisable; give Q weight on every such mode"
        )
    return K, (np.ldexp(P, shift) if shift else P)


#: the relative residual of a Riccati solution that :func:`dlqr` accepts
DARE_RESIDUAL_TOL = 1e-8


def place_poles(A: ArrayLike, b: ArrayLike, poles: ArrayLike) -> Array:
    """Single-input pole placement (Ackermann): ``k`` with ``eig(A − b kᵀ) = poles``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    b : array_like, shape (n,)
        Input vector; ``(A, b)`` must be controllable.
    poles : array_like, shape (n,)
        The desired eigenvalues (complex ones in conjugate pairs).

    Returns
    -------
    ndarray, shape (n,)
        The gain ``k``.

    Raises
    ------
    ConfigurationError
        Wrong shapes, or ``(A, b)`` not controllable.
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    b = as_vector("b", b, n).reshape(n, 1)
    pa = np.asarray(poles)
    if pa.dtype.kind not in "fiuc":
        raise ConfigurationError(f"place_poles: poles must be numbers (real or complex); got {pa.dtype} values")
    poles = pa.astype(complex).ravel()
    if poles.size != n:
        raise ConfigurationError(f"place_poles needs {n} poles; got {poles.size}")
    Mc = controllability_matrix(A, b)
    rank = int(np.linalg.matrix_rank(Mc))
    if rank < n:
        raise DesignConditionError(
            f"(A, b) is not controllable (controllability matrix rank {rank} < {n}); the poles cannot be placed"
        )
    coeffs = np.real(np.poly(poles))
    phi = np.zeros((n, n))
    eye = np.eye(n)
    for c in coeffs:
        phi = phi @ A + c * eye
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return np.asarray(e_n @ np.linalg.solve(Mc, phi), dtype=float)


@checked(shapes={"A_m": "n n", "b_m": "n", "c_m": "n"})
def reference_gain(A_m: ArrayLike, b_m: ArrayLike, c_m: ArrayLike) -> float:
    """``k_g = (c_mᵀ (I − A_m)^{-1} b_m)^{-1}`` of the control law (5): unit DC gain from ``r`` to ``y = c_mᵀx``.

    Parameters
    ----------
    A_m : array_like, shape (n, n)
        The closed-loop state matrix ``A − b_m k_mᵀ`` (Schur).
    b_m : array_like, shape (n,)
        Input vector.
    c_m : array_like, shape (n,)
        Output vector.

    Returns
    -------
    float
        ``k_g``.
    """
    A_m = as_matrix("A_m", A_m)
    n = A_m.shape[0]
    b = as_vector("b_m", b_m, n)
    c = as_vector("c_m", c_m, n)
    try:
        x = np.linalg.solve(np.eye(n) - A_m, b)
    except np.linalg.LinAlgError:
        raise DesignConditionError("I − A_m is singular (A_m has the eigenvalue 1): the DC gain is infinite, so k_g "
                                   "is undefined; A_m must be Schur (place the poles of A − b_m k_mᵀ inside the "
                                   "unit circle)") from None
    dc = float(c @ x)
    # relative to the products' size (|c|ᵀ|x|): the gain's own units (of b_m, of c_m) do not decide, a cancellation
    # to rounding does
    scale = float(np.abs(c) @ np.abs(x))
    if not abs(dc) > 1e-12 * scale:
        raise DesignConditionError(
            f"c_mᵀ(I − A_m)⁻¹b_m = {dc:.3g} (of terms up to {scale:.3g}): the output has no DC gain from the input, "
            "so k_g is undefined"
        )
    return 1.0 / dc

"""The step's kernel (rampc._kernel) compiled and as plain numpy: the same answers (with RAMPC_JIT=0 both runs
are the plain code, and the tests still check the answers against their formulas and the library's solves).

Every kernel function is one implementation that runs both compiled (numba) and as it is; here each is run both
ways on the data of the default quadrotor's tube and nominal MPC in a closed loop past the obstacle (the previous
active set and at least one other outcome of the candidates are taken), and on the active-set solve's edge cases
(empty, one row, several, n rows, a dependent pair).
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

from conftest import integrator_axis
from mpc_fixtures import circle_window, obstacle_halfplanes, quad_mpc
from rampc import _kernel as K
from rampc.closed_loop import Cylinder
from rampc.closed_loop.obstacles import cylinder_generator
from rampc.errors import ConfigurationError, NonFiniteInputError
from rampc.mpc.core import _NO_B as K_NO_B
from rampc.mpc.core import _NO_HP as K_NO_HP
from rampc.mpc.qp import VALUE_LIMIT

# _active_solve's staged dynamic rows when the rows are dense (coefficients, M, H⁻¹M, built flags)
NO_STAGED = (np.zeros((0, 1)), np.zeros((0, 1, 1)), np.zeros((0, 1, 1)), np.zeros((0, 0, 0, 0)),
             np.zeros(0, dtype=np.int64))


def _stages(mpc):
    """The stages of the MPC's half-plane rows (the kernel's ``mpc_step`` derives them the same way)."""
    return np.arange(mpc._s0, mpc._s0 + mpc.qp.md, dtype=np.int64)


def _gram_table(mpc):
    """The MPC's packed Gram table of its half-plane rows (as the kernel's ``mpc_step`` views it)."""
    ns, nx = mpc.qp.md, mpc.nx
    o = int(mpc._mi[K.M_OTHP])
    return mpc._mf[o : o + nx * nx * ns * ns].reshape(nx, nx, ns, ns)


def _plain(f):
    """The uncompiled function (itself when the kernel runs uncompiled)."""
    return getattr(f, "py_func", f)


def test_the_test_environment_compiles_the_kernel() -> None:
    # numba is a dependency: unless RAMPC_JIT=0 asks for the plain code, the kernel must be compiled (CI exercises
    # the compiled path; the plain one is tested against it below)
    if os.environ.get("RAMPC_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        pytest.skip("RAMPC_JIT=0: the plain code was asked for")
    assert importlib.util.find_spec("numba") is not None
    assert K.JIT


def _both(f, *args):
    """f compiled and as plain Python on copies of the same arguments: (result, written arrays) for each."""
    out = []
    for fn in (f, _plain(f)):
        a = tuple(np.array(v, copy=True) if isinstance(v, np.ndarray) else v for v in args)
        out.append((fn(*a), a))
    return out


def _close(p, q) -> None:
    if isinstance(p, tuple):
        for u, v in zip(p, q, strict=True):
            _close(u, v)
    elif isinstance(p, np.ndarray):
        assert p.shape == q.shape and p.dtype.kind == q.dtype.kind
        # infinities (the bounds' "no bound") must match exactly; the scale is that of the finite entries
        fin = np.isfinite(q)
        assert np.array_equal(np.isfinite(p), fin) and np.array_equal(p[~fin], q[~fin], equal_nan=True)
        scale = float(np.abs(q[fin]).max(initial=0.0))
        np.testing.assert_allclose(p[fin], q[fin], rtol=1e-11, atol=1e-11 * (1.0 + scale))
    else:
        assert p == q or (np.isnan(p) and np.isnan(q))


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_compiled_and_plain_kernel_agree_along_a_closed_loop(kind: str) -> None:
    mpc = quad_mpc(kind)
    qp = mpc.qp
    N = mpc.N
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)
    rng = np.random.default_rng(7)
    x = circle_window(0, N)[0] + rng.normal(scale=0.02, size=mpc.nx)
    plan = None
    codes = set()
    for k in range(0, 120, 3):
        R = circle_window(k, N)
        a, b = gen(R, plan)
        # the fill
        xv, Rv, _, hp = mpc._check_inputs(x, R, None, (a, b))
        ah, bh = np.ascontiguousarray(hp[0]), np.ascontiguousarray(hp[1])
        if qp.fills != mpc._fills_seen:
            mpc._fill(xv, Rv, None, hp)
        res = _both(K.fill, mpc._mf, mpc._mi, xv, Rv.ravel(), ah, bh, True, False, mpc._zu, qp._bb, mpc._lz_c,
                    mpc._built, VALUE_LIMIT)
        _close(res[0][0], res[1][0])
        for i in (8, 9, 10, 11):  # zu, bounds, the half-plane rows' coefficients, the built flags
            _close(res[0][1][i], res[1][1][i])
        _, args = res[0]
        zu, bb, lz_c, built = args[8], args[9], args[10], args[11]
        assert not built.any()  # none in dense form yet
        # the coefficients: a_i / ‖a_iᵀ M_x,i‖ (rows with a zero normal: a_i itself)
        a_s = ah[mpc._s0 :]
        rows = np.einsum("ij,ijk->ik", a_s, mpc._lz_M)
        nrm = np.linalg.norm(rows, axis=1)
        want = a_s / np.where(nrm > 0, nrm, 1.0)[:, None]
        np.testing.assert_allclose(lz_c, want, rtol=1e-12, atol=1e-15)
        # their dense form (build_rows, both ways): the normalised rows a_iᵀ M_x,i and H⁻¹ of them
        qp._bb[:] = bb
        mpc._lz_c[:] = lz_c
        mpc._built[:] = 0
        b2 = _both(K.build_rows, qp._kf, qp._ki, qp._A, mpc._lz_c, mpc._lz_M, mpc._lz_HM, mpc._built)
        for i in (0, 2, 6):  # the packed H⁻¹ rows, the dense rows, the flags
            _close(b2[0][1][i], b2[1][1][i])
        qp._kf[:], qp._A[:], mpc._built[:] = b2[0][1][0], b2[0][1][2], b2[0][1][6]
        assert mpc._built.all()
        dyn, hdyn = qp.dynamic_rows, qp.dynamic_hinv_rows
        np.testing.assert_allclose(dyn, rows / np.where(nrm > 0, nrm, 1.0)[:, None], rtol=1e-12, atol=1e-14)
        # the rows' H⁻¹Â_iᵀ from the packed H⁻¹M_x: the product they stand for
        np.testing.assert_allclose(hdyn, dyn @ qp._Hinv, rtol=1e-9, atol=1e-12 * float(np.abs(hdyn).max()))
        # the rows, the tube's support, the candidates from the object's own warm start; the staged dynamic
        # rows evaluated on the recursion = their dense form
        z = rng.normal(size=mpc.nz)
        lz = (mpc._lz_c, _stages(mpc))
        r = _both(K.static_rows, qp._kf, qp._ki, qp._A, z, np.empty(qp.m), *lz)
        _close(r[0][1][4], r[1][1][4])
        dense = _both(K.static_rows, qp._kf, qp._ki, qp._A, z, np.empty(qp.m), np.zeros((0, 1)),
                      np.zeros(0, dtype=np.int64))
        np.testing.assert_allclose(r[0][1][4], dense[0][1][4], rtol=1e-12, atol=1e-12 * (1 + np.abs(z).max()))
        np.testing.assert_allclose(dense[0][1][4], qp._A @ z, rtol=1e-12, atol=1e-12 * (1 + np.abs(z).max()))
        if mpc.tube:
            _close(*(v[0] for v in _both(K.tube_support, mpc._mf, mpc._mi, ah)))
        g_act, g_side = qp._guess
        mpc._built[:] = 0  # the candidates build what they use (both ways, on copies)
        c = _both(K.candidates, qp._kf, qp._ki, qp._A, qp._bb, zu, g_act, g_side, qp.primal_tol, qp.dual_tol,
                  np.empty(mpc.nz), np.empty(qp.m), np.zeros(1 + 2 * mpc.nz, dtype=np.int64), np.empty(mpc.nz),
                  np.empty(K.REP), np.empty(2 * mpc.nz**2 + mpc.nz), np.zeros(1 + mpc.nz, dtype=np.int64), mpc._lz_c,
                  _stages(mpc), mpc._lz_M, mpc._lz_HM, _gram_table(mpc), mpc._built, np.empty((mpc.N + 1, mpc.nx)))
        mpc._built[:] = 1
        assert c[0][0] == c[1][0]
        codes.add(int(c[0][0]))
        if c[0][0] != K.NONE:
            kk = int(c[0][1][11][0])
            for i in (9,):  # z
                _close(c[0][1][i], c[1][1][i])
            _close(c[0][1][11][: 1 + kk], c[1][1][11][: 1 + kk])
            _close(c[0][1][12][:kk], c[1][1][12][:kk])
            _close(c[0][1][13], c[1][1][13])
            # the states buffer holds the verified z's staged states: the recursion from z's x_0 (the tube's) or
            # from 0 (the nominal MPC's staged rows: the measurement's part is in the bounds), bit for bit
            zc = c[0][1][9]
            x0 = zc[mpc._nU : mpc._nU + mpc.nx] if mpc.tube else np.zeros(mpc.nx)
            Xr = np.empty((mpc.N + 1, mpc.nx))
            K.rollout(*mpc._ab_csr, np.ascontiguousarray(x0), zc, mpc.nu, Xr)
            assert np.array_equal(c[0][1][22], Xr)
            _close(c[0][1][22], c[1][1][22])
        # advance the loop with the library's own solve
        sol = mpc.solve(x, R, halfplanes=(a, b))
        assert sol.ok
        plan = sol.x_plan
        x = sol.x_plan[1] + rng.normal(scale=0.005, size=mpc.nx)
    assert K.WARM in codes and len(codes) >= 2


def test_active_set_solve_edge_cases_agree() -> None:
    mpc = quad_mpc("tube")
    qp = mpc.qp
    mpc.solve(circle_window(0, mpc.N)[0], circle_window(0, mpc.N))
    zu = np.random.default_rng(1).normal(size=mpc.nz)
    n = mpc.nz
    sets = [np.zeros(0, dtype=np.int64), np.array([3], dtype=np.int64), np.array([0, 1, 2, 100], dtype=np.int64),
            np.array([5, 5 + 0], dtype=np.int64)[:1], np.arange(0, 2 * n, 2, dtype=np.int64)[:n]]
    for act in sets:
        side = np.where(np.arange(act.size) % 2 == 0, 1, -1).astype(np.int64)
        cache = (np.empty(n, dtype=np.int64), np.zeros(1, dtype=np.int64), np.empty((n, n)), np.empty((n, n)),
                 np.empty(n), *NO_STAGED)
        res = _both(K._active_solve, qp._kf, qp._ki, qp._A, act, side, zu, qp._bb, np.empty(n), np.empty(n),
                    np.empty(n), *cache)
        assert res[0][0] == res[1][0]
        if res[0][0]:
            _close(res[0][1][7], res[1][1][7])
            _close(res[0][1][8][: act.size], res[1][1][8][: act.size])
            _close(res[0][1][9][: act.size], res[1][1][9][: act.size])
            if act.size:  # the Gram diagonal Â_iH⁻¹Â_iᵀ the dual check's move reads
                gram = np.einsum("ij,ij->i", qp._A[act], np.linalg.solve(qp._H, qp._A[act].T).T)
                np.testing.assert_allclose(res[0][1][9][: act.size], gram, rtol=1e-9)
    # a dependent pair (the same row twice) is refused, both ways
    act = np.array([3, 3], dtype=np.int64)
    cache = (np.empty(n, dtype=np.int64), np.zeros(1, dtype=np.int64), np.empty((n, n)), np.empty((n, n)),
             np.empty(n), *NO_STAGED)
    res = _both(K._active_solve, qp._kf, qp._ki, qp._A, act, np.array([1, 1], dtype=np.int64), zu, qp._bb,
                np.empty(n), np.empty(n), np.empty(n), *cache)
    assert res[0][0] is False and res[1][0] is False


def test_tangent_halfplanes_agree_and_match_the_geometry() -> None:
    rng = np.random.default_rng(2)
    pts = np.ascontiguousarray(rng.normal(size=(21, 2)))
    (a1, b1), (a2, b2) = (v[1][6:8] for v in _both(K.tangent_halfplanes, pts, 0.3, -0.2, 0.9, 0, 2,
                                                    np.zeros((pts.shape[0], 6)), np.empty(pts.shape[0]), 0.0, 0.0))
    _close(a1, a2)
    _close(b1, b2)
    d = pts - np.array([0.3, -0.2])
    n = d / np.linalg.norm(d, axis=1, keepdims=True)
    np.testing.assert_allclose(-a1[:, [0, 2]], n, rtol=1e-14)
    # the tangent point c + 0.9 n lies on the boundary a·x = b
    tp = np.array([0.3, -0.2]) + 0.9 * n
    np.testing.assert_allclose(np.einsum("ij,ij->i", a1[:, [0, 2]], tp), b1, rtol=1e-13, atol=1e-14)
    # the generator: at the previous plan moved one stage on (its last point repeated), else at the window
    cyl = Cylinder((0.3, -0.2), 0.7, 0.2)
    gen = cylinder_generator((cyl,), 6, 0, 2)
    plan, window = rng.normal(size=(21, 6)), rng.normal(size=(21, 6))
    shifted = plan[np.r_[1:21, 20]][:, [0, 2]]
    for got, at in ((gen(window, plan), shifted), (gen(window, None), window[:, [0, 2]]),
                    (gen(window, np.full((21, 6), np.nan)), window[:, [0, 2]])):
        want = cyl.halfplanes(np.ascontiguousarray(at), 6, 0, 2)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
    # the one-call generator compiled and plain; a one-row window (its plan's only point)
    for w, pl in ((window, plan), (window[:1].copy(), plan[:1].copy())):
        (_, a1), (_, a2) = _both(K.plan_tangents, w, pl, True, 0.3, -0.2, 0.9, 0, 2, np.zeros(w.shape),
                                 np.empty(len(w)), 0.0, 0.0)
        _close(a1[8:10], a2[8:10])
    a, b = gen(window[:1].copy(), plan[:1].copy())
    want = cyl.halfplanes(np.ascontiguousarray(plan[:1, [0, 2]]), 6, 0, 2)
    np.testing.assert_array_equal(a, want[0])
    np.testing.assert_array_equal(b, want[1])
    with pytest.raises(ConfigurationError):
        gen(window, plan[:5])
    with pytest.raises(ConfigurationError, match="ix = 0, iy = 6"):  # the kernels write a[i, iy] unchecked
        cyl.halfplanes(pts, 6, 0, 6)
    with pytest.raises(ConfigurationError, match="ix = 7, iy = 2"):
        cylinder_generator((cyl,), 6, 7, 2)


def test_a_tangent_at_or_near_the_axis_is_a_unit_normal_that_excludes_the_circle() -> None:
    """On the axis: the direction toward the vehicle (``toward``), +x without one (or with one on the axis, or
    not finite); near it (offsets down to subnormal): the unit vector of the offset. Never a zero row (before: a
    zero row on the axis, the constraint dropped; a normal shorter than 1 within 1e-9 of it)."""
    c, o = (0.3, -0.2), (0.0, 0.0)
    r2 = 2.0**-0.5
    cases = [(c, c, None, (1.0, 0.0)), (c, c, (0.3, -1.2), (0.0, -1.0)), (c, c, (3.3, 3.8), (0.6, 0.8)),
             (c, c, c, (1.0, 0.0)), (c, c, (np.nan, 0.0), (1.0, 0.0)), (c, c, (np.inf, 0.0), (1.0, 0.0)),
             (o, o, (1e-310, -1e-310), (r2, -r2))]
    for off in (1e-10, 1e-200, 1e-310, 5e-324):  # (an axis at the origin: the point's offset is exact)
        cases += [(o, (off, 0.0), None, (1.0, 0.0)), (o, (0.0, -off), None, (0.0, -1.0)),
                  (o, (off, off), (0.0, 5.0), (r2, r2))]
    for centre, p, toward, want in cases:
        cyl = Cylinder(centre, 0.7, 0.2)
        a, b = cyl.halfplanes(np.array([p], dtype=float), 6, 0, 2, toward)
        n = -a[0, [0, 2]]
        np.testing.assert_allclose(n, want, rtol=0, atol=2e-16, err_msg=str((centre, p, toward)))
        # tangent to the circle of radius keep-out; the whole disc outside the half-plane
        ctr, ko = np.array(centre), cyl.keep_out_m
        assert a[0, [0, 2]] @ (ctr + ko * n) == pytest.approx(b[0], abs=1e-12)
        assert a[0, [0, 2]] @ (ctr + 0.999 * ko * n) > b[0]
    # the generator passes the vehicle's position (one cylinder: one compiled call; several: per cylinder)
    cyl = Cylinder(c, 0.7, 0.2)
    window = np.tile([0.3, 0.0, -0.2, 0.0, 1.0, 0.0], (5, 1))
    a, _ = cylinder_generator((cyl,), 6, 0, 2)(window, None, (0.3, 0.8))
    np.testing.assert_allclose(-a[:, [0, 2]], np.tile([0.0, 1.0], (5, 1)), rtol=0, atol=2e-16)
    two = cylinder_generator((cyl, Cylinder((5.0, 5.0), 0.1)), 6, 0, 2)
    np.testing.assert_array_equal(two(window, None, (0.3, 0.8))[0], a)
    (_, a1), (_, a2) = _both(K.plan_tangents, window, window, False, 0.3, -0.2, 0.9, 0, 2, np.zeros(window.shape),
                             np.empty(5), 0.0, 1.0)
    np.testing.assert_array_equal(a1[8], a2[8])
    with pytest.raises(ConfigurationError, match="toward"):
        cyl.halfplanes(np.array([c]), 6, 0, 2, (1.0,))


def test_gamma_check_agrees_both_ways_and_with_the_formula() -> None:
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    AB = np.ascontiguousarray(np.hstack([A, B]).T)
    gamma = np.array([0.1, 0.2, 0.3, 0.4])
    for _ in range(20):
        xp, rp, x = rng.normal(size=4), rng.normal(size=2), rng.normal(size=4)
        res = _both(K.gamma_check, AB, gamma, 1.0 / gamma, xp, rp, x, np.zeros(4), np.zeros(4),
                    np.zeros(4, dtype=np.int64), np.empty(4), np.full(4, np.nan))
        h1, args = res[0]
        h2, args2 = res[1]
        g1, e1, g2, e2 = args[9], args[10], args2[9], args2[10]
        g = x - A @ xp - B @ rp
        np.testing.assert_allclose(g1, g, rtol=1e-13, atol=1e-14)
        _close(g1, g2)
        _close(e1, e2)
        np.testing.assert_allclose(e1, np.maximum(np.abs(g) - gamma, 0.0), rtol=1e-13, atol=1e-14)
        assert h1 == h2 == bool((np.abs(g) > gamma).any())
        np.testing.assert_array_equal(args[8], (np.abs(g) > gamma).astype(int))  # the counts
        np.testing.assert_allclose(args[6], np.abs(g) / gamma, rtol=1e-13)  # the largest ratio


def test_fill_refuses_values_outside_the_domain_before_writing_anything() -> None:
    mpc = quad_mpc("tube")
    qp = mpc.qp
    R = circle_window(0, mpc.N)
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)
    a, b = gen(R, None)
    x = R[0].copy()
    cases = {-1: ("x", 3, np.nan), -2: ("R", 5, 2e12), -3: ("a", 4, np.inf), -4: ("b", 2, np.nan)}
    for code, (which, i, v) in cases.items():
        args = {"x": x.copy(), "R": R.copy(), "a": a.copy(), "b": b.copy()}
        args[which].flat[i] = v
        for f in (K.fill, _plain(K.fill)):
            bb, lz_c, zu, built = qp._bb.copy(), mpc._lz_c.copy(), mpc._zu.copy(), mpc._built.copy()
            got = f(mpc._mf, mpc._mi, args["x"], args["R"].ravel(), args["a"], args["b"], True, False, zu, bb, lz_c,
                    built, VALUE_LIMIT)
            assert got == code
            assert np.array_equal(bb, qp._bb, equal_nan=True) and np.array_equal(lz_c, mpc._lz_c)
            assert np.array_equal(zu, mpc._zu, equal_nan=True) and np.array_equal(built, mpc._built)
    b_inf = b.copy()
    b_inf[3] = np.inf  # +inf: no bound, inside the domain
    assert K.fill(mpc._mf, mpc._mi, x, R.ravel(), a, b_inf, True, False, mpc._zu.copy(), qp._bb.copy(),
                  mpc._lz_c.copy(), mpc._built.copy(), VALUE_LIMIT) == 0


def test_the_wrappers_refuse_wrong_sizes_instead_of_reading_past_them() -> None:
    from rampc.closed_loop import GammaMonitor
    from rampc.errors import ConfigurationError

    mon = GammaMonitor(np.eye(2), np.ones((2, 1)), [0.1, 0.1])
    with pytest.raises(ConfigurationError, match=r"GammaMonitor\.check"):
        mon.check(np.zeros(1), np.zeros(2), np.zeros(2))
    assert mon.steps == 0
    mpc = quad_mpc("tube")
    with pytest.raises(ConfigurationError, match="row_values"):
        mpc.qp.row_values(np.zeros(mpc.nz + 1))
    with pytest.raises(ConfigurationError, match="shape"):
        Cylinder((0.0, 0.0), 1.0).halfplanes(np.zeros((3, 3)))


def test_verify_uses_the_kernels_check_and_adds_stationarity() -> None:
    mpc = quad_mpc("tube")
    qp = mpc.qp
    R = circle_window(0, mpc.N)
    a, b = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)(R, None)
    sol = mpc.solve(R[0], R, halfplanes=(a, b))
    assert sol.ok
    act, side = qp._guess
    assert act.size >= 1  # an active row: the dual check below has something to refuse
    zu, f_of, _ = mpc._fill(R[0], R, None, (a, b))
    z, lam = qp._on_active_set(act, side, zu)
    bl, bu = qp.bl_buffer, qp.bu_buffer
    rep, az = qp.verify(z, act, side, lam, f_of(), bl, bu)
    assert rep.ok and rep.stationarity < 1e-12 and rep.primal <= qp.primal_tol
    np.testing.assert_allclose(az, qp._A @ z, rtol=1e-12, atol=1e-12)
    # a point moved off the optimum: the primal check fails; complete=False stops there, complete=True goes on
    zb = z + 0.5
    early, _ = qp.verify(zb, act, side, lam, None, bl, bu, complete=False)
    full, _ = qp.verify(zb, act, side, lam, f_of(), bl, bu)
    assert not early.ok and not full.ok and early.primal == full.primal > qp.primal_tol
    assert np.isnan(early.dual) and np.isfinite(full.dual) and full.stationarity > 1e-6
    # the primal check alone: with no multipliers the dual and complementarity residuals are 0, and the point is
    # refused for its rows all the same (complete=True is how DAQP's answers are verified)
    none_i, none_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    alone, _ = qp.verify(zb, none_i, none_i, none_f, None, bl, bu)
    assert alone.dual == 0.0 and alone.complementarity == 0.0 and alone.primal > qp.primal_tol and not alone.ok
    # complementarity alone: the optimum with one more multiplier, of the right sign, on a row that is not tight
    slack = np.minimum(az - bl, bu - az)
    loose_row = int(np.flatnonzero((slack > 1e-3) & np.isfinite(slack) & ~np.isin(np.arange(qp.m), act))[0])
    side_l = 1 if bu[loose_row] - az[loose_row] <= az[loose_row] - bl[loose_row] else -1
    act_c, side_c = np.r_[act, loose_row], np.r_[side, side_l]
    lam_c = np.r_[lam, 1e-3 * side_l]
    comp, _ = qp.verify(z, act_c, side_c, lam_c, None, bl, bu)
    assert comp.primal <= qp.primal_tol and comp.dual == 0.0 and comp.complementarity > qp.primal_tol
    assert not comp.ok
    # a wrong-sign multiplier fails the dual check at the optimum
    bad, _ = qp.verify(z, act, side, -np.abs(lam) * side - 1.0 * side, None, bl, bu)
    assert bad.primal <= qp.primal_tol and bad.dual > qp.dual_tol and not bad.ok


def test_verify_refuses_a_feasible_point_for_stationarity_alone() -> None:
    """min ½‖z‖² − 0.5·Σz on the box |z_i| ≤ 1: the optimum 0.5·1 is interior (no multipliers). A feasible point
    beside it, with no multipliers, passes the primal, dual and complementarity checks and must be refused for
    stationarity; without f (a z built from its multipliers) stationarity is not checked, by contract."""
    from rampc.mpc.qp import VerifiedQP

    qp = VerifiedQP(np.eye(3), np.eye(3), 0)
    f, bl, bu = np.full(3, -0.5), -np.ones(3), np.ones(3)
    none_i, none_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    opt, _ = qp.verify(np.full(3, 0.5), none_i, none_i, none_f, f, bl, bu)
    assert opt.ok and opt.stationarity == 0.0
    off, _ = qp.verify(np.full(3, 0.6), none_i, none_i, none_f, f, bl, bu)
    assert off.primal == 0.0 and off.dual == 0.0 and off.complementarity == 0.0
    assert off.stationarity == pytest.approx(0.1 / 1.1) and not off.ok  # (relative to ‖f‖∞ + ‖Hz‖∞)
    assert qp.verify(np.full(3, 0.6), none_i, none_i, none_f, None, bl, bu)[0].ok
    res = qp.solve(f, bl, bu)
    assert res.status.ok and res.kkt.ok
    np.testing.assert_allclose(res.z, 0.5, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_staged_rows_equal_the_rows_written_out_in_z(seed: int) -> None:
    """StagedRows through the recursion = the same rows written out in z (random, also unstable, systems; x_0 in
    z or 0; rows at every stage, with and without input terms); a description that does not fit is refused."""
    from rampc.errors import ConfigurationError
    from rampc.mpc.qp import StagedRows, VerifiedQP

    rng = np.random.default_rng(seed)
    nx, nu, N = int(rng.integers(1, 5)), int(rng.integers(1, 3)), int(rng.integers(1, 12))
    A = rng.normal(size=(nx, nx)) * (1.3 if seed % 2 else 0.6)
    A[rng.random((nx, nx)) < 0.3] = 0.0  # sparse entries: the packed non-zeros
    B = rng.normal(size=(nx, nu))
    x0_col = None if seed % 3 == 0 else N * nu
    n = N * nu + (0 if x0_col is None else nx) + 1  # one more column (as θ) the rows do not touch
    # M_x,i, M_u,i written out in z
    Mx = np.zeros((N + 1, nx, n))
    if x0_col is not None:
        Mx[0][:, x0_col : x0_col + nx] = np.eye(nx)
    for i in range(N):
        Mx[i + 1] = A @ Mx[i]
        Mx[i + 1][:, i * nu : (i + 1) * nu] += B
    stages = rng.integers(0, N + 1, size=25)
    coef = rng.normal(size=(25, nx + nu))
    coef[rng.random(coef.shape) < 0.4] = 0.0
    coef[stages == N, nx:] = 0.0  # no input at stage N
    coef[np.abs(coef).sum(axis=1) == 0, 0] = 1.0
    rows = np.array([coef[r, :nx] @ Mx[s] + (np.eye(n)[s * nu : (s + 1) * nu].T @ coef[r, nx:] if s < N else 0.0)
                     for r, s in enumerate(stages)])
    keep = np.linalg.norm(rows, axis=1) > 1e-9
    rows, stages, coef = rows[keep], stages[keep], coef[keep]
    qp = VerifiedQP(np.eye(n), rows, 0)
    qp.set_static_blocks(None, None, None, StagedRows(A, B, N, x0_col, stages, coef))
    for _ in range(5):
        z = rng.normal(size=n)
        got = qp.row_values(z)
        ref = (rows / np.linalg.norm(rows, axis=1)[:, None]) @ z
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10 * (1 + np.abs(ref).max()))
    bad = coef.copy()
    bad[0] += 1.0  # (at stage 0 with x_0 = 0 only the input terms count; at stage N only the state ones)
    if stages[0] == N:
        bad[0, nx:] = 0.0
    with pytest.raises(ConfigurationError, match="do not reproduce"):
        qp.set_static_blocks(None, None, None, StagedRows(A, B, N, x0_col, stages, bad))
    with pytest.raises(ConfigurationError, match="do not fit"):  # B not a matrix
        qp.set_static_blocks(None, None, None, StagedRows(A, B.ravel(), N, x0_col, stages, coef))
    with pytest.raises(ConfigurationError, match="do not fit"):  # a coefficient too many per row
        qp.set_static_blocks(None, None, None, StagedRows(A, B, N, x0_col, stages, np.hstack([coef, coef[:, :1]])))
    with pytest.raises(ConfigurationError, match=r"do not fit|do not reproduce"):  # another horizon
        qp.set_static_blocks(None, None, None, StagedRows(A, B, N + 1 + n, x0_col, stages, coef))
    got = qp.row_values(z)  # a refused description leaves the core as it was
    np.testing.assert_allclose(got, (rows / np.linalg.norm(rows, axis=1)[:, None]) @ z, rtol=1e-10, atol=1e-9)
    # the structure given at construction packs the same data as the dense packing followed by set_static_blocks
    staged = StagedRows(A, B, N, x0_col, stages, coef)
    qp.set_static_blocks(None, None, None, staged)
    at_once = VerifiedQP(np.eye(n), rows, 0, static_blocks=(None, None, None, staged))
    assert np.array_equal(at_once._kf, qp._kf) and np.array_equal(at_once._ki, qp._ki)
    np.testing.assert_array_equal(at_once.row_values(z), qp.row_values(z))
    with pytest.raises(ConfigurationError, match="do not reproduce"):
        VerifiedQP(np.eye(n), rows, 0, static_blocks=(None, None, None, StagedRows(A, B, N, x0_col, stages, bad)))


def _product_block(rng: np.random.Generator) -> np.ndarray:
    """Rows as the tube's facets: groups of consecutive rows on one axis's two columns, a few on one of them."""
    D = np.zeros((3 * 40, 6))
    for g in range(3):
        D[40 * g : 40 * g + 40, 2 * g : 2 * g + 2] = rng.normal(size=(40, 2))
        D[40 * g, 2 * g + 1] = 0.0
        D[40 * g + 39, 2 * g] = 0.0
    return D


@pytest.mark.parametrize("kind", ["product", "three columns", "sparse", "dense", "zero rows", "one row", "empty"])
def test_row_runs_store_the_nonzeros_and_give_the_dense_rows_sums(kind: str) -> None:
    """``row_runs`` + ``_runs_mv`` / ``_runs_row`` = each row's dense sum in column order, to the bit (the zeros it
    skips add nothing), storing at most 1.5 × the non-zeros + 4 per run; the tube's facet structure (rows on one
    axis's two states) is stored at the size of its non-zeros in one run per axis."""
    from rampc.mpc.qp import _shift_run_values, row_runs

    rng = np.random.default_rng(3)
    D = {"product": _product_block(rng), "three columns": np.kron(np.eye(2), rng.normal(size=(30, 3))),
         "sparse": rng.normal(size=(50, 9)) * (rng.random((50, 9)) < 0.25),
         "dense": rng.normal(size=(20, 5)), "zero rows": np.zeros((7, 4)), "one row": rng.normal(size=(1, 3)),
         "empty": np.zeros((0, 4))}[kind]
    ints, vals, nruns = row_runs(D)
    p, stored, r0 = 0, 0, 0
    for _ in range(nruns):  # every run within the storage bound, on the columns of its rows, ascending
        L, c, off = (int(v) for v in ints[p : p + 3])
        cols = ints[p + 3 : p + 3 + c]
        rows = D[r0 : r0 + L]
        assert L >= 1 and off == stored and np.all(np.diff(cols) > 0)
        assert L * c <= 1.5 * np.count_nonzero(rows) + 4
        assert not np.any(np.delete(rows, cols, axis=1))  # no non-zero outside the run's columns
        stored += L * c
        r0 += L
        p += 3 + c
    assert p == ints.size and stored == vals.size and r0 == D.shape[0]
    assert vals.size <= 1.5 * np.count_nonzero(D) + 4 * nruns
    if kind in ("product", "three columns"):  # one run per group of rows on the same 2 or 3 columns
        width = 2 if kind == "product" else 3
        assert nruns == (3 if kind == "product" else 2) and vals.size == width * D.shape[0]
    x = rng.normal(size=D.shape[1])
    x[0] = 0.0  # (a zero entry of x: its terms are zeros too)
    ref = np.zeros(D.shape[0])
    for j in range(D.shape[0]):  # the dense row's sum, left to right
        v = 0.0
        for q in range(D.shape[1]):
            v += D[j, q] * x[q]
        ref[j] = v
    out = np.full(D.shape[0], np.nan)
    K._runs_mv(x, vals, ints, 0, nruns, out)
    assert np.array_equal(out, ref)
    assert all(K._runs_row(x, vals, ints, 0, nruns, j) == ref[j] for j in range(D.shape[0]))
    # packed after other data: the values' offsets shifted, the same results
    shifted = ints.copy()
    _shift_run_values(shifted, nruns, 5)
    out2 = np.full(D.shape[0], np.nan)
    K._runs_mv(x, np.concatenate([np.full(5, np.nan), vals]), shifted, 0, nruns, out2)
    assert np.array_equal(out2, ref)


def test_row_runs_by_groups_of_rows_equal_the_row_by_row_greedy() -> None:
    """``row_runs`` adds a group of consecutive rows with the run's own columns at once: the same runs as growing
    the run one row at a time (the rule as stated), on random blocks with and without repeated patterns."""
    from rampc.mpc.qp import row_runs

    def by_rows(M: np.ndarray, slack: float = 1.5) -> tuple[list[int], list[float], int]:
        ints: list[int] = []
        vals: list[float] = []
        j, runs = 0, 0
        while j < M.shape[0]:
            cols, nnz, k = set(np.flatnonzero(M[j])), np.count_nonzero(M[j]), j + 1
            while k < M.shape[0]:
                p = set(np.flatnonzero(M[k]))
                if (k + 1 - j) * len(cols | p) > slack * (nnz + len(p)) + 4:
                    break
                cols, nnz, k = cols | p, nnz + len(p), k + 1
            c = sorted(cols)
            ints += [k - j, len(c), len(vals), *c]
            vals += M[j:k][:, c].ravel().tolist()
            j, runs = k, runs + 1
        return ints, vals, runs

    rng = np.random.default_rng(11)
    for t in range(300):
        m, n = int(rng.integers(0, 30)), int(rng.integers(1, 8))
        D = rng.normal(size=(m, n)) * (rng.random((m, n)) < rng.random())
        if t % 2 and m:  # runs of identical patterns, as in the tube's facets
            D = np.repeat(D[: -(-m // 4)], 4, axis=0)[:m] * rng.normal(size=(m, 1))
        ints, vals, nruns = row_runs(D)
        ref_i, ref_v, ref_n = by_rows(D)
        assert ints.tolist() == ref_i and vals.tolist() == ref_v and nruns == ref_n
    with pytest.raises(ValueError, match="slack"):
        row_runs(np.eye(3), slack=0.5)


def test_dynamic_hinv_rows_are_used_for_one_call_only_and_give_the_same_answers() -> None:
    """The MPC writes H⁻¹Â_iᵀ of its half-plane rows with them (solve_buffered(dynamic_hinv=True)); the flag is
    cleared after the call, so a later generic solve computes them itself; both routes give the same plans."""
    mpc = quad_mpc("tube")
    qp = mpc.qp
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)
    rng = np.random.default_rng(3)
    x = circle_window(0, mpc.N)[0]
    plan = None
    for k in range(0, 60, 2):
        R = circle_window(k, mpc.N)
        a, b = gen(R, plan)
        sol = mpc.solve(x, R, halfplanes=(a, b))
        assert qp._ki[K.Q_HDYN] == 0  # per call
        assert sol.ok
        mpc._build_rows()  # (the one-call step built only the rows its solves used)
        np.testing.assert_allclose(qp.dynamic_hinv_rows, qp.dynamic_rows @ qp._Hinv, rtol=1e-9, atol=1e-12)
        # the same data through the generic route (rows' H⁻¹Â_iᵀ computed by the core)
        res = qp.solve(qp._H @ -mpc._zu, qp.bl_buffer.copy(), qp.bu_buffer.copy(), qp.dynamic_rows.copy(),
                       static_scaled=True, warm=False)
        assert res.status.ok
        np.testing.assert_allclose(res.z[: mpc.nu], sol.u0, atol=1e-7)
        plan = sol.x_plan
        x = sol.x_plan[1] + rng.normal(scale=0.005, size=mpc.nx)


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_the_plan_by_the_recursion_equals_the_condensed_prediction(kind: str) -> None:
    """_plan's states (the model's recursion, ``rampc._kernel.rollout``) = ``M_x z (+ Φ x)``, compiled and plain."""
    mpc = quad_mpc(kind)
    rng = np.random.default_rng(11)
    for _ in range(5):
        z = rng.normal(size=mpc.nz)
        x = rng.normal(size=mpc.nx)
        _U, x0, X = mpc._plan(z, x)
        ref = mpc._Mx @ z + (0.0 if mpc.tube else mpc._Phi @ x)
        np.testing.assert_allclose(X.ravel(), ref, rtol=1e-12, atol=1e-12 * (1 + np.abs(ref).max()))
        np.testing.assert_array_equal(X[0], z[mpc.N * mpc.nu : mpc.N * mpc.nu + mpc.nx] if mpc.tube else x)
        outs = _both(K.rollout, *mpc._ab_csr, np.ascontiguousarray(x0), z, mpc.nu, np.empty_like(X))
        _close(outs[0][1][6], outs[1][1][6])
        _close(outs[0][1][6], X)


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_the_one_call_step_equals_fill_then_the_core_route(kind: str) -> None:
    """``solve`` runs fill, the candidates and the plan's recursion in one kernel call (``mpc_step``); a second
    MPC takes the separate route (``_fill``, ``VerifiedQP.solve_buffered``, ``_plan``). Over a closed loop that
    switches the half-planes on and off, restarts cold and meets a refused input, both give the same plans
    (to rounding: the one-call step's solves use the half-plane rows' Gram table), the same paths, and the
    one-call kernel compiled gives what it gives as plain Python."""
    one, sep = quad_mpc(kind), quad_mpc(kind)
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), one.nx, 0, 2)
    rng = np.random.default_rng(21)
    x = circle_window(0, one.N)[0]
    plan = None
    paths = set()
    for k in range(0, 90, 2):
        R = circle_window(k, one.N)
        hp = gen(R, plan) if (k // 10) % 2 == 0 else None
        warm = k % 30 != 14
        if k == 40:  # a refused input changes nothing, in either route
            bad = x.copy()
            bad[0] = np.nan
            for m in (one, sep):
                with pytest.raises(NonFiniteInputError):
                    m.solve(bad, R, halfplanes=hp)
        if k == 42:  # the plain kernel on copies of this step's arguments
            xv, Rv, _, hpp = one._check_inputs(x, R, None, hp)
            Rf, f_given = one._linear_term(xv, Rv, None)
            given = f_given is not None
            a, b = (K_NO_HP, K_NO_B) if hpp is None else (np.ascontiguousarray(hpp[0]), np.ascontiguousarray(hpp[1]))
            qp = one.qp
            g = qp._guess
            outs = _both(K.mpc_step, xv, Rf, a, b, hpp is not None, given, False, g[0], g[1],
                         np.empty((one.N + 1, one.nx)), np.empty(one.nu), qp.primal_tol, qp.dual_tol,
                         VALUE_LIMIT, one._mf, one._mi, one._zu, one._lz_c, one._built, *qp._step_arrays())
            assert outs[0][0] == outs[1][0]
            for i in (16, 17, 18, 19, 20, 21, 22, 23, 24, 9, 10):  # zu, coefficients, built, kf, ki, A, bb, floats
                _close(outs[0][1][i], outs[1][1][i])  # (z, Âz, λ, …), ints (the set, the cache), X, u
        s1 = one.solve(x, R, halfplanes=hp, warm_start=warm)
        xv, Rv, Ur, hpp = sep._check_inputs(x, R, None, hp)
        zu, f_of, reason = sep._fill(xv, Rv, Ur, hpp)
        assert not reason
        res = sep.qp.solve_buffered(f_of, zu, warm=warm, dynamic_hinv=hpp is not None)
        assert s1.status == res.status
        if not res.status.ok:  # (the nominal MPC meets infeasible steps here) the same fallback
            s2 = sep._failure(res, xv, Rv, Ur, 0.0, 0, f_of)
            np.testing.assert_array_equal(s1.u, s2.u)
            assert s1.fallback == s2.fallback
            paths.add("failed")
            x = s1.x_plan[1] + rng.normal(scale=0.005, size=one.nx) if s1.fallback == "hold" else x
            continue
        U, x0, X = sep._plan(res.z, xv)
        # the same solution; not bit for bit: the one-call step's solves take the half-plane rows' Gram entries
        # from the Gram table, the separate route from the rows in z (another order of the same sums)
        for got, want in ((s1.u_plan, U), (s1.x0, x0), (s1.x_plan, X)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * (1 + np.abs(want).max()))
        u = U[0] + sep.K @ (xv - x0) if sep.tube else U[0]
        np.testing.assert_allclose(s1.u, u, rtol=0, atol=1e-11)
        assert s1.path == res.path
        paths.add(s1.path)
        sep._prev, sep._shift = s1, 0  # the separate route's MPC state as solve leaves it (its plan, shift)
        plan = s1.x_plan
        x = s1.x_plan[1] + rng.normal(scale=0.005, size=one.nx)
    assert {"warm", "updated"} <= paths


def test_the_step_by_address_equals_the_step_by_arrays_and_the_table_checks_its_layout() -> None:
    """``mpc_step_t`` (the fixed arguments as a table of addresses, what ``solve`` calls) gives bit for bit what
    ``mpc_step`` gives on copies of the same arguments; a table is refused for arrays of another kind."""
    mpc = quad_mpc("tube")
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)
    x, plan = circle_window(0, mpc.N)[0], None
    for k in range(0, 30, 3):
        R = circle_window(k, mpc.N)
        hp = gen(R, plan)
        xv, Rv, _, hpp = mpc._check_inputs(x, R, None, hp)
        Rf, f_given = mpc._linear_term(xv, Rv, None)
        given = f_given is not None
        a, b = np.ascontiguousarray(hpp[0]), np.ascontiguousarray(hpp[1])
        g = mpc.qp._guess
        outs = []
        for by_table in (False, True):
            fixed = [v.copy() for v in mpc._fixed or (mpc._mf, mpc._mi, mpc._zu, mpc._lz_c, mpc._built,
                                                      *mpc.qp._step_arrays())]
            X, u = np.empty((mpc.N + 1, mpc.nx)), np.empty(mpc.nu)
            head = (xv, Rf, a, b, True, given, False, g[0].copy(), g[1].copy(), X, u, mpc.qp.primal_tol,
                    mpc.qp.dual_tol, VALUE_LIMIT)
            codes = K.mpc_step_t(*head, K.fixed_table(tuple(fixed))) if by_table else K.mpc_step(*head, *fixed)
            outs.append((codes, X, u, fixed))
        assert outs[0][0] == outs[1][0]
        for i in (1, 2):
            np.testing.assert_array_equal(outs[0][i], outs[1][i])
        for p, q in zip(outs[0][3], outs[1][3], strict=True):
            np.testing.assert_array_equal(p, q)
        s = mpc.solve(x, R, halfplanes=hp)
        plan, x = s.x_plan, s.x_plan[1]
    fixed = list(mpc._fixed)
    # (mf as float32, mi as floats, lz_c transposed, A every other column: not C-contiguous)
    for i, bad in ((0, fixed[0].astype(np.float32)), (1, fixed[1].astype(float)), (3, fixed[3].T),
                   (7, fixed[7][:, ::2])):
        with pytest.raises(ValueError, match="fixed_table"):
            K.fixed_table((*fixed[:i], bad, *fixed[i + 1 :]))
    with pytest.raises(ValueError, match="fixed_table"):
        K.fixed_table(tuple(fixed[:-1]))


def _general_twin(c):
    """A copy of the ℓ1 controller ``c`` that runs the Python reference update (``_step_n``, Python floats)."""
    import copy

    g = copy.deepcopy(c)
    g._fast2, g._s = False, None
    g.reset(np.zeros(c.model.n))
    return g


def _step_three_ways(c, g, cp, sp, x, r: float, k: int) -> float:
    """One sample through the compiled axis ``c``, its Python twin ``g`` (:func:`_general_twin`) and the kernel
    uncompiled (``l1_step2`` for the paper's axes, ``l1_step_n`` for the others) on ``cp``, ``sp``, copies of c's
    constants and state: the same input, the same state (saturated steps included) bit for bit; returns the input."""
    u1, u2 = c.step(x, r), g.step(x, r)
    if c._fast2:
        code, u3 = _plain(K.l1_step2)(cp, sp, float(x[0]), float(x[1]), r, 1e12)
    else:
        code, u3 = _plain(K.l1_step_n)(cp, sp, np.array(x, dtype=float), r, 1e12)
    assert code == 0 and u1 == u2 == u3, (k, u1, u2, u3)
    assert c._state() == g._state() and c.saturated_steps == g.saturated_steps == int(sp[c._so + 3]), k
    assert np.array_equal(sp, c._s), k
    return u1


def test_the_compiled_l1_step_equals_the_general_update_and_the_plain_kernel() -> None:
    """The two-state axis's compiled update (``l1_step2``) against the general update of the same controller
    (``_step_n``, another implementation of the same operations) and against itself uncompiled: bit for bit along
    a noisy closed loop with resets; a refused NaN sample and a refused overflow change nothing."""
    from conftest import make_controller

    c = make_controller()
    assert c._s is not None  # the paper's axis: the compiled path
    g = _general_twin(c)
    cp, sp = c._cn.copy(), c._s.copy()
    rng = np.random.default_rng(3)
    x = np.zeros(2)
    for k in range(400):
        if k in (0, 150):
            x0 = rng.normal(size=2)
            c.reset(x0, r0=0.3)
            g.reset(x0, r0=0.3)
            sp[:] = c._s
        r = float(np.sin(0.05 * k))
        u1 = _step_three_ways(c, g, cp, sp, x, r, k)
        assert np.array_equal(c.rho_hat, g.rho_hat) and np.array_equal(c.x_hat, g.x_hat)
        assert c.u_l1 == g.u_l1 and c.eta_hat == g.eta_hat and c.k == g.k
        x = x + 0.02 * np.array([x[1], u1]) + rng.normal(scale=1e-3, size=2)
        if k == 200:
            before = c._s.copy()
            with pytest.raises(NonFiniteInputError, match="measured state"):
                c.step([np.nan, 0.0], r)
            assert np.array_equal(c._s, before)
    # an update beyond the float range (a state no in-domain sample reaches: x̂ and w at 1.79e308): refused both ways
    big = c._s.copy()
    big[0] = big[1] = big[5] = 1.79e308
    for f in (K.l1_step2, _plain(K.l1_step2)):
        s2 = big.copy()
        code, u = f(c._cn, s2, 0.1, 0.0, 0.0, 1e12)
        assert code == 2 and np.isnan(u) and np.array_equal(s2, big)
    c._s[:] = big
    with pytest.raises(NonFiniteInputError, match="overflows"):
        c.step([0.1, 0.0], 0.0)
    assert np.array_equal(c._s, big)


def test_the_compiled_l1_step_with_input_limits_equals_the_general_update() -> None:
    """The anti-windup on the compiled path: a two-state axis with input limits (``l1_step2``) against the general
    update of the same controller (``_step_n``) and against the kernel uncompiled, bit for bit along a loop whose
    input saturates on about half of the steps, both signs, with a reset; the saturated steps counted alike."""
    from conftest import make_controller

    lim = 0.8
    c = make_controller(input_limits=(-lim, lim))
    assert c._s is not None  # input limits no longer leave the compiled path
    g = _general_twin(c)
    cp, sp = c._cn.copy(), c._s.copy()
    rng = np.random.default_rng(5)
    x = np.zeros(2)
    sat = 0
    for k in range(600):
        if k in (0, 300):
            x0 = rng.normal(size=2)
            c.reset(x0, r0=0.2)
            g.reset(x0, r0=0.2)
            sp[:] = c._s
            sat = 0
        r = 2.0 if (k // 40) % 2 == 0 else -2.0  # steps of ±2 m: ±lim binds for a while after each
        u1 = _step_three_ways(c, g, cp, sp, x, r, k)
        assert abs(u1) <= lim
        sat += abs(u1) == lim
        assert np.array_equal(c.rho_hat, g.rho_hat) and np.array_equal(c.x_hat, g.x_hat)
        assert c.u_l1 == g.u_l1 and c.eta_hat == g.eta_hat and c._state()[2] == g._state()[2]
        assert int(sp[11]) == c.saturated_steps, k
        x = x + 0.02 * np.array([x[1], u1]) + rng.normal(scale=1e-3, size=2)
    assert c.saturated_steps >= 150 and c.saturated_steps <= sat  # it saturated (a limited u equals ±lim)


def test_the_anti_windup_quadrotor_steps_in_one_call_as_the_separate_calls() -> None:
    """A composed controller whose x and y axes have the anti-windup's limits (``envelope.anti_windup``) takes
    the one-call step (``control_step``, ``l1_batch``) and gives the same commands, estimates and saturated steps
    bit for bit as the same controller stepping each axis on its own, along a closed loop that saturates."""
    import dataclasses

    from rampc.experiments.config import ScenarioConfig
    from rampc.experiments.scenario import make_controller, make_plant
    from rampc.sets import Zonotope
    from rampc.trajectories.library import make_trajectory

    cfg = ScenarioConfig()
    cfg = dataclasses.replace(cfg, envelope=dataclasses.replace(cfg.envelope, anti_windup=True))
    W = Zonotope.box([0.003, 0.04] * 3)
    a, b = make_controller("rampc", cfg, W), make_controller("rampc", cfg, W)
    assert [ax.input_limits is not None for ax in a._l1_list] == [True, True, False]
    assert a._l1_batch and a._fuse
    b._l1_batch = False  # the per-axis route
    traj = make_trajectory("figure_eight", duration_s=6.0, speed_scale=2.5)  # fast: the tilt limit binds
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(1))
    a.reset(x, traj, 0.0)
    b.reset(x, traj, 0.0)
    for k in range(250):
        ca, cb = a.step(k * cfg.dt, x, traj), b.step(k * cfg.dt, x, traj)
        assert np.array_equal(ca.u, cb.u) and np.array_equal(ca.estimates, cb.estimates), k
        assert [ax.saturated_steps for ax in a._l1_list] == [ax.saturated_steps for ax in b._l1_list], k
        x = plant.step(ca.u)
    assert sum(ax.saturated_steps for ax in a._l1_list) > 0  # the limits bound


@pytest.mark.parametrize(("n", "order", "limits"), [(1, 1, None), (3, 1, None), (2, 2, None), (3, 2, (-0.6, 0.6)),
                                                    (1, 2, (-0.4, 0.4))])
def test_the_compiled_general_l1_step_equals_the_python_reference(n, order, limits) -> None:
    """Axes other than the paper's (1 or 3 states, a second-order C(z), input limits): the compiled general update
    (``l1_step_n``) against the Python reference (``_step_n`` on lists) and against itself uncompiled, bit for bit
    along a noisy loop with a reset; a refused NaN sample and (without limits) a refused overflow change nothing."""
    c = integrator_axis(n, order, input_limits=limits)
    assert c._s is not None and (n == 2 and order == 1) == c._fast2
    assert (c._cn.size, c._s.size) == K.l1_sizes(n, order)
    g = _general_twin(c)
    cp, sp = c._cn.copy(), c._s.copy()
    rng = np.random.default_rng(11)
    x = np.zeros(n)
    for k in range(300):
        if k in (0, 150):
            x0 = rng.normal(scale=0.3, size=n)
            c.reset(x0, r0=0.2)
            g.reset(x0, r0=0.2)
            sp[:] = c._s
        r = 1.5 if (k // 50) % 2 == 0 else -1.5
        u1 = _step_three_ways(c, g, cp, sp, x, r, k)
        x = np.clip(x + 0.02 * np.append(x[1:], u1) + rng.normal(scale=1e-3, size=n), -50, 50)
        if k == 100:
            before = c._s.copy()
            with pytest.raises(NonFiniteInputError, match="measured state"):
                c.step(np.full(n, np.nan), r)
            with pytest.raises(NonFiniteInputError, match="reference"):
                c.step(x, 1e13)
            assert np.array_equal(c._s, before)
    if limits is not None:
        assert c.saturated_steps > 0
        return  # (the anti-windup takes a huge filter state back into the limits: the overflow below without them)
    big = c._s.copy()
    # x̂ and w at the float range's edge, w of the sign that makes u_ℓ1 = −C_c w add to x̂: the update overflows
    big[:n] = 1.79e308
    big[2 * n + 1 : 2 * n + 1 + order] = -np.sign(c._c_Cc) * 1.79e308
    for f in (K.l1_step_n, _plain(K.l1_step_n)):
        s2 = big.copy()
        with np.errstate(over="ignore"):  # (uncompiled: numpy's scalars warn on the overflow)
            code, u = f(c._cn, s2, np.full(n, 0.1), 0.0, 1e12)
        assert code == 2 and np.isnan(u) and np.array_equal(s2, big)


def test_the_general_l1_kernel_equals_the_two_state_kernel_on_the_papers_axis() -> None:
    """On a two-state axis with a first-order C(z) the general update (``l1_step_n``) and the specialised one
    (``l1_step2``) share the state's layout and give the same floats, with and without input limits."""
    from conftest import make_controller

    for kw in ({}, {"input_limits": (-0.8, 0.8)}):
        c = make_controller(**kw)
        assert c._fast2
        c.reset(np.array([0.3, -0.1]))
        s1, s2 = c._s.copy(), c._s.copy()
        rng = np.random.default_rng(2)
        for k in range(200):
            x = rng.normal(size=2)
            r = float(rng.uniform(-2, 2))
            a, u1 = K.l1_step2(c._cn, s1, float(x[0]), float(x[1]), r, 1e12)
            b, u2 = K.l1_step_n(c._cn, s2, x, r, 1e12)
            assert a == b == 0 and u1 == u2 and np.array_equal(s1, s2), k


def test_the_batched_l1_updates_equal_the_axes_own_steps_all_or_nothing() -> None:
    """The composed controller's one call for the ℓ1 updates of all axes (``l1_batch``) against the same
    controller stepping each axis on its own: the same commands and estimates bit for bit along a closed loop
    with a reset; a sample one axis refuses changes no axis; a deep copy keeps its own, linked state."""
    import copy

    from rampc.experiments.config import ScenarioConfig
    from rampc.experiments.scenario import make_controller, make_plant
    from rampc.sets import Zonotope
    from rampc.trajectories.library import make_trajectory

    cfg = ScenarioConfig()
    W = Zonotope.box([0.003, 0.04] * 3)
    a, b = make_controller("rampc", cfg, W), make_controller("rampc", cfg, W)
    assert a._l1_batch
    b._l1_batch = False  # the per-axis route
    traj = make_trajectory("circle", duration_s=4.0)
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(0))
    for k in range(120):
        if k in (0, 60):
            a.reset(x, traj, k * cfg.dt)
            b.reset(x, traj, k * cfg.dt)
        ca, cb = a.step(k * cfg.dt, x, traj), b.step(k * cfg.dt, x, traj)
        assert np.array_equal(ca.u, cb.u) and np.array_equal(ca.estimates, cb.estimates), k
        assert np.array_equal(ca.estimates, a.estimates())
        x = plant.step(ca.u)
    # all or nothing: the third axis's sample refused, no axis's state changed
    S = tuple(s.copy() for s in a._l1_S)
    xs = x.copy()
    xs[4] = np.nan
    u, est = np.empty(3), np.empty(9)
    for f in (K.l1_batch, _plain(K.l1_batch)):
        assert f(a._l1_C, a._l1_S, xs, a._l1_offs, np.zeros(3), u, est, 1e12) == -3
        assert all(np.array_equal(s, s0) for s, s0 in zip(a._l1_S, S, strict=True))
    # a deep copy steps its own axes (the batch's states are the copied axes' arrays), not the original's
    c = copy.deepcopy(a)
    k0 = [ax.k for ax in a._l1_list]
    c.step(120 * cfg.dt, x, traj)
    assert [ax.k for ax in a._l1_list] == k0 and [ax.k for ax in c._l1_list] == [v + 1 for v in k0]
    assert all(s is ax._s for s, ax in zip(c._l1_S, c._l1_list, strict=True))


def _same_command(ca, cb) -> None:
    assert np.array_equal(ca.u, cb.u) and np.array_equal(ca.r, cb.r)
    assert np.array_equal(ca.estimates, cb.estimates)
    assert ca.mpc.path == cb.mpc.path and ca.mpc.status == cb.mpc.status and ca.mpc.fallback == cb.mpc.fallback
    np.testing.assert_array_equal(ca.mpc.x_plan, cb.mpc.x_plan)
    assert (ca.gamma is None) == (cb.gamma is None)
    if ca.gamma is not None:
        assert ca.gamma.exceeded == cb.gamma.exceeded
        np.testing.assert_array_equal(ca.gamma.residual, cb.gamma.residual)
        np.testing.assert_array_equal(ca.gamma.excess, cb.gamma.excess)


def test_the_one_call_control_step_equals_the_separate_calls() -> None:
    """A composed controller's step in one kernel call (``control_step``: the MPC, the ℓ1 updates and the Γ
    check) against the same controller making the separate calls: bit for bit along a closed loop with an
    obstacle, a reset, steps that need DAQP (half-planes of the caller's that move, without dual updates: the one
    call hands over to the separate route), an infeasible step (a fallback), the monitor removed and given back,
    a deep copy taken mid-run, and an ℓ1 update that overflows (refused by both with the same error, no axis
    changed, and the loop goes on alike); the monitors' counts agree."""
    import copy

    from rampc.experiments.config import ScenarioConfig
    from rampc.experiments.scenario import make_controller, make_plant
    from rampc.sets import Zonotope
    from rampc.trajectories.library import make_trajectory

    cfg = ScenarioConfig()
    W = Zonotope.box([0.003, 0.04] * 3)
    a, b = make_controller("rampc", cfg, W), make_controller("rampc", cfg, W)
    b._fuse = False
    for c in (a, b):
        c.add_obstacle(Cylinder((0.6, 0.3), 0.15))
    traj = make_trajectory("circle", duration_s=6.0)
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], np.random.default_rng(1))
    paths, handed_over = set(), 0
    mon_a, mon_b = a.monitor, b.monitor
    cp = None
    nupd = a.mpc.qp._updates
    for k in range(200):
        if k in (0, 90):
            a.reset(x, traj, k * cfg.dt)
            b.reset(x, traj, k * cfg.dt)
        if k in (60, 66):  # no dual updates while the half-planes below move: the steps need DAQP
            for c in (a, b):
                c.mpc.qp.set_active_set_updates(0 if k == 60 else nupd)
        if k == 40:  # without the monitor, then with it again
            a.monitor = b.monitor = None
        if k == 55:
            a.monitor, b.monitor = mon_a, mon_b
        if k == 120:
            cp = copy.deepcopy(a)
        if k == 150:  # an ℓ1 state that makes the update overflow: refused, nothing changed on any axis
            ax_a, ax_b = a._l1_list[1], b._l1_list[1]
            saved = [s.copy() for s in a._l1_S], [s.copy() for s in b._l1_S]
            for ax in (ax_a, ax_b):
                ax._s[0] = ax._s[1] = ax._s[5] = 1.79e308
            big = [s.copy() for s in a._l1_S], [s.copy() for s in b._l1_S]
            for c, bg in ((a, big[0]), (b, big[1])):
                with pytest.raises(NonFiniteInputError, match="overflow"):
                    c.step(k * cfg.dt, x, traj)
                assert all(np.array_equal(s, s0) for s, s0 in zip(c._l1_S, bg, strict=True))
            for c, sv in ((a, saved[0]), (b, saved[1])):
                for s, s0 in zip(c._l1_S, sv, strict=True):
                    s[:] = s0
                c._t_prev = None  # (the refused step's clock: step again at the same time)
        if 60 <= k <= 66:  # half-planes of the caller's: a new active set (DAQP), then none feasible (a fallback)
            win = a.window(k * cfg.dt, traj)
            np.testing.assert_array_equal(b.window(k * cfg.dt, traj), win)  # (each samples its own reference)
            an = np.zeros((a.mpc.N + 1, a.nx))
            an[:, 0] = 1.0
            bn = np.full(a.mpc.N + 1, a.last.mpc.x_plan[:, 0].max() - 0.01 * (k - 59))
            bn[0] = np.inf
            if k == 66:
                bn[3] = -np.inf
            ca, cb = a.step_window(x, win, (an, bn)), b.step_window(x, win, (an, bn))
            for c in (a, b):
                c._t_prev = k * cfg.dt
        else:
            ca, cb = a.step(k * cfg.dt, x, traj), b.step(k * cfg.dt, x, traj)
        _same_command(ca, cb)
        paths.add(ca.mpc.path or ca.mpc.fallback)
        handed_over += a._post_codes[0] == K.POST_NOT_RUN
        if cp is not None:  # (to rounding: the copy samples its copy of the reference afresh, from this step on)
            cc = cp.step(k * cfg.dt, x, traj)
            np.testing.assert_allclose(cc.u, ca.u, rtol=0, atol=1e-9)
            np.testing.assert_allclose(cc.estimates, ca.estimates, rtol=0, atol=1e-9)
            assert cc.mpc.path == ca.mpc.path
        x = plant.step(ca.u)
    assert mon_a.stats() == mon_b.stats() and mon_a.steps > 0
    assert cp.monitor.steps == mon_a.steps and cp.monitor.exceeded_steps == mon_a.exceeded_steps
    assert {"warm", "updated", "hold"} <= paths and paths & {"screened", "full"} and handed_over > 1, (paths,
                                                                                                  handed_over)


def test_the_post_table_checks_its_layout() -> None:
    """``post_table`` (the ℓ1 axes' and the monitor's arrays of ``control_step``) refuses arrays of another kind
    or size: the kernel would read them by address, past their end."""
    from rampc.experiments.config import ScenarioConfig
    from rampc.experiments.scenario import make_controller
    from rampc.sets import Zonotope

    c = make_controller("rampc", ScenarioConfig(), Zonotope.box([0.003, 0.04] * 3))
    mon = c.monitor
    good = (mon._AB, mon.gamma, mon._inv_gamma, mon.max_ratio, mon.max_excess, mon.exceedances)
    K.post_table(c._l1_C, c._l1_S, c._l1_offs, good)
    K.post_table(c._l1_C, c._l1_S, c._l1_offs, None)
    bad_monitors = [(mon._AB[:, :-1].copy(), *good[1:]),  # [A B]ᵀ of another width
                    (*good[:3], good[3][:-1].copy(), *good[4:]),  # a count vector too short
                    (*good[:5], good[5].astype(float))]  # the exceedances as floats
    for bad in bad_monitors:
        with pytest.raises(ValueError, match="post_table"):
            K.post_table(c._l1_C, c._l1_S, c._l1_offs, bad)
    with pytest.raises(ValueError, match="post_table"):
        K.post_table(c._l1_C[:2].copy(), c._l1_S, c._l1_offs, good)  # constants of two axes for three
    with pytest.raises(ValueError, match="post_table"):
        K.post_table(c._l1_C, (*c._l1_S[:2], c._l1_S[2][:-1].copy()), c._l1_offs, good)


def test_the_linear_term_by_blocks_equals_the_dense_product() -> None:
    """``z_u = G_zu r`` by the connected blocks of ``G_zu`` (``rampc._kernel._gzu``): the quadrotor's three
    decoupled axes give three blocks; a coupled matrix one; zero rows and columns belong to none; compiled and
    plain agree, and both equal the dense product."""
    from rampc.mpc.core import _blocks

    for kind in ("tube", "nominal"):
        mpc = quad_mpc(kind)
        G = -(mpc.qp._Hinv @ mpc._Lff)
        assert mpc._mi[K.M_NGB] == 3 == len(_blocks(G))
        rf = np.random.default_rng(5).normal(size=G.shape[1])
        (_, a1), (_, a2) = _both(K._gzu, mpc._mf, mpc._mi, rf, np.empty(mpc.nz))
        _close(a1[3], a2[3])
        np.testing.assert_allclose(a1[3], G @ rf, rtol=1e-13, atol=1e-13 * np.abs(G @ rf).max())
    rng = np.random.default_rng(6)
    G = rng.normal(size=(7, 9))
    G[2] = 0.0  # a zero row
    G[:, 4] = 0.0  # a zero column
    assert len(_blocks(G)) == 1
    blocks = _blocks(np.kron(np.eye(3), np.ones((2, 2))))
    assert [(list(r), list(c)) for r, c in blocks] == [([0, 1], [0, 1]), ([2, 3], [2, 3]), ([4, 5], [4, 5])]
    rows, cols = _blocks(G)[0]
    assert 2 not in rows and 4 not in cols
    assert _blocks(np.zeros((3, 4))) == []


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_the_solves_cache_gives_what_a_fresh_solve_gives_along_changing_sets(kind: str) -> None:
    """The active-set solves' cache (by slots: rows kept, freed, new ones in free slots) against a solve from an
    empty cache, over a sequence of sets that add and drop rows one and several at a time — constant rows and
    the half-plane rows, in dense form or built on first use from their coefficients — compiled and plain."""
    mpc = quad_mpc(kind)
    qp = mpc.qp
    N = mpc.N
    R = circle_window(0, N)
    a, b = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)(R, None)
    assert mpc.solve(R[0], R, halfplanes=(a, b)).ok
    n = qp.n
    zu = mpc._zu.copy()
    rng = np.random.default_rng(8)
    # well-separated rows: every third half-plane row, a few input rows
    pool = np.concatenate([qp.ms + np.arange(0, qp.md, 3), np.arange(0, 3 * mpc.nu * 2, 2)]).astype(np.int64)
    for staged in (False, True):
        mpc._built[:] = 0  # (staged: built by the solves that use them)
        if not staged:
            mpc._build_rows()
        lz = (mpc._lz_c, mpc._lz_M, mpc._lz_HM, _gram_table(mpc), mpc._built) if staged else NO_STAGED
        cache = (np.zeros(n, dtype=np.int64), np.zeros(1, dtype=np.int64), np.empty((n, n)), np.empty((n, n)),
                 np.empty(n))
        cur = set(rng.choice(pool, 4, replace=False).tolist())
        for _ in range(40):
            out = [r for r in cur if rng.random() < 0.3]
            add = [int(r) for r in rng.choice(pool, int(rng.integers(0, 3)), replace=False) if r not in cur]
            cur = (cur - set(out)) | set(add) or {int(pool[0])}
            act = np.array(sorted(cur), dtype=np.int64)
            side = np.where((rng.random(act.size) < 0.5) | (act >= qp.ms), 1, -1).astype(np.int64)  # (b = −inf
            z1, l1 = np.empty(n), np.empty(n)  # below a half-plane row: its upper side only)
            ok1 = K._active_solve(qp._kf, qp._ki, qp._A, act, side, zu, qp._bb, z1, l1, np.empty(n), *cache, *lz)
            fresh = (np.zeros(n, dtype=np.int64), np.zeros(1, dtype=np.int64), np.empty((n, n)), np.empty((n, n)),
                     np.empty(n))
            res = _both(K._active_solve, qp._kf, qp._ki, qp._A, act, side, zu, qp._bb, np.empty(n), np.empty(n),
                        np.empty(n), *fresh, *lz)
            assert ok1 == res[0][0] == res[1][0] is True
            z0, l0 = res[0][1][7], res[0][1][8][: act.size]
            np.testing.assert_allclose(z1, z0, rtol=1e-9, atol=1e-9 * (1 + np.abs(z0).max()))
            np.testing.assert_allclose(l1[: act.size], l0, rtol=1e-7, atol=1e-9 * (1 + np.abs(l0).max()))
            _close(res[0][1][7], res[1][1][7])
        assert not staged or mpc._built.any()  # the half-plane rows the solves used were built
    mpc._build_rows()


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_half_planes_scaled_to_the_edges_of_the_domain_give_the_same_plan(kind: str) -> None:
    """The half-plane rows are normalised from their coefficients (``fill``: ``‖a_iᵀM_x,i‖`` from the packed
    ``M_x,i M_x,iᵀ``, after scaling ``a_i`` by its largest entry): a half-plane ``(s a_i, s b_i)`` is the same
    constraint for any ``s > 0``, so normals scaled to 1e-12 and to the domain's limit give the plan of the
    unscaled ones, on one object reused across the scales and the steps."""
    mpc = quad_mpc(kind)
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)
    x = circle_window(0, mpc.N)[0]
    plan = None
    for k in range(0, 30, 3):
        R = circle_window(k, mpc.N)
        a, b = gen(R, plan)
        ref = mpc.solve(x, R, halfplanes=(a, b))
        assert ref.ok
        top = max(np.abs(a).max(), np.abs(b[np.isfinite(b)]).max())
        for s in (1e-12, 0.999 * VALUE_LIMIT / top, 1.0):  # (normals and offsets inside the domain)
            sol = mpc.solve(x, R, halfplanes=(a * s, b * s))
            assert sol.ok and sol.path in ("warm", "updated", "shifted")
            np.testing.assert_allclose(sol.u, ref.u, rtol=0, atol=1e-9)
        plan = ref.x_plan
        x = ref.x_plan[1]


@pytest.mark.parametrize("kind", ["tube", "nominal", "dense"])
def test_the_watched_rows_equal_every_rows_values_and_leave_the_others(kind: str) -> None:
    """``_watched_rows`` (the updates' first check) on any subset of rows: each row's value as ``static_rows``
    gives it, for every kind of row (rows that pick entries of z, staged rows, factored rows, staged and dense
    dynamic rows; a core without blocks: dense rows), compiled and plain; the rows not asked for are not
    written. ``_check_watched`` on all rows decides as ``_check`` does, with the same residuals."""
    from rampc.mpc.qp import VerifiedQP

    rng = np.random.default_rng(3)
    if kind == "dense":
        n = 9
        rows = rng.normal(size=(30, n))
        qp = VerifiedQP(np.eye(n) * 2.0, rows, 4)  # no blocks: 26 dense constant rows, 4 dynamic rows
        lz = (np.zeros((0, 1)), np.zeros(0, dtype=np.int64))
        ms = qp.ms
        assert qp._ki[K.Q_ND] == ms
    else:
        mpc = quad_mpc(kind)
        qp = mpc.qp
        R = circle_window(0, mpc.N)
        x = R[0] + 0.01
        xv, Rv, _, hp = mpc._check_inputs(x, R, None, obstacle_halfplanes(R))
        mpc._fill(xv, Rv, None, hp)
        lz = (mpc._lz_c, _stages(mpc))
        n = mpc.nz
        ki = qp._ki
        assert ki[K.Q_NSEL] > 0 and ki[K.Q_NST] > 0 and qp.md > 0
        assert kind == "nominal" or ki[K.Q_NBLK] > 0
    m = qp.m
    for trial in range(6):
        z = rng.normal(size=n) * 10.0 ** rng.integers(-2, 3)
        want = np.empty(m)
        K.static_rows(qp._kf, qp._ki, qp._A, z, want, *lz)
        wl = rng.choice(m, size=int(rng.integers(1, m + 1)), replace=False).astype(np.int64)
        for fn in (K._watched_rows, _plain(K._watched_rows)):
            out = np.full(m, np.nan)
            Xs = np.full((mpc.N + 1, mpc.nx), np.nan) if kind != "dense" else np.zeros((0, 0))
            wrote = fn(qp._kf, qp._ki, qp._A, z, wl, wl.size, out, *lz, Xs)
            np.testing.assert_allclose(out[wl], want[wl], rtol=1e-12, atol=1e-12 * (1 + np.abs(want).max()))
            others = np.setdiff1d(np.arange(m), wl)
            assert np.isnan(out[others]).all()
            if kind == "dense":
                assert not wrote
            elif wrote:  # the states it wrote are z's: every row's values on them (x_ready) are static_rows'
                Xr = np.empty_like(Xs)
                K._staged_states_into(qp._kf, qp._ki, z, Xr)
                assert np.array_equal(Xs, Xr)
                again = np.empty(m)
                K._static_rows_x(qp._kf, qp._ki, qp._A, z, again, *lz, Xs, True)
                assert np.array_equal(again, want)
            else:  # no staged row, staged dynamic row among the watched ones: the buffer untouched
                assert np.isnan(Xs).all()
        # on all rows, the watched check is the check
        act = np.sort(rng.choice(m, size=3, replace=False)).astype(np.int64)
        side = rng.choice([-1, 1], size=3).astype(np.int64)
        lam = rng.normal(size=3)
        bb = qp._bb.copy()
        if trial % 2:  # a point that satisfies every row
            bb[:m] = np.minimum(bb[:m], want - 1.0)
            bb[m:] = np.maximum(bb[m:], want + 1.0)
        all_rows = np.arange(m, dtype=np.int64)
        sd = rng.uniform(0.1, 10.0, size=3)  # (a Gram diagonal: the dual check's move)
        r1, r2 = np.empty(K.REP), np.empty(K.REP)
        t1, t2 = np.empty(m), np.empty(m)
        ok1 = K._check(qp._kf, qp._ki, qp._A, z, act, side, lam, sd, bb, 1e-9, 1e-9, np.empty(m), t1, r1, False,
                       False, *lz)
        ok2 = K._check_watched(qp._kf, qp._ki, qp._A, z, act, side, lam, sd, bb, 1e-9, 1e-9, np.empty(m), t2, r2,
                               all_rows, m, *lz)
        assert ok1 == ok2
        np.testing.assert_allclose(t2, t1, rtol=1e-12, atol=1e-12 * (1 + np.abs(want).max()))
        np.testing.assert_allclose(r2, r1, rtol=1e-12, atol=1e-15)


def test_a_point_the_watched_rows_accept_is_verified_on_every_row() -> None:
    """The updates check the watched rows first (the dynamic rows, the set's rows, rows found violated): here
    adding the violated dynamic row z_1 ≥ 1 gives z = (1, 0), which every watched row accepts but the constant
    row z_1 + z_2 ≤ 0.5 (satisfied at the start, so not watched) does not. The answer must be the optimum of
    all rows, (1, −0.5), from the candidates (no DAQP), and each time the same on a reused core."""
    from rampc.mpc.qp import VerifiedQP

    qp = VerifiedQP(np.eye(2), np.array([[1.0, 1.0]]), 1)
    for _ in range(3):
        res = qp.solve(np.zeros(2), np.array([-np.inf, -np.inf]), np.array([0.5, -1.0]), np.array([[-1.0, 0.0]]),
                       warm=False)
        assert res.status.ok and res.path == "updated", (res.status, res.path)
        np.testing.assert_allclose(res.z, [1.0, -0.5], atol=1e-12)
        assert sorted(res.active.tolist()) == [0, 1]


@pytest.mark.parametrize("kind", ["tube", "nominal"])
def test_the_gram_table_of_the_half_plane_rows_and_the_mpc_without_it(kind: str, monkeypatch) -> None:
    """The packed Gram table is ``(M_x,r H⁻¹ M_x,tᵀ)_{qp}`` for every pair of half-plane stages and states; an MPC
    whose table would be too large (here: a limit of 0) packs none (offset −1), and its solves, which then build
    the rows in z, give the same plans and paths as the MPC with the table along a closed loop past the
    obstacle (to rounding: the same sums in another order)."""
    import rampc.mpc.core as core

    mpc = quad_mpc(kind)
    T = _gram_table(mpc)
    Mx = mpc._lz_M
    want = np.einsum("rqk,kl,tpl->qprt", Mx, mpc.qp._Hinv, Mx)
    np.testing.assert_allclose(T, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    monkeypatch.setattr(core, "_GRAM_TABLE_LIMIT", 0)
    plain = quad_mpc(kind)
    assert int(plain._mi[K.M_OTHP]) == -1 and int(mpc._mi[K.M_OTHP]) >= 0
    gen = cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), mpc.nx, 0, 2)
    x, plan, paths = circle_window(0, mpc.N)[0], None, set()
    for k in range(0, 80, 2):
        R = circle_window(k, mpc.N)
        hp = gen(R, plan)
        s1, s2 = mpc.solve(x, R, halfplanes=hp), plain.solve(x, R, halfplanes=hp)
        assert s1.status == s2.status and s1.path == s2.path
        if not s1.ok:
            continue
        np.testing.assert_allclose(s1.x_plan, s2.x_plan, rtol=0, atol=1e-10)
        np.testing.assert_allclose(s1.u, s2.u, rtol=0, atol=1e-10)
        paths.add(s1.path)
        plan = s1.x_plan
        x = s1.x_plan[1]
    assert "updated" in paths or "shifted" in paths


@pytest.mark.parametrize("flat", [1e-9, 1e-6, 1e-3])
def test_a_small_wrong_sign_multiplier_in_a_flat_direction_is_refused(flat: float) -> None:
    """min ½(ε z₁² + z₂²) + f·z on z₁ ≤ 1, z₂ ≤ 1 with its unconstrained optimum z₁ = 0, z₂ = 0.5 (interior).
    The warm start from a solve where z₁ ≤ 1 was active (optimum beyond it) holds that row: on it λ₁ = −ε, a
    wrong sign smaller than ε_d = 1e-8 relative to max(1, |λ|) for ε = 1e-9. The relative dual check alone
    accepted z₁ = 1, one unit away from the optimum; the move of the released row, |λ₁| Â₁H⁻¹Â₁ᵀ = 1, is held to
    the primal tolerance, and the answer is the optimum for every ε."""
    from rampc.mpc.qp import VerifiedQP

    qp = VerifiedQP(np.diag([flat, 1.0]), np.eye(2), 0)
    bl, bu = np.full(2, -np.inf), np.ones(2)
    first = qp.solve(np.array([-2.0 * flat, -0.5]), bl, bu)  # z₁* = 2 unconstrained: the row z₁ ≤ 1 active
    assert first.status.ok and first.z[0] == pytest.approx(1.0) and 0 in first.active
    res = qp.solve(np.array([0.0, -0.5]), bl, bu)  # warm: the set {z₁ ≤ 1} first
    assert res.status.ok and res.kkt.ok and res.kkt.dual_move == 0.0
    np.testing.assert_allclose(res.z, [0.0, 0.5], atol=1e-12)
    # the rejected candidate's residuals, from verify: the dual residual passes, its move does not
    rep, _ = qp.verify(np.array([1.0, 0.5]), np.array([0]), np.array([1]), np.array([-flat]), None, bl, bu)
    assert rep.dual == pytest.approx(flat) and rep.dual_move == pytest.approx(1.0 / 2.0)  # (relative to 1 + ‖z‖∞)
    assert not rep.ok

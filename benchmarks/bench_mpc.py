"""Benchmark: the whole control step (3 × ℓ1 + the 3-axis tube MPC with one half-plane per stage), measured
in a closed loop with the quadrotor simulated between steps, then replayed — interleaved, the same recorded
problems — through every route a user could pick, twice: *tight* (each route on a block of ``--block``
consecutive problems before the next route takes the same ones: a controller running alone) and *every step*
(each problem through every route in turn: each route starts its step with data and code the others evicted
from the caches). The routes' order changes from block to block so that each route follows each other route
equally often (:func:`route_orders`; a rotated order stays cyclic: a route's blocks start mostly after one other):

* ``rampc_full_step``: closed loop ``ComposedController.step(t, x, reference)`` (window and half-planes built by
  the controller, tube MPC, 3 ℓ1 updates); in the replay ``step_window`` on the recorded window; verification included;
* ``rampc_mpc``: ``TubeMPC.solve`` alone (verified), with the terminal ingredients for tracking (the default);
* ``rampc_mpc_no_terminal``: the same without them (the paper's (20)–(21));
* ``osqp_direct``: OSQP used directly on the sparse (non-condensed) QP, warm-started, ``update(q, l, u, Ax)``;
* ``cvxpy``: the non-condensed formulation with Parameters (Clarabel, default settings);
* ``daqp_lean``: DAQP alone on rampc's condensed QP (all rows, least-distance form; data prepared outside the
  timing): the "solver alone" floor.

OSQP direct runs at eps 1e-6 with polishing (an answer close to the exact one). What a user who does not tune gets
is measured after the replays on the same problems (:func:`at_defaults`): OSQP direct at OSQP's own defaults
(eps 1e-3, no polishing) and cvxpy with OSQP at cvxpy's (eps 1e-5), with how far each is from the exact answer.

Every route's applied input is compared with rampc's verified solution (max |Δu|), and rampc's with cvxpy +
Clarabel at high accuracy on every 10th step. Median and p99 per route; ratios to OSQP direct. The first 20
steps are dropped (cvxpy compiles, caches warm). The tight replay's rampc step is also split into the first step
of each block (right after another route ran; also by that route) and the others. Also: the ℓ1 update per axis,
the tube's construction, and three probes of the machine: constant work as long as the step, timed between the
same plant steps of the closed loop (:func:`spin`: the tail the machine alone gives a step this short), how
often a loop that only reads the clock is stopped, before and after the run (:func:`clock_gaps`), and the
machine's phase during the tight replay (an empty loop of :data:`PHASE_PROBE_TURNS` turns right after each of the
full step's blocks; the full step split by it into thirds, :func:`by_phase`: the speed of this shared machine
moves within minutes, ``bench_phase.py``).

    python benchmarks/bench_mpc.py [--steps 1500] [--horizons 20 50] [--block 50] [--readme]
    python benchmarks/bench_mpc.py --from-json benchmarks/results/mpc.json [--readme]   # the table only

Results: ``benchmarks/results/mpc.json``; ``--readme`` rewrites the table between the README's markers (with
issue 8's targets against this run, :data:`TARGETS`). ``benchmarks/bench_history.py``: the same targets in every
committed run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path

import daqp
import numpy as np
import osqp
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from cvxpy_reference import CvxpyMPC
from rampc.closed_loop import Cylinder
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.scenario import make_controller, make_plant
from rampc.mpc.core import LinearMPC
from rampc.sets import Zonotope
from rampc.sets.polytope import paired_rows
from rampc.trajectories.library import make_trajectory
from rampc.trajectories.reference import Reference

W_BENCH = Zonotope.box([0.003, 0.04] * 3)
OBSTACLE = Cylinder((0.0, 0.0), 0.7, 0.2)  # keep-out 0.9 m inside the 1.2 m circle: often near, sometimes active
ROUTES = ("rampc_full_step", "rampc_mpc", "rampc_mpc_no_terminal", "osqp_direct", "cvxpy", "daqp_lean")


class OSQPDirect:
    """What a user would write with OSQP: states and inputs as variables, dynamics as equalities, the same
    tightened constraints and cost as rampc's tube MPC; built once, then ``update`` + warm start per step."""

    def __init__(self, mpc: LinearMPC, eps: float | None = 1e-6) -> None:
        N, nx, nu = mpc.N, mpc.nx, mpc.nu
        self.mpc, self.N, self.nx, self.nu = mpc, N, nx, nu
        nX = (N + 1) * nx
        self.nX = nX
        ts = mpc.terminal  # terminal ingredients for tracking: θ (artificial steady state) after the inputs
        self.nth = nth = ts.n_theta if ts is not None else 0
        n = nX + N * nu + nth
        blocks_P = [sp.kron(sp.eye(N), mpc.Q), sp.csc_matrix(0.5 * (mpc.P + mpc.P.T)), sp.kron(sp.eye(N), mpc.R)]
        if ts is not None:
            blocks_P.append(sp.csc_matrix(ts.M_x.T @ mpc.T_offset @ ts.M_x))
        Pm = sp.block_diag(blocks_P, format="csc")
        blocks, lo, hi = [], [], []
        # dynamics x_{i+1} − A x_i − B u_i = 0
        Ad = sp.lil_matrix((N * nx, n))
        for i in range(N):
            Ad[i * nx : (i + 1) * nx, i * nx : (i + 1) * nx] = -mpc.A
            Ad[i * nx : (i + 1) * nx, (i + 1) * nx : (i + 2) * nx] = np.eye(nx)
            Ad[i * nx : (i + 1) * nx, nX + i * nu : nX + (i + 1) * nu] = -mpc.B
        blocks.append(Ad.tocsc())
        lo.append(np.zeros(N * nx))
        hi.append(np.zeros(N * nx))
        # x − x_0 ∈ Z with opposite facets paired:  F(x − x_0) ∈ [lo, up]  ⇔  F x_0 ∈ [F x − up, F x − lo]
        HZ = mpc.Z.to_hpolytope()
        self.FZ, self.zlo, self.zup = paired_rows(HZ.F, HZ.g)
        mz = self.FZ.shape[0]
        Az = sp.lil_matrix((mz, n))
        Az[:, :nx] = self.FZ
        blocks.append(Az.tocsc())
        self.z_rows = slice(N * nx, N * nx + mz)
        lo.append(np.zeros(mz))
        hi.append(np.zeros(mz))
        # X ⊖ Z at stages 0..N (paired: double-sided rows), U ⊖ KZ
        F, glo, gup = paired_rows(mpc.X_t.F, mpc.X_t.g)
        blocks.append(sp.hstack([sp.kron(sp.eye(N + 1), F), sp.csc_matrix((F.shape[0] * (N + 1), N * nu + nth))],
                                format="csc"))
        lo.append(np.tile(glo, N + 1))
        hi.append(np.tile(gup, N + 1))
        blocks.append(sp.hstack([sp.csc_matrix((N * nu, nX)), sp.eye(N * nu), sp.csc_matrix((N * nu, nth))],
                                format="csc"))
        lo.append(np.tile(mpc.u_lo_t, N))
        hi.append(np.tile(mpc.u_hi_t, N))
        if ts is not None:  # (x_N, θ) ∈ Ω
            At = sp.lil_matrix((ts.g.size, n))
            At[:, N * nx : (N + 1) * nx] = ts.G_x
            At[:, nX + N * nu :] = ts.G_theta
            blocks.append(At.tocsc())
            lo.append(np.full(ts.g.size, -np.inf))
            hi.append(ts.g.copy())
        # half-planes a_iᵀ x_i ≤ b_i − h_Z(a_i): a fixed dense pattern per stage, values updated per step
        Ah = sp.lil_matrix((N + 1, n))
        for i in range(N + 1):
            Ah[i, i * nx : (i + 1) * nx] = np.arange(1, nx + 1) + 1000.0 * (i + 1)  # unique markers
        blocks.append(Ah.tocsc())
        lo.append(np.full(N + 1, -np.inf))
        hi.append(np.full(N + 1, np.inf))
        A = sp.vstack(blocks, format="csc")
        self.hp_rows = slice(A.shape[0] - (N + 1), A.shape[0])
        A.sort_indices()
        marker = A.data.copy()
        self.hp_idx = np.zeros((N + 1, nx), dtype=int)
        rows = A.indices
        for i in range(N + 1):
            for j in range(nx):
                hit = np.flatnonzero((rows == self.hp_rows.start + i) & (marker == j + 1 + 1000.0 * (i + 1)))
                self.hp_idx[i, j] = hit[0]
        A.data[self.hp_idx.ravel()] = 0.0  # explicit zeros keep the pattern
        self.A = A
        self.l, self.u = np.concatenate(lo), np.concatenate(hi)
        self.prob = osqp.OSQP()
        # eps None: OSQP's own defaults (what ``setup(P, q, A, l, u)`` gives: eps 1e-3, no polishing, 4000 iterations)
        accuracy = {} if eps is None else dict(eps_abs=eps, eps_rel=eps, polishing=True, max_iter=20000)
        self.prob.setup(sp.triu(Pm, format="csc"), np.zeros(n), A, self.l, self.u, warm_starting=True, verbose=False,
                        **accuracy)
        self.Qd, self.Pd, self.Rd = mpc.Q, mpc.P, mpc.R
        self.statuses: Counter[str] = Counter()  # OSQP's status of every solve (why a step went unanswered)

    def solve(self, x: np.ndarray, ref: np.ndarray, hp) -> np.ndarray | None:
        mpc, N, nx = self.mpc, self.N, self.nx
        ur = mpc.feedforward(ref)
        q = np.concatenate([(ref[:N] @ self.Qd.T).ravel(), ref[N] @ self.Pd.T, (ur @ self.Rd.T).ravel()])
        if self.nth:
            q = np.concatenate([q, mpc.terminal.M_x.T @ mpc.T_offset @ ref[N]])
        fx = self.FZ @ x
        self.l[self.z_rows] = fx - self.zup
        self.u[self.z_rows] = fx - self.zlo
        a, b = hp
        self.A.data[self.hp_idx.ravel()] = a.ravel()
        self.u[self.hp_rows] = b - mpc.support_of_tube(a)
        self.prob.update(q=-q, l=self.l, u=self.u, Ax=self.A.data)
        res = self.prob.solve(raise_error=False)
        status = str(res.info.status)
        self.statuses[status] += 1
        if status not in ("solved", "OSQP_SOLVED") or res.x is None:
            return None
        z = res.x
        x0 = z[:nx]
        return z[self.nX : self.nX + mpc.nu] + mpc.K @ (x - x0)


def lean_daqp_data(mpc: LinearMPC, x, ref, hp):
    """rampc's condensed QP in DAQP's least-distance form, all rows (outside the timing)."""
    xv, R, Ur, h = mpc._check_inputs(x, ref, None, hp)
    _zu, f_of, _ = mpc._fill(xv, R, Ur, h)  # the step's data, written into the core's buffers
    qp = mpc.qp
    bl, bu = qp.bl_buffer.copy(), qp.bu_buffer.copy()
    M = np.ascontiguousarray(qp._A @ qp._Rinv)
    return np.eye(qp.n), qp._Rinv.T @ f_of(), M, bu, bl, qp._Rinv


def stats(ts: list[float | None], skip_none: bool = False) -> dict[str, float]:
    """Median and p99 (ms) of the steps after the first 20 (``skip_none``: of those that are not None)."""
    kept = [t for t in ts[20:] if t is not None] if skip_none else ts[20:]
    a = np.asarray(kept, dtype=float) * 1e3
    return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "n": int(a.size)}


def starts_after(ts: list[float], after: list[str | None], block: int) -> dict[str, dict[str, float]]:
    """:func:`stats` of the block starts in ``ts`` by the route that ran before them (``after``; unseen: left out)."""
    out = {}
    for p in ROUTES:
        sel = [t if k % block == 0 and a == p else None for k, (t, a) in enumerate(zip(ts, after, strict=True))]
        if any(t is not None for t in sel[20:]):
            out[p] = stats(sel, skip_none=True)
    return out


def bench_config(N: int) -> ScenarioConfig:
    """The benchmark's scenario: the defaults at horizon N, failures held (a benchmark must not stop)."""
    cfg = ScenarioConfig()
    return dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, horizon=N, on_failure="hold"))


def clock_gaps(seconds: float = 2.0) -> dict[str, float]:
    """How often the machine stops this process: a loop that only reads the clock for ``seconds``, and the gaps
    between two consecutive reads longer than 20, 50 and 100 µs (per second), their share of the time, their
    median and largest (µs). A read takes ≈ 0.1 µs, so a longer gap is time the process did not run (the
    hypervisor or the kernel ran something else on its core), not work of the loop."""
    pc = time.perf_counter
    gaps = []
    t0 = prev = pc()
    end = t0 + seconds
    while prev < end:
        t = pc()
        if t - prev > 20e-6:
            gaps.append(t - prev)
        prev = t
    total = prev - t0
    g = np.asarray(gaps)
    return {"seconds": total, "per_s_over_20us": g.size / total, "per_s_over_50us": int(np.sum(g > 50e-6)) / total,
            "per_s_over_100us": int(np.sum(g > 100e-6)) / total, "share_of_time": float(g.sum()) / total,
            "median_us": float(np.median(g) * 1e6) if g.size else 0.0,
            "max_us": float(g.max() * 1e6) if g.size else 0.0}


PHASE_PROBE_TURNS = 100_000  # the tight replay's phase probe after each full-step block (≈ 2–4 ms here)


def spin(n: int) -> None:
    """Constant work: ``n`` turns of an empty Python loop (no data, a few cache lines of code)."""
    for _ in range(n):
        pass


def machine_speed() -> dict[str, object]:
    """What machine ran the benchmark: the CPU's model and clock (``/proc/cpuinfo``, where there is one) and the
    time of a fixed piece of pure-Python work (:func:`spin` of 10⁶ turns, the least of 7 runs, ms), so that runs
    on different machines are not read as changes of the code (``benchmarks/bench_history.py`` shows it)."""
    cpu, mhz = platform.processor() or platform.machine(), None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, val = line.partition(":")
            if key.strip() == "model name" and cpu == (platform.processor() or platform.machine()):
                cpu = val.strip()
            elif key.strip() == "cpu MHz" and mhz is None:
                mhz = float(val)
    except (OSError, ValueError):
        pass
    ts = []
    for _ in range(7):
        t0 = time.perf_counter()
        spin(1_000_000)
        ts.append(time.perf_counter() - t0)
    return {"cpu": cpu, "cpu_mhz": mhz, "cores": os.cpu_count(), "python_loop_1e6_ms": min(ts) * 1e3}


def spin_turns(seconds: float) -> int:
    """The turns of :func:`spin` that take ``seconds`` (median of 200 timings of a 2 000-turn spin)."""
    ts = []
    for _ in range(200):
        t0 = time.perf_counter()
        spin(2000)
        ts.append(time.perf_counter() - t0)
    return max(1, round(2000 * seconds / float(np.median(ts))))


#: closed-loop steps before the constant work starts: its length is the median of the rampc step's over them
CONSTANT_WORK_AFTER = 50


def record_closed_loop(N: int, steps: int, seed: int) -> dict:
    """The closed loop with the plant between steps (circle past ``OBSTACLE``): per step the problem the MPC saw
    ``(x, window, half-planes)``, the host's step time, the MPC's solve time and the applied input.

    From step :data:`CONSTANT_WORK_AFTER` on, each plant step is also followed by a timed :func:`spin` as long as
    the median step of the steps before (``t_constant``): the same loop's tail for constant work of the step's
    length and almost no footprint, i.e. what the machine alone does to a step this short."""
    cfg = bench_config(N)
    traj = make_trajectory("circle", duration_s=max(20.0, steps * cfg.dt))
    rng = np.random.default_rng(seed)
    ctrl = make_controller("rampc", cfg, W_BENCH)
    ctrl.add_obstacle(OBSTACLE)
    plant = make_plant(cfg)
    x = plant.reset(traj.sample(np.array([0.0]))[0][0], rng)
    ctrl.reset(x)
    problems, t_loop, t_loop_mpc, u_loop, t_const = [], [], [], [], []
    shadow = Reference(traj)  # a second reference object: the replay's record without touching the controller's
    turns = 0
    for k in range(steps):
        t = k * cfg.dt
        if k == CONSTANT_WORK_AFTER:
            turns = spin_turns(float(np.median(t_loop[1:])))
        if turns:
            t0 = time.perf_counter()
            spin(turns)
            t_const.append(time.perf_counter() - t0)
        else:
            t_const.append(None)
        # the half-planes the step will build (from the previous plan; from the window only on the first step)
        hp = ctrl.halfplanes(shadow.window(t, N, cfg.dt, ctrl.orders), x)
        t0 = time.perf_counter()
        co = ctrl.step(t, x, traj)  # the host's call: window, half-planes, tube MPC, 3 ℓ1 updates
        t_loop.append(time.perf_counter() - t0)
        t_loop_mpc.append(co.mpc.solve_time_s)
        problems.append((x.copy(), co.window, hp))  # the window the step used
        u_loop.append(co.u.copy())
        x = plant.step(co.u)
    return {"cfg": cfg, "problems": problems, "t_loop": t_loop, "t_loop_mpc": t_loop_mpc, "u_loop": u_loop,
            "t_constant": t_const, "constant_turns": turns}


def cvxpy_input(cvx: CvxpyMPC, seen: Counter[str]):
    """``(x, window, half-planes) ↦`` the input of ``cvx``'s solve when its status is "optimal", else None; every
    status counted in ``seen``."""

    def solve(xk, window, hp):
        st, u_c, *_ = cvx.solve(xk, window, halfplanes=hp)
        seen[str(st)] += 1
        return u_c if st == "optimal" else None

    return solve


def make_routes(cfg: ScenarioConfig, problems: list, u_loop: list) -> tuple[dict, dict]:
    """Fresh objects for every route, and per route a callable ``k ↦ (seconds, applied input or None)`` on the
    recorded problem k (each object sees the problems in their order: its warm start is the previous one's)."""
    rep = make_controller("rampc", cfg, W_BENCH)
    rep.reset(problems[0][0])
    mpc = make_controller("rampc", cfg, W_BENCH).mpc
    cfg_nt = dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, terminal_set="none"))
    mpc_nt = make_controller("rampc", cfg_nt, W_BENCH).mpc
    cvx = CvxpyMPC(mpc, high_accuracy=False)
    osq = OSQPDirect(mpc)
    lean = [lean_daqp_data(make_controller("rampc", cfg, W_BENCH).mpc, *p) for p in problems]
    cvx_statuses: Counter[str] = Counter()
    cvx_u = cvxpy_input(cvx, cvx_statuses)
    info = {"full_equal": True, "paths": {}, "n_constraints_no_terminal": mpc_nt.n_constraints,
            "statuses": {"osqp_direct": osq.statuses, "cvxpy": cvx_statuses}}

    def full(k: int):
        xk, window, hp = problems[k]
        t0 = time.perf_counter()
        co = rep.step_window(xk, window, hp)
        dt = time.perf_counter() - t0
        info["full_equal"] &= bool(np.array_equal(co.u, u_loop[k]))
        return dt, co.r

    def mpc_alone(k: int):
        xk, window, hp = problems[k]
        t0 = time.perf_counter()
        sol = mpc.solve(xk, window, halfplanes=hp)
        dt = time.perf_counter() - t0
        info["paths"][sol.path] = info["paths"].get(sol.path, 0) + 1
        return dt, (sol.u if sol.ok else None)

    def no_terminal(k: int):
        xk, window, hp = problems[k]
        t0 = time.perf_counter()
        mpc_nt.solve(xk, window, halfplanes=hp)
        return time.perf_counter() - t0, None  # another problem: not compared with the terminal-set solution

    def osqp_route(k: int):
        xk, window, hp = problems[k]
        t0 = time.perf_counter()
        u = osq.solve(xk, window, hp)
        return time.perf_counter() - t0, u

    def cvxpy_route(k: int):
        xk, window, hp = problems[k]
        t0 = time.perf_counter()
        u = cvx_u(xk, window, hp)
        return time.perf_counter() - t0, u

    def daqp_route(k: int):
        H, v, M, bu, bl, Rinv = lean[k]
        t0 = time.perf_counter()
        y, _f, flag, _i = daqp.solve(H, v, M, bu, bl)
        dt = time.perf_counter() - t0
        if flag != 1:
            return dt, None
        z = Rinv @ y
        xk = problems[k][0]
        return dt, z[: mpc.nu] + mpc.K @ (xk - z[mpc.N * mpc.nu : mpc.N * mpc.nu + mpc.nx])

    routes = {"rampc_full_step": full, "rampc_mpc": mpc_alone, "rampc_mpc_no_terminal": no_terminal,
              "osqp_direct": osqp_route, "cvxpy": cvxpy_route, "daqp_lean": daqp_route}
    return routes, info


def route_orders(n_blocks: int, n: int) -> list[list[int]]:
    """The routes' order in each of ``n_blocks`` blocks: no route follows itself, and every ordered pair of
    different routes is adjacent equally often (±1: one boundary fewer), across the blocks' boundaries too, when
    ``n_blocks`` is a multiple of ``n (n − 1)``.

    Each block is a row of a Williams design (``0, 1, n−1, 2, n−2, …``, shifted by ``c``: within a row every
    difference ``b − a`` mod n occurs once, so over the shifts 0…n−1 every ordered pair once); the shifts follow
    an Euler circuit of the graph ``c → c'`` over all ``c' − c`` but the one that would repeat a row's last route
    as the next row's first, so that the boundaries' pairs (last of a row, first of the next) are all different.
    ``n (n − 1)`` is the circuit's length (30 for 6 routes; other counts of blocks end inside a circuit and are
    balanced up to it); ``n`` must be even (a Williams design for odd ``n`` needs two rows per shift).
    """
    if n < 2 or n % 2:
        raise ValueError(f"route_orders needs an even number of routes ≥ 2; got {n} (add or drop a route)")
    row, lo, hi = [0], 1, n - 1
    while len(row) < n:
        row.append(lo)
        lo += 1
        if len(row) < n:
            row.append(hi)
            hi -= 1
    bad = row[-1] % n  # c' − c = the last entry: the next row would start with this row's last route
    adj = {u: [v for v in range(n) if (v - u) % n != bad] for u in range(n)}
    stack, circuit = [0], []  # Hierholzer
    while stack:
        if adj[stack[-1]]:
            stack.append(adj[stack[-1]].pop(0))
        else:
            circuit.append(stack.pop())
    shifts = circuit[::-1][:-1]  # n (n − 1) shifts, each value n − 1 times
    return [[(v + shifts[b % len(shifts)]) % n for v in row] for b in range(n_blocks)]


def replay(cfg: ScenarioConfig, problems: list, u_loop: list, block: int) -> tuple[dict, dict, dict]:
    """Every route on the recorded problems, interleaved: ``block`` consecutive problems per route before the
    next route takes the same ones (the routes' order from :func:`route_orders`). ``block = 1``: each problem
    through every route in turn (each route's data and code evicted from the caches by the others at every
    step); larger blocks: a tight loop per route, as in a controller that runs alone. ``info["after"][route][k]``:
    the route that ran just before the route's call on problem k (itself inside a block)."""
    routes, info = make_routes(cfg, problems, u_loop)
    times: dict[str, list[float]] = {r: [None] * len(problems) for r in ROUTES}  # type: ignore[misc]
    ur: dict[str, list] = {r: [None] * len(problems) for r in ROUTES}
    after: dict[str, list] = {r: [None] * len(problems) for r in ROUTES}
    starts = list(range(0, len(problems), block))
    prev = None
    probe: list[float] = []  # tight replay: the phase probe right after each of the full step's blocks
    for k0, order in zip(starts, route_orders(len(starts), len(ROUTES)), strict=True):
        for route in (ROUTES[i] for i in order):
            f = routes[route]
            for k in range(k0, min(k0 + block, len(problems))):
                times[route][k], ur[route][k] = f(k)
                after[route][k] = prev
                prev = route
            if block > 1 and route == "rampc_full_step":
                t0 = time.perf_counter()
                spin(PHASE_PROBE_TURNS)
                probe.append((time.perf_counter() - t0) * 1e3)
    info["after"] = after
    info["phase_probe_ms"] = probe
    return times, ur, info


#: the alternatives at their own default settings (:func:`at_defaults`)
DEFAULT_ROUTES = ("osqp_direct_defaults", "cvxpy_osqp")


def at_defaults(mpc: LinearMPC, problems: list, u_ref: list) -> dict:
    """OSQP direct at OSQP's default settings and cvxpy with OSQP at cvxpy's, each on all the recorded problems in
    turn (tight: their steps take milliseconds, the caches do not matter), after the replays: per route
    :func:`stats`, the largest |Δu| against rampc's verified input ``u_ref`` and the steps without an answer to
    compare (OSQP's status not "solved", cvxpy's not "optimal" — "optimal_inaccurate" included —, or no rampc
    answer) on ``mpc``, the benchmark's tube MPC."""
    osq = OSQPDirect(mpc, eps=None)
    cvx = CvxpyMPC(mpc, solver="OSQP", high_accuracy=False)
    cvx_statuses: Counter[str] = Counter()
    out = {}
    for name, f, seen in zip(DEFAULT_ROUTES, (osq.solve, cvxpy_input(cvx, cvx_statuses)), (osq.statuses, cvx_statuses),
                             strict=True):
        ts, du, fails = [], 0.0, 0
        for (xk, window, hp), ref in zip(problems, u_ref, strict=True):
            t0 = time.perf_counter()
            u = f(xk, window, hp)
            ts.append(time.perf_counter() - t0)
            if u is None or ref is None:
                fails += 1
            else:
                du = max(du, float(np.max(np.abs(u - ref))))
        out[name] = {**stats(ts), "max_abs_du_vs_rampc": du, "failures": fails, "statuses": dict(seen)}
    return out


def by_phase(ts: list[float], probe_ms: list[float], block: int, skip: int = 20) -> dict:
    """The tight replay's full step by the machine's phase: its blocks split into thirds by the phase probe timed
    right after each (an empty loop of :data:`PHASE_PROBE_TURNS` turns), the steps of each third pooled (median /
    p99, ms; the replay's first ``skip`` steps left out, as in :func:`stats`), and Spearman's ρ between a block's
    median and its probe."""
    from scipy.stats import spearmanr

    a = np.asarray(ts, dtype=float) * 1e3
    a[:skip] = np.nan
    blocks = [a[i * block : (i + 1) * block] for i in range(len(probe_ms))]
    pr = np.asarray(probe_ms, dtype=float)
    med = np.array([np.nanmedian(b) if np.isfinite(b).any() else np.nan for b in blocks])
    ok = np.isfinite(med)
    q1, q2 = np.quantile(pr[ok], [1 / 3, 2 / 3])
    out: dict = {"probe_turns": PHASE_PROBE_TURNS, "blocks": int(ok.sum()),
                 "spearman_block_median_vs_probe": float(spearmanr(med[ok], pr[ok]).statistic)}
    for name, m in (("fast", pr <= q1), ("middle", (pr > q1) & (pr <= q2)), ("slow", pr > q2)):
        m &= ok
        if not m.any():  # (a run of few blocks)
            continue
        steps = np.concatenate([b for b, keep in zip(blocks, m, strict=True) if keep])
        steps = steps[np.isfinite(steps)]
        out[name] = {"median_ms": float(np.median(steps)), "p99_ms": float(np.percentile(steps, 99)),
                     "n": int(steps.size), "probe_ms": [float(pr[m].min()), float(pr[m].max())],
                     "blocks": int(m.sum())}
    return out


def run(N: int, steps: int, seed: int, block: int) -> dict:
    loop = record_closed_loop(N, steps, seed)
    cfg, problems, u_loop = loop["cfg"], loop["problems"], loop["u_loop"]
    t_loop, t_loop_mpc, t_const = loop["t_loop"], loop["t_loop_mpc"], loop["t_constant"]
    mpc = make_controller("rampc", cfg, W_BENCH).mpc
    exact = CvxpyMPC(mpc, high_accuracy=True)
    # ---- replay interleaved at every step (cold caches), then in blocks (tight loops)
    times, ur, info = replay(cfg, problems, u_loop, 1)
    times_t, ur_t, info_t = replay(cfg, problems, u_loop, block)
    du = {r: 0.0 for r in ROUTES}
    fails = {r: 0 for r in ROUTES}
    du_exact = 0.0
    for k, (xk, window, hp) in enumerate(problems):
        ref_u = ur["rampc_mpc"][k]
        for route in ROUTES:
            if route == "rampc_mpc_no_terminal":
                continue
            if ur[route][k] is None or ref_u is None:
                fails[route] += 1
            else:
                du[route] = max(du[route], float(np.max(np.abs(ur[route][k] - ref_u))))
        if ref_u is not None and ur_t["rampc_mpc"][k] is not None:
            du["rampc_mpc_tight_vs_interleaved"] = max(du.get("rampc_mpc_tight_vs_interleaved", 0.0),
                                                       float(np.max(np.abs(ur_t["rampc_mpc"][k] - ref_u))))
        if k % 10 == 0 and ref_u is not None:
            st, u_e, *_ = exact.solve(xk, window, halfplanes=hp)
            if st == "optimal":
                du_exact = max(du_exact, float(np.max(np.abs(u_e - ref_u))))
    out: dict = {"horizon": N, "steps": steps, "n_constraints": mpc.n_constraints, "n_variables": mpc.nz,
                 "n_constraints_no_terminal": info["n_constraints_no_terminal"],
                 "closed_loop": {"rampc_full_step": stats(t_loop), "rampc_mpc": stats(t_loop_mpc),
                                 # the same steps from CONSTANT_WORK_AFTER on, and the constant work beside them
                                 "rampc_full_step_with_constant_work": stats(
                                     [t if c is not None else None for t, c in zip(t_loop, t_const, strict=True)],
                                     skip_none=True),
                                 "constant_work": stats(t_const, skip_none=True),
                                 "constant_work_turns": loop["constant_turns"]},
                 "replay": {r: stats(times[r]) for r in ROUTES},
                 "replay_tight": {r: stats(times_t[r]) for r in ROUTES},
                 "replay_tight_block": block,
                 "replay_tight_full_step_by_phase": by_phase(times_t["rampc_full_step"], info_t["phase_probe_ms"],
                                                             block),
                 # the same tight replay without each block's first step (the one that starts right after the other
                 # routes ran: cold caches): a breakdown of the p99 above, not a replacement for it
                 "replay_tight_without_block_starts": {
                     r: stats([t if k % block else None for k, t in enumerate(times_t[r])], skip_none=True)
                     for r in ("rampc_full_step", "rampc_mpc")},
                 "replay_tight_block_starts": {
                     r: stats([t if k % block == 0 else None for k, t in enumerate(times_t[r])], skip_none=True)
                     for r in ("rampc_full_step", "rampc_mpc")},
                 # the block starts by the route that ran just before (each other route ≈ equally often)
                 "replay_tight_block_starts_after": {
                     r: starts_after(times_t[r], info_t["after"][r], block) for r in ("rampc_full_step", "rampc_mpc")},
                 "max_abs_du_vs_rampc": du, "failures": fails,
                 "rampc_vs_cvxpy_high_accuracy_max_abs_du": du_exact,
                 "replay_full_step_bit_identical_to_closed_loop": bool(info["full_equal"] and info_t["full_equal"]),
                 "rampc_paths": info["paths"],
                 # each solver's own status per step, in both replays (what "not solved" was)
                 "statuses": {"replay": {r: dict(c) for r, c in info["statuses"].items()},
                              "replay_tight": {r: dict(c) for r, c in info_t["statuses"].items()}}}
    out["at_defaults"] = at_defaults(mpc, problems, ur["rampc_mpc"])
    for key in ("replay", "replay_tight"):
        base = out[key]["osqp_direct"]["median_ms"]
        for r in ROUTES:
            out[key][r]["x_osqp_direct"] = out[key][r]["median_ms"] / base
    return out


def l1_and_build(cfg: ScenarioConfig) -> dict:
    ctrl = make_controller("rampc", cfg, W_BENCH)
    c = ctrl.l1["x"]
    c.reset(np.zeros(2))
    xs = [0.01, 0.0]
    step = c.step_function  # what ComposedController calls per axis (step_floats adds one method call)
    ts, ts_f = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(20000):
            step(xs, 0.1)
        ts.append((time.perf_counter() - t0) / 20000)
        t0 = time.perf_counter()
        for _ in range(20000):
            c.step_floats(xs, 0.1)
        ts_f.append((time.perf_counter() - t0) / 20000)
    x = np.array([0.01, 0.0])
    t0 = time.perf_counter()
    for _ in range(20000):
        c.step(x, 0.1)
    t_arr = (time.perf_counter() - t0) / 20000
    from rampc.experiments.axes import axis_controllers
    from rampc.experiments.mpc_setup import make_mpc
    from rampc.sets import tracking

    l1 = axis_controllers(cfg.dt, cfg.l1)
    builds, cached = [], []
    for _ in range(3):
        tracking._CACHE.clear()  # a new design: the invariant set for tracking is computed (LPs)
        t0 = time.perf_counter()
        make_mpc("tube", cfg.mpc, l1, cfg.dt, W=W_BENCH)
        builds.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        make_mpc("tube", cfg.mpc, l1, cfg.dt, W=W_BENCH)  # the same design again: the set comes from the cache
        cached.append(time.perf_counter() - t0)
    for _ in range(12):  # more samples of the cached build (milliseconds each)
        t0 = time.perf_counter()
        make_mpc("tube", cfg.mpc, l1, cfg.dt, W=W_BENCH)
        cached.append(time.perf_counter() - t0)
    nt = dataclasses.replace(cfg.mpc, terminal_set="none")
    plain = []
    for _ in range(15):
        t0 = time.perf_counter()
        make_mpc("tube", nt, l1, cfg.dt, W=W_BENCH)
        plain.append(time.perf_counter() - t0)
    return {"l1_step_us_floats": float(np.median(ts) * 1e6), "l1_step_us_step_floats": float(np.median(ts_f) * 1e6),
            "l1_step_us_ndarray": t_arr * 1e6,
            "tube_build_ms_median": float(np.median(builds) * 1e3),
            "tube_build_ms_cached_terminal_set": float(np.median(cached) * 1e3),
            "tube_build_ms_no_terminal_set": float(np.median(plain) * 1e3)}


def _horizon(results: dict, N: int) -> dict:
    return next(r for r in results["horizons"] if r["horizon"] == N)


#: issue 8's targets: (what, the bound as written, the bound, unit, its value in a results dict). The replay of the
#: targets is the tight one (the issue's closed-loop bound is twice its replay's, as a closed loop's medians are
#: ≈ 1.8× a tight replay's); the construction is the default tube's with its invariant set cached.
TARGETS = (
    ("N = 20 full step, tight replay: median", "≤ 0.05 ms", 0.05, "ms",
     lambda r: _horizon(r, 20)["replay_tight"]["rampc_full_step"]["median_ms"]),
    ("N = 20 full step, tight replay: p99", "≤ 0.2 ms", 0.2, "ms",
     lambda r: _horizon(r, 20)["replay_tight"]["rampc_full_step"]["p99_ms"]),
    ("N = 20 full step, closed loop: median", "≤ 0.1 ms", 0.1, "ms",
     lambda r: _horizon(r, 20)["closed_loop"]["rampc_full_step"]["median_ms"]),
    ("N = 20 full step, closed loop: p99", "≤ 0.2 ms", 0.2, "ms",
     lambda r: _horizon(r, 20)["closed_loop"]["rampc_full_step"]["p99_ms"]),
    ("N = 50 full step, tight replay: median", "≤ 0.12 ms", 0.12, "ms",
     lambda r: _horizon(r, 50)["replay_tight"]["rampc_full_step"]["median_ms"]),
    ("ℓ1 update, per axis", "≤ 2 µs", 2.0, "µs", lambda r: r["misc"]["l1_step_us_floats"]),
    ("default tube's construction (invariant set cached)", "≤ 10 ms", 10.0, "ms",
     lambda r: r["misc"]["tube_build_ms_cached_terminal_set"]),
)


def targets(results: dict) -> list[tuple[str, str, float | None, bool | None]]:
    """Each of :data:`TARGETS` in ``results``: (what, bound, value, met); value and met None when not measured
    (a horizon left out)."""
    out = []
    for what, bound_text, bound, _unit, get in TARGETS:
        try:
            v = float(get(results))
        except (KeyError, StopIteration):
            out.append((what, bound_text, None, None))
            continue
        out.append((what, bound_text, v, v <= bound))
    return out


def targets_table(results: dict) -> str:
    rows = ["| issue 8's target | bound | this run | |", "|---|---|---|---|"]
    for (what, bound_text, v, met), (*_, unit, _g) in zip(targets(results), TARGETS, strict=True):
        shown = "not measured" if v is None else f"{v:.3f} {unit}" if unit == "ms" and v < 1 else f"{v:.2f} {unit}"
        rows.append(f"| {what} | {bound_text} | {shown} | {'' if met is None else 'met' if met else '**missed**'} |")
    rows.append("")
    rows.append("The targets' replay is the tight one: the issue puts its closed-loop bound at twice its replay bound, "
                "as a closed loop's medians are ≈ 1.8× a tight replay's; the *every step* replay, in which the other "
                "routes empty the caches before each step, is slower than both.")
    return "\n".join(rows)


def other_statuses(seen: dict[str, int] | None) -> str:
    """``": 'solved inaccurate' 5, …"``: the solver's statuses other than solved / optimal and how often each came
    (a results file from before they were recorded: empty)."""
    other = sorted(((k, v) for k, v in (seen or {}).items() if k not in ("solved", "optimal")), key=lambda kv: -kv[1])
    return (": " + ", ".join(f"'{k}' {v}" for k, v in other)) if other else ""


def readme_table(results: dict) -> str:
    lines = ["| N | rows | replay | closed loop: full step | full step | rampc MPC | rampc MPC, no terminal set | "
             "OSQP direct | cvxpy | DAQP alone | max \\|Δu\\| OSQP / cvxpy / vs exact |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    f = lambda d: f"{d['median_ms']:.3f} / {d['p99_ms']:.3f}"  # noqa: E731
    for r in results["horizons"]:
        cl = r["closed_loop"]
        du = r["max_abs_du_vs_rampc"]
        for key, label in (("replay_tight", f"tight (blocks of {r.get('replay_tight_block', 50)})"),
                           ("replay", "every step")):
            if key not in r:
                continue
            rp = r[key]
            first = key == "replay_tight" or "replay_tight" not in r
            lines.append(
                f"| {r['horizon'] if first else ''} | {r['n_constraints'] if first else ''} | {label} | "
                f"{f(cl['rampc_full_step']) if first else ''} | {f(rp['rampc_full_step'])} | "
                f"{f(rp['rampc_mpc'])} | {f(rp.get('rampc_mpc_no_terminal', rp['rampc_mpc']))} | "
                f"{f(rp['osqp_direct'])} | {f(rp['cvxpy'])} | {f(rp['daqp_lean'])} | "
                + (f"{du['osqp_direct']:.1e} / {du['cvxpy']:.1e} / {r['rampc_vs_cvxpy_high_accuracy_max_abs_du']:.1e} |"
                   if first else " |"))
    lines.append("")
    lines.append("Median / p99 per step in ms. Replay *tight*: each route on a block of consecutive recorded problems "
                 "before the next route takes them (a controller running alone); *every step*: each problem through "
                 "every route in turn, so that each route starts with caches the others emptied.")
    dflt = [r for r in results["horizons"] if "at_defaults" in r]
    if dflt:

        def alt(d: dict) -> str:
            return (f"{f(d)}, max |Δu| {d['max_abs_du_vs_rampc']:.1e}"
                    + (f", {d['failures']} steps not solved (a status other than solved / optimal"
                       f"{other_statuses(d.get('statuses'))})" if d["failures"] else ""))

        def eps6(r: dict) -> str:
            seen = r.get("statuses", {}).get("replay", {}).get("osqp_direct")
            return (f"N = {r['horizon']}: {r['failures']['osqp_direct']} of {r['steps']} steps with a status other "
                    f"than solved{other_statuses(seen)}, at up to 20 000 iterations")

        lines.append("")
        lines.append("OSQP direct above runs at eps 1e-6 with polishing (" + "; ".join(
            eps6(r) for r in dflt) + "). At the settings a user who does not tune "
            "gets, on the same problems after the replays (median / p99 ms): " + "; ".join(
            f"N = {r['horizon']}: OSQP direct at OSQP's defaults (eps 1e-3, no polishing) "
            f"{alt(r['at_defaults']['osqp_direct_defaults'])}; cvxpy with OSQP at cvxpy's (eps 1e-5) "
            f"{alt(r['at_defaults']['cvxpy_osqp'])}" for r in dflt) + ".")
    lines.append("")
    lines.append(targets_table(results))
    m = results["misc"]
    split = [r for r in results["horizons"] if "replay_tight_without_block_starts" in r]
    if split:
        lines.append("")
        lines.append("The tight replay's full step split by where in its block a step falls (median / p99, ms): "
                     + "; ".join(
                         f"N = {r['horizon']}: the {r['replay_tight_block_starts']['rampc_full_step']['n']} first "
                         f"steps of a block (right after another route ran) "
                         f"{f(r['replay_tight_block_starts']['rampc_full_step'])}, the other "
                         f"{r['replay_tight_without_block_starts']['rampc_full_step']['n']} "
                         f"{f(r['replay_tight_without_block_starts']['rampc_full_step'])}" for r in split) + ".")
    ph = [r for r in results["horizons"] if "replay_tight_full_step_by_phase" in r]
    if ph:

        def third(d: dict, name: str) -> str:
            t = d[name]
            return (f"{name} third ({t['blocks']} blocks, probe {t['probe_ms'][0]:.2f}–{t['probe_ms'][1]:.2f} ms) "
                    f"{f(t)}")

        lines.append("")
        lines.append("The tight replay's full step by the machine's phase — its blocks split into thirds by an empty "
                     f"loop of {ph[0]['replay_tight_full_step_by_phase']['probe_turns']:,} turns timed right after "
                     "each (median / p99, ms): " + "; ".join(
                         f"N = {r['horizon']}: " + ", ".join(
                             third(r["replay_tight_full_step_by_phase"], n) for n in ("fast", "middle", "slow")
                             if n in r["replay_tight_full_step_by_phase"])
                         + f" (Spearman ρ of a block's median with its probe "
                         f"{r['replay_tight_full_step_by_phase']['spearman_block_median_vs_probe']:.2f})"
                         for r in ph) + ".")
    by = [r for r in results["horizons"] if "replay_tight_block_starts_after" in r]
    if by:

        def after(d: dict) -> str:
            return ", ".join(f"after {p} {s['median_ms']:.3f} ({s['n']})" for p, s in d.items())

        lines.append("")
        lines.append("The first steps of a block by the route that ran just before (median ms, number of steps): "
                     + "; ".join(f"N = {r['horizon']}: full step "
                                 f"{after(r['replay_tight_block_starts_after']['rampc_full_step'])}; MPC alone "
                                 f"{after(r['replay_tight_block_starts_after']['rampc_mpc'])}" for r in by) + ".")
    const = [r for r in results["horizons"] if "constant_work" in r["closed_loop"]]
    if const:
        lines.append("")
        lines.append("What the machine alone does to a step this short — constant work (an empty Python loop as long "
                     "as the step's median) timed between the same plant steps of the closed loop, beside the step "
                     "on the same steps (median / p99, ms): " + "; ".join(
                         f"N = {r['horizon']}: constant work {f(r['closed_loop']['constant_work'])}, full step "
                         f"{f(r['closed_loop']['rampc_full_step_with_constant_work'])}" for r in const) + ".")
    ms = results.get("machine_speed")
    if ms:
        clock = f" at {ms['cpu_mhz'] / 1000:.1f} GHz" if ms.get("cpu_mhz") else ""
        lines.append("")
        lines.append(f"The machine: {ms['cpu']}{clock}, {ms['cores']} cores; an empty Python loop of 10⁶ turns took "
                     f"{ms['python_loop_1e6_ms']:.1f} ms (a machine's speed, to compare runs on different machines: "
                     "`benchmarks/bench_history.py`).")
    gaps = [(w, results[k]) for w, k in (("before", "clock_gaps_before"), ("after", "clock_gaps_after"))
            if k in results]
    if gaps:
        lines.append("")
        lines.append("A loop that only reads the clock (2 s) found the process stopped for more than 20 µs "
                     + " and ".join(f"{g['per_s_over_20us']:.0f} times a second {w} the run ({g['share_of_time']:.1%} "
                                    f"of the time; over 100 µs {g['per_s_over_100us']:.0f} times, the longest "
                                    f"{g['max_us']:.0f} µs)" for w, g in gaps)
                     + ": a step is stopped with a probability of about that rate × its length.")
    lines.append("")
    lines.append(f"ℓ1 update: {m['l1_step_us_floats']:.2f} µs per axis "
                 f"({m['l1_step_us_ndarray']:.2f} µs through `step(ndarray)`). Default tube construction (mRPI + "
                 f"certificate, tightening, invariant set for tracking, QP build): {m['tube_build_ms_median']:.0f} ms "
                 f"for a new design, {m['tube_build_ms_cached_terminal_set']:.0f} ms when the set is cached, "
                 f"{m['tube_build_ms_no_terminal_set']:.0f} ms without terminal set.")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--horizons", type=int, nargs="+", default=[20, 50])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--block", type=int, default=50, help="problems per route in the tight replay")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "mpc.json"))
    ap.add_argument("--readme", action="store_true", help="rewrite the README's benchmark table")
    ap.add_argument("--from-json", metavar="PATH", help="measure nothing: print (with --readme, write) the table of "
                    "the results in PATH (a results file of an earlier run)")
    args = ap.parse_args()
    if args.from_json:
        write_table(json.loads(Path(args.from_json).read_text()), args.readme)
        return
    res = {"machine": f"{platform.processor() or platform.machine()}, Python {platform.python_version()}",
           "seed": args.seed, "horizons": []}
    res["machine_speed"] = machine_speed()
    print(res["machine_speed"], flush=True)
    res["clock_gaps_before"] = clock_gaps()
    for N in args.horizons:
        r = run(N, args.steps, args.seed, args.block)
        res["horizons"].append(r)
        print(json.dumps({k: r[k] for k in ("horizon", "closed_loop", "replay", "replay_tight", "max_abs_du_vs_rampc",
                                            "failures",
                                            "rampc_vs_cvxpy_high_accuracy_max_abs_du", "rampc_paths",
                                            "replay_full_step_bit_identical_to_closed_loop")}, indent=1), flush=True)
    res["misc"] = l1_and_build(ScenarioConfig())
    print(res["misc"])
    res["clock_gaps_after"] = clock_gaps()
    print({k: res[k] for k in ("clock_gaps_before", "clock_gaps_after")})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2))
    write_table(res, args.readme)


def write_table(res: dict, readme: bool) -> None:
    """Print the table of ``res``; with ``readme``, also write it between the README's markers."""
    table = readme_table(res)
    print(table)
    if readme:
        path = Path(__file__).resolve().parents[1] / "README.md"
        text = path.read_text()
        a, b = "<!-- bench:mpc:start -->", "<!-- bench:mpc:end -->"
        i, j = text.index(a) + len(a), text.index(b)
        path.write_text(text[:i] + "\n" + table + "\n" + text[j:])
        print(f"updated {path}")


if __name__ == "__main__":
    main()

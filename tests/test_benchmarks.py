"""The benchmark's own design: the order in which ``bench_mpc.py`` interleaves the routes."""

from __future__ import annotations

import importlib.util
import itertools
import math
import os
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_mpc.py"


@pytest.fixture(scope="module")
def bench_mpc():
    spec = importlib.util.spec_from_file_location("bench_mpc", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _adjacent(orders: list[list[int]], n: int) -> np.ndarray:
    seq = [r for row in orders for r in row]
    P = np.zeros((n, n), dtype=int)
    for a, b in itertools.pairwise(seq):
        P[a, b] += 1
    return P


@pytest.mark.parametrize("n", [2, 4, 6, 8])
def test_route_orders_make_every_route_follow_every_other_equally_often(bench_mpc, n: int) -> None:
    cycle = n * (n - 1)  # the design is exactly balanced over whole cycles of shifts
    for n_blocks in (1, 2, n + 1, cycle - 1, cycle, 3 * cycle, 3 * cycle + 2):
        orders = bench_mpc.route_orders(n_blocks, n)
        assert len(orders) == n_blocks
        assert all(sorted(row) == list(range(n)) for row in orders)  # each route once per block
        P = _adjacent(orders, n)
        assert np.trace(P) == 0, "a route follows itself: its next block would not start cold"
        if n_blocks % cycle == 0:
            off = P[~np.eye(n, dtype=bool)]
            # n_blocks/cycle full cycles: every ordered pair (n−1)·n_blocks/cycle times, but one boundary fewer
            assert off.max() - off.min() <= 1, P
            assert off.sum() == n * n_blocks - 1


def test_route_orders_of_the_benchmark_start_each_route_after_each_other_about_equally(bench_mpc) -> None:
    n = len(bench_mpc.ROUTES)
    orders = bench_mpc.route_orders(30, n)  # 1500 steps in blocks of 50
    before = np.zeros((n, n), dtype=int)  # [route, the route that ran before its block's first problem]
    for b in range(1, len(orders)):
        for i, r in enumerate(orders[b]):
            before[r, orders[b][i - 1] if i else orders[b - 1][-1]] += 1
    off = before[~np.eye(n, dtype=bool)]
    assert off.min() >= 5 and off.max() <= 6, before


def test_route_orders_refuse_an_odd_number_of_routes(bench_mpc) -> None:
    with pytest.raises(ValueError, match="even"):
        bench_mpc.route_orders(10, 5)


_FOOTPRINT = """# callgrind format
version: 1
events: Ir Dr Dw I1mr D1mr D1mw ILmr DLmr DLmw
ob=(1) /usr/lib/libpython3.11.so.1.0
fn=(1) _PyEval_EvalFrameDefault
0 100 10 5 3 2 1 3 2 1
+2 50 5 0 1 0 0 1 0 0
cob=(2) ???
cfn=(2) 0x0000000000401000
calls=1 0
0 999 999 999 999 999 999 999 999 999
ob=(2)
fn=(2)
0 40 4 4 2 2 2 2 2 2
fn=(3) 0x0000000000402010
0 7 1 1 1 1 1 1 1 1
"""


def test_footprint_counts_self_costs_and_names_the_kernels_functions(tmp_path) -> None:
    """footprint.py's reading of a callgrind dump: a call's inclusive cost is not added to the caller, names given
    once are reused by id, and code without symbols goes to the kernel function whose symbol precedes it."""
    spec = importlib.util.spec_from_file_location("footprint", _PATH.parent / "footprint.py")
    fp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fp)
    dump = tmp_path / "cg.out.1"
    dump.write_text(_FOOTPRINT)
    cost = fp.parse(dump)
    py = cost[("/usr/lib/libpython3.11.so.1.0", "_PyEval_EvalFrameDefault")]
    assert py == [150, 15, 5, 4, 2, 1, 4, 2, 1]  # the two cost lines, not the call's 999s
    assert cost[("???", "0x0000000000401000")][0] == 40 and cost[("???", "0x0000000000402010")][0] == 7
    jit = [{"dispatcher": "control_step", "entry": 0x401000, "base": 0x401000,
            "symbols": [(0, "control_step"), (0x1000, "fill")]}]
    by_lib, by_fn = fp.attribute(cost, jit)
    assert by_lib["compiled kernel (numba)"][0] == 47 and by_lib["libpython3.11"][0] == 150
    assert by_fn["control_step"][0] == 40 and by_fn["fill (in control_step)"][0] == 7
    assert fp.lines(by_lib["compiled kernel (numba)"]) == {"instructions": 47, "code_lines": 3, "data_lines": 6,
                                                          "l1i_misses": 3, "data_lines_written": 3}


def test_ab_revision_build_lists_the_arrays_that_differ_bit_for_bit() -> None:
    """ab_revision.py --build's comparison: two MPCs built alike differ in no array of their own (work buffers
    aside), one built with another weight differs in that weight and in what the QP core derives from it."""
    spec = importlib.util.spec_from_file_location("ab_revision", _PATH.parent / "ab_revision.py")
    ab = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ab)
    from rampc.mpc.core import LinearMPC

    def make(q: float) -> LinearMPC:
        return LinearMPC([[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]], np.diag([q, 1.0]), [[0.1]], 5,
                         input_lower=[-1.0], input_upper=[1.0])

    a, b, c = make(1.0), make(1.0), make(1.0 + 2.0**-40)
    scratch = set(ab.differing_arrays(a, b))
    assert "mpc.Q" not in scratch and "mpc.qp._kf" not in scratch
    diff = set(ab.differing_arrays(a, c)) - scratch
    assert {"mpc.Q", "mpc.P", "mpc.qp._kf"} <= diff


def test_clock_gaps_sees_the_process_stopped_and_spin_turns_scale_with_the_time(bench_mpc) -> None:
    """bench_mpc.py's probes of the machine: a thread that holds the interpreter (a Python busy loop) stops the
    clock-reading loop as a hypervisor would, and the stop is counted; a spin calibrated to twice the time takes
    about twice the turns."""
    import threading
    import time

    def hold() -> None:  # wait a little, then keep the interpreter ≈ 30 ms (its switch interval is 5 ms)
        time.sleep(0.05)
        end = time.perf_counter() + 0.03
        while time.perf_counter() < end:
            pass

    th = threading.Thread(target=hold)
    th.start()
    g = bench_mpc.clock_gaps(0.2)
    th.join()
    assert g["per_s_over_100us"] * g["seconds"] >= 1  # the holder's slices stopped the probe
    assert g["max_us"] >= 1000 and 0.0 < g["share_of_time"] < 1.0
    assert g["per_s_over_20us"] >= g["per_s_over_50us"] >= g["per_s_over_100us"]
    # each calibration times its own spins: the median of five pairs, so that one pair across a change of the
    # machine's phase (±2× within minutes here) cannot decide it
    ratios = [bench_mpc.spin_turns(4e-5) / bench_mpc.spin_turns(2e-5) for _ in range(5)]
    assert 1.3 < float(np.median(ratios)) < 3.0, ratios


def test_targets_are_checked_against_the_bounds_and_a_missing_horizon_is_not_measured(bench_mpc) -> None:
    """The README's and bench_history.py's check of issue 8's targets: at the bound is met, above it missed, a
    horizon the run left out is "not measured" (never met by default)."""
    s = lambda med, p99: {"median_ms": med, "p99_ms": p99}  # noqa: E731
    res = {"horizons": [{"horizon": 20, "replay_tight": {"rampc_full_step": s(0.05, 0.2000001)},
                         "closed_loop": {"rampc_full_step": s(0.1, 0.2)}}],
           "misc": {"l1_step_us_floats": 2.5, "tube_build_ms_cached_terminal_set": 9.0}}
    got = {what: (v, met) for what, _b, v, met in bench_mpc.targets(res)}
    assert got["N = 20 full step, tight replay: median"] == (0.05, True)
    assert got["N = 20 full step, tight replay: p99"][1] is False
    assert got["N = 20 full step, closed loop: p99"] == (0.2, True)
    assert got["N = 50 full step, tight replay: median"] == (None, None)
    assert got["ℓ1 update, per axis"] == (2.5, False)
    table = bench_mpc.targets_table(res)
    assert table.count("**missed**") == 2 and "not measured" in table


def test_bench_phase_summary_ranks_the_probes_and_splits_by_the_loop_probe() -> None:
    """bench_phase.py's summary on synthetic samples: a step that follows the loop probe has ρ = 1 with it (and
    ρ ≈ 0 with a probe of noise), the fast third of the loop probe holds the fast steps, and the share of windows
    under the target counts the windows whose median is under it."""
    spec = importlib.util.spec_from_file_location("bench_phase", _PATH.parent / "bench_phase.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rng = np.random.default_rng(0)
    n = 30 * mod.WINDOW
    loop = np.repeat(rng.permutation(np.linspace(19.0, 34.0, 30)), mod.WINDOW)  # 30 phases of a window each
    step = 0.0025 * loop  # 0.0475, 0.0488, 0.0501, … ms
    samples = [{"t": 1000.0 + 0.2 * i, "step_ms": float(step[i]), "loop_ms": float(loop[i]),
                "l2_us": float(rng.random()), "mem16_ms": float(40.0 - loop[i]), "steal_pct": 0.0,
                "runq_wait_pct": float(loop[i] - 19.0), "others_busy_pct": 1.0} for i in range(n)]
    s = mod.summary(samples)
    rho = s["spearman_with_step"]
    assert rho["loop_ms"]["per_window"] == pytest.approx(1.0) and rho["mem16_ms"]["per_window"] == pytest.approx(-1.0)
    assert abs(rho["l2_us"]["per_sample"]) < 0.2
    assert rho["runq_wait_pct"]["per_window"] == pytest.approx(1.0)
    assert rho["steal_pct"]["per_sample"] is None and rho["steal_pct"]["window_range"] == [0.0, 0.0]  # constant
    thirds = s["by_loop_probe_third"]
    assert thirds["fast"]["step_median_ms"] < thirds["middle"]["step_median_ms"] < thirds["slow"]["step_median_ms"]
    assert thirds["fast"]["runq_wait_pct"] < thirds["slow"]["runq_wait_pct"] and thirds["slow"]["steal_pct"] == 0.0
    assert thirds["fast"]["loop_ms"][1] < thirds["slow"]["loop_ms"][0]
    assert s["windows_meeting_target"] == pytest.approx(2 / 30)  # the windows at a loop of 19 and 19.5 ms
    assert s["windows"] == 30 and [m["minute"] for m in s["per_minute"]] == list(range(3))
    import json

    back = json.loads(mod.dump({"summary": s, "samples": mod.columns(samples)}))  # the results file's form
    assert back["summary"] == s and back["samples"]["t"][:2] == [0.0, 0.2]
    assert back["samples"]["loop_ms"] == [float(f"{x['loop_ms']:.4g}") for x in samples]


def test_bench_phase_sched_shares_from_two_readings() -> None:
    """The shares of CPU time taken away between two readings of the counters: steal of the VM's CPU time, the
    run-queue wait of the wall time, the others' busy time (the VM's busy jiffies less this process's CPU time)."""
    spec = importlib.util.spec_from_file_location("bench_phase", _PATH.parent / "bench_phase.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    hz = os.sysconf("SC_CLK_TCK")
    # wall 2 s; the VM's 2 CPUs 4 s = 4 hz jiffies, of which steal 0.2 s, busy 1.5 s; this process 1 s, waited 0.1 s
    a = (10.0, 1000.0, 5.0, 300.0, 3.0, 0.5)
    b = (12.0, 1000.0 + 4 * hz, 5.0 + 0.2 * hz, 300.0 + 1.5 * hz, 4.0, 0.6)
    got = mod.sched_shares(a, b)
    assert got == pytest.approx({"steal_pct": 5.0, "runq_wait_pct": 5.0, "others_busy_pct": 12.5})
    assert mod.sched_shares(None, b) == {} and mod.sched_shares(a, a) == {}
    now = mod.sched_counters()
    if now is not None:  # Linux: real counters, increasing
        assert len(now) == 6 and all(math.isfinite(v) for v in now)


def test_by_phase_splits_the_blocks_by_their_probe(bench_mpc) -> None:
    """bench_mpc.py's split of the tight replay by the machine's phase: blocks whose probe is slow hold the slow
    steps, each third pools its blocks' steps, and ρ is 1 when a block's median follows its probe."""
    block, probe = 4, [2.0, 6.0, 3.0, 5.0, 1.0, 4.0]
    ts = [p * 1e-5 * (1 + 0.01 * j) for p in probe for j in range(block)]  # a block's steps follow its probe
    d = bench_mpc.by_phase(ts, probe, block, skip=0)
    assert d["blocks"] == 6 and d["spearman_block_median_vs_probe"] == pytest.approx(1.0)
    assert [d[n]["blocks"] for n in ("fast", "middle", "slow")] == [2, 2, 2]
    assert d["fast"]["probe_ms"] == [1.0, 2.0] and d["slow"]["probe_ms"] == [5.0, 6.0]
    assert d["fast"]["n"] == 2 * block
    assert d["fast"]["median_ms"] < d["middle"]["median_ms"] < d["slow"]["median_ms"]
    few = bench_mpc.by_phase(ts[: 2 * block], probe[:2], block, skip=0)  # two blocks: no middle third
    assert "middle" not in few and few["fast"]["blocks"] == few["slow"]["blocks"] == 1
    warm = bench_mpc.by_phase(ts, probe, block, skip=6)  # the replay's first 6 steps left out, as stats() does
    assert warm["blocks"] == 5 and warm["fast"]["n"] == 2 * block and warm["slow"]["n"] == block + 2  # (6: 2 left)


def test_perf_map_names_the_functions_compiled_in_the_process(tmp_path) -> None:
    """perf_map.py writes one ``address extent name`` line (hex) per function of a module's compiled code libraries,
    sorted by address, each extent reaching the next function; a function compiled in the process is named (one
    loaded from numba's cache would not be: the script then says so)."""
    import types

    import numba

    spec = importlib.util.spec_from_file_location("perf_map", _PATH.parent / "perf_map.py")
    pm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pm)
    mod = types.ModuleType("tiny_kernel")

    @numba.njit(cache=False)
    def helper(x):
        return x * 2.0 + 1.0

    @numba.njit(cache=False)
    def entry(x):
        return helper(x) - 3.0

    mod.entry, mod.helper, mod.not_compiled = entry, helper, len
    assert pm.write_map(mod, tmp_path / "none.map") == 0  # nothing called yet: no code library
    assert entry(2.0) == 2.0
    n = pm.write_map(mod, tmp_path / "perf.map")
    lines = (tmp_path / "perf.map").read_text().splitlines()
    assert n == len(lines) > 0
    rows = [(int(a, 16), int(s, 16), name) for a, s, name in (ln.split(" ", 2) for ln in lines)]
    addrs = [a for a, _, _ in rows]
    assert addrs == sorted(addrs) and len(set(addrs)) == len(addrs)
    for (a, s, _), (b, _, _) in itertools.pairwise(rows):
        assert 0 < s <= b - a
    assert any("entry" in name for _, _, name in rows) and any("helper" in name for _, _, name in rows)


def test_the_readme_names_the_statuses_of_the_unsolved_steps(bench_mpc) -> None:
    """The statuses other than solved / optimal, most frequent first; none recorded (an older results file) or
    all solved: nothing."""
    seen = {"solved": 1493, "maximum iterations reached": 2, "solved inaccurate": 5}
    assert bench_mpc.other_statuses(seen) == ": 'solved inaccurate' 5, 'maximum iterations reached' 2"
    assert bench_mpc.other_statuses({"optimal": 80, "optimal_inaccurate": 3}) == ": 'optimal_inaccurate' 3"
    assert bench_mpc.other_statuses({"solved": 80}) == bench_mpc.other_statuses(None) == ""

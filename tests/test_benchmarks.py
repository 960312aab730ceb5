"""The benchmark's own design: the order in which ``bench_mpc.py`` interleaves the routes."""

from __future__ import annotations

import importlib.util
import itertools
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

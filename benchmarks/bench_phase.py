"""How the machine's speed moves the step: the N = 20 full step replayed again and again for some minutes, each
replay beside probes of the machine, to see whether the probes track the step's speed.

``bench_mpc.py`` measures its loop probe (an empty Python loop of 10⁶ turns) once before its run, and on this
shared 2-core machine its medians have differed by 2× between runs of the same code. This script records the
benchmark's closed loop once (``bench_mpc.record_closed_loop``: N = 20, circle past the obstacle), then until
``--seconds`` have passed repeats one sample: a fresh controller's tight replay of the recorded steps
(``step_window``, the median over the steps after the first 20), then three probes of the machine:

- ``loop_ms``: an empty Python loop of 10⁶ turns (least of 3; the probe ``bench_mpc.py`` records);
- ``l2_us``: the sum of a 512 KiB array and a 256 × 256 matrix-vector product (median of 200; data from L2);
- ``mem16_ms``: the sum of a 16 MB array (median of 5; data from memory).

and, over each sample, what the guest's kernel sees of the CPU being taken away (Linux's ``/proc``):

- ``steal_pct``: the hypervisor's steal time, in % of the VM's CPU time (``/proc/stat``);
- ``runq_wait_pct``: this process's time runnable but waiting for a CPU, in % of the sample's wall time
  (``/proc/self/schedstat``);
- ``others_busy_pct``: the VM's busy CPU time not spent by this process, in % of the VM's CPU time.

If the step slows while all three stay near zero, what slows it is invisible to the guest (another tenant on the
same physical core or its caches, or the host's clock speed).

It prints each sample and a summary (Spearman's ρ of each probe with the step median, per sample and over
windows of 25 samples ≈ 5 s; the step median in the windows of the fastest, middle and slowest third of the loop
probe; the share of windows with a step median ≤ 0.05 ms, issue 8's target; medians per minute), and writes
``benchmarks/results/phase.json``.

    python benchmarks/bench_phase.py [--seconds 480] [--steps 400]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_mpc as bm

OUT = Path(__file__).resolve().parent / "results" / "phase.json"
WINDOW = 25  # samples per window of the summary (≈ 5 s)
TARGET_MS = 0.05  # issue 8: N = 20 full step, tight replay, median
SCHED = ("steal_pct", "runq_wait_pct", "others_busy_pct")  # sched_shares' keys


def replay_median(cfg: object, problems: list) -> float:
    """A fresh controller's tight replay of ``problems``: the median step [ms] after the first 20
    (``bench_mpc.stats``)."""
    c = bm.make_controller("rampc", cfg, bm.W_BENCH)
    c.reset(problems[0][0])
    ts = []
    for xk, window, hp in problems:
        t0 = time.perf_counter()
        c.step_window(xk, window, hp)
        ts.append(time.perf_counter() - t0)
    return bm.stats(ts)["median_ms"]


def probes(a: np.ndarray, m: np.ndarray, v: np.ndarray, big: np.ndarray) -> dict[str, float]:
    loop = []
    for _ in range(3):
        t0 = time.perf_counter()
        bm.spin(1_000_000)
        loop.append(time.perf_counter() - t0)
    l2 = []
    for _ in range(200):
        t0 = time.perf_counter()
        a.sum()
        m @ v
        l2.append(time.perf_counter() - t0)
    mem = []
    for _ in range(5):
        t0 = time.perf_counter()
        big.sum()
        mem.append(time.perf_counter() - t0)
    return {"loop_ms": min(loop) * 1e3, "l2_us": float(np.median(l2)) * 1e6, "mem16_ms": float(np.median(mem)) * 1e3}


def sched_counters() -> tuple[float, ...] | None:
    """(wall s, VM CPU jiffies, VM steal jiffies, VM busy jiffies, own CPU s, own run-queue wait s), or None
    where ``/proc`` does not have them (not Linux)."""
    try:
        with open("/proc/stat") as fh:
            cpu = [float(v) for v in fh.readline().split()[1:]]
        with open("/proc/self/schedstat") as fh:
            wait_ns = float(fh.read().split()[1])  # (run time, wait time, time slices)
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal [guest guest_nice: counted in user and nice already]
    total = sum(cpu[:8])
    busy = total - cpu[3] - cpu[4] - cpu[7]
    return time.perf_counter(), total, cpu[7], busy, time.process_time(), wait_ns * 1e-9


def sched_shares(before: tuple[float, ...] | None, after: tuple[float, ...] | None) -> dict[str, float]:
    """The shares of :func:`sched_counters` between two readings, in % (empty without ``/proc``)."""
    if before is None or after is None:
        return {}
    d = [b - a for a, b in zip(before, after, strict=True)]
    wall, total, steal, busy, own, wait = d
    if not (wall > 0.0 and total > 0.0):
        return {}
    hz = os.sysconf("SC_CLK_TCK")
    return {"steal_pct": 100.0 * steal / total, "runq_wait_pct": 100.0 * wait / wall,
            "others_busy_pct": max(0.0, 100.0 * (busy - own * hz) / total)}


def windows(v: np.ndarray) -> np.ndarray:
    n = v.size // WINDOW
    return np.array([np.median(v[i * WINDOW : (i + 1) * WINDOW]) for i in range(n)])


def _rho(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman's ρ, or None when it is undefined (a constant column: a share that stayed 0)."""
    if np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
        return None
    r = float(spearmanr(a, b).statistic)
    return r if math.isfinite(r) else None


def summary(samples: list[dict[str, float]]) -> dict[str, object]:
    s = np.array([x["step_ms"] for x in samples])
    sw = windows(s)
    out: dict[str, object] = {"samples": len(samples), "step_median_ms": float(np.median(s)),
                              "step_p10_p90_ms": [float(q) for q in np.percentile(s, [10, 90])],
                              "window_samples": WINDOW, "windows": int(sw.size)}
    keys = [k for k in ("loop_ms", "l2_us", "mem16_ms", *SCHED) if k in samples[0]]
    col = {k: np.array([x[k] for x in samples]) for k in keys}
    win = {k: windows(v) for k, v in col.items()}  # (each column's window medians, once)
    out["spearman_with_step"] = {
        k: {"per_sample": _rho(s, col[k]),
            "per_window": _rho(sw, win[k]) if sw.size > 2 else None,
            "window_range": [float(win[k].min()), float(win[k].max())] if sw.size else None}
        for k in keys}
    if sw.size >= 3:
        lw = win["loop_ms"]
        q1, q2 = np.quantile(lw, [1 / 3, 2 / 3])
        shw = {k: win[k] for k in SCHED if k in win}
        out["by_loop_probe_third"] = {
            name: {"loop_ms": [float(lw[m].min()), float(lw[m].max())], "step_median_ms": float(np.median(sw[m])),
                   **{k: float(np.median(w[m])) for k, w in shw.items()}}
            for name, m in (("fast", lw <= q1), ("middle", (lw > q1) & (lw <= q2)), ("slow", lw > q2)) if m.any()}
        out["windows_meeting_target"] = float(np.mean(sw <= TARGET_MS))
    t = np.array([x["t"] for x in samples]) - samples[0]["t"]
    lp = col["loop_ms"]
    out["per_minute"] = [{"minute": m // 60, "step_median_ms": float(np.median(s[(t >= m) & (t < m + 60)])),
                          "loop_ms": float(np.median(lp[(t >= m) & (t < m + 60)]))}
                         for m in range(0, int(t[-1]) + 1, 60) if ((t >= m) & (t < m + 60)).any()]
    return out


def columns(samples: list[dict[str, float]]) -> dict[str, list[float]]:
    """The samples as one list per quantity (times from the first sample's, s), to 4 significant digits."""
    if not samples:
        return {}
    t0 = samples[0]["t"]
    return {k: [float(f"{(x[k] - t0 if k == 't' else x[k]):.4g}") for x in samples] for k in samples[0]}


def dump(res: dict) -> str:
    """``res`` as JSON: indented, but each column of the samples on one line."""
    head = json.dumps({k: v for k, v in res.items() if k != "samples"}, indent=1)
    cols = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in res["samples"].items())
    return head[:-2] + ',\n "samples": {\n' + cols + "\n }\n}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=480.0)
    ap.add_argument("--steps", type=int, default=400)
    args = ap.parse_args()
    rec = bm.record_closed_loop(20, args.steps, 0)
    cfg, problems = rec["cfg"], rec["problems"]
    rng = np.random.default_rng(0)
    a, m, v = rng.random(64 * 1024), rng.random((256, 256)), np.ones(256)
    big = rng.random(2 * 1024 * 1024)  # 16 MB
    samples = []
    end = time.time() + args.seconds
    while time.time() < end:
        c0 = sched_counters()
        row = {"t": time.time(), "step_ms": replay_median(cfg, problems)}
        row.update(probes(a, m, v, big))
        row.update(sched_shares(c0, sched_counters()))
        samples.append(row)
        print(json.dumps(row), flush=True)
    res = {"machine": bm.machine_speed(), "steps": args.steps, "seconds": args.seconds,
           "summary": summary(samples), "samples": columns(samples)}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(dump(res))
    print(json.dumps(res["summary"], indent=1))


if __name__ == "__main__":
    main()

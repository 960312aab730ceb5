"""Issue 8's targets in every committed run of ``bench_mpc.py``: the results file at each commit that changed it.

Each committed ``benchmarks/results/mpc.json`` is read from git (``git show REV:benchmarks/results/mpc.json``) and
checked against :data:`bench_mpc.TARGETS`, the same check as the README's table. The code a run measured is the
revision its commit message names ("on 15cafc6", "of fb01883", "at c6c72cd"), else the results commit's parent.

    python benchmarks/bench_history.py            # a Markdown table on stdout, newest run first
    python benchmarks/bench_history.py --docs     # and write it between the markers of docs/performance.md
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = "benchmarks/results/mpc.json"
MARKERS = ("<!-- bench:history:start -->", "<!-- bench:history:end -->")


def _bench_mpc():
    spec = importlib.util.spec_from_file_location("bench_mpc", Path(__file__).parent / "bench_mpc.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout


def committed_runs() -> list[dict]:
    """Per commit that changed the results file, newest first: ``commit``, ``date``, ``code`` (the revision
    measured) and ``results`` (the parsed file)."""
    runs = []
    for line in _git("log", "--format=%h%x1f%ad%x1f%s", "--date=short", "--", RESULTS).splitlines():
        commit, date, subject = line.split("\x1f", 2)
        try:
            res = json.loads(_git("show", f"{commit}:{RESULTS}"))
        except (subprocess.CalledProcessError, json.JSONDecodeError):
            continue  # the commit deleted the file, or it is not a results file
        m = re.search(r"\b(?:on|of|at)\s+([0-9a-f]{7,40})\b", subject)
        code = m.group(1)[:7] if m else _git("rev-parse", "--short=7", f"{commit}^").strip()
        runs.append({"commit": commit, "date": date, "code": code, "results": res})
    return runs


def _machine(res: dict) -> str:
    """The run's machine: its pure-Python loop of 10⁶ turns (ms; the runs before it was added did not record it)
    and the clock loop's stops over 20 µs a second, before / after the run."""
    ms = res.get("machine_speed") or {}
    loop = f"{ms['python_loop_1e6_ms']:.1f}" if "python_loop_1e6_ms" in ms else "–"
    gaps = [res[k]["per_s_over_20us"] for k in ("clock_gaps_before", "clock_gaps_after") if k in res]
    return loop + " | " + (" / ".join(f"{g:.0f}" for g in gaps) if gaps else "–")


def history_table(runs: list[dict]) -> str:
    bm = _bench_mpc()
    short = ["N=20 tight median", "N=20 tight p99", "N=20 loop median", "N=20 loop p99", "N=50 tight median",
             "ℓ1 µs", "build ms"]
    assert len(short) == len(bm.TARGETS)
    head = "| results commit | code measured | " + " | ".join(
        f"{s} ({b[1]})" for s, b in zip(short, bm.TARGETS, strict=True)) + " | targets met | loop ms | gaps/s |"
    lines = [head, "|" + "---|" * (len(short) + 5)]
    met_all = both = 0
    p99: list[float] = []
    for run in runs:
        checked = bm.targets(run["results"])
        p99 += [checked[i][2] for i in (1, 3) if checked[i][2] is not None]  # the N = 20 p99s
        both += bool(checked[1][3] and checked[3][3])
        cells, n_met, n = [], 0, 0
        for _what, _b, v, met in checked:
            if v is None:
                cells.append("–")
                continue
            n += 1
            n_met += bool(met)
            txt = f"{v:.3f}" if v < 1 else f"{v:.2f}"
            cells.append(txt if met else f"**{txt}**")
        met_all += n_met == n
        lines.append(f"| {run['commit']} | {run['code']} | " + " | ".join(cells) + f" | {n_met} of {n} | "
                     f"{_machine(run['results'])} |")
    lines.append("")
    lines.append(f"{len(runs)} committed runs; every target met in {met_all}; both N = 20 p99s within 0.2 ms in "
                 f"{both} (p99 from {min(p99):.3f} to {max(p99):.3f} ms). Bold: missed. *loop ms*: an empty Python "
                 "loop of 10⁶ turns on the run's machine (its speed; not recorded before it was added); *gaps/s*: "
                 "how often a loop that only reads the clock was stopped for more than 20 µs, before / after the run.")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--docs", action="store_true", help="write the table into docs/performance.md")
    args = ap.parse_args()
    table = history_table(committed_runs())
    print(table)
    if args.docs:
        path = ROOT / "docs" / "performance.md"
        text = path.read_text()
        i, j = text.index(MARKERS[0]) + len(MARKERS[0]), text.index(MARKERS[1])
        path.write_text(text[:i] + "\n" + table + "\n" + text[j:])
        print(f"updated {path}")


if __name__ == "__main__":
    main()

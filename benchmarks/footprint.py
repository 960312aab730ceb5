"""What a cold control step fetches from memory: its working set in cache lines, by library and by function.

A step that starts after other work pays for every line of code and data it touches that the other work
evicted (``bench_cold.py`` times it; ``code_size.py`` counts the compiled code). This tool measures the lines
themselves: the composed controller's step (``step_window``, N = 20, the benchmark's recorded closed loop) runs
under valgrind's callgrind with a simulated cache (L1i 64 KiB, L1d 48 KiB, L2 2 MiB: one core of this machine),
once right after the previous step (warm) and once right after a 64 MB read that empties the simulated caches
(cold). A cold step's L2 misses are then the distinct lines it touches: code (``ILmr``) and data read or written
(``DLmr + DLmw``), 64 bytes each, attributed to the library whose code made the access (the compiled kernel's
functions by the symbols of numba's cached objects). A warm step's L1i misses show how much of its code does not
fit the instruction cache.

Needs valgrind (with its headers, for the two markers that switch the simulation on and dump the counts) and a C
compiler; numba compiles the kernel once for valgrind's simulated CPU (its cache dir below; the first run ≈ 10
min, later ones ≈ 6).

    python benchmarks/footprint.py [--json benchmarks/results/footprint.json] [--top 15]
"""

from __future__ import annotations

import argparse
import bisect
import collections
import json
import os
import pickle
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

EVENTS = ("Ir", "Dr", "Dw", "I1mr", "D1mr", "D1mw", "ILmr", "DLmr", "DLmw")
CACHES = ("--I1=65536,8,64", "--D1=49152,12,64", "--LL=2097152,16,64")
MARKERS = r"""
#include <valgrind/callgrind.h>
void cg_on(void) { CALLGRIND_START_INSTRUMENTATION; }
void cg_off(void) { CALLGRIND_STOP_INSTRUMENTATION; }
void cg_zero(void) { CALLGRIND_ZERO_STATS; }
void cg_dump(const char *s) { CALLGRIND_DUMP_STATS_AT(s); }
"""
CACHE_DIR = Path(tempfile.gettempdir()) / "rampc-footprint-numba"
_SHORT = re.compile(r"(?:rampc7_kernel|numba\w*?)\d+([A-Za-z_][A-Za-z0-9_]*?)B\d")


# ---------------------------------------------------------------- child: runs under valgrind
def child(problems_path: str, markers: str, out_path: str) -> None:
    import ctypes

    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_mpc import W_BENCH, bench_config

    from rampc.experiments.scenario import make_controller

    lib = ctypes.CDLL(markers)
    with open(problems_path, "rb") as fh:
        rec = pickle.load(fh)
    P, u_rec = rec["problems"], rec["u"]
    ctrl = make_controller("rampc", bench_config(rec["N"]), W_BENCH)
    ctrl.reset(P[0][0])
    buf = np.ones(8 * 1024 * 1024)  # 64 MB
    for k in range(30):  # uninstrumented warm-up
        ctrl.step_window(*P[k])
    lib.cg_on()
    for k in range(30, 36):  # the simulated caches see the step's lines
        ctrl.step_window(*P[k])
    lib.cg_zero()
    co_w = ctrl.step_window(*P[36])
    lib.cg_dump(b"warm")
    for k in range(37, 40):
        ctrl.step_window(*P[k])
    float(buf.sum())  # evicts everything from the simulated caches
    lib.cg_zero()
    co_c = ctrl.step_window(*P[40])
    lib.cg_dump(b"cold")
    lib.cg_off()
    du = float(max(np.abs(co_w.u - u_rec[36]).max(), np.abs(co_c.u - u_rec[40]).max()))
    with open(out_path, "w") as fh:
        json.dump({"max_abs_du_vs_recorded": du, "jit": _jit_objects()}, fh)


def _jit_objects() -> list[dict]:
    """Per loaded kernel overload: its entry address and its cached object's function symbols (offsets)."""
    from numba.core.registry import CPUDispatcher

    from rampc import _kernel as K

    out = []
    for name, disp in vars(K).items():
        if not isinstance(disp, CPUDispatcher) or not disp.overloads:
            continue
        try:
            index = disp._cache._cache_file._load_index()
        except Exception:  # a tool: no symbols then
            index = {}
        for sig, cres in disp.overloads.items():
            entry = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
            syms: list[tuple[int, str]] = []
            try:
                key = disp._cache._index_key(sig, disp.targetctx.codegen())
                data = Path(disp._cache._cache_file._data_path(index[key])).read_bytes()
                i = data.find(b"\x7fELF")
                n = int.from_bytes(data[i - 4 : i], "little")
                with tempfile.NamedTemporaryFile(suffix=".o", delete=False) as fh:
                    fh.write(data[i : i + n])
                nm = subprocess.run(["nm", "-n", fh.name], capture_output=True, text=True, check=True).stdout
                os.unlink(fh.name)
                for line in nm.splitlines():
                    p = line.split(None, 2)
                    if len(p) == 3 and p[1] in "tTwW":
                        syms.append((int(p[0], 16), p[2]))
            except Exception:  # (no symbols: the functions unnamed)
                syms = []
            own = [o for o, s in syms if s == cres.fndesc.llvm_func_name]
            base = entry - (own[0] if own else 0)
            out.append({"dispatcher": name, "entry": entry, "base": base,
                        "symbols": [(o, _short(s)) for o, s in syms]})
    return out


def _short(symbol: str) -> str:
    m = _SHORT.search(symbol)
    s = m.group(1) if m else symbol[:40]
    if symbol.startswith("_ZN7cpython"):
        return "python wrapper of " + s
    return "cfunc " + s if symbol.startswith("cfunc.") else s


# ---------------------------------------------------------------- parent: runs the child, reads the counts
def parse(path: Path) -> dict[tuple[str, str], list[int]]:
    """Self cost per (object, function) of a callgrind dump (call lines' inclusive costs skipped)."""
    names: dict[str, dict[str, str]] = {"ob": {}, "fn": {}}
    ob = fn = ""
    cost: dict[tuple[str, str], list[int]] = collections.defaultdict(lambda: [0] * len(EVENTS))
    skip = False
    pat = re.compile(r"^(c?ob|c?fn|cfi|cfl|fi|fe|fl)=\((\d+)\)(?: (.*))?$")
    for line in path.read_text().splitlines():
        if not line or line[0] == "#":
            continue
        m = pat.match(line)
        if m:
            k, i, name = m.groups()
            kind = k.lstrip("c") if k in ("cob", "cfn") else k
            if kind in names and name is not None:
                names[kind][i] = name
            if k == "ob":
                ob = names["ob"].get(i, i)
            elif k == "fn":
                fn = names["fn"].get(i, i)
            continue
        if line.startswith("calls="):
            skip = True
            continue
        if line[0] in "0123456789+-*":
            if skip:
                skip = False
                continue
            vals = [int(v) for v in line.split()[1:]]
            c = cost[(ob, fn)]
            for j, v in enumerate(vals[: len(EVENTS)]):
                c[j] += v
    return cost


def attribute(cost: dict, jit: list[dict]) -> tuple[dict, dict]:
    """Costs by library and by function; code without a library's symbols (callgrind's ``???``) goes to the
    kernel's function whose symbol precedes it, else to "JIT (other)"."""
    regions = sorted((j["base"], j) for j in jit)
    by_lib: dict[str, list[int]] = collections.defaultdict(lambda: [0] * len(EVENTS))
    by_fn: dict[str, list[int]] = collections.defaultdict(lambda: [0] * len(EVENTS))
    for (ob, fn), c in cost.items():
        lib_name, fn_name = Path(ob).name or ob, fn
        m = re.match(r"0x([0-9a-f]+)$", fn)
        if ob == "???" or m:
            lib_name, fn_name = "compiled kernel (numba)", "JIT (other)"
            if m:
                a = int(m.group(1), 16)
                i = bisect.bisect_right([r[0] for r in regions], a) - 1
                if i >= 0:
                    j = regions[i][1]
                    offs = [o for o, _ in j["symbols"]]
                    k = bisect.bisect_right(offs, a - j["base"]) - 1
                    if k >= 0 and a - j["base"] < 1 << 20:
                        s = j["symbols"][k][1]
                        fn_name = s if s == j["dispatcher"] else f"{s} (in {j['dispatcher']})"
        else:
            lib_name = re.sub(r"\.cpython-\d+.*|-[0-9a-f]{8}\.so.*|\.so.*", "", lib_name)
        for d, key in ((by_lib, lib_name), (by_fn, f"{lib_name}: {fn_name}" if "kernel" not in lib_name
                                            else fn_name)):
            d[key] = [x + y for x, y in zip(d[key], c, strict=True)]
    return by_lib, by_fn


def lines(c: list[int]) -> dict[str, int]:
    e = dict(zip(EVENTS, c, strict=True))
    return {"instructions": e["Ir"], "code_lines": e["ILmr"], "data_lines": e["DLmr"] + e["DLmw"],
            "l1i_misses": e["I1mr"], "data_lines_written": e["DLmw"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(*args.child)
        return
    for tool in ("valgrind", "cc", "nm"):
        if shutil.which(tool) is None:
            sys.exit(f"footprint.py needs {tool!r} on PATH (valgrind with its headers, a C compiler, binutils)")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_mpc import record_closed_loop

    N = 20
    tmp = Path(tempfile.mkdtemp(prefix="rampc-footprint-"))
    (tmp / "markers.c").write_text(MARKERS)
    r = subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(tmp / "markers.so"), str(tmp / "markers.c")],
                       capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"could not build the callgrind markers (valgrind headers installed?):\n{r.stderr}")
    loop = record_closed_loop(N, 60, args.seed)
    with open(tmp / "problems.pkl", "wb") as fh:
        pickle.dump({"N": N, "problems": loop["problems"], "u": loop["u_loop"]}, fh)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(CACHE_DIR))
    cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--cache-sim=yes", *CACHES,
           f"--callgrind-out-file={tmp / 'cg.out'}", sys.executable, str(Path(__file__).resolve()), "--child",
           str(tmp / "problems.pkl"), str(tmp / "markers.so"), str(tmp / "child.json")]
    print("running the step under callgrind (minutes) ...", flush=True)
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode or not (tmp / "child.json").exists():
        sys.exit(f"callgrind run failed (rc {r.returncode}):\n{r.stderr[-3000:]}")
    info = json.loads((tmp / "child.json").read_text())
    result: dict = {"horizon": N, "seed": args.seed, "caches": list(CACHES),
                    "max_abs_du_vs_recorded": info["max_abs_du_vs_recorded"]}
    for part, label in (("1", "warm"), ("2", "cold")):
        by_lib, by_fn = attribute(parse(tmp / f"cg.out.{part}"), info["jit"])
        total = [sum(col) for col in zip(*by_lib.values(), strict=True)]
        result[label] = {
            "total": lines(total),
            "by_library": {k: lines(v) for k, v in sorted(by_lib.items(), key=lambda kv: -kv[1][6] - kv[1][7]
                                                            - kv[1][8])},
            "by_function": {k: lines(v) for k, v in sorted(by_fn.items(), key=lambda kv: -kv[1][6] - kv[1][7]
                                                           - kv[1][8])[: args.top]},
        }
    shutil.rmtree(tmp, ignore_errors=True)
    for label in ("warm", "cold"):
        t = result[label]["total"]
        print(f"\n{label} step: {t['instructions']} instructions, {t['l1i_misses']} L1i misses, lines from beyond "
              f"L2: code {t['code_lines']} ({t['code_lines'] * 64 / 1024:.0f} KiB), data {t['data_lines']} "
              f"({t['data_lines'] * 64 / 1024:.0f} KiB)")
        if label == "cold":
            for key in ("by_library", "by_function"):
                print(f"  {'':56s} {'instr':>7s} {'code':>6s} {'data':>6s}")
                for k, v in result[label][key].items():
                    print(f"  {k[:56]:56s} {v['instructions']:7d} {v['code_lines']:6d} {v['data_lines']:6d}")
    # (valgrind's simulated CPU runs code compiled for it, and BLAS's kernels for it: the last bits may differ)
    print(f"\nmax |u - u of the recorded closed loop| (natively): {result['max_abs_du_vs_recorded']:.3g}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()

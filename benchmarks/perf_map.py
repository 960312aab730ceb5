"""Sample where the replayed control step spends its time, the compiled kernel's functions by name.

``perf`` names code in shared libraries by their symbols, but numba compiles the kernel into memory, so its samples
show up as bare addresses. This script records the benchmark's closed loop (``bench_mpc.py``'s scenario) and
replays it once. It then writes ``/tmp/perf-PID.map``, the map file that ``perf report`` reads for code generated
at run time: for each function of the kernel's compiled libraries, its address, its extent (up to the next
function's address) and its name. Then it replays the loop for ``--seconds`` while ``perf`` is attached::

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/perf_map.py --horizon 50 --seconds 150 &
    # when it prints "ready PID":
    perf record -e cpu-clock -F 4000 -p PID -o perf.data -- sleep 25
    perf report -i perf.data --no-children --sort dso,sym --stdio

The kernel must be compiled in the process (an empty ``NUMBA_CACHE_DIR``, as above): a code library loaded from
numba's cache keeps no function names, and the map would be empty (the script says so). Compiling takes about a
minute.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from types import ModuleType


def compiled_functions(module: ModuleType) -> list[tuple[int, str]]:
    """``(address, name)`` of every function defined in the compiled code libraries of ``module``'s numba
    functions, sorted by address (none for a library loaded from numba's cache: it keeps no names)."""
    import numba

    found: dict[int, str] = {}
    for value in vars(module).values():
        if not isinstance(value, numba.core.dispatcher.Dispatcher):
            continue
        for cres in value.overloads.values():
            lib = cres.library
            for fn in lib._final_module.functions:
                if fn.is_declaration:
                    continue
                addr = lib.get_pointer_to_function(fn.name)
                if addr:
                    found[addr] = fn.name
    return sorted(found.items())


def write_map(module: ModuleType, path: str | Path | None = None, max_size: int = 1 << 20) -> int:
    """Write ``perf``'s map of ``module``'s compiled functions to ``path`` (default ``/tmp/perf-PID.map``): one line
    per function, ``address extent name`` in hex, the extent reaching the next function's address (at most
    ``max_size``). Returns the number of functions."""
    items = compiled_functions(module)
    path = Path(path) if path is not None else Path(f"/tmp/perf-{os.getpid()}.map")
    with path.open("w") as f:
        for i, (addr, name) in enumerate(items):
            end = items[i + 1][0] if i + 1 < len(items) else addr + 4096
            f.write(f"{addr:x} {min(end - addr, max_size):x} {name}\n")
    return len(items)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--seconds", type=float, default=150.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_mpc as bm

    from rampc import _kernel

    rec = bm.record_closed_loop(args.horizon, args.steps, args.seed)
    cfg, problems = rec["cfg"], rec["problems"]
    ctrl = bm.make_controller("rampc", cfg, bm.W_BENCH)

    def replay() -> None:
        ctrl.reset(problems[0][0])
        for x, window, hp in problems:
            ctrl.step_window(x, window, hp)

    replay()
    n = write_map(_kernel)
    if n == 0:
        print("no compiled function has a name: the kernel came from numba's cache; run with an empty "
              "NUMBA_CACHE_DIR (see the docstring)", file=sys.stderr)
    print(f"perf map: {n} functions in /tmp/perf-{os.getpid()}.map")
    print(f"ready {os.getpid()}", flush=True)
    t_end = time.time() + args.seconds
    while time.time() < t_end:
        replay()


if __name__ == "__main__":
    main()

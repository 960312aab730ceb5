"""The `rampc` command line. Exit codes: 0 success, 1 a validation found a violation, 2 bad input or
configuration (one line on stderr naming the parameter), 3 an internal error (one line; ``--debug`` shows the
traceback), 130 interrupted."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from rampc.errors import RampcError


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dumps(obj: Any) -> str:
    return json.dumps(obj, indent=2, default=_json_default)


def _fmt(v: float) -> str:
    return f"{v:.4g}"


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2): the parameter, its value and what is valid."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"rampc: error: {self.prog}: {message}\n")


def load_config(args: argparse.Namespace):
    from rampc.cli.checks import readable_file
    from rampc.experiments.config import load_scenario

    readable_file("--config", getattr(args, "config", None))
    return load_scenario(args.config)


def cmd_analyze(args: argparse.Namespace) -> int:
    from rampc.experiments.analysis import analyze

    res = analyze(load_config(args))
    if args.json:
        print(dumps(res))
        return 0
    print(f"ℓ1 design of the quadrotor axes (dt = {res['dt_s']} s)")
    for a, d in res["axes"].items():
        b = d["bounds"]
        t = b["ideal_deviation_terms"]
        print(f"\naxis {a}:  k_m = {[round(k, 4) for k in d['k_m']]}  k_g = {_fmt(d['k_g'])}")
        print(f"  ‖G‖ℓ1 = {_fmt(d['norm_G_l1'])} (upper − lower, tail and rounding: {d['norm_G_l1_truncation']:.1e})  "
              f"Lθ = {_fmt(d['L_theta'])}  Lξ = {_fmt(d['L_xi'])}")
        print(f"  λθ = {_fmt(d['lambda_theta'])}  λξ = {_fmt(d['lambda_xi'])}  condition (6): "
              f"{'holds' if d['condition_holds'] else 'VIOLATED'}; admissible bandwidths [rad/s]: "
              f"{d['admissible_bandwidth_range_rad_s']}")
        print(f"  bounds for ‖r‖∞ ≤ {_fmt(d['r_max'])} from x0 = {d['x0']} (adaptation gain {d['adaptation_gain']}; "
              "(12) is proved for gain 1, see bounds_paper_gain in --json):")
        print(f"    (12) ‖x̃‖∞    ≤ {_fmt(b['prediction_error'])}   (w = {b['constants']['w']}, "
              f"μ = {b['constants']['mu']}, ρmax = {_fmt(b['constants']['rho_max'])})")
        print(f"    (13) ‖xref−x‖∞ ≤ {_fmt(b['reference_deviation'])}")
        print(f"    (16) ‖xid−x‖∞  ≤ {_fmt(b['ideal_deviation'])}  = reference {_fmt(t['reference'])}"
              f" + prediction {_fmt(t['prediction'])} + parametric {_fmt(t['parametric'])}"
              f" + disturbance {_fmt(t['disturbance'])}  (dominant: {b['ideal_deviation_dominant_term']})")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    cfg = load_config(args)
    runs = args.runs or (24 if args.what == "l1" else 50)
    if not args.quiet:
        what = "the ℓ1 bounds on plant (1), 3 axes" if args.what == "l1" else "the tube MPC, then the nominal MPC"
        print(f"rampc: validate {args.what}: {runs} runs × {args.steps} steps ({what})", file=sys.stderr, flush=True)
    if args.what == "l1":
        from rampc.experiments.analysis import validate_l1

        res = validate_l1(cfg, runs, args.steps, args.seed)
        if args.json:
            print(dumps(res))
        else:
            print(f"Monte Carlo of the ℓ1 bounds on plant (1), seed {res['seed']} (ratio = observed/bound)")
            for a, s in res["axes"].items():
                print(f"axis {a}: {s['runs']} runs × {s['steps']} steps, violations {s['violations']}")
                print(f"  (12) {s['max_ratio_prediction_error_12']:.3g}"
                      f"  (13) {s['max_ratio_reference_deviation_13']:.3g}"
                      f"  (16) {s['max_ratio_ideal_deviation_16']:.3g}")
                print(f"  with observed ‖x̃‖, ‖x̂‖: (13) {s['max_ratio_reference_deviation_13_observed']:.3g}"
                      f"  (16) {s['max_ratio_ideal_deviation_16_observed']:.3g}")
        return 0 if all(s["violations"] == 0 for s in res["axes"].values()) else 1
    from rampc.experiments.tube_validation import validate_tube

    res = validate_tube(cfg, runs=runs, steps=args.steps, seed=args.seed)
    if args.json:
        print(dumps(res))
    else:
        g, z = res["gamma"], res["z_extent"]
        print(f"tube MPC Monte Carlo, seed {res['seed']}: W = ±{g['position_m']} m, ±{g['velocity_m_s']} m/s per "
              f"step and axis; Z extent ±{z['p_x']:.3f} m, ±{z['v_x']:.3f} m/s (s = {res['mrpi'].get('s')}, "
              f"certified {res['mrpi'].get('certified')}); half-plane p_x ≤ {res['halfplane_p_x_max_m']} m")
        cols = ("runs", "steps", "infeasible", "tube_misses", "state_violations", "input_violations", "fallbacks")
        print(f"{'MPC':8} " + " ".join(f"{c:>16}" for c in cols) + f" {'max p_x [m]':>12} {'solve ms':>9}")
        for name in ("tube", "nominal"):
            e = res[name]
            print(f"{name:8} " + " ".join(f"{e.get(c, '–')!s:>16}" for c in cols)
                  + f" {e['max_p_x_m']:12.4f} {e['solve_ms_median']:9.3f}")
        print("state violations by disturbance mode: " + "; ".join(
            f"{n}: {res[n]['state_violations_by_mode']}" for n in ("tube", "nominal")))
    t = res["tube"]
    ok = t["infeasible"] == 0 and t["tube_misses"] == 0 and t["state_violations"] == 0 and t["input_violations"] == 0
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    from rampc.cli.checks import count, seed

    p = ArgumentParser(prog="rampc", description="Robust adaptive MPC (ℓ1 adaptive control + tube MPC)")
    p.add_argument("--version", action="store_true", help="print the version and exit")
    p.add_argument("--debug", action="store_true", help="show the Python traceback of an internal error")
    p.add_argument("--allow-large", action="store_true",
                   help="lift the limits on sizes that allocate memory (horizon, substeps, counts, grid size)")
    sub = p.add_subparsers(dest="command", parser_class=ArgumentParser)

    a = sub.add_parser("analyze", help="ℓ1 design per axis: k_m, k_g, ‖G‖ℓ1, λθ, λξ, (6) and bounds (12)(13)(16)")
    a.add_argument("--config", help="TOML file overriding the built-in scenario (keys: rampc/experiments/config.py)")
    a.add_argument("--json", action="store_true", help="emit one JSON object")
    a.set_defaults(func=cmd_analyze)

    v = sub.add_parser("validate", help="Monte-Carlo checks: 'l1' bounds on plant (1), or 'tube' invariance")
    v.add_argument("what", choices=["l1", "tube"], help="which guarantee to check")
    v.add_argument("--runs", type=count("--runs"), default=None,
                   help="Monte-Carlo runs, ≥ 1 (default: 24 for l1, 50 for tube)")
    v.add_argument("--steps", type=count("--steps"), default=400, help="steps per run, ≥ 1 (default: 400)")
    v.add_argument("--seed", type=seed, default=0, help="random seed, ≥ 0 (default: 0)")
    v.add_argument("--config", help="TOML file overriding the built-in scenario")
    v.add_argument("--json", action="store_true", help="emit one JSON object")
    v.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    v.set_defaults(func=cmd_validate)

    from rampc.cli import experiments as exp_cli

    exp_cli.register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    import os

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # accepted anywhere on the line
    if "--allow-large" in argv:
        os.environ["RAMPC_ALLOW_LARGE"] = "1"  # read by the count types and the config limits
    argv = [a for a in argv if a not in ("--debug", "--allow-large")]
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: --help (0) or a one-line usage error (2)
        return int(e.code or 0)
    if args.version:
        from rampc import __version__

        print(__version__)
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        from rampc._blas import check_environment

        check_environment()  # a bad RAMPC_BLAS_THREADS is refused here, before any work or file
        return int(args.func(args))
    except RampcError as exc:
        print(f"rampc: error: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rampc: interrupted", file=sys.stderr)
        return 130
    except (OSError, MemoryError) as exc:
        if debug:
            raise
        print(f"rampc: error: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if debug:
            raise
        print(f"rampc: internal error: {type(exc).__name__}: {_one_line(exc)} (run with --debug for the traceback)",
              file=sys.stderr)
        return 3


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())

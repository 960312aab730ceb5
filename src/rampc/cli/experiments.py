"""Experiment subcommands (registered by :mod:`rampc.cli.main`): reproduce, track, obstacle, characterize,
authority."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from rampc.closed_loop.controllers import CONTROLLERS


def _cfg(args: argparse.Namespace) -> Any:
    from rampc.cli.main import load_config

    cfg = load_config(args)
    if getattr(args, "seed", None) is not None:
        cfg = cfg.replace(seed=args.seed)
    if getattr(args, "plant", None) is not None:
        cfg = cfg.replace(plant_model=args.plant)
    if cfg.plant_model == "rotorpy":
        from rampc.errors import ConfigurationError
        from rampc.plants.rotorpy import rotorpy_available

        if not rotorpy_available():
            raise ConfigurationError("--plant rotorpy needs the rotorpy package; install it with "
                                     "pip install 'rampc[rotorpy]'")
    return cfg


def _say(args: argparse.Namespace, text: str) -> None:
    """A progress line on stderr (also when it is not a terminal); ``--quiet`` turns it off."""
    if not getattr(args, "quiet", False):
        print(f"rampc: {text}", file=sys.stderr, flush=True)


def _dump(obj: Any) -> str:
    from rampc.cli.main import dumps

    return dumps(obj)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from rampc.cli.checks import results_dir
    from rampc.experiments.reproduce import reproduce
    from rampc.reports.markdown import write_all

    results_dir(args.out, args.force)
    cfg0 = _cfg(args)
    out = Path(args.out)
    if args.force and out.exists():
        _clear_results(out)
    bar = not args.quiet and ((not args.no_progress and sys.stderr.isatty()) or args.progress)
    s, ch, cfg = reproduce(cfg0, out, quick=args.quick, workers=args.workers, progress=bar,
                           log=(lambda t: None) if args.quiet else (lambda t: _say(args, t)), variant=args.variant)
    _say(args, "figures and report")
    write_all(cfg, out, s, ch, quick=args.quick)
    _say(args, f"done in {s['wall_time_s']['total']:.1f} s: {out / 'summary.json'}")
    c = s["claims"]
    print(f"tracking: RAMPC better than AMPC on {c['rampc_better_count']} of {c['trajectories']} trajectories "
          f"(paper: 5 of 6) -> {'reproduced' if c['tracking_claim_reproduced'] else 'NOT reproduced'}")
    ob = s["obstacle"]
    print(f"obstacle: collisions RAMPC {ob['rampc']['collisions']}/{ob['rampc']['seeds']}, "
          f"AMPC {ob['ampc']['collisions']}/{ob['ampc']['seeds']} "
          f"-> {'reproduced' if c['obstacle_claim_reproduced'] else 'NOT reproduced'}")
    print(f"report: {Path(args.out) / 'report.md'}")
    return 0


def _clear_results(out: Path) -> None:
    """Remove the files of an earlier `rampc reproduce` run from ``out`` (only those it writes)."""
    import shutil

    if (out / "runs").is_dir():
        shutil.rmtree(out / "runs")
    for pat in ("*.png", "summary.json", "report.md", "config.toml", "characterization.json", "*.csv"):
        for f in out.glob(pat):
            f.unlink()


def _characterized_W(cfg: Any, args: argparse.Namespace | None = None) -> Any:
    from rampc.experiments.characterize import characterize

    if args is not None:
        _say(args, "characterising Γ (step responses and residual excitation)")
    return characterize(cfg).W()


def _check_out(args: argparse.Namespace) -> None:
    from rampc.cli.checks import writable_dir

    writable_dir("--out", getattr(args, "out", None))


def _print_metrics(rows: list[dict[str, Any]]) -> None:
    print(f"{'task':16} {'controller':10} {'e [m]':>8} {'rmse':>8} {'max':>8} {'viol':>5} {'solve ms':>9} {'fb':>4}"
          f" {'clearance':>9}")
    for r in rows:
        m = r["metrics"]
        sm = m["solve_ms_median"]
        clr = m.get("min_clearance_m")
        print(f"{r['task']:16} {r['controller']:10} {m['mean_position_error_m']:8.4f} {m['rmse_m']:8.4f} "
              f"{m['max_error_m']:8.4f} {m['constraint_violations']:5d} {sm if sm is None else round(sm, 3)!s:>9} "
              f"{m['fallbacks']:4d} {'' if clr is None else f'{clr:9.3f}'}")


def cmd_track(args: argparse.Namespace) -> int:
    from rampc.experiments.runner import run_tracking
    from rampc.trajectories import TRAJECTORY_NAMES

    _check_out(args)
    cfg = _cfg(args)
    trajs = list(cfg.tracking.trajectories) if args.trajectory == "all" else [args.trajectory]
    for t in trajs:
        if t not in TRAJECTORY_NAMES:
            print(f"rampc: error: --trajectory {t!r} is unknown; valid: all, {', '.join(TRAJECTORY_NAMES)}",
                  file=sys.stderr)
            return 2
    ctrls = list(CONTROLLERS) if args.controller == "all" else [args.controller]
    W = _characterized_W(cfg, args)
    rows = []
    n, i = len(trajs) * len(ctrls), 0
    for t in trajs:
        for c in ctrls:
            i += 1
            _say(args, f"simulation {i}/{n}: {t}, {c}, {args.condition}")
            res = run_tracking(cfg, W, t, c, args.condition)
            if args.out:
                stem = Path(args.out) / f"track_{t}_{c}_{args.condition}"
                res.save(stem)
                res.save_csv(stem.with_suffix(".csv"))
            rows.append({"task": t, "controller": c, "condition": args.condition, "metrics": res.metrics()})
    if args.json:
        print(_dump({"tracking": rows}))
    else:
        _print_metrics(rows)
    return 0


def cmd_obstacle(args: argparse.Namespace) -> int:
    import numpy as np

    from rampc.experiments.runner import run_obstacle

    _check_out(args)
    cfg = _cfg(args)
    seeds = args.seeds if args.seeds is not None else cfg.obstacle.seeds
    ctrls = list(CONTROLLERS) if args.controller == "all" else [args.controller]
    W = _characterized_W(cfg, args)
    rows, agg = [], {}
    for c in ctrls:
        clr = []
        _say(args, f"obstacle task: {c}, {seeds} seeds")
        for s in range(seeds):
            res = run_obstacle(cfg, W, c, s)
            if args.out:
                res.save(Path(args.out) / f"obstacle_s{s:02d}_{c}")
            m = res.metrics()
            clr.append(m["min_clearance_m"])
            rows.append({"task": "obstacle", "controller": c, "seed": s, "metrics": m})
        agg[c] = {"seeds": seeds, "collision_rate": float(np.mean(np.array(clr) < 0)),
                  "min_clearance_m": float(np.min(clr))}
    if args.json:
        print(_dump({"obstacle": agg, "runs": rows}))
    else:
        _print_metrics(rows)
        for c, a in agg.items():
            print(f"{c}: collision rate {a['collision_rate']:.2f} over {seeds} seeds, min clearance "
                  f"{a['min_clearance_m']:.3f} m")
    return 0


def cmd_authority(args: argparse.Namespace) -> int:
    from rampc.experiments.authority import authority_markdown, run_authority
    from rampc.trajectories import TRAJECTORY_NAMES

    _check_out(args)
    cfg = _cfg(args)
    seeds = args.seeds if args.seeds is not None else (3 if args.quick else cfg.obstacle.seeds)
    trajs = list(TRAJECTORY_NAMES[:2] if args.quick else TRAJECTORY_NAMES)
    res = run_authority(seeds, trajs, args.mass_scale, cfg, workers=args.workers or 1,
                        progress=None if args.quiet else (lambda s: _say(args, s)))
    md = authority_markdown(res)
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "authority.json").write_text(json.dumps(res, indent=2))
        (Path(args.out) / "authority.md").write_text(md)
    print(_dump(res) if args.json else md, end="" if not args.json else "\n")
    return 0 if res["summary"]["envelope"]["passes"] else 1


def cmd_characterize(args: argparse.Namespace) -> int:
    from rampc.experiments.characterize import characterize

    _check_out(args)
    cfg = _cfg(args)
    _say(args, "characterising Γ (step responses and residual excitation)")
    ch = characterize(cfg)
    d = ch.to_dict()
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "characterization.json").write_text(json.dumps(d, indent=2))
    if args.json:
        print(_dump(d))
        return 0
    print(f"Γ characterisation (used for the tube: {d['method']}, margin {d['residual']['x']['margin']})")
    print(f"{'axis':5} {'Γ pos [m]':>10} {'Γ vel [m/s]':>12} {'step dev pos':>13} {'step dev vel':>13} "
          f"{'(16) bound':>11}")
    for a in ("x", "y", "z"):
        g = d["gamma"][a]
        sd = d["step_deviation"][a]["observed_max"]
        print(f"{a:5} {g[0]:10.4f} {g[1]:12.4f} {sd[0]:13.4f} {sd[1]:13.4f} {d['theory_ideal_deviation_16'][a]:11.3g}")
    cov = d.get("coverage") or {}
    for a in ("x", "y", "z"):
        if a in cov:
            print(f"coverage {a}: {cov[a]['samples']} samples; {cov[a]['statement']}")
    if d.get("conditions"):
        c = d["conditions"]
        mass = (f"mass {c['mass_kg']} kg (nominal {c['nominal_mass_kg']} kg)" if "mass_kg" in c else
                f"vehicle {c.get('vehicle')}, mass × {c.get('mass_scale')}")
        print(f"conditions on the {c.get('plant', 'quadrotor')} plant: wind {c['wind_speed_m_s']} m/s, turbulence "
              f"{c['turbulence_std_m_s']} m/s, {mass}. {c['note']}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from rampc.campaigns.engine import run_sweep
    from rampc.campaigns.spec import load_sweep_spec
    from rampc.cli.checks import readable_file, scheduler_address, sqlite_file, writable_dir

    readable_file("spec", args.spec)
    scheduler_address(args.scheduler)
    writable_dir("--series-dir", args.series_dir)
    spec = load_sweep_spec(args.spec)
    spec.validate_on_client()  # before spec.runs() below expands the values and the progress line is printed
    db = args.db or f"{spec.name}.db"
    sqlite_file("--db", db, must_exist=False)
    _say(args, f"sweep '{spec.name}': {len(spec.runs())} runs -> {db}")
    res = run_sweep(spec, db, scheduler=args.scheduler, workers=args.workers, retry_failed=args.retry_failed,
                    series_dir=args.series_dir, dashboard=args.dashboard, validate=False,  # validated above
                    log=(lambda t: None) if args.quiet else (lambda t: print(t, file=sys.stderr, flush=True)))
    print(f"sweep '{spec.name}': {res.total} runs, {res.skipped} skipped (already stored), {res.executed} executed, "
          f"{res.failed} failed, {res.wall_time_s:.1f} s -> {db}")
    return 130 if res.interrupted else 0


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from rampc.campaigns.report import sweep_report
    from rampc.cli.checks import sqlite_file, writable_dir

    sqlite_file("db", args.db, must_exist=True)
    writable_dir("--out", args.out)
    agg = sweep_report(args.db, args.out)
    print(f"{agg['runs']} runs ({agg['ok']} ok, {len(agg['failed'])} failed) -> {Path(args.out) / 'sweep_report.md'}")
    return 0


PLANT_CHOICES = ["quadrotor", "rotorpy"]
plant_help = ("the plant flown: the project's quadrotor (default) or rotorpy's multirotor (needs rampc[rotorpy]; "
              "its [rotorpy] config section: vehicle, mass_scale, wind)")


cfg_help = "TOML file overriding the built-in scenario (every key: rampc/experiments/config.py)"
seed_help = "random seed, an integer ≥ 0 (default: the configuration's, 0)"
quiet_help = "no progress lines on stderr"


def _run_options(p: argparse.ArgumentParser, json: bool = True) -> None:
    """The options every experiment command shares: seed, config, output format, quiet, plant."""
    from rampc.cli.checks import seed

    p.add_argument("--seed", type=seed, default=None, help=seed_help)
    p.add_argument("--config", help=cfg_help)
    if json:
        p.add_argument("--json", action="store_true", help="emit one JSON object")
    p.add_argument("--quiet", action="store_true", help=quiet_help)
    p.add_argument("--plant", choices=PLANT_CHOICES, default=None, help=plant_help)


def register(sub: argparse._SubParsersAction) -> None:
    from rampc.cli.checks import MAX_WORKERS, count, real_in
    from rampc.trajectories import TRAJECTORY_NAMES

    r = sub.add_parser("reproduce", help="the paper's experiments end to end: summary.json, figures, report.md")
    r.add_argument("--out", default="results", help="results folder: new, empty, or an earlier run's with --force "
                   "(default: results)")
    r.add_argument("--force", action="store_true", help="replace the results of an earlier run in --out")
    r.add_argument("--quick", action="store_true", help="short runs and few seeds (smoke test)")
    r.add_argument("--workers", type=count("--workers", MAX_WORKERS), default=None,
                   help="processes, ≥ 1 (default: min(2, CPUs))")
    r.add_argument("--no-progress", action="store_true", help="no progress bar (phase lines stay)")
    r.add_argument("--progress", action="store_true", help="force the progress bar even without a terminal")
    r.add_argument("--variant", choices=["ours", "paper"], default="ours",
                   help="ours (default: the departures listed in the report) or paper (adaptation gain 1, Γ from step "
                        "responses, C(z) from zero, no terminal set); the other one's headline numbers are "
                        "reported beside")
    _run_options(r, json=False)
    r.set_defaults(func=cmd_reproduce)

    t = sub.add_parser("track", help="tracking runs (Γ is characterised first)")
    t.add_argument("--trajectory", default="all", help=f"all (default) or one of: {', '.join(TRAJECTORY_NAMES)}")
    t.add_argument("--controller", default="all", choices=["all", *CONTROLLERS], help="default: all")
    t.add_argument("--condition", default="nominal", choices=["nominal", "disturbed"],
                   help="nominal plant, or +30 %% mass and wind (default: nominal)")
    t.add_argument("--out", help="folder for the runs' .npz/.json/.csv (created; not an existing file)")
    _run_options(t)
    t.set_defaults(func=cmd_track)

    o = sub.add_parser("obstacle", help="the obstacle task over seeds")
    o.add_argument("--seeds", type=count("--seeds", 100_000), default=None,
                   help="number of seeds, ≥ 1 (default: obstacle.seeds = 20)")
    o.add_argument("--controller", default="all", choices=["all", *CONTROLLERS], help="default: all")
    o.add_argument("--out", help="folder for the runs (created; not an existing file)")
    _run_options(o)
    o.set_defaults(func=cmd_obstacle)

    c = sub.add_parser("characterize", help="Γ from step responses and residuals, per axis, vs. the bound (16)")
    c.add_argument("--out", help="folder for characterization.json (created; not an existing file)")
    _run_options(c)
    c.set_defaults(func=cmd_characterize)

    au = sub.add_parser("authority", help="the small quadrotor near its thrust limit: RAMPC with and without the "
                        "command envelope (obstacle seeds, six trajectories); exit 1 if the envelope fails the bar")
    au.add_argument("--seeds", type=count("--seeds", 100_000), default=None,
                    help="obstacle seeds, ≥ 1 (default: obstacle.seeds = 20; 3 with --quick)")
    au.add_argument("--mass-scale", type=real_in("--mass-scale", 1.0, 3.0), default=1.3,
                    help="true mass over the nominal, in [1, 3] (default 1.3)")
    au.add_argument("--quick", action="store_true", help="3 seeds and two trajectories")
    au.add_argument("--workers", type=count("--workers", MAX_WORKERS), default=None, help="processes, ≥ 1 "
                    "(default 1)")
    au.add_argument("--out", help="folder for authority.json and authority.md (created; not an existing file)")
    _run_options(au)
    au.set_defaults(func=cmd_authority)

    w = sub.add_parser("sweep", help="a Monte-Carlo sweep on Dask (local cluster or --scheduler), results in SQLite")
    w.add_argument("spec", nargs="?", default=None, help="sweep spec TOML (default: the shipped robustness sweep)")
    w.add_argument("--db", default=None, help="SQLite file, new or written by rampc sweep (default: <name>.db)")
    w.add_argument("--scheduler", default=None, help="address of a running Dask scheduler, e.g. tcp://host:8786")
    w.add_argument("--workers", type=count("--workers", MAX_WORKERS), default=None,
                   help="local cluster size, ≥ 1 (default: CPUs)")
    w.add_argument("--retry-failed", action="store_true", help="rerun runs recorded as failed")
    w.add_argument("--series-dir", default=None, help="also save each run's time series there (must be writable)")
    w.add_argument("--dashboard", action="store_true", help="start the Dask dashboard (off by default)")
    w.add_argument("--quiet", action="store_true", help=quiet_help)
    w.set_defaults(func=cmd_sweep)

    sr = sub.add_parser("sweep-report", help="tables and figures over a sweep database")
    sr.add_argument("db", help="an SQLite file written by rampc sweep")
    sr.add_argument("--out", default="sweep_report", help="report folder (default: sweep_report)")
    sr.set_defaults(func=cmd_sweep_report)

"""What runs on a Dask worker: Γ for a design, and one run. Never raises: a failure is a record."""

from __future__ import annotations

import socket
import time
import traceback
from typing import Any

from rampc import __version__


def characterize_design(design: dict[str, Any]) -> dict[str, Any]:
    from rampc.config import from_dict
    from rampc.experiments.characterize import characterize
    from rampc.experiments.config import ScenarioConfig

    cfg = from_dict(ScenarioConfig, design)
    ch = characterize(cfg)
    gamma = [float(v) for a in ("x", "y", "z") for v in ch.gamma(a)]
    return {"gamma": gamma, "characterization": ch.to_dict()}


def run_one(run: dict[str, Any], gamma: dict[str, Any] | list[float] | None) -> dict[str, Any]:
    started = time.time()
    rec: dict[str, Any] = {
        "id": run["id"], "sweep": run["sweep"], "task": run["task"], "controller": run["controller"],
        "seed": run["seed"], "params": run["params"], "design_id": run["design_id"], "config": run["config"],
        "started_at": started, "worker": socket.gethostname(), "version": __version__,
    }
    try:
        from rampc.config import from_dict
        from rampc.experiments.config import ScenarioConfig
        from rampc.experiments.runner import run_obstacle, run_tracking
        from rampc.sets.zonotope import Zonotope

        if run.get("fail"):  # fault injection for tests
            raise RuntimeError(str(run["fail"]))
        marker = run.get("kill_once_marker")
        if marker:  # fault injection for tests: this worker process dies (once) in the middle of the run
            import os
            import signal
            from pathlib import Path

            if not Path(marker).exists():
                Path(marker).write_text(str(os.getpid()))
                os.kill(os.getpid(), signal.SIGKILL)
        cfg = from_dict(ScenarioConfig, run["config"])
        g = gamma["gamma"] if isinstance(gamma, dict) else gamma
        W = Zonotope.box(g) if g is not None else None
        if run["task"] == "obstacle":
            res = run_obstacle(cfg, W, run["controller"], int(run["seed"]))
        else:
            # the run's seed: the plant's noise/turbulence and the start offset (seed 0: the single run of
            # `rampc track`); earlier releases ignored it for tracking tasks, so every seed was the same run
            res = run_tracking(cfg, W, run["task"], run["controller"], seed=int(run["seed"]))
        series_dir = run.get("series_dir")
        if series_dir:
            from pathlib import Path

            res.save(Path(series_dir) / run["id"])
        rec.update(status="ok", metrics=res.metrics(), error=None)
    except Exception as exc:  # recorded, never raised: a failing run must not stop the sweep
        rec.update(status="failed", metrics=None,
                   error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=8)}")
    rec["finished_at"] = time.time()
    rec["duration_s"] = rec["finished_at"] - started
    return rec

"""`rampc sweep-report`: tables and figures over a sweep database."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from rampc.campaigns.store import ResultStore
from rampc.closed_loop.controllers import CONTROLLERS


def _key(params: dict[str, Any], names: list[str]) -> tuple[Any, ...]:
    return tuple(params.get(n) for n in names)


def aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per task, controller and parameter point: spread across seeds (median, quartiles) and failures."""
    ok = [r for r in rows if r["status"] == "ok"]
    names = sorted({k for r in rows for k in (r["params"] or {})})
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = defaultdict(list)
    for r in ok:
        groups[(r["task"], r["controller"], *_key(r["params"], names))].append(r)
    table = []
    for key, rs in sorted(groups.items(), key=lambda kv: tuple(str(x) for x in kv[0])):
        e = np.array([r["metrics"]["mean_position_error_m"] for r in rs])
        row: dict[str, Any] = {"task": key[0], "controller": key[1], **dict(zip(names, key[2:], strict=True)),
                               "runs": len(rs), "e_median_m": float(np.median(e)),
                               "e_q25_m": float(np.quantile(e, 0.25)), "e_q75_m": float(np.quantile(e, 0.75)),
                               "fallbacks": int(sum(r["metrics"]["fallbacks"] for r in rs))}
        if key[0] == "obstacle":
            row["collision_rate"] = float(np.mean([r["metrics"]["collision"] for r in rs]))
            row["min_clearance_m"] = float(np.min([r["metrics"]["min_clearance_m"] for r in rs]))
        table.append(row)
    failed = [{"id": r["id"], "task": r["task"], "controller": r["controller"], "seed": r["seed"],
               "params": r["params"], "error": (r["error"] or "").splitlines()[0] if r["error"] else ""}
              for r in rows if r["status"] == "failed"]
    return {"parameters": names, "table": table, "failed": failed, "runs": len(rows), "ok": len(ok)}


def _figures(agg: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rampc.plotting.figures import COLORS, LABELS

    names = agg["parameters"]
    if not names:
        return []
    xname = "wind_speed_m_s" if "wind_speed_m_s" in names else names[0]
    others = [n for n in names if n != xname]
    pname = others[0] if others else None
    files = []
    tasks = sorted({r["task"] for r in agg["table"]})
    for task in tasks:
        rows = [r for r in agg["table"] if r["task"] == task]
        panels = sorted({r.get(pname) for r in rows}, key=lambda v: (v is None, v)) if pname else [None]
        fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8), squeeze=False, sharey=True)
        metric = "collision_rate" if task == "obstacle" else "e_median_m"
        for ax, pv in zip(axes[0], panels, strict=True):
            for c in CONTROLLERS:
                rs = sorted((r for r in rows if r["controller"] == c and (pname is None or r.get(pname) == pv)),
                            key=lambda r: r[xname])
                if not rs:
                    continue
                x = [r[xname] for r in rs]
                y = [r[metric] for r in rs]
                ax.plot(x, y, "o-", color=COLORS[c], label=LABELS[c], ms=3)
                if metric == "e_median_m":
                    ax.fill_between(x, [r["e_q25_m"] for r in rs], [r["e_q75_m"] for r in rs], color=COLORS[c],
                                    alpha=0.15)
            ax.set_xlabel(xname)
            ax.set_title(f"{task}" + (f", {pname} = {pv}" if pname else ""), fontsize=9)
            ax.grid(alpha=0.3)
            if metric == "e_median_m":
                ax.set_yscale("log")
        axes[0][0].set_ylabel("collision rate" if task == "obstacle" else "e [m] (median, IQR over seeds)")
        axes[0][-1].legend(fontsize=7)
        fig.tight_layout()
        path = out / f"sweep_{task}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path.name)
    return files


def sweep_report(db: str | Path, out: str | Path) -> dict[str, Any]:
    """Tables and figures over a sweep database: ``sweep_report.md``, ``sweep_summary.json`` and PNG figures in ``out``.

    Parameters
    ----------
    db : str or Path
        A database written by :func:`run_sweep`.
    out : str or Path
        The report folder (created).

    Returns
    -------
    dict
        The aggregate: runs, ok, failed, the swept parameters and one row per (task, controller, point) with the
        median and quartiles of e, the collision rate, the minimum clearance and the fallbacks.
    """
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    with ResultStore(db) as store:
        rows = store.rows()
    agg = aggregate(rows)
    figs = _figures(agg, outp) if agg["table"] else []
    (outp / "sweep_summary.json").write_text(json.dumps(agg, indent=2, default=float))
    names = agg["parameters"]
    L = [f"# Sweep report: {db}\n", f"{agg['runs']} runs, {agg['ok']} ok, {len(agg['failed'])} failed.\n"]
    for f in figs:
        L.append(f"![{f}]({f})\n")
    cols = ["task", "controller", *names, "runs", "e_median_m", "e_q25_m", "e_q75_m", "collision_rate",
            "min_clearance_m", "fallbacks"]
    L.append("| " + " | ".join(cols) + " |")
    L.append("|" + "---|" * len(cols))
    for r in agg["table"]:
        cells = []
        for c in cols:
            v = r.get(c, "")
            cells.append(f"{v:.4g}" if isinstance(v, float) else str(v))
        L.append("| " + " | ".join(cells) + " |")
    if agg["failed"]:
        L.append("\n## Failed runs\n")
        L.append("| id | task | controller | seed | params | error |\n|---|---|---|---|---|---|")
        for f in agg["failed"]:
            L.append(f"| {f['id']} | {f['task']} | {f['controller']} | {f['seed']} | {json.dumps(f['params'])} | "
                     f"{f['error']} |")
    (outp / "sweep_report.md").write_text("\n".join(L) + "\n")
    return agg

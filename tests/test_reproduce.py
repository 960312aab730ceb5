from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rampc.errors import ConfigurationError
from rampc.experiments.config import ScenarioConfig
from rampc.experiments.reproduce import reproduce
from rampc.experiments.schema import validate_summary

TIMING_KEYS = {"solve_ms_median", "solve_ms_p99", "wall_time_s", "figures"}


def _strip_timing(obj):
    if isinstance(obj, dict):
        return {k: _strip_timing(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_strip_timing(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("quick")
    p = subprocess.run([sys.executable, "-m", "rampc.cli.main", "reproduce", "--quick", "--out", str(out),
                        "--no-progress"], capture_output=True, text=True, check=False)
    assert p.returncode == 0, p.stderr
    assert "report:" in p.stdout
    (out / "_stderr.log").write_text(p.stderr)
    return out


def test_reproduce_without_terminal_writes_phase_lines(quick_run: Path) -> None:
    """`rampc reproduce 2>log`: one line per phase and a count, with no terminal."""
    log = (quick_run / "_stderr.log").read_text()
    (quick_run / "_stderr.log").unlink()
    for phase in ("characterising Γ", "simulations:", "simulations ", "figures and report", "done in"):
        assert phase in log, f"no {phase!r} line in {log!r}"
    assert "\r" not in log  # no progress bar redraws in a log file


def test_reproduce_refuses_an_earlier_run_folder_without_force(quick_run: Path, capsys) -> None:
    from rampc.cli.main import main

    assert main(["reproduce", "--quick", "--out", str(quick_run)]) == 2
    assert "--force" in capsys.readouterr().err


def test_quick_reproduce_writes_valid_summary_and_artifacts(quick_run: Path) -> None:
    s = json.loads((quick_run / "summary.json").read_text())
    validate_summary(s)
    assert len(s["tracking"]) == 6
    assert s["obstacle"]["rampc"]["seeds"] == 3
    for f in ("report.md", "config.toml", "trajectories_3d.png", "tracking_error.png", "obstacle_top.png",
              "estimates.png", "model_error.png", "characterization.json"):
        assert (quick_run / f).exists(), f
    assert (quick_run / "runs" / "track_circle_rampc.csv").exists()
    report = (quick_run / "report.md").read_text()
    assert "claims, checked" in report and "![obstacle](obstacle_top.png)" in report
    # per run: the longest run of fallback steps (and, for plants that report it, motor saturation)
    assert all("longest_fallback_run" in m for row in s["tracking"].values() for m in row.values())
    assert all("longest_fallback_run" in m for m in s["obstacle"].values())
    assert "longest fallback run" in report and "motors saturated" in report
    # the tube's enlargement κ and how it was chosen (tube_margin = "auto" by default)
    assert s["mrpi"]["tube_margin"] >= 1e-6 and s["mrpi"]["tube_margin_basis"].startswith("κ = ")
    assert "used enlarged by 1 + κ, " + s["mrpi"]["tube_margin_basis"] in report


def test_same_seed_same_numbers(quick_run: Path, tmp_path: Path) -> None:
    again, _, _ = reproduce(ScenarioConfig(), tmp_path, quick=True, workers=1, progress=False,
                            log=lambda s: None)
    first = json.loads((quick_run / "summary.json").read_text())
    assert _strip_timing(json.loads(json.dumps(again))) == _strip_timing(first)


def test_summary_validator_rejects_missing_keys() -> None:
    with pytest.raises(ConfigurationError, match=r"\$: missing key 'gamma'"):
        validate_summary({"version": "x", "seed": 0})


def _text_boxes(fig) -> list[tuple[str, object]]:
    """Titles, axis labels and legends of every 2-D axes, 3-D titles, the suptitle and the figure legends."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = []
    for i, ax in enumerate(fig.axes):
        items = [("title", ax.title)]
        if ax.name != "3d":
            items += [("xlabel", ax.xaxis.label), ("ylabel", ax.yaxis.label)]
        if ax.get_legend() is not None:
            items.append(("legend", ax.get_legend()))
        for kind, art in items:
            if kind == "legend" or art.get_text():
                boxes.append((f"axes {i} {kind}", art.get_window_extent(r)))
    if fig._suptitle is not None:
        boxes.append(("suptitle", fig._suptitle.get_window_extent(r)))
    for j, lg in enumerate(fig.legends):
        boxes.append((f"figure legend {j}", lg.get_window_extent(r)))
    return boxes


def test_figures_do_not_mislead(quick_run: Path) -> None:
    """Every report figure rendered headless: no two text boxes overlap, the Fig. 3 analogue has a linear axis
    with error bars, every estimates panel has one y label with a unit."""
    import matplotlib.pyplot as plt

    from rampc.experiments.config import load_scenario
    from rampc.plotting.figures import CAPTIONS, report_figures

    cfg = load_scenario(quick_run / "config.toml")
    s = json.loads((quick_run / "summary.json").read_text())
    figs = {name: build() for name, build in report_figures(cfg, quick_run, s)}
    assert set(figs) == set(CAPTIONS) and all(f is not None for f in figs.values())
    for name, fig in figs.items():
        boxes = _text_boxes(fig)
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                (na, a), (nb, b) = boxes[i], boxes[j]
                assert not a.overlaps(b), f"{name}: {na} overlaps {nb}"
    bars = figs["tracking_error.png"].axes
    assert all(ax.get_yscale() == "linear" for ax in bars)
    from matplotlib.container import BarContainer, ErrorbarContainer

    for ax in bars:
        if ax.containers:  # the bar axes (not the legend-only ones): bars and their ±1 std error bars
            assert any(isinstance(c, BarContainer) for c in ax.containers)
            assert any(isinstance(c, ErrorbarContainer) for c in ax.containers)
    for ax in figs["estimates.png"].axes:
        label = ax.get_ylabel()
        assert label.count("[") == 1 and label.endswith("]"), label
    report = (quick_run / "report.md").read_text()
    for name, caption in CAPTIONS.items():
        assert f"]({name})\n\n*{caption}*" in report
    plt.close("all")

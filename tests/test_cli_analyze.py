from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rampc.cli.main import main


def test_analyze_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for a in ("x", "y", "z"):
        d = out["axes"][a]
        for key in ("k_m", "k_g", "norm_G_l1", "lambda_theta", "lambda_xi", "condition_holds", "bounds"):
            assert key in d
        assert d["condition_holds"] is True
        for key in ("prediction_error", "reference_deviation", "ideal_deviation", "ideal_deviation_terms"):
            assert key in d["bounds"]
        terms = d["bounds"]["ideal_deviation_terms"]
        assert sum(terms.values()) == pytest.approx(d["bounds"]["ideal_deviation"])


def test_analyze_text_runs_as_console_script() -> None:
    p = subprocess.run([sys.executable, "-m", "rampc.cli.main", "analyze"], capture_output=True, text=True, check=False)
    assert p.returncode == 0, p.stderr
    assert "condition (6): holds" in p.stdout


def test_analyze_config_unknown_key_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[l1.x]\nfilter_bandwith_rad_s = 5.0\n")
    assert main(["analyze", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "filter_bandwith_rad_s" in err and "valid keys" in err and "filter_bandwidth_rad_s" in err


def test_analyze_config_violating_condition_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[l1.z]\nfilter_bandwidth_rad_s = 0.2\ntheta_min = [-3.0, -3.0]\ntheta_max = [3.0, 3.0]\n")
    assert main(["analyze", "--config", str(cfg)]) == 2
    assert "condition (6) violated on axis 'z'" in capsys.readouterr().err


def test_validate_l1_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "l1", "--runs", "4", "--steps", "200", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["axes"]["x"]["violations"] == 0

"""The documentation site: built from the sources with warnings as errors, then opened in a real headless browser
(the distribution's Chromium): the index and one gallery page render their title, a code block and a figure.

Slow (≈ 1 min: the gallery's examples run during the build) and needs the ``docs`` extra and Chromium, so it
runs when ``RAMPC_DOCS=1`` (``.ci/run`` sets it after installing both)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(os.environ.get("RAMPC_DOCS") != "1",
                                reason="set RAMPC_DOCS=1 to build the site and check it in Chromium")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--hide-scrollbars"]


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site") / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-b", "html", str(ROOT / "docs"), str(out)],
                          capture_output=True, text=True, timeout=1200, cwd=ROOT)
    assert proc.returncode == 0, f"the docs build failed (warnings are errors):\n{proc.stderr[-4000:]}"
    return out


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail("Chromium is not installed (.ci/run installs Debian's chromium package)")
    return exe


def _browser(args: list[str], tmp: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'profile'}", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(("page", "title"), [("index.html", "rampc"),
                                              ("auto_examples/plot_03_tube_vs_nominal.html", "Tube MPC versus")])
def test_page_renders_title_code_and_figure(site: Path, tmp_path: Path, page: str, title: str) -> None:
    url = (site / page).as_uri()
    dom = _browser(["--dump-dom", url], tmp_path).stdout
    assert "<h1" in dom and title in dom, f"{page}: no title {title!r} in the rendered DOM"
    assert re.search(r'<div class="highlight[^"]*"><pre', dom), f"{page}: no code block"
    imgs = re.findall(r'<img[^>]+src="([^"]+)"', dom)
    figures = [s for s in imgs if s.endswith(".png") and "logo" not in s]
    assert figures, f"{page}: no figure"
    for src in figures:
        path = (site / page).parent / src
        assert path.exists() and path.stat().st_size > 1000, f"{page}: image {src} missing or empty"
    shot = tmp_path / "shot.png"
    _browser([f"--screenshot={shot}", "--window-size=1280,900", url], tmp_path)
    assert shot.exists(), f"{page}: Chromium wrote no screenshot"
    import matplotlib.pyplot as plt

    pix = plt.imread(shot)
    assert pix.shape[:2] == (900, 1280)
    assert float(np.std(pix[..., :3])) > 0.05, f"{page}: the screenshot is blank"
    shutil.copy(shot, ROOT / "docs" / "_build" / f"screenshot_{Path(page).stem}.png") if (
        ROOT / "docs" / "_build").exists() else None


def test_the_index_links_every_section(site: Path, tmp_path: Path) -> None:
    dom = _browser(["--dump-dom", (site / "index.html").as_uri()], tmp_path).stdout
    for target in ("getting_started.html", "auto_examples/index.html", "theory.html", "quadrotor.html",
                   "reference/api/index.html", "reference/cli.html", "reference/config.html",
                   "reference/summary_schema.html", "troubleshooting.html"):
        assert target in dom, f"the index does not link {target}"

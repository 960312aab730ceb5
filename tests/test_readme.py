"""The README's library examples run as written (and stay within the promised length)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rampc.plants.rotorpy import rotorpy_available

README = Path(__file__).resolve().parents[1] / "README.md"
GETTING_STARTED = README.parent / "docs" / "getting_started.md"


def _blocks() -> list[str]:
    text = README.read_text()
    section = text[text.index("## Library use") : text.index("## Commands")]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_library_examples_are_short() -> None:
    blocks = _blocks()
    assert len(blocks) == 3
    assert len(blocks[0].strip().splitlines()) <= 15  # the three-axis RAMPC through the builder
    assert len(blocks[1].strip().splitlines()) <= 25  # flown by a host loop that is not simulate()


@pytest.mark.parametrize("i", [0, 1, 2])
def test_the_library_examples_run(i: int, capsys: pytest.CaptureFixture[str]) -> None:
    code = _blocks()[i]
    if "rotorpy" in code and not rotorpy_available():
        pytest.skip("the rotorpy extra is not installed")
    exec(compile(code, f"README.md block {i}", "exec"), {})
    if i == 1:
        err = float(re.search(r"([0-9.]+) m", capsys.readouterr().out).group(1))
        assert err < 0.1  # the tracking the README states (0.043 m) within a margin for other machines


def _getting_started_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", GETTING_STARTED.read_text(), flags=re.S)


@pytest.mark.parametrize("i", [0, 1])
def test_the_getting_started_examples_run(i: int, capsys: pytest.CaptureFixture[str]) -> None:
    assert len(_getting_started_blocks()) == 2
    exec(compile(_getting_started_blocks()[i], f"getting_started.md block {i}", "exec"), {})
    out = capsys.readouterr().out
    if i == 1:  # the printed lines are the ones the page quotes
        lines = out.strip().splitlines()
        assert len(lines) == 2
        for line in lines:
            assert f"`{line}`" in GETTING_STARTED.read_text()

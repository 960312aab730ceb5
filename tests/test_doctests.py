"""The code samples in the docstrings (``>>>``) and in the documentation pages (``docs/*.md`` python blocks) run
and give what they show."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import rampc

DOCS = Path(__file__).resolve().parents[1] / "docs"
MODULES = sorted(m.name for m in pkgutil.walk_packages(rampc.__path__, "rampc.") if ".cli." not in m.name)


def _with_examples() -> list[str]:
    out = []
    for name in MODULES:
        mod = importlib.import_module(name)
        finder = doctest.DocTestFinder(exclude_empty=True)
        if any(t.examples for t in finder.find(mod)):
            out.append(name)
    return out


WITH_EXAMPLES = _with_examples()


def test_the_docstrings_have_examples() -> None:
    assert len(WITH_EXAMPLES) >= 5


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples(name: str) -> None:
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert res.failed == 0, f"{res.failed} of {res.attempted} docstring examples of {name} failed (run doctest)"


def _page_blocks() -> list[tuple[str, int, str]]:
    out = []
    for page in sorted(DOCS.glob("*.md")):
        for i, code in enumerate(re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)):
            out.append((page.name, i, code))
    return out


@pytest.mark.parametrize(("page", "i", "code"), _page_blocks(), ids=[f"{p}-{i}" for p, i, _ in _page_blocks()])
def test_docs_page_code_runs(page: str, i: int, code: str) -> None:
    exec(compile(code, f"docs/{page} block {i}", "exec"), {})

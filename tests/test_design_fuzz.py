"""The any-plant API under random designs (``tools/design_fuzz.py``): a design builds, or it is refused with a
typed rampc error; a built design flies with a finite tracking error or a typed error, and its bounds (and, in the
slow tier, its Γ characterisation) run or are refused with a typed error."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

import design_fuzz


def _no_escapes(seed: int, cases: range, edge: bool, with_characterize: bool = False) -> tuple[int, int]:
    built = flights = 0
    for case in cases:
        o = design_fuzz.run_case(seed, case, edge, with_characterize)
        assert not o.escapes, f"case {case} of seed {seed} (edge={edge}): " + "\n".join(o.escapes)
        assert o.built or o.typed  # every case ends one way or the other
        built += o.built
        flights += o.flights
    return built, flights


@pytest.mark.parametrize(("edge", "cases"), [(False, 12), (True, 30)])
def test_random_designs_build_or_are_refused_with_typed_errors(edge: bool, cases: int) -> None:
    # (the edge draws are refused more often: 30 of them reach a few flights, 12 may reach none)
    built, flights = _no_escapes(0, range(cases), edge)
    assert built >= 1 and flights >= 1  # the draws reach the flights (not only refusals)


@pytest.mark.slow
@pytest.mark.parametrize("edge", [False, True])
def test_many_random_designs_build_or_are_refused_with_typed_errors(edge: bool) -> None:
    _no_escapes(1, range(200), edge, with_characterize=True)

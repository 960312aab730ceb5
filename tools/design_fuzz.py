"""Design fuzz of the any-plant API: random designs must build, or fail with a typed rampc error.

Each case draws a design the way a user of :class:`~rampc.design.ControllerDesign` writes one: 1 or 2 axes of 1 to
3 states (a chain of integrators whose last row is random: stable, unstable or pure integrators), their ℓ1 design
from a continuous model (``AxisDesign.from_continuous``: poles, the filter's bandwidth and order, the box Θ × Ξ;
some with the anti-windup's input limits), an :class:`~rampc.design.MPCDesign` (horizon, diagonal weights, the
boxes X (some sides unbounded) and U, P, the ancillary poles, the terminal set or none, the mRPI accuracy, the
failure policy, the tube margin, a reduction of Z) and a Γ, then builds ``"rampc"`` and ``"ampc"``. A case that
builds is also flown for up to 4 s against one :class:`~rampc.plants.PaperPlant` per axis whose θ and ξ lie in the
box, each axis tracking a sine; the bounds (11)–(16) of each axis are evaluated, and with ``--characterize`` its Γ
is characterised from steps and a sum of sines on the same plants (``bounds.characterize``). An *escape* is an
exception that is not a :class:`~rampc.errors.RampcError` (a numpy ``LinAlgError``, an ``IndexError``, a
``ValueError`` of scipy …) or a flight whose tracking error is not finite without a typed error: bad or
impossible input must be refused with a message that says what and why (the repository's error design). Typed
refusals are counted by their class and the start of their message.

``--edge`` widens the draws to the edges of the numeric domain the design accepts: weights from 1e-6 to 1e6,
sample times from 0.1 ms to 0.5 s, horizons 1 to 79, fast unstable open loops, filters up to 1000 rad/s, Γ from
1e-6.

    python tools/design_fuzz.py --cases 150 --seed 1
    python tools/design_fuzz.py --cases 120 --seed 2 --edge
    python tools/design_fuzz.py --cases 60 --seed 3 --characterize

Prints the escapes with their tracebacks, the typed refusals and the number of flights; exits 1 on any escape.
``tests/test_design_fuzz.py`` runs a few cases in the default suite and more under the slow marker.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from rampc.bounds import l1_bounds
from rampc.bounds.characterize import CharacterizationPlan, StepTest, SumOfSines, characterize
from rampc.closed_loop import simulate
from rampc.design import AxisDesign, ControllerDesign, MPCDesign
from rampc.errors import RampcError
from rampc.plants import PaperPlant, StackedPlant

T = TypeVar("T")


@dataclass
class Outcome:
    """What one case did: built, flown (flights), refused (``typed``: class and message start) or escaped."""

    case: int
    built: bool = False
    flights: int = 0
    typed: list[str] = field(default_factory=list)
    escapes: list[str] = field(default_factory=list)


def _axes(rng: np.random.Generator, edge: bool) -> tuple[list[AxisDesign], float, list[tuple[np.ndarray, float]]]:
    """The axes' designs, the sample time and, per axis, the half-widths of Θ and Ξ."""
    dt = float(rng.choice([1e-4, 0.005, 0.02, 0.1, 0.5] if edge else [0.005, 0.01, 0.02, 0.05, 0.1]))
    axes, boxes = [], []
    for a in range(int(rng.integers(1, 3))):
        n = int(rng.choice([1, 2, 2, 3]))
        Ac = np.diag(np.ones(n - 1), 1)
        spread = rng.choice([0.1, 1.0, 5.0, 50.0] if edge else [0.1, 1.0, 5.0])
        Ac[-1, :] = rng.normal(0, spread, n) * rng.choice([0, 1])
        Bc = np.zeros(n)
        Bc[-1] = float(rng.choice([0.5, 1.0, 3.0]))
        w = float(10 ** rng.uniform(-1, 2) if edge else rng.uniform(0.5, 12))
        bw = float(10 ** rng.uniform(0, 3) if edge else rng.uniform(2, 60))
        th = rng.uniform(0.01, 1.0, n)
        xi = float(rng.uniform(0.1, 5))
        ax = AxisDesign.from_continuous(
            f"a{a}", Ac, Bc, dt, pole_frequency_rad_s=w, pole_damping=float(rng.uniform(0.3, 1.0)),
            filter_bandwidth_rad_s=bw, theta_min=list(-th), theta_max=list(th), xi_min=-xi, xi_max=xi,
            filter_order=int(rng.choice([1, 1, 2])))
        if rng.random() < 0.3:  # the anti-windup's input limits
            lim = float(rng.uniform(0.5, 20))
            ax = dataclasses.replace(ax, input_limits=(-lim, lim))
        axes.append(ax)
        boxes.append((th, xi))
    return axes, dt, boxes


def _mpc(rng: np.random.Generator, nx: int, nu: int, edge: bool) -> MPCDesign:
    xmax = rng.uniform(0.5, 10, nx) * np.where(rng.random(nx) < 0.2, np.inf, 1.0)
    umax = rng.uniform(0.5, 10, nu)
    return MPCDesign(
        horizon=int(rng.integers(1, 80) if edge else rng.integers(3, 30)),
        Q=np.diag(10 ** rng.uniform(-6, 6, nx) if edge else rng.uniform(0.1, 100, nx)),
        R=np.diag(10 ** rng.uniform(-6, 6, nu) if edge else rng.uniform(0.01, 10, nu)),
        x_min=list(-xmax), x_max=list(xmax), u_min=list(-umax), u_max=list(umax),
        P=[None, "dare"][int(rng.integers(2))], ancillary_frequency_rad_s=float(rng.uniform(1, 20)),
        ancillary_damping=float(rng.uniform(0.4, 1)), terminal_set=str(rng.choice(["tracking", "none"])),
        mrpi_epsilon=float(rng.choice([1e-3, 2e-3, 1e-2])),
        on_failure=str(rng.choice(["hold", "hold", "ancillary", "recover", "raise"])),  # type: ignore[arg-type]
        tube_margin="auto" if rng.random() < 0.7 else float(rng.choice([0.0, 1e-6, 1e-3])),
        mrpi_max_generators=0 if rng.random() < 0.8 else int(rng.integers(4, 40)))


def _stacked(axes: list[AxisDesign], th_xi: list[tuple[list[float], float]], dt: float) -> StackedPlant:
    """One plant (1) per axis with its θ and ξ (checked against the axis's box Θ × Ξ), stacked as one plant."""
    return StackedPlant([PaperPlant(ax.model.A, ax.model.b_m, t, x, dt=dt, box=ax.box)
                         for ax, (t, x) in zip(axes, th_xi, strict=True)])


def _refusal(e: RampcError) -> str:
    return f"{type(e).__name__}: {str(e)[:80]}"


def _escape(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=6)}"


def run_case(seed: int, case: int, edge: bool = False, with_characterize: bool = False) -> Outcome:
    """Draw case ``case`` of ``seed`` (its own generator: cases are independent), build and fly it, evaluate its
    bounds and (``with_characterize``) characterise its Γ."""
    out = Outcome(case)
    rng = np.random.default_rng([seed, case, int(edge)])

    def build() -> tuple[list[AxisDesign], float, list[tuple[np.ndarray, float]], ControllerDesign, dict]:
        axes, dt, boxes = _axes(rng, edge)
        nx = sum(ax.model.A.shape[0] for ax in axes)
        gamma = 10 ** rng.uniform(-6, 0, nx) if edge else rng.uniform(1e-4, 0.05, nx)
        design = ControllerDesign(tuple(axes), _mpc(rng, nx, len(axes), edge), gamma=gamma)
        return axes, dt, boxes, design, {kind: design.build(kind) for kind in ("rampc", "ampc")}

    built = _guarded(out, "build", build)
    if built is None:
        return out
    axes, dt, boxes, design, controllers = built
    out.built = True
    sizes = [ax.model.A.shape[0] for ax in axes]
    starts = np.cumsum([0, *sizes])[:-1]
    x_max = np.asarray(design.mpc.x_max, dtype=float)  # type: ignore[union-attr]
    amps = [0.3 * min(float(x_max[o]), 5.0) for o in starts]
    phases = rng.uniform(0, 2 * np.pi, len(axes))

    def reference(t: float) -> np.ndarray:
        return np.array([a * math.sin(0.5 * t + ph) for a, ph in zip(amps, phases, strict=True)])

    for kind, c in controllers.items():
        def flight(c: object = c) -> dict:
            plant = _stacked(axes, _uncertainty(rng, boxes, sizes), dt)
            return simulate(c, plant, reference, duration_s=min(4.0, 200 * dt), x0=np.zeros(sum(sizes))).metrics()

        m = _guarded(out, f"flight {kind}", flight)
        if m is None:
            continue
        if not math.isfinite(m["mean_position_error_m"]):
            out.escapes.append(f"flight {kind}: mean error {m['mean_position_error_m']} without a typed error")
        out.flights += 1
    # the bounds (11)–(16) of each axis for references up to the MPC's input box
    u_max = np.asarray(design.mpc.u_max, dtype=float)  # type: ignore[union-attr]
    for i, ax in enumerate(axes):
        _guarded(out, f"bounds of axis {i}", lambda ax=ax, r=float(u_max[i]): l1_bounds(ax.controller(), r))
    if with_characterize:  # Γ from step responses and a sum of sines on the same plants (bounds.characterize)
        dur = float(min(3.0, max(150 * dt, 0.2)))

        def characterization() -> None:
            plan = CharacterizationPlan(
                home=tuple(0.0 for _ in axes),
                steps=tuple(StepTest(i, float(rng.uniform(-2, 2)), dur, at_s=dur / 4) for i in range(len(axes))),
                excitations=(SumOfSines(dur, tuple((i, 0.3, float(rng.uniform(0.1, 1)), 0.0)
                                                    for i in range(len(axes)))),), margin=1.0)
            th_xi = _uncertainty(rng, boxes, sizes)
            ch = characterize(lambda _seed: _stacked(axes, th_xi, dt), tuple(axes), plan)
            g = ch.gamma_vector()
            if not np.isfinite(g).all():
                raise AssertionError(f"Γ not finite without a typed error: {g}")

        _guarded(out, "characterize", characterization)
    return out


def _guarded(out: Outcome, what: str, call: Callable[[], T]) -> T | None:
    """``call()``'s value; None after a RampcError (a typed refusal, recorded) or any other exception (an escape,
    recorded: what the fuzz looks for)."""
    try:
        return call()
    except RampcError as e:
        out.typed.append(_refusal(e) if what == "build" else f"{what} " + _refusal(e))
    except Exception as e:  # what the fuzz looks for
        out.escapes.append(f"{what}: " + _escape(e))
    return None


def _uncertainty(rng: np.random.Generator, boxes: list[tuple[np.ndarray, float]],
                 sizes: list[int]) -> list[tuple[list[float], float]]:
    """Per axis, θ and ξ drawn inside half of the axis's box."""
    return [(list(rng.uniform(-0.5, 0.5, n) * th), float(rng.uniform(-0.5, 0.5) * xi))
            for (th, xi), n in zip(boxes, sizes, strict=True)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--edge", action="store_true", help="draws at the edges of the accepted domain")
    ap.add_argument("--characterize", action="store_true", help="also characterise Γ of each built design")
    args = ap.parse_args()
    typed: Counter[str] = Counter()
    built = flights = 0
    escapes: list[tuple[int, str]] = []
    for case in range(args.cases):
        o = run_case(args.seed, case, args.edge, args.characterize)
        built += o.built
        flights += o.flights
        typed.update(o.typed)
        escapes += [(case, e) for e in o.escapes]
    for case, e in escapes:
        print(f"ESCAPE case {case}: {e}")
    print(f"{args.cases} cases (seed {args.seed}{', edge' if args.edge else ''}): {built} built, {flights} flights, "
          f"{sum(typed.values())} typed refusals, {len(escapes)} escapes")
    for msg, k in typed.most_common():
        print(f"  {k:4d}  {msg}")
    sys.exit(1 if escapes else 0)


if __name__ == "__main__":
    main()

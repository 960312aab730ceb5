"""Controllers and threads: independent objects in parallel threads step bit for bit as alone; one object called
from two threads at once refuses the second call (ConcurrentUseError, nothing changed) instead of running two
steps on the same state at once (the compiled steps release the GIL).

Before the guard (d5858e0), one TubeMPC solved from two threads (400 problems, 20 passes) returned a wrong answer
in 4190 and 1762 of 16 000 solves in two runs; in the second, 1648 of the 1762 were a wrong plan reported OPTIMAL
(|Δu| up to 1.2 against the same object used from one thread), the rest false infeasible or solver errors and 2
infeasible problems reported optimal.
"""

from __future__ import annotations

import contextlib
import copy
import pickle
import threading
from collections.abc import Iterator

import numpy as np
import pytest

from rampc import ConcurrentUseError, NonFiniteInputError, RampcError, SolveStatus
from rampc.closed_loop import ComposedController, Cylinder
from rampc.design import QuadrotorDesign
from rampc.trajectories import make_trajectory

GAMMA = [0.0023, 0.0545, 0.0022, 0.0507, 0.0019, 0.0523]
DT = 0.02


@pytest.fixture(scope="module")
def design() -> QuadrotorDesign:
    return QuadrotorDesign(dt=DT).with_gamma(GAMMA)


def _build(design: QuadrotorDesign, kind: str = "rampc") -> ComposedController:
    c = design.build(kind)
    if c.uses_mpc:
        c.add_obstacle(Cylinder(center_m=(0.0, 1.0), radius_m=0.3), vehicle_radius=0.2)
    return c


def _hover(t: float) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0])


def _plant_step(x: np.ndarray, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A double integrator on x and y with 10 % less input gain than the model, velocity-commanded z, noise."""
    x = x.copy()
    for ax in range(2):
        x[2 * ax] += DT * x[2 * ax + 1] + 0.5 * DT**2 * 0.9 * u[ax]
        x[2 * ax + 1] += DT * 0.9 * u[ax]
    x[4] += DT * u[2]
    x[5] = u[2]
    return x + rng.normal(0.0, 1e-4, 6)


def _fly(c: ComposedController, seed: int, steps: int, start: threading.Barrier | None = None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ref = make_trajectory("circle")
    x = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]) + rng.normal(0.0, 0.01, 6)
    c.reset(x, ref)
    if start is not None:
        start.wait()
    us = []
    for k in range(steps):
        cmd = c.step(k * DT, x, ref)
        us.append(np.array(cmd.u))
        x = _plant_step(x, cmd.u, rng)
    return np.array(us)


@pytest.mark.parametrize("kind", ["rampc", "ampc", "l1_only"])
def test_independent_controllers_in_threads_step_bit_for_bit_as_alone(design: QuadrotorDesign, kind: str) -> None:
    steps, n = 150, 3
    alone = [_fly(_build(design, kind), s, steps) for s in range(n)]
    ctls = [_build(design, kind) for _ in range(n)]
    out: dict[int, np.ndarray] = {}
    errors: list[BaseException] = []
    gate = threading.Barrier(n)

    def run(s: int) -> None:
        try:
            out[s] = _fly(ctls[s], s, steps, gate)
        except BaseException as e:  # (reported below: a thread's exception does not fail the test by itself)
            errors.append(e)

    ts = [threading.Thread(target=run, args=(s,)) for s in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors
    for s in range(n):
        np.testing.assert_array_equal(out[s], alone[s])


def test_one_mpc_solved_from_two_threads_never_returns_a_wrong_plan(design: QuadrotorDesign) -> None:
    mpc = _build(design).mpc
    assert mpc is not None
    N = mpc.N
    rng = np.random.default_rng(0)
    probs = []
    for _ in range(100):
        x = rng.normal(0.0, 0.3, 6)
        x[4] += 1.0
        ref = np.zeros((N + 1, 6))
        ref[:, 0], ref[:, 2], ref[:, 4] = rng.normal(0, 0.5), rng.normal(0, 0.5), 1 + rng.normal(0, 0.2)
        probs.append((x, ref))
    twin = copy.deepcopy(mpc)
    exact = [twin.solve(x, ref) for x, ref in probs]
    wrong: list[tuple[int, str, float]] = []
    refused = [0, 0]
    gate = threading.Barrier(2)

    def run(k: int) -> None:
        gate.wait()
        for _ in range(4):
            for i in range(k, len(probs), 2):
                try:
                    s = mpc.solve(*probs[i])
                except ConcurrentUseError:
                    refused[k] += 1
                    continue
                ok = s.status is exact[i].status and (
                    s.status is not SolveStatus.OPTIMAL or np.abs(s.u - exact[i].u).max() <= 1e-9)
                if not ok:
                    wrong.append((i, s.status.value, float(np.abs(s.u - exact[i].u).max())))

    ts = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert wrong == []
    # the object is still right after the refusals, from one thread
    for i in range(0, len(probs), 7):
        s = mpc.solve(*probs[i])
        assert s.status is exact[i].status
        if s.status is SolveStatus.OPTIMAL:
            assert np.abs(s.u - exact[i].u).max() <= 1e-9


class _Blocking:
    """A reference callable that, once armed, stops inside the controller's step until released."""

    def __init__(self) -> None:
        self.armed = False
        self.inside = threading.Event()
        self.go = threading.Event()

    def __call__(self, t: float) -> np.ndarray:
        if self.armed:
            self.armed = False
            self.inside.set()
            assert self.go.wait(30.0)
        return np.array([np.sin(t), 0.5 * t, 1.0])


@contextlib.contextmanager
def _stepping_in_another_thread(c: ComposedController, k: int = 0) -> Iterator[dict]:
    """``c`` inside its step ``k`` (at ``t = k dt``) in another thread for the duration of the block."""
    ref = _Blocking()
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    if k == 0:
        c.reset(x, ref)
    box: dict = {}
    ref.armed = True

    def run() -> None:
        try:
            box["cmd"] = c.step(k * DT, x, ref)
        except BaseException as e:
            box["error"] = e

    th = threading.Thread(target=run)
    th.start()
    assert ref.inside.wait(30.0)
    try:
        yield box
    finally:
        ref.go.set()
        th.join(30.0)
    assert "error" not in box, box.get("error")


def _calls(c: ComposedController) -> dict[str, object]:
    """Every guarded call on ``c`` and its parts, with valid arguments."""
    assert c.mpc is not None and c.monitor is not None
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    win = np.tile(x, (c.horizon + 1, 1))
    ax = c.l1["x"]
    return {
        "controller.step": lambda: c.step(0.0, x, lambda t: np.array([0.0, 0.0, 1.0])),
        "controller.step_window": lambda: c.step_window(x, win),
        "controller.reset": lambda: c.reset(x),
        "controller.add_obstacle": lambda: c.add_obstacle(Cylinder(center_m=(3.0, 3.0), radius_m=0.2)),
        "controller.clear_obstacles": c.clear_obstacles,
        "mpc.solve": lambda: c.mpc.solve(x, win),  # type: ignore[union-attr]
        "mpc.reset": c.mpc.reset,
        "mpc.qp.reset": c.mpc.qp.reset,
        "l1.step": lambda: ax.step(np.zeros(2), 0.0),
        "l1.step_floats": lambda: ax.step_floats([0.0, 0.0], 0.0),
        "l1.reset": lambda: ax.reset(np.zeros(2)),
        "monitor.check": lambda: c.monitor.check(x, np.zeros(3), x),  # type: ignore[union-attr]
        "monitor.reset": c.monitor.reset,
    }


def test_a_call_while_another_thread_steps_is_refused_and_changes_nothing(design: QuadrotorDesign) -> None:
    c, twin = _build(design), _build(design)
    ref_twin = _Blocking()
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    twin.reset(x, ref_twin)
    with _stepping_in_another_thread(c) as box:
        for what, call in _calls(c).items():
            with pytest.raises(ConcurrentUseError, match="another thread is inside a call") as e:
                call()  # type: ignore[operator]
            assert isinstance(e.value, RampcError) and isinstance(e.value, RuntimeError), what
    cmd0 = twin.step(0.0, x, ref_twin)
    np.testing.assert_array_equal(box["cmd"].u, cmd0.u)
    # the refused calls changed nothing: the next steps are the twin's bit for bit (obstacles included)
    rng = np.random.default_rng(3)
    xs = x
    for k in range(1, 40):
        xs = _plant_step(xs, cmd0.u, rng)
        a, cmd0 = c.step(k * DT, xs, ref_twin), twin.step(k * DT, xs, ref_twin)
        np.testing.assert_array_equal(a.u, cmd0.u)
        np.testing.assert_array_equal(a.mpc.x_plan, cmd0.mpc.x_plan)
    assert c.obstacles == twin.obstacles
    np.testing.assert_array_equal(c.monitor.exceedances, twin.monitor.exceedances)  # type: ignore[union-attr]


def test_an_error_inside_a_call_releases_the_guard(design: QuadrotorDesign) -> None:
    c = _build(design)
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    hover = _hover
    c.reset(x, hover)
    box: dict = {}

    def bad() -> None:
        try:
            c.step(0.0, np.full(6, np.nan), hover)
        except NonFiniteInputError as e:
            box["error"] = e

    th = threading.Thread(target=bad)
    th.start()
    th.join()
    assert isinstance(box.get("error"), NonFiniteInputError)
    assert c.step(0.0, x, hover).mpc.status is SolveStatus.OPTIMAL  # another thread: not refused


def test_a_copy_has_its_own_guard_shared_by_its_parts(design: QuadrotorDesign) -> None:
    c = _build(design)
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    hover = _hover
    c.reset(x, hover)
    copies = [copy.deepcopy(c), pickle.loads(pickle.dumps(c))]
    with _stepping_in_another_thread(c, k=0):
        for d in copies:
            d.reset(x, hover)
            assert d.step(0.0, x, hover).mpc.status is SolveStatus.OPTIMAL  # the original's guard is not the copy's
    for d in copies:
        with _stepping_in_another_thread(d, k=1):  # (each copy has stepped once: its step 1)
            for what, call in _calls(d).items():
                with pytest.raises(ConcurrentUseError):
                    call()  # type: ignore[operator]
                assert what
            assert c.mpc.solve(x, np.tile(x, (c.horizon + 1, 1))).ok  # type: ignore[union-attr]


def test_a_callback_on_the_same_thread_is_not_refused(design: QuadrotorDesign) -> None:
    """The guard is re-entrant: a reference that reads the controller, or an obstacle generator that calls the
    controller's own MPC, runs inside the step on the step's thread."""
    c = _build(design)
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    seen: list[float] = []

    def ref(t: float) -> np.ndarray:
        seen.append(float(c.l1["x"].theta_hat[0]))
        if c.mpc is not None and len(seen) == 3:
            c.mpc.support_of_tube(np.eye(6)[:1])
            c.monitor.check(x, np.zeros(3), x)  # type: ignore[union-attr]
        return np.array([0.0, 0.0, 1.0])

    c.reset(x, ref)
    for k in range(3):
        assert c.step(k * DT, x, ref).mpc.status is SolveStatus.OPTIMAL
    assert len(seen) >= 3


# ---- copies (deepcopy, copy, pickle) under the guard -------------------------------------------------------------

_XS = np.array([1.0, 0.1, 0.2, 0.0, 1.0, 0.0])


def _fingerprint(c: ComposedController, ref: object) -> bytes:
    """What a controller's state does: the commands of its next two steps from one fixed state (on a copy taken on
    the calling thread, so that ``c`` is unchanged)."""
    d = copy.deepcopy(c)
    t = 0.0 if d._t_prev is None else d._t_prev + DT
    return d.step(t, _XS, ref).u.tobytes() + d.step(t + DT, _XS, ref).u.tobytes()


def test_copies_taken_while_another_thread_steps_are_states_between_two_steps(design: QuadrotorDesign) -> None:
    """Before copies took the guard (01c441b), copies taken by a second thread while the loop stepped came out torn:
    their next steps matched no state the original was ever in (5 of 1068 deep copies in 600 steps, 83 of 3037
    pickles in 200). Now each copy is one of the states between two steps, and the loop is never refused."""
    c = _build(design)
    ref = make_trajectory("circle")
    x = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c.reset(x, ref)
    states = {_fingerprint(c, ref)}
    copies: list[ComposedController] = []
    done = threading.Event()
    errors: list[BaseException] = []

    def fly() -> None:
        nonlocal x
        rng = np.random.default_rng(0)
        try:
            for k in range(120):
                cmd = c.step(k * DT, x, ref)
                x = _plant_step(x, cmd.u, rng)
                states.add(_fingerprint(c, ref))
        except BaseException as e:
            errors.append(e)
        finally:
            done.set()

    def snap() -> None:
        try:
            while not done.is_set():
                copies.append(copy.deepcopy(c) if len(copies) % 2 else pickle.loads(pickle.dumps(c)))
        except BaseException as e:
            errors.append(e)

    threads = [threading.Thread(target=fly), threading.Thread(target=snap)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(120.0)
    assert not errors, errors
    assert len(copies) >= 40, len(copies)
    torn = [i for i, d in enumerate(copies) if _fingerprint(d, ref) not in states]
    assert torn == [], f"{len(torn)} of {len(copies)} copies torn"
    assert c._guard.copying == 0


def test_a_copy_waits_for_the_step_in_progress(design: QuadrotorDesign) -> None:
    c, twin = _build(design), _build(design)
    box: dict = {}
    with _stepping_in_another_thread(c) as stepping:
        th = threading.Thread(target=lambda: box.setdefault("copy", copy.deepcopy(c)))
        th.start()
        th.join(0.3)
        assert th.is_alive()  # waiting for the step
    th.join(30.0)
    d = box["copy"]
    # the copy is the state after step 0: its step 1 is the original's and a twin's
    ref = _Blocking()
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    twin.reset(x, ref)
    np.testing.assert_array_equal(twin.step(0.0, x, ref).u, stepping["cmd"].u)
    outs = [o.step(DT, _XS, ref) for o in (c, d, twin)]
    for o in outs[1:]:
        np.testing.assert_array_equal(o.u, outs[0].u)
        np.testing.assert_array_equal(o.mpc.x_plan, outs[0].mpc.x_plan)


def test_a_copy_inside_the_objects_own_call_is_refused(design: QuadrotorDesign) -> None:
    """A reference callback that copies the controller during its step would copy half a step: refused, and the
    step goes on as a twin's."""
    c, twin = _build(design), _build(design)
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    refused: list[str] = []
    armed = [False]

    def ref(t: float) -> np.ndarray:
        if not armed[0]:
            return np.array([0.0, 0.0, 1.0])
        armed[0] = False
        for what, take in (("deepcopy", copy.deepcopy), ("copy", copy.copy), ("pickle", pickle.dumps)):
            for obj in (c, c.mpc, c.l1["y"], c.monitor):
                try:
                    take(obj)
                except ConcurrentUseError as e:
                    assert "inside a call on this object" in str(e)
                    refused.append(what)
        return np.array([0.0, 0.0, 1.0])

    c.reset(x, _hover)
    twin.reset(x, _hover)
    for k in range(3):
        armed[0] = True
        a, b = c.step(k * DT, x, ref), twin.step(k * DT, x, _hover)
        np.testing.assert_array_equal(a.u, b.u)
    assert len(refused) == 3 * 3 * 4
    d = copy.deepcopy(c)  # between steps: taken
    np.testing.assert_array_equal(d.step(3 * DT, x, _hover).u, twin.step(3 * DT, x, _hover).u)


def test_copy_copy_is_an_independent_controller(design: QuadrotorDesign) -> None:
    """A shallow copy would be a second controller on the first one's state arrays; ``copy.copy`` is deep."""
    c, twin = _build(design), _build(design)
    ref = make_trajectory("circle")
    x = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c.reset(x, ref)
    twin.reset(x, ref)
    shallow = {"ctrl": copy.copy(c), "mpc": copy.copy(c.mpc), "l1": copy.copy(c.l1["x"])}
    assert shallow["ctrl"].mpc is not c.mpc and shallow["ctrl"]._guard is not c._guard
    rng = np.random.default_rng(5)
    for k in range(30):
        shallow["ctrl"].step(k * DT, _XS + 0.1 * k, ref)  # another loop on the copies
        shallow["mpc"].solve(_XS, np.tile(_XS, (c.horizon + 1, 1)))  # type: ignore[union-attr]
        shallow["l1"].step(np.array([0.3, -0.2]), 0.1)
        a, b = c.step(k * DT, x, ref), twin.step(k * DT, x, ref)
        np.testing.assert_array_equal(a.u, b.u)
        x = _plant_step(x, a.u, rng)


def test_a_copy_that_cannot_get_the_guard_in_time_is_refused(design: QuadrotorDesign,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    import rampc._guard as guard

    monkeypatch.setattr(guard, "COPY_WAIT_S", 0.2)
    c = _build(design)
    with _stepping_in_another_thread(c):
        for take in (copy.deepcopy, copy.copy, pickle.dumps):
            with pytest.raises(ConcurrentUseError, match=r"waited 0\.2 s"):
                take(c)
        assert c._guard.copying == 0
        with pytest.raises(ConcurrentUseError, match="another thread is inside a call"):
            c.mpc.reset()  # type: ignore[union-attr]  # (a call is refused again at once: no copy pending)


# ---- reads of run-time state under the guard ----------------------------------------------------------------------

def _reads(c: ComposedController) -> dict[str, object]:
    ax, mon = c.l1["x"], c.monitor
    assert mon is not None and c.mpc is not None
    return {"rho_hat": ax.rho_hat, "x_hat": ax.x_hat, "k": ax.k, "u_l1": ax.u_l1, "max_ratio": mon.max_ratio,
            "exceedances": mon.exceedances, "rate": mon.rate, "estimates": c.estimates(),
            "fallbacks": c.mpc.fallbacks}


def test_a_read_from_another_thread_waits_for_the_step_in_progress(design: QuadrotorDesign) -> None:
    """Reads of the estimates and counts from a second thread (telemetry) are never half a step: before
    (41289b5), a thread reading ``rho_hat`` beside a running loop got 3 vectors of 790 048 that no state between two
    steps had (``x_hat``: 2), and its reads slowed that loop 9.4× (0.88 s → 8.27 s for 1000 steps: the reader
    held the GIL whenever the compiled step released it)."""
    c = _build(design)
    box: dict = {}
    with _stepping_in_another_thread(c) as stepping:
        th = threading.Thread(target=lambda: box.setdefault("reads", _reads(c)))
        th.start()
        th.join(0.3)
        assert th.is_alive()  # waiting for the step
    th.join(30.0)
    after = _reads(c)
    assert after["k"] == 1 and stepping["cmd"] is not None
    for what, v in box["reads"].items():
        np.testing.assert_array_equal(v, after[what], err_msg=what)  # the state after the step
    assert c._guard.copying == 0


@pytest.mark.parametrize("what", ["copy", "read"])
def test_a_step_waits_for_a_copy_or_a_read_in_progress(design: QuadrotorDesign, monkeypatch: pytest.MonkeyPatch,
                                                       what: str) -> None:
    """A copy or a read from another thread holds the guard, yet a step that arrives during it waits instead of
    being refused: a checkpoint or telemetry thread must not stop the loop (a copy or a read that took the guard
    uncounted in ``CallGuard.copying`` would refuse the step with ConcurrentUseError)."""
    from rampc.adaptive.controller import L1AdaptiveController

    c, twin = _build(design), _build(design)
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c.reset(x, _hover)
    twin.reset(x, _hover)
    rho_before = twin.l1["y"].rho_hat
    cls, name = (ComposedController, "__getstate__") if what == "copy" else (L1AdaptiveController, "_state")
    inside, original = threading.Event(), getattr(cls, name)

    def slow(self: object) -> object:  # the copy's or the read's work, 0.4 s long in the other thread
        if threading.current_thread() is not threading.main_thread():
            inside.set()
            threading.Event().wait(0.4)
        return original(self)

    monkeypatch.setattr(cls, name, slow)
    take = (lambda: copy.deepcopy(c)) if what == "copy" else (lambda: c.l1["y"].rho_hat)
    box: dict = {}
    th = threading.Thread(target=lambda: box.setdefault("out", take()))
    th.start()
    assert inside.wait(30.0)
    cmd = c.step(0.0, x, _hover)  # waits, not refused
    th.join(30.0)
    monkeypatch.undo()
    np.testing.assert_array_equal(cmd.u, twin.step(0.0, x, _hover).u)
    if what == "copy":  # the state before that step
        np.testing.assert_array_equal(box["out"].step(0.0, x, _hover).u, cmd.u)
    else:
        np.testing.assert_array_equal(box["out"], rho_before)
    assert c._guard.copying == 0


def test_a_part_pickled_beside_its_controller_unpickles_as_its_own_copy(design: QuadrotorDesign) -> None:
    """What the ComposedController's notes say: a pickle holds a copy taken under the guard, so a part pickled
    beside its owner is a copy of its own (the same state), and the owner's parts keep their shared guard."""
    c = _build(design)
    x = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    c.reset(x, _hover)
    c.step(0.0, x, _hover)
    d, mpc = pickle.loads(pickle.dumps((c, c.mpc)))
    assert d.mpc is not mpc and d.mpc._guard is d._guard and mpc._guard is not d._guard
    win = np.tile(_XS, (c.horizon + 1, 1))
    a, b = d.mpc.solve(_XS, win), mpc.solve(_XS, win)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.u, c.mpc.solve(_XS, win).u)  # type: ignore[union-attr]

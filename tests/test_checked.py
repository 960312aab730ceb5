"""Every public function and dataclass of the design side refuses a value of the wrong kind with a RampcError.

Each callable below is called once as it should be, then with each argument in turn replaced by one odd value
(text, None, NaN, ±inf, negative, zero, a fraction, a bool, complex, a list, a dict, a wrong-size array, 1e300,
10¹², complex and NaN arrays): every call returns or raises a :class:`~rampc.RampcError`, without a warning
and within 5 s. Found by an ad-hoc fuzz (/work/notes/fuzz_sig.py): 1 038 untyped errors (TypeError 366,
AttributeError 331, ValueError 254, …), 35 warnings (25 ComplexWarning, 10 RuntimeWarning) and 2 hangs before
``rampc._checked`` and the range checks.
Also the rules of ``rampc._checked`` one by one.
"""

from __future__ import annotations

import signal
import typing
import warnings
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pytest

from rampc import adaptive as AD
from rampc import bounds as BD
from rampc import closed_loop as CL
from rampc import design as D
from rampc import linear as L
from rampc import plants as P
from rampc import sets as S
from rampc._checked import check_fields, checked, convert
from rampc.errors import ConfigurationError, RampcError
from rampc.experiments.axes import axis_controller
from rampc.experiments.config import ScenarioConfig
from rampc.linear.lti import Array
from rampc.sets import HPolytope, Zonotope

cfg = ScenarioConfig()
ctrl = axis_controller("x", cfg.dt, cfg.l1)
m = ctrl.model
A2, B2 = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
K2 = np.array([[-3.0, -2.5]])
W = Zonotope.box([0.002, 0.01])
Z = S.mrpi_outer(A2 + B2 @ K2, W, 1e-3).Z
X = HPolytope.box([-2.0, -1.5], [2.0, 1.5])
env = P.command_envelope(2.0, 30.0)
runs_x = [np.zeros((51, 2))]
runs_r = [np.zeros((50, 1))]
ODD = {"text": "abc", "None": None, "nan": np.nan, "inf": np.inf, "neg": -5, "zero": 0, "frac": 2.5, "bool": True,
       "complex": 1 + 1j, "list": [1, 2], "dict": {}, "array3": np.ones(3), "huge": 1e300, "bigint": 10**12,
       "cplx_arr": np.ones(2) + 1j, "nan_arr": np.full(2, np.nan)}
CALLS = {
    "MotorMixer": (P.MotorMixer, (0.2, 8.0), {}),
    "Quadrotor": (P.Quadrotor, (P.QuadrotorParams(), 0.02), {"substeps": 10}),
    "VehicleLimits": (P.VehicleLimits, (2.0, 30.0, 2.0), {}),
    "command_envelope": (P.command_envelope, (2.0, 30.0), {"mass_scale_max": 1.0, "vertical_margin_m_s2": 1.0,
                                                           "torque_reserve": 0.1, "descent_m_s2": None}),
    "quadrotor_command_rows": (P.quadrotor_command_rows, (env, 2.0), {}),
    "steady_thrust": (P.steady_thrust, (np.zeros(3), 1.0), {}),
    "tube_tightening": (P.tube_tightening, (np.eye(2), Z.G), {}),
    "AxisModel": (AD.AxisModel, (m.A, m.b_m, m.c_m, m.dt), {}),
    "ParameterBox": (AD.ParameterBox, (ctrl.params.theta_min, ctrl.params.theta_max, ctrl.params.xi_min,
                                       ctrl.params.xi_max), {}),
    "L1AdaptiveController": (AD.L1AdaptiveController, (m, ctrl.k_m, ctrl.filter, ctrl.params),
                             {"adaptation_gain": 1.0, "require_condition": True, "input_limits": None}),
    "bandwidth_scan": (AD.bandwidth_scan, (m, ctrl.k_m, ctrl.params), {"bandwidths": [5.0, 10.0], "order": 1}),
    "input_to_state": (AD.input_to_state, (ctrl.A_m, m.b_m, m.dt), {}),
    "StateSpace": (L.StateSpace, (np.eye(1) * 0.5, np.eye(1), np.eye(1), np.zeros((1, 1))), {"dt": 0.1}),
    "controllability_matrix": (L.controllability_matrix, (A2, B2), {}),
    "is_controllable": (L.is_controllable, (A2, B2), {"tol": 1e-9}),
    "is_schur": (L.is_schur, (A2,), {"margin": 0.0}),
    "spectral_radius": (L.spectral_radius, (A2,), {}),
    "tf2ss": (L.tf2ss, ([1.0], [1.0, -0.5]), {"dt": 0.1}),
    "zoh": (L.zoh, (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), 0.02), {}),
    "VPolytope": (S.VPolytope, (np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),), {}),
    "certify": (S.certify, (A2 + B2 @ K2, W, Z), {"tol": 1e-9}),
    "hausdorff_inf_outer": (S.hausdorff_inf_outer, (Z, Z), {}),
    "steady_state_basis": (S.steady_state_basis, (A2, B2), {}),
    "tracking_invariant_set": (S.tracking_invariant_set, (A2, B2, K2, X, [-2.0], [2.0]),
                               {"lam": 0.95, "max_steps": 400, "tol": 1e-9}),
    "coverage_statement": (BD.coverage_statement, (100, 2, 0.05), {}),
    "deviation_box": (BD.deviation_box, (runs_x, runs_r, A2, B2, 1.2), {}),
    "residual_box": (BD.residual_box, (runs_x, runs_r, A2, B2, 1.2), {}),
    "h1_coefficient": (BD.h1_coefficient, (ctrl.A_m, m.b_m), {}),
    "l1_bounds": (BD.l1_bounds, (ctrl, 1.0), {"w": 1.0, "mu": 1.0}),
    "prediction_error_bound": (BD.prediction_error_bound, (ctrl,), {"w": 1.0, "mu": 1.0}),
    "lyapunov_lambda_min": (BD.lyapunov_lambda_min, (ctrl.A_m, 2.0 * np.eye(2)), {}),
    "free_response_sup": (BD.free_response_sup, (ctrl.A_m, np.array([0.4, -0.2])), {"max_steps": 1000}),
    "adaptive_share_bound": (D.adaptive_share_bound, (ctrl, [-2.0, -2.0], [2.0, 2.0]), {}),
    "ancillary_gain": (D.ancillary_gain, (A2, B2, [2], 5.0, 0.9, 0.02), {}),
    "discrete_poles": (D.discrete_poles, (5.0, 0.9, 0.02), {}),
    "cylinder_generator": (CL.cylinder_generator, ((CL.Cylinder((0.0, 0.0), 0.5, 0.1),), 6, 0, 2), {}),
    "CylinderGenerator": (CL.CylinderGenerator, ((CL.Cylinder((0.0, 0.0), 0.5, 0.1),), 6, 0, 2), {}),
}


class _Hang(Exception):
    pass


def _outcome(f, args, kw, hang_s: int = 5) -> str:
    """What ``f(*args, **kw)`` does: "ok", "refused" (a RampcError), "hang" (not done in ``hang_s`` s; 0: no
    limit) or the untyped error."""

    def on_alarm(*_):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(hang_s)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            f(*args, **kw)
        return "ok"
    except _Hang:
        return "hang"
    except RampcError:
        return "refused"
    except Exception as e:  # the point of the test
        return f"{type(e).__name__}: {str(e)[:100]}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _untyped_failures(make, args, kw, odd) -> list[str]:
    """The calls that neither return nor raise a RampcError: ``make()`` (a fresh callable for each call) on
    ``args`` / ``kw`` with each argument in turn replaced by each value of ``odd``. The valid call must work."""
    # no time limit on the valid call: on a fresh clone it may be the process's first, which compiles the kernel
    # (> 5 s on the 2-core CI machine with the other test process compiling too: reported as a hang)
    assert _outcome(make(), args, kw, hang_s=0) == "ok", "the valid call fails"
    bad = []
    for i in range(len(args)):
        for on, ov in odd.items():
            a2 = list(args)
            a2[i] = ov
            out = _outcome(make(), a2, kw)
            if out not in ("ok", "refused"):
                bad.append(f"arg {i} = {on}: {out}")
    for k in kw:
        for on, ov in odd.items():
            out = _outcome(make(), args, kw | {k: ov})
            if out not in ("ok", "refused"):
                bad.append(f"{k} = {on}: {out}")
    return bad


@pytest.mark.parametrize("name", sorted(CALLS))
def test_a_public_callable_refuses_odd_arguments_with_a_rampc_error(name) -> None:
    f, args, kw = CALLS[name]
    bad = _untyped_failures(lambda: f, args, kw, ODD)
    assert not bad, f"{name}: {bad}"


@pytest.mark.parametrize(("call", "match"), [
    (lambda: P.Quadrotor(P.QuadrotorParams(), 1e300), r"dt must be in \(0, 1\]"),
    (lambda: P.Quadrotor(P.QuadrotorParams(), 0.02, 10**12), r"substeps must be in \[10, 100000\]"),
    (lambda: P.command_envelope(1e300, 30.0), "thrust_to_weight must be ≤ 1000"),
    (lambda: P.command_envelope(2.0, 30.0, descent_m_s2=-1.0), "descent_m_s2 must be in"),
    (lambda: D.discrete_poles(5.0, -0.5, 0.02), r"damping must be in \(0, 1\]"),
    (lambda: D.discrete_poles(5.0, 0.9, 0.0), "dt must be > 0"),
    (lambda: D.ancillary_gain(A2, B2, [1], 5.0, 0.9, 0.02), "orders"),
    (lambda: BD.coverage_statement(0, 2, 0.05), "samples ≥ 1"),
    (lambda: BD.deviation_box([np.zeros((50, 2))], runs_r, A2, B2, 1.2), r"run 0 must have x of shape \(T\+1, 2\)"),
    (lambda: S.tracking_invariant_set(A2, B2, K2, X, [-2.0], [2.0], tol=-1.0), r"tol must be in \(0, 1\)"),
    (lambda: L.LowPassFilter(10.0, 0.02, 10**12), r"order must be an integer in \[1, 64\]"),
    (lambda: L.is_schur(A2, margin=-1.0), r"margin must be in \[0, 1\)"),
    (lambda: L.controllability_matrix(A2, np.ones(3)), r"B must have shape \(n=2, \.\.\.\); got \(3,\)"),
])
def test_values_outside_a_functions_domain_are_refused(call, match) -> None:
    """Values of the right kind that the fuzz found accepted although outside the function's domain (a control
    period of 1e300 s, 10¹² RK4 substeps, unstable poles from a negative damping, runs of the wrong length)."""
    with pytest.raises(ConfigurationError, match=match):
        call()


def test_prediction_error_bound_overflows_to_inf_without_a_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bound, _ = BD.prediction_error_bound(ctrl, w=1e300)
    assert bound == np.inf


# ---------------------------------------------------------------- the rules of rampc._checked
def test_convert_rules() -> None:
    assert convert(np.float32(2.5), float, "x") == 2.5 and type(convert(np.float32(2.5), float, "x")) is float
    assert convert(np.array(3.0), float, "x") == 3.0
    for bad in (True, "1", 1j, None, np.nan, np.inf, [1.0]):
        with pytest.raises(ConfigurationError, match="x"):
            convert(bad, float, "x")
    assert convert(np.inf, float, "x", inf_ok=True) == np.inf
    with pytest.raises(ConfigurationError, match="NaN"):
        convert(np.nan, float, "x", inf_ok=True)
    assert convert(np.int64(3), int, "n") == 3
    for bad in (3.0, True, "3"):
        with pytest.raises(ConfigurationError, match="integer"):
            convert(bad, int, "n")
    a = convert([[1, 2], [3, 4]], Array, "A")
    assert a.dtype == np.float64 and a.shape == (2, 2)
    for bad in ([[1j]], [[True]], [["1"]], [[np.nan]], [[np.inf]]):
        with pytest.raises(ConfigurationError, match="A"):
            convert(bad, npt.ArrayLike, "A")
    assert np.isinf(convert([np.inf], npt.ArrayLike, "u", inf_ok=True)).all()
    assert convert(None, npt.ArrayLike | None, "x0") is None
    assert convert((1, 2.5), tuple[float, float], "lim") == (1.0, 2.5)
    with pytest.raises(ConfigurationError, match=r"lim must have 2 entries"):
        convert((1.0,), tuple[float, float], "lim")
    assert convert(np.array([1, 2]), Sequence[int], "orders") == [1, 2]
    with pytest.raises(ConfigurationError, match=r"orders\[1\] must be an integer"):
        convert([1, 2.5], Sequence[int], "orders")
    with pytest.raises(ConfigurationError, match=r"must be a rampc.sets.zonotope.Zonotope"):
        convert("box", Zonotope, "W")
    assert convert("a", typing.Literal["a", "b"], "kind") == "a"
    with pytest.raises(ConfigurationError, match="kind"):
        convert(np.array(["a"]), typing.Literal["a", "b"], "kind")
    # a union names each alternative's complaint
    with pytest.raises(ConfigurationError, match="or"):
        convert("x", float | Zonotope, "g")


def test_checked_binds_shape_letters_across_arguments_and_leaves_defaults_alone() -> None:
    @checked(allow_inf=("lo",), shapes={"A": "n n", "b": "n", "lo": "n ..."})
    def f(A: Array, b: npt.ArrayLike, lo: npt.ArrayLike | None = None, k: int = 1) -> tuple:
        return A, b, lo, k

    A, b, lo, k = f([[1, 0], [0, 1]], [1, 2], lo=[[-np.inf], [0]])
    assert A.shape == (2, 2) and b.dtype == np.float64 and lo.shape == (2, 1) and k == 1
    with pytest.raises(ConfigurationError, match=r"f: b must have shape \(n=2\); got \(3,\)"):
        f(np.eye(2), [1, 2, 3])
    with pytest.raises(ConfigurationError, match=r"f: k must be an integer"):
        f(np.eye(2), [1, 2], None, 1.5)
    with pytest.raises(TypeError):  # a wrong call stays Python's own error
        f(np.eye(2))
    with pytest.raises(TypeError, match="allow_inf names no checked parameter"):
        checked(allow_inf=("zz",))(lambda A: A)(1)


def test_check_fields_converts_and_stores_dataclass_fields() -> None:
    box = AD.ParameterBox([-1, -1], [1, 1], -0.5, 0.5)
    assert box.theta_min.dtype == np.float64 and isinstance(box.xi_min, float)
    with pytest.raises(ConfigurationError, match="ParameterBox: xi_min must be a finite number"):
        AD.ParameterBox([-1, -1], [1, 1], -np.inf, 0.5)
    with pytest.raises(ConfigurationError, match="StateSpace: dt"):
        L.StateSpace(np.eye(1), np.eye(1), np.eye(1), np.zeros((1, 1)), dt="0.1")
    assert callable(check_fields)


# ---------------------------------------------------------------- methods: the same for the objects' public methods
from mpc_fixtures import circle_window, quad_mpc  # noqa: E402
from rampc.closed_loop import Cylinder, GammaMonitor, cylinder_generator  # noqa: E402
from rampc.experiments.scenario import make_controller  # noqa: E402
from rampc.trajectories import make_trajectory  # noqa: E402

W_BENCH = Zonotope.box([0.003, 0.04] * 3)
ODD_M = ODD | {"str_yes": "no"}  # a truthy text where a flag is expected
Zb = Zonotope.box([0.1, 0.2])
Hb = HPolytope.box([-1.0, -1.0], [1.0, 1.0])
traj = make_trajectory("circle")
ref = circle_window(0, quad_mpc("tube").N)


def mk_tube():
    return quad_mpc("tube")


def mk_ctrl():
    c = make_controller("rampc", cfg, W_BENCH)
    c.reset(np.array([1.0, 0, 0, 0, 1.0, 0]), traj)
    return c


def mk_l1():
    c = axis_controller("x", cfg.dt, cfg.l1)
    c.reset(np.zeros(2), 0.0)
    return c


def mk_gm():
    return GammaMonitor(np.eye(2), np.ones((2, 1)), [0.1, 0.1])


CALLS_M = {
    "TubeMPC.solve": (mk_tube, "solve", (ref[0], ref), {"u_ref": None, "halfplanes": None, "warm_start": True}),
    "TubeMPC.feedforward": (mk_tube, "feedforward", (ref,), {}),
    "TubeMPC.support_of_tube": (mk_tube, "support_of_tube", (np.ones(6),), {}),
    "L1.reset": (mk_l1, "reset", (np.zeros(2),), {"r0": 0.0}),
    "L1.step": (mk_l1, "step", (np.zeros(2), 0.1), {}),
    "L1.step_floats": (mk_l1, "step_floats", ([0.0, 0.0], 0.1), {}),
    "Ctrl.reset": (mk_ctrl, "reset", (np.array([1.0, 0, 0, 0, 1.0, 0]),), {"reference": traj, "t": 0.0}),
    "Ctrl.step": (mk_ctrl, "step", (0.02, np.array([1.0, 0, 0, 0, 1.0, 0]), traj), {}),
    "Ctrl.window": (mk_ctrl, "window", (0.02, traj), {}),
    "Ctrl.halfplanes": (mk_ctrl, "halfplanes", (ref,), {}),
    "Ctrl.reference": (mk_ctrl, "reference", (traj,), {}),
    "Ctrl.add_obstacle": (mk_ctrl, "add_obstacle", (Cylinder((0.0, 0.0), 0.5, 0.1),), {"vehicle_radius": None}),
    "Ctrl.add_halfplane_generator": (mk_ctrl, "add_halfplane_generator", (lambda w, t: None,), {}),
    "Gamma.check": (mk_gm, "check", (np.zeros(2), np.zeros(1), np.zeros(2)), {}),
    "Z.contains_point": (lambda: Zb, "contains_point", (np.zeros(2),), {"tol": 1e-9}),
    "Z.linear_map": (lambda: Zb, "linear_map", (np.eye(2),), {}),
    "Z.minkowski_sum": (lambda: Zb, "minkowski_sum", (Zb,), {}),
    "Z.paired_facets": (lambda: Zb, "paired_facets", (), {"max_facets": 100}),
    "Z.project": (lambda: Zb, "project", ([0],), {}),
    "Z.reduced": (lambda: Zb, "reduced", (), {"tol": 1e-12}),
    "Z.scale": (lambda: Zb, "scale", (2.0,), {}),
    "Z.support": (lambda: Zb, "support", (np.ones(2),), {}),
    "Z.to_hpolytope": (lambda: Zb, "to_hpolytope", (), {"max_facets": 100}),
    "H.contains": (lambda: Hb, "contains", (Zb,), {"tol": 1e-9}),
    "H.contains_point": (lambda: Hb, "contains_point", (np.zeros(2),), {"tol": 1e-9}),
    "H.intersect": (lambda: Hb, "intersect", (Hb,), {}),
    "H.linear_map_inverse": (lambda: Hb, "linear_map_inverse", (np.eye(2),), {}),
    "H.pontryagin_difference": (lambda: Hb, "pontryagin_difference", (Zb,), {"names": None}),
    "H.support": (lambda: Hb, "support", (np.ones(2),), {}),
    "Traj.sample": (lambda: traj, "sample", (0.5,), {}),
    "Traj.window": (lambda: traj, "window", (3, 20, 0.02), {}),
    "Gen1.__call__": (lambda: cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2),), 6, 0, 2), "__call__",
                      (ref, ref + 0.01), {}),
    "Gen2.__call__": (lambda: cylinder_generator((Cylinder((0.0, 0.0), 0.7, 0.2), Cylinder((1.5, 0.0), 0.3, 0.2)), 6,
                                                 0, 2), "__call__", (ref, ref + 0.01), {}),
}


@pytest.mark.parametrize("name", sorted(CALLS_M))
def test_a_public_method_refuses_odd_arguments_with_a_rampc_error(name) -> None:
    """Found by the same fuzz of the objects' methods (/work/notes/fuzz_methods.py): 194 untyped errors and 13
    warnings before (numba's TypingError from ``step_floats``, numpy's from the sets' and the trajectories'
    methods), and
    ``solve(warm_start="no")`` read as True, a NaN ``r_prev`` counted by the Γ monitor as a step inside Γ,
    ``Trajectory.window`` with ``dt = NaN``, ``N = 0`` or ``k = 2.5`` accepted."""
    mk, meth, args, kw = CALLS_M[name]
    bad = _untyped_failures(lambda: getattr(mk(), meth), args, kw, ODD_M)
    assert not bad, f"{name}: {bad}"


def test_flags_and_monitor_inputs_are_not_read_by_their_truth_value() -> None:
    mpc = quad_mpc("tube")
    r = circle_window(0, mpc.N)
    for bad in ("no", 1, None):
        with pytest.raises(ConfigurationError, match="warm_start must be True or False"):
            mpc.solve(r[0], r, warm_start=bad)
    assert mpc.solve(r[0], r, warm_start=np.bool_(False)).ok
    gm = GammaMonitor(np.eye(2), np.ones((2, 1)), [0.1, 0.1])
    from rampc.errors import NonFiniteInputError

    with pytest.raises(NonFiniteInputError, match="r_prev"):
        gm.check(np.zeros(2), np.array([np.nan]), np.zeros(2))
    assert gm.steps == 0  # the refused step is not counted
    l1 = mk_l1()
    twin = mk_l1()
    with pytest.raises(ConfigurationError):
        l1.step_floats(["0.1", "0.2"], 0.1)
    assert l1.step_floats([0.1, 0.2], 0.1) == twin.step_floats([0.1, 0.2], 0.1)
    assert l1.step_floats([1, 0], 0.1) == twin.step([1.0, 0.0], 0.1)  # ints: through step's conversion


# ---------------------------------------------------------------- the design builders and the rotorpy autopilot
from rampc.design import QuadrotorDesign  # noqa: E402
from rampc.plants.rotorpy import ctatt_command  # noqa: E402

GAMMA6 = [0.002, 0.05, 0.002, 0.05, 0.002, 0.045]
_QD = QuadrotorDesign(dt=0.02).with_gamma(GAMMA6)
_CD = _QD.controller_design()
_ROTORPY_STATE = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3)}
CALLS_D = {
    "QuadrotorDesign.with_gamma": (_QD.with_gamma, (GAMMA6,), {}),
    "QuadrotorDesign.build": (_QD.build, ("rampc",), {}),
    "QuadrotorDesign.make_mpc": (_QD.make_mpc, ("tube",), {}),
    "QuadrotorDesign.from_scenario": (QuadrotorDesign.from_scenario, (cfg,), {"gamma": None}),
    "ControllerDesign.with_gamma": (_CD.with_gamma, (GAMMA6,), {}),
    "ControllerDesign.build": (_CD.build, ("rampc",), {}),
    "ControllerDesign.make_mpc": (_CD.make_mpc, ("tube",), {"controllers": None}),
    "ControllerDesign.ideal_model": (_CD.ideal_model, (), {"controllers": None}),
    "ctatt_command": (ctatt_command, (np.array([0.1, 0.0, 0.0]), _ROTORPY_STATE, 1.0),
                      {"vertical_velocity_gain_1_s": 3.333, "max_tilt_deg": 25.0, "max_thrust_N": np.inf}),
}


@pytest.mark.parametrize("name", sorted(CALLS_D))
def test_the_design_builders_and_the_autopilot_refuse_odd_arguments(name) -> None:
    """/work/notes/fuzz_design2.py: 119 untyped errors and 11 warnings before (an array as the kind, a text Γ, a
    float as the scenario, rotorpy's state without 'v', a text tilt limit), none after."""
    f, args, kw = CALLS_D[name]
    bad = _untyped_failures(lambda: f, args, kw, ODD_M)
    assert not bad, f"{name}: {bad}"


def test_the_rotorpy_plant_refuses_odd_arguments() -> None:
    """rotorpy's quadrotor as a plant (optional extra): its construction, reset and step. /work/notes/fuzz_rotorpy.py
    found 42 untyped errors and 1 warning before: AttributeError for a seed given as a number and for params of
    the wrong type, float()'s errors for a text or complex command, a ComplexWarning for a complex array."""
    pytest.importorskip("rotorpy")
    from rampc.plants.rotorpy import RotorpyParams, RotorpyQuadrotor

    params = RotorpyParams()

    def started():
        q = RotorpyQuadrotor(params, 0.02)
        q.reset(np.array([1.0, 0.0, 1.0]), np.random.default_rng(0))
        return q

    bad = _untyped_failures(lambda: RotorpyQuadrotor, (params, 0.02), {}, ODD)
    bad += _untyped_failures(lambda: started().reset, (np.array([1.0, 0.0, 1.0]),), {"rng": None}, ODD)
    bad += _untyped_failures(lambda: started().step, (np.array([0.1, 0.0, 0.0]),), {}, ODD)
    assert not bad, bad
    with pytest.raises(ConfigurationError, match=r"dt must be in \(0, 1\] s"):
        RotorpyQuadrotor(params, 2.0)


def test_the_limits_themselves_are_accepted() -> None:
    """The edges of the domains: each limit is inside it, the next value outside."""
    from rampc.experiments.config import ScenarioConfig
    from rampc.linear.filters import MAX_FILTER_ORDER
    from rampc.plants.envelope import MAX_THRUST_TO_WEIGHT
    from rampc.plants.quadrotor import MAX_DT_S, MAX_RK4_SUBSTEPS
    from rampc.trajectories.library import MAX_WINDOW

    P.Quadrotor(P.QuadrotorParams(), MAX_DT_S, MAX_RK4_SUBSTEPS)
    with pytest.raises(ConfigurationError, match="dt must be in"):
        P.Quadrotor(P.QuadrotorParams(), np.nextafter(MAX_DT_S, 2.0))
    with pytest.raises(ConfigurationError, match="substeps must be in"):
        P.Quadrotor(P.QuadrotorParams(), 0.02, MAX_RK4_SUBSTEPS + 1)
    assert ScenarioConfig(control_rate_hz=1.0 / MAX_DT_S).dt == MAX_DT_S
    with pytest.raises(ConfigurationError, match="control_rate_hz must be ≥ 1"):
        ScenarioConfig(control_rate_hz=np.nextafter(1.0 / MAX_DT_S, 0.0))
    assert L.LowPassFilter(10.0, 0.02, MAX_FILTER_ORDER).order == MAX_FILTER_ORDER
    with pytest.raises(ConfigurationError, match="order"):
        L.LowPassFilter(10.0, 0.02, MAX_FILTER_ORDER + 1)
    P.command_envelope(MAX_THRUST_TO_WEIGHT, 30.0)
    with pytest.raises(ConfigurationError, match="thrust_to_weight"):
        P.command_envelope(np.nextafter(MAX_THRUST_TO_WEIGHT, 2e3), 30.0)
    traj = make_trajectory("circle")
    assert traj.window(0, 20, 0.02).shape[0] == 21
    with pytest.raises(ConfigurationError, match="horizon N must be ≤"):
        traj.window(0, MAX_WINDOW + 1, 0.02)
    assert D.discrete_poles(5.0, 1.0, 0.02).shape == (2,)  # ζ = 1 inside (0, 1]

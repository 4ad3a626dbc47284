"""Trajectory entries and the safe expression parser, against formulas written in Python/numpy,
finite differences, hand-written forward kinematics and the defining properties of a clamped
cubic spline."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from app.schemas import (
    ExpressionTrajectory,
    HarmonicTrajectory,
    PointToPointTrajectory,
    PolynomialTrajectory,
    WaypointsTrajectory,
)
from app.solver.errors import SpecError
from app.solver.problem.expressions import parse_expression
from app.solver.problem.trajectories import build_reference, ik_2r
from app.solver.robots.arms import Link, PlanarArm

SEED = PlanarArm(links=(Link(1.0, 0.5, 2.0, 0.166), Link(1.0, 0.5, 2.0, 0.166)), gravity=9.81)
UNEQUAL = PlanarArm(links=(Link(0.8, 0.3, 1.0, 0.05), Link(0.5, 0.2, 0.5, 0.02)), gravity=9.81)
ARM3 = PlanarArm(links=(Link(1.0, 0.5, 1.0, 0.1),) * 3, gravity=9.81)
FIELD = "trajectory.joints.0"


def fk(q, arm: PlanarArm) -> np.ndarray:
    l1, l2 = arm.links[0].length, arm.links[1].length
    return np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]), l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])])


def evaluate(text: str, ts: np.ndarray, params=None):
    """Value, first and second derivative of a parsed formula (CasADi derivatives)."""
    t = ca.SX.sym("t")
    e = parse_expression(text, t, params or {}, FIELD)
    e = e + 0 * t  # constants come back as floats
    d1 = ca.jacobian(e, t)
    d2 = ca.jacobian(d1, t)
    f = ca.Function("f", [t], [e, d1, d2])
    out = np.array([[float(v) for v in f(x)] for x in ts])
    return out[:, 0], out[:, 1], out[:, 2]


# ----------------------------------------------------------------------------- parser: valid
P = {"a": 1.7, "w": 2.3, "b": -0.4}
FORMULAS = [
    ("t**2", lambda t: t**2),
    ("1 - t**2", lambda t: 1 - t**2),
    ("a*sin(w*t) + t**3/3 - exp(-t)", lambda t: 1.7 * np.sin(2.3 * t) + t**3 / 3 - np.exp(-t)),
    ("sqrt(1 + t**2)*cos(t) - log(2 + t)", lambda t: np.sqrt(1 + t**2) * np.cos(t) - np.log(2 + t)),
    ("tan(t/2) + pi*t", lambda t: np.tan(t / 2) + np.pi * t),
    ("-(t - 0.5)**2 / b + +t", lambda t: -((t - 0.5) ** 2) / -0.4 + t),
    ("2**-1 * t**2**2 - 3*t", lambda t: 0.5 * t**4 - 3 * t),
    ("((t))*(1.5e-1 - -t)", lambda t: t * (0.15 + t)),
    ("exp(sin(t)*cos(2*t))/(1 + t)", lambda t: np.exp(np.sin(t) * np.cos(2 * t)) / (1 + t)),
    ("0.3", lambda t: 0.3 + 0 * t),
]


@pytest.mark.parametrize("text,fn", FORMULAS, ids=[f[0] for f in FORMULAS])
def test_parser_values_and_derivatives(text, fn):
    ts = np.linspace(0.05, 1.3, 23)
    v, d1, d2 = evaluate(text, ts, P)
    np.testing.assert_allclose(v, fn(ts), rtol=1e-13, atol=1e-13)
    h1, h2 = 1e-6, 1e-4
    fd1 = (fn(ts + h1) - fn(ts - h1)) / (2 * h1)
    fd2 = (fn(ts + h2) - 2 * fn(ts) + fn(ts - h2)) / h2**2
    np.testing.assert_allclose(d1, fd1, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(d2, fd2, rtol=1e-5, atol=1e-5)


def test_parser_derivatives_exact_for_known_formula():
    ts = np.linspace(0, 2, 9)
    v, d1, d2 = evaluate("a*sin(w*t) + t**3", ts, P)
    a, w = P["a"], P["w"]
    np.testing.assert_allclose(d1, a * w * np.cos(w * ts) + 3 * ts**2, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(d2, -a * w**2 * np.sin(w * ts) + 6 * ts, rtol=1e-13, atol=1e-13)


# ----------------------------------------------------------------------------- parser: rejected
REJECTED = [
    "__import__('os').system('x')",
    "__import__('os')",
    "t.real",
    "(lambda: 1)()",
    "lambda t: t",
    "[t][0]",
    "t[0]",
    "[x for x in (1, 2)]",
    "{x: 1 for x in (1,)}",
    "sum(x for x in (1, 2))",
    "x * t",  # unknown name
    "open",
    "eval('1')",
    "abs(t)",  # not in the allowed function list
    "t^2",
    "t ^ 2",
    "sin(x=t)",
    "sin(t, t)",
    "sin()",
    "'abc'",
    '"t"',
    "True",
    "False * t",
    "None",
    "2**1000",
    "10**-400",
    "1e400",
    "",
    "   ",
    "t +",
    "t if t else 1",
    "t < 1",
    "t and 1",
    "(t, t)",
    "t; t",
    "import os",
    "1/0",
    "sin",
    "t % 2",
    "t // 2",
    "~1",
    "t @ t",
    "x := 1",
    "f'{t}'",
    "b'1'",
    "1j * t",
    "t" + " + t" * 600,  # longer than the length limit
    "t+" * 300 + "t",  # too many parts
    "(" * 300 + "t" + ")" * 300,  # nesting the parser itself refuses
]


@pytest.mark.parametrize("text", REJECTED)
def test_parser_rejects_unsafe_or_invalid(text):
    t = ca.SX.sym("t")
    with pytest.raises(SpecError) as info:
        parse_expression(text, t, {"a": 1.0}, FIELD)
    assert info.value.field == FIELD
    assert info.value.reason and "\n" not in info.value.reason


@pytest.mark.parametrize("name", ["t", "sin", "sqrt"])
def test_parser_rejects_reserved_parameter_names(name):
    with pytest.raises(SpecError) as info:
        parse_expression("1 + t", ca.SX.sym("t"), {name: 1.0}, FIELD)
    assert info.value.field == FIELD and name in info.value.reason


def test_parser_never_evaluates_user_code(monkeypatch):
    """Nothing reaches eval/exec or a code-producing compile (ast.parse itself calls compile with
    PyCF_ONLY_AST, which only builds a syntax tree): poison them and parse valid and hostile text."""
    import ast
    import builtins

    real_compile = builtins.compile

    def boom(*a, **k):
        raise AssertionError("user text reached an evaluator")

    def ast_only_compile(source, filename, mode, flags=0, *args, **kwargs):
        if not flags & ast.PyCF_ONLY_AST:
            boom()
        return real_compile(source, filename, mode, flags, *args, **kwargs)

    monkeypatch.setattr(builtins, "eval", boom)
    monkeypatch.setattr(builtins, "exec", boom)
    monkeypatch.setattr(builtins, "compile", ast_only_compile)
    t = ca.SX.sym("t")
    parse_expression("sin(t) + t**2", t, {}, FIELD)
    with pytest.raises(SpecError):
        parse_expression("__import__('os').system('echo pwned')", t, {}, FIELD)


@pytest.mark.parametrize("text", ["1e200**2 * t", "(2**60)**60", "0**-1 + t", "(-8)**0.5 + t"])
def test_parser_constant_power_errors_are_spec_errors(text):
    with pytest.raises(SpecError) as info:
        parse_expression(text, ca.SX.sym("t"), {}, FIELD)
    assert info.value.field == FIELD


def test_parser_rejects_huge_exponent_of_t():
    with pytest.raises(SpecError):
        parse_expression("t**1e30", ca.SX.sym("t"), {}, FIELD)


# ----------------------------------------------------------------------------- expression entries
def test_expression_trajectory_reference():
    spec = ExpressionTrajectory(
        type="expression", joints=["a*sin(w*t)", "1 - t**2"], parameters={"a": 0.5, "w": 3.0}, duration=1.5
    )
    ref = build_reference(spec, SEED)
    assert ref.kind == "path" and ref.duration == 1.5 and ref.dof == 2
    ts = np.linspace(0, 1.5, 17)
    q, qd, qdd = ref.sample(ts)
    np.testing.assert_allclose(q, np.column_stack([0.5 * np.sin(3 * ts), 1 - ts**2]), atol=1e-14)
    np.testing.assert_allclose(qd, np.column_stack([1.5 * np.cos(3 * ts), -2 * ts]), atol=1e-13)
    np.testing.assert_allclose(qdd, np.column_stack([-4.5 * np.sin(3 * ts), -2 + 0 * ts]), atol=1e-13)
    np.testing.assert_allclose(ref.x0, [0.0, 1.0, 1.5, 0.0], atol=1e-14)
    np.testing.assert_allclose(ref.desired_state(ts), np.hstack([q, qd]))


def test_expression_constant_joints():
    ref = build_reference(ExpressionTrajectory(type="expression", joints=["0.2", "-1"]), SEED)
    q, qd, qdd = ref.sample(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(q, [[0.2, -1.0]] * 3)
    assert not qd.any() and not qdd.any()


@pytest.mark.parametrize(
    "joints,field",
    [
        (["t", "t", "t"], "trajectory.joints"),
        (["t", "foo(t)"], "trajectory.joints.1"),
        (["log(t)", "t"], "trajectory.joints.0"),  # -inf at t = 0
        (["t", "1/(t - 0.5)"], "trajectory.joints.1"),
        (["sqrt(t - 2)", "t"], "trajectory.joints.0"),
    ],
)
def test_expression_trajectory_errors(joints, field):
    with pytest.raises(SpecError) as info:
        build_reference(ExpressionTrajectory(type="expression", joints=joints), SEED)
    assert info.value.field == field


# ----------------------------------------------------------------------------- polynomial, harmonic
def test_polynomial_reference():
    coeffs = [[0.1, -0.3, 2.0, 0.5], [1.0, 0.0, -1.0]]
    ref = build_reference(PolynomialTrajectory(type="polynomial", coefficients=coeffs, duration=2.0), SEED)
    ts = np.linspace(0, 2, 21)
    q, qd, qdd = ref.sample(ts)
    P = np.polynomial.polynomial
    for j, c in enumerate(coeffs):
        np.testing.assert_allclose(q[:, j], P.polyval(ts, c), atol=1e-13)
        np.testing.assert_allclose(qd[:, j], P.polyval(ts, P.polyder(c)), atol=1e-12)
        np.testing.assert_allclose(qdd[:, j], P.polyval(ts, P.polyder(c, 2)), atol=1e-12)


def test_polynomial_constant_and_count():
    ref = build_reference(PolynomialTrajectory(type="polynomial", coefficients=[[0.5], [-0.5]]), SEED)
    q, qd, _ = ref.sample(np.array([0.0, 1.0]))
    np.testing.assert_allclose(q, [[0.5, -0.5]] * 2)
    assert not qd.any()
    with pytest.raises(SpecError) as info:
        build_reference(PolynomialTrajectory(type="polynomial", coefficients=[[0.0, 1.0]]), SEED)
    assert info.value.field == "trajectory.coefficients"


def test_harmonic_reference():
    joints = [
        {"amplitude": 0.7, "frequency": 2.0, "phase": 0.3, "offset": -0.2},
        {"amplitude": 1.0, "frequency": 5.0, "phase": np.pi / 2, "offset": 0.0},  # the paper's cos(w t)
    ]
    ref = build_reference(HarmonicTrajectory(type="harmonic", joints=joints, duration=1.0), SEED)
    ts = np.linspace(0, 1, 31)
    q, qd, qdd = ref.sample(ts)
    for j, p in enumerate(joints):
        A, w, ph, off = p["amplitude"], p["frequency"], p["phase"], p["offset"]
        np.testing.assert_allclose(q[:, j], off + A * np.sin(w * ts + ph), atol=1e-14)
        np.testing.assert_allclose(qd[:, j], A * w * np.cos(w * ts + ph), atol=1e-13)
        np.testing.assert_allclose(qdd[:, j], -A * w**2 * np.sin(w * ts + ph), atol=1e-12)
    np.testing.assert_allclose(q[:, 1], np.cos(5 * ts), atol=1e-14)
    with pytest.raises(SpecError) as info:
        build_reference(HarmonicTrajectory(type="harmonic", joints=joints[:1]), SEED)
    assert info.value.field == "trajectory.joints"


# ----------------------------------------------------------------------------- point-to-point
def _p2p(start, goal, elbow="positive", duration=1.0):
    return PointToPointTrajectory(type="point-to-point", start=start, goal=goal, elbow=elbow, duration=duration)


@pytest.mark.parametrize("arm", [SEED, UNEQUAL], ids=["seed", "unequal"])
@pytest.mark.parametrize("elbow", ["positive", "negative"])
def test_ik_2r_round_trip_and_elbow(arm, elbow):
    rng = np.random.default_rng(12)
    l1, l2 = arm.links[0].length, arm.links[1].length
    for _ in range(200):
        r = rng.uniform(abs(l1 - l2) + 1e-3, l1 + l2 - 1e-3)
        a = rng.uniform(-np.pi, np.pi)
        xy = (r * np.cos(a), r * np.sin(a))
        q = ik_2r(arm, xy, elbow, "trajectory.goal")
        np.testing.assert_allclose(fk(q, arm), xy, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(arm.tool_position(q)).ravel(), xy, atol=1e-12)
        assert (q[1] > 0) if elbow == "positive" else (q[1] < 0)


def test_ik_2r_boundary_of_workspace():
    q = ik_2r(SEED, (2.0, 0.0), "positive", "trajectory.goal")
    np.testing.assert_allclose(fk(q, SEED), [2.0, 0.0], atol=1e-12)
    q = ik_2r(UNEQUAL, (0.0, -0.3), "negative", "trajectory.goal")  # inner boundary |l1 - l2|
    np.testing.assert_allclose(fk(q, UNEQUAL), [0.0, -0.3], atol=1e-12)


@pytest.mark.parametrize("arm", [SEED, UNEQUAL], ids=["seed", "unequal"])
@pytest.mark.parametrize("elbow", ["positive", "negative"])
def test_point_to_point_reference(arm, elbow):
    start, goal = ((1.1, 0.0), (0.0, 1.6)) if arm is SEED else ((1.0, 0.3), (-0.4, 0.9))
    ref = build_reference(_p2p(start, goal, elbow, duration=1.2), arm)
    assert ref.kind == "point-to-point" and ref.duration == 1.2
    q, qd, qdd = ref.sample(np.array([0.0, 1.2]))
    # the end angles are stored as the device's float32 (each off by at most |q| 2^-24 rad, so
    # the tool by at most 2 x pi x 2^-24 x 2 m = 7.5e-7 m)
    np.testing.assert_allclose(fk(q[0], arm), start, atol=7.5e-7)
    np.testing.assert_allclose(fk(q[1], arm), goal, atol=7.5e-7)
    np.testing.assert_allclose(q, np.float32(q), rtol=0, atol=0)
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)  # both ends at rest
    assert np.sign(q[0, 1]) == np.sign(q[1, 1]) == (1 if elbow == "positive" else -1)
    np.testing.assert_allclose(ref.x_goal[:2], q[1], atol=1e-12)
    np.testing.assert_allclose(ref.x_goal[2:], 0.0)
    np.testing.assert_allclose(fk(ref.x_goal[:2], arm), goal, atol=7.5e-7)
    np.testing.assert_allclose(ref.x0, np.concatenate([q[0], [0.0, 0.0]]), atol=1e-12)
    # For the cost, x_d is the goal state at every time.
    np.testing.assert_allclose(ref.desired_state(np.linspace(0, 1.2, 5)), np.tile(ref.x_goal, (5, 1)))


@pytest.mark.parametrize(
    "arm,start,goal,field",
    [
        (SEED, (1.1, 0.0), (2.5, 0.0), "trajectory.goal"),
        (SEED, (0.0, -2.01), (0.0, 1.6), "trajectory.start"),
        (UNEQUAL, (1.0, 0.3), (0.1, 0.1), "trajectory.goal"),  # inside the inner hole |l1 - l2| = 0.3
        (UNEQUAL, (0.0, 0.0), (1.0, 0.3), "trajectory.start"),
        (ARM3, (1.0, 0.0), (0.0, 1.0), "trajectory.start"),  # analytic IK is for 2-link arms
    ],
)
def test_point_to_point_unreachable(arm, start, goal, field):
    with pytest.raises(SpecError) as info:
        build_reference(_p2p(start, goal), arm)
    assert info.value.field == field
    assert info.value.reason


# ----------------------------------------------------------------------------- waypoints
def _check_clamped_cubic_spline(ref, times, points, eps=1e-7):
    """The unique clamped cubic interpolant: passes through the points, zero velocity at the ends,
    C2 at interior knots, cubic on each segment (acceleration linear)."""
    times = np.asarray(times)
    q, qd, _ = ref.sample(times)
    np.testing.assert_allclose(q, points, atol=1e-12)
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(qd[-1], 0.0, atol=1e-12)
    for tk in times[1:-1]:
        left = ref.sample(np.array([tk - eps]))
        right = ref.sample(np.array([tk + eps]))
        for a, b in zip(left, right, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-4)
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        ts = np.linspace(t0, t1, 7)[1:-1]
        _, _, qdd = ref.sample(ts)
        lin = qdd[0] + (qdd[-1] - qdd[0]) * ((ts - ts[0]) / (ts[-1] - ts[0]))[:, None]
        np.testing.assert_allclose(qdd, lin, atol=1e-9)


def test_waypoints_joint_space():
    times = [0.0, 0.3, 0.7, 1.2]
    points = [[0.0, 1.0], [0.4, 0.6], [0.1, -0.2], [-0.5, 0.3]]
    ref = build_reference(WaypointsTrajectory(type="waypoints", times=times, points=points), SEED)
    assert ref.kind == "path" and ref.duration == pytest.approx(1.2)
    _check_clamped_cubic_spline(ref, times, np.array(points))


def test_waypoints_two_points_is_the_cubic_blend():
    """Two points, clamped: q = q0 + (q1 - q0)(3 s^2 - 2 s^3), s = t / T."""
    ref = build_reference(WaypointsTrajectory(type="waypoints", times=[0, 2.0], points=[[0, 1], [1, -1]]), SEED)
    ts = np.linspace(0, 2, 11)
    s = ts / 2
    q, _, _ = ref.sample(ts)
    blend = 3 * s**2 - 2 * s**3
    np.testing.assert_allclose(q, np.column_stack([blend, 1 - 2 * blend]), atol=1e-12)


def test_waypoints_tool_space():
    times = [0.0, 0.5, 1.0]
    points = [[1.2, 0.4], [0.8, 1.0], [0.2, 1.4]]
    for elbow in ("positive", "negative"):
        spec = WaypointsTrajectory(type="waypoints", space="tool", times=times, points=points, elbow=elbow)
        ref = build_reference(spec, SEED)
        q, qd, _ = ref.sample(np.array(times))
        for qk, pk in zip(q, points, strict=True):
            np.testing.assert_allclose(fk(qk, SEED), pk, atol=1e-12)
        assert np.all(np.sign(q[:, 1]) == (1 if elbow == "positive" else -1))
        np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)


def test_waypoints_errors():
    with pytest.raises(SpecError) as info:
        build_reference(WaypointsTrajectory(type="waypoints", times=[0, 1], points=[[0, 0, 0], [1, 1, 1]]), SEED)
    assert info.value.field == "trajectory.points.0"
    spec = WaypointsTrajectory(type="waypoints", space="tool", times=[0, 1, 2], points=[[1, 0], [0, 1], [3, 0]])
    with pytest.raises(SpecError) as info:
        build_reference(spec, SEED)
    assert info.value.field == "trajectory.points.2"
    assert "reach" in info.value.reason
